//! The assignment bound: a Lagrangian relaxation of "share the remaining tasks out
//! among the robots so that the longest robot tour is short".
//!
//! # The relaxation
//! From a state `s`, let `U` be the tasks neither done nor committed (a robot working
//! on a task, or moving to it without a chance of interruption, is committed to it:
//! see [`super::robots::release`]), and for robot `r` let `a_r` be when it is next
//! free, `e_r` where it then stands, `U_r` the tasks of `U` it reaches and `d_r` its
//! shortest move times (closed under the triangle inequality). Every schedule gives
//! each task of `U` to one robot that does it; robot `r` doing `T ⊆ U_r` is home no
//! earlier than `a_r + tour_r(e_r, T)`, the least time from `e_r` through every task
//! of `T` (working at each) and home. So the remaining time is at least
//!
//! ```text
//! C* = min over assignments x of  max over r of  a_r + tour_r(e_r, T_r(x)).
//! ```
//!
//! A tour `e → t1 → … → tk → home` is a sum of moves; each move goes *into* a task of
//! `T` or home, and *out of* `e` or a task of `T`. With `in_r(t)` the least move into
//! `t` from `e_r` or another task of `U_r`, `out_r(t)` the least move out of `t` to
//! home or another task of `U_r`, `H_r` the least move into home from `e_r` or `U_r`
//! and `G_r` the least move out of `e_r` to home or `U_r`, every tour obeys, for each
//! `α ∈ [0, 1]` (a convex combination of the two ways of counting its moves):
//!
//! ```text
//! tour_r(e_r, T) >= K_r + Σ_{t ∈ T} c_rt,
//!   c_rt = work_rt + α in_r(t) + (1 - α) out_r(t),   K_r = α H_r + (1 - α) G_r.
//! ```
//!
//! (For `T` empty the tour is `d_r(e_r, home)`, which is at least `H_r` and `G_r`.)
//! Hence `C*` is at least the value of the linear programme "fractional `x`, each task
//! shared out in full, `A_r + Σ_t c_rt x_rt <= C` for every robot, minimise `C`", with
//! `A_r = a_r + K_r`. Lagrangian duality on the robot rows gives, for every
//! `λ >= 0` (not all 0),
//!
//! ```text
//! C* >= L(λ) = ( Σ_r λ_r A_r + Σ_{t ∈ U} min over r reaching t of λ_r c_rt ) / Σ_r λ_r,
//! ```
//!
//! whatever `λ` is: the bound never relies on the optimiser having converged.
//!
//! # Strengthening by pruning (as Lenstra, Shmoys and Tardos do)
//! If `C* <= C`, the assignment that attains `C*` gives `t` to `r` only where
//! `p_rt = max(a_r + d_r(e_r, t) + work_rt + d_r(t, home), A_r + c_rt) <= C` (each is a
//! lower bound on a tour of `r` through `t`). So if `L_C(λ)`, the same function with the
//! minimum over those pairs only, exceeds `C` for some `λ`, then `C* > C`; and since
//! pairs only drop out as `C` falls, a proof for `C` is one for every smaller value.
//! The bound is the least integer above the largest `C` so proven (ticks are
//! integers), found by a binary search over `C`.
//!
//! # The optimiser
//! Projected subgradient ascent on the simplex with Polyak's step towards the target
//! `C + 1`, stopping as soon as `L_C(λ) > C` (proof) or the best responses give every
//! robot a load of at most `C` (then no proof exists for this `C`), or after a fixed
//! number of iterations. Every step is a function of the cell and the state alone, so
//! the bound is deterministic. `L` is evaluated in `f64` over integer data of at most
//! [`crate::model::spec::MAX_TICKS`] and a proof needs a margin of `1e-6 (1 + C)`, far above
//! the rounding error.

use crate::model::automaton::{Automaton, State};

use super::robots::{INF, RobotTab, release_all};

