//! The minimum cycle time of a deterministic cell (no interruptions) by best-first
//! search (A*) over the automaton's actions, anytime within a budget.
//!
//! * Actions come from the shield only ([`Automaton::allowed`]).
//! * The cost `g` is elapsed ticks; only `advance` adds to it. Between two advances the
//!   scheduler takes zero-time actions (assign, home, recover), each robot at most once
//!   (an acting robot becomes busy: every move takes at least one tick).
//! * Bounds: a state is queued with the cheap [`Bound::eval`] and, when it first
//!   reaches the front, gets the route bound of [`crate::routes`] too
//!   ([`Bound::eval_strong`]) and is queued again if its `f` rose. The start state
//!   gets every bound with its one-off budget ([`Bound::eval_root`]), the Lagrangian
//!   relaxations of [`crate::bounds`] included. All are admissible on every path,
//!   interruptions included.
//! * Duplicate detection: a hash table from the packed state ([`Automaton::pack`]) plus
//!   the last robot that acted in the current instant to the least `g` seen.
//! * Anytime: the search is seeded with a greedy schedule, dives from the expanded
//!   states now and then (the bound-greedy schedule and the controller's rollout in
//!   turn), and when the budget (time, expansions or memory) runs out returns the
//!   best schedule found and the best proven lower bound (the least `f` still open).
//! * [`best_case`] runs the same search on a stochastic cell with every outcome of
//!   `advance` as a successor; [`expected_lower_bound`] turns its result into a bound
//!   on every policy's mean.
//!
//! # Interleavings within one instant
//! Zero-time actions of different robots mostly commute, so the search takes them in
//! increasing robot order, with one exception. The rule: after robot `r` acted with
//! action `b`, a robot `r' < r` may act with `a` only if `a` was *not* allowed in the
//! state just before `b`.
//!
//! Why it loses no schedule: an action of robot `x` only changes `x`'s own part of the
//! state, and the shield's guard for it reads the other robots' current motions and
//! targets (which the same-instant actions of others change) and the done set and
//! dependencies (which zero-time actions do not change). Let `a` (robot `x`) and `b`
//! (robot `y != x`) both be allowed in `s`, and `b; a` be allowed. Then `a; b` is
//! allowed too: `a` is allowed in `s`, and `b` after `a` needs `b`'s new motion not to
//! conflict with `a`'s new motion (the conflict relation is symmetric and `b; a` checked
//! exactly this pair), `b`'s target not to be `a`'s (`b; a` checked it), and everything
//! else as in `s`. Both orders reach the same state. So in any sequence of one instant
//! that breaks the rule (`b` by `r`, then `a` by `r' < r` with `a` allowed before `b`),
//! swapping the two gives an allowed sequence to the same state with one inversion
//! fewer; repeating this ends in a sequence that keeps the rule. Since the successor
//! set depends on the last actor, the last actor is part of the duplicate key.

use crate::automaton::{Action, Automaton, Phase, State};
use crate::bounds::assign::{AssignBound, ROOT_EFFORT};
use crate::bounds::partition::PartitionBound;
use crate::bounds::tours::TourBound;
use crate::routes::{RouteBound, RouteScratch};
use crate::sim::{Observer, TraceEvent, TraceRecorder};
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::hash::BuildHasher;
use std::time::{Duration, Instant};

const NO_ACTOR: u8 = u8::MAX;

/// How long a search may run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SearchOptions {
    /// Wall-clock budget (`None`: unlimited). It only cuts the anytime search off
    /// early: a result it cut off depends on the machine and its load, and says so
    /// ([`SearchResult::stopped_by`] is [`Limit::Time`]). Use `max_steps` for
    /// reproducible results.
    pub time_limit: Option<Duration>,
    /// Budget in expanded states (`None`: unlimited).
    pub max_expansions: Option<u64>,
    /// Budget in steps, the unit of all the search's work: every successor generated
    /// in an expansion and every action taken or tried in a seed schedule, a dive or
    /// a rollout counts one, an action the local search decodes an
    /// [`crate::lns::ACTIONS_PER_STEP`]th (`None`: unlimited). It bounds every phase, the seeds
    /// included, so a result within it is the same on every machine.
    pub max_steps: Option<u64>,
    /// Expand this many states between two greedy dives (0: no dives).
    pub dive_every: u64,
    /// Bound on the bytes the search holds (states, keys, hash table, queue); past it
    /// the search stops as at the end of its budget and says so
    /// ([`SearchResult::stopped_by_memory`]). `None`: unbounded.
    pub max_bytes: Option<u64>,
    /// Improve the incumbent by the local search of [`crate::lns`] when the exact
    /// search has not finished after its first part of the budget.
    pub improve: bool,
    /// Seed of the local search's generators.
    pub seed: u64,
    /// Streams of the local search, each on a thread of its own. The result depends on
    /// it (and on the seed and the step budget), never on the machine: the default is a
    /// fixed [`DEFAULT_THREADS`], not the number of cores.
    pub threads: usize,
}

/// The default [`SearchOptions::threads`].
pub const DEFAULT_THREADS: usize = 2;

/// The exact search runs alone for at most this work (steps times robots times tasks,
/// as [`DEFAULT_WORK`]) and a tenth of the budget, so that cells it proves quickly
/// are proven as fast as without the local search; then the local search gets
/// [`LNS_SHARE`] of what is left, and the exact search the rest.
pub const PROBE_WORK: u64 = 20_000_000;

