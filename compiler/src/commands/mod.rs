//! The implementations of the runtime-facing subcommands (`cli.rs` holds the argument
//! definitions and dispatches here). Each takes its parsed options and the output
//! streams, and returns the exit code.
pub mod verify;

pub mod compare;
pub mod evaluate;
pub mod optimal;
pub mod run;