/// The assignment bound's tables for one automaton.
pub struct AssignBound {
    robots: Vec<RobotTab>,
    /// Per task: `(robot, local location)` of each robot that reaches it.
    capable: Vec<Vec<(usize, usize)>>,
}

/// Scratch space of [`AssignBound::eval`], reused between calls.
#[derive(Default)]
pub struct AssignScratch {
    avail: Vec<u64>,
    end: Vec<usize>,
    committed: Vec<bool>,
    /// Per robot: the local locations of its remaining tasks.
    rem: Vec<Vec<usize>>,
    /// Per robot: `H_r`, `G_r`.
    h_in: Vec<u64>,
    g_out: Vec<u64>,
    /// Pairs of the remaining tasks: task slot (index into the remaining list), robot,
    /// `work`, `in`, `out`, single-task tour `a_r + d(e,t) + work + d(t, home)`.
    p_slot: Vec<u32>,
    p_robot: Vec<u32>,
    p_work: Vec<u64>,
    p_in: Vec<u64>,
    p_out: Vec<u64>,
    p_single: Vec<u64>,
    /// Per remaining task slot: its pairs are `p_start[j]..p_start[j + 1]`.
    p_start: Vec<usize>,
    // The programme of one `α`.
    cost: Vec<f64>,
    a: Vec<f64>,
    pmax: Vec<f64>,
    lambda: Vec<f64>,
    load: Vec<f64>,
    tmp: Vec<f64>,
}

/// How hard [`AssignBound::eval`] works: iterations of the optimiser per value of `C`
/// tried, and how many values of `C` the binary search tries at most.
#[derive(Clone, Copy, Debug)]
pub struct Effort {
    pub iterations: usize,
    pub probes: usize,
}

/// For the start state: a few milliseconds on a 20 x 200 cell.
pub const ROOT_EFFORT: Effort = Effort { iterations: 400, probes: 24 };

impl AssignBound {
    pub fn new(aut: &Automaton) -> AssignBound {
        let spec = aut.spec();
        let robots = spec.robots.iter().map(RobotTab::new).collect();
        let mut capable = vec![Vec::new(); spec.tasks.len()];
        for (ri, r) in spec.robots.iter().enumerate() {
            for (k, &t) in r.reach.iter().enumerate() {
                capable[t].push((ri, k + 1));
            }
        }
        AssignBound { robots, capable }
    }

    /// The bound in ticks from `s` (`u64::MAX` when a remaining task is reached by no
    /// robot), the best over `α ∈ {0, 1/2, 1}`.
    pub fn eval(&self, aut: &Automaton, s: &State, sc: &mut AssignScratch, effort: Effort) -> u64 {
        let nr = self.robots.len();
        let n = self.capable.len();
        let mut lo =
            release_all(aut, s, &self.robots, &mut sc.avail, &mut sc.end, &mut sc.committed);
        sc.rem.resize_with(nr, Vec::new);
        for v in sc.rem.iter_mut() {
            v.clear();
        }
        let mut slots = 0usize;
        for t in 0..n {
            if s.is_done(t) || sc.committed[t] {
                continue;
            }
            if self.capable[t].is_empty() {
                return u64::MAX;
            }
            for &(r, l) in &self.capable[t] {
                sc.rem[r].push(l);
            }
            slots += 1;
        }
        if slots == 0 {
            return lo;
        }
        sc.h_in.clear();
        sc.g_out.clear();
        for r in 0..nr {
            let tb = &self.robots[r];
            let (d, l, e) = (&tb.d, tb.l, sc.end[r]);
            let rem = &sc.rem[r];
            sc.h_in.push(rem.iter().map(|&p| d[p * l]).fold(d[e * l], u64::min));
            sc.g_out.push(rem.iter().map(|&q| d[e * l + q]).fold(d[e * l], u64::min));
        }
        sc.p_slot.clear();
        sc.p_robot.clear();
        sc.p_work.clear();
        sc.p_in.clear();
        sc.p_out.clear();
        sc.p_single.clear();
        sc.p_start.clear();
        let mut slot = 0u32;
        for t in 0..n {
            if s.is_done(t) || sc.committed[t] {
                continue;
            }
            sc.p_start.push(sc.p_slot.len());
            let mut best_single = INF;
            for &(r, lt) in &self.capable[t] {
                let tb = &self.robots[r];
                let (d, l, e) = (&tb.d, tb.l, sc.end[r]);
                let rem = &sc.rem[r];
                let others = rem.iter().filter(|&&p| p != lt);
                let cin = others.clone().map(|&p| d[p * l + lt]).fold(d[e * l + lt], u64::min);
                let cout = others.map(|&q| d[lt * l + q]).fold(d[lt * l], u64::min);
                let single = sc.avail[r] + d[e * l + lt] + tb.work[lt] + d[lt * l];
                best_single = best_single.min(single);
                sc.p_slot.push(slot);
                sc.p_robot.push(r as u32);
                sc.p_work.push(tb.work[lt]);
                sc.p_in.push(cin);
                sc.p_out.push(cout);
                sc.p_single.push(single);
            }
            lo = lo.max(best_single);
            slot += 1;
        }
        sc.p_start.push(sc.p_slot.len());
        let mut best = lo;
        for alpha in [0.5, 1.0, 0.0] {
            best = best.max(self.solve(sc, alpha, best, effort));
        }
        best
    }