/// The local search's share of the budget left after the probe (steps and time).
pub const LNS_SHARE: f64 = 0.6;

/// The partition bound's work at the start state ([`crate::bounds::partition`], in
/// table entries of a few nanoseconds each) allowed per step and per expanded state
/// of the search's budget (a step of a 10 x 40 cell costs microseconds), so that
/// small searches, such as the re-planner's, do not spend most of their time there.
pub const PARTITION_WORK_PER_STEP: f64 = 1000.0;
pub const PARTITION_WORK_PER_EXPANSION: f64 = 2_000.0;

/// The default [`SearchOptions::max_bytes`]: 2 GiB.
pub const DEFAULT_MAX_BYTES: u64 = 2 << 30;

/// The default [`SearchOptions::max_steps`] where the cell is not known; commands use
/// [`default_steps`], which scales it to the cell.
pub const DEFAULT_MAX_STEPS: u64 = 1_000_000;

/// The work a default search may do, in steps times robots times tasks: what one step
/// costs (bounds, successors, rollouts) grows with both, so this keeps the default
/// search to seconds from 2 x 5 to 20 x 200 (measured on a busy 2-core machine: 1e6
/// steps of a generated 10 x 40 cell took 8 s, 1e6 steps of a 20 x 200 cell 107 s).
pub const DEFAULT_WORK: u64 = 400_000_000;

/// The default step budget for `aut`: [`DEFAULT_WORK`] over robots x tasks, within
/// 20 000 and 4 000 000 steps. It depends on the cell alone, never on the machine.
pub fn default_steps(aut: &Automaton) -> u64 {
    let spec = aut.spec();
    let size = (spec.robots.len() * spec.tasks.len()).max(1) as u64;
    (DEFAULT_WORK / size).clamp(20_000, 4_000_000)
}

/// Steps one dive (or the rollout seed) may take at most, so that on a large cell a
/// costly rollout cannot eat the budget of the search it serves.
const DIVE_MAX_STEPS: u64 = 2_000_000;

/// The work (steps times robots times tasks) one dive or the rollout seed may take at
/// most: a rollout step of a large cell costs far more than one of a small cell (at
/// 20 x 200, 100 000 steps and about two seconds).
const DIVE_WORK: u64 = 400_000_000;

/// [`DIVE_MAX_STEPS`] and [`DIVE_WORK`] for `aut`.
fn dive_max_steps(aut: &Automaton) -> u64 {
    let size = (aut.n_robots() * aut.n_tasks()).max(1) as u64;
    DIVE_MAX_STEPS.min(DIVE_WORK / size)
}

impl Default for SearchOptions {
    fn default() -> Self {
        SearchOptions {
            time_limit: None,
            max_expansions: None,
            max_steps: Some(DEFAULT_MAX_STEPS),
            dive_every: 2048,
            max_bytes: Some(DEFAULT_MAX_BYTES),
            improve: true,
            seed: 0,
            threads: DEFAULT_THREADS,
        }
    }
}

/// Why a search could not run.
#[derive(Clone, Debug, PartialEq)]
pub enum SearchError {
    /// Some robot has an interruption probability strictly between 0 and 1.
    Stochastic { robot: String, p: f64 },
}

impl std::fmt::Display for SearchError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SearchError::Stochastic { robot, p } => write!(
                f,
                "robot {robot} is interrupted with probability {p}: the search needs a deterministic cell"
            ),
        }
    }
}

impl std::error::Error for SearchError {}

/// The budget that stopped a search before it proved its result.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Limit {
    /// [`SearchOptions::max_steps`] (reproducible).
    Steps,
    /// [`SearchOptions::max_expansions`] (reproducible).
    Expansions,
    /// [`SearchOptions::time_limit`]: the result depends on the machine and its load.
    Time,
    /// [`SearchOptions::max_bytes`] (reproducible).
    Memory,
}

impl Limit {
    /// Its name in JSON reports: "steps", "expansions", "time" or "memory".
    pub fn name(self) -> &'static str {
        match self {
            Limit::Steps => "steps",
            Limit::Expansions => "expansions",
            Limit::Time => "time",
            Limit::Memory => "memory",
        }
    }

    /// How a report names it: "the step budget", ...
    pub fn describe(self) -> &'static str {
        match self {
            Limit::Steps => "its step budget",
            Limit::Expansions => "its budget of expanded states",
            Limit::Time => "its time budget (a result that depends on the machine and its load)",
            Limit::Memory => "its memory bound",
        }
    }
}

/// The result of a search.
#[derive(Clone, Debug, PartialEq)]
pub struct SearchResult {
    /// The best schedule found, from the start state to `cycle_completed` (empty if
    /// none was found).
    pub actions: Vec<Action>,
    /// Its cycle time in ticks (`None`: no schedule found; the cycle cannot complete
    /// when `proven` is also true).
    pub cycle_ticks: Option<u64>,
    /// A proven lower bound on the optimum, in ticks (equal to `cycle_ticks` when
    /// proven; see [`SearchResult::lower_bound_s`] for one in seconds that says when
    /// no cycle can complete).
    pub lower_bound_ticks: u64,
    /// Whether `cycle_ticks` is the optimum.
    pub proven: bool,
    /// The lower bound of the start state alone ([`lower_bound`]).
    pub root_bound_ticks: u64,
    /// The cycle time of the greedy seed schedule, if it completed.
    pub greedy_ticks: Option<u64>,
    pub expanded: u64,
    pub generated: u64,
    pub seconds: f64,
    /// The search stopped because it reached [`SearchOptions::max_bytes`].
    pub stopped_by_memory: bool,
    /// The budget that stopped the search (`None`: it ran to its end, so `proven`).
    pub stopped_by: Option<Limit>,
    /// Steps taken ([`SearchOptions::max_steps`]), seeds and dives included.
    pub steps: u64,
    /// Bytes held by the search when it stopped (an estimate from its containers).
    pub bytes: u64,
}

