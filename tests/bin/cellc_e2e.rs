//! The `cellc` program, built inside the test package so that the end-to-end tests
//! (`tests/serve.rs`) can start it as a real process: `cargo test -p cellc-tests`
//! builds this binary and passes its path in `CARGO_BIN_EXE_cellc-e2e`.

fn main() {
    std::process::exit(cellc_cli::main());
}
