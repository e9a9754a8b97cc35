//! Lower bounds on the remaining cycle time beyond the per-task terms of
//! [`crate::plan::search::Bound::eval`] and the route bound of [`routes`]; each
//! module documents what it relaxes and why the result is admissible on every path,
//! interruptions included.
//!
//! * [`assign`]: a Lagrangian relaxation of sharing every remaining task out among
//!   the robots that reach it, each robot's load its work, a least move into (or out
//!   of) every task it does, its way home and its current job; pruned and searched
//!   over the cycle time as in the LP bound of unrelated parallel machines.
//! * [`tours`]: a Lagrangian relaxation over whole robot tours (each robot picks the
//!   set of remaining tasks it does, priced per task, its cost an exact tour from its
//!   Held–Karp table), over every remaining task where the route bound must drop
//!   some.
//! * [`partition`]: the exact optimum of the relaxation [`tours`] bounds from below,
//!   by counting the sharings that meet a cycle time (inclusion–exclusion, summed by
//!   eliminating tasks robot by robot), where the work allows.
//! * [`routes`]: the route bound, a min–max sharing of the remaining tasks over the
//!   robots' exact tours.
//!
//! What they share: `robots` (each robot's figures, when it is next free) and
//! [`tables`] (the Held–Karp tour tables); `ring` is the partition bound's
//! arithmetic. The bounds' scratch space is [`routes::RouteScratch`], which the search
//! keeps one of.

pub mod assign;
pub mod partition;
mod ring;
pub(crate) mod robots;
pub mod routes;
pub mod tables;
pub mod tours;
