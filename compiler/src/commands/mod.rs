//! The implementations of the subcommands (`cli.rs` holds the argument definitions
//! and dispatches here). Each takes its parsed options and the output streams, and
//! returns the exit code. What they share on the way to the runtime is in
//! `pipeline.rs`.
pub mod check;
pub mod compare;
pub mod evaluate;
pub mod explain;
pub mod explore;
pub mod fmt;
pub mod generate;
pub mod learn;
pub mod learning;
pub mod lsp;
pub mod merge;
pub mod optimal;
pub mod plot;
pub mod prism;
pub mod run;
pub mod serve;
pub mod show;
pub mod twin;
pub mod verify;