impl SearchResult {
    /// The lower bound in seconds: infinite when the search proved that no cycle can
    /// complete.
    pub fn lower_bound_s(&self, tick_s: f64) -> f64 {
        if self.proven && self.cycle_ticks.is_none() {
            f64::INFINITY
        } else {
            self.lower_bound_ticks as f64 * tick_s
        }
    }

    /// For a [`best_case`] result of `aut`: the bound on every policy's mean cycle
    /// time in seconds ([`expected_lower_bound`]; infinite when no cycle can complete).
    pub fn mean_lower_bound_s(&self, aut: &Automaton) -> f64 {
        let b = self.lower_bound_s(aut.tick_s());
        if b.is_finite() {
            expected_lower_bound(aut, self.lower_bound_ticks) * aut.tick_s()
        } else {
            b
        }
    }
}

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
    /// The route bound ([`crate::routes`]), where its tables fit.
    routes: Option<RouteBound>,
    /// The assignment bound ([`crate::bounds::assign`]).
    assign: AssignBound,
    /// The tour relaxation ([`crate::bounds::tours`]).
    tours: TourBound,
    /// The partition bound ([`crate::bounds::partition`]).
    partition: Option<PartitionBound>,
}

/// The parts of the bound at one state, each admissible alone ([`Bound::parts`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BoundParts {
    /// [`Bound::eval`].
    pub cheap: u64,
    /// The route bound of [`crate::routes`] with the one-off budget (0 where its
    /// tables do not fit).
    pub route: u64,
    /// The assignment bound of [`crate::bounds::assign`] with its one-off effort.
    pub assign: u64,
    /// The tour relaxation of [`crate::bounds::tours`] with its one-off effort.
    pub tours: u64,
    /// The partition bound of [`crate::bounds::partition`] with its one-off work (0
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
        let tables = crate::routes::tour_tables(aut);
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
            Some(r) => r.eval(aut, s, sc, crate::routes::ROOT_STEPS),
            None => 0,
        };
        let assign = self.assign.eval(aut, s, &mut sc.assign, ROOT_EFFORT);
        let tours = self.tours.eval(aut, s, &mut sc.tours, crate::bounds::tours::ROOT_ITERATIONS);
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
        p.eval(aut, s, &mut sc.partition, crate::bounds::partition::ROOT_WORK)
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
        self.tours.eval(aut, s, &mut sc.tours, crate::bounds::tours::ROOT_ITERATIONS)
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
        self.eval_root_within(aut, s, buf, sc, crate::bounds::partition::ROOT_WORK)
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
            Some(r) => r.eval(aut, s, sc, crate::routes::ROOT_STEPS),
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
        let tours = self.tours.eval(aut, s, &mut sc.tours, crate::bounds::tours::ROOT_ITERATIONS);
        let partition = partition.unwrap_or(0);
        BoundParts { cheap, route, assign, tours, partition }.max()
    }

    /// The stronger bound: the maximum of [`Bound::eval`] and the route bound of
    /// [`crate::routes`] (a tour per robot over a best sharing of the remaining
    /// tasks). Costlier, so the search computes it only for states it is about to
    /// expand.
    pub fn eval_strong(
        &self,
        aut: &Automaton,
        s: &State,
        buf: &mut Vec<u64>,
        sc: &mut RouteScratch,
    ) -> u64 {
        self.eval_strong_within(aut, s, buf, sc, crate::routes::MAX_STEPS)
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
            let (free, end, task) = crate::routes::release(
                aut,
                s,
                r,
                |l| tb.work[l],
                |l| tb.to_home[l],
                tb.repair,
                tb.chancy,
            );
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

fn check_deterministic(aut: &Automaton) -> Result<(), SearchError> {
    for r in &aut.spec().robots {
        if r.interrupt > 0.0 && r.interrupt < 1.0 {
            return Err(SearchError::Stochastic { robot: r.name.clone(), p: r.interrupt });
        }
    }
    Ok(())
}

fn actor(a: Action) -> u8 {
    match a {
        Action::Assign { robot, .. } | Action::Home { robot } | Action::Recover { robot } => {
            robot as u8
        }
        Action::Advance => NO_ACTOR,
    }
}

/// Take `a` in `s`; the ticks that passed. In a deterministic cell no random draw is
/// made; in the best-case search (interruptions possible) the seeds and dives draw from
/// one fixed stream, so what they find is one real run, still an upper bound there.
pub(crate) fn take(aut: &Automaton, s: &mut State, a: Action) -> u64 {
    match a {
        Action::Advance => {
            let mut rng = crate::sim::seeded_rng(0);
            aut.advance_sample(s, &mut rng) as u64
        }
        _ => {
            aut.apply(s, a);
            0
        }
    }
}

/// The search's account of its budget: steps (reproducible) and the deadline (not).
pub(crate) struct Budget {
    t0: Instant,
    deadline: Option<Duration>,
    max_steps: u64,
    steps: u64,
    /// Steps at which the clock is read next.
    next_clock: u64,
    /// What ran out, once something did.
    pub(crate) hit: Option<Limit>,
}

impl Budget {
    fn new(opts: &SearchOptions) -> Budget {
        Budget {
            t0: Instant::now(),
            deadline: opts.time_limit,
            max_steps: opts.max_steps.unwrap_or(u64::MAX),
            steps: 0,
            next_clock: 0,
            hit: None,
        }
    }

    /// A budget without limits.
    pub(crate) fn unlimited() -> Budget {
        Budget::new(&SearchOptions {
            time_limit: None,
            max_expansions: None,
            max_steps: None,
            dive_every: 0,
            max_bytes: None,
            improve: false,
            seed: 0,
            threads: 1,
        })
    }

    /// A budget of at most `max_steps` of the steps left here, on the same clock, with
    /// this deadline or the earlier `deadline` (from the same start). Its steps count
    /// here once [`Budget::absorb`]ed.
    pub(crate) fn child(&self, max_steps: u64, deadline: Option<Duration>) -> Budget {
        Budget {
            t0: self.t0,
            deadline: match (self.deadline, deadline) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            },
            max_steps: max_steps.min(self.left()),
            steps: 0,
            next_clock: 0,
            hit: None,
        }
    }

    /// Set the step budget (of a [`Budget::child`] that counts in other units).
    pub(crate) fn set_max_steps(&mut self, n: u64) {
        self.max_steps = n;
    }

    /// Count the steps of a [`Budget::child`] here.
    pub(crate) fn absorb(&mut self, child: &Budget) {
        self.absorb_scaled(child, 1);
    }

    /// Count the steps of a [`Budget::child`] here as `1/div` step each (rounded up).
    pub(crate) fn absorb_scaled(&mut self, child: &Budget, div: u64) {
        self.steps = self.steps.saturating_add(child.steps.div_ceil(div.max(1)));
    }

    /// Time since the budget started.
    pub(crate) fn elapsed(&self) -> Duration {
        self.t0.elapsed()
    }

    /// Steps left.
    pub(crate) fn left(&self) -> u64 {
        if self.hit.is_some() { 0 } else { self.max_steps.saturating_sub(self.steps) }
    }

    /// Spend `n` steps; `false` once the budget is gone (and [`Budget::hit`] says which).
    pub(crate) fn spend(&mut self, n: u64) -> bool {
        if self.hit.is_some() {
            return false;
        }
        self.steps = self.steps.saturating_add(n);
        if self.steps > self.max_steps {
            self.hit = Some(Limit::Steps);
            return false;
        }
        if self.steps >= self.next_clock {
            self.next_clock = self.steps + 256;
            if self.deadline.is_some_and(|d| self.t0.elapsed() >= d) {
                self.hit = Some(Limit::Time);
                return false;
            }
        }
        true
    }
}

