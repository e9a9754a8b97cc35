//! `cellc learn --write`: the cell file with learned values in place of the flagged
//! ones, edited at the parser's spans so that everything else stays byte for byte.
//!
//! A value is changed when its interval excludes the cell's value and the learned value,
//! written as the file would say it (times to the nearest tick, probabilities to a
//! hundredth of a percent), differs from the cell's. Each changed line gets a comment
//! saying from how many observations. Where the value is written:
//! - `interrupt`, `repair`: the robot's own field; a robot that inherits it from its
//!   kind gets the field added to its block (the kind may be shared, or imported);
//! - a work duration: the task's `duration` (added when the task has none). The language
//!   has one duration per task, so the new value is the robots' estimates pooled
//!   (weighted by their counts), and it is written only when every robot that reaches
//!   the task has the same duration now and every robot's interval, widened by half a
//!   tick for the rounding, holds the new value; otherwise it is left as it is, and said;
//! - a move time: the `move` declaration of that direction (a `<->` declaration whose
//!   two directions now differ becomes two `->` declarations), or a new `move` line at
//!   the end of the cell for a time that came from geometry or `move_time`. A declared
//!   move changes the time only: conflicts still come from the geometry.

use std::collections::BTreeMap;

use cell_runtime::control::learn::estimate::Estimate;
use cell_runtime::control::learn::{ParamKind, Parameter, to_ticks};
use cell_runtime::model::spec::{CellSpec, LocalLoc};

use crate::model::Cell;
use crate::source::FileId;
use crate::syntax::{self, ast};
use crate::text::fmt_num;

/// The result of [`learned_text`].
#[derive(Clone, Debug, PartialEq)]
pub struct Rewritten {
    pub text: String,
    /// What was changed, one line each (`interrupt R00: 1.25 % -> 5.02 %`).
    pub changed: Vec<String>,
    /// Flagged values that were left as they are, and why.
    pub skipped: Vec<String>,
}

/// One edit of the original text: replace `start..end` by `text`; `note` goes at the
/// end of the line where the edit ends.
struct Edit {
    start: usize,
    end: usize,
    text: String,
    note: Option<String>,
}

/// The cell's source `text` (file `file`) with the learned values of `params` in
/// place of the flagged ones.
pub fn learned_text(
    text: &str,
    file: FileId,
    cell: &Cell,
    spec: &CellSpec,
    params: &[Parameter],
) -> Result<Rewritten, String> {
    let (Some(tree), _) = syntax::parse(file, text) else {
        return Err("it does not parse".into());
    };
    let ast::Body::Cell(decl) = &tree.body else {
        return Err("it holds no cell".into());
    };
    let mut plan = Plan {
        text,
        decl,
        spec,
        tick: spec.tick_s,
        edits: Vec::new(),
        appended: Vec::new(),
        changed: Vec::new(),
        skipped: Vec::new(),
    };
    let mut durations: BTreeMap<usize, Vec<&Parameter>> = BTreeMap::new();
    let mut moves: BTreeMap<(usize, LocalLoc, LocalLoc), (u32, &Parameter)> = BTreeMap::new();
    for p in params {
        let Estimate::Value { mean, count, .. } = p.estimate else {
            continue;
        };
        let robot = &spec.robots[p.robot];
        match p.kind {
            ParamKind::Duration { task } => durations.entry(task).or_default().push(p),
            _ if !p.flagged => {}
            ParamKind::Interrupt => plan.interrupt(p.robot, mean, count),
            ParamKind::Repair => {
                let k = to_ticks(mean, plan.tick, 0);
                if k != robot.repair_ticks {
                    plan.repair(p.robot, k, count);
                }
            }
            ParamKind::Move { from, to } => {
                let k = to_ticks(mean, plan.tick, 1);
                if k != robot.move_time(from, to) {
                    moves.insert((p.robot, from, to), (k, p));
                }
            }
        }
    }
    for (task, ps) in durations {
        plan.duration(cell, task, &ps);
    }
    plan.moves(&moves);
    let text = plan.apply()?;
    Ok(Rewritten {
        text,
        changed: plan.changed,
        skipped: plan.skipped,
    })
}

