//! Loading a file and, transitively, everything it imports.
//!
//! `import std.NAME;` reads the embedded standard library; `import "path.cell";` and
//! `import a.b;` (the file `a/b.cell`) resolve against the importing file's folder.
//! Each file is loaded once (a diamond of imports is fine); an import that leads back to
//! a file still being loaded is an import cycle (E0402). Imported files may only hold
//! kinds (E0403).

use std::path::PathBuf;

use crate::diagnostics::{Code, Diagnostic, did_you_mean};
use crate::source::{FileId, Origin, Sources, Span};
use crate::stdlib;
use crate::syntax::{self, ast};

pub struct Loaded {
    /// Every file that parsed, in the order loading finished (imports before importers).
    pub files: Vec<(FileId, ast::File)>,
    /// Whether any file had lexical or syntax errors.
    pub syntax_errors: bool,
}

impl Loaded {
    pub fn get(&self, id: FileId) -> Option<&ast::File> {
        self.files.iter().find(|(f, _)| *f == id).map(|(_, a)| a)
    }
}

struct Loader<'a> {
    sources: &'a mut Sources,
    diags: &'a mut Vec<Diagnostic>,
    files: Vec<(FileId, ast::File)>,
    /// Files being loaded, with the import that led into each (for cycle reports).
    stack: Vec<(FileId, Option<Span>)>,
    syntax_errors: bool,
}

/// Parse `main` (already in `sources`) and load its imports.
pub fn load(sources: &mut Sources, main: FileId, diags: &mut Vec<Diagnostic>) -> Loaded {
    let mut loader = Loader {
        sources,
        diags,
        files: Vec::new(),
        stack: Vec::new(),
        syntax_errors: false,
    };
    loader.visit(main, None);
    Loaded {
        files: loader.files,
        syntax_errors: loader.syntax_errors,
    }
}

impl Loader<'_> {
    fn visit(&mut self, id: FileId, via: Option<Span>) {
        let text = self.sources.text(id).to_string();
        let (tree, syntax_diags) = syntax::parse(id, &text);
        if !syntax_diags.is_empty() {
            self.syntax_errors |= syntax_diags.iter().any(Diagnostic::is_error);
            self.diags.extend(syntax_diags);
        }
        let Some(tree) = tree else { return };
        self.stack.push((id, via));
        for import in &tree.imports {
            let Some(target) = self.resolve(id, import) else {
                continue;
            };
            if let Some(pos) = self.stack.iter().position(|(f, _)| *f == target) {
                self.report_cycle(pos, import.span);
                continue;
            }
            if self.files.iter().any(|(f, _)| *f == target) {
                continue;
            }
            self.visit(target, Some(import.span));
            if let Some((_, imported)) = self.files.iter().find(|(f, _)| *f == target) {
                if let ast::Body::Cell(c) = &imported.body {
                    self.diags.push(
                        Diagnostic::new(
                            Code::E0403,
                            format!(
                                "`{}` holds a cell and cannot be imported",
                                self.sources.name(target)
                            ),
                        )
                        .primary(import.span, "imported here")
                        .secondary(c.name.span, "the cell it holds")
                        .help("only files holding nothing but `kind` declarations can be imported"),
                    );
                }
            }
        }
        self.stack.pop();
        self.files.push((id, tree));
    }

    fn report_cycle(&mut self, pos: usize, closing: Span) {
        let names: Vec<String> = self.stack[pos..]
            .iter()
            .map(|(f, _)| self.sources.name(*f).to_string())
            .collect();
        let mut d = Diagnostic::new(
            Code::E0402,
            format!("import cycle: {} -> {}", names.join(" -> "), names[0]),
        )
        .primary(closing, "this import closes the cycle");
        for (_, via) in &self.stack[pos + 1..] {
            if let Some(span) = via {
                d = d.secondary(*span, "imported here");
            }
        }
        self.diags
            .push(d.help("move the shared kinds into a file that both can import"));
    }

    /// Find (loading its text if new) the file an import names.
    fn resolve(&mut self, from: FileId, import: &ast::Import) -> Option<FileId> {
        match &import.target {
            ast::ImportTarget::Path(parts) if parts[0].name == "std" => {
                let name: Vec<&str> = parts[1..].iter().map(|p| p.name.as_str()).collect();
                let name = name.join("/");
                let origin = Origin::Std(name.clone());
                if let Some(id) = self.sources.find(&origin) {
                    return Some(id);
                }
                match stdlib::get(&name) {
                    Some(text) => Some(self.sources.add(format!("std/{name}.cell"), text, origin)),
                    None => {
                        let mut d = Diagnostic::new(
                            Code::E0401,
                            format!("no standard library `std.{}`", name.replace('/', ".")),
                        )
                        .primary(import.span, "not found");
                        let libs = stdlib::LIBRARIES.iter().map(|(n, _)| *n);
                        d = match did_you_mean(&name, libs) {
                            Some(s) => d.help(format!("did you mean `std.{s}`?")),
                            None => d.help(format!(
                                "the standard library has: {}",
                                stdlib::LIBRARIES
                                    .iter()
                                    .map(|(n, _)| format!("std.{n}"))
                                    .collect::<Vec<_>>()
                                    .join(", ")
                            )),
                        };
                        self.diags.push(d);
                        None
                    }
                }
            }
            ast::ImportTarget::Path(parts) => {
                let mut rel = PathBuf::new();
                for p in parts {
                    rel.push(&p.name);
                }
                rel.set_extension("cell");
                self.load_disk(from, rel, import.span)
            }
            ast::ImportTarget::File(path, _) => {
                self.load_disk(from, PathBuf::from(path), import.span)
            }
        }
    }

    fn load_disk(&mut self, from: FileId, rel: PathBuf, span: Span) -> Option<FileId> {
        let dir = self
            .sources
            .dir(from)
            .map(PathBuf::from)
            .unwrap_or_default();
        let path = dir.join(&rel);
        let canonical = std::fs::canonicalize(&path).unwrap_or_else(|_| path.clone());
        let origin = Origin::Disk(canonical.clone());
        if let Some(id) = self.sources.find(&origin) {
            return Some(id);
        }
        // Shown as the importing file is shown, not as an absolute path, so that
        // diagnostics read the same on every machine.
        let shown = std::path::Path::new(self.sources.name(from))
            .parent()
            .map_or_else(|| rel.clone(), |p| p.join(&rel));
        match std::fs::read_to_string(&canonical) {
            Ok(text) => Some(self.sources.add(shown.display().to_string(), text, origin)),
            Err(e) => {
                self.diags.push(
                    Diagnostic::new(Code::E0401, format!("cannot import `{}`", rel.display()))
                        .primary(span, format!("{}: {}", shown.display(), describe_io(&e)))
                        .help("imports are resolved relative to the folder of the importing file; `import std.robots;` needs no file"),
                );
                None
            }
        }
    }
}

fn describe_io(e: &std::io::Error) -> String {
    match e.kind() {
        std::io::ErrorKind::NotFound => "no such file".into(),
        std::io::ErrorKind::InvalidData => "not UTF-8 text".into(),
        _ => e.to_string(),
    }
}