/// Follow `pick` (`None`: give up) from `start` until `cycle_completed`; the actions
/// and ticks. `None` if it gives up, runs into a deadlock, does not finish within
/// `max_actions`, or would take more than `cap` steps or the budget's rest. `pick`
/// gets the steps it may take and returns its choice and the steps it took (each
/// action taken counts one more).
fn follow(
    aut: &Automaton,
    start: &State,
    max_actions: usize,
    budget: &mut Budget,
    cap: u64,
    mut pick: impl FnMut(&State, &[Action], u64) -> (Option<Action>, u64),
) -> Option<(Vec<Action>, u64)> {
    let mut s = start.clone();
    let mut acts = Vec::new();
    let mut path = Vec::new();
    let mut g = 0u64;
    let mut used = 0u64;
    for _ in 0..max_actions {
        if aut.cycle_completed(&s) {
            return Some((path, g));
        }
        aut.allowed(&s, &mut acts);
        let allowance = cap.saturating_sub(used).min(budget.left());
        let (a, n) = pick(&s, &acts, allowance);
        used = used.saturating_add(n + 1);
        if !budget.spend(n + 1) || used > cap {
            return None;
        }
        let a = a?;
        g += take(aut, &mut s, a);
        path.push(a);
    }
    None
}

/// A greedy schedule from `start`: per instant, take the assign with the least
/// `g + bound` (then recover, then advance, then home, the least `g + bound` first).
/// `None` if it runs into a deadlock, does not finish within `max_actions` or runs
/// out of budget (each action tried counts a step).
fn greedy(
    aut: &Automaton,
    bound: &Bound,
    start: &State,
    max_actions: usize,
    budget: &mut Budget,
    cap: u64,
) -> Option<(Vec<Action>, u64)> {
    let mut buf = Vec::new();
    let mut t = start.clone();
    let rank = |a: &Action| match a {
        Action::Assign { .. } => 0,
        Action::Recover { .. } => 1,
        Action::Advance => 2,
        Action::Home { .. } => 3,
    };
    follow(aut, start, max_actions, budget, cap, |s, acts, _| {
        let Some(best_rank) = acts.iter().map(rank).min() else { return (None, 0) };
        let mut best: Option<(u64, Action)> = None;
        let mut n = 0;
        for &a in acts.iter().filter(|a| rank(a) == best_rank) {
            t.clone_from(s);
            let dt = take(aut, &mut t, a);
            n += 1;
            let f = dt + bound.eval(aut, &t, &mut buf);
            if best.is_none_or(|(bf, _)| f < bf) {
                best = Some((f, a));
            }
        }
        (best.map(|b| b.1), n)
    })
}

