//! The search's lower bounds on the remaining cycle time ([`Bound`]): cheap per-task
//! terms on every generated state, the route bound lazily on expansion, every bound of
//! [`crate::plan::bounds`] at the start state; and the bound on every policy's mean
//! from the best case ([`expected_lower_bound`]). All admissible on every path,
//! interruptions included.

use crate::model::automaton::{Automaton, State};
use crate::plan::bounds::assign::{AssignBound, ROOT_EFFORT};
use crate::plan::bounds::partition::PartitionBound;
use crate::plan::bounds::robots::release;
use crate::plan::bounds::routes::{RouteBound, RouteScratch};
use crate::plan::bounds::tables::tour_tables;
use crate::plan::bounds::tours::TourBound;

/// Per robot tables for the bound.
struct RobotBound {
    /// Per local location: the least move time into it from another location.
    min_in: Vec<u64>,
    /// Per local location: shortest path time to home.
    to_home: Vec<u64>,
    /// Per local location: work ticks.
    work: Vec<u64>,
    repair: u64,
    /// Whether an arrival may be interrupted (`p > 0`): a robot moving
    /// to a task then either works there or goes home broken, so the bound commits it
    /// to neither (see [`Bound::eval`]).
    chancy: bool,
}

/// Precomputed tables of [`lower_bound`] for one automaton.
pub struct Bound {
    robots: Vec<RobotBound>,
    /// Per task: `(robot, local location)` of each robot that reaches it.
    capable: Vec<Vec<(usize, usize)>>,
    /// Tasks in an order where dependencies come first.
    topo: Vec<usize>,
    after: Vec<Vec<usize>>,
    /// The route bound ([`crate::plan::bounds::routes`]), where its tables fit.
    routes: Option<RouteBound>,
    /// The assignment bound ([`crate::plan::bounds::assign`]).
    assign: AssignBound,
    /// The tour relaxation ([`crate::plan::bounds::tours`]).
    tours: TourBound,
    /// The partition bound ([`crate::plan::bounds::partition`]).
    partition: Option<PartitionBound>,
}

/// The parts of the bound at one state, each admissible alone ([`Bound::parts`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BoundParts {
    /// [`Bound::eval`].
    pub cheap: u64,
    /// The route bound of [`crate::plan::bounds::routes`] with the one-off budget (0 where its
    /// tables do not fit).
    pub route: u64,
    /// The assignment bound of [`crate::plan::bounds::assign`] with its one-off effort.
    pub assign: u64,
    /// The tour relaxation of [`crate::plan::bounds::tours`] with its one-off effort.
    pub tours: u64,
    /// The partition bound of [`crate::plan::bounds::partition`] with its one-off work (0
    /// where it would take more).
    pub partition: u64,
}

impl BoundParts {
    /// The bound: the largest part.
    pub fn max(&self) -> u64 {
        self.cheap.max(self.route).max(self.assign).max(self.tours).max(self.partition)
    }
}

impl Bound {
    pub fn new(aut: &Automaton) -> Bound {
        let spec = aut.spec();
        let robots = spec
            .robots
            .iter()
            .map(|r| {
                let l = r.locations();
                let d = r.shortest_move_ticks();
                let min_in = (0..l)
                    .map(|b| {
                        (0..l)
                            .filter(|&a| a != b)
                            .map(|a| r.move_ticks[a * l + b] as u64)
                            .min()
                            .unwrap_or(0)
                    })
                    .collect();
                let to_home = (0..l).map(|a| d[a * l]).collect();
                let work =
                    std::iter::once(0).chain(r.work_ticks.iter().map(|&w| w as u64)).collect();
                RobotBound {
                    min_in,
                    to_home,
                    work,
                    repair: r.repair_ticks as u64,
                    chancy: r.interrupt > 0.0,
                }
            })
            .collect();
        let n = spec.tasks.len();
        let mut capable = vec![Vec::new(); n];
        for (ri, r) in spec.robots.iter().enumerate() {
            for (k, &t) in r.reach.iter().enumerate() {
                capable[t].push((ri, k + 1));
            }
        }
        let after: Vec<Vec<usize>> = spec.tasks.iter().map(|t| t.after.clone()).collect();
        let topo = spec.topo_order();
        let tables = tour_tables(aut);
        Bound {
            robots,
            capable,
            topo,
            after,
            routes: RouteBound::with_tables(aut, tables.clone()),
            assign: AssignBound::new(aut),
            partition: PartitionBound::with_tables(aut, tables.clone()),
            tours: TourBound::with_tables(aut, tables),
        }
    }

