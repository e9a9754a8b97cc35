//! cell-runtime: the runtime automaton of a production cell.
//!
//! It knows nothing of the cell language: the compiler lowers its checked model into a
//! [`model::spec::CellSpec`] and builds the automaton from it. This crate holds the
//! shield, the simulator, statistical model checking, exact analysis, the search for
//! optimal schedules, the schedulers and the model at run time, in folders that depend
//! on one another in one direction only:
//!
//! - [`model`]: the cell and its automaton (the shield); depends on nothing else here;
//! - [`sim`]: runs of the automaton and what watches them (formulas, the monitor,
//!   statistical model checking); on `model`;
//! - [`analysis`]: the explicit state space and exact values over it; on `model`, `sim`;
//! - [`sched`]: the online schedulers and their controller evaluation; on `model`, `sim`;
//! - [`plan`]: the optimal schedule of a cell (search, local search, lower bounds,
//!   re-planning); on `model`, `sim`, `sched`;
//! - [`control`]: the model at run time (executor, learner, environment for learning);
//!   on `model`, `sim`, `sched`.

pub mod analysis;
pub mod control;
pub mod model;
pub mod plan;
pub mod sched;
pub mod sim;

pub use model::automaton::{Action, Automaton, Outcomes, Phase, RobotState, State};
