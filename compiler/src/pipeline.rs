//! The front of the compiler as one call: check, then geometry; and the steps every
//! subcommand shares on the way to the runtime (read a file, report its diagnostics,
//! lower it to the runtime's spec and automaton). Nothing here knows the command line.

use std::path::Path;

use codespan_reporting::term::termcolor::WriteColor;

use crate::check;
use crate::diagnostics::{self, Diagnostic};
use crate::geometry::{self, Layout};
use crate::model::Cell;
use crate::source::{FileId, Origin, Sources};

/// A checked cell with its derived layout. `cell` and `layout` are both `Some`
/// exactly when no error was found; `diagnostics` holds every error and warning of
/// both stages, sorted by position.
pub struct Compiled {
    pub cell: Option<Cell>,
    pub layout: Option<Layout>,
    pub diagnostics: Vec<Diagnostic>,
}

/// Check the file `file` (already in `sources`) and derive its geometry.
pub fn compile(sources: &mut Sources, file: FileId) -> Compiled {
    finish(check::check(sources, file), geometry::derive)
}

/// [`compile`] for text that is not on disk.
pub fn compile_text(sources: &mut Sources, name: &str, text: &str) -> Compiled {
    finish(check::check_text(sources, name, text), geometry::derive)
}

/// Like [`compile`], but keeps the layout of a cell whose only errors are the
/// deadlock checks (for `cellc plot`, which should show why).
pub fn compile_for_plot(sources: &mut Sources, file: FileId) -> Compiled {
    finish(check::check(sources, file), geometry::derive_all)
}

fn finish(
    checked: check::Checked,
    derive: fn(&Cell) -> (Option<Layout>, Vec<Diagnostic>),
) -> Compiled {
    let mut diags = checked.diagnostics;
    let Some(cell) = checked.cell else {
        return Compiled {
            cell: None,
            layout: None,
            diagnostics: diags,
        };
    };
    let (layout, more) = derive(&cell);
    diags.extend(more);
    // A cycle too long to count in ticks (E0206) stops the pipeline like any error.
    let too_long = layout
        .as_ref()
        .and_then(|l| check::cycle::cycle_bound(&cell, l));
    let ok = layout.is_some() && too_long.is_none();
    diags.extend(too_long);
    diagnostics::sort(&mut diags);
    Compiled {
        cell: ok.then_some(cell),
        layout,
        diagnostics: diags,
    }
}

/// Print `error: MSG` and return the exit code of a usage or I/O problem (2).
pub fn usage_error(stderr: &mut dyn WriteColor, msg: &str) -> i32 {
    let _ = writeln!(stderr, "error: {msg}");
    2
}

/// returned as a message. `cellc check` runs the whole pipeline.
pub fn load_and_check(sources: &mut Sources, path: &Path) -> Result<check::Checked, String> {
    let id = load(sources, path)?;
    Ok(check::check(sources, id))
}

/// Read a file into `sources`; I/O problems are returned as a message.
pub fn load(sources: &mut Sources, path: &Path) -> Result<crate::source::FileId, String> {
    let text = std::fs::read(path).map_err(|e| format!("cannot read `{}`: {e}", path.display()))?;
    let text =
        String::from_utf8(text).map_err(|_| format!("`{}` is not UTF-8 text", path.display()))?;
    let canonical = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    Ok(sources.add(path.display().to_string(), text, Origin::Disk(canonical)))
}

