//! One run of the checker over a file, kept for the editor's queries: the syntax trees
//! of the file and its imports, the last checked model, and the index of every declared
//! name with its uses (built from the trees, so that it exists while the file has
//! errors); definition, references and the outline are answered here.

use std::path::{Path, PathBuf};

use crate::check;
use crate::diagnostics::Diagnostic;
use crate::model::Cell;
use crate::source::{FileId, Origin, Sources, Span};
use crate::syntax::ast::{self, Ident, Item, StateKind};

/// What sort of thing a name names.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum SymKind {
    Cell,
    Robot,
    Task,
    Kind,
    Obstacle,
    Property,
    /// An imported file (its definition is the start of the file).
    File,
}

impl SymKind {
    pub fn noun(self) -> &'static str {
        match self {
            SymKind::Cell => "cell",
            SymKind::Robot => "robot",
            SymKind::Task => "task",
            SymKind::Kind => "kind",
            SymKind::Obstacle => "obstacle",
            SymKind::Property => "property",
            SymKind::File => "file",
        }
    }
}

/// One declared name with every place it is used.
#[derive(Clone, Debug)]
pub struct Symbol {
    pub kind: SymKind,
    pub name: String,
    /// The name in its declaration.
    pub def: Span,
    /// The whole declaration.
    pub decl: Span,
    pub refs: Vec<Span>,
}

/// One run of the checker over a file, with the index of its names.
pub struct Analysis {
    pub sources: Sources,
    pub main: FileId,
    /// The syntax trees of the file and of every file it imports.
    pub trees: Vec<(FileId, ast::File)>,
    /// The checked model of this text (`None` while it has errors).
    pub cell: Option<Cell>,
    /// The language checks' diagnostics (geometry's are added by the caller).
    pub diagnostics: Vec<Diagnostic>,
    pub symbols: Vec<Symbol>,
}

impl Analysis {
    /// Check `text` as the file at `path` (imports resolve against its folder; `None`
    /// for text with no file).
    pub fn new(path: Option<&Path>, text: &str) -> Analysis {
        let mut sources = Sources::new();
        let (name, origin) = match path {
            Some(p) => (
                p.display().to_string(),
                Origin::Disk(std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf())),
            ),
            None => ("untitled.cell".to_string(), Origin::Memory),
        };
        let main = sources.add(name, text, origin);
        let (checked, loaded) = check::check_keeping_trees(&mut sources, main);
        let mut a = Analysis {
            sources,
            main,
            trees: loaded.files,
            cell: checked.cell,
            diagnostics: checked.diagnostics,
            symbols: Vec::new(),
        };
        a.symbols = Indexer::new(&a).run();
        a
    }

    pub fn text(&self) -> &str {
        self.sources.text(self.main)
    }

    pub fn tree(&self, id: FileId) -> Option<&ast::File> {
        self.trees.iter().find(|(f, _)| *f == id).map(|(_, t)| t)
    }

    /// The symbol whose name (declaration or use) is under `offset` in the main file.
    pub fn symbol_at(&self, offset: usize) -> Option<(usize, Span)> {
        let hit = |s: &Span| {
            s.file == self.main && (s.start as usize) <= offset && offset <= s.end as usize
        };
        for (i, sym) in self.symbols.iter().enumerate() {
            if hit(&sym.def) {
                return Some((i, sym.def));
            }
            if let Some(r) = sym.refs.iter().find(|r| hit(r)) {
                return Some((i, *r));
            }
        }
        None
    }

    /// Where the name under `offset` is declared.
    pub fn definition(&self, offset: usize) -> Option<Span> {
        self.symbol_at(offset).map(|(i, _)| self.symbols[i].def)
    }

    /// Every use of the name under `offset` (and its declaration when asked).
    pub fn references(&self, offset: usize, with_declaration: bool) -> Vec<Span> {
        let Some((i, _)) = self.symbol_at(offset) else {
            return Vec::new();
        };
        let sym = &self.symbols[i];
        let mut out = Vec::new();
        if with_declaration && sym.kind != SymKind::File {
            out.push(sym.def);
        }
        out.extend(sym.refs.iter().copied());
        out
    }

    /// The declarations of the main file, for an outline: (symbol, children).
    pub fn outline(&self) -> Vec<(&Symbol, Vec<&Symbol>)> {
        let mine = |s: &&Symbol| s.def.file == self.main && s.kind != SymKind::File;
        let cell = self
            .symbols
            .iter()
            .filter(mine)
            .find(|s| s.kind == SymKind::Cell);
        let rest: Vec<&Symbol> = self
            .symbols
            .iter()
            .filter(mine)
            .filter(|s| s.kind != SymKind::Cell)
            .collect();
        match cell {
            Some(c) => vec![(c, rest)],
            None => rest.into_iter().map(|s| (s, Vec::new())).collect(),
        }
    }

    /// The file an import names, as loaded.
    pub fn import_target(&self, from: FileId, import: &ast::Import) -> Option<FileId> {
        let origin = match &import.target {
            ast::ImportTarget::Path(parts) if parts.first().is_some_and(|p| p.name == "std") => {
                let name: Vec<&str> = parts[1..].iter().map(|p| p.name.as_str()).collect();
                Origin::Std(name.join("/"))
            }
            ast::ImportTarget::Path(parts) => {
                let mut rel: PathBuf = parts.iter().map(|p| p.name.as_str()).collect();
                rel.set_extension("cell");
                disk(self.sources.dir(from)?.join(rel))
            }
            ast::ImportTarget::File(p, _) => disk(self.sources.dir(from)?.join(p)),
        };
        self.sources.find(&origin)
    }
}

