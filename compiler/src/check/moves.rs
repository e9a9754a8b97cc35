//! The checker's phases over motions: `move` declarations (E0309, E0310), a move time
//! for every motion of a robot without geometry (E0305), and `conflict` declarations
//! (E0308).

use std::collections::BTreeSet;

use super::checker::{Checker, Names, loc_text};
use super::fields;
use crate::diagnostics::{Code, Diagnostic};
use crate::model::{DeclaredConflict, DeclaredMove, Loc, Robot, TaskId};
use crate::syntax::ast;

impl<'a> Checker<'a, '_> {
    /// The declared moves, one per direction.
    pub(super) fn moves(
        &mut self,
        moves: &[&'a ast::MoveDecl],
        model_robots: &[Robot],
        names: &Names<'a>,
    ) -> Vec<DeclaredMove> {
        let mut model_moves: Vec<DeclaredMove> = Vec::new();
        for m in moves {
            let Some(r) = self.resolve_robot(&m.robot, names) else {
                continue;
            };
            let from = self.resolve_loc(&m.from, r, model_robots, names, "move");
            let to = self.resolve_loc(&m.to, r, model_robots, names, "move");
            let secs = fields::eval_value(
                &m.value,
                "the move time",
                fields::Ty::Duration(true),
                self.diags,
            );
            let (Some(from), Some(to), Some(fields::Val::Num(secs))) = (from, to, secs) else {
                continue;
            };
            if from == to {
                self.diags.push(
                    Diagnostic::new(Code::E0309, "a move needs two different locations")
                        .primary(m.to.span, format!("the same location as `{}`", m.from.name))
                        .help("staying put takes no time"),
                );
                continue;
            }
            let ticks = self.ticks(secs, m.value.span, "move time").max(1);
            let dirs: &[(Loc, Loc)] = if m.both {
                &[(from, to), (to, from)]
            } else {
                &[(from, to)]
            };
            for &(a, b) in dirs {
                if let Some(prev) = model_moves
                    .iter()
                    .find(|x| x.robot == r && x.from == a && x.to == b)
                {
                    let text = format!(
                        "the move of robot `{}` from {} to {} is declared twice",
                        m.robot.name,
                        loc_text(a, &names.tasks),
                        loc_text(b, &names.tasks)
                    );
                    self.diags.push(
                        Diagnostic::new(Code::E0310, text)
                            .primary(m.span, "declared again here")
                            .secondary(prev.span, "first declared here")
                            .help("a `<->` move covers both directions; keep one declaration"),
                    );
                    continue;
                }
                model_moves.push(DeclaredMove {
                    robot: r,
                    from: a,
                    to: b,
                    ticks,
                    span: m.span,
                });
            }
        }
        model_moves
    }

    /// E0305: every ordered pair of distinct locations of a robot without geometry
    /// needs a `move` or a `move_time`.
    pub(super) fn move_times(
        &mut self,
        robots: &[Robot],
        moves: &[DeclaredMove],
        decls: &[&ast::RobotDecl],
        task_names: &[&str],
        kind_unknown: &[bool],
    ) {
        for (ri, r) in robots.iter().enumerate() {
            if r.uses_geometry || r.move_time_ticks.is_some() || kind_unknown[ri] {
                continue;
            }
            let locs: Vec<Loc> = r.locations().collect();
            let mut missing_tasks: BTreeSet<TaskId> = BTreeSet::new();
            let mut example = None;
            for &a in &locs {
                for &b in &locs {
                    if a != b
                        && !moves
                            .iter()
                            .any(|m| m.robot == ri && m.from == a && m.to == b)
                    {
                        example.get_or_insert((a, b));
                        for l in [a, b] {
                            if let Loc::Task(t) = l {
                                missing_tasks.insert(t);
                            }
                        }
                    }
                }
            }
            let Some((a, b)) = example else { continue };
            let names: Vec<&str> = missing_tasks.iter().map(|&t| task_names[t]).collect();
            let mut why = Vec::new();
            if r.base.is_none() {
                why.push("`base`");
            }
            if r.home.is_none() {
                why.push("`home`");
            }
            if r.speed_mps.is_none() {
                why.push("`speed`");
            }
            let mut d = Diagnostic::new(
                Code::E0305,
                format!(
                    "robot `{}` has no move time for {} (e.g. {} -> {})",
                    r.name,
                    if names.len() == 1 {
                        format!("task `{}`", names[0])
                    } else {
                        format!("tasks `{}`", names.join("`, `"))
                    },
                    loc_text(a, task_names),
                    loc_text(b, task_names)
                ),
            )
            .primary(
                decls[ri].name.span,
                "no geometry, no `move` and no `move_time` for these moves",
            );
            if !why.is_empty() {
                d = d.note(format!("it has no geometry: it lacks {}", why.join(", ")));
            } else {
                d = d.note("it has no geometry: some task it reaches has no position");
            }
            self.diags.push(d.help("add `move_time = …;` to the robot or its kind, `move` declarations, or the missing geometry"));
        }
    }

    /// The declared conflicts, between motions of two different robots.
    pub(super) fn conflicts(
        &mut self,
        conflicts: &[&'a ast::ConflictDecl],
        model_robots: &[Robot],
        names: &Names<'a>,
    ) -> Vec<DeclaredConflict> {
        let mut model_conflicts = Vec::new();
        for x in conflicts {
            let ra = self.resolve_robot(&x.a.0, names);
            let rb = self.resolve_robot(&x.b.0, names);
            let ta = ra
                .and_then(|r| self.resolve_reach_task(&x.a.1, r, model_robots, names, "conflict"));
            let tb = rb
                .and_then(|r| self.resolve_reach_task(&x.b.1, r, model_robots, names, "conflict"));
            if let (Some(ra), Some(rb)) = (ra, rb) {
                if ra == rb {
                    self.diags.push(
                        Diagnostic::new(
                            Code::E0308,
                            format!(
                                "a conflict needs two different robots, found `{}` twice",
                                x.a.0.name
                            ),
                        )
                        .primary(x.b.0.span, "the same robot as on the left")
                        .help("a robot's own motions never conflict with each other"),
                    );
                    continue;
                }
            }
            if let (Some(ra), Some(ta), Some(rb), Some(tb)) = (ra, ta, rb, tb) {
                model_conflicts.push(DeclaredConflict {
                    a: (ra, ta),
                    b: (rb, tb),
                    span: x.span,
                });
            }
        }
        model_conflicts
    }
}
