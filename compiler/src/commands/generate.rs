//! `cellc gen`: print a generated, valid cell (the generator is `crate::generate`).

use std::io::Write;

use codespan_reporting::term::termcolor::WriteColor;

use crate::generate::{self, GenOptions};
use crate::pipeline::usage_error;

pub fn run(opts: GenOptions, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    match generate::generate(&opts) {
        Ok(text) => {
            let _ = write!(stdout, "{text}");
            0
        }
        Err(msg) => usage_error(stderr, &msg),
    }
}
