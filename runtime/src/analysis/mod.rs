//! Exact analysis over the explicit state space: [`explore`] builds it, [`values`]
//! solves it for the minimum expected time, the random scheduler's time and the
//! maximum collision probability (and reads the optimal scheduler off), and [`exact`]
//! computes every property's value over one cycle on it.

pub mod exact;
pub mod explore;
pub mod values;
