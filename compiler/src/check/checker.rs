//! The checker's state and what every phase of it uses: the diagnostics, the kinds,
//! the tick, seconds to ticks (W0601, E0205), the cell's names and their resolution
//! (E0101, E0102, E0307), and the messages for unknown and duplicate names.

use std::collections::{HashMap, HashSet};

use super::fields::FieldMap;
use super::units;
use crate::diagnostics::{Code, Diagnostic, did_you_mean};
use crate::model::{Loc, Robot, RobotId, TaskId};
use crate::source::{Sources, Span};
use crate::syntax::ast::{self, Ident};
use crate::text::{count, fmt_num};

/// Models read in one check, by (path, flange).
pub(super) type ModelCache = std::collections::BTreeMap<
    (std::path::PathBuf, Option<String>),
    Result<std::sync::Arc<crate::kinematics::RobotModel>, crate::kinematics::load::LoadError>,
>;

/// A kind declaration with its evaluated fields.
pub(super) struct KindInfo<'a> {
    pub(super) decl: &'a ast::KindDecl,
    pub(super) fields: FieldMap<'a>,
    /// Declared again (reported): robots of this kind may have meant the other one.
    pub(super) ambiguous: bool,
}

pub(super) struct Checker<'a, 's> {
    pub(super) sources: &'s Sources,
    pub(super) diags: &'s mut Vec<Diagnostic>,
    pub(super) kinds: Vec<KindInfo<'a>>,
    pub(super) tick_s: f64,
    /// Spans already warned about for rounding (a kind's value is used by many robots).
    rounded: HashSet<Span>,
    /// URDF models read in this check.
    pub(super) models: ModelCache,
    /// The obstacles, for the reach sets that inverse kinematics derives.
    pub(super) world: crate::kinematics::world::World,
    pub(super) clearance_m: f64,
}

/// The tasks and robots of a cell, in declaration order, and their indices by name.
pub(super) struct Names<'a> {
    pub(super) tasks: Vec<&'a str>,
    pub(super) robots: Vec<&'a str>,
    pub(super) task_index: HashMap<&'a str, TaskId>,
    pub(super) robot_index: HashMap<&'a str, RobotId>,
}

impl<'a> Names<'a> {
    pub(super) fn new(tasks: &[&'a ast::TaskDecl], robots: &[&'a ast::RobotDecl]) -> Names<'a> {
        let task_names: Vec<&str> = tasks.iter().map(|t| t.name.name.as_str()).collect();
        let robot_names: Vec<&str> = robots.iter().map(|r| r.name.name.as_str()).collect();
        let task_index: HashMap<&str, TaskId> = task_names
            .iter()
            .enumerate()
            .map(|(i, n)| (*n, i))
            .collect();
        let robot_index: HashMap<&str, RobotId> = robot_names
            .iter()
            .enumerate()
            .map(|(i, n)| (*n, i))
            .collect();
        Names {
            tasks: task_names,
            robots: robot_names,
            task_index,
            robot_index,
        }
    }

    /// The task a name names; an unknown one is reported (E0102).
    pub(super) fn resolve_task(&self, id: &Ident, diags: &mut Vec<Diagnostic>) -> Option<TaskId> {
        let r = self.task_index.get(id.name.as_str()).copied();
        if r.is_none() {
            diags.push(unknown(Code::E0102, "task", id, &self.tasks));
        }
        r
    }
}

impl<'a, 's> Checker<'a, 's> {
    pub(super) fn new(
        sources: &'s Sources,
        diags: &'s mut Vec<Diagnostic>,
        kinds: Vec<KindInfo<'a>>,
    ) -> Self {
        Checker {
            sources,
            diags,
            kinds,
            tick_s: 0.1,
            rounded: HashSet::new(),
            models: Default::default(),
            world: Default::default(),
            clearance_m: 0.0,
        }
    }

