//! Hover texts (Markdown): what a name, a field or a number under the cursor means.

use super::analysis::{Analysis, SymKind};
use crate::check::fields::{self, Defs, Ty};
use crate::check::units;
use crate::model::{Cell, ReachSource};
use crate::source::Span;
use crate::syntax::ast::{self, Item, ValueKind};
use crate::text::fmt_num;

/// The tick used to show ticks when the file sets none (the language's default).
const DEFAULT_TICK_S: f64 = 0.1;

/// The hover at `offset` of the main file: the span it is about and its Markdown text.
/// `stale` is the last checked model of this file, used while the text has errors.
pub fn hover(a: &Analysis, stale: Option<&Cell>, offset: usize) -> Option<(Span, String)> {
    let (cell, is_stale) = match (&a.cell, stale) {
        (Some(c), _) => (Some(c), false),
        (None, Some(c)) => (Some(c), true),
        (None, None) => (None, false),
    };
    let note = |mut s: String| {
        if is_stale {
            s.push_str("\n\n_(from the last version of the file without errors)_");
        }
        s
    };
    if let Some((i, span)) = a.symbol_at(offset) {
        let sym = &a.symbols[i];
        let text = match sym.kind {
            SymKind::Robot => cell.and_then(|c| robot(c, &sym.name)).map(note),
            SymKind::Task => cell.and_then(|c| task(c, &sym.name)).map(note),
            _ => None,
        };
        let text = text.unwrap_or_else(|| declaration(a, sym.kind, &sym.name, sym.decl));
        return Some((span, text));
    }
    let tree = a.tree(a.main)?;
    let ast::Body::Cell(c) = &tree.body else {
        return kinds_hover(&tree.body, offset);
    };
    let tick = cell.map_or(DEFAULT_TICK_S, |c| c.tick_s);
    let within = |s: Span| (s.start as usize) <= offset && offset <= s.end as usize;
    for item in &c.items {
        let (defs, fs): (Defs, &[ast::Field]) = match item {
            Item::Field(f) => (fields::CELL, std::slice::from_ref(f)),
            Item::Kind(k) => (fields::ROBOT, &k.fields),
            Item::Robot(r) => (fields::ROBOT, &r.fields),
            Item::Task(t) => (fields::TASK, &t.fields),
            Item::Obstacle(o) => (fields::OBSTACLE, &o.fields),
            Item::Conflict(d) if within(d.span) => {
                let text = format!(
                    "**conflict** `{}.{}` `<->` `{}.{}`\n\nDeclares that `{}` working at or travelling to `{}` and `{}` working at or travelling to `{}` are never under way together. It adds to the conflicts the compiler derives from the geometry (swept volumes of the arms); it removes none.",
                    d.a.0.name,
                    d.a.1.name,
                    d.b.0.name,
                    d.b.1.name,
                    d.a.0.name,
                    d.a.1.name,
                    d.b.0.name,
                    d.b.1.name
                );
                return Some((d.span, text));
            }
            Item::Move(m) if within(m.span) => {
                let dir = if m.both {
                    "both directions"
                } else {
                    "this direction only"
                };
                let mut text = format!(
                    "**move** `{}`: `{}` {} `{}` ({dir})\n\nA declared move time overrides, for this pair of locations, the time computed from the geometry (path length / `speed`) and the robot's `move_time`.",
                    m.robot.name,
                    m.from.name,
                    if m.both { "<->" } else { "->" },
                    m.to.name
                );
                if let Some(q) = quantity(&m.value, tick) {
                    text.push_str(&format!("\n\nValue: {q}"));
                }
                return Some((m.span, text));
            }
            _ => continue,
        };
        for f in fs {
            if within(f.name.span) {
                return field_hover(defs, f);
            }
            if within(f.value.span) {
                if let Some(q) = quantity(&f.value, tick) {
                    return Some((f.value.span, q));
                }
            }
        }
    }
    None
}

fn kinds_hover(body: &ast::Body, offset: usize) -> Option<(Span, String)> {
    let ast::Body::Kinds(ks) = body else {
        return None;
    };
    let f = ks
        .iter()
        .flat_map(|k| &k.fields)
        .find(|f| (f.name.span.start as usize) <= offset && offset <= f.name.span.end as usize)?;
    field_hover(fields::ROBOT, f)
}

fn field_hover(defs: Defs, f: &ast::Field) -> Option<(Span, String)> {
    let &(name, ty, meaning) = defs.iter().find(|(n, _, _)| *n == f.name.name)?;
    let (ty, unit, range) = describe_ty(ty);
    Some((
        f.name.span,
        format!("**{name}**: {meaning}\n\n- type: {ty}\n- unit: {unit}\n- range: {range}"),
    ))
}

/// (type, units, range) of a field type, for hover and completion.
pub fn describe_ty(ty: Ty) -> (&'static str, &'static str, &'static str) {
    match ty {
        Ty::Duration(true) => (
            "duration",
            "ms, s, min, h",
            "> 0, rounded up to whole ticks",
        ),
        Ty::Duration(false) => (
            "duration",
            "ms, s, min, h",
            ">= 0, rounded up to whole ticks",
        ),
        Ty::Length => ("length", "mm, cm, m", ">= 0"),
        Ty::Speed => ("speed", "mm/s, cm/s, m/s", "> 0"),
        Ty::Probability => ("probability", "none, or %", "0 to 1 (0 % to 100 %)"),
        Ty::Position => ("position `(x, y, z)`", "mm, cm, m", "any"),
        Ty::Size => ("size `(x, y, z)`", "mm, cm, m", "each > 0"),
        Ty::TaskSet => ("set of tasks `{a, b}`", "none", "declared tasks"),
        Ty::File => (
            "file name `\"…\"`",
            "none",
            "relative to this file's folder",
        ),
        Ty::Name => ("link name", "none", "a link of the URDF file"),
        Ty::Angle => ("angle", "deg, rad", "any"),
        Ty::Direction => ("direction `(x, y, z)`", "none", "not zero"),
    }
}

