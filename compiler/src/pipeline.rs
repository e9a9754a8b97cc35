//! The front of the compiler as one call: read a file, check it, then derive its
//! geometry, every problem a diagnostic in the result. The way on to the runtime
//! (lowering, the automaton) is `api::compile`.

use std::path::Path;
use std::time::{Duration, Instant};

use crate::check;
use crate::diagnostics::{self, Diagnostic};
use crate::geometry::{self, Cache, Layout, Timings};
use crate::model::Cell;
use crate::source::{FileId, Origin, Sources};

/// A checked cell with its derived layout. `cell` and `layout` are both `Some`
/// exactly when no error was found; `diagnostics` holds every error and warning of
/// both stages, sorted by position.
pub struct Compiled {
    pub cell: Option<Cell>,
    pub layout: Option<Layout>,
    pub diagnostics: Vec<Diagnostic>,
    /// How long the checks took (reading the model files among them).
    pub check_time: Duration,
    /// How long each phase of the geometry took, and what the cache did.
    pub timings: Timings,
}

/// Check the file `file` (already in `sources`) and derive its geometry, with the
/// geometry cache the environment sets ([`Cache::from_env`]).
pub fn compile(sources: &mut Sources, file: FileId) -> Compiled {
    compile_with(sources, file, &Cache::from_env())
}

/// [`compile`] with a given geometry cache.
pub fn compile_with(sources: &mut Sources, file: FileId, cache: &Cache) -> Compiled {
    let start = Instant::now();
    let checked = check::check(sources, file);
    finish(checked, start.elapsed(), cache, geometry::derive_with)
}

/// [`compile`] for text that is not on disk.
pub fn compile_text(sources: &mut Sources, name: &str, text: &str) -> Compiled {
    let start = Instant::now();
    let checked = check::check_text(sources, name, text);
    finish(
        checked,
        start.elapsed(),
        &Cache::from_env(),
        geometry::derive_with,
    )
}

/// Like [`compile`], but keeps the layout of a cell whose only errors are the
/// deadlock checks (for `cellc plot`, which should show why).
pub fn compile_for_plot(sources: &mut Sources, file: FileId) -> Compiled {
    let start = Instant::now();
    let checked = check::check(sources, file);
    finish(
        checked,
        start.elapsed(),
        &Cache::from_env(),
        geometry::derive_all_with,
    )
}

type Derive = fn(&Cell, &Cache) -> (Option<Layout>, Vec<Diagnostic>, Timings);

fn finish(
    checked: check::Checked,
    check_time: Duration,
    cache: &Cache,
    derive: Derive,
) -> Compiled {
    let mut diags = checked.diagnostics;
    let Some(cell) = checked.cell else {
        return Compiled {
            cell: None,
            layout: None,
            diagnostics: diags,
            check_time,
            timings: Timings::default(),
        };
    };
    let (layout, more, timings) = derive(&cell, cache);
    diags.extend(more);
    // A cycle too long to count in ticks (E0206) stops the pipeline like any error.
    let too_long = layout
        .as_ref()
        .and_then(|l| geometry::cycle::cycle_bound(&cell, l));
    let ok = layout.is_some() && too_long.is_none();
    diags.extend(too_long);
    diagnostics::sort(&mut diags);
    Compiled {
        cell: ok.then_some(cell),
        layout,
        diagnostics: diags,
        check_time,
        timings,
    }
}

/// Read and check a file without its geometry; I/O problems are returned as a message.
/// `cellc check` runs the whole pipeline.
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
