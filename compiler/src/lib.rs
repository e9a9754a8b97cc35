//! cellc: the compiler for multi-robot production cells.
//!
//! The pipeline: [`syntax`] (lexer and parser) → [`check`] (names, units, kinds,
//! dependencies) → [`model::Cell`] → [`geometry`] (tool paths, move times, conflicts)
//! → lowering (later stages). [`pipeline::compile`] runs check and geometry in one call.

pub mod api;
pub mod check;
pub mod diagnostics;
pub mod format;
pub mod generate;
pub mod geometry;
pub mod ide;
pub mod journal;
pub mod kinematics;
pub mod lower;
pub mod model;
pub mod pipeline;
pub mod report;
pub mod rewrite;
pub mod source;
pub mod stdlib;
pub mod syntax;
pub mod text;
