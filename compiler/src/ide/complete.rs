//! Completion: what may be typed at the cursor, found from the tokens before it (so it
//! works in a half-typed file) and the names of the last analysis.

use super::analysis::{Analysis, SymKind};
use crate::check::fields::{self, Defs};
use crate::check::units::UNITS;
use crate::source::FileId;
use crate::stdlib;
use crate::syntax::lexer::{self, Tok};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CompletionKind {
    Field,
    Keyword,
    Name(SymKind),
    Unit,
    Module,
    Atom,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Completion {
    pub label: String,
    pub kind: CompletionKind,
    pub detail: String,
    /// A snippet in the protocol's syntax (`$1`, `$0`), when it is more than the label.
    pub snippet: Option<String>,
}

fn plain(label: &str, kind: CompletionKind, detail: &str) -> Completion {
    Completion {
        label: label.into(),
        kind,
        detail: detail.into(),
        snippet: None,
    }
}

/// The declaration a block belongs to.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Block {
    Cell,
    Robot,
    Kind,
    Task,
    Obstacle,
}

/// The completions at byte `offset` of the analysed text.
pub fn completions(a: &Analysis, offset: usize) -> Vec<Completion> {
    let text = a.text();
    let offset = offset.min(text.len());
    let mut end = offset;
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    let mut ignore = Vec::new();
    let mut toks = lexer::lex(FileId(0), &text[..end], &mut ignore);
    // The word being typed is not context.
    if let Some((_, Tok::Ident(_), r)) = toks.last() {
        if *r == end {
            toks.pop();
        }
    }
    let kinds: Vec<Tok<'_>> = toks.iter().map(|(_, t, _)| t.clone()).collect();
    let last = kinds.last();
    // After a number: its unit.
    if let Some((_, Tok::Number(_), r)) = toks.last() {
        if *r < end {
            return UNITS
                .iter()
                .map(|(u, d, _)| plain(u, CompletionKind::Unit, d.noun()))
                .collect();
        }
    }
    // `import std.`: the standard library.
    if kinds.first() == Some(&Tok::Import) || last == Some(&Tok::Import) {
        let n = kinds.len();
        let in_import = kinds
            .iter()
            .rposition(|t| *t == Tok::Import)
            .is_some_and(|i| !kinds[i..].contains(&Tok::Semi));
        if in_import && n > 0 {
            return stdlib::LIBRARIES
                .iter()
                .map(|(name, _)| {
                    let mut c = plain(
                        &format!("std.{name}"),
                        CompletionKind::Module,
                        "standard library",
                    );
                    if matches!(kinds.last(), Some(Tok::Dot)) {
                        c.label = (*name).to_string();
                    }
                    c
                })
                .collect();
        }
    }
    // Inside a property's `[ … ]`: atoms, predicates and names.
    let open_bracket = depth_of(&kinds, &Tok::LBracket, &Tok::RBracket);
    if open_bracket > 0 {
        return property_completions(a, &kinds);
    }
    // Inside a set: task names (`reach`, `after`).
    let set_depth = set_open(&kinds);
    if set_depth {
        return names(a, SymKind::Task);
    }
    match last {
        Some(Tok::Colon) => return names(a, SymKind::Kind),
        Some(Tok::Conflict) | Some(Tok::Move) => return names(a, SymKind::Robot),
        Some(Tok::Dot) if kinds.iter().rev().take(4).any(|t| *t == Tok::Conflict) => {
            return names(a, SymKind::Task);
        }
        Some(Tok::BiArrow) if kinds.iter().rev().take(6).any(|t| *t == Tok::Conflict) => {
            return names(a, SymKind::Robot);
        }
        Some(Tok::Ident(_)) | Some(Tok::Arrow) | Some(Tok::BiArrow)
            if kinds.iter().rev().take(4).any(|t| *t == Tok::Move) =>
        {
            let mut out = names(a, SymKind::Task);
            out.insert(
                0,
                plain("home", CompletionKind::Keyword, "the robot's home"),
            );
            return out;
        }
        _ => {}
    }
    // At the start of a statement: the fields of the enclosing block, and declarations.
    let at_statement = matches!(
        last,
        None | Some(Tok::Semi) | Some(Tok::LBrace) | Some(Tok::RBrace)
    );
    if !at_statement {
        return Vec::new();
    }
    statement_completions(&kinds)
}

/// The declared names of one sort, each once.
fn names(a: &Analysis, k: SymKind) -> Vec<Completion> {
    let mut seen = Vec::new();
    a.symbols
        .iter()
        .filter(|s| s.kind == k)
        .filter(|s| {
            let new = !seen.contains(&s.name);
            seen.push(s.name.clone());
            new
        })
        .map(|s| plain(&s.name, CompletionKind::Name(k), k.noun()))
        .collect()
}

