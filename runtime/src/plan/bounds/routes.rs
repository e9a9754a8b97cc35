//! The route bound: a lower bound on the remaining cycle time that sees each robot's
//! whole tour, not just one move per task.
//!
//! Relaxation: forget conflicts and dependencies; keep that every task not yet done
//! (nor being done) must be done by one robot that reaches it, that a robot does its
//! tasks one after another, moving between them, and that it must end at home. In that
//! relaxed cell the remaining time is the least, over all ways of sharing the remaining
//! tasks out among the robots, of the longest robot tour:
//!
//! ```text
//! h = min over partitions (T_r) of R:  max over r of  avail_r + tour_r(end_r, T_r)
//! ```
//!
//! where `avail_r` is when robot `r` finishes its current job, `end_r` where it will
//! then stand, and `tour_r(e, T)` the least time to go from `e` through every task of
//! `T` (working at each) and home, with move times closed under the triangle
//! inequality ([`crate::model::spec::RobotSpec::shortest_move_ticks`]). Any real schedule gives such a
//! partition and each robot's real finish is at least its relaxed tour, so `h` is
//! admissible.
//!
//! * `tour_r` is tabulated once per robot by Held–Karp over subsets of its reach set
//!   (`2^k · k²` work and `(k + 1) · 2^k` entries for a reach set of `k` tasks), only
//!   when every reach set has at most [`super::tables::MAX_REACH`] tasks.
//! * The partition is a subset dynamic programme over the remaining tasks, robot by
//!   robot (`min over T ⊆ S ∩ reach_r of max(F(S \ T), g_r(T))`), about
//!   `2^(m - k) · 3^k` steps per robot for `m` remaining tasks. Where that would
//!   exceed the budget ([`MAX_STEPS`] in the search, [`ROOT_STEPS`] for one-off
//!   evaluations) or `m` exceeds [`MAX_REMAINING`], the programme runs over
//!   the remaining tasks with the most work only: a bound for fewer tasks is still a
//!   bound, since a tour through more tasks is never shorter.
//!
//! Written by hand: it is a small, hot, table-driven loop that no general solver
//! would run as fast.

use super::robots::release;
use super::tables::{INF, RobotTours, tour_tables};
use crate::model::automaton::{Automaton, State};
use std::sync::Arc;

/// Most remaining tasks the partition is computed over.
pub const MAX_REMAINING: usize = 14;

/// Budget of inner steps of one evaluation in the search (a fraction of a
/// millisecond).
pub const MAX_STEPS: f64 = 100_000.0;

/// Budget of inner steps for a one-off evaluation (the start state: tenths of a
/// second at most).
pub const ROOT_STEPS: f64 = 20_000_000.0;

/// The route bound's tables for one automaton, and its scratch space.
pub struct RouteBound {
    robots: Arc<[Option<RobotTours>]>,
    /// Per global task, per robot: the local bit index in that robot's reach set.
    local_bit: Vec<Vec<Option<u8>>>,
    n_tasks: usize,
    /// Per task: the least work ticks of any robot that reaches it (which tasks to
    /// keep when the programme would be too large).
    min_work: Vec<u32>,
}

/// Scratch buffers for [`RouteBound::eval`] (reused between calls).
#[derive(Default)]
pub struct RouteScratch {
    elems: Vec<usize>,
    f: Vec<u32>,
    g: Vec<u32>,
    cost: Vec<u32>,
    local: Vec<u32>,
    committed: Vec<bool>,
    /// (remaining tasks it reaches, robot), ascending.
    order: Vec<(u32, usize)>,
    /// For the assignment bound ([`crate::plan::bounds::assign`]), which the search's
    /// strong bound evaluates with the route bound.
    pub(crate) assign: super::assign::AssignScratch,
    /// For the tour relaxation ([`crate::plan::bounds::tours`]).
    pub(crate) tours: super::tours::TourScratch,
    /// For the partition bound ([`crate::plan::bounds::partition`]).
    pub(crate) partition: super::partition::PartitionScratch,
    /// The last [`RouteBound::eval`] ran its programme over every remaining task (so
    /// its value is the exact optimum of the relaxation, which the Lagrangian
    /// relaxations of [`crate::plan::bounds`] without conflicts cannot exceed).
    pub(crate) complete: bool,
}

