//! cell-runtime: the runtime automaton of a production cell.
//!
//! It knows nothing of the cell language: the compiler lowers its checked model into a
//! [`model::spec::CellSpec`] and builds the automaton from it. This crate holds the
//! shield, the simulator, statistical model checking, exact analysis, the search for
//! optimal schedules, the schedulers, the model at run time and the digital twin's
//! plant, in folders that depend on one another in one direction only:
//!
//! - [`model`]: the cell and its automaton (the shield); depends on nothing else here;
//! - [`sim`]: runs of the automaton and what watches them (formulas, the monitor,
//!   statistical model checking); on `model`;
//! - [`analysis`]: the explicit state space and exact values over it; on `model`, `sim`;
//! - [`sched`]: the online schedulers and their controller evaluation; on `model`, `sim`;
//! - [`plan`]: the optimal schedule of a cell (search, local search, lower bounds,
//!   re-planning); on `model`, `sim`, `sched`;
//! - [`control`]: the model at run time (executor, learner, environment for learning);
//!   on `model`, `sim`, `sched`;
//! - [`twin`]: the digital twin's plant, a simulated cell that answers the executor's
//!   protocol; on `model`, `sim` and the executor's protocol.

pub mod analysis;
pub mod control;
pub mod model;
pub mod plan;
pub mod sched;
pub mod sim;
pub mod twin;

pub use model::automaton::{Action, Automaton, Outcomes, Phase, RobotState, State};
