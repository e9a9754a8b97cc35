//! `cellc fmt`: rewrite `.cell` files in the canonical layout (`cellc::format`), or
//! with `--check` list the files that would change. `-` reads standard input and
//! writes standard output.

use std::io::{Read, Write};
use std::path::PathBuf;

use codespan_reporting::term::termcolor::WriteColor;

use crate::common::usage_error;
use cellc::diagnostics;
use cellc::format::{FormatError, format};
use cellc::source::{Origin, Sources};

/// Exit codes: 0 all formatted (or, with `--check`, nothing would change); 1 a file
/// has syntax errors or `--check` found a file that would change; 2 an I/O problem.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The files to format, or `-`
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Change nothing: list the files that would change and exit 1 if any would
    #[arg(long)]
    pub check: bool,
}

pub fn run(a: &Args, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    let (files, check) = (&a.files, a.check);

    let mut status = 0;
    for path in files {
        let stdin = path.as_os_str() == "-";
        let text = if stdin {
            let mut s = String::new();
            if let Err(e) = std::io::stdin().read_to_string(&mut s) {
                return usage_error(stderr, &format!("cannot read standard input: {e}"));
            }
            s
        } else {
            match std::fs::read(path) {
                Ok(bytes) => match String::from_utf8(bytes) {
                    Ok(s) => s,
                    Err(_) => {
                        return usage_error(
                            stderr,
                            &format!("`{}` is not UTF-8 text", path.display()),
                        );
                    }
                },
                Err(e) => {
                    return usage_error(stderr, &format!("cannot read `{}`: {e}", path.display()));
                }
            }
        };
        let name = if stdin {
            "<stdin>".to_string()
        } else {
            path.display().to_string()
        };
        let mut sources = Sources::new();
        let id = sources.add(name.clone(), text.clone(), Origin::Memory);
        let formatted = match format(id, &text) {
            Ok(f) => f,
            Err(FormatError::Syntax(diags)) => {
                let _ = diagnostics::emit(stderr, &sources, &diags);
                let _ = writeln!(stderr, "{name}: not formatted (syntax errors)");
                status = 1;
                continue;
            }
            Err(FormatError::Internal(msg)) => {
                let _ = writeln!(stderr, "error: internal formatter error on {name}: {msg}");
                status = 1;
                continue;
            }
        };
        if check {
            if formatted != text {
                let _ = writeln!(stdout, "{name}");
                status = 1;
            }
        } else if stdin {
            let _ = stdout.write_all(formatted.as_bytes());
        } else if formatted != text {
            if let Err(e) = std::fs::write(path, formatted) {
                return usage_error(stderr, &format!("cannot write `{}`: {e}", path.display()));
            }
        }
    }
    status
}