impl RouteBound {
    /// `None` when some reach set is larger than [`super::tables::MAX_REACH`].
    pub fn new(aut: &Automaton) -> Option<RouteBound> {
        RouteBound::with_tables(aut, tour_tables(aut))
    }

    /// The bound over the tables of [`tour_tables`]; `None` when a robot has none.
    pub(crate) fn with_tables(
        aut: &Automaton,
        robots: Arc<[Option<RobotTours>]>,
    ) -> Option<RouteBound> {
        let spec = aut.spec();
        if robots.iter().any(|r| r.is_none()) {
            return None;
        }
        let n = spec.tasks.len();
        let mut local_bit = vec![vec![None; spec.robots.len()]; n];
        for (ri, r) in spec.robots.iter().enumerate() {
            for (i, &t) in r.reach.iter().enumerate() {
                local_bit[t][ri] = Some(i as u8);
            }
        }
        let mut min_work = vec![u32::MAX; n];
        for r in &spec.robots {
            for (i, &t) in r.reach.iter().enumerate() {
                min_work[t] = min_work[t].min(r.work_ticks[i]);
            }
        }
        Some(RouteBound { robots, local_bit, n_tasks: n, min_work })
    }

    /// About how many inner steps the programme over `elems` takes: per robot but the
    /// one with the most of them, `2^(m - u) · 3^u` for the `u` of them it reaches.
    /// `order` is [`RouteBound::order_by_reach`] of `elems`.
    fn steps(elems: &[usize], order: &[(u32, usize)]) -> f64 {
        let m = elems.len() as i32;
        let rest = &order[..order.len().saturating_sub(1)];
        rest.iter().map(|&(u, _)| 2f64.powi(m - u as i32) * 3f64.powi(u as i32)).sum()
    }

    /// The robots in increasing order of how many of `elems` they reach, into `order`.
    fn order_by_reach(&self, elems: &[usize], order: &mut Vec<(u32, usize)>) {
        order.clear();
        order.extend((0..self.robots.len()).map(|r| {
            (elems.iter().filter(|&&t| self.local_bit[t][r].is_some()).count() as u32, r)
        }));
        order.sort_unstable();
    }

