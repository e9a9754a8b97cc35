//! The checker's phases over the tasks: their fields (position by `at` or `pos`, E0109;
//! duration; `after`), and, once the robots are known, that some robot reaches each one
//! (E0301) and its duration for every robot that does (E0306).

use std::collections::BTreeSet;

use super::checker::{Checker, Names};
use super::fields::{self, FieldVal};
use super::robots::Robots;
use crate::diagnostics::{Code, Diagnostic};
use crate::model::{RobotId, Task, TaskId};
use crate::source::Span;
use crate::syntax::ast;

/// A task's own fields, evaluated.
pub(super) struct TaskInfo {
    pub(super) pos: Option<[f64; 3]>,
    pub(super) pos_span: Option<Span>,
    pub(super) duration: Option<(f64, Span)>,
    pub(super) duration_set: bool,
    pub(super) after: Vec<(TaskId, Span)>,
}

impl<'a> Checker<'a, '_> {
    /// The fields of every task (dependencies resolved, each once).
    pub(super) fn task_fields(
        &mut self,
        tasks: &[&'a ast::TaskDecl],
        names: &Names<'a>,
    ) -> Vec<TaskInfo> {
        let mut tinfo = Vec::new();
        for t in tasks {
            let what = format!("task `{}`", t.name.name);
            let f = fields::eval(&t.fields, &what, fields::TASK, self.diags);
            let mut pos = None;
            let mut pos_span = None;
            if let Some(at) = &t.at {
                pos =
                    fields::eval_value(at, "at", fields::Ty::Position, self.diags).and_then(|v| {
                        match v {
                            fields::Val::Vec3(p) => Some(p),
                            _ => None,
                        }
                    });
                pos_span = Some(at.span);
                if let Some(p) = f.get("pos") {
                    self.diags.push(
                        Diagnostic::new(
                            Code::E0109,
                            format!("the position of {what} is given twice"),
                        )
                        .primary(p.span, "`pos` set here")
                        .secondary(at.span, "already given by `at` here")
                        .help("keep one of them"),
                    );
                }
            } else if let Some(p) = f.get("pos") {
                pos = p.vec3();
                pos_span = Some(p.span);
            }
            let duration = f.get("duration").and_then(|d| d.num().map(|x| (x, d.span)));
            let duration_set = f.contains_key("duration");
            let mut after = Vec::new();
            if let Some(set) = f.get("after").and_then(FieldVal::set) {
                let mut seen = BTreeSet::new();
                for dep in set {
                    if let Some(d) = names.resolve_task(dep, self.diags) {
                        if seen.insert(d) {
                            after.push((d, dep.span));
                        }
                    }
                }
            }
            tinfo.push(TaskInfo {
                pos,
                pos_span,
                duration,
                duration_set,
                after,
            });
        }
        tinfo
    }

    /// Every task reachable by some robot (E0301), and its duration per robot (E0306).
    pub(super) fn tasks(
        &mut self,
        tasks: &[&ast::TaskDecl],
        tinfo: &[TaskInfo],
        robots: &Robots,
        decls: &[&ast::RobotDecl],
        names: &Names<'_>,
    ) -> Vec<Task> {
        let model_robots = &robots.model;
        let robot_default_duration = &robots.default_duration;
        let kind_unknown = &robots.kind_unknown;
        let mut model_tasks = Vec::new();
        for (i, t) in tasks.iter().enumerate() {
            let reached_by: Vec<RobotId> = (0..model_robots.len())
                .filter(|&r| model_robots[r].reaches(i))
                .collect();
            if reached_by.is_empty() && !model_robots.is_empty() && !kind_unknown.contains(&true) {
                self.diags.push(
                    Diagnostic::new(
                        Code::E0301,
                        format!("no robot can reach task `{}`", t.name.name),
                    )
                    .primary(t.name.span, "no robot's reach set contains this task")
                    .help("add it to a robot's `reach` set, or raise a `reach_radius`"),
                );
            }
            let own = tinfo[i].duration.map(|(x, s)| self.ticks(x, s, "duration"));
            let mut per_robot = vec![None; model_robots.len()];
            let mut missing = Vec::new();
            for &r in &reached_by {
                per_robot[r] = match (own, robot_default_duration[r]) {
                    (Some(d), _) => Some(d),
                    _ if tinfo[i].duration_set => Some(0),
                    (None, (Some(d), _)) => Some(d),
                    (None, (None, true)) => Some(0),
                    (None, (None, false)) => {
                        if !kind_unknown[r] {
                            missing.push(model_robots[r].name.clone());
                        }
                        Some(0)
                    }
                };
            }
            if !missing.is_empty() {
                let mut d = Diagnostic::new(
                    Code::E0306,
                    format!("the duration of task `{}` cannot be known", t.name.name),
                )
                .primary(t.name.span, "this task has no `duration`")
                .help("give the task a `duration`, or its robots a default `duration`");
                for name in &missing {
                    let r = &decls[names.robot_index[name.as_str()]];
                    d = d.secondary(
                        r.name.span,
                        format!("robot `{name}` reaches it and has no default `duration`"),
                    );
                }
                self.diags.push(d);
            }
            model_tasks.push(Task {
                name: t.name.name.clone(),
                span: t.name.span,
                pos: tinfo[i].pos,
                pos_span: tinfo[i].pos_span,
                after: tinfo[i].after.iter().map(|(d, _)| *d).collect(),
                duration_ticks: per_robot,
            });
        }
        model_tasks
    }
}
