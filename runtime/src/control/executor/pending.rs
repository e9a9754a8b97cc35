//! A reload accepted and waiting for its moment ([`PendingReload`]), and when an
//! accepted reload applies ([`ReloadWhen`]): what the executor holds of a reload
//! between [`super::Executor::reload`] and the switch.

use crate::model::automaton::Automaton;
use crate::sched::Evaluator;
use crate::sim::Scheduler;
use std::sync::Arc;

/// A reload accepted and waiting for its moment.
pub struct PendingReload {
    pub(super) aut: Arc<Automaton>,
    pub(super) ev: Arc<Evaluator>,
    pub(super) sched: Box<dyn Scheduler>,
    /// Structure changed: wait for the cycle boundary.
    pub(super) at_cycle_end: bool,
    /// The reason last logged for waiting (logged once per reason).
    pub(super) waiting: Option<String>,
    /// What names the reloaded file (echoed in `reloaded` and `switched`).
    pub(super) digest: String,
}

/// When an accepted reload applies.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReloadWhen {
    /// From the next command on (geometry and timings only).
    Now,
    /// Waiting for the current motions to be free of conflict under the new relation.
    AfterConflicts,
    /// At the next cycle boundary (robots or tasks changed).
    NextCycle,
}
