//! Schedulers: every one chooses only among the shield's actions
//! ([`crate::Automaton::allowed`]), through the [`crate::sim::Scheduler`] trait.
//!
//! - [`Random`]: uniform, the baseline (the PRISM dtmc);
//! - [`greedy::Greedy`]: the action with the best controller evaluation ([`eval`]);
//! - [`mcts::Mcts`]: UCT at every decision, with chance nodes for interruptions;
//! - [`ql::QLearning`]: tabular Q-learning, the seed's variant and a finer default.

mod cache;
pub mod eval;
pub mod greedy;
pub mod mcts;
mod memo;
pub mod ql;

pub use crate::sim::Random;
pub use eval::{ActionEval, EvalMode, Evaluator};
