//! What a search may spend ([`SearchOptions`] and the defaults, scaled to the cell by
//! [`default_steps`]), why it cannot run ([`SearchError`]), and what it returns
//! ([`SearchResult`], and [`Progress`] while it runs).

use super::bound::expected_lower_bound;
use crate::model::automaton::{Action, Automaton};
use crate::plan::budget::Limit;
use std::time::Duration;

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
    /// [`crate::plan::lns::ACTIONS_PER_STEP`]th (`None`: unlimited). It bounds every phase, the seeds
    /// included, so a result within it is the same on every machine.
    pub max_steps: Option<u64>,
    /// Expand this many states between two greedy dives (0: no dives).
    pub dive_every: u64,
    /// Bound on the bytes the search holds (states, keys, hash table, queue); past it
    /// the search stops as at the end of its budget and says so
    /// ([`SearchResult::stopped_by_memory`]). `None`: unbounded.
    pub max_bytes: Option<u64>,
    /// Improve the incumbent by the local search of [`crate::plan::lns`] when the exact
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

/// The partition bound's work at the start state ([`crate::plan::bounds::partition`], in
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
pub(super) fn dive_max_steps(aut: &Automaton) -> u64 {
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
    /// The lower bound of the start state alone ([`super::lower_bound`]).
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

    /// For a [`super::best_case`] result of `aut`: the bound on every policy's mean cycle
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