    /// The bound in ticks from `s` (`u64::MAX` when a remaining task is reached by no
    /// robot).
    ///
    /// A robot moving to a task whose arrival may or may not be interrupted counts as
    /// free on arrival, standing there, with the task open: its tour from there is no
    /// longer than working there and no longer than going home broken, being repaired
    /// and touring from home (the task then open again), since tours obey the triangle
    /// inequality. So the bound holds for every outcome, and on every path of a
    /// stochastic cell.
    pub fn eval(&self, aut: &Automaton, s: &State, sc: &mut RouteScratch, max_steps: f64) -> u64 {
        let nr = self.robots.len();
        sc.complete = false;
        // Per robot: when it is free and where it then stands.
        let mut avail = [0u32; 64];
        let mut end = [0usize; 64];
        if nr > avail.len() {
            return 0;
        }
        sc.elems.clear();
        sc.committed.clear();
        sc.committed.resize(self.n_tasks, false);
        for r in 0..nr {
            let Some(tb) = &self.robots[r] else { return 0 };
            let (a, e, task) = release(
                aut,
                s,
                r,
                |l| tb.work[l] as u64,
                |l| tb.to_home[l] as u64,
                tb.repair as u64,
                tb.chancy,
            );
            avail[r] = a.min(INF as u64) as u32;
            end[r] = e;
            if let Some(t) = task {
                sc.committed[t] = true;
            }
        }
        for t in 0..self.n_tasks {
            if !s.is_done(t) && !sc.committed[t] {
                sc.elems.push(t);
            }
        }
        // Every remaining task must be reachable by someone.
        for &t in &sc.elems {
            if self.local_bit[t].iter().all(|b| b.is_none()) {
                return u64::MAX;
            }
        }
        self.order_by_reach(&sc.elems, &mut sc.order);
        sc.complete = true;
        if sc.elems.len() > MAX_REMAINING || Self::steps(&sc.elems, &sc.order) > max_steps {
            sc.complete = false;
            // Keep the tasks with the most work (ties: lower index).
            let mw = &self.min_work;
            sc.elems.sort_by_key(|&t| (std::cmp::Reverse(mw[t]), t));
            sc.elems.truncate(MAX_REMAINING);
            loop {
                self.order_by_reach(&sc.elems, &mut sc.order);
                if sc.elems.len() <= 1 || Self::steps(&sc.elems, &sc.order) <= max_steps {
                    break;
                }
                sc.elems.pop();
            }
            sc.elems.sort_unstable();
        }
        let m = sc.elems.len();
        let full = 1usize << m;
        // Robots in increasing order of how many remaining tasks they reach (`order`,
        // unchanged by sorting `elems` back); the last one is evaluated at the whole
        // set only.
        sc.f.clear();
        sc.f.resize(full, INF);
        sc.g.clear();
        sc.g.resize(full, INF);
        sc.cost.clear();
        sc.cost.resize(full, INF);
        sc.local.clear();
        sc.local.resize(full, 0);
        let Some(last) = sc.order.len().checked_sub(1) else {
            return 0; // no robots
        };
        for (pos, &(_, r)) in sc.order.iter().enumerate() {
            let Some(tb) = &self.robots[r] else { return 0 };
            // The remaining tasks this robot reaches (as bits of `elems`), and the
            // cost of each subset of them: avail + tour from its end location.
            let mut umask = 0usize;
            for (i, &t) in sc.elems.iter().enumerate() {
                if let Some(b) = self.local_bit[t][r] {
                    umask |= 1 << i;
                    sc.local[1 << i] = 1 << b;
                }
            }
            let base = end[r] << tb.k;
            let av = avail[r];
            // Subsets of umask in increasing order (Gray-free: T = (T - umask) & umask).
            let mut t = 0usize;
            loop {
                if t != 0 {
                    let low = t & t.wrapping_neg();
                    sc.local[t] = sc.local[t & (t - 1)] | sc.local[low];
                }
                sc.cost[t] = av.saturating_add(tb.tour[base | sc.local[t] as usize]).min(INF);
                if t == umask {
                    break;
                }
                t = (t.wrapping_sub(umask)) & umask;
            }
            if pos == 0 {
                // F(S) = cost(S) for S within reach, else unreachable.
                let mut t = 0usize;
                loop {
                    sc.f[t] = sc.cost[t];
                    if t == umask {
                        break;
                    }
                    t = (t.wrapping_sub(umask)) & umask;
                }
                if last == 0 {
                    return sc.f[full - 1] as u64;
                }
                continue;
            }
            let best_for = |s_set: usize, f: &[u32], cost: &[u32]| -> u32 {
                let avail_set = s_set & umask;
                let mut best = f[s_set].max(cost[0]);
                let mut t = avail_set;
                while t != 0 {
                    let v = f[s_set ^ t].max(cost[t]);
                    if v < best {
                        best = v;
                    }
                    t = (t - 1) & avail_set;
                }
                best
            };
            if pos == last {
                return best_for(full - 1, &sc.f, &sc.cost) as u64;
            }
            for s_set in 0..full {
                sc.g[s_set] = best_for(s_set, &sc.f, &sc.cost);
            }
            std::mem::swap(&mut sc.f, &mut sc.g);
        }
        0
    }
}
