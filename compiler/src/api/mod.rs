//! The typed API over the compiler and the runtime: every analysis a command runs,
//! with its options and results as values, for the command line, Python and the tests
//! alike. It never prints: long work reports to a [`progress::Progress`] handed in,
//! warnings come back in the results, and errors are values.
//!
//! `compile` (a file to a program the runtime runs) → `schedulers` (the registry) and
//! `cycles` (cycles run under one) → `optimal`, `explore`, `verify` and `shard` (the
//! analyses, and `partial`, the bounds of `explore` on an MDP too large for it);
//! `chain` solves the chain of one scheduler; `scale` and `search` are what they share; `cdf` draws a scheduler's cycle-time
//! distribution.

pub mod cdf;
pub mod chain;
pub mod compile;
pub mod cycles;
pub mod explore;
pub mod optimal;
pub mod partial;
pub mod progress;
pub mod scale;
pub mod schedulers;
pub mod search;
pub mod shard;
pub mod verify;
