//! What the subcommands share on the way from a file to the runtime, as the command
//! line does it: diagnostics rendered on standard error (warnings silenced by
//! `--quiet`), a usage problem as `error: …` with exit code 2, a cell with errors or
//! one that cannot run as exit code 1, and what was written said with its size.

use std::path::Path;
use std::sync::Arc;

use cell_runtime::model::automaton::Automaton;
use cell_runtime::model::spec::CellSpec;
use cell_runtime::sched::Evaluator;
use cellc::api::compile::{self, CompileError, NotRunnable};
use cellc::diagnostics::{self, Diagnostic};
use cellc::model::Cell;
use cellc::source::Sources;
use cellc::text::{count, plural_warnings};
use codespan_reporting::term::termcolor::WriteColor;

use crate::progress::Terminal;

/// Print `error: MSG` and return the exit code of a usage or I/O problem (2).
pub fn usage_error(stderr: &mut dyn WriteColor, msg: &str) -> i32 {
    let _ = writeln!(stderr, "error: {msg}");
    2
}

thread_local! {
    /// `--quiet`: [`report_diagnostics`] prints errors only. Set for one command line
    /// by [`quiet_scope`] (thread-local, so that in-process tests running side by side
    /// do not silence each other).
    static QUIET: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Run `f` with warnings of [`report_diagnostics`] silenced when `quiet` (restored
/// after).
pub fn quiet_scope<R>(quiet: bool, f: impl FnOnce() -> R) -> R {
    let before = QUIET.with(|q| q.replace(quiet));
    let r = f();
    QUIET.with(|q| q.set(before));
    r
}

/// Whether `--quiet` holds for the command line being run ([`quiet_scope`]).
pub fn quiet() -> bool {
    QUIET.with(|q| q.get())
}

/// Report the diagnostics of a compile of `path` like `check` does; the number of
/// errors. Under `--quiet` ([`quiet_scope`]) warnings are left out.
pub fn report_diagnostics(
    stderr: &mut dyn WriteColor,
    sources: &Sources,
    path: &Path,
    diags: &[Diagnostic],
) -> usize {
    let errors = diags.iter().filter(|d| d.is_error()).count();
    if quiet() {
        let errs: Vec<Diagnostic> = diags.iter().filter(|d| d.is_error()).cloned().collect();
        let _ = diagnostics::emit(stderr, sources, &errs);
        if errors > 0 {
            let _ = writeln!(
                stderr,
                "{}: {}",
                path.display(),
                count(errors as u64, "error")
            );
        }
        return errors;
    }
    let warnings = diags.len() - errors;
    let _ = diagnostics::emit(stderr, sources, diags);
    if errors > 0 {
        let _ = writeln!(
            stderr,
            "{}: {}{}",
            path.display(),
            count(errors as u64, "error"),
            plural_warnings(warnings)
        );
    } else if warnings > 0 {
        let _ = writeln!(
            stderr,
            "{}: ok{}",
            path.display(),
            plural_warnings(warnings)
        );
    }
    errors
}

/// `wrote PATH`, with the size when it is large enough to matter (1 MB or more).
pub fn wrote(path: &Path, bytes: usize) -> String {
    if bytes >= 1_000_000 {
        format!("wrote {} ({:.1} MB)", path.display(), bytes as f64 / 1e6)
    } else {
        format!("wrote {}", path.display())
    }
}

/// Compile a cell file through check and geometry to the runtime's spec
/// ([`compile::compile_file`]), reporting its diagnostics; `Err(exit code)` when it
/// cannot go on.
pub fn compile_spec(
    path: &Path,
    interrupt: Option<f64>,
    stderr: &mut dyn WriteColor,
) -> Result<(Sources, Cell, CellSpec), i32> {
    let phase = Terminal.spinner("compiling: check, tool paths, conflicts");
    let compiled = compile::compile_file(path, interrupt);
    drop(phase);
    match compiled {
        Ok(p) => {
            report_diagnostics(stderr, &p.sources, path, &p.diagnostics);
            Ok((p.sources, p.cell, p.spec))
        }
        Err(CompileError::Usage(msg)) => Err(usage_error(stderr, &msg)),
        Err(CompileError::Invalid {
            sources,
            diagnostics,
        }) => {
            report_diagnostics(stderr, &sources, path, &diagnostics);
            Err(1)
        }
        Err(CompileError::NoCell {
            sources,
            diagnostics,
            message,
        }) => {
            report_diagnostics(stderr, &sources, path, &diagnostics);
            Err(usage_error(stderr, &message))
        }
    }
}

/// Print why a cell cannot run; exit code 1.
fn not_runnable(stderr: &mut dyn WriteColor, e: NotRunnable) -> i32 {
    let _ = writeln!(stderr, "error: {}", e.message);
    if let Some(help) = e.help {
        let _ = writeln!(stderr, "  = help: {help}");
    }
    1
}

/// The runtime automaton of a compiled cell ([`compile::automaton`]), or exit code 1.
pub fn automaton_of(spec: &CellSpec, stderr: &mut dyn WriteColor) -> Result<Automaton, i32> {
    compile::automaton(spec).map_err(|e| not_runnable(stderr, e))
}

/// The automaton of a cell that runs cycles ([`compile::runnable`]), or exit code 1.
pub fn runnable_automaton(
    spec: &CellSpec,
    interrupt: Option<f64>,
    stderr: &mut dyn WriteColor,
) -> Result<Automaton, i32> {
    compile::runnable(spec, interrupt.is_some()).map_err(|e| not_runnable(stderr, e))
}

/// Compile `path` and make the automaton and evaluator (exit code on failure).
pub fn prepare(
    path: &Path,
    interrupt: Option<f64>,
    stderr: &mut dyn WriteColor,
) -> Result<(Arc<Automaton>, Arc<Evaluator>), i32> {
    let (_sources, _cell, spec) = compile_spec(path, interrupt, stderr)?;
    let aut = runnable_automaton(&spec, interrupt, stderr)?;
    let ev = Arc::new(Evaluator::new(&aut));
    Ok((Arc::new(aut), ev))
}

/// Write a Gantt chart of `events` to `out`; its size in bytes.
pub fn write_gantt(
    aut: &Automaton,
    title: &str,
    events: &[cell_runtime::sim::TraceEvent],
    out: &Path,
) -> Result<usize, String> {
    let spec = aut.spec();
    let robots: Vec<String> = spec.robots.iter().map(|r| r.name.clone()).collect();
    let tasks: Vec<String> = spec.tasks.iter().map(|t| t.name.clone()).collect();
    let svg = cellc::report::gantt::gantt_svg(title, &robots, &tasks, events, aut.tick_s());
    std::fs::write(out, &svg).map_err(|e| format!("cannot write `{}`: {e}", out.display()))?;
    Ok(svg.len())
}

/// The memory this process holds now, in bytes (`VmRSS` of `/proc/self/status`; `None`
/// where there is no such file).
pub fn resident_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// A count that must be at least 1 (`--cycles`).
pub fn at_least_one(s: &str) -> Result<u64, String> {
    match s.trim().parse::<u64>() {
        Ok(0) => Err("at least 1 is needed: no cycles would be run".into()),
        Ok(n) => Ok(n),
        Err(_) => Err(format!("`{s}` is not a whole number of 1 or more")),
    }
}
