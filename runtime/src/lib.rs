//! cell-runtime: the runtime automaton of a production cell.
//!
//! It knows nothing of the cell language: the compiler builds the automaton from its
//! checked model. This crate will hold the shield, the simulator, statistical model
//! checking, exact analysis and the schedulers.
