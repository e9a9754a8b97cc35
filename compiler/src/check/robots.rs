//! The checker's phase over the robots: each robot's kind merged under its own fields
//! (E0103), its reach set as written or derived from `reach_radius` and `base`, its
//! times in ticks, and the warning for a robot that reaches nothing (W0302).

use std::collections::BTreeMap;

use super::checker::{Checker, Names, unknown};
use super::fields::{self, FieldMap, FieldVal};
use super::tasks::TaskInfo;
use crate::diagnostics::{Code, Diagnostic};
use crate::kinematics::{Placed, ik};
use crate::model::{ReachSource, Robot, TaskId, UrdfRobot, dist};
use crate::source::Span;
use crate::syntax::ast;

/// The robots of the cell, with what the later phases need to know of each.
pub(super) struct Robots {
    pub(super) model: Vec<Robot>,
    /// The robot's default duration in ticks, and whether it set one (valid or not).
    pub(super) default_duration: Vec<(Option<u32>, bool)>,
    /// Robots whose kind is unknown or that have an invalid field (both reported):
    /// what is missing may have come from there, so no follow-up diagnostic about
    /// their reach, move times or durations may blame them for it.
    pub(super) kind_unknown: Vec<bool>,
}

impl<'a> Checker<'a, '_> {
    /// Every robot of the cell, in declaration order.
    pub(super) fn robots(
        &mut self,
        decls: &[&'a ast::RobotDecl],
        tasks: &[&ast::TaskDecl],
        tinfo: &[TaskInfo],
        names: &Names<'a>,
    ) -> Robots {
        let mut out = Robots {
            model: Vec::new(),
            default_duration: Vec::new(),
            kind_unknown: Vec::new(),
        };
        for r in decls {
            let (robot, default_duration, kind_unknown) = self.robot(r, tasks, tinfo, names);
            out.model.push(robot);
            out.default_duration.push(default_duration);
            out.kind_unknown.push(kind_unknown);
        }
        out
    }

    /// One robot: its fields over its kind's, its reach set, its times in ticks; its
    /// default duration and whether its kind is unknown (see [`Robots`]).
    fn robot(
        &mut self,
        r: &'a ast::RobotDecl,
        tasks: &[&ast::TaskDecl],
        tinfo: &[TaskInfo],
        names: &Names<'a>,
    ) -> (Robot, (Option<u32>, bool), bool) {
        let what = format!("robot `{}`", r.name.name);
        let own = fields::eval(&r.fields, &what, fields::ROBOT, self.diags);
        let (mut merged, mut kind_unknown) = self.kind_fields(r);
        for (k, v) in own {
            merged.insert(k, v);
        }
        if merged.values().any(|f| f.val.is_none()) {
            kind_unknown = true;
        }
        let num = |n: &str| merged.get(n).and_then(FieldVal::num);
        let vec3 = |n: &str| merged.get(n).and_then(FieldVal::vec3);
        let base = vec3("base");
        let home = vec3("home");
        let reach_radius_m = num("reach_radius");
        let urdf = self.robot_urdf(&merged, base);
        if merged.contains_key("urdf") && urdf.is_none() {
            kind_unknown = true;
        }
        let (mut reach_source, mut reach) =
            self.reach(&merged, reach_radius_m, base, tasks, tinfo, names);
        if let (Some(u), false) = (&urdf, merged.contains_key("reach")) {
            reach_source = ReachSource::Kinematics;
            reach = self.kinematic_reach(u, home, tasks, tinfo);
        }
        let speed_mps = num("speed");
        let reach_list: Vec<TaskId> = reach.keys().copied().collect();
        let uses_geometry = base.is_some()
            && home.is_some()
            && (speed_mps.is_some() || urdf.is_some())
            && reach_list.iter().all(|&t| tinfo[t].pos.is_some());
        let move_time_ticks = merged
            .get("move_time")
            .and_then(|f| f.num().map(|x| (x, f.span)))
            .map(|(x, s)| self.ticks(x, s, "move time").max(1));
        let dur = merged.get("duration");
        let duration_ticks = dur
            .and_then(|f| f.num().map(|x| (x, f.span)))
            .map(|(x, s)| self.ticks(x, s, "duration"));
        let default_duration = (duration_ticks, dur.is_some());
        let repair_ticks = merged
            .get("repair")
            .and_then(|f| f.num().map(|x| (x, f.span)))
            .map(|(x, s)| self.ticks(x, s, "repair time"))
            .unwrap_or(0);
        if reach_list.is_empty() && !kind_unknown {
            let why = match reach_source {
                ReachSource::Explicit(_) => "its `reach` set is empty".to_string(),
                ReachSource::Radius => "no task lies within its `reach_radius` of its `base`".to_string(),
                ReachSource::Kinematics => "inverse kinematics reaches no task clear of the obstacles".to_string(),
                ReachSource::None => {
                    "it has no `reach` set, and none can be derived (that needs `reach_radius` and `base`)".to_string()
                }
            };
            self.diags.push(
                Diagnostic::new(Code::W0302, format!("robot `{}` can reach no task", r.name.name))
                    .primary(r.name.span, why)
                    .help("give it a `reach` set, or a `reach_radius` and `base`; otherwise it stays at home"),
            );
        }
        let robot = Robot {
            name: r.name.name.clone(),
            span: r.name.span,
            kind: r.kind.as_ref().map(|k| k.name.clone()),
            base,
            home,
            home_span: merged.get("home").map(|f| f.span),
            reach: reach_list,
            reach_source,
            reach_radius_m,
            speed_mps,
            arm_radius_m: num("arm_radius").unwrap_or(0.100),
            shoulder_m: num("shoulder").unwrap_or(0.8),
            move_time_ticks,
            duration_ticks,
            interrupt: num("interrupt").unwrap_or(0.0),
            repair_ticks,
            uses_geometry,
            urdf,
        };
        (robot, default_duration, kind_unknown)
    }

    /// The robot's URDF model, placed, when it has a `urdf` (problems reported).
    fn robot_urdf(&mut self, merged: &FieldMap<'a>, base: Option<[f64; 3]>) -> Option<UrdfRobot> {
        let f = merged.get("urdf")?;
        let (file, span) = (f.str()?, f.span);
        let flange = merged
            .get("flange")
            .and_then(FieldVal::name)
            .map(|i| (i.name.as_str(), i.span));
        let model = self.urdf_model(file, span, flange)?;
        let num = |n: &str| merged.get(n).and_then(FieldVal::num);
        let yaw = num("base_yaw").unwrap_or(0.0);
        let tool = merged
            .get("tool")
            .and_then(FieldVal::vec3)
            .unwrap_or([0.0; 3]);
        let joint_speed = num("joint_speed").unwrap_or(1.0);
        if let Some(js) = merged.get("joint_speed").filter(|_| joint_speed <= 0.0) {
            self.diags.push(
                Diagnostic::new(Code::E0203, "`joint_speed` must be positive")
                    .primary(js.span, "a robot at 0 % of its joint speeds never moves")
                    .help("e.g. `joint_speed = 80 %;`"),
            );
            return None;
        }
        Some(UrdfRobot {
            file: file.to_string(),
            span,
            placed: Placed::new(model, base.unwrap_or([0.0; 3]), yaw, tool),
            yaw,
            tool,
            joint_speed,
        })
    }

    /// The tasks that inverse kinematics reaches clear of the obstacles (the home's
    /// solution, or the zero configuration, is the reference).
    fn kinematic_reach(
        &mut self,
        u: &UrdfRobot,
        home: Option<[f64; 3]>,
        tasks: &[&ast::TaskDecl],
        tinfo: &[TaskInfo],
    ) -> BTreeMap<TaskId, Span> {
        let p = &u.placed;
        let gap = crate::kinematics::obstacle_gap(self.clearance_m);
        let world = &self.world;
        let mut free = |q: &[f64]| world.hit(p, q, gap).is_none();
        let zero = p.model.zero_config();
        let reference = home
            .and_then(|h| ik::solve(p, &ik::target(h, [0.0, 0.0, -1.0]), &zero, &mut free))
            .unwrap_or(zero);
        let mut out = BTreeMap::new();
        for (i, t) in tinfo.iter().enumerate() {
            let Some(pos) = t.pos else { continue };
            if ik::solve(p, &ik::target(pos, t.normal), &reference, &mut free).is_some() {
                out.insert(i, tasks[i].name.span);
            }
        }
        out
    }

    /// The fields of the robot's kind (E0103 for an unknown kind), and whether what the
    /// kind gives is in doubt (unknown, or declared twice).
    fn kind_fields(&mut self, r: &ast::RobotDecl) -> (FieldMap<'a>, bool) {
        let mut merged: FieldMap<'a> = BTreeMap::new();
        let mut kind_unknown = false;
        if let Some(k) = &r.kind {
            match self.kinds.iter().find(|x| x.decl.name.name == k.name) {
                Some(info) => {
                    merged = info.fields.clone();
                    if info.ambiguous {
                        kind_unknown = true;
                    }
                }
                None => {
                    let names: Vec<&str> = self
                        .kinds
                        .iter()
                        .map(|x| x.decl.name.name.as_str())
                        .collect();
                    let mut d = unknown(Code::E0103, "kind", k, &names);
                    if d.help.is_none()
                        && ["spot_welder", "gluer", "handler"].contains(&k.name.as_str())
                    {
                        d = d.help(
                            "the standard kinds need `import std.robots;` at the top of the file",
                        );
                    } else if d.help.is_none() {
                        d = d.help(
                            "declare it with `kind NAME { … }` or import a library that does",
                        );
                    }
                    self.diags.push(d);
                    kind_unknown = true;
                }
            }
        }
        (merged, kind_unknown)
    }

    /// The reach set: as written (names resolved), or every task within `reach_radius`
    /// of `base`; where it came from.
    fn reach(
        &mut self,
        merged: &FieldMap<'a>,
        reach_radius_m: Option<f64>,
        base: Option<[f64; 3]>,
        tasks: &[&ast::TaskDecl],
        tinfo: &[TaskInfo],
        names: &Names<'a>,
    ) -> (ReachSource, BTreeMap<TaskId, Span>) {
        let mut reach_source = ReachSource::None;
        let mut reach: BTreeMap<TaskId, Span> = BTreeMap::new();
        if let Some(fv) = merged.get("reach") {
            reach_source = ReachSource::Explicit(fv.span);
            if let Some(set) = fv.set() {
                for id in set {
                    if let Some(t) = names.resolve_task(id, self.diags) {
                        reach.entry(t).or_insert(id.span);
                    }
                }
            }
        } else if let (Some(radius), Some(b)) = (reach_radius_m, base) {
            reach_source = ReachSource::Radius;
            for (i, t) in tinfo.iter().enumerate() {
                if let Some(p) = t.pos {
                    if dist(p, b) <= radius + 1e-12 {
                        reach.insert(i, tasks[i].name.span);
                    }
                }
            }
        }
        (reach_source, reach)
    }
}
