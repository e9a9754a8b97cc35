//! The documents a language server holds open: each one's text and version, its
//! analysis (made when first asked for after a change), the last model that checked,
//! and the state of its geometry run.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use cellc::diagnostics::Diagnostic;
use cellc::ide::Analysis;
use cellc::model::Cell;
use lsp_types::Url;

/// The open documents by URI.
pub(crate) type Docs = BTreeMap<Url, Doc>;

/// One open document.
pub(crate) struct Doc {
    pub text: String,
    pub version: i32,
    pub path: Option<PathBuf>,
    /// The analysis of `text`; `None` when the text changed since.
    pub analysis: Option<Analysis>,
    /// The last checked model of this document, for hovers while it has errors.
    pub last_good: Option<Cell>,
    /// Geometry's diagnostics for `version`, once derived.
    pub geometry: Option<Vec<Diagnostic>>,
    /// When geometry is due.
    pub geometry_due: Option<Instant>,
    /// Geometry is being derived on its own thread (for some version).
    pub geometry_running: bool,
}

impl Doc {
    pub fn analysis(&mut self) -> &Analysis {
        if self.analysis.is_none() {
            let a = Analysis::new(self.path.as_deref(), &self.text);
            if let Some(c) = &a.cell {
                self.last_good = Some(c.clone());
            }
            self.analysis = Some(a);
        }
        self.analysis.as_ref().expect("just set")
    }
}
