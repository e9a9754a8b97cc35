//! Exact analysis over the explicit state space: [`explore`] builds it (and the
//! minimum expected time, the random scheduler's time, the optimal scheduler),
//! [`exact`] computes every property's value over one cycle on it.

pub mod exact;
pub mod explore;
