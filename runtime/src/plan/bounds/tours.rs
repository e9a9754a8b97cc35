//! The tour relaxation: a Lagrangian bound over whole robot tours and every remaining
//! task, where the route bound of [`crate::plan::bounds::routes`] must drop tasks to stay exact.
//!
//! # The relaxation
//! As in [`crate::plan::bounds::routes`]: from a state, with `a_r` when robot `r` is next free, `e_r`
//! where it then stands and `U` the tasks neither done nor committed, every schedule
//! shares `U` out among the robots (`T_r ⊆ U_r`, the remaining tasks `r` reaches) and
//! takes at least
//!
//! ```text
//! C* = min over partitions (T_r) of  max over r of  a_r + tour_r(e_r, T_r).
//! ```
//!
//! For weights `λ >= 0` with `Σ λ_r = 1` and any prices `μ_t` (of either sign), the
//! maximum is at least the `λ`-mean, and adding `Σ_t μ_t (1 - #{r : t ∈ T_r})`, which is
//! zero on a partition, changes nothing; then letting each robot pick its set alone
//! (any `T ⊆ U_r`, tasks covered twice or never) can only lower the value:
//!
//! ```text
//! C* >= L(λ, μ) = Σ_t μ_t + Σ_r min over T ⊆ U_r of [ λ_r (a_r + tour_r(e_r, T)) - Σ_{t ∈ T} μ_t ].
//! ```
//!
//! This holds for every `λ`, `μ`: the bound never relies on the optimiser having
//! converged. Its best value is that of the linear programme over columns "robot `r`
//! does exactly `T`" (one column per robot, every task covered once, the `λ`-rows the
//! cycle time), much stronger than sharing tasks out one by one
//! ([`crate::plan::bounds::assign`]), since each column's cost is an exact tour.
//!
//! * A robot whose reach set has at most [`super::tables::MAX_REACH`] tasks picks its
//!   set exactly, by enumerating the subsets of its remaining tasks over its
//!   Held–Karp table (`2^|U_r|` steps).
//! * A robot with a larger reach set uses the linear lower bound of
//!   [`crate::plan::bounds::assign`] for its tour,
//!   `tour_r(e_r, T) >= H_r + Σ_{t ∈ T} (work_rt + in_r(t))` (moves counted into each
//!   task and into home), so its choice is "every task whose cost is below its
//!   price".
//!
//! Interruptions: `a_r`, `e_r` and the committed tasks come from
//! [`super::robots::release`], as for the route bound, so the bound holds on every path.
//!
//! # The optimiser
//! Projected subgradient ascent from `λ` uniform and `μ_t` the cheapest weighted cost
//! of `t`, both blocks stepped by Polyak's rule towards a target a little above the
//! best value so far, the step halved after a few steps without progress. A fixed
//! number of iterations: deterministic, a function of the cell and the state alone.
//! `L` is evaluated in `f64` over integer ticks and rounded up after a margin of
//! `1e-6 (1 + L)`, far above its rounding error.

use super::tables::{RobotTours, tour_tables};
use crate::model::automaton::{Automaton, State};
use std::sync::Arc;

use super::robots::{INF, RobotTab, release_all};

/// The tour relaxation's tables for one automaton.
pub struct TourBound {
    robots: Vec<RobotTab>,
    /// Per robot: its tour table (`None`: the linear bound on its tours).
    tables: Arc<[Option<RobotTours>]>,
    /// Per task: `(robot, local location)` of each robot that reaches it.
    capable: Vec<Vec<(usize, usize)>>,
    /// Conflict zones (see the module documentation).
    zones: Vec<Zone>,
    /// Per robot, per local location: the zones holding that pair.
    zone_of: Vec<Vec<Vec<u32>>>,
    /// Per robot: the expected cost of its failed arrivals at a task per successful
    /// one (see [`TourBound::eval_expected`]; 0 for robots that are never interrupted).
    fail: Vec<f64>,
}

/// Pairs (robot, task) any two of which, of different robots and tasks, conflict
/// while both robots stand at their tasks: the work of the pairs used is serialised.
struct Zone {
    /// `(robot, local location)`.
    pairs: Vec<(usize, usize)>,
    /// Tasks all of whose robots are in the zone (if one remains, the zone is used).
    whole: Vec<usize>,
}

