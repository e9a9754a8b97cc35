//! Diagnostics: one type for every problem any stage reports, with a stable code, a
//! primary span, secondary labels, notes and a help line. This is the one place where
//! they turn into codespan-reporting diagnostics (for the terminal) and into JSON.

mod code;
mod explain;

pub use code::{Code, Severity};

use std::io;

use codespan_reporting::diagnostic as cs;
use codespan_reporting::term;
use serde::Serialize;

use crate::source::{FileId, Sources, Span};

/// One message, pointing at the source.
#[derive(Clone, Debug, PartialEq)]
pub struct Label {
    pub span: Span,
    pub message: String,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Diagnostic {
    pub code: Code,
    pub message: String,
    pub primary: Option<Label>,
    pub secondary: Vec<Label>,
    pub notes: Vec<String>,
    pub help: Option<String>,
}

impl Diagnostic {
    pub fn new(code: Code, message: impl Into<String>) -> Diagnostic {
        Diagnostic {
            code,
            message: message.into(),
            primary: None,
            secondary: Vec::new(),
            notes: Vec::new(),
            help: None,
        }
    }

    pub fn primary(mut self, span: Span, message: impl Into<String>) -> Diagnostic {
        self.primary = Some(Label {
            span,
            message: message.into(),
        });
        self
    }

    pub fn secondary(mut self, span: Span, message: impl Into<String>) -> Diagnostic {
        self.secondary.push(Label {
            span,
            message: message.into(),
        });
        self
    }

    pub fn note(mut self, note: impl Into<String>) -> Diagnostic {
        self.notes.push(note.into());
        self
    }

    pub fn help(mut self, help: impl Into<String>) -> Diagnostic {
        self.help = Some(help.into());
        self
    }

    pub fn severity(&self) -> Severity {
        self.code.severity()
    }

    pub fn is_error(&self) -> bool {
        self.severity() == Severity::Error
    }

    fn to_codespan(&self) -> cs::Diagnostic<FileId> {
        let d = match self.severity() {
            Severity::Error => cs::Diagnostic::error(),
            Severity::Warning => cs::Diagnostic::warning(),
        };
        let mut labels = Vec::new();
        if let Some(p) = &self.primary {
            labels.push(cs::Label::primary(p.span.file, p.span.range()).with_message(&p.message));
        }
        for s in &self.secondary {
            labels.push(cs::Label::secondary(s.span.file, s.span.range()).with_message(&s.message));
        }
        let mut notes = self.notes.clone();
        if let Some(h) = &self.help {
            notes.push(format!("help: {h}"));
        }
        d.with_code(self.code.as_str())
            .with_message(&self.message)
            .with_labels(labels)
            .with_notes(notes)
    }
}

/// Whether any diagnostic is an error.
pub fn has_errors(diags: &[Diagnostic]) -> bool {
    diags.iter().any(Diagnostic::is_error)
}

/// Sort diagnostics by file and position, errors before warnings at the same place.
pub fn sort(diags: &mut [Diagnostic]) {
    diags.sort_by_key(|d| {
        let (f, s) = d
            .primary
            .as_ref()
            .map_or((u32::MAX, 0), |p| (p.span.file.0, p.span.start));
        (f, s, d.severity() == Severity::Warning)
    });
}

fn config() -> term::Config {
    term::Config::default()
}

/// Render diagnostics as plain text (no colour), the form the snapshot tests keep.
pub fn render_plain(sources: &Sources, diags: &[Diagnostic]) -> String {
    let cfg = config();
    let mut out = String::new();
    for d in diags {
        match term::emit_into_string(&cfg, sources, &d.to_codespan()) {
            Ok(s) => out.push_str(&s),
            Err(e) => out.push_str(&format!("{}: {} ({e})\n", d.code.as_str(), d.message)),
        }
    }
    out
}

/// Render diagnostics to a terminal stream (coloured when the stream supports it).
pub fn emit(
    writer: &mut dyn term::termcolor::WriteColor,
    sources: &Sources,
    diags: &[Diagnostic],
) -> io::Result<()> {
    let cfg = config();
    for d in diags {
        term::emit_to_write_style(writer, &cfg, sources, &d.to_codespan())
            .map_err(io::Error::other)?;
    }
    Ok(())
}

#[derive(Serialize)]
pub struct JsonLabel {
    pub message: String,
    pub line: usize,
    pub column: usize,
}

#[derive(Serialize)]
pub struct JsonDiagnostic {
    pub code: String,
    pub severity: Severity,
    pub message: String,
    pub file: String,
    pub line: usize,
    pub column: usize,
    pub labels: Vec<JsonLabel>,
}

/// The machine-readable form of one diagnostic (`cellc check --json`).
pub fn to_json(sources: &Sources, d: &Diagnostic) -> JsonDiagnostic {
    let (file, line, column) = match &d.primary {
        Some(p) => {
            let (l, c) = sources.line_col(p.span.file, p.span.start);
            (sources.name(p.span.file).to_string(), l, c)
        }
        None => (String::new(), 0, 0),
    };
    let labels = d
        .primary
        .iter()
        .chain(&d.secondary)
        .map(|l| {
            let (line, column) = sources.line_col(l.span.file, l.span.start);
            JsonLabel {
                message: l.message.clone(),
                line,
                column,
            }
        })
        .collect();
    JsonDiagnostic {
        code: d.code.as_str(),
        severity: d.severity(),
        message: d.message.clone(),
        file,
        line,
        column,
        labels,
    }
}

/// The closest candidate by edit distance, if close enough to be a plausible typo.
pub fn did_you_mean<'a>(
    name: &str,
    candidates: impl IntoIterator<Item = &'a str>,
) -> Option<&'a str> {
    let limit = name.chars().count().div_ceil(3).max(1);
    candidates
        .into_iter()
        .filter(|c| *c != name)
        .map(|c| (strsim::damerau_levenshtein(name, c), c))
        .filter(|(d, c)| *d <= limit || c.eq_ignore_ascii_case(name))
        .min_by_key(|(d, c)| (*d, *c))
        .map(|(_, c)| c)
}