    /// Every part of the bound at `s`, each with its one-off budget: what
    /// [`Bound::eval_root`] takes the maximum of.
    pub fn parts(
        &self,
        aut: &Automaton,
        s: &State,
        buf: &mut Vec<u64>,
        sc: &mut RouteScratch,
    ) -> BoundParts {
        let cheap = self.eval(aut, s, buf);
        let route = match &self.routes {
            Some(r) => r.eval(aut, s, sc, crate::plan::bounds::routes::ROOT_STEPS),
            None => 0,
        };
        let assign = self.assign.eval(aut, s, &mut sc.assign, ROOT_EFFORT);
        let tours =
            self.tours.eval(aut, s, &mut sc.tours, crate::plan::bounds::tours::ROOT_ITERATIONS);
        let partition = self.partition_bound(aut, s, sc).unwrap_or(0);
        BoundParts { cheap, route, assign, tours, partition }
    }

    /// The partition bound alone at `s`, with its one-off work (`None` where it
    /// would take more).
    pub fn partition_bound(
        &self,
        aut: &Automaton,
        s: &State,
        sc: &mut RouteScratch,
    ) -> Option<u64> {
        let p = self.partition.as_ref()?;
        p.eval(aut, s, &mut sc.partition, crate::plan::bounds::partition::ROOT_WORK)
    }

    /// The assignment bound alone at `s`, with its one-off effort.
    pub fn assign_bound(&self, aut: &Automaton, s: &State, sc: &mut RouteScratch) -> u64 {
        self.assign.eval(aut, s, &mut sc.assign, ROOT_EFFORT)
    }

    /// The conflict zones of the tour relaxation: how many, and their pairs in all.
    pub fn zone_stats(&self) -> (usize, usize) {
        self.tours.zone_stats()
    }

    /// The tour relaxation alone at `s`, with its one-off effort.
    pub fn tour_bound(&self, aut: &Automaton, s: &State, sc: &mut RouteScratch) -> u64 {
        self.tours.eval(aut, s, &mut sc.tours, crate::plan::bounds::tours::ROOT_ITERATIONS)
    }

    /// The tour relaxation's bound on every policy's expected remaining time at `s`,
    /// interruptions priced in ([`TourBound::eval_expected`]), with its one-off effort.
    pub fn tour_expected(&self, aut: &Automaton, s: &State, sc: &mut RouteScratch) -> f64 {
        self.tours.eval_expected(aut, s, &mut sc.tours, crate::plan::bounds::tours::ROOT_ITERATIONS)
    }

    /// The strongest bound, for one-off evaluations such as the start state of a
    /// search: every part with its one-off budget.
    pub fn eval_root(
        &self,
        aut: &Automaton,
        s: &State,
        buf: &mut Vec<u64>,
        sc: &mut RouteScratch,
    ) -> u64 {
        self.eval_root_within(aut, s, buf, sc, crate::plan::bounds::partition::ROOT_WORK)
    }

    /// [`Bound::eval_root`] with at most `partition_work` for the partition bound
    /// (a search with a small budget, such as a re-plan, gives it less).
    pub fn eval_root_within(
        &self,
        aut: &Automaton,
        s: &State,
        buf: &mut Vec<u64>,
        sc: &mut RouteScratch,
        partition_work: f64,
    ) -> u64 {
        let cheap = self.eval(aut, s, buf);
        let route = match &self.routes {
            Some(r) => r.eval(aut, s, sc, crate::plan::bounds::routes::ROOT_STEPS),
            None => 0,
        };
        let zones = self.tours.has_zones();
        if sc.complete && !zones {
            // The route programme covered every remaining task: the relaxations below
            // cannot exceed it, so they are not evaluated (small cells stay quick).
            return cheap.max(route);
        }
        // From the route bound up (it bounds the same relaxation over fewer tasks).
        let partition = self
            .partition
            .as_ref()
            .and_then(|p| p.eval_from(aut, s, &mut sc.partition, partition_work, route));
        if let (Some(p), false) = (partition, zones) {
            // The exact optimum of the relaxation the Lagrangian ones bound from below.
            return cheap.max(route).max(p);
        }
        let assign = self.assign.eval(aut, s, &mut sc.assign, ROOT_EFFORT);
        let tours =
            self.tours.eval(aut, s, &mut sc.tours, crate::plan::bounds::tours::ROOT_ITERATIONS);
        let partition = partition.unwrap_or(0);
        BoundParts { cheap, route, assign, tours, partition }.max()
    }

