//! Queries that propose edits or annotations: rename, the mechanical fixes of
//! diagnostics (code actions) and inlay hints.

use super::analysis::{Analysis, SymKind};
use crate::check::units;
use crate::diagnostics::{Code, Diagnostic};
use crate::model::{Cell, ReachSource};
use crate::source::{FileId, Span};
use crate::syntax::ast::{self, Item, ValueKind};
use crate::syntax::lexer::{self, Tok};
use crate::text::fmt_num;

/// The edits that rename the name under `offset` to `new`: every use and the
/// declaration, all in the main file. Refused, with the reason, when the new name is
/// not a name, is reserved, or is taken.
pub fn rename(a: &Analysis, offset: usize, new: &str) -> Result<Vec<(Span, String)>, String> {
    let Some((i, _)) = a.symbol_at(offset) else {
        return Err("there is no robot, task, kind, obstacle or property here".into());
    };
    let sym = &a.symbols[i];
    if matches!(sym.kind, SymKind::File) {
        return Err("an imported file is renamed on disk, not here".into());
    }
    if sym.def.file != a.main {
        return Err(format!(
            "`{}` is declared in `{}`, not in this file",
            sym.name,
            a.sources.name(sym.def.file)
        ));
    }
    let mut ignore = Vec::new();
    let toks = lexer::lex(FileId(0), new, &mut ignore);
    match toks.as_slice() {
        [(0, Tok::Ident(_), r)] if *r == new.len() && ignore.is_empty() => {}
        [(_, t, _)] if t.is_reserved_word() => {
            return Err(format!(
                "`{new}` is a reserved word and cannot name anything"
            ));
        }
        _ => {
            return Err(format!(
                "`{new}` is not a name (a letter or `_`, then letters, digits and `_`)"
            ));
        }
    }
    if sym.kind == SymKind::Task && new == "home" {
        return Err("`home` always means a robot's home; no task may be called so".into());
    }
    if new == sym.name {
        return Ok(Vec::new());
    }
    if let Some(other) = a
        .symbols
        .iter()
        .find(|s| s.kind == sym.kind && s.name == new)
    {
        let (line, _) = a.sources.line_col(other.def.file, other.def.start);
        return Err(format!(
            "a {} `{new}` is already declared (in {} line {line})",
            sym.kind.noun(),
            a.sources.name(other.def.file)
        ));
    }
    let mut edits = vec![(sym.def, new.to_string())];
    for r in &sym.refs {
        if r.file != a.main {
            return Err(format!(
                "`{}` is also used in `{}`, which is not open here",
                sym.name,
                a.sources.name(r.file)
            ));
        }
        edits.push((*r, new.to_string()));
    }
    edits.sort_by_key(|(s, _)| s.start);
    edits.dedup_by_key(|(s, _)| s.start);
    Ok(edits)
}

/// A mechanical fix of a diagnostic: a title and the edits (in the diagnostic's file).
#[derive(Clone, Debug, PartialEq)]
pub struct Fix {
    pub title: String,
    pub edits: Vec<(Span, String)>,
}

/// The fixes of one diagnostic: the replacement a "did you mean" help names, or the
/// missing `;`.
pub fn fixes(a: &Analysis, d: &Diagnostic) -> Vec<Fix> {
    let mut out = Vec::new();
    let Some(primary) = &d.primary else {
        return out;
    };
    if let Some(suggested) = d.help.as_deref().and_then(suggestion) {
        // The misspelt word: a label whose text is one word (a misspelt keyword is
        // labelled "read as the name of a field"), or the `std.NAME` inside an import.
        let misread = |l: &&crate::diagnostics::Label| l.message == "read as the name of a field";
        let labels: Vec<&crate::diagnostics::Label> = match d.secondary.iter().find(misread) {
            Some(l) => vec![l],
            None => std::iter::once(primary).chain(&d.secondary).collect(),
        };
        for l in labels {
            let text = a.sources.snippet(l.span);
            if let Some(rest) = suggested.strip_prefix("std.") {
                if let Some(at) = text.find("std.") {
                    let from = at + 4;
                    let len = text[from..]
                        .find(|c: char| !(c.is_alphanumeric() || c == '_' || c == '.'))
                        .unwrap_or(text.len() - from);
                    let start = l.span.start as usize + from;
                    out.push(Fix {
                        title: format!("change to `{suggested}`"),
                        edits: vec![(Span::new(l.span.file, start, start + len), rest.to_string())],
                    });
                    break;
                }
            } else if is_word(text) && text != suggested {
                out.push(Fix {
                    title: format!("change `{text}` to `{suggested}`"),
                    edits: vec![(l.span, suggested.to_string())],
                });
                break;
            }
        }
    }
    if d.code == Code::E0003 && primary.message == "expected `;` here" {
        let at = Span::new(
            primary.span.file,
            primary.span.start as usize,
            primary.span.start as usize,
        );
        out.push(Fix {
            title: "insert `;`".into(),
            edits: vec![(at, ";".into())],
        });
    }
    out
}