struct Plan<'a> {
    text: &'a str,
    decl: &'a ast::CellDecl,
    spec: &'a CellSpec,
    tick: f64,
    edits: Vec<Edit>,
    /// New lines for the end of the cell.
    appended: Vec<String>,
    changed: Vec<String>,
    skipped: Vec<String>,
}

fn field<'f>(fields: &'f [ast::Field], name: &str) -> Option<&'f ast::Field> {
    fields.iter().find(|f| f.name.name == name)
}

fn unit_of(v: &ast::Value) -> Option<String> {
    match &v.kind {
        ast::ValueKind::Quantity(_, u) => u.as_ref().map(ast::Unit::text),
        _ => None,
    }
}

impl<'a> Plan<'a> {
    fn robot_decl(&self, name: &str) -> Option<&'a ast::RobotDecl> {
        self.decl.items.iter().find_map(|i| match i {
            ast::Item::Robot(r) if r.name.name == name => Some(r),
            _ => None,
        })
    }

    /// The declaration of robot `r` in this file; without one, a note that its `what`
    /// is left as it is.
    fn declared_robot(&mut self, r: usize, what: &str) -> Option<&'a ast::RobotDecl> {
        let spec = self.spec;
        let name = &spec.robots[r].name;
        let decl = self.robot_decl(name);
        if decl.is_none() {
            self.skipped.push(format!(
                "{what} {name}: the robot is not declared in this file"
            ));
        }
        decl
    }

    fn task_decl(&self, name: &str) -> Option<&'a ast::TaskDecl> {
        self.decl.items.iter().find_map(|i| match i {
            ast::Item::Task(t) if t.name.name == name => Some(t),
            _ => None,
        })
    }

    /// A time of `ticks` in the unit of an existing value (`ms` stays `ms`).
    fn time_text(&self, ticks: u32, like: Option<&ast::Value>) -> String {
        let s = ticks as f64 * self.tick;
        match like.and_then(unit_of).as_deref() {
            Some("ms") => format!("{} ms", fmt_num(s * 1000.0)),
            _ => format!("{} s", fmt_num(s)),
        }
    }

    fn interrupt(&mut self, r: usize, p: f64, count: u64) {
        let robot = &self.spec.robots[r];
        let Some(decl) = self.declared_robot(r, "interrupt") else {
            return;
        };
        let existing = field(&decl.fields, "interrupt");
        let bare = existing.is_some_and(|f| unit_of(&f.value).is_none());
        let (new, old) = if bare {
            (
                trim(format!("{p:.4}")),
                trim(format!("{:.4}", robot.interrupt)),
            )
        } else {
            (
                format!("{} %", trim(format!("{:.2}", 100.0 * p))),
                format!("{} %", trim(format!("{:.2}", 100.0 * robot.interrupt))),
            )
        };
        if new == old {
            return;
        }
        let note = format!(
            "learned from {} (was {old})",
            crate::text::count(count, "arrival")
        );
        self.changed
            .push(format!("interrupt {}: {old} -> {new}", robot.name));
        self.set_field(decl.span, &decl.fields, existing, "interrupt", new, note);
    }

    fn repair(&mut self, r: usize, ticks: u32, count: u64) {
        let robot = &self.spec.robots[r];
        let Some(decl) = self.declared_robot(r, "repair") else {
            return;
        };
        let existing = field(&decl.fields, "repair");
        let new = self.time_text(ticks, existing.map(|f| &f.value));
        let old = self.time_text(robot.repair_ticks, existing.map(|f| &f.value));
        let note = format!(
            "learned from {} (was {old})",
            crate::text::count(count, "repair")
        );
        self.changed
            .push(format!("repair {}: {old} -> {new}", robot.name));
        self.set_field(decl.span, &decl.fields, existing, "repair", new, note);
    }

    /// Replace `existing`'s value, or add the field to the block that `span` ends.
    fn set_field(
        &mut self,
        span: crate::source::Span,
        _fields: &[ast::Field],
        existing: Option<&ast::Field>,
        name: &str,
        value: String,
        note: String,
    ) {
        if let Some(f) = existing {
            let r = f.value.span.range();
            self.edits.push(Edit {
                start: r.start,
                end: r.end,
                text: value,
                note: Some(note),
            });
            return;
        }
        let close = span.end as usize - 1;
        self.insert_before_brace(
            span.start as usize,
            close,
            &format!("{name} = {value};"),
            &note,
        );
    }

    /// Insert `item` (with its note) before the `}` at `close` of a block that starts
    /// at `open_from`: on a line of its own when the brace is, else inline.
    fn insert_before_brace(&mut self, open_from: usize, close: usize, item: &str, note: &str) {
        let text = self.text;
        let line_start = text[..close].rfind('\n').map_or(0, |i| i + 1);
        let open = text[open_from..close]
            .find('{')
            .map_or(close, |i| open_from + i);
        if text[line_start..close].trim().is_empty() && line_start > open {
            let brace_indent = &text[line_start..close];
            // The indentation of the block's last non-empty line after the line of
            // its `{`, else the brace's and two spaces.
            let body_start = text[open..line_start]
                .find('\n')
                .map_or(line_start, |i| open + i + 1);
            let indent = text[body_start..line_start]
                .lines()
                .rfind(|l| !l.trim().is_empty())
                .map_or(format!("{brace_indent}  "), |l| {
                    l[..l.len() - l.trim_start().len()].to_string()
                });
            self.edits.push(Edit {
                start: line_start,
                end: line_start,
                text: format!("{indent}{item} // {note}\n"),
                note: None,
            });
        } else {
            let pad = if text[..close].ends_with(' ') {
                ""
            } else {
                " "
            };
            self.edits.push(Edit {
                start: close,
                end: close,
                text: format!("{pad}{item} /* {note} */ "),
                note: None,
            });
        }
    }

    fn duration(&mut self, cell: &Cell, task: usize, ps: &[&Parameter]) {
        let spec = self.spec;
        let tname = &spec.tasks[task].name;
        let flagged: Vec<(&Parameter, u32)> = ps
            .iter()
            .filter(|p| p.flagged)
            .filter_map(|p| Some((*p, to_ticks(p.estimate.mean()?, self.tick, 0))))
            .collect();
        // The robots' current durations for the task.
        let current: Vec<(usize, u32)> = cell.tasks[task]
            .duration_ticks
            .iter()
            .enumerate()
            .filter_map(|(r, d)| d.map(|d| (r, d)))
            .collect();
        // The new value: the robots' estimates pooled (weighted by their counts), to the
        // nearest tick; written when some flagged robot's duration changes with it.
        let (sum, n) = ps.iter().fold((0.0, 0u64), |(s, n), p| match p.estimate {
            Estimate::Value { mean, count, .. } => (s + mean * count as f64, n + count),
            Estimate::NotEnough { .. } => (s, n),
        });
        if n == 0 {
            return;
        }
        let k = to_ticks(sum / n as f64, self.tick, 0);
        if !flagged
            .iter()
            .any(|(p, _)| current.iter().find(|(r, _)| *r == p.robot).map(|c| c.1) != Some(k))
        {
            return;
        }
        let who = |ps: &[(&Parameter, u32)]| {
            ps.iter()
                .map(|(p, _)| spec.robots[p.robot].name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        };
        if current.windows(2).any(|w| w[0].1 != w[1].1) {
            self.skipped.push(format!(
                "duration of {tname}: its robots have different durations for it now, and a task has one duration (learned by {})",
                who(&flagged)
            ));
            return;
        }
        // Every robot with an estimate must agree with the new value: its interval,
        // widened by half a tick for the rounding, holds it.
        let disagree: Vec<String> = ps
            .iter()
            .filter_map(|p| {
                let Estimate::Value {
                    mean, low, high, ..
                } = p.estimate
                else {
                    return None;
                };
                let v = k as f64 * self.tick;
                let half = self.tick / 2.0 + 1e-9;
                (v < low - half || v > high + half).then(|| {
                    format!(
                        "{} {}",
                        spec.robots[p.robot].name,
                        self.time_text(to_ticks(mean, self.tick, 0), None)
                    )
                })
            })
            .collect();
        if !disagree.is_empty() {
            self.skipped.push(format!(
                "duration of {tname}: the robots' estimates differ ({}; the new value would be {}), and a task has one duration",
                disagree.join(", "),
                self.time_text(k, None)
            ));
            return;
        }
        let Some(decl) = self.task_decl(tname) else {
            self.skipped.push(format!(
                "duration of {tname}: the task is not declared in this file"
            ));
            return;
        };
        let pooled: Vec<(&Parameter, u32)> = ps
            .iter()
            .filter_map(|p| Some((*p, to_ticks(p.estimate.mean()?, self.tick, 0))))
            .collect();
        let count = n;
        let existing = field(&decl.fields, "duration");
        let old = current.first().map_or(0, |c| c.1);
        let new = self.time_text(k, existing.map(|f| &f.value));
        let old_text = self.time_text(old, existing.map(|f| &f.value));
        let note = format!(
            "learned from {} of {} (was {old_text})",
            crate::text::count(count, "observation"),
            who(&pooled)
        );
        self.changed
            .push(format!("duration {tname}: {old_text} -> {new}"));
        let span = decl.span.range();
        if existing.is_none() && self.text[..span.end].ends_with(';') {
            // `task t at (…) m;` gets a block.
            self.edits.push(Edit {
                start: span.end - 1,
                end: span.end,
                text: format!(" {{ duration = {new}; }}"),
                note: Some(note),
            });
        } else {
            self.set_field(decl.span, &decl.fields, existing, "duration", new, note);
        }
    }

    fn moves(&mut self, moves: &BTreeMap<(usize, LocalLoc, LocalLoc), (u32, &Parameter)>) {
        let spec = self.spec;
        let mut done: Vec<(usize, LocalLoc, LocalLoc)> = Vec::new();
        for (&(r, a, b), &(k, p)) in moves {
            if done.contains(&(r, a, b)) {
                continue;
            }
            let robot = &spec.robots[r];
            let name = |l: LocalLoc| {
                robot
                    .task_at(l)
                    .map_or("home", |t| spec.tasks[t].name.as_str())
            };
            let (an, bn) = (name(a), name(b));
            let old = self.time_text(robot.move_time(a, b), None);
            let count = p.estimate.count();
            let decl = self.decl.items.iter().find_map(|i| match i {
                ast::Item::Move(m)
                    if m.robot.name == robot.name
                        && ((m.from.name == an && m.to.name == bn)
                            || (m.both && m.from.name == bn && m.to.name == an)) =>
                {
                    Some(m)
                }
                _ => None,
            });
            let new = self.time_text(k, decl.map(|m| &m.value));
            self.changed
                .push(format!("move {} {an} -> {bn}: {old} -> {new}", robot.name));
            let note = format!(
                "learned from {} (was {old})",
                crate::text::count(count, "move")
            );
            match decl {
                Some(m) if !m.both => {
                    let v = m.value.span.range();
                    self.edits.push(Edit {
                        start: v.start,
                        end: v.end,
                        text: new,
                        note: Some(note),
                    });
                }
                Some(m) => {
                    // Both directions: the other one's new value, learned or as it is.
                    let back = moves.get(&(r, b, a));
                    let kb = back.map_or(robot.move_time(b, a), |x| x.0);
                    if back.is_some() {
                        done.push((r, b, a));
                        let oldb = self.time_text(robot.move_time(b, a), None);
                        let newb = self.time_text(kb, Some(&m.value));
                        self.changed.push(format!(
                            "move {} {bn} -> {an}: {oldb} -> {newb}",
                            robot.name
                        ));
                    }
                    let count_b = back.map_or(0, |x| x.1.estimate.count());
                    if kb == k {
                        let v = m.value.span.range();
                        let note = format!(
                            "learned from {} (was {old})",
                            crate::text::count(count + count_b, "move")
                        );
                        self.edits.push(Edit {
                            start: v.start,
                            end: v.end,
                            text: new,
                            note: Some(note),
                        });
                    } else {
                        let s = m.span.range();
                        let newb = self.time_text(kb, Some(&m.value));
                        let note = if back.is_some() {
                            format!(
                                "learned from {} and {}",
                                crate::text::count(count, "move"),
                                crate::text::count(count_b, "move")
                            )
                        } else {
                            note
                        };
                        self.edits.push(Edit {
                            start: s.start,
                            end: s.end,
                            text: format!(
                                "move {} {an} -> {bn} = {new}; move {} {bn} -> {an} = {newb};",
                                robot.name, robot.name
                            ),
                            note: Some(note),
                        });
                    }
                }
                None => self.appended.push(format!(
                    "move {} {an} -> {bn} = {new}; // {note}",
                    robot.name
                )),
            }
        }
    }

    /// The edited text: edits applied back to front, notes at the ends of their lines,
    /// appended moves before the cell's closing brace.
    fn apply(&mut self) -> Result<String, String> {
        let text = self.text;
        if !self.appended.is_empty() {
            let close = self.decl.span.end as usize - 1;
            let lines = std::mem::take(&mut self.appended);
            let line_start = text[..close].rfind('\n').map_or(0, |i| i + 1);
            let indent = self.item_indent();
            let block: String = lines.iter().map(|l| format!("{indent}{l}\n")).collect();
            if text[line_start..close].trim().is_empty() {
                self.edits.push(Edit {
                    start: line_start,
                    end: line_start,
                    text: block,
                    note: None,
                });
            } else {
                self.edits.push(Edit {
                    start: close,
                    end: close,
                    text: format!("\n{block}"),
                    note: None,
                });
            }
        }
        // Notes become zero-length edits at their line's end (after the edits there).
        let mut all: Vec<(usize, usize, u8, String)> = Vec::new();
        let mut notes: BTreeMap<usize, Vec<String>> = BTreeMap::new();
        let mut inline: Vec<(usize, String)> = Vec::new();
        for e in self.edits.drain(..) {
            if let Some(n) = e.note {
                let rest = &text[e.end..];
                let eol = e.end + rest.find('\n').unwrap_or(rest.len());
                let eol = if text[..eol].ends_with('\r') {
                    eol - 1
                } else {
                    eol
                };
                let tail = &text[e.end..eol];
                let open_comment = tail.rfind("/*").is_some_and(|i| !tail[i..].contains("*/"));
                if open_comment {
                    inline.push((e.end, format!(" /* {n} */")));
                } else {
                    notes.entry(eol).or_default().push(n);
                }
            }
            all.push((e.start, e.end, 0, e.text));
        }
        for (pos, t) in inline {
            all.push((pos, pos, 1, t));
        }
        for (eol, ns) in notes {
            all.push((eol, eol, 2, format!(" // {}", ns.join("; "))));
        }
        all.sort_by_key(|e| (e.0, e.2, e.1));
        let mut out = String::with_capacity(text.len() + 256);
        let mut at = 0;
        for (start, end, _, t) in all {
            if start < at {
                return Err("two edits overlap".into());
            }
            out.push_str(&text[at..start]);
            out.push_str(&t);
            at = end;
        }
        out.push_str(&text[at..]);
        Ok(out)
    }

    /// The indentation of the cell's items (that of its first item), else two spaces.
    fn item_indent(&self) -> String {
        let span = match self.decl.items.first() {
            Some(ast::Item::Robot(r)) => r.span,
            Some(ast::Item::Task(t)) => t.span,
            Some(ast::Item::Field(f)) => f.span,
            Some(ast::Item::Kind(k)) => k.span,
            Some(ast::Item::Obstacle(o)) => o.span,
            Some(ast::Item::Conflict(c)) => c.span,
            Some(ast::Item::Move(m)) => m.span,
            Some(ast::Item::Property(p)) => p.span,
            None => return "  ".into(),
        };
        let start = span.start as usize;
        let line_start = self.text[..start].rfind('\n').map_or(0, |i| i + 1);
        let pre = &self.text[line_start..start];
        if pre.trim().is_empty() {
            pre.to_string()
        } else {
            "  ".into()
        }
    }
}

fn trim(s: String) -> String {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}