thread_local! {
    /// `--quiet`: [`report_compiled`] prints errors only. Set for one command line by
    /// [`quiet_scope`] (thread-local, so that in-process tests running side by side do
    /// not silence each other).
    static QUIET: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Run `f` with warnings of [`report_compiled`] silenced when `quiet` (restored after).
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

/// Report the diagnostics of a compile like `check` does; the number of errors. Under
/// `--quiet` ([`quiet_scope`]) warnings are left out.
pub fn report_compiled(
    stderr: &mut dyn WriteColor,
    sources: &Sources,
    path: &Path,
    compiled: &crate::pipeline::Compiled,
) -> usize {
    let errors = compiled.diagnostics.iter().filter(|d| d.is_error()).count();
    if QUIET.with(|q| q.get()) {
        let errs: Vec<Diagnostic> = compiled
            .diagnostics
            .iter()
            .filter(|d| d.is_error())
            .cloned()
            .collect();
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
    let warnings = compiled.diagnostics.len() - errors;
    let _ = diagnostics::emit(stderr, sources, &compiled.diagnostics);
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

/// `n` and `word`, plural unless `n` is 1: "1 tick", "3 ticks", "0 robots". Words
/// whose plural is not `word + s` pass it with a `|`: `count(2, "property|properties")`.
pub fn count(n: u64, word: &str) -> String {
    let (one, many) = match word.split_once('|') {
        Some((a, b)) => (a.to_string(), b.to_string()),
        None => (word.to_string(), format!("{word}s")),
    };
    format!("{n} {}", if n == 1 { one } else { many })
}

/// `wrote PATH`, with the size when it is large enough to matter (1 MB or more).
pub fn wrote(path: &Path, bytes: usize) -> String {
    if bytes >= 1_000_000 {
        format!("wrote {} ({:.1} MB)", path.display(), bytes as f64 / 1e6)
    } else {
        format!("wrote {}", path.display())
    }
}

pub fn plural_warnings(n: usize) -> String {
    match n {
        0 => String::new(),
        1 => ", 1 warning".into(),
        n => format!(", {n} warnings"),
    }
}

/// Compile a cell file through check and geometry to the runtime's spec, reporting
/// diagnostics; `Err(exit code)` when it cannot go on.
pub fn compile_spec(
    path: &Path,
    interrupt: Option<f64>,
    stderr: &mut dyn WriteColor,
) -> Result<
    (
        Sources,
        crate::model::Cell,
        cell_runtime::model::spec::CellSpec,
    ),
    i32,
> {
    if let Some(p) = interrupt {
        if !(0.0..=1.0).contains(&p) {
            return Err(usage_error(
                stderr,
                &format!("--interrupt must be a probability in [0, 1], not {p}"),
            ));
        }
    }
    let mut sources = Sources::new();
    let id = load(&mut sources, path).map_err(|msg| usage_error(stderr, &msg))?;
    let phase = crate::progress::Phase::start("compiling: check, tool paths, conflicts");
    let compiled = crate::pipeline::compile(&mut sources, id);
    drop(phase);
    if report_compiled(stderr, &sources, path, &compiled) > 0 {
        return Err(1);
    }
    let (Some(cell), Some(layout)) = (compiled.cell, compiled.layout) else {
        return Err(usage_error(
            stderr,
            &format!(
                "`{}` holds no cell to run (it is a library, or declares nothing)",
                path.display()
            ),
        ));
    };
    let mut spec = crate::lower::automaton::spec(&cell, &layout);
    if let Some(p) = interrupt {
        spec.set_interrupt(p);
    }
    Ok((sources, cell, spec))
}

/// A digest of a compilation's own text: every file read from disk or handed over
/// (the main file and its imports, not the embedded standard library), in load order.
/// `cellc serve` sends it with a reload and `cellc twin` checks that it read the same.
pub fn source_digest(sources: &Sources) -> String {
    let texts: Vec<&str> = sources
        .ids()
        .filter(|&id| !matches!(sources.origin(id), crate::source::Origin::Std(_)))
        .map(|id| sources.text(id))
        .collect();
    cell_runtime::model::spec::text_digest(&texts)
}

/// The runtime automaton of a compiled cell, or exit code 1 with a clear error when
/// the cell cannot run (the checker accepts a cell without robots with a warning, but
/// its tasks can never be done).
pub fn automaton_of(
    spec: &cell_runtime::model::spec::CellSpec,
    stderr: &mut dyn WriteColor,
) -> Result<cell_runtime::model::automaton::Automaton, i32> {
    cell_runtime::model::automaton::Automaton::new(spec).map_err(|e| {
        let _ = writeln!(stderr, "error: cell `{}` cannot run: {}", spec.name, e.0);
        1
    })
}

/// [`automaton_of`] for the commands that run cycles (`run`, `compare`, `optimal`,
/// `verify`): first exit 1 with the reason when a cheap structural analysis proves
/// that no cycle can complete ([`cell_runtime::model::spec::CellSpec::never_done`]), instead
/// of simulating or searching for nothing.
pub fn runnable_automaton(
    spec: &cell_runtime::model::spec::CellSpec,
    interrupt: Option<f64>,
    stderr: &mut dyn WriteColor,
) -> Result<cell_runtime::model::automaton::Automaton, i32> {
    let never = spec.never_done();
    if let Some(&t) = never.first() {
        let robots: Vec<&str> = spec
            .robots
            .iter()
            .filter(|r| r.reach.contains(&t))
            .map(|r| r.name.as_str())
            .collect();
        let who = match robots.as_slice() {
            [one] => format!("{one}, which is"),
            many => format!("{}, each", many.join(" and ")),
        };
        let more = match never.len() {
            1 => String::new(),
            n => format!(
                "; neither can {} of the cell's {}",
                count(n as u64 - 1, "other task"),
                spec.tasks.len()
            ),
        };
        let _ = writeln!(
            stderr,
            "error: no cycle of cell `{}` can complete: task `{}` is reached only by {who} interrupted on every arrival (interrupt 1), so it is never done{more}",
            spec.name, spec.tasks[t].name,
        );
        let why = if interrupt.is_some() {
            "`--interrupt` sets every robot's probability: use one below 1"
        } else {
            "give one of those robots an `interrupt` below 1"
        };
        let _ = writeln!(stderr, "  = help: {why}");
        return Err(1);
    }
    automaton_of(spec, stderr)
}

/// A duration on the command line: a number and any duration unit of the cell language
/// (`ms`, `s`, `min`, `h`, with or without a space), or a plain number of seconds.
pub fn parse_duration(s: &str) -> Result<std::time::Duration, String> {
    let t = s.trim();
    let split = t
        .find(|c: char| c.is_ascii_alphabetic() && c != 'e' && c != 'E')
        .unwrap_or(t.len());
    let (num, unit) = (t[..split].trim(), t[split..].trim());
    let scale = if unit.is_empty() {
        Some(1.0)
    } else {
        check::units::UNITS
            .iter()
            .find(|(u, d, _)| *u == unit && *d == check::units::Dim::Duration)
            .map(|(_, _, f)| *f)
    };
    let units = "ms, s, min or h";
    let Some(scale) = scale else {
        let why = if unit == "m" {
            " (`m` is metres in the cell language; minutes are `min`)".to_string()
        } else {
            format!(" (a duration takes {units})")
        };
        return Err(format!("`{s}`: unknown unit `{unit}`{why}"));
    };
    match num.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 && v * scale < 1e9 => {
            Ok(std::time::Duration::from_secs_f64(v * scale))
        }
        _ => Err(format!(
            "`{s}` is not a duration such as 10s, 500ms or 10min ({units})"
        )),
    }
}

/// The memory this process holds now, in bytes (`VmRSS` of `/proc/self/status`; `None`
/// where there is no such file).
pub fn resident_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}