    /// The stronger bound: the maximum of [`Bound::eval`] and the route bound of
    /// [`crate::plan::bounds::routes`] (a tour per robot over a best sharing of the remaining
    /// tasks). Costlier, so the search computes it only for states it is about to
    /// expand.
    pub fn eval_strong(
        &self,
        aut: &Automaton,
        s: &State,
        buf: &mut Vec<u64>,
        sc: &mut RouteScratch,
    ) -> u64 {
        self.eval_strong_within(aut, s, buf, sc, crate::plan::bounds::routes::MAX_STEPS)
    }

    /// [`Bound::eval_strong`] with a budget of route-bound steps.
    fn eval_strong_within(
        &self,
        aut: &Automaton,
        s: &State,
        buf: &mut Vec<u64>,
        sc: &mut RouteScratch,
        max_steps: f64,
    ) -> u64 {
        let h = self.eval(aut, s, buf);
        match &self.routes {
            Some(r) => h.max(r.eval(aut, s, sc, max_steps)),
            None => h,
        }
    }

    /// An admissible lower bound on the ticks from `s` to `cycle_completed`: the
    /// maximum of
    /// 1. per robot: the rest of its current job and its way home;
    /// 2. per task not done: the earliest it can be finished by a robot that reaches it
    ///    (when that robot is free, after the task's dependencies are finished, plus
    ///    the least move into it and its work), plus that robot's way home; dependency
    ///    chains are followed in topological order;
    /// 3. the remaining work and moves (each task counted with its cheapest robot) plus
    ///    the robots' current jobs, spread over all robots;
    /// 4. per robot: its current job plus every task only it can do.
    ///
    /// A robot moving to a task that its arrival may or may not interrupt counts as
    /// free on arrival, standing there, with the task still open: that is below both
    /// outcomes (working there costs the task's work from there; broken, it must go
    /// home and be repaired first, and the task is open again). A move to a standing
    /// robot's own location costs nothing.
    ///
    /// `buf` is scratch space.
    pub fn eval(&self, aut: &Automaton, s: &State, buf: &mut Vec<u64>) -> u64 {
        let nr = self.robots.len();
        let n = self.topo.len();
        // Per robot: free at, end location.
        let mut h = 0u64;
        let mut load = 0u64;
        buf.clear();
        buf.resize(n + 4 * nr, u64::MAX);
        let (finish, rest) = buf.split_at_mut(n);
        let (avail, rest) = rest.split_at_mut(nr);
        let (excl, rest) = rest.split_at_mut(nr);
        let (ends, excl_home) = rest.split_at_mut(nr);
        for r in 0..nr {
            let tb = &self.robots[r];
            let (free, end, task) =
                release(aut, s, r, |l| tb.work[l], |l| tb.to_home[l], tb.repair, tb.chancy);
            if let Some(t) = task {
                finish[t] = free;
            }
            avail[r] = free;
            ends[r] = end as u64;
            excl[r] = 0;
            load += free;
            h = h.max(free + tb.to_home[end]);
        }
        // Tasks done get 0; committed ones were set above.
        for &t in &self.topo {
            if s.is_done(t) {
                finish[t] = 0;
                continue;
            }
            if finish[t] != u64::MAX {
                // Committed: the robot's way home is in term 1.
                continue;
            }
            let depf = self.after[t].iter().map(|&d| finish[d]).max().unwrap_or(0);
            let mut best_f = u64::MAX;
            let mut best_end = u64::MAX;
            let mut cheapest = u64::MAX;
            for &(r, l) in &self.capable[t] {
                let tb = &self.robots[r];
                let move_in = if ends[r] as usize == l { 0 } else { tb.min_in[l] };
                let cost = move_in + tb.work[l];
                let f = avail[r].max(depf) + cost;
                best_f = best_f.min(f);
                best_end = best_end.min(f + tb.to_home[l]);
                cheapest = cheapest.min(cost);
            }
            finish[t] = best_f;
            h = h.max(best_end);
            if cheapest != u64::MAX {
                load += cheapest;
            }
            if let [(r, l)] = self.capable[t][..] {
                excl[r] += cheapest;
                excl_home[r] = excl_home[r].min(self.robots[r].to_home[l]);
            }
        }
        if nr > 0 {
            h = h.max(load.div_ceil(nr as u64));
        }
        for r in 0..nr {
            if excl[r] > 0 {
                h = h.max(avail[r] + excl[r] + excl_home[r]);
            }
        }
        h
    }
}