fn disk(p: PathBuf) -> Origin {
    Origin::Disk(std::fs::canonicalize(&p).unwrap_or(p))
}

/// Builds the symbol table from the syntax trees.
struct Indexer<'a> {
    a: &'a Analysis,
    syms: Vec<Symbol>,
}

impl<'a> Indexer<'a> {
    fn new(a: &'a Analysis) -> Self {
        Indexer {
            a,
            syms: Vec::new(),
        }
    }

    fn def(&mut self, kind: SymKind, name: &Ident, decl: Span) {
        // A second declaration of a name (an error the checker reports) gets its own
        // entry; uses go to the first.
        self.syms.push(Symbol {
            kind,
            name: name.name.clone(),
            def: name.span,
            decl,
            refs: Vec::new(),
        });
    }

    fn find(&self, kinds: &[SymKind], name: &str, prefer: FileId) -> Option<usize> {
        let matching = |i: &usize| {
            let s = &self.syms[*i];
            kinds.contains(&s.kind) && s.name == name
        };
        let all = 0..self.syms.len();
        all.clone()
            .filter(matching)
            .find(|&i| self.syms[i].def.file == prefer)
            .or_else(|| all.clone().find(matching))
    }

    fn use_(&mut self, kinds: &[SymKind], id: &Ident) {
        if let Some(i) = self.find(kinds, &id.name, id.span.file) {
            self.syms[i].refs.push(id.span);
        }
    }

