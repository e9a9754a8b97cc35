//! The partition bound: the exact optimum of the route relaxation over every
//! remaining task, where [`crate::plan::bounds::routes`] must drop tasks past a few dozen and the
//! Lagrangian relaxation of [`crate::plan::bounds::tours`] stops at its dual.
//!
//! # The relaxation
//! As in [`crate::plan::bounds::routes`], with `a_r` when robot `r` is next free, `e_r` where it then
//! stands and `U` the remaining tasks (neither done nor committed), every run from the
//! state takes at least
//!
//! ```text
//! C* = min over partitions (T_r) of U, T_r ⊆ U_r, of  max over r of  a_r + tour_r(e_r, T_r),
//! ```
//!
//! `tour_r(e, T)` the least time from `e` through the tasks of `T` (moves and work) and
//! home, from the robot's Held–Karp table. This module computes `C*` exactly.
//!
//! # Counting covers
//! For a cycle time `C`, let `D_r = {T ⊆ U_r : a_r + tour_r(e_r, T) <= C}`. Tours obey
//! the triangle inequality (shortest moves, work never negative), so dropping a task
//! from a tour never makes it longer: `D_r` is closed under subsets, and some partition
//! meets `C` exactly when some choice `S_r ∈ D_r` covers `U` (drop the tasks covered
//! twice). The number of such choices is, by inclusion–exclusion over the tasks left
//! uncovered,
//!
//! ```text
//! N(C) = Σ over X ⊆ U of (-1)^|U \ X| · Π over r of z_r(X ∩ U_r),   z_r(Y) = #{S ∈ D_r : S ⊆ Y},
//! ```
//!
//! and `C* = min {C : N(C) > 0}`, found by bisection (`N` grows with `C`).
//!
//! * `z_r` is the zeta transform of `D_r`'s indicator over the subsets of `U_r`
//!   (`|U_r| 2^|U_r|` steps).
//! * The sum over `X` is taken by eliminating the tasks robot by robot (variable
//!   elimination): after some robots, a table over the subsets of the tasks they share
//!   with the robots still to come holds the partial sums. Reach sets are local (a
//!   robot reaches the tasks near it), so these separators stay small: at most 19
//!   tasks for a generated 10 × 40 line, where the sum has `2^40` terms. The order is
//!   chosen greedily to keep the largest table small.
//! * `N(C)` is at most `Π |D_r|`. It is computed modulo `2^128` (wrapping integer
//!   arithmetic) and, when that product is not below `2^128`, also modulo the primes
//!   `2^61 - 1` and `2^31 - 1`; the moduli are coprime, so `N(C) = 0` exactly when
//!   every residue is zero as long as `Π |D_r|` is below their product. Beyond that
//!   the bound is not computed at all (never guessed).
//!
//! Interruptions: `a_r`, `e_r` and the committed tasks come from
//! [`super::robots::release`], as for the route bound, so the bound holds on every
//! path. Dependencies and conflicts are relaxed away, so `C*` is a bound on them too.

use super::ring::{Mersenne, Ring, Wrap128};
use super::robots::{RobotTab, release_all};
use super::tables::{RobotTours, tour_tables};
use crate::model::automaton::{Automaton, State};
use std::sync::Arc;

/// The partition bound's tables for one automaton.
pub struct PartitionBound {
    /// Per robot: its tour table (`None`: past [`super::tables::MAX_REACH`], so its
    /// tours are computed per evaluation, see [`MAX_LOCAL`]).
    tables: Arc<[Option<RobotTours>]>,
    /// What robots without a table have their tours computed from.
    robots: Vec<RobotTab>,
    /// Per task: `(robot, local bit)` of each robot that reaches it.
    capable: Vec<Vec<(usize, usize)>>,
    /// [`MAX_LOCAL`] (less in tests).
    max_local: usize,
}

/// A robot without a table computes its tours exactly over at most this many of its
/// remaining tasks, the ones with the most work; each further task counts its work
/// alone. That is a lower bound on the tour: leaving a task's location out of a tour
/// and going straight on is no longer (shortest moves obey the triangle inequality).
/// `2^20 · 20` entries of 4 bytes: 80 MiB while it runs.
pub const MAX_LOCAL: usize = 20;

/// Scratch space of [`PartitionBound::eval`], reused between calls.
#[derive(Default)]
pub struct PartitionScratch {
    /// Per robot: its remaining tasks as `(local bit, slot)`.
    rem: Vec<Vec<(usize, usize)>>,
    avail: Vec<u64>,
    end: Vec<usize>,
    committed: Vec<bool>,
    /// How many tasks remain (the slots of `rem`).
    m: usize,
    /// Per robot: its tour time `a_r + tour` for each subset of its remaining tasks
    /// (bit `i` = its `i`-th remaining task), and the zeta transform at one `C`.
    load: Vec<Vec<u64>>,
    zeta: Vec<Vec<u64>>,
    /// Held–Karp scratch of a robot without a table: per subset of its chosen tasks
    /// and last task, the least time from where it stands.
    hk: Vec<u32>,
    tour: Vec<u64>,
    /// Work done (table entries) since the scratch was made.
    spent: f64,
    t_in: Vec<u128>,
    t_out: Vec<u128>,
}

