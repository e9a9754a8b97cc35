//! `cellc check`: the language checks and geometry of each file, as text or JSON.

use std::io::Write;
use std::path::PathBuf;

use codespan_reporting::term::termcolor::WriteColor;
use serde::Serialize;

use crate::diagnostics;
use crate::pipeline::{load, plural_warnings, usage_error};
use crate::source::Sources;

#[derive(Serialize)]
struct CheckJson {
    diagnostics: Vec<diagnostics::JsonDiagnostic>,
}

pub fn run(
    files: &[PathBuf],
    json: bool,
    stdout: &mut dyn Write,
    stderr: &mut dyn WriteColor,
) -> i32 {
    let mut any_error = false;
    let mut all_json = Vec::new();
    for path in files {
        let mut sources = Sources::new();
        // The whole front of the compiler: the language checks, then geometry.
        let checked = match load(&mut sources, path) {
            Ok(id) => crate::pipeline::compile(&mut sources, id),
            Err(msg) => return usage_error(stderr, &msg),
        };
        let errors = checked.diagnostics.iter().filter(|d| d.is_error()).count();
        let warnings = checked.diagnostics.len() - errors;
        any_error |= errors > 0;
        if json {
            all_json.extend(
                checked
                    .diagnostics
                    .iter()
                    .map(|d| diagnostics::to_json(&sources, d)),
            );
            continue;
        }
        let _ = diagnostics::emit(stderr, &sources, &checked.diagnostics);
        let summary = match (&checked.cell, errors) {
            (Some(c), 0) => format!(
                "ok: {} (cell `{}`: {} robots, {} tasks, {} properties{})",
                path.display(),
                c.name,
                c.robots.len(),
                c.tasks.len(),
                c.properties.len(),
                plural_warnings(warnings)
            ),
            (None, 0) => format!(
                "ok: {} (a library{})",
                path.display(),
                plural_warnings(warnings)
            ),
            _ => format!(
                "{}: {} error{}{}",
                path.display(),
                errors,
                if errors == 1 { "" } else { "s" },
                plural_warnings(warnings)
            ),
        };
        let _ = writeln!(stderr, "{summary}");
    }
    if json {
        let out = CheckJson {
            diagnostics: all_json,
        };
        let _ = serde_json::to_writer_pretty(&mut *stdout, &out);
        let _ = writeln!(stdout);
    }
    i32::from(any_error)
}
