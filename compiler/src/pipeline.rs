//! The front of the compiler as one call: check, then geometry.

use crate::check;
use crate::diagnostics::{self, Diagnostic};
use crate::geometry::{self, Layout};
use crate::model::Cell;
use crate::source::{FileId, Sources};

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