/// Most tasks one table of the elimination may range over (`2^24` entries of 16
/// bytes: 256 MiB at most).
pub const MAX_SCOPE: usize = 24;

/// The most bytes an evaluation may hold ([`PartitionBound::bytes`]); past it the
/// bound is not computed.
pub const MAX_BYTES: f64 = 768.0 * 1024.0 * 1024.0;

/// Work budget of a one-off evaluation: table entries visited over the whole
/// search for `C*` (a few seconds at most).
pub const ROOT_WORK: f64 = 2_000_000_000.0;

/// The most `j` for which [`PartitionBound::expected`] computes `Z_r(j)`.
pub const EXPECTED_DEPTH: usize = 16;

/// One step of the elimination: robot `robot` joins, the tasks of `scope` are in
/// play (the separator so far first, in its order), those of `keep` go on.
struct Step {
    robot: usize,
    /// Slots in scope; the first `sep_in` are the incoming separator.
    scope: Vec<usize>,
    sep_in: usize,
    /// Per position of the robot's remaining tasks: its position in `scope`.
    robot_pos: Vec<usize>,
    /// Positions in `scope` kept in the outgoing separator (in order).
    keep_pos: Vec<usize>,
    /// Mask over `scope` of the positions eliminated here.
    elim: u64,
}

impl PartitionBound {
    /// `None` when the cell has no robots.
    pub fn new(aut: &Automaton) -> Option<PartitionBound> {
        PartitionBound::with_tables(aut, tour_tables(aut))
    }

    /// Over the tables of [`super::tables::tour_tables`].
    pub(crate) fn with_tables(
        aut: &Automaton,
        tables: Arc<[Option<RobotTours>]>,
    ) -> Option<PartitionBound> {
        if tables.is_empty() {
            return None;
        }
        let spec = aut.spec();
        let mut capable = vec![Vec::new(); spec.tasks.len()];
        for (ri, r) in spec.robots.iter().enumerate() {
            for (k, &t) in r.reach.iter().enumerate() {
                capable[t].push((ri, k));
            }
        }
        let robots = spec.robots.iter().map(RobotTab::new).collect();
        Some(PartitionBound { tables, robots, capable, max_local: MAX_LOCAL })
    }

    /// `C*` in ticks from `s` (`u64::MAX` when a remaining task is reached by no
    /// robot), or `None` when its work would exceed `max_work` table entries, a table
    /// would range over more than [`MAX_SCOPE`] tasks, or the count could outgrow its
    /// moduli.
    pub fn eval(
        &self,
        aut: &Automaton,
        s: &State,
        sc: &mut PartitionScratch,
        max_work: f64,
    ) -> Option<u64> {
        self.eval_from(aut, s, sc, max_work, 0)
    }

    /// [`PartitionBound::eval`] given `floor`, a value known not to exceed `C*` (such
    /// as the route bound): the search for `C*` then starts there and gallops up,
    /// which costs a few counts where `floor` is close.
    pub fn eval_from(
        &self,
        aut: &Automaton,
        s: &State,
        sc: &mut PartitionScratch,
        max_work: f64,
        floor: u64,
    ) -> Option<u64> {
        self.eval_impl(aut, s, sc, max_work, floor, None)
    }

