//! Between the compiler's spans and diagnostics and the protocol's ranges and URIs.

use std::path::PathBuf;

use lsp_types::{
    DiagnosticRelatedInformation, DiagnosticSeverity, Location, NumberOrString, Position, Range,
    Url,
};

use cellc::diagnostics::{Diagnostic, Severity};
use cellc::ide::{Analysis, LineIndex};
use cellc::source::{FileId, Origin, Span};

/// The range of a span in its file.
pub fn range(a: &Analysis, span: Span) -> Range {
    let text = a.sources.text(span.file);
    let idx = LineIndex::new(text);
    let (l0, c0) = idx.position(text, span.start as usize);
    let (l1, c1) = idx.position(text, span.end as usize);
    Range::new(Position::new(l0, c0), Position::new(l1, c1))
}

/// The byte offset of a position in the main file.
pub fn offset(a: &Analysis, p: Position) -> usize {
    let text = a.text();
    LineIndex::new(text).offset(text, p.line, p.character)
}

/// Where the standard library is written out for editors to open (read-only).
fn std_dir() -> PathBuf {
    std::env::temp_dir().join(format!("cellc-std-{}", env!("CARGO_PKG_VERSION")))
}

/// The URI of a file of the analysis: the document itself, a file on disk, or the
/// embedded standard library written out read-only.
pub fn uri(a: &Analysis, main: &Url, file: FileId) -> Option<Url> {
    if file == a.main {
        return Some(main.clone());
    }
    match a.sources.origin(file) {
        Origin::Disk(p) => Url::from_file_path(p).ok(),
        Origin::Std(name) => {
            let path = std_dir().join(format!("{name}.cell"));
            let text = a.sources.text(file);
            if std::fs::read_to_string(&path).ok().as_deref() != Some(text) {
                let _ = std::fs::create_dir_all(path.parent()?);
                if let Ok(meta) = std::fs::metadata(&path) {
                    let mut perm = meta.permissions();
                    #[allow(clippy::permissions_set_readonly_false)]
                    perm.set_readonly(false);
                    let _ = std::fs::set_permissions(&path, perm);
                }
                std::fs::write(&path, text).ok()?;
                let mut perm = std::fs::metadata(&path).ok()?.permissions();
                perm.set_readonly(true);
                let _ = std::fs::set_permissions(&path, perm);
            }
            Url::from_file_path(&path).ok()
        }
        Origin::Memory => None,
    }
}

/// A link to the explanation of a code (`cellc explain`), written out as a Markdown
/// file beside the standard library.
fn explanation(code: cellc::diagnostics::Code) -> Option<Url> {
    let path = std_dir()
        .join("explain")
        .join(format!("{}.md", code.as_str()));
    if !path.exists() {
        let (title, text) = code.explain();
        std::fs::create_dir_all(path.parent()?).ok()?;
        std::fs::write(&path, format!("# {}: {title}\n\n{text}\n", code.as_str())).ok()?;
    }
    Url::from_file_path(&path).ok()
}

pub fn location(a: &Analysis, main: &Url, span: Span) -> Option<Location> {
    Some(Location::new(uri(a, main, span.file)?, range(a, span)))
}

/// A diagnostic of the compiler as the protocol's: its code, the help and notes in
/// the message, secondary labels as related information. A diagnostic in an imported
/// file is shown at the start of the document, naming the file.
pub fn diagnostic(a: &Analysis, main: &Url, d: &Diagnostic) -> lsp_types::Diagnostic {
    let (range, prefix) = match &d.primary {
        Some(p) if p.span.file == a.main => (range(a, p.span), String::new()),
        Some(p) => {
            let (line, col) = a.sources.line_col(p.span.file, p.span.start);
            (
                Range::default(),
                format!("in {}:{line}:{col}: ", a.sources.name(p.span.file)),
            )
        }
        None => (Range::default(), String::new()),
    };
    let mut message = format!("{prefix}{}", d.message);
    if let Some(p) = &d.primary {
        if !p.message.is_empty() {
            message.push_str(&format!(" ({})", p.message));
        }
    }
    for n in &d.notes {
        message.push_str(&format!("\nnote: {n}"));
    }
    if let Some(h) = &d.help {
        message.push_str(&format!("\nhelp: {h}"));
    }
    message.push_str(&format!(
        "\n(`cellc explain {}` says more)",
        d.code.as_str()
    ));
    let related: Vec<DiagnosticRelatedInformation> = d
        .secondary
        .iter()
        .filter_map(|l| {
            Some(DiagnosticRelatedInformation {
                location: location(a, main, l.span)?,
                message: l.message.clone(),
            })
        })
        .collect();
    lsp_types::Diagnostic {
        range,
        severity: Some(match d.severity() {
            Severity::Error => DiagnosticSeverity::ERROR,
            Severity::Warning => DiagnosticSeverity::WARNING,
        }),
        code: Some(NumberOrString::String(d.code.as_str())),
        code_description: explanation(d.code).map(|href| lsp_types::CodeDescription { href }),
        source: Some("cellc".into()),
        message,
        related_information: (!related.is_empty()).then_some(related),
        tags: None,
        data: None,
    }
}
