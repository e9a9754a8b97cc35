//! The minimum cycle time of a deterministic cell (no interruptions) by best-first
//! search (A*) over the automaton's actions, anytime within a budget.
//!
//! * Actions come from the shield only ([`crate::Automaton::allowed`]).
//! * The cost `g` is elapsed ticks; only `advance` adds to it. Between two advances the
//!   scheduler takes zero-time actions (assign, home, recover), each robot at most once
//!   (an acting robot becomes busy: every move takes at least one tick).
//! * Bounds: a state is queued with the cheap [`Bound::eval`] and, when it first
//!   reaches the front, gets the route bound of [`crate::plan::bounds::routes`] too
//!   ([`Bound::eval_strong`]) and is queued again if its `f` rose. The start state
//!   gets every bound with its one-off budget ([`Bound::eval_root`]), the Lagrangian
//!   relaxations of [`crate::plan::bounds`] included. All are admissible on every path,
//!   interruptions included.
//! * Duplicate detection: a hash table from the packed state ([`crate::Automaton::pack`]) plus
//!   the last robot that acted in the current instant to the least `g` seen.
//! * Anytime: the search is seeded with a greedy schedule, dives from the expanded
//!   states now and then (the bound-greedy schedule and the controller's rollout in
//!   turn), and when the budget (time, expansions or memory) runs out returns the
//!   best schedule found and the best proven lower bound (the least `f` still open).
//! * [`best_case`] runs the same search on a stochastic cell with every outcome of
//!   `advance` as a successor; [`expected_lower_bound`] turns its result into a bound
//!   on every policy's mean.
//!
//! The parts: `options` (what a search may spend, and what it returns), `bound`
//! (the admissible bounds it prunes with), `seed` (the schedules followed greedily
//! from a state: seeds and dives), `astar` (the best-first loop), `replay`
//! (schedules through the shield, as traces and tables).

mod astar;
mod bound;
mod options;
mod replay;
mod seed;

#[cfg(test)]
mod tests;

pub use astar::{best_case, best_case_with_progress, optimal, optimal_with_progress, search_from};
pub use bound::{Bound, BoundParts, expected_lower_bound, lower_bound};
pub use options::{
    DEFAULT_MAX_BYTES, DEFAULT_MAX_STEPS, DEFAULT_THREADS, DEFAULT_WORK, LNS_SHARE,
    PARTITION_WORK_PER_EXPANSION, PARTITION_WORK_PER_STEP, PROBE_WORK, Progress, SearchError,
    SearchOptions, SearchResult, default_steps,
};
pub use replay::{Replay, ScheduleRow, replay, schedule_rows};
