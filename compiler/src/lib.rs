//! cellc: the compiler for multi-robot production cells.
//!
//! The pipeline: [`syntax`] (lexer and parser) → [`check`] (names, units, kinds,
//! dependencies) → [`model::Cell`] → geometry and lowering (later stages).

pub mod check;
pub mod cli;
pub mod diagnostics;
pub mod generate;
pub mod model;
pub mod source;
pub mod stdlib;
pub mod syntax;