    fn run(mut self) -> Vec<Symbol> {
        let a = self.a;
        // Declarations first, imported files before the main file.
        for (file, tree) in &a.trees {
            let kinds: Vec<&ast::KindDecl> = match &tree.body {
                ast::Body::Kinds(k) => k.iter().collect(),
                ast::Body::Cell(c) => {
                    if *file == a.main {
                        self.def(SymKind::Cell, &c.name, c.span);
                    }
                    c.items
                        .iter()
                        .filter_map(|i| match i {
                            Item::Kind(k) => Some(k),
                            _ => None,
                        })
                        .collect()
                }
            };
            for k in kinds {
                self.def(SymKind::Kind, &k.name, k.span);
            }
            if let ast::Body::Cell(c) = &tree.body {
                if *file != a.main {
                    continue;
                }
                for item in &c.items {
                    match item {
                        Item::Robot(r) => self.def(SymKind::Robot, &r.name, r.span),
                        Item::Task(t) => self.def(SymKind::Task, &t.name, t.span),
                        Item::Obstacle(o) => self.def(SymKind::Obstacle, &o.name, o.span),
                        Item::Property(p) => self.def(SymKind::Property, &p.name, p.span),
                        _ => {}
                    }
                }
            }
        }
        // Imported files: one symbol per file, its uses the imports naming it.
        for (file, tree) in &a.trees {
            for imp in &tree.imports {
                let Some(target) = a.import_target(*file, imp) else {
                    continue;
                };
                let name = a.sources.name(target).to_string();
                let i = match self
                    .syms
                    .iter()
                    .position(|s| s.kind == SymKind::File && s.def.file == target)
                {
                    Some(i) => i,
                    None => {
                        let start = Span::new(target, 0, 0);
                        self.syms.push(Symbol {
                            kind: SymKind::File,
                            name,
                            def: start,
                            decl: start,
                            refs: Vec::new(),
                        });
                        self.syms.len() - 1
                    }
                };
                let span = match &imp.target {
                    ast::ImportTarget::Path(p) => {
                        p[0].span.to(p.last().map_or(p[0].span, |l| l.span))
                    }
                    ast::ImportTarget::File(_, s) => *s,
                };
                self.syms[i].refs.push(span);
            }
        }
        // Uses.
        for (_, tree) in &a.trees {
            match &tree.body {
                ast::Body::Kinds(ks) => {
                    for k in ks {
                        self.fields(&k.fields);
                    }
                }
                ast::Body::Cell(c) => {
                    for item in &c.items {
                        self.item(item);
                    }
                }
            }
        }
        self.syms
    }

    fn fields(&mut self, fields: &[ast::Field]) {
        for f in fields {
            if let ast::ValueKind::Set(names) = &f.value.kind {
                if f.name.name == "reach" || f.name.name == "after" {
                    for n in names {
                        self.use_(&[SymKind::Task], n);
                    }
                }
            }
        }
    }

    fn loc(&mut self, id: &Ident) {
        if id.name != "home" {
            self.use_(&[SymKind::Task], id);
        }
    }

    fn item(&mut self, item: &Item) {
        match item {
            Item::Field(_) => {}
            Item::Kind(k) => self.fields(&k.fields),
            Item::Robot(r) => {
                if let Some(k) = &r.kind {
                    self.use_(&[SymKind::Kind], k);
                }
                self.fields(&r.fields);
            }
            Item::Task(t) => self.fields(&t.fields),
            Item::Obstacle(_) => {}
            Item::Conflict(c) => {
                for (r, t) in [&c.a, &c.b] {
                    self.use_(&[SymKind::Robot], r);
                    self.use_(&[SymKind::Task], t);
                }
            }
            Item::Move(m) => {
                self.use_(&[SymKind::Robot], &m.robot);
                self.loc(&m.from);
                self.loc(&m.to);
            }
            Item::Property(p) => match &p.query.kind {
                ast::QueryKind::ProbBound(_, _, path) | ast::QueryKind::Prob(path) => {
                    self.path(path)
                }
                ast::QueryKind::Reward(s) => self.state(s),
            },
        }
    }

    fn path(&mut self, p: &ast::Path) {
        match p {
            ast::Path::Eventually(_, s)
            | ast::Path::Globally(s)
            | ast::Path::GloballyEventually(s)
            | ast::Path::EventuallyGlobally(s)
            | ast::Path::Next(s) => self.state(s),
            ast::Path::Until(a, b) => {
                self.state(a);
                self.state(b);
            }
        }
    }

    fn state(&mut self, s: &ast::State) {
        match &s.kind {
            StateKind::True | StateKind::False | StateKind::Atom(_) => {}
            StateKind::Call(f, arg) => match f.name.as_str() {
                "done" => self.use_(&[SymKind::Task], arg),
                _ => self.use_(&[SymKind::Robot], arg),
            },
            StateKind::At(r, l) => {
                self.use_(&[SymKind::Robot], r);
                self.loc(l);
            }
            StateKind::Not(a) => self.state(a),
            StateKind::And(a, b) | StateKind::Or(a, b) => {
                self.state(a);
                self.state(b);
            }
        }
    }
}