    /// The bound for one `α`, given that `known` is already proven.
    fn solve(&self, sc: &mut AssignScratch, alpha: f64, known: u64, effort: Effort) -> u64 {
        let nr = self.robots.len();
        let np = sc.p_slot.len();
        sc.cost.clear();
        sc.pmax.clear();
        for i in 0..np {
            let c = sc.p_work[i] as f64
                + alpha * sc.p_in[i] as f64
                + (1.0 - alpha) * sc.p_out[i] as f64;
            sc.cost.push(c);
        }
        sc.a.clear();
        for r in 0..nr {
            sc.a.push(
                sc.avail[r] as f64 + alpha * sc.h_in[r] as f64 + (1.0 - alpha) * sc.g_out[r] as f64,
            );
        }
        for i in 0..np {
            let r = sc.p_robot[i] as usize;
            sc.pmax.push((sc.p_single[i] as f64).max(sc.a[r] + sc.cost[i]));
        }
        sc.lambda.clear();
        sc.lambda.resize(nr, 1.0 / nr as f64);
        // Unpruned first (C = +inf): its value, rounded up, is proven outright.
        let mut proven = known;
        let v = self.dual(sc, f64::INFINITY, effort.iterations);
        if v.is_finite() {
            proven = proven.max(ceil_bound(v));
        }
        // Then the binary search on C over the pruned programmes: a proof for C gives
        // C + 1. Upper end: the largest pair cost (beyond it nothing is pruned).
        let hi_all = sc.pmax.iter().copied().fold(0.0, f64::max).ceil() as u64;
        let mut lo = proven; // C = lo - 1 is proven (or trivial)
        let mut hi = hi_all.max(lo) + 1; // no proof expected at C >= hi
        let mut probes = 0;
        // Galloping first: proofs are usually a few percent above the unpruned value.
        let mut step = (lo / 64).max(1);
        while probes < effort.probes && lo < hi {
            let c = (lo + step).min(hi - 1).max(lo);
            probes += 1;
            if self.prove(sc, c as f64, effort.iterations) {
                lo = c + 1;
                step *= 2;
            } else {
                hi = c;
                break;
            }
        }
        while probes < effort.probes && lo < hi {
            let c = lo + (hi - lo) / 2;
            probes += 1;
            if self.prove(sc, c as f64, effort.iterations) {
                lo = c + 1;
            } else {
                hi = c;
            }
        }
        lo
    }

