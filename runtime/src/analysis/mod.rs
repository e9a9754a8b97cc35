//! Exact analysis over the explicit state space: [`explore`] builds it, [`values`]
//! solves it for the minimum expected time, the random scheduler's time and the
//! maximum collision probability (and reads the optimal scheduler off), and [`exact`]
//! computes every property's value over one cycle on it; [`interval`] gives both their
//! iterations a proved upper bound, so that every value carries its error.
//! [`distribution`] gives the cycle time's distribution on a chain, and [`drn`] writes
//! a chain in Storm's explicit format. [`partial`] bounds the optimum of a cell too
//! large to explore whole, valuing the unexplored states from below by a lower bound and
//! from above by the exactly computed [`fallback`] schedule. [`levels`] explores the
//! chain of one scheduler up to a number of interruptions, and [`tail`] bounds what lies
//! beyond for every scheduler.

pub mod distribution;
pub mod drn;
pub mod exact;
pub mod explore;
pub mod fallback;
pub mod interval;
pub mod levels;
pub mod partial;
pub mod tail;
pub mod values;