    /// `C*` with `penalty = (r, j, x)`: robot `r`'s tour costs `x` more when it does
    /// at least `j` tasks (see [`PartitionBound::expected`]).
    fn eval_impl(
        &self,
        aut: &Automaton,
        s: &State,
        sc: &mut PartitionScratch,
        max_work: f64,
        floor: u64,
        penalty: Option<(usize, usize, u64)>,
    ) -> Option<u64> {
        let nr = self.tables.len();
        let n = self.capable.len();
        // (Each robot's way home is in its tour from where it stands: the bound's
        // floor comes from the loads below.)
        release_all(aut, s, &self.robots, &mut sc.avail, &mut sc.end, &mut sc.committed);
        sc.rem.resize_with(nr, Vec::new);
        sc.rem.iter_mut().for_each(Vec::clear);
        let mut m = 0;
        for t in 0..n {
            if s.is_done(t) || sc.committed[t] {
                continue;
            }
            if self.capable[t].is_empty() {
                return Some(u64::MAX);
            }
            for &(r, b) in &self.capable[t] {
                sc.rem[r].push((b, m));
            }
            m += 1;
        }
        sc.m = m;
        let steps = if m == 0 { Vec::new() } else { self.plan(&sc.rem, m)? };
        let per_eval: f64 = steps.iter().map(|st| (1u64 << st.scope.len()) as f64).sum();
        if per_eval > max_work || Self::bytes(&sc.rem, &steps) > MAX_BYTES {
            return None;
        }
        // Per robot, per subset of its remaining tasks: a_r + tour. The least value
        // any partition can have: every robot gets home, every task is done by
        // someone; the greatest needed: every robot does all it reaches.
        let mut lo = 0u64;
        let mut hi = 0u64;
        let mut single = vec![u64::MAX; m];
        sc.load.resize_with(nr, Vec::new);
        let mut work = 0.0;
        for r in 0..nr {
            let rem = std::mem::take(&mut sc.rem[r]);
            if rem.len() > MAX_SCOPE {
                sc.rem[r] = rem;
                return None;
            }
            let a = sc.avail[r];
            let mut load = std::mem::take(&mut sc.load[r]);
            load.clear();
            load.resize(1 << rem.len(), 0);
            match &self.tables[r] {
                Some(tb) => {
                    let base = sc.end[r] << tb.k;
                    let mut local = 0usize;
                    for (i, v) in load.iter_mut().enumerate() {
                        if i > 0 {
                            // The local mask of subset `i`: that of `i` without its
                            // lowest bit, and that bit.
                            let low = i.trailing_zeros() as usize;
                            local = sub_local(i & (i - 1), &rem) | 1 << rem[low].0;
                        }
                        *v = a.saturating_add(tb.tour[base | local] as u64);
                    }
                }
                None => match self.local_tours(r, sc.end[r], &rem, a, &mut load, sc, max_work) {
                    Some(w) => {
                        work += w;
                        sc.spent += w;
                    }
                    None => {
                        sc.rem[r] = rem;
                        return None;
                    }
                },
            }
            if let Some((pr, j, x)) = penalty {
                if pr == r {
                    for (i, v) in load.iter_mut().enumerate() {
                        if i.count_ones() as usize >= j {
                            *v = v.saturating_add(x);
                        }
                    }
                }
            }
            lo = lo.max(load[0]);
            hi = hi.max(*load.last().unwrap_or(&0));
            for (i, &(_, j)) in rem.iter().enumerate() {
                single[j] = single[j].min(load[1 << i]);
            }
            sc.load[r] = load;
            sc.rem[r] = rem;
        }
        if m == 0 {
            return Some(lo);
        }
        lo = lo.max(single.iter().copied().max().unwrap_or(0));
        if lo >= hi {
            return Some(lo);
        }
        let gallop = floor > lo;
        lo = lo.max(floor);
        if lo >= hi {
            return Some(lo);
        }
        let evals = (64 - (hi - lo).leading_zeros()) as f64 * if gallop { 2.0 } else { 1.0 };
        if work + per_eval * evals * 1.5 > max_work {
            return None;
        }
        if gallop {
            // Up from the floor in steps 1, 2, 4, ... until a count is positive.
            let mut step = 1;
            while lo < hi {
                let c = lo.saturating_add(step - 1).min(hi);
                if c == hi {
                    break;
                }
                if self.feasible(&steps, sc, c)? {
                    hi = c;
                    break;
                }
                lo = c + 1;
                step *= 2;
            }
        }
        // Bisection: `hi` is feasible (every robot does all it reaches, or a count
        // was positive), `lo - 1` not.
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            if self.feasible(&steps, sc, mid)? {
                hi = mid;
            } else {
                lo = mid + 1;
            }
        }
        Some(lo)
    }

    /// A lower bound in ticks on the expected cycle time of every policy from the
    /// start state, `every_run` a bound on every run's cycle time (such as the best
    /// case), or `None` where `C*` itself is beyond `max_work`.
    ///
    /// Couple each robot's arrivals at tasks with a sequence of coins drawn in
    /// advance, its `k`-th arrival interrupted when its `k`-th coin shows it (each
    /// with the robot's probability `p_r`, independently: that is the cell's law,
    /// whatever the policy). Let `f_r` be the index of robot `r`'s first interrupted
    /// arrival, geometric with `P(f_r >= j) = (1 - p_r)^(j - 1)`. A robot that does
    /// the tasks `T_r` arrives successfully `|T_r|` times, so when `|T_r| >= f_r` one
    /// of its arrivals before the last success was interrupted, and that costs it at
    /// least its repair and its detour: from `t` it went home, was repaired and went
    /// on to its next task `t'`, where its tour over `T_r` goes from the task before
    /// `t` to `t'` directly, which is no longer than by `t` (shortest moves obey the
    /// triangle inequality), so the run's way is longer by at least
    /// `d(t, home) + d(home, t') - d(t, t')` ([`PartitionBound::detour`], the least
    /// over `t`, `t'`). So every run takes at least
    /// `Z(f) = min over partitions of max over r of tour_r(T_r) + x_r [|T_r| >= f_r]`,
    /// `x_r` the repair and the detour,
    /// which only falls as any `f_s` grows; hence `Z(f) >= Z_r(f_r)`, the same with
    /// every other robot never interrupted, for every `r`, and
    ///
    /// ```text
    /// E[cycle] >= E[max(every_run, max over r of Z_r(f_r))]
    ///           = B + Σ over z >= B of (1 - Π over r of P(Z_r(f_r) <= z)),   B = max(every_run, C*),
    /// ```
    ///
    /// the `f_r` being independent. `Z_r(j)` falls to `C*` as `j` grows and is
    /// computed for `j = 1, 2, ...` until it does (at most [`EXPECTED_DEPTH`]; past
    /// that, or once `max_work` is spent in all, it is taken as `C*`, which is below
    /// it).
    pub fn expected(&self, aut: &Automaton, every_run: u64, max_work: f64) -> Option<f64> {
        let spec = aut.spec();
        let s = aut.initial();
        let mut sc = PartitionScratch::default();
        let c_star = self.eval(aut, &s, &mut sc, max_work)?;
        if c_star == u64::MAX {
            return None;
        }
        let base = every_run.max(c_star);
        // Per chancy robot: p and Z_r(1), Z_r(2), ... (non-increasing, to C*).
        let mut curves: Vec<(f64, Vec<u64>)> = Vec::new();
        for (r, rs) in spec.robots.iter().enumerate() {
            let p = rs.interrupt;
            if p <= 0.0 || p >= 1.0 || rs.reach.is_empty() {
                continue;
            }
            let x = self.robots[r].repair + self.detour(r);
            let mut z = Vec::new();
            for j in 1..=rs.reach.len().min(EXPECTED_DEPTH) {
                if sc.spent > max_work {
                    break; // Z_r(j) >= C*, which the sum then takes
                }
                let v = self
                    .eval_impl(aut, &s, &mut sc, max_work, c_star, Some((r, j, x)))
                    .unwrap_or(c_star);
                let v = z.last().map_or(v, |&prev: &u64| v.min(prev));
                if v <= c_star {
                    break;
                }
                z.push(v);
            }
            curves.push((p, z));
        }
        // P(Z_r(f_r) <= z) = P(f_r >= j) for the least j with Z_r(j) <= z.
        let top = curves.iter().filter_map(|(_, z)| z.first().copied()).max().unwrap_or(0);
        let mut e = base as f64;
        for zt in base..top {
            let mut all_below = 1.0;
            for (p, z) in &curves {
                let j = 1 + z.iter().take_while(|&&v| v > zt).count();
                all_below *= (1.0 - p).powi(j as i32 - 1);
            }
            e += 1.0 - all_below;
        }
        Some(e)
    }

    /// The least detour of robot `r` through home between two tasks: the least of
    /// `d(t, home) + d(home, t') - d(t, t')` over tasks `t`, `t'` it reaches (`t = t'`
    /// included), what an interrupted arrival at `t` adds to its way on to `t'`
    /// besides the repair.
    fn detour(&self, r: usize) -> u64 {
        let tb = &self.robots[r];
        let (d, l) = (&tb.d, tb.l);
        let mut best = u64::MAX;
        for t in 1..l {
            for u in 1..l {
                let v = (d[t * l] + d[u]).saturating_sub(d[t * l + u]);
                best = best.min(v);
            }
        }
        if best == u64::MAX { 0 } else { best }
    }

    /// The bytes an evaluation holds: per robot its loads and zeta table, the two
    /// largest tables of the elimination, and a Held–Karp table of a robot without
    /// one.
    fn bytes(rem: &[Vec<(usize, usize)>], steps: &[Step]) -> f64 {
        // Loads and zeta (16 bytes a subset), and the transient masks of a robot
        // without a table (16 more).
        let per_robot: f64 = rem.iter().map(|v| 32.0 * (1u64 << v.len()) as f64).sum();
        let widest = steps.iter().map(|st| st.keep_pos.len().max(st.sep_in)).max().unwrap_or(0);
        let hk = 4.0 * (MAX_LOCAL << MAX_LOCAL) as f64 + 24.0 * (1u64 << MAX_LOCAL) as f64;
        per_robot + 2.0 * 16.0 * (1u64 << widest) as f64 + hk
    }

    /// Robot `r` without a table, standing at `e` and free at `a`: into `load`, for
    /// every subset of its remaining tasks `rem`, `a` plus a lower bound on its tour
    /// (exact over the [`MAX_LOCAL`] heaviest, the others' work added). Returns the
    /// work spent; `None` (nothing spent) when that would exceed `max_work`.
    #[allow(clippy::too_many_arguments)]
    fn local_tours(
        &self,
        r: usize,
        e: usize,
        rem: &[(usize, usize)],
        a: u64,
        load: &mut [u64],
        sc: &mut PartitionScratch,
        max_work: f64,
    ) -> Option<f64> {
        let tb = &self.robots[r];
        let (d, l) = (&tb.d, tb.l);
        // The chosen tasks: positions in `rem`, the most work first (ties: order).
        let mut pos: Vec<usize> = (0..rem.len()).collect();
        pos.sort_by_key(|&i| (std::cmp::Reverse(tb.work[rem[i].0 + 1]), i));
        pos.truncate(self.max_local);
        pos.sort_unstable();
        let k = pos.len();
        let work = ((1u64 << k) * (k * k + 1) as u64) as f64 + (1u64 << rem.len()) as f64;
        if work > max_work {
            return None;
        }
        let loc: Vec<usize> = pos.iter().map(|&i| rem[i].0 + 1).collect();
        const UNSET: u32 = u32::MAX;
        // hk[mask * k + f]: from `e` through the tasks of `mask`, working each, the
        // last one `f`.
        let hk = &mut sc.hk;
        hk.clear();
        hk.resize(k << k, UNSET);
        let sat = |x: u64| x.min(UNSET as u64 - 1) as u32;
        for f in 0..k {
            hk[(1 << f) * k + f] = sat(d[e * l + loc[f]] + tb.work[loc[f]]);
        }
        for mask in 1usize..1 << k {
            for f in 0..k {
                let cur = hk[mask * k + f];
                if mask >> f & 1 == 0 || cur == UNSET {
                    continue;
                }
                let mut free = !mask & ((1 << k) - 1);
                while free != 0 {
                    let g = free.trailing_zeros() as usize;
                    free &= free - 1;
                    let v = sat(cur as u64 + d[loc[f] * l + loc[g]] + tb.work[loc[g]]);
                    let slot = &mut hk[(mask | 1 << g) * k + g];
                    if v < *slot {
                        *slot = v;
                    }
                }
            }
        }
        let tour = &mut sc.tour;
        tour.clear();
        tour.resize(1 << k, u64::MAX);
        tour[0] = d[e * l];
        for (mask, t) in tour.iter_mut().enumerate().skip(1) {
            let mut b = mask;
            while b != 0 {
                let f = b.trailing_zeros() as usize;
                b &= b - 1;
                let v = hk[mask * k + f];
                if v != UNSET {
                    *t = (*t).min(v as u64 + d[loc[f] * l]);
                }
            }
        }
        // Per position in `rem`: its bit among the chosen, or its work alone.
        let mut chosen = vec![None; rem.len()];
        for (b, &i) in pos.iter().enumerate() {
            chosen[i] = Some(b);
        }
        // load[i] from load[i without its lowest bit]: kept as (chosen mask, extra).
        let mut km = vec![0usize; 1 << rem.len()];
        let mut extra = vec![0u64; 1 << rem.len()];
        for i in 0..load.len() {
            if i > 0 {
                let low = i.trailing_zeros() as usize;
                let prev = i & (i - 1);
                km[i] = km[prev];
                extra[i] = extra[prev];
                match chosen[low] {
                    Some(b) => km[i] |= 1 << b,
                    None => extra[i] += tb.work[rem[low].0 + 1],
                }
            }
            load[i] = a.saturating_add(tour[km[i]]).saturating_add(extra[i]);
        }
        Some(work)
    }

    /// Whether some partition meets cycle time `c`: `N(c) > 0` (`None`: the count
    /// could outgrow the moduli).
    fn feasible(&self, steps: &[Step], sc: &mut PartitionScratch, c: u64) -> Option<bool> {
        sc.spent += steps.iter().map(|st| (1u64 << st.scope.len()) as f64).sum::<f64>();
        let Some(bits) = self.zeta_at(sc, c) else {
            return Some(false); // a robot cannot even get home in time
        };
        // The count is below 2^bits (with a margin for rounding).
        let bits = bits + 1.0;
        if self.count::<Wrap128>(steps, sc) != 0 {
            return Some(true);
        }
        if bits < 128.0 {
            return Some(false);
        }
        if self.count::<Mersenne<61>>(steps, sc) != 0 {
            return Some(true);
        }
        if bits < 128.0 + 60.0 {
            return Some(false);
        }
        if self.count::<Mersenne<31>>(steps, sc) != 0 {
            return Some(true);
        }
        if bits < 128.0 + 60.0 + 30.0 {
            return Some(false);
        }
        None
    }

    /// The zeta tables of every robot's sets that meet `c`, into `sc.zeta`, and the
    /// bits of `Π |D_r|`, a bound on the count (`None`: some robot meets `c` with no
    /// set at all, not even going home).
    fn zeta_at(&self, sc: &mut PartitionScratch, c: u64) -> Option<f64> {
        let nr = self.tables.len();
        sc.zeta.resize_with(nr, Vec::new);
        let mut bits = 0.0f64;
        for r in 0..nr {
            let load = &sc.load[r];
            let z = &mut sc.zeta[r];
            z.clear();
            z.extend(load.iter().map(|&v| (v <= c) as u64));
            if z[0] == 0 {
                return None;
            }
            let k = sc.rem[r].len();
            for b in 0..k {
                let bit = 1 << b;
                for i in 0..z.len() {
                    if i & bit != 0 {
                        z[i] += z[i ^ bit];
                    }
                }
            }
            bits += (*z.last().unwrap_or(&1) as f64).log2();
        }
        Some(bits)
    }

    /// `N(c)` in ring `R` (modulo `2^128`, or a Mersenne prime), over the zeta
    /// tables in `sc`: the elimination, robot by robot.
    fn count<R: Ring>(&self, steps: &[Step], sc: &mut PartitionScratch) -> u128 {
        let PartitionScratch { t_in, t_out, zeta, .. } = sc;
        t_in.clear();
        t_in.push(1);
        for st in steps {
            let z = &zeta[st.robot];
            let idx = Index::new(st);
            t_out.clear();
            t_out.resize(1 << st.keep_pos.len(), 0);
            let low = (1u64 << st.sep_in) - 1;
            for x in 0..1u64 << st.scope.len() {
                let v = t_in[(x & low) as usize];
                if v == 0 {
                    continue;
                }
                let (zi, oi) = idx.at(x);
                let mut p = R::mul(v, z[zi]);
                if (st.elim & !x).count_ones() & 1 == 1 {
                    p = R::neg(p);
                }
                t_out[oi] = R::add(t_out[oi], p);
            }
            std::mem::swap(t_in, t_out);
        }
        t_in[0]
    }

    /// The elimination order, robot by robot: greedily the robot whose joining
    /// leaves the smallest table, from each robot as the first; the order with the
    /// least work. `None` when a table would exceed [`MAX_SCOPE`] tasks or the tasks
    /// do not fit the masks.
    fn plan(&self, rem: &[Vec<(usize, usize)>], m: usize) -> Option<Vec<Step>> {
        if m > 128 || rem.len() > 128 {
            return None;
        }
        let nr = rem.len();
        let sets: Vec<u128> =
            rem.iter().map(|v| v.iter().fold(0u128, |acc, &(_, j)| acc | 1 << j)).collect();
        let active: Vec<usize> = (0..nr).filter(|&r| sets[r] != 0).collect();
        let mut best: Option<(f64, Vec<usize>)> = None;
        for &first in &active {
            let mut order = vec![first];
            let mut used = 1u128 << first;
            let mut seen = sets[first];
            let mut work = 2f64.powi(sets[first].count_ones() as i32);
            let mut widest = sets[first].count_ones();
            while order.len() < active.len() {
                let rest: u128 =
                    active.iter().filter(|&&r| used >> r & 1 == 0).fold(0, |acc, &r| acc | sets[r]);
                let sep = seen & rest;
                let (w, r) = active
                    .iter()
                    .filter(|&&r| used >> r & 1 == 0)
                    .map(|&r| ((sep | sets[r]).count_ones(), r))
                    .min()?;
                order.push(r);
                used |= 1 << r;
                seen |= sets[r];
                work += 2f64.powi(w as i32);
                widest = widest.max(w);
            }
            if widest as usize > MAX_SCOPE {
                continue;
            }
            if best.as_ref().is_none_or(|(bw, _)| work < *bw) {
                best = Some((work, order));
            }
        }
        let (_, order) = best?;
        // The steps, separators as ordered slot lists.
        let mut steps = Vec::with_capacity(order.len());
        let mut sep: Vec<usize> = Vec::new();
        for (i, &r) in order.iter().enumerate() {
            let rest: u128 = order[i + 1..].iter().fold(0, |acc, &q| acc | sets[q]);
            let mut scope = sep.clone();
            let sep_in = scope.len();
            for &(_, j) in &rem[r] {
                if !scope.contains(&j) {
                    scope.push(j);
                }
            }
            let robot_pos = rem[r]
                .iter()
                .map(|&(_, j)| scope.iter().position(|&x| x == j))
                .collect::<Option<Vec<_>>>()?;
            let keep_pos: Vec<usize> =
                (0..scope.len()).filter(|&p| rest >> scope[p] & 1 == 1).collect();
            let elim = (0..scope.len())
                .filter(|&p| rest >> scope[p] & 1 == 0)
                .fold(0u64, |acc, p| acc | 1 << p);
            sep = keep_pos.iter().map(|&p| scope[p]).collect();
            steps.push(Step { robot: r, scope, sep_in, robot_pos, keep_pos, elim });
        }
        // Every task lies in some robot's set (checked by the caller), so the last
        // separator is empty.
        debug_assert!(sep.is_empty());
        Some(steps)
    }
}

