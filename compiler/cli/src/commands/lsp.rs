//! `cellc lsp`: the language server (`crate::lsp`) on standard input and output. It
//! reads and writes the process's own streams (the protocol's framing), not the
//! command's output streams; problems that end it go to `stderr`.

use std::io::Write;

use codespan_reporting::term::termcolor::WriteColor;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Accepted for clients that pass it; the server always speaks over stdio
    #[arg(long)]
    pub stdio: bool,
}

/// Exit codes: 0 after `shutdown` and `exit` (or when the client closes the input);
/// 1 when the connection failed.
pub fn run(_: &Args, _stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    match crate::lsp::run() {
        Ok(()) => 0,
        Err(e) => {
            let _ = writeln!(stderr, "error: cellc lsp: {e}");
            1
        }
    }
}