    /// Seconds to ticks, warning (once per span) when the value is rounded up.
    /// A time beyond [`units::MAX_TICKS`] is an error (E0205), reported once per span.
    pub(super) fn ticks(&mut self, seconds: f64, span: Span, what: &str) -> u32 {
        if seconds / self.tick_s > f64::from(units::MAX_TICKS) {
            if self.rounded.insert(span) {
                self.diags.push(
                    Diagnostic::new(
                        Code::E0205,
                        format!(
                            "{what} {} s is too long for the {} s tick",
                            fmt_num(seconds),
                            fmt_num(self.tick_s)
                        ),
                    )
                    .primary(
                        span,
                        format!(
                            "{:.3e} ticks, more than the {} a time may take",
                            seconds / self.tick_s,
                            units::MAX_TICKS
                        ),
                    )
                    .help("use a coarser `tick` or a shorter time"),
                );
            }
            return units::MAX_TICKS;
        }
        let (t, rounded) = units::ticks(seconds, self.tick_s);
        if rounded && self.rounded.insert(span) {
            self.diags.push(
                Diagnostic::new(
                    Code::W0601,
                    format!(
                        "{what} {} s is rounded up to {} ({} s)",
                        fmt_num(seconds),
                        count(u64::from(t), "tick"),
                        fmt_num(t as f64 * self.tick_s)
                    ),
                )
                .primary(
                    span,
                    format!("not a whole number of {} s ticks", fmt_num(self.tick_s)),
                )
                .help("use a multiple of the tick, or a finer `tick`"),
            );
        }
        t
    }

    /// The robot a name names; an unknown one is reported (E0101).
    pub(super) fn resolve_robot(&mut self, id: &Ident, names: &Names<'_>) -> Option<RobotId> {
        let r = names.robot_index.get(id.name.as_str()).copied();
        if r.is_none() {
            self.diags
                .push(unknown(Code::E0101, "robot", id, &names.robots));
        }
        r
    }

    /// A task that robot `r` reaches, named in a `what`: unknown (E0102) or out of its
    /// reach (E0307) is reported.
    pub(super) fn resolve_reach_task(
        &mut self,
        id: &Ident,
        r: RobotId,
        robots: &[Robot],
        names: &Names<'_>,
        what: &str,
    ) -> Option<TaskId> {
        let Some(&t) = names.task_index.get(id.name.as_str()) else {
            self.diags
                .push(unknown(Code::E0102, "task", id, &names.tasks));
            return None;
        };
        if !robots[r].reaches(t) {
            let reach: Vec<&str> = robots[r].reach.iter().map(|&t| names.tasks[t]).collect();
            let mut d = Diagnostic::new(
                Code::E0307,
                format!(
                    "the {what} names task `{}`, which robot `{}` cannot reach",
                    id.name, robots[r].name
                ),
            )
            .primary(
                id.span,
                format!("not in the reach set of `{}`", robots[r].name),
            )
            .secondary(robots[r].span, "robot declared here");
            d = if reach.is_empty() {
                d.note(format!("`{}` reaches no task", robots[r].name))
            } else {
                d.note(format!("`{}` reaches {}", robots[r].name, reach.join(", ")))
            };
            self.diags.push(d);
            return None;
        }
        Some(t)
    }

    /// A location of robot `r`: `home`, or a task it reaches ([`Self::resolve_reach_task`]).
    pub(super) fn resolve_loc(
        &mut self,
        id: &Ident,
        r: RobotId,
        robots: &[Robot],
        names: &Names<'_>,
        what: &str,
    ) -> Option<Loc> {
        if id.name == "home" {
            return Some(Loc::Home);
        }
        self.resolve_reach_task(id, r, robots, names, what)
            .map(Loc::Task)
    }
}

pub(super) fn duplicate(sort: &str, name: &Ident, first: Span) -> Diagnostic {
    Diagnostic::new(
        Code::E0108,
        format!("the {sort} `{}` is declared twice", name.name),
    )
    .primary(name.span, "declared again here")
    .secondary(first, "first declared here")
    .help(format!("{sort} names must be unique; rename one of them"))
}

pub(super) fn unknown(code: Code, sort: &str, name: &Ident, candidates: &[&str]) -> Diagnostic {
    let mut d = Diagnostic::new(code, format!("unknown {sort} `{}`", name.name))
        .primary(name.span, format!("no {sort} of this name"));
    if let Some(s) = did_you_mean(&name.name, candidates.iter().copied()) {
        d = d.help(format!("did you mean `{s}`?"));
    } else if candidates.is_empty() {
        d = d.help(format!("the cell declares no {sort}"));
    }
    d
}

pub(super) fn loc_text(l: Loc, names: &[&str]) -> String {
    match l {
        Loc::Home => "home".to_string(),
        Loc::Task(t) => names[t].to_string(),
    }
}