/// `X` of a help text "did you mean `X`?".
fn suggestion(help: &str) -> Option<&str> {
    let rest = help.strip_prefix("did you mean `")?;
    let end = rest.find("`?")?;
    Some(&rest[..end])
}

fn is_word(s: &str) -> bool {
    !s.is_empty()
        && s.chars()
            .all(|c| c.is_alphanumeric() || c == '_' || c == '/')
}

/// An inlay hint: shown after byte `offset` of the main file.
#[derive(Clone, Debug, PartialEq)]
pub struct Hint {
    pub offset: usize,
    pub label: String,
    pub tooltip: String,
}

/// The inlay hints of the main file: the reach set of each robot whose reach is derived
/// from `reach_radius` (after its name), and the ticks of each duration that rounding
/// changed (after the value). `cell` is the checked model to use (the analysis' own, or
/// the last good one while the file has errors).
pub fn inlay_hints(a: &Analysis, cell: Option<&Cell>) -> Vec<Hint> {
    let mut out = Vec::new();
    let Some(tree) = a.tree(a.main) else {
        return out;
    };
    let ast::Body::Cell(c) = &tree.body else {
        return out;
    };
    let tick = cell.map_or(0.1, |c| c.tick_s);
    let duration = |v: &ast::Value, out: &mut Vec<Hint>| {
        let ValueKind::Quantity(n, Some(u)) = &v.kind else {
            return;
        };
        let mut ignore = Vec::new();
        let Some((units::Dim::Duration, factor)) = units::unit(u, &mut ignore) else {
            return;
        };
        let si = n.value * factor;
        if si < 0.0 {
            return;
        }
        let (ticks, rounded) = units::ticks(si, tick);
        if rounded {
            out.push(Hint {
                offset: v.span.end as usize,
                label: format!("= {ticks} ticks"),
                tooltip: format!(
                    "{} s is not a whole number of ticks of {} s: rounded up to {ticks} ticks = {} s",
                    fmt_num(si),
                    fmt_num(tick),
                    fmt_num(f64::from(ticks) * tick)
                ),
            });
        }
    };
    for item in &c.items {
        match item {
            Item::Field(f) => duration(&f.value, &mut out),
            Item::Kind(k) => k.fields.iter().for_each(|f| duration(&f.value, &mut out)),
            Item::Robot(r) => {
                r.fields.iter().for_each(|f| duration(&f.value, &mut out));
                let Some(model) = cell else { continue };
                let Some(m) = model.robot_index(&r.name.name).map(|i| &model.robots[i]) else {
                    continue;
                };
                if m.reach_source == ReachSource::Radius {
                    let names: Vec<&str> = m
                        .reach
                        .iter()
                        .map(|&t| model.tasks[t].name.as_str())
                        .collect();
                    out.push(Hint {
                        offset: r.name.span.end as usize,
                        label: format!("reach = {{{}}}", names.join(", ")),
                        tooltip: format!(
                            "derived: the tasks within reach_radius = {} m of base",
                            m.reach_radius_m.map_or("?".into(), fmt_num)
                        ),
                    });
                }
            }
            Item::Task(t) => t.fields.iter().for_each(|f| duration(&f.value, &mut out)),
            Item::Move(m) => duration(&m.value, &mut out),
            Item::Obstacle(_) | Item::Conflict(_) | Item::Property(_) => {}
        }
    }
    out.sort_by_key(|h| h.offset);
    out
}
