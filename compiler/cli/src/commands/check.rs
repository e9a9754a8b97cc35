//! `cellc check`: the language checks and geometry of each file, as text or JSON.
//!
//! Every file is checked, also after one that cannot be read: that one is an I/O
//! problem (exit 2) in text mode, and an E0006 diagnostic in the JSON, so that the JSON
//! stays valid and holds the other files' diagnostics.

use std::io::Write;
use std::path::PathBuf;

use codespan_reporting::term::termcolor::WriteColor;
use serde::Serialize;

use crate::common::usage_error;
use cellc::diagnostics::{self, Code, Severity};
use cellc::pipeline::load;
use cellc::source::Sources;
use cellc::text::{count, plural_warnings};

#[derive(Serialize)]
struct CheckJson {
    diagnostics: Vec<diagnostics::JsonDiagnostic>,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The files to check
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Print the diagnostics as JSON on stdout instead of text on stderr
    #[arg(long)]
    pub json: bool,
    /// Print how long the checks and each phase of the geometry took, and what the
    /// geometry cache did, on stderr
    #[arg(long)]
    pub timings: bool,
}

pub fn run(a: &Args, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    let (files, json) = (&a.files, a.json);

    let mut any_error = false;
    let mut unreadable = false;
    let mut all_json = Vec::new();
    for path in files {
        let mut sources = Sources::new();
        // The whole front of the compiler: the language checks, then geometry.
        let checked = match load(&mut sources, path) {
            Ok(id) => {
                let _phase = crate::progress::Terminal.spinner(&format!(
                    "checking {}: language, tool paths, conflicts",
                    path.display()
                ));
                cellc::pipeline::compile(&mut sources, id)
            }
            Err(msg) => {
                unreadable = true;
                if json {
                    all_json.push(diagnostics::JsonDiagnostic {
                        code: Code::E0006.as_str(),
                        severity: Severity::Error,
                        message: msg,
                        file: path.display().to_string(),
                        line: 0,
                        column: 0,
                        labels: Vec::new(),
                    });
                } else {
                    usage_error(stderr, &msg);
                }
                continue;
            }
        };
        if a.timings {
            let _ = writeln!(stderr, "{}", timings_line(path, &checked));
        }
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
        let empty = checked.diagnostics.iter().any(|d| d.code == Code::W0603);
        let summary = match (&checked.cell, errors) {
            (Some(c), 0) => format!(
                "ok: {} (cell `{}`: {}, {}, {}{})",
                path.display(),
                c.name,
                count(c.robots.len() as u64, "robot"),
                count(c.tasks.len() as u64, "task"),
                count(c.properties.len() as u64, "property|properties"),
                plural_warnings(warnings)
            ),
            (None, 0) if empty => format!(
                "ok: {} (declares nothing{})",
                path.display(),
                plural_warnings(warnings)
            ),
            (None, 0) => format!(
                "ok: {} (a library{})",
                path.display(),
                plural_warnings(warnings)
            ),
            _ => format!(
                "{}: {}{}",
                path.display(),
                count(errors as u64, "error"),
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
    if unreadable { 2 } else { i32::from(any_error) }
}

/// `--timings`: the checks, the geometry and its phases (those that took any time),
/// the cache's outcome and the distance queries.
fn timings_line(path: &std::path::Path, c: &cellc::pipeline::Compiled) -> String {
    let t = &c.timings;
    let ms = |d: std::time::Duration| format!("{:.1} ms", d.as_secs_f64() * 1000.0);
    let phases: Vec<String> = t
        .phases()
        .iter()
        .filter(|(_, d)| !d.is_zero())
        .map(|(n, d)| format!("{n} {}", ms(*d)))
        .collect();
    format!(
        "timings: {}: check {}, geometry {} ({}); cache: {}; {}, {}",
        path.display(),
        ms(c.check_time),
        ms(t.total),
        if phases.is_empty() {
            "nothing derived".to_string()
        } else {
            phases.join(", ")
        },
        t.cache.as_str(),
        count(t.distance_queries, "distance query|distance queries"),
        count(t.planned_motions, "planned motion")
    )
}