/// At most this many zones are kept (the heaviest first).
const MAX_ZONES: usize = 64;

/// Scratch space of [`TourBound::eval`], reused between calls.
#[derive(Default)]
pub struct TourScratch {
    avail: Vec<u64>,
    end: Vec<usize>,
    committed: Vec<bool>,
    /// Per task: its slot among the remaining tasks (`u32::MAX`: none).
    slot: Vec<u32>,
    /// Per robot: its remaining tasks as `(local location, slot)`.
    rem: Vec<Vec<(usize, u32)>>,
    /// Per robot: the local mask of its remaining tasks (table robots).
    mask: Vec<usize>,
    /// Per robot: the constant and per remaining task the cost of its linear bound.
    lin_k: Vec<f64>,
    lin_c: Vec<Vec<f64>>,
    /// Per local bit of the robot being solved: the price of its task.
    bit_price: Vec<f64>,
    /// Sum of prices per local subset (table robots).
    psum: Vec<f64>,
    lambda: Vec<f64>,
    mu: Vec<f64>,
    /// Per robot: its chosen set's load `a_r + tour`, and per slot how many robots
    /// chose it.
    load: Vec<f64>,
    cover: Vec<u32>,
    /// Per zone: its constant (earliest entry plus least exit, when surely used).
    zone_k: Vec<f64>,
    /// Per zone: the work of the chosen pairs in it, plus its constant.
    zload: Vec<f64>,
    /// Whether the failed arrivals' costs are counted ([`TourBound::eval_expected`]).
    expected: bool,
}

/// Iterations for a one-off evaluation (the start state).
pub const ROOT_ITERATIONS: usize = 300;

impl TourBound {
    pub fn new(aut: &Automaton) -> TourBound {
        TourBound::with_tables(aut, tour_tables(aut))
    }

    /// Over the tables of [`super::tables::tour_tables`].
    pub(crate) fn with_tables(aut: &Automaton, tables: Arc<[Option<RobotTours>]>) -> TourBound {
        let spec = aut.spec();
        let robots: Vec<RobotTab> = spec.robots.iter().map(RobotTab::new).collect();
        let mut capable = vec![Vec::new(); spec.tasks.len()];
        for (ri, r) in spec.robots.iter().enumerate() {
            for (k, &t) in r.reach.iter().enumerate() {
                capable[t].push((ri, k + 1));
            }
        }
        let (zones, zone_of) = find_zones(aut, &robots, &capable);
        let fail =
            spec.robots.iter().zip(&robots).map(|(r, tb)| failure_cost(r.interrupt, tb)).collect();
        TourBound { robots, tables, capable, zones, zone_of, fail }
    }

    /// Whether the relaxation holds conflict zones.
    pub fn has_zones(&self) -> bool {
        !self.zones.is_empty()
    }

    /// How many conflict zones the relaxation holds, and their pairs in all.
    pub fn zone_stats(&self) -> (usize, usize) {
        (self.zones.len(), self.zones.iter().map(|z| z.pairs.len()).sum())
    }

    /// The bound in ticks from `s` after `iters` steps of the optimiser (`u64::MAX`
    /// when a remaining task is reached by no robot).
    pub fn eval(&self, aut: &Automaton, s: &State, sc: &mut TourScratch, iters: usize) -> u64 {
        sc.expected = false;
        match self.solve(aut, s, sc, iters) {
            None => u64::MAX,
            Some((lo, best)) if best.is_finite() => {
                let b = best - 1e-6 * (1.0 + best.abs());
                lo.max(if b <= 0.0 { 0 } else { b.ceil() as u64 })
            }
            Some((lo, _)) => lo,
        }
    }