/// A number with a unit: its SI value, and its ticks for a duration.
fn quantity(v: &ast::Value, tick_s: f64) -> Option<String> {
    let ValueKind::Quantity(n, Some(u)) = &v.kind else {
        return None;
    };
    let mut ignore = Vec::new();
    let (dim, factor) = units::unit(u, &mut ignore)?;
    let si = n.value * factor;
    let written = format!("`{} {}`", fmt_num(n.value), u.text());
    Some(match dim {
        units::Dim::Duration => {
            let (ticks, rounded) = units::ticks(si, tick_s);
            let r = if rounded { ", rounded up" } else { "" };
            format!(
                "{written} = {} s = {ticks} ticks of {} s{r}",
                fmt_num(si),
                fmt_num(tick_s)
            )
        }
        units::Dim::Length => format!("{written} = {} m", fmt_num(si)),
        units::Dim::Speed => format!("{written} = {} m/s", fmt_num(si)),
        units::Dim::Probability => format!("{written} = probability {}", fmt_num(si)),
        units::Dim::Angle => format!("{written} = {} rad", fmt_num(si)),
    })
}

fn secs(c: &Cell, ticks: u32) -> String {
    format!("{} s ({ticks} ticks)", fmt_num(c.seconds(u64::from(ticks))))
}

fn robot(c: &Cell, name: &str) -> Option<String> {
    let r = c.robots.get(c.robot_index(name)?)?;
    let mut s = format!("**robot** `{}`", r.name);
    if let Some(k) = &r.kind {
        s.push_str(&format!(" : `{k}`"));
    }
    let reach: Vec<&str> = r.reach.iter().map(|&t| c.tasks[t].name.as_str()).collect();
    let source = match r.reach_source {
        ReachSource::Explicit(_) => "as written".to_string(),
        ReachSource::Radius => format!(
            "derived: tasks within {} m of `base`",
            r.reach_radius_m.map_or("?".into(), fmt_num)
        ),
        ReachSource::None => "reaches nothing".to_string(),
        ReachSource::Kinematics => "derived by inverse kinematics".to_string(),
    };
    s.push_str(&format!("\n\n- reach ({source}): {{{}}}", reach.join(", ")));
    s.push_str(&format!(
        "\n- interruption: {} per arrival at a task; repair {}",
        fmt_num(r.interrupt),
        secs(c, r.repair_ticks)
    ));
    if let Some(m) = r.move_time_ticks {
        s.push_str(&format!("\n- move_time: {}", secs(c, m)));
    }
    if let Some(sp) = r.speed_mps {
        s.push_str(&format!("\n- speed: {} m/s", fmt_num(sp)));
    }
    s.push_str(if r.uses_geometry {
        "\n- move times from geometry"
    } else {
        "\n- no geometry (move times from `move_time` and `move`)"
    });
    Some(s)
}

fn task(c: &Cell, name: &str) -> Option<String> {
    let id = c.task_index(name)?;
    let t = c.tasks.get(id)?;
    let mut s = format!("**task** `{}`", t.name);
    if let Some(p) = t.pos {
        s.push_str(&format!(
            " at ({}, {}, {}) m",
            fmt_num(p[0]),
            fmt_num(p[1]),
            fmt_num(p[2])
        ));
    }
    s.push_str("\n\nDuration:");
    let mut reached = Vec::new();
    for (r, d) in t.duration_ticks.iter().enumerate() {
        if let Some(d) = d {
            s.push_str(&format!("\n- {}: {}", c.robots[r].name, secs(c, *d)));
            reached.push(c.robots[r].name.as_str());
        }
    }
    s.push_str(&format!("\n\nReached by: {}", list(&reached)));
    let after: Vec<&str> = t.after.iter().map(|&a| c.tasks[a].name.as_str()).collect();
    s.push_str(&format!("\n\nAfter: {}", list(&after)));
    let dependants: Vec<&str> = c
        .tasks
        .iter()
        .filter(|o| o.after.contains(&id))
        .map(|o| o.name.as_str())
        .collect();
    s.push_str(&format!("\n\nNeeded by: {}", list(&dependants)));
    Some(s)
}

fn list(v: &[&str]) -> String {
    if v.is_empty() {
        "none".into()
    } else {
        v.iter()
            .map(|n| format!("`{n}`"))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// A name without checked facts: its declaration as written.
fn declaration(a: &Analysis, kind: SymKind, name: &str, decl: Span) -> String {
    if kind == SymKind::File {
        return format!("**file** `{name}`");
    }
    let text = a.sources.snippet(decl);
    let shown: String = if text.len() > 600 {
        let mut end = 600;
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        format!("{} …", &text[..end])
    } else {
        text.to_string()
    };
    format!("**{}** `{name}`\n\n```cell\n{shown}\n```", kind.noun())
}