    /// Whether some `λ` shows `C* > c` for the programme pruned at `c`.
    fn prove(&self, sc: &mut AssignScratch, c: f64, iters: usize) -> bool {
        // A task with no pair left cannot be done within c.
        for j in 0..sc.p_start.len() - 1 {
            if (sc.p_start[j]..sc.p_start[j + 1]).all(|i| sc.pmax[i] > c) {
                return true;
            }
        }
        let v = self.dual(sc, c, iters);
        v > c + 1e-6 * (1.0 + c)
    }

    /// Projected subgradient ascent on `L_c` from `sc.lambda` (left at the best point
    /// found); the best value found. Stops early on a value above `c` (finite `c`).
    fn dual(&self, sc: &mut AssignScratch, c: f64, iters: usize) -> f64 {
        let nr = self.robots.len();
        let slots = sc.p_start.len() - 1;
        let mut best = f64::NEG_INFINITY;
        sc.tmp.clear();
        sc.tmp.extend_from_slice(&sc.lambda);
        let mut target = if c.is_finite() { c + 1.0 } else { f64::NAN };
        // Step factor, halved after a few steps without progress (restarting from the
        // best point).
        let mut theta = 1.0;
        let mut stale = 0;
        for _ in 0..iters {
            // Value and best response.
            let lam = &sc.tmp;
            let sum: f64 = lam.iter().sum();
            if sum <= 0.0 {
                break;
            }
            sc.load.clear();
            sc.load.extend_from_slice(&sc.a);
            let mut val: f64 = lam.iter().zip(&sc.a).map(|(l, a)| l * a).sum();
            for j in 0..slots {
                let mut bi = usize::MAX;
                let mut bv = f64::INFINITY;
                for i in sc.p_start[j]..sc.p_start[j + 1] {
                    if sc.pmax[i] > c {
                        continue;
                    }
                    let v = lam[sc.p_robot[i] as usize] * sc.cost[i];
                    if v < bv {
                        bv = v;
                        bi = i;
                    }
                }
                if bi == usize::MAX {
                    return f64::INFINITY; // (only with pruning)
                }
                val += bv;
                sc.load[sc.p_robot[bi] as usize] += sc.cost[bi];
            }
            let val = val / sum;
            if val > best {
                best = val;
                sc.lambda.clear();
                sc.lambda.extend_from_slice(&sc.tmp);
                stale = 0;
            } else {
                stale += 1;
                if stale >= 4 {
                    stale = 0;
                    theta *= 0.5;
                    if theta < 1e-6 {
                        break;
                    }
                    sc.tmp.clear();
                    sc.tmp.extend_from_slice(&sc.lambda);
                    continue;
                }
            }
            if c.is_finite() && best > c + 1e-6 * (1.0 + c) {
                break;
            }
            let max_load = sc.load.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            if c.is_finite() && max_load <= c {
                break; // a feasible assignment: no proof exists at c
            }
            if !c.is_finite() {
                // Unpruned: the primal's max load is an upper bound; aim between.
                if max_load - best <= 1e-9 * (1.0 + best) {
                    break;
                }
                target = 0.5 * (best + max_load);
            }
            // Subgradient g = load - val (on the simplex: centred), Polyak step.
            let mean = sc.load.iter().sum::<f64>() / nr as f64;
            let norm2: f64 = sc.load.iter().map(|g| (g - mean) * (g - mean)).sum();
            if norm2 <= 0.0 {
                break;
            }
            let step = theta * ((target - val).max(0.0) / norm2).max(1e-12);
            for r in 0..nr {
                sc.tmp[r] = sc.tmp[r] / sum + step * (sc.load[r] - mean);
            }
            super::tours::project_simplex(&mut sc.tmp);
        }
        best
    }
}

/// The least integer at least `v` less a rounding margin.
fn ceil_bound(v: f64) -> u64 {
    let v = v - 1e-6 * (1.0 + v.abs());
    if v <= 0.0 { 0 } else { v.ceil() as u64 }
}