    /// A lower bound in ticks on the expected remaining time from `s` of every policy,
    /// interruptions counted (`inf` when a remaining task is reached by no robot).
    ///
    /// Every arrival of robot `r` at task `t` is interrupted with probability `p_r`,
    /// whatever came before, and arrivals at `t` stop once it is done; so the expected
    /// number of `r`'s interrupted arrivals at `t` is `p_r / (1 - p_r)` times the
    /// probability that `r` is the one that does `t` (Wald's identity). Each costs `r`
    /// at least its repair `w_r` (see `failure_cost`). In expectation robot `r` is busy
    /// at least `a_r + tour_r(T_r)` plus `Σ_{t ∈ T_r} π_rt`,
    /// `π_rt = p_r / (1 - p_r) · w_r`, over the random set `T_r`
    /// of tasks it does; the expected cycle time is at least every `λ`-mean of the
    /// robots' expected times, and the relaxation of [`TourBound::eval`] with each
    /// task's cost raised by `π_rt` bounds that from below for every `λ`, `μ`. Not
    /// rounded up to a tick: it bounds a mean.
    pub fn eval_expected(
        &self,
        aut: &Automaton,
        s: &State,
        sc: &mut TourScratch,
        iters: usize,
    ) -> f64 {
        sc.expected = true;
        let r = self.solve(aut, s, sc, iters);
        sc.expected = false;
        match r {
            None => f64::INFINITY,
            Some((lo, best)) if best.is_finite() => {
                (lo as f64).max(best - 1e-6 * (1.0 + best.abs()))
            }
            Some((lo, _)) => lo as f64,
        }
    }

    /// The relaxation at `s`: the least cycle time the robots' current jobs imply, and
    /// the best `L` found (`-inf` if none was finite); `None` when a remaining task is
    /// reached by no robot.
    fn solve(
        &self,
        aut: &Automaton,
        s: &State,
        sc: &mut TourScratch,
        iters: usize,
    ) -> Option<(u64, f64)> {
        let nr = self.robots.len();
        let n = self.capable.len();
        if nr == 0 {
            return Some((0, f64::NEG_INFINITY));
        }
        let lo = release_all(aut, s, &self.robots, &mut sc.avail, &mut sc.end, &mut sc.committed);
        sc.rem.resize_with(nr, Vec::new);
        sc.rem.iter_mut().for_each(Vec::clear);
        sc.slot.clear();
        sc.slot.resize(n, u32::MAX);
        let mut slots = 0u32;
        for t in 0..n {
            if s.is_done(t) || sc.committed[t] {
                continue;
            }
            if self.capable[t].is_empty() {
                return None;
            }
            for &(r, l) in &self.capable[t] {
                sc.rem[r].push((l, slots));
            }
            sc.slot[t] = slots;
            slots += 1;
        }
        let m = slots as usize;
        if m == 0 {
            return Some((lo, f64::NEG_INFINITY));
        }
        self.start(aut, sc, m);
        Some((lo, self.optimise(sc, m, iters)))
    }

    /// The optimiser's start for the `m` remaining tasks of the scratch: per robot its
    /// local mask and linear costs, per zone its entry and exit, and the multipliers
    /// (equal robot weights, each task's price its least weighted linear cost).
    fn start(&self, aut: &Automaton, sc: &mut TourScratch, m: usize) {
        let nr = self.robots.len();
        // Per robot: the local mask (table robots) and the linear costs (all robots:
        // they also seed the prices).
        sc.mask.clear();
        sc.lin_k.clear();
        sc.lin_c.resize_with(nr, Vec::new);
        for r in 0..nr {
            let tb = &self.robots[r];
            let (d, l, e) = (&tb.d, tb.l, sc.end[r]);
            let rem = &sc.rem[r];
            sc.mask.push(rem.iter().fold(0usize, |m, &(lt, _)| m | 1 << (lt - 1)));
            let h = rem.iter().map(|&(p, _)| d[p * l]).fold(d[e * l], u64::min);
            sc.lin_k.push(h as f64);
            let c = &mut sc.lin_c[r];
            c.clear();
            for &(lt, _) in rem {
                let cin = rem
                    .iter()
                    .filter(|&&(p, _)| p != lt)
                    .map(|&(p, _)| d[p * l + lt])
                    .fold(d[e * l + lt], u64::min);
                c.push((tb.work[lt] + cin) as f64);
            }
        }
        sc.zone_k.clear();
        for z in &self.zones {
            let used = z.whole.iter().any(|&t| sc.slot[t] != u32::MAX);
            let mut entry = INF;
            let mut exit = INF;
            for &(r, l) in &z.pairs {
                let Some(t) = self.task_of(aut, r, l) else { continue };
                if sc.slot[t] == u32::MAX {
                    continue;
                }
                let tb = &self.robots[r];
                entry = entry.min(sc.avail[r] + tb.d[sc.end[r] * tb.l + l]);
                exit = exit.min(tb.d[l * tb.l]);
            }
            sc.zone_k.push(if used && entry < INF { (entry + exit) as f64 } else { 0.0 });
        }
        let nz = self.zones.len();
        sc.lambda.clear();
        sc.lambda.resize(nr, 1.0 / nr as f64);
        sc.lambda.resize(nr + nz, 0.0);
        sc.mu.clear();
        sc.mu.resize(m, f64::INFINITY);
        for r in 0..nr {
            for (i, &(_, j)) in sc.rem[r].iter().enumerate() {
                let v = sc.lambda[r] * sc.lin_c[r][i];
                if v < sc.mu[j as usize] {
                    sc.mu[j as usize] = v;
                }
            }
        }
    }

