//! What the twin says at the end: the summary's figures, which the command prints as
//! text or JSON.

use serde::Serialize;

/// The summary the twin prints.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Summary {
    pub cell: String,
    pub cycles: u64,
    pub mean_cycle_s: f64,
    /// The mean of the cycle times the executor reported (those received).
    pub executor_mean_cycle_s: f64,
    pub executor_cycles_seen: u64,
    pub violations: u64,
    pub first_violations: Vec<String>,
    pub events: u64,
    pub commands: u64,
    pub interruptions: u64,
    pub rejected: u64,
    pub duplicates: u64,
    pub malformed: u64,
    pub delayed: u64,
    pub reconnects: u64,
    /// Reloads of the cell file that the executor accepted and the twin followed.
    pub reloads: u64,
    /// Of those, the ones in effect (`switched`).
    pub switches: u64,
    /// Conflicts under a new relation between motions that were already current when
    /// the geometry changed (not counted as violations).
    pub excused: u64,
    /// Why the twin stopped before its cycles (a stall, the executor gone), if it did:
    /// not a violation.
    pub stopped: Option<String>,
    pub wall_s: f64,
}
