//! The subcommands, one module each: its arguments (`Args`, a clap struct) and its
//! `run`, which takes them and the output streams and returns the exit code. What they
//! share is in `crate::common`; what they compute comes from `cellc::api`.
pub mod bridge;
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