    /// The best `L(λ, μ)` of `iters` subgradient steps from the scratch's multipliers
    /// (then half as many with the zones' weights free, from the best point), over the
    /// `m` remaining tasks; `-inf` if none was finite.
    fn optimise(&self, sc: &mut TourScratch, m: usize, iters: usize) -> f64 {
        let nr = self.robots.len();
        let nz = self.zones.len();
        let mut best = f64::NEG_INFINITY;
        let mut best_lambda = sc.lambda.clone();
        let mut best_mu = sc.mu.clone();
        let mut theta = 1.0;
        let mut stale = 0;
        // First without the zones (their weights held at 0), then with them, from the
        // best point: the zones can only raise the bound.
        let mut switch = iters;
        let mut it = 0;
        while it < switch + if nz > 0 { iters / 2 } else { 0 } {
            it += 1;
            let act = if it <= switch { nr } else { nr + nz };
            if it == switch + 1 {
                theta = 1.0;
                stale = 0;
                sc.lambda.clone_from(&best_lambda);
                sc.mu.clone_from(&best_mu);
            }
            let val = self.value(sc);
            if !best.is_finite() || val > best + 1e-9 * (1.0 + best.abs()) {
                best = val;
                best_lambda.clone_from(&sc.lambda);
                best_mu.clone_from(&sc.mu);
                stale = 0;
            } else {
                stale += 1;
                if stale >= 6 {
                    stale = 0;
                    theta *= 0.5;
                    if theta < 1e-4 {
                        if it <= switch && nz > 0 {
                            switch = it; // on to the zones
                            continue;
                        }
                        break;
                    }
                    sc.lambda.clone_from(&best_lambda);
                    sc.mu.clone_from(&best_mu);
                    continue;
                }
            }
            // Subgradients: loads (centred, for the simplex) and 1 - cover.
            let mean = sc.load[..act].iter().sum::<f64>() / act as f64;
            let n_l: f64 = sc.load[..act].iter().map(|g| (g - mean) * (g - mean)).sum();
            let n_m: f64 = sc.cover.iter().map(|&c| (1.0 - c as f64).powi(2)).sum();
            if n_m == 0.0 && n_l == 0.0 && act == nr + nz {
                break; // a partition with equal loads: L is its cycle time
            }
            let target = best + (0.02 * best.abs()).max(1.0);
            let gap = theta * (target - val).max(0.0);
            // Half the way by each block.
            if n_l > 0.0 {
                let step = 0.5 * gap / n_l;
                for r in 0..act {
                    sc.lambda[r] += step * (sc.load[r] - mean);
                }
                project_simplex(&mut sc.lambda[..act]);
            }
            if n_m > 0.0 {
                let step = 0.5 * gap / n_m;
                for j in 0..m {
                    sc.mu[j] += step * (1.0 - sc.cover[j] as f64);
                }
            }
        }
        best
    }

