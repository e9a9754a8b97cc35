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
    diagnostics::sort(&mut diags);
    let ok = layout.is_some();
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

/// Report the diagnostics of a compile like `check` does; the number of errors.
pub fn report_compiled(
    stderr: &mut dyn WriteColor,
    sources: &Sources,
    path: &Path,
    compiled: &crate::pipeline::Compiled,
) -> usize {
    let errors = compiled.diagnostics.iter().filter(|d| d.is_error()).count();
    let warnings = compiled.diagnostics.len() - errors;
    let _ = diagnostics::emit(stderr, sources, &compiled.diagnostics);
    if errors > 0 {
        let _ = writeln!(
            stderr,
            "{}: {} error{}{}",
            path.display(),
            errors,
            if errors == 1 { "" } else { "s" },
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
) -> Result<(Sources, crate::model::Cell, cell_runtime::spec::CellSpec), i32> {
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
    let compiled = crate::pipeline::compile(&mut sources, id);
    if report_compiled(stderr, &sources, path, &compiled) > 0 {
        return Err(1);
    }
    let (Some(cell), Some(layout)) = (compiled.cell, compiled.layout) else {
        return Err(usage_error(
            stderr,
            &format!("`{}` holds no cell (a library?)", path.display()),
        ));
    };
    let mut spec = crate::lower::automaton::spec(&cell, &layout);
    if let Some(p) = interrupt {
        spec.set_interrupt(p);
    }
    Ok((sources, cell, spec))
}

/// The runtime automaton of a compiled cell, or exit code 1 with a clear error when
/// the cell cannot run (the checker accepts a cell without robots with a warning, but
/// its tasks can never be done).
pub fn automaton_of(
    spec: &cell_runtime::spec::CellSpec,
    stderr: &mut dyn WriteColor,
) -> Result<cell_runtime::automaton::Automaton, i32> {
    cell_runtime::automaton::Automaton::new(spec).map_err(|e| {
        let _ = writeln!(stderr, "error: cell `{}` cannot run: {}", spec.name, e.0);
        1
    })
}