/// The schedule that the controller evaluation's greedy policy follows from `start`:
/// at each step the allowed action with the least estimated remaining time (every
/// action of its rollouts counts a step).
fn rollout_schedule(
    aut: &Automaton,
    ev: &crate::sched::eval::Evaluator,
    start: &State,
    max_actions: usize,
    budget: &mut Budget,
    cap: u64,
) -> Option<(Vec<Action>, u64)> {
    follow(aut, start, max_actions, budget, cap, |s, acts, left| {
        if acts.is_empty() {
            return (None, 0);
        }
        let (i, n) = ev.best_within(s, acts, left);
        (i.map(|i| acts[i]), n)
    })
}

struct Node {
    parent: u32,
    action: u32,
    g: u64,
    /// [`Bound::eval_strong`] of the state, once computed (`UNKNOWN` before).
    h: u32,
    last: u8,
}

const UNKNOWN: u32 = u32::MAX;

/// The minimum cycle time from the initial state of a deterministic cell.
pub fn optimal(aut: &Automaton, opts: &SearchOptions) -> Result<SearchResult, SearchError> {
    search_from(aut, &aut.initial(), opts)
}

/// Where a running search stands, for a progress display.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    pub expanded: u64,
    pub steps: u64,
    /// The best schedule's cycle time so far, in ticks.
    pub incumbent_ticks: Option<u64>,
    /// The proven lower bound so far, in ticks.
    pub bound_ticks: u64,
}