    /// `L(λ, μ)` at the scratch's multipliers (`λ` normalised), each robot's load and
    /// each slot's cover at the minimisers.
    fn value(&self, sc: &mut TourScratch) -> f64 {
        let nr = self.robots.len();
        let sum: f64 = sc.lambda.iter().sum();
        let mut val: f64 = sc.mu.iter().sum();
        sc.load.clear();
        sc.cover.clear();
        sc.cover.resize(sc.mu.len(), 0);
        sc.zload.clear();
        sc.zload.extend_from_slice(&sc.zone_k);
        let nz = self.zones.len();
        let norm = |x: f64| if sum > 0.0 { x / sum } else { 0.0 };
        for z in 0..nz {
            val += norm(sc.lambda[nr + z]) * sc.zone_k[z];
        }
        for r in 0..nr {
            let lam = if sum > 0.0 { sc.lambda[r] / sum } else { 1.0 / nr as f64 };
            let a = sc.avail[r] as f64;
            // A task's price for this robot, less its zones' charge for the work.
            let tb = &self.robots[r];
            let zo = &self.zone_of[r];
            // What each task done costs the robot in failed arrivals, when counted.
            let fail = if sc.expected { self.fail[r] } else { 0.0 };
            let price = |lt: usize, mu: f64| {
                let w = tb.work[lt] as f64;
                let mu = mu - lam * fail;
                zo[lt].iter().fold(mu, |p, &z| p - norm(sc.lambda[nr + z as usize]) * w)
            };
            match &self.tables[r] {
                Some(tt) => {
                    let um = sc.mask[r];
                    let base = sc.end[r] << tt.k;
                    sc.bit_price.clear();
                    sc.bit_price.resize(tt.k, 0.0);
                    for &(lt, j) in &sc.rem[r] {
                        sc.bit_price[lt - 1] = price(lt, sc.mu[j as usize]);
                    }
                    if sc.psum.len() < 1 << tt.k {
                        sc.psum.resize(1 << tt.k, 0.0);
                    }
                    sc.psum[0] = 0.0;
                    let mut bv = lam * (a + tt.tour[base] as f64);
                    let mut bt = 0usize;
                    let mut t = um & um.wrapping_neg();
                    while t != 0 {
                        let low = t & t.wrapping_neg();
                        let p = sc.psum[t & (t - 1)] + sc.bit_price[low.trailing_zeros() as usize];
                        sc.psum[t] = p;
                        let v = lam * (a + tt.tour[base | t] as f64) - p;
                        if v < bv {
                            bv = v;
                            bt = t;
                        }
                        if t == um {
                            break;
                        }
                        t = (t.wrapping_sub(um)) & um;
                    }
                    val += bv;
                    sc.load.push(a + tt.tour[base | bt] as f64 + fail * bt.count_ones() as f64);
                    for &(lt, j) in &sc.rem[r] {
                        if bt >> (lt - 1) & 1 == 1 {
                            sc.cover[j as usize] += 1;
                            for &z in &zo[lt] {
                                sc.zload[z as usize] += tb.work[lt] as f64;
                            }
                        }
                    }
                }
                None => {
                    let k = sc.lin_k[r];
                    let mut bv = lam * (a + k);
                    let mut load = a + k;
                    for (i, &(lt, j)) in sc.rem[r].iter().enumerate() {
                        let c = sc.lin_c[r][i];
                        let v = lam * c - price(lt, sc.mu[j as usize]);
                        if v < 0.0 {
                            bv += v;
                            load += c + fail;
                            sc.cover[j as usize] += 1;
                            for &z in &zo[lt] {
                                sc.zload[z as usize] += tb.work[lt] as f64;
                            }
                        }
                    }
                    val += bv;
                    sc.load.push(load);
                }
            }
        }
        sc.load.extend_from_slice(&sc.zload);
        val
    }

    fn task_of(&self, aut: &Automaton, r: usize, l: usize) -> Option<usize> {
        aut.spec().robots[r].task_at(l as u16)
    }
}