/// The local mask (bits of the robot's reach set) of subset `i` of its remaining
/// tasks `rem`.
fn sub_local(mut i: usize, rem: &[(usize, usize)]) -> usize {
    let mut local = 0;
    while i != 0 {
        local |= 1 << rem[i.trailing_zeros() as usize].0;
        i &= i - 1;
    }
    local
}

/// Byte-wise lookup tables from a subset of a step's scope to the index of the
/// robot's zeta table and of the outgoing separator's table.
struct Index {
    z: Vec<[u32; 256]>,
    o: Vec<[u32; 256]>,
}

impl Index {
    fn new(st: &Step) -> Index {
        let chunks = st.scope.len().div_ceil(8);
        let mut zpos = vec![u32::MAX; st.scope.len()];
        for (i, &p) in st.robot_pos.iter().enumerate() {
            zpos[p] = i as u32;
        }
        let mut opos = vec![u32::MAX; st.scope.len()];
        for (i, &p) in st.keep_pos.iter().enumerate() {
            opos[p] = i as u32;
        }
        let table = |pos: &[u32]| {
            (0..chunks)
                .map(|c| {
                    let mut t = [0u32; 256];
                    for (byte, e) in t.iter_mut().enumerate() {
                        for b in 0..8 {
                            let p = c * 8 + b;
                            if byte >> b & 1 == 1 && p < pos.len() && pos[p] != u32::MAX {
                                *e |= 1 << pos[p];
                            }
                        }
                    }
                    t
                })
                .collect::<Vec<_>>()
        };
        Index { z: table(&zpos), o: table(&opos) }
    }