/// [`optimal`], reporting its progress to `progress` now and then (after the seed
/// schedules, then every few thousand expansions).
pub fn optimal_with_progress(
    aut: &Automaton,
    opts: &SearchOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<SearchResult, SearchError> {
    check_deterministic(aut)?;
    Ok(search_impl(aut, &aut.initial(), opts, false, Some(progress)))
}

/// [`best_case`], reporting its progress as [`optimal_with_progress`] does.
pub fn best_case_with_progress(
    aut: &Automaton,
    opts: &SearchOptions,
    progress: &mut dyn FnMut(&Progress),
) -> SearchResult {
    let mut r = search_impl(aut, &aut.initial(), opts, true, Some(progress));
    r.actions.clear();
    r
}

/// The minimum time from `start` to `cycle_completed` in a deterministic cell.
pub fn search_from(
    aut: &Automaton,
    start: &State,
    opts: &SearchOptions,
) -> Result<SearchResult, SearchError> {
    check_deterministic(aut)?;
    Ok(search_impl(aut, start, opts, false, None))
}

/// The best case of a stochastic cell: the least cycle time of any run, the
/// scheduler's choices and the interruptions' outcomes taken together (every outcome
/// of `advance` with a positive probability is a successor). Every run of every
/// policy takes at least this long, so it is a lower bound on every policy's expected
/// cycle time, proven without assuming that interruptions only add time. On a
/// deterministic cell it is [`optimal`]. `actions` is left empty: a best run may
/// contain interruptions, which no scheduler can choose.
pub fn best_case(aut: &Automaton, opts: &SearchOptions) -> SearchResult {
    let mut r = search_impl(aut, &aut.initial(), opts, true, None);
    r.actions.clear();
    r
}

/// A lower bound on the expected cycle time of every policy, in ticks, from
/// `best_ticks`, a bound on the cycle time of every run (such as
/// [`best_case`]'s `lower_bound_ticks`).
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
pub fn expected_lower_bound(aut: &Automaton, best_ticks: u64) -> f64 {
    // And the partition bound's, where its work allows: each robot's first
    // interrupted arrival costs it a repair if it comes before its last task
    // ([`PartitionBound::expected`]).
    let part = PartitionBound::new(aut)
        .and_then(|p| p.expected(aut, best_ticks, crate::bounds::partition::ROOT_WORK));
    first_interruption_bound(aut, best_ticks).max(part.unwrap_or(0.0))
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

fn search_impl(
    aut: &Automaton,
    start: &State,
    opts: &SearchOptions,
    branch_outcomes: bool,
    mut progress: Option<&mut dyn FnMut(&Progress)>,
) -> SearchResult {
    let t0 = Instant::now();
    let mut budget = Budget::new(opts);
    let mut outcomes = crate::automaton::Outcomes::new();
    // Successors of one action: a pool of states reused between expansions.
    let mut pool: Vec<State> = Vec::new();
    let mut pool_g: Vec<u64> = Vec::new();
    let bound = Bound::new(aut);
    let mut buf = Vec::new();
    let kl = aut.key_len();
    let stride = kl + 1;
    let hasher = foldhash::fast::FixedState::with_seed(0x5eed);
    let mut keys: Vec<u8> = Vec::new();
    let mut nodes: Vec<Node> = Vec::new();
    let mut table: hashbrown::HashTable<u32> = hashbrown::HashTable::new();
    let mut heap: BinaryHeap<(Reverse<u64>, u64, Reverse<u32>)> = BinaryHeap::new();

    let mut sc = RouteScratch::default();
    let ev = crate::sched::eval::Evaluator::new(aut);
    // The partition bound's work at the start is kept in proportion to the budget.
    let mut partition_work = crate::bounds::partition::ROOT_WORK;
    partition_work = partition_work.min(budget.left() as f64 * PARTITION_WORK_PER_STEP);
    if let Some(e) = opts.max_expansions {
        partition_work = partition_work.min(e as f64 * PARTITION_WORK_PER_EXPANSION);
    }
    let root_h = bound.eval_root_within(aut, start, &mut buf, &mut sc, partition_work);
    let max_actions = 64 * (aut.n_tasks() + 4) * (aut.n_robots() + 1) + 1000;
    // Two cheap seeds for the incumbent: the bound-greedy schedule and the schedule of
    // the controller evaluation's rollout policy (often much better where conflicts
    // make robots wait, which the bound does not see); the better one starts. On a
    // large cell the rollout seed costs about (actions per cycle)^2 x (actions per
    // state) steps: it gets at most half the budget and [`dive_max_steps`].
    let g_seed = greedy(aut, &bound, start, max_actions, &mut budget, u64::MAX);
    let r_cap = (budget.left() / 2).min(dive_max_steps(aut));
    let r_seed = rollout_schedule(aut, &ev, start, max_actions, &mut budget, r_cap);
    let greedy_seed = match (g_seed, r_seed) {
        (Some(a), Some(b)) => Some(if b.1 < a.1 { b } else { a }),
        (a, b) => a.or(b),
    };
    let greedy_ticks = greedy_seed.as_ref().map(|x| x.1);
    // Incumbent: ticks and how to get there (a node, then greedy actions).
    let mut inc_ticks = greedy_ticks.unwrap_or(u64::MAX);
    let mut inc_path: Vec<Action> = greedy_seed.map(|x| x.0).unwrap_or_default();

    let mut key = vec![0u8; stride];
    aut.pack(start, &mut key[..kl]);
    key[kl] = NO_ACTOR;
    keys.extend_from_slice(&key);
    nodes.push(Node {
        parent: u32::MAX,
        action: 0,
        g: 0,
        h: root_h.min(UNKNOWN as u64 - 1) as u32,
        last: NO_ACTOR,
    });
    table.insert_unique(hasher.hash_one(&key[..]), 0, |&i| {
        hasher.hash_one(&keys[i as usize * stride..(i as usize + 1) * stride])
    });
    if aut.cycle_completed(start) {
        inc_ticks = 0;
        inc_path.clear();
    } else {
        heap.push((Reverse(root_h), 0, Reverse(0)));
    }

    let path_to = |nodes: &[Node], mut i: u32| {
        let mut p = Vec::new();
        while nodes[i as usize].parent != u32::MAX {
            p.push(aut.action_of(nodes[i as usize].action).unwrap_or(Action::Advance));
            i = nodes[i as usize].parent;
        }
        p.reverse();
        p
    };

    let mut lb = root_h.min(inc_ticks);
    // The probe: the exact search alone (see [`PROBE_WORK`]); then the local search.
    let size = (aut.n_robots() * aut.n_tasks()).max(1) as u64;
    let probe_at = budget.steps.saturating_add((PROBE_WORK / size).min(budget.left() / 10));
    let probe_until = opts.time_limit.map(|d| {
        let now = budget.elapsed();
        now + d.saturating_sub(now) / 10
    });
    let mut lns_done = !opts.improve;
    let mut report = |expanded: u64, steps: u64, inc: u64, lb: u64| {
        if let Some(p) = progress.as_mut() {
            p(&Progress {
                expanded,
                steps,
                incumbent_ticks: (inc != u64::MAX).then_some(inc),
                bound_ticks: lb,
            });
        }
    };
    report(0, budget.steps, inc_ticks, lb);
    let mut expanded = 0u64;
    let mut generated = 1u64;
    let mut s = start.clone();
    let mut pred = start.clone();
    let mut t = start.clone();
    let mut acts = Vec::new();
    let mut exhausted = true;
    let mut stopped_by_memory = false;
    let held = |keys: &Vec<u8>,
                nodes: &Vec<Node>,
                table: &hashbrown::HashTable<u32>,
                heap: &BinaryHeap<_>| {
        (keys.capacity()
            + nodes.capacity() * std::mem::size_of::<Node>()
            + table.capacity() * (std::mem::size_of::<u32>() + 1)
            + heap.capacity() * std::mem::size_of::<(Reverse<u64>, u64, Reverse<u32>)>())
            as u64
    };
    while let Some(&(Reverse(f), g, Reverse(id))) = heap.peek() {
        // Every run passes the start state, so no open state's value is below the
        // start's bound, whatever its own (cheaper) bound says.
        if f.max(root_h) >= inc_ticks {
            break;
        }
        if !lns_done
            && (budget.steps >= probe_at
                || (expanded % 16 == 0 && probe_until.is_some_and(|t| budget.elapsed() >= t)))
        {
            lns_done = true;
            let inc = (inc_ticks != u64::MAX).then_some(&inc_path[..]);
            if let Some((p, c)) = improve_phase(aut, start, inc, lb.max(f), opts, &mut budget) {
                if c < inc_ticks {
                    inc_ticks = c;
                    inc_path = p;
                    report(expanded, budget.steps, inc_ticks, lb);
                    continue;
                }
            }
        }
        if expanded % 16 == 0
            && opts.max_bytes.is_some_and(|m| held(&keys, &nodes, &table, &heap) >= m)
        {
            exhausted = false;
            stopped_by_memory = true;
            budget.hit = Some(Limit::Memory);
            break;
        }
        if opts.max_expansions.is_some_and(|m| expanded >= m) {
            exhausted = false;
            budget.hit = budget.hit.or(Some(Limit::Expansions));
            break;
        }
        if !budget.spend(1) {
            exhausted = false;
            break;
        }
        heap.pop();
        let node = &nodes[id as usize];
        if node.g < g {
            continue; // a better path to this state was found since
        }
        let last = node.last;
        let parent = node.parent;
        aut.unpack(&keys[id as usize * stride..id as usize * stride + kl], &mut s);
        if node.h == UNKNOWN {
            // Lazy evaluation of the strong bound: states are queued with the cheap
            // one and get the strong one when they first reach the front.
            let h = bound.eval_strong(aut, &s, &mut buf, &mut sc);
            nodes[id as usize].h = h.min(UNKNOWN as u64 - 1) as u32;
            if g.saturating_add(h) > f {
                heap.push((Reverse(g.saturating_add(h)), g, Reverse(id)));
                continue;
            }
        }
        lb = lb.max(f);
        if expanded % 4096 == 0 {
            report(expanded, budget.steps, inc_ticks, lb);
        }
        if last != NO_ACTOR {
            let p = parent as usize;
            aut.unpack(&keys[p * stride..p * stride + kl], &mut pred);
        }
        expanded += 1;
        if opts.dive_every > 0 && expanded % opts.dive_every == 0 {
            // Alternate the two dives: the bound-greedy one and the (costlier)
            // controller rollout.
            let cap = dive_max_steps(aut).min(budget.left() / 4);
            let dive = if (expanded / opts.dive_every) % 2 == 1 {
                greedy(aut, &bound, &s, max_actions, &mut budget, cap)
            } else {
                rollout_schedule(aut, &ev, &s, max_actions, &mut budget, cap)
            };
            if let Some((rest, dt)) = dive {
                if g + dt < inc_ticks {
                    inc_ticks = g + dt;
                    inc_path = path_to(&nodes, id);
                    inc_path.extend(rest);
                }
            }
        }
        aut.allowed(&s, &mut acts);
        for &a in &acts {
            let who = actor(a);
            if last != NO_ACTOR && who != NO_ACTOR && who < last && aut.is_allowed(&pred, a) {
                continue; // the reduction of the module documentation
            }
            let mut n_succ = 0;
            let mut put = |st: &State, g2: u64, n: &mut usize| {
                if *n == pool.len() {
                    pool.push(st.clone());
                    pool_g.push(g2);
                } else {
                    pool[*n].clone_from(st);
                    pool_g[*n] = g2;
                }
                *n += 1;
            };
            let branched = branch_outcomes
                && a == Action::Advance
                && match aut.advance_outcomes(&s, &mut outcomes) {
                    Ok(dt) => {
                        for (st, _) in outcomes.iter() {
                            put(st, g + dt as u64, &mut n_succ);
                        }
                        true
                    }
                    // Too many joint arrivals (`Automaton::new` rules this out).
                    Err(_) => false,
                };
            if !branched {
                t.clone_from(&s);
                let dt = take(aut, &mut t, a);
                put(&t, g + dt, &mut n_succ);
            }
            budget.steps += n_succ as u64;
            for (t, &g2) in pool[..n_succ].iter().zip(&pool_g[..n_succ]) {
                if aut.cycle_completed(t) {
                    if g2 < inc_ticks {
                        inc_ticks = g2;
                        inc_path = path_to(&nodes, id);
                        inc_path.push(a);
                    }
                    continue;
                }
                let mut f2 = g2 + bound.eval(aut, t, &mut buf);
                if f2 >= inc_ticks {
                    continue;
                }
                aut.pack(t, &mut key[..kl]);
                key[kl] = who;
                let hsh = hasher.hash_one(&key[..]);
                let found = table
                    .find(hsh, |&i| keys[i as usize * stride..(i as usize + 1) * stride] == key[..])
                    .copied();
                let aid = aut.action_id(a).unwrap_or(0);
                let nid = match found {
                    Some(i) => {
                        let n = &mut nodes[i as usize];
                        if n.g <= g2 {
                            continue;
                        }
                        n.g = g2;
                        n.parent = id;
                        n.action = aid;
                        if n.h != UNKNOWN {
                            f2 = f2.max(g2 + n.h as u64);
                            if f2 >= inc_ticks {
                                continue;
                            }
                        }
                        i
                    }
                    None => {
                        let i = nodes.len() as u32;
                        keys.extend_from_slice(&key);
                        nodes.push(Node { parent: id, action: aid, g: g2, h: UNKNOWN, last: who });
                        table.insert_unique(hsh, i, |&j| {
                            hasher.hash_one(&keys[j as usize * stride..(j as usize + 1) * stride])
                        });
                        i
                    }
                };
                generated += 1;
                heap.push((Reverse(f2), g2, Reverse(nid)));
            }
        }
    }
    if !lns_done && stopped_by_memory {
        // Out of memory for the exact search, not for the local one.
        budget.hit = None;
        let inc = (inc_ticks != u64::MAX).then_some(&inc_path[..]);
        if let Some((p, c)) = improve_phase(aut, start, inc, lb, opts, &mut budget) {
            if c < inc_ticks {
                inc_ticks = c;
                inc_path = p;
            }
        }
        budget.hit = Some(Limit::Memory);
    }
    let open_min = heap.peek().map(|&(Reverse(f), _, _)| f);
    // The loop ended without a break for the budget or memory: every state whose
    // bound is below the incumbent was expanded (an expansion queues all its
    // successors, whatever the budget), so the incumbent is optimal, even where a
    // seed, a dive or the local search met a limit meanwhile.
    let proven = exhausted || open_min.is_some_and(|f| f.max(root_h) >= inc_ticks);
    if proven {
        lb = inc_ticks;
    } else if let Some(f) = open_min {
        lb = lb.max(f).min(inc_ticks);
    }
    let found = inc_ticks != u64::MAX;
    SearchResult {
        actions: if found { inc_path } else { Vec::new() },
        cycle_ticks: found.then_some(inc_ticks),
        lower_bound_ticks: if found { lb } else { lb.min(u64::MAX - 1) },
        proven,
        root_bound_ticks: root_h,
        greedy_ticks,
        expanded,
        generated,
        seconds: t0.elapsed().as_secs_f64(),
        stopped_by_memory,
        stopped_by: if proven { None } else { budget.hit },
        steps: budget.steps,
        bytes: held(&keys, &nodes, &table, &heap),
    }
}

/// The local search ([`crate::lns`]) from the incumbent `inc`, with [`LNS_SHARE`] of
/// the steps and the time left (or, with neither bounded, [`default_steps`]; a
/// decoded action counts [`crate::lns::ACTIONS_PER_STEP`]th of a step).
fn improve_phase(
    aut: &Automaton,
    start: &State,
    inc: Option<&[Action]>,
    floor: u64,
    opts: &SearchOptions,
    budget: &mut Budget,
) -> Option<(Vec<Action>, u64)> {
    let left = budget.left();
    let steps = match (opts.max_steps, opts.time_limit) {
        (Some(_), _) => {
            ((left as f64 * LNS_SHARE) as u64).saturating_mul(crate::lns::ACTIONS_PER_STEP)
        }
        (None, Some(_)) => u64::MAX,
        (None, None) => default_steps(aut),
    };
    let deadline = opts.time_limit.map(|d| {
        let now = budget.elapsed();
        now + d.saturating_sub(now).mul_f64(LNS_SHARE)
    });
    let lo = crate::lns::LnsOptions {
        seed: opts.seed,
        threads: opts.threads,
        max_steps: steps,
        floor,
        deadline,
    };
    crate::lns::improve(aut, start, inc, &lo, budget)
}

/// One row of a schedule table: `robot` worked on `task` from tick `start` to `end`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ScheduleRow {
    pub robot: usize,
    pub task: usize,
    pub start: u64,
    pub end: u64,
}

/// A schedule replayed through the shield.
#[derive(Clone, Debug, PartialEq)]
pub struct Replay {
    pub ticks: u64,
    pub events: Vec<TraceEvent>,
    pub completed: bool,
}

/// Replay `actions` from the initial state, checking each against the shield; the
/// trace of phases. `Err` names the first action the shield does not allow.
pub fn replay(aut: &Automaton, actions: &[Action]) -> Result<Replay, String> {
    let mut rec = TraceRecorder::new(aut);
    let mut s = aut.initial();
    rec.start(&s);
    let mut ticks = 0u64;
    let mut acts = Vec::new();
    for (i, &a) in actions.iter().enumerate() {
        aut.allowed(&s, &mut acts);
        if !acts.contains(&a) {
            return Err(format!("step {i}: {} is not allowed", aut.action_name(a)));
        }
        ticks += take(aut, &mut s, a);
        rec.step(a, &s, ticks);
    }
    let completed = aut.cycle_completed(&s);
    Ok(Replay { ticks, events: rec.finish(), completed })
}

/// The working phases of a trace as schedule rows, sorted by start, robot.
pub fn schedule_rows(events: &[TraceEvent]) -> Vec<ScheduleRow> {
    let mut rows: Vec<ScheduleRow> = events
        .iter()
        .filter(|e| e.phase == Phase::Working)
        .filter_map(|e| {
            Some(ScheduleRow { robot: e.robot, task: e.task?, start: e.start, end: e.end })
        })
        .collect();
    rows.sort_by_key(|r| (r.start, r.robot));
    rows
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::automaton::tests::{robot, tasks};
    use crate::explore::{ExploreOptions, explore};
    use crate::spec::CellSpec;

    fn cell() -> CellSpec {
        let mut t = tasks(4);
        t[3].after = vec![0, 1];
        CellSpec {
            name: "s".into(),
            tick_s: 0.1,
            robots: vec![
                robot("A", vec![0, 1, 3], &[3, 4, 2], vec![2, 5, 3], 0.0, 5),
                robot("B", vec![1, 2, 3], &[2, 6, 3], vec![1, 3, 4], 0.0, 5),
            ],
            tasks: t,
            conflicts: Default::default(),
        }
    }

    #[test]
    fn matches_exploration() {
        let aut = Automaton::new(&cell()).unwrap();
        let space = explore(&aut, &ExploreOptions::default()).unwrap();
        let exact = space.min_expected_time().initial();
        let r = optimal(&aut, &SearchOptions { time_limit: None, ..Default::default() }).unwrap();
        assert!(r.proven);
        assert_eq!(r.cycle_ticks.unwrap() as f64, exact);
        assert!(r.root_bound_ticks as f64 <= exact);
        let rp = replay(&aut, &r.actions).unwrap();
        assert!(rp.completed);
        assert_eq!(rp.ticks, r.cycle_ticks.unwrap());
    }
}
