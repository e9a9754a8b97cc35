//! The incumbent side of [`crate::plan::search`]: schedules in a compact form, a decoder
//! that turns one into actions under the shield, and a local search over the compact
//! form (late-acceptance hill climbing over large neighbourhoods), run as a portfolio
//! of seeded streams on several threads.
//!
//! # The compact form
//! A [`Plan`] says which robot does each task and gives the tasks one priority order.
//! Each robot works through its own tasks in that order. Two flags per task let a
//! plan ask for waiting: a held task starts only once every task before it in the
//! order has started, and a task may be reached by way of home (out of the others'
//! way).
//!
//! # The decoder
//! [`Decoder::run`] simulates the cell from the start state, taking only actions that
//! [`crate::Automaton::allowed`] returns, so every decoded schedule is valid by construction
//! (the search replays it through the shield and the monitor all the same). In every
//! state it takes, among the allowed zero-time actions:
//! 1. a `recover` of a broken robot;
//! 2. the assign of a robot's next task (the most urgent one first, by the order;
//!    a held task not before all tasks ranked above it have started; first the way
//!    home for a task reached by way of home);
//! 3. a robot's way home once its tasks are all done;
//!
//! and otherwise lets time pass. When nothing is allowed but sending robots home (no
//! robot busy, no next task startable: some robot standing at a task blocks the move
//! another one needs), it sends home the standing robot whose next task is the least
//! urgent, and goes on. A plan whose decoding deadlocks or runs past its bound of
//! actions decodes to nothing. Each action taken counts one step of the budget.
//!
//! # The local search
//! The start plans are the incumbent's (its assigns, in order, are a plan), a
//! constructed one and reroutes of both (their routes improved with the conflicts
//! relaxed away, [`moves::Moves::reroute`]); stream `k` starts from the `k`-th best of those
//! not far behind the best. Each stream repeatedly changes the current plan by one
//! random move, decodes it, and keeps it if it is no worse than the plan of some
//! iterations ago (late acceptance) or than the current one. Cost: the cycle time first, then the sum of the squares
//! of the robots' end times (which gives the search a slope across schedules of
//! equal cycle time). Moves: shift one task to another place in the order; give a
//! task to another robot that reaches it (and shift it a little); swap two tasks in
//! the order; exchange the robots of two tasks; move a block of tasks; set or clear
//! a task's flag; ruin and recreate (take out a few related tasks and put them back
//! where an estimate from the current schedule's timing says they cost least,
//! [`moves::Moves::ruin_recreate`]).
//!
//! # Determinism
//! The search runs in epochs. In an epoch each of `threads` streams climbs a fixed
//! number of steps on from where it stood (a stream whose best has not improved for
//! ten epochs starts again from the best plan of all, after a few random moves), with
//! the generator
//! [`crate::sim::path_rng`]`(seed, epoch * threads + stream)`; after the epoch the
//! best plan of the streams is taken, ties to the lower stream. So the result depends
//! on the seed, the step budget and the thread count, never on which thread finishes
//! first; only a time limit (which cuts an epoch short) makes it depend on the machine.
//!
//! # The parts
//! `decode` (the compact form and its decoder), `start` (the start plans),
//! `moves` (the neighbourhoods), `streams` (the seeded streams, their epochs and
//! the merge).

mod decode;
mod moves;
mod start;
mod streams;

#[cfg(test)]
mod tests;

pub use decode::{
    ACTIONS_PER_STEP, Cost, Decoder, HOLD, Plan, UNPLANNED, VIA_HOME, max_decode_actions,
};
pub use start::construct;
pub use streams::LnsOptions;
pub(crate) use streams::improve;