/// Conflict zones of `aut`: from each (robot, task) pair, heaviest work first, the
/// pairs compatible with all chosen so far (the same robot, the same task, or
/// conflicting while both stand), greedily, heaviest first; kept when they hold two
/// robots and two tasks, once each, at most [`MAX_ZONES`].
fn find_zones(
    aut: &Automaton,
    robots: &[RobotTab],
    capable: &[Vec<(usize, usize)>],
) -> (Vec<Zone>, Vec<Vec<Vec<u32>>>) {
    use crate::model::spec::Motion;
    let spec = aut.spec();
    let mut zone_of: Vec<Vec<Vec<u32>>> = robots.iter().map(|r| vec![Vec::new(); r.l]).collect();
    if spec.conflicts.is_empty() {
        return (Vec::new(), zone_of);
    }
    // (work, robot, local location, task), heaviest first.
    let mut pairs: Vec<(u64, usize, usize, usize)> = Vec::new();
    for (t, c) in capable.iter().enumerate() {
        for &(r, l) in c {
            pairs.push((robots[r].work[l], r, l, t));
        }
    }
    pairs.sort_by_key(|&(w, r, l, _)| (std::cmp::Reverse(w), r, l));
    let stand = |r: usize, l: usize| Motion { robot: r, from: l as u16, to: l as u16 };
    let compatible = |p: &(u64, usize, usize, usize), q: &(u64, usize, usize, usize)| {
        p.1 == q.1 || p.3 == q.3 || spec.conflicts.contains(stand(p.1, p.2), stand(q.1, q.2))
    };
    let mut zones: Vec<(u64, Zone)> = Vec::new();
    let mut seen: std::collections::HashSet<Vec<(usize, usize)>> = Default::default();
    for (i, seed) in pairs.iter().enumerate().take(400) {
        let cands: Vec<usize> =
            (0..pairs.len()).filter(|&j| j != i && compatible(seed, &pairs[j])).collect();
        let mut z = vec![i];
        for j in cands {
            if z.iter().all(|&k| compatible(&pairs[k], &pairs[j])) {
                z.push(j);
            }
        }
        let mut robots_in: Vec<usize> = z.iter().map(|&k| pairs[k].1).collect();
        robots_in.sort_unstable();
        robots_in.dedup();
        let mut tasks_in: Vec<usize> = z.iter().map(|&k| pairs[k].3).collect();
        tasks_in.sort_unstable();
        tasks_in.dedup();
        if robots_in.len() < 2 || tasks_in.len() < 2 {
            continue;
        }
        let mut key: Vec<(usize, usize)> = z.iter().map(|&k| (pairs[k].1, pairs[k].2)).collect();
        key.sort_unstable();
        if !seen.insert(key.clone()) {
            continue;
        }
        let whole: Vec<usize> = tasks_in
            .iter()
            .copied()
            .filter(|&t| capable[t].iter().all(|&(r, l)| key.binary_search(&(r, l)).is_ok()))
            .collect();
        // Weight: the least work the zone must hold (its whole tasks).
        let weight: u64 = whole
            .iter()
            .map(|&t| capable[t].iter().map(|&(r, l)| robots[r].work[l]).min().unwrap_or(0))
            .sum();
        zones.push((weight, Zone { pairs: key, whole }));
    }
    zones.sort_by_key(|(w, z)| (std::cmp::Reverse(*w), z.pairs.clone()));
    zones.truncate(MAX_ZONES);
    let zones: Vec<Zone> = zones.into_iter().map(|x| x.1).collect();
    for (zi, z) in zones.iter().enumerate() {
        for &(r, l) in &z.pairs {
            zone_of[r][l].push(zi as u32);
        }
    }
    (zones, zone_of)
}

/// For a robot interrupted with probability `p` (figures `tb`): the expected cost of
/// its interrupted arrivals at a task per successful arrival, `p / (1 - p) · repair`
/// (0 when `p` is 0 or 1).
///
/// An interrupted arrival at `t` costs the robot its repair beyond the tour through the
/// tasks it does. Its way home and on is left out: after the robot's last success it
/// may be no detour at all (`t` on its way home), and moves are shortest moves, so the
/// tour through the successes alone is never longer than the way it took.
fn failure_cost(p: f64, tb: &RobotTab) -> f64 {
    if p > 0.0 && p < 1.0 { p / (1.0 - p) * tb.repair as f64 } else { 0.0 }
}

/// Euclidean projection onto the probability simplex.
pub(crate) fn project_simplex(x: &mut [f64]) {
    let mut u: Vec<f64> = x.to_vec();
    u.sort_unstable_by(|a, b| b.total_cmp(a));
    let mut cum = 0.0;
    let mut theta = 0.0;
    for (i, &ui) in u.iter().enumerate() {
        cum += ui;
        let t = (cum - 1.0) / (i + 1) as f64;
        if ui - t > 0.0 {
            theta = t;
        }
    }
    for v in x.iter_mut() {
        *v = (*v - theta).max(0.0);
    }
}