/// [`Bound::eval_root`] without precomputed tables (builds them each call): every
/// part with its one-off budget.
pub fn lower_bound(aut: &Automaton, s: &State) -> u64 {
    let (b, mut sc) = (Bound::new(aut), RouteScratch::default());
    b.eval_root(aut, s, &mut Vec::new(), &mut sc)
}

/// A lower bound on the expected cycle time of every policy, in ticks, from
/// `best_ticks`, a bound on the cycle time of every run (such as
/// [`super::best_case`]'s `lower_bound_ticks`).
///
/// Every completed cycle has exactly one successful arrival per task (a successful
/// arrival is followed by the work that completes the task, and only tasks not done are
/// assigned). Arrivals are interrupted independently, each with probability at least
/// `p_min`, the least interruption probability of any robot, so the number `K` of
/// interruptions in a cycle dominates the failures before the `n`-th success of
/// Bernoulli trials with `p_min`, whatever the policy: `P(K >= 1) >= q = 1 - (1 -
/// p_min)^n`. A run with an interruption of robot `r` at task `t` takes at least `r`'s
/// way from home to `t`, back, and its repair: at least `L1`, the least of these over
/// robots that can be interrupted. Every run takes at least `best_ticks`. So
/// `E[cycle] >= best + q · max(0, L1 - best)`.
///
/// Also at least [`TourBound::eval_expected`] at the start: the tour relaxation with
/// every task's expected interrupted arrivals (their repairs) priced in.
pub fn expected_lower_bound(aut: &Automaton, best_ticks: u64) -> f64 {
    // And the partition bound's, where its work allows: each robot's first
    // interrupted arrival costs it a repair if it comes before its last task
    // ([`PartitionBound::expected`]).
    // Both over one set of Held–Karp tables.
    let tables = tour_tables(aut);
    let part = PartitionBound::with_tables(aut, tables.clone())
        .and_then(|p| p.expected(aut, best_ticks, crate::plan::bounds::partition::ROOT_WORK));
    // And the tour relaxation with each task's expected interrupted arrivals priced in
    // ([`TourBound::eval_expected`]).
    let tours = TourBound::with_tables(aut, tables).eval_expected(
        aut,
        &aut.initial(),
        &mut Default::default(),
        crate::plan::bounds::tours::ROOT_ITERATIONS,
    );
    first_interruption_bound(aut, best_ticks).max(part.unwrap_or(0.0)).max(tours)
}

/// The first part of [`expected_lower_bound`] (see there).
fn first_interruption_bound(aut: &Automaton, best_ticks: u64) -> f64 {
    let spec = aut.spec();
    let n = spec.tasks.len() as i32;
    let p_min = spec.robots.iter().map(|r| r.interrupt).fold(f64::INFINITY, f64::min);
    let best = best_ticks as f64;
    if p_min.is_nan() || p_min <= 0.0 || n == 0 {
        return best;
    }
    let q = 1.0 - (1.0 - p_min.min(1.0)).powi(n);
    let l1 = spec
        .robots
        .iter()
        .filter(|r| r.interrupt > 0.0)
        .filter_map(|r| {
            let l = r.locations();
            let d = r.shortest_move_ticks();
            (1..l).map(|t| d[t] + d[t * l]).min().map(|trip| (trip + r.repair_ticks as u64) as f64)
        })
        .fold(f64::INFINITY, f64::min);
    if l1.is_finite() { best + q * (l1 - best).max(0.0) } else { best }
}
