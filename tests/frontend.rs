//! Tests of the front end (lexer, parser, checker, diagnostics and the `check`,
//! `explain` and `gen` commands) and of the command line's edges (`edges.rs`), over the fixtures in `fixtures/`. One test binary,
//! so that it links once.

#[path = "frontend/cli.rs"]
mod cli;
#[path = "frontend/edges.rs"]
mod edges;
#[path = "frontend/fixtures.rs"]
mod fixtures;
#[path = "frontend/fuzz.rs"]
mod fuzz;
#[path = "frontend/recovery.rs"]
mod recovery;