    #[inline]
    fn at(&self, x: u64) -> (usize, usize) {
        let mut zi = 0u32;
        let mut oi = 0u32;
        for c in 0..self.z.len() {
            let byte = (x >> (8 * c) & 255) as usize;
            zi |= self.z[c][byte];
            oi |= self.o[c][byte];
        }
        (zi as usize, oi as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::automaton::tests::dense_cell;
    use crate::plan::bounds::routes::{RouteBound, RouteScratch};
    use rand::{Rng, SeedableRng};

    /// `C*` at the start state by brute force: every assignment of the tasks to
    /// robots that reach them.
    fn brute(aut: &Automaton) -> u64 {
        let spec = aut.spec();
        let tables = tour_tables(aut);
        let cap: Vec<Vec<(usize, usize)>> = (0..spec.tasks.len())
            .map(|t| {
                spec.robots
                    .iter()
                    .enumerate()
                    .filter_map(|(r, rs)| rs.reach.iter().position(|&x| x == t).map(|b| (r, b)))
                    .collect()
            })
            .collect();
        let mut best = u64::MAX;
        let mut choice = vec![0usize; cap.len()];
        loop {
            let mut masks = vec![0usize; spec.robots.len()];
            for (i, &c) in choice.iter().enumerate() {
                let (r, b) = cap[i][c];
                masks[r] |= 1 << b;
            }
            let v = (0..spec.robots.len())
                .map(|r| tables[r].as_ref().unwrap().tour[masks[r]] as u64)
                .max()
                .unwrap_or(0);
            best = best.min(v);
            let mut i = 0;
            loop {
                if i == choice.len() {
                    return best;
                }
                choice[i] += 1;
                if choice[i] < cap[i].len() {
                    break;
                }
                choice[i] = 0;
                i += 1;
            }
        }
    }

    /// At the start state of small random cells, the bound is the brute-force optimum
    /// of the relaxation.
    #[test]
    fn equals_brute_force_at_the_start() {
        for seed in 0..30u64 {
            let (robots, tasks) = (2 + seed as usize % 3, 6 + seed as usize % 4);
            let spec = dense_cell(seed, robots, tasks, 0.0);
            let aut = Automaton::new(&spec).unwrap();
            let pb = PartitionBound::new(&aut).unwrap();
            let v = pb.eval(&aut, &aut.initial(), &mut PartitionScratch::default(), 1e12);
            assert_eq!(v, Some(brute(&aut)), "seed {seed}");
        }
    }

    /// In states along random walks (interruptions included), the bound equals the
    /// route bound wherever that one's programme covered every remaining task (both
    /// are then the exact optimum of the same relaxation), and the bisection's work
    /// limit refuses rather than guesses.
    #[test]
    fn equals_the_complete_route_bound_along_walks() {
        let mut compared = 0;
        for seed in 0..12u64 {
            let spec = dense_cell(100 + seed, 3 + seed as usize % 2, 12, 0.02);
            let aut = Automaton::new(&spec).unwrap();
            let pb = PartitionBound::new(&aut).unwrap();
            let rb = RouteBound::new(&aut).unwrap();
            let (mut ps, mut rs) = (PartitionScratch::default(), RouteScratch::default());
            let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
            let mut s = aut.initial();
            let mut acts = Vec::new();
            for _ in 0..200 {
                let route = rb.eval(&aut, &s, &mut rs, 1e12);
                let part = pb.eval(&aut, &s, &mut ps, 1e12).unwrap();
                if rs.complete {
                    assert_eq!(part, route, "seed {seed}");
                    compared += 1;
                }
                assert!(pb.eval(&aut, &s, &mut ps, 0.0).is_none_or(|v| v == part));
                for floor in [0, part / 2, part.saturating_sub(3), part] {
                    let v = pb.eval_from(&aut, &s, &mut ps, 1e12, floor);
                    assert_eq!(v, Some(part), "seed {seed}, floor {floor}");
                }
                aut.allowed(&s, &mut acts);
                if acts.is_empty() || aut.cycle_completed(&s) {
                    break;
                }
                let a = acts[rng.random_range(0..acts.len())];
                aut.step(&mut s, a, &mut rng);
            }
        }
        assert!(compared > 500, "{compared}");
    }

    /// A robot's tours computed per evaluation (as for reach sets past the tables)
    /// equal its table's over at most [`MAX_LOCAL`] remaining tasks, and with fewer
    /// tasks kept exact the bound stays at or below the exact one.
    #[test]
    fn tours_without_tables_are_exact_or_below() {
        for seed in 0..16u64 {
            let spec = dense_cell(200 + seed, 2 + seed as usize % 3, 10 + seed as usize % 3, 0.0);
            let aut = Automaton::new(&spec).unwrap();
            let with = PartitionBound::new(&aut).unwrap();
            let none: Arc<[Option<RobotTours>]> = spec.robots.iter().map(|_| None).collect();
            let mut without = PartitionBound::with_tables(&aut, none).unwrap();
            let mut sc = PartitionScratch::default();
            let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
            let mut s = aut.initial();
            let mut acts = Vec::new();
            for _ in 0..60 {
                let exact = with.eval(&aut, &s, &mut sc, 1e12).unwrap();
                without.max_local = MAX_LOCAL;
                assert_eq!(without.eval(&aut, &s, &mut sc, 1e12), Some(exact), "seed {seed}");
                without.max_local = 4;
                let low = without.eval(&aut, &s, &mut sc, 1e12).unwrap();
                assert!(low <= exact, "seed {seed}: {low} > {exact}");
                aut.allowed(&s, &mut acts);
                if acts.is_empty() || aut.cycle_completed(&s) {
                    break;
                }
                let a = acts[rng.random_range(0..acts.len())];
                aut.step(&mut s, a, &mut rng);
            }
        }
    }

    /// The bound on every policy's mean is at or below the exact optimal policy's
    /// expected cycle time (the whole MDP solved), and above `C*` on some cells.
    #[test]
    fn expected_is_below_the_optimal_policy() {
        use crate::analysis::explore::{ExploreOptions, explore};
        let mut raised = 0;
        for seed in 0..24u64 {
            let mut spec =
                dense_cell(300 + seed, 2 + seed as usize % 2, 5 + seed as usize % 2, 0.0);
            for r in &mut spec.robots {
                r.interrupt = 0.2;
                r.repair_ticks = 6;
            }
            let aut = Automaton::new(&spec).unwrap();
            let Ok(space) = explore(&aut, &ExploreOptions { max_states: 300_000 }) else {
                continue;
            };
            let exact = space.min_expected_time().initial();
            let pb = PartitionBound::new(&aut).unwrap();
            let c = pb.eval(&aut, &aut.initial(), &mut PartitionScratch::default(), 1e12).unwrap();
            let e = pb.expected(&aut, 0, 1e12).unwrap();
            assert!(e >= c as f64);
            assert!(e <= exact + 1e-9, "seed {seed}: {e} > exact {exact}");
            raised += (e > c as f64 + 0.1) as usize;
        }
        assert!(raised >= 5, "{raised}");
    }

    /// The three rings give the same count: where it is below 2^128 (always on
    /// small cells), the Mersenne residues are the exact count's; and the count is
    /// zero below `C*` and positive at it.
    #[test]
    fn the_rings_agree() {
        let (mut zero, mut positive) = (0, 0);
        for seed in 0..8u64 {
            let spec = dense_cell(400 + seed, 3, 10, 0.0);
            let aut = Automaton::new(&spec).unwrap();
            let pb = PartitionBound::new(&aut).unwrap();
            let mut sc = PartitionScratch::default();
            let c_star = pb.eval(&aut, &aut.initial(), &mut sc, 1e12).unwrap();
            let m = sc.m;
            let steps = pb.plan(&sc.rem, m).unwrap();
            for c in c_star.saturating_sub(8)..c_star + 8 {
                if pb.zeta_at(&mut sc, c).is_none() {
                    continue;
                }
                let n = pb.count::<Wrap128>(&steps, &mut sc);
                assert_eq!(pb.count::<Mersenne<61>>(&steps, &mut sc), n % ((1 << 61) - 1));
                assert_eq!(pb.count::<Mersenne<31>>(&steps, &mut sc), n % ((1 << 31) - 1));
                assert_eq!(n > 0, c >= c_star, "seed {seed}, c {c}, C* {c_star}");
                zero += (n == 0) as usize;
                positive += (n > 0) as usize;
            }
        }
        assert!(zero > 10 && positive > 10, "{zero} {positive}");
    }
}
