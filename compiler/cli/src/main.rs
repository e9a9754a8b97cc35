//! The `cellc` binary: the command line of [`cellc_cli`] on the process's arguments and
//! streams, its result the exit code.

fn main() {
    std::process::exit(cellc_cli::main());
}
