//! cell-runtime: the runtime automaton of a production cell.
//!
//! It knows nothing of the cell language: the compiler lowers its checked model into a
//! [`spec::CellSpec`] and builds the automaton from it. This crate holds the shield, the
//! simulator, statistical model checking, exact analysis and the schedulers.

pub mod automaton;
pub mod bounds;
pub mod exact;
pub mod executor;
pub mod explore;
pub mod gym;
pub mod learn;
pub mod lns;
pub mod monitor;
pub mod props;
pub mod replan;
pub mod routes;
pub mod sched;
pub mod search;
pub mod sim;
pub mod smc;
pub mod spec;

pub use automaton::{Action, Automaton, Outcomes, Phase, RobotState, State};