/// Inside a property's `[ … ]`: atoms, predicates and names.
fn property_completions(a: &Analysis, kinds: &[Tok<'_>]) -> Vec<Completion> {
    let last = kinds.last();
    if let Some(Tok::LParen) = last {
        let pred = kinds.len().checked_sub(2).map(|i| &kinds[i]);
        return match pred {
            Some(Tok::Ident("done")) => names(a, SymKind::Task),
            _ => names(a, SymKind::Robot),
        };
    }
    let mut out: Vec<Completion> = ["cycle_completed", "collision", "true", "false"]
        .iter()
        .map(|s| plain(s, CompletionKind::Atom, "atom"))
        .collect();
    for (p, arg) in [
        ("done", "task"),
        ("interrupted", "robot"),
        ("idle", "robot"),
        ("busy", "robot"),
    ] {
        out.push(Completion {
            label: p.into(),
            kind: CompletionKind::Atom,
            detail: format!("{p}({arg})"),
            snippet: Some(format!("{p}(${{1:{arg}}})")),
        });
    }
    out.push(Completion {
        label: "at".into(),
        kind: CompletionKind::Atom,
        detail: "at(robot, location)".into(),
        snippet: Some("at(${1:robot}, ${2:home})".into()),
    });
    out
}

/// At the start of a statement: the fields of the enclosing block, and declarations.
fn statement_completions(kinds: &[Tok<'_>]) -> Vec<Completion> {
    match block(kinds) {
        None => ["import", "cell", "kind"]
            .iter()
            .map(|k| keyword(k))
            .collect(),
        Some(Block::Cell) => {
            let mut out = field_items(fields::CELL);
            out.extend(
                [
                    "robot", "task", "kind", "obstacle", "conflict", "move", "property",
                ]
                .iter()
                .map(|k| keyword(k)),
            );
            out
        }
        Some(Block::Robot) | Some(Block::Kind) => field_items(fields::ROBOT),
        Some(Block::Task) => field_items(fields::TASK),
        Some(Block::Obstacle) => field_items(fields::OBSTACLE),
    }
}

fn keyword(k: &str) -> Completion {
    let snippet = match k {
        "import" => "import std.${1:robots};",
        "cell" => "cell ${1:name} {\n  $0\n}",
        "kind" => "kind ${1:name} {\n  $0\n}",
        "robot" => "robot ${1:R1} {\n  reach = {$2};\n  $0\n}",
        "task" => "task ${1:t1} { duration = ${2:1} s; }",
        "obstacle" => {
            "obstacle ${1:o1} { center = (${2:0}, ${3:0}, ${4:0}) m; size = (${5:1}, ${6:1}, ${7:1}) m; }"
        }
        "conflict" => "conflict ${1:R1}.${2:t1} <-> ${3:R2}.${4:t2};",
        "move" => "move ${1:R1} ${2:home} <-> ${3:t1} = ${4:1} s;",
        "property" => "property ${1:name} = P >= ${2:0.99} [ F ${3:cycle_completed} ];",
        _ => k,
    };
    Completion {
        label: k.into(),
        kind: CompletionKind::Keyword,
        detail: format!("{k} declaration"),
        snippet: Some(snippet.into()),
    }
}

fn field_items(defs: Defs) -> Vec<Completion> {
    defs.iter()
        .map(|&(name, ty, meaning)| {
            let (t, _, _) = super::hover::describe_ty(ty);
            let value = match ty {
                fields::Ty::Duration(_) => "${1:1} ${2:s}",
                fields::Ty::Length => "${1:100} ${2:mm}",
                fields::Ty::Speed => "${1:1} ${2:m/s}",
                fields::Ty::Probability => "${1:0.01}",
                fields::Ty::Position | fields::Ty::Size => "(${1:0}, ${2:0}, ${3:0}) ${4:m}",
                fields::Ty::TaskSet => "{$1}",
                fields::Ty::File => "\"$1\"",
                fields::Ty::Name => "$1",
                fields::Ty::Angle => "${1:90} ${2:deg}",
                fields::Ty::Direction => "(${1:0}, ${2:0}, ${3:-1})",
            };
            Completion {
                label: name.into(),
                kind: CompletionKind::Field,
                detail: format!("{t}: {meaning}"),
                snippet: Some(format!("{name} = {value};$0")),
            }
        })
        .collect()
}

fn depth_of(kinds: &[Tok<'_>], open: &Tok<'_>, close: &Tok<'_>) -> usize {
    let mut d = 0usize;
    for k in kinds {
        if k == open {
            d += 1;
        } else if k == close {
            d = d.saturating_sub(1);
        } else if *k == Tok::Semi {
            d = 0;
        }
    }
    d
}

/// Whether the cursor is inside a set `{…}` (a `{` after `=` not yet closed).
fn set_open(kinds: &[Tok<'_>]) -> bool {
    let mut stack: Vec<bool> = Vec::new();
    for (i, k) in kinds.iter().enumerate() {
        match k {
            Tok::LBrace => stack.push(i > 0 && kinds[i - 1] == Tok::Eq),
            Tok::RBrace => {
                stack.pop();
            }
            _ => {}
        }
    }
    stack.last() == Some(&true)
}

/// The declaration whose block the cursor is in.
fn block(kinds: &[Tok<'_>]) -> Option<Block> {
    let mut stack: Vec<Option<Block>> = Vec::new();
    for (i, k) in kinds.iter().enumerate() {
        match k {
            Tok::LBrace => {
                let set = i > 0 && kinds[i - 1] == Tok::Eq;
                let owner = kinds[..i].iter().rev().take(8).find_map(|t| match t {
                    Tok::Cell => Some(Block::Cell),
                    Tok::Robot => Some(Block::Robot),
                    Tok::Kind => Some(Block::Kind),
                    Tok::Task => Some(Block::Task),
                    Tok::Obstacle => Some(Block::Obstacle),
                    Tok::Semi | Tok::LBrace | Tok::RBrace => Some(Block::Cell),
                    _ => None,
                });
                stack.push(if set { None } else { owner });
            }
            Tok::RBrace => {
                stack.pop();
            }
            _ => {}
        }
    }
    stack.into_iter().rev().flatten().next()
}
