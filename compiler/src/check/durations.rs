//! The checker's phase over the tasks once the robots are known: that some robot
//! reaches each task (E0301), and the task's duration for every robot that does
//! (E0306).

use super::checker::{Checker, Names};
use super::robots::Robots;
use super::tasks::TaskInfo;
use crate::diagnostics::{Code, Diagnostic};
use crate::model::{RobotId, Task};
use crate::syntax::ast;

impl Checker<'_, '_> {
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
                normal: tinfo[i].normal,
                after: tinfo[i].after.iter().map(|(d, _)| *d).collect(),
                duration_ticks: per_robot,
            });
        }
        model_tasks
    }
}
