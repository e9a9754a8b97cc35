//! Name resolution and checking: from syntax trees to the checked [`Cell`].
//!
//! The checker reports everything it can in one run and never stops at the first
//! problem; where a value is invalid it is left out quietly so that no follow-up
//! diagnostic claims it is missing. When any file has syntax errors, only those are
//! reported (a tree rebuilt after error recovery would give misleading follow-ups).

pub mod fields;
pub mod load;
pub mod units;

use std::cmp::Reverse;
use std::collections::{BTreeMap, BTreeSet, BinaryHeap, HashMap, HashSet};

use petgraph::graph::{DiGraph, NodeIndex};

use crate::diagnostics::{Code, Diagnostic, did_you_mean, sort};
use crate::model::{
    Cell, Cmp, DeclaredConflict, DeclaredMove, Loc, Obstacle, Path, Property, Query, ReachSource,
    Robot, RobotId, StateExpr, Task, TaskId, TimeBound,
};
use crate::source::{FileId, Sources, Span};
use crate::syntax::ast::{self, Ident, Item};
use crate::text::{count, fmt_num};
use fields::{FieldMap, FieldVal};

/// The result of checking one file: the cell (when the file holds one and no error was
/// found) and every diagnostic, sorted by position.
pub struct Checked {
    pub cell: Option<Cell>,
    pub diagnostics: Vec<Diagnostic>,
}

/// Check the file `main`, already added to `sources`, with all its imports.
pub fn check(sources: &mut Sources, main: FileId) -> Checked {
    check_keeping_trees(sources, main).0
}

/// [`check`], also returning the syntax trees of every file loaded (the IDE queries
/// walk them; a file with syntax errors has its tree as rebuilt by error recovery).
pub fn check_keeping_trees(sources: &mut Sources, main: FileId) -> (Checked, load::Loaded) {
    let mut diags = Vec::new();
    let loaded = load::load(sources, main, &mut diags);
    let mut cell = None;
    if !loaded.syntax_errors {
        let kinds = collect_kinds(&loaded, &mut diags);
        if let Some(ast::File {
            body: ast::Body::Kinds(ks),
            ..
        }) = loaded.get(main)
        {
            if ks.is_empty() {
                let span = Span::new(main, 0, 0);
                diags.push(
                    Diagnostic::new(Code::W0603, "the file declares nothing")
                        .primary(span, "no cell and no kind in this file")
                        .help("declare `cell NAME { … }`, or kinds for a library"),
                );
            }
        }
        if let Some(ast::File {
            body: ast::Body::Cell(c),
            ..
        }) = loaded.get(main)
        {
            cell = Checker::new(sources, &mut diags, kinds).cell(c);
        }
    }
    sort(&mut diags);
    if crate::diagnostics::has_errors(&diags) {
        cell = None;
    }
    (
        Checked {
            cell,
            diagnostics: diags,
        },
        loaded,
    )
}

/// Check source text that is not on disk (tests, generated cells); imports resolve
/// against the current directory.
pub fn check_text(sources: &mut Sources, name: &str, text: &str) -> Checked {
    let id = sources.add(name, text, crate::source::Origin::Memory);
    check(sources, id)
}

/// A kind declaration with its evaluated fields.
struct KindInfo<'a> {
    decl: &'a ast::KindDecl,
    fields: FieldMap<'a>,
    /// Declared again (reported): robots of this kind may have meant the other one.
    ambiguous: bool,
}

/// The kinds of every library file loaded (each checked once, where it is declared).
fn collect_kinds<'a>(loaded: &'a load::Loaded, diags: &mut Vec<Diagnostic>) -> Vec<KindInfo<'a>> {
    let mut out: Vec<KindInfo<'a>> = Vec::new();
    for (_, file) in &loaded.files {
        let decls: Vec<&ast::KindDecl> = match &file.body {
            ast::Body::Kinds(ks) => ks.iter().collect(),
            ast::Body::Cell(_) => continue,
        };
        for k in decls {
            push_kind(&mut out, k, diags);
        }
    }
    out
}

fn push_kind<'a>(out: &mut Vec<KindInfo<'a>>, k: &'a ast::KindDecl, diags: &mut Vec<Diagnostic>) {
    let fields = fields::eval(
        &k.fields,
        &format!("kind `{}`", k.name.name),
        fields::ROBOT,
        diags,
    );
    if let Some(prev) = out.iter_mut().find(|p| p.decl.name.name == k.name.name) {
        diags.push(duplicate("kind", &k.name, prev.decl.name.span));
        prev.ambiguous = true;
        return;
    }
    out.push(KindInfo {
        decl: k,
        fields,
        ambiguous: false,
    });
}

fn duplicate(sort: &str, name: &Ident, first: Span) -> Diagnostic {
    Diagnostic::new(
        Code::E0108,
        format!("the {sort} `{}` is declared twice", name.name),
    )
    .primary(name.span, "declared again here")
    .secondary(first, "first declared here")
    .help(format!("{sort} names must be unique; rename one of them"))
}

fn unknown(code: Code, sort: &str, name: &Ident, candidates: &[&str]) -> Diagnostic {
    let mut d = Diagnostic::new(code, format!("unknown {sort} `{}`", name.name))
        .primary(name.span, format!("no {sort} of this name"));
    if let Some(s) = did_you_mean(&name.name, candidates.iter().copied()) {
        d = d.help(format!("did you mean `{s}`?"));
    } else if candidates.is_empty() {
        d = d.help(format!("the cell declares no {sort}"));
    }
    d
}

struct Checker<'a, 's> {
    sources: &'s Sources,
    diags: &'s mut Vec<Diagnostic>,
    kinds: Vec<KindInfo<'a>>,
    tick_s: f64,
    /// Spans already warned about for rounding (a kind's value is used by many robots).
    rounded: HashSet<Span>,
}

impl<'a, 's> Checker<'a, 's> {
    fn new(sources: &'s Sources, diags: &'s mut Vec<Diagnostic>, kinds: Vec<KindInfo<'a>>) -> Self {
        Checker {
            sources,
            diags,
            kinds,
            tick_s: 0.1,
            rounded: HashSet::new(),
        }
    }

    /// Seconds to ticks, warning (once per span) when the value is rounded up.
    /// A time beyond [`units::MAX_TICKS`] is an error (E0205), reported once per span.
    fn ticks(&mut self, seconds: f64, span: Span, what: &str) -> u32 {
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

    fn cell(mut self, c: &'a ast::CellDecl) -> Option<Cell> {
        // Sort the items.
        let mut cell_fields = Vec::new();
        let mut robots: Vec<&'a ast::RobotDecl> = Vec::new();
        let mut tasks: Vec<&'a ast::TaskDecl> = Vec::new();
        let mut obstacles: Vec<&'a ast::ObstacleDecl> = Vec::new();
        let mut conflicts = Vec::new();
        let mut moves = Vec::new();
        let mut props: Vec<&'a ast::PropertyDecl> = Vec::new();
        for item in &c.items {
            match item {
                Item::Field(f) => cell_fields.push(f.clone()),
                Item::Kind(k) => push_kind(&mut self.kinds, k, self.diags),
                Item::Robot(r) => {
                    if let Some(p) = robots.iter().find(|p| p.name.name == r.name.name) {
                        self.diags.push(duplicate("robot", &r.name, p.name.span));
                    } else {
                        robots.push(r);
                    }
                }
                Item::Task(t) => {
                    if t.name.name == "home" {
                        self.diags.push(
                            Diagnostic::new(Code::E0110, "no task may be called `home`")
                                .primary(
                                    t.name.span,
                                    "`home` always means the robot's home position",
                                )
                                .help("rename the task"),
                        );
                    } else if let Some(p) = tasks.iter().find(|p| p.name.name == t.name.name) {
                        self.diags.push(duplicate("task", &t.name, p.name.span));
                    } else {
                        tasks.push(t);
                    }
                }
                Item::Obstacle(o) => {
                    if let Some(p) = obstacles.iter().find(|p| p.name.name == o.name.name) {
                        self.diags.push(duplicate("obstacle", &o.name, p.name.span));
                    } else {
                        obstacles.push(o);
                    }
                }
                Item::Conflict(x) => conflicts.push(x),
                Item::Move(m) => moves.push(m),
                Item::Property(p) => {
                    if let Some(q) = props.iter().find(|q| q.name.name == p.name.name) {
                        self.diags.push(duplicate("property", &p.name, q.name.span));
                    } else {
                        props.push(p);
                    }
                }
            }
        }

        // Cell fields.
        let cf = fields::eval(
            &cell_fields,
            &format!("cell `{}`", c.name.name),
            fields::CELL,
            self.diags,
        );
        if let Some(f) = cf.get("tick") {
            match f.num() {
                Some(t) => self.tick_s = t,
                None => {
                    // An invalid tick was reported; E0204 says why for the zero case.
                    if let Some(crate::syntax::ast::Field { value, .. }) =
                        cell_fields.iter().find(|f| f.name.name == "tick")
                    {
                        self.tick_problem(value);
                    }
                }
            }
        }
        let clearance_m = cf.get("clearance").and_then(FieldVal::num).unwrap_or(0.020);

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
        let resolve_task = |id: &Ident, diags: &mut Vec<Diagnostic>| -> Option<TaskId> {
            let r = task_index.get(id.name.as_str()).copied();
            if r.is_none() {
                diags.push(unknown(Code::E0102, "task", id, &task_names));
            }
            r
        };

        // Tasks.
        struct TaskInfo<'a> {
            pos: Option<[f64; 3]>,
            pos_span: Option<Span>,
            duration: Option<(f64, Span)>,
            duration_set: bool,
            after: Vec<(TaskId, Span)>,
            _f: FieldMap<'a>,
        }
        let mut tinfo = Vec::new();
        for t in &tasks {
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
                    if let Some(d) = resolve_task(dep, self.diags) {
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
                _f: f,
            });
        }

        // Robots: merge kinds, evaluate, resolve reach.
        let mut model_robots: Vec<Robot> = Vec::new();
        let mut robot_default_duration: Vec<(Option<u32>, bool)> = Vec::new();
        // Robots whose kind is unknown or that have an invalid field (both reported):
        // what is missing may have come from there, so no follow-up diagnostic about
        // their reach, move times or durations may blame them for it.
        let mut kind_unknown: Vec<bool> = Vec::new();
        for r in &robots {
            let what = format!("robot `{}`", r.name.name);
            let own = fields::eval(&r.fields, &what, fields::ROBOT, self.diags);
            let mut merged: FieldMap<'a> = BTreeMap::new();
            kind_unknown.push(false);
            if let Some(k) = &r.kind {
                match self.kinds.iter().find(|x| x.decl.name.name == k.name) {
                    Some(info) => {
                        merged = info.fields.clone();
                        if info.ambiguous {
                            *kind_unknown.last_mut().expect("pushed above") = true;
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
                            d = d.help("the standard kinds need `import std.robots;` at the top of the file");
                        } else if d.help.is_none() {
                            d = d.help(
                                "declare it with `kind NAME { … }` or import a library that does",
                            );
                        }
                        self.diags.push(d);
                        *kind_unknown.last_mut().expect("pushed above") = true;
                    }
                }
            }
            for (k, v) in own {
                merged.insert(k, v);
            }
            if merged.values().any(|f| f.val.is_none()) {
                *kind_unknown.last_mut().expect("pushed above") = true;
            }
            let num = |n: &str| merged.get(n).and_then(FieldVal::num);
            let vec3 = |n: &str| merged.get(n).and_then(FieldVal::vec3);
            let base = vec3("base");
            let home = vec3("home");
            let reach_radius_m = num("reach_radius");
            let mut reach_source = ReachSource::None;
            let mut reach: BTreeMap<TaskId, Span> = BTreeMap::new();
            if let Some(fv) = merged.get("reach") {
                reach_source = ReachSource::Explicit(fv.span);
                if let Some(set) = fv.set() {
                    for id in set {
                        if let Some(t) = resolve_task(id, self.diags) {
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
            let speed_mps = num("speed");
            let reach_list: Vec<TaskId> = reach.keys().copied().collect();
            let uses_geometry = base.is_some()
                && home.is_some()
                && speed_mps.is_some()
                && reach_list.iter().all(|&t| tinfo[t].pos.is_some());
            let move_time_ticks = merged
                .get("move_time")
                .and_then(|f| f.num().map(|x| (x, f.span)))
                .map(|(x, s)| self.ticks(x, s, "move time").max(1));
            let dur = merged.get("duration");
            let duration_ticks = dur
                .and_then(|f| f.num().map(|x| (x, f.span)))
                .map(|(x, s)| self.ticks(x, s, "duration"));
            robot_default_duration.push((duration_ticks, dur.is_some()));
            let repair_ticks = merged
                .get("repair")
                .and_then(|f| f.num().map(|x| (x, f.span)))
                .map(|(x, s)| self.ticks(x, s, "repair time"))
                .unwrap_or(0);
            if reach_list.is_empty() && !kind_unknown[kind_unknown.len() - 1] {
                let why = match reach_source {
                    ReachSource::Explicit(_) => "its `reach` set is empty".to_string(),
                    ReachSource::Radius => "no task lies within its `reach_radius` of its `base`".to_string(),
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
            model_robots.push(Robot {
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
            });
        }

        // Every task reachable; durations per robot.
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
                    let r = &robots[robot_index[name.as_str()]];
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
        if model_robots.is_empty() || model_tasks.is_empty() {
            let what = match (model_robots.is_empty(), model_tasks.is_empty()) {
                (true, true) => "no robots and no tasks",
                (true, false) => "no robots",
                _ => "no tasks",
            };
            self.diags.push(
                Diagnostic::new(
                    Code::W0602,
                    format!("cell `{}` declares {what}", c.name.name),
                )
                .primary(c.name.span, "nothing to schedule"),
            );
        }

        // Dependencies.
        let edges: Vec<Vec<(TaskId, Span)>> = tinfo.iter().map(|t| t.after.clone()).collect();
        let topo_order = self.dependencies(&tasks, &edges);

        // Moves.
        let mut model_moves: Vec<DeclaredMove> = Vec::new();
        for m in &moves {
            let Some(r) = self.resolve_robot(&m.robot, &robot_index, &robot_names) else {
                continue;
            };
            let from =
                self.resolve_loc(&m.from, r, &model_robots, &task_index, &task_names, "move");
            let to = self.resolve_loc(&m.to, r, &model_robots, &task_index, &task_names, "move");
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
                        loc_text(a, &task_names),
                        loc_text(b, &task_names)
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
        self.move_times(
            &model_robots,
            &model_moves,
            &robots,
            &task_names,
            &kind_unknown,
        );

        // Conflicts.
        let mut model_conflicts = Vec::new();
        for x in &conflicts {
            let ra = self.resolve_robot(&x.a.0, &robot_index, &robot_names);
            let rb = self.resolve_robot(&x.b.0, &robot_index, &robot_names);
            let ta = ra.and_then(|r| {
                self.resolve_reach_task(
                    &x.a.1,
                    r,
                    &model_robots,
                    &task_index,
                    &task_names,
                    "conflict",
                )
            });
            let tb = rb.and_then(|r| {
                self.resolve_reach_task(
                    &x.b.1,
                    r,
                    &model_robots,
                    &task_index,
                    &task_names,
                    "conflict",
                )
            });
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

        // Obstacles.
        let mut model_obstacles = Vec::new();
        for o in &obstacles {
            let what = format!("obstacle `{}`", o.name.name);
            let f = fields::eval(&o.fields, &what, fields::OBSTACLE, self.diags);
            let mut missing = Vec::new();
            for need in ["center", "size"] {
                if !f.contains_key(need) {
                    missing.push(need);
                }
            }
            if !missing.is_empty() {
                let list = missing
                    .iter()
                    .map(|m| format!("`{m}`"))
                    .collect::<Vec<_>>()
                    .join(" and ");
                self.diags.push(
                    Diagnostic::new(Code::E0111, format!("{what} has no {list}"))
                        .primary(o.name.span, format!("missing {list}"))
                        .help("an obstacle is a box: give its `center = (x, y, z) m;` and `size = (dx, dy, dz) m;`"),
                );
                continue;
            }
            if let (Some(center), Some(size)) = (f["center"].vec3(), f["size"].vec3()) {
                model_obstacles.push(Obstacle {
                    name: o.name.name.clone(),
                    span: o.name.span,
                    center,
                    size,
                });
            }
        }

        // Properties.
        let mut model_props = Vec::new();
        for p in &props {
            let ctx = PropCtx {
                robots: &model_robots,
                robot_index: &robot_index,
                robot_names: &robot_names,
                task_index: &task_index,
                task_names: &task_names,
            };
            if let Some(query) = self.query(&p.query, &ctx) {
                model_props.push(Property {
                    name: p.name.name.clone(),
                    span: p.name.span,
                    text: self.sources.snippet(p.query.span).to_string(),
                    query,
                });
            }
        }

        Some(Cell {
            name: c.name.name.clone(),
            file: c.span.file,
            span: c.name.span,
            tick_s: self.tick_s,
            clearance_m,
            robots: model_robots,
            tasks: model_tasks,
            obstacles: model_obstacles,
            conflicts: model_conflicts,
            moves: model_moves,
            properties: model_props,
            topo_order,
        })
    }

    fn tick_problem(&mut self, value: &ast::Value) {
        if let ast::ValueKind::Quantity(n, _) = &value.kind {
            if n.value <= 0.0 {
                // Replace the generic sign error by the specific one.
                self.diags.retain(|d| {
                    !(d.code == Code::E0203
                        && d.primary.as_ref().is_some_and(|p| p.span == value.span))
                });
                self.diags.push(
                    Diagnostic::new(Code::E0204, "`tick` must be a positive duration")
                        .primary(value.span, if n.value < 0.0 { "this is negative" } else { "this is zero" })
                        .help("the tick is the time resolution of both back ends, e.g. `tick = 100 ms;`"),
                );
            }
        }
    }

    fn resolve_robot(
        &mut self,
        id: &Ident,
        index: &HashMap<&str, RobotId>,
        names: &[&str],
    ) -> Option<RobotId> {
        let r = index.get(id.name.as_str()).copied();
        if r.is_none() {
            self.diags.push(unknown(Code::E0101, "robot", id, names));
        }
        r
    }

    fn resolve_reach_task(
        &mut self,
        id: &Ident,
        r: RobotId,
        robots: &[Robot],
        index: &HashMap<&str, TaskId>,
        names: &[&str],
        what: &str,
    ) -> Option<TaskId> {
        let Some(&t) = index.get(id.name.as_str()) else {
            self.diags.push(unknown(Code::E0102, "task", id, names));
            return None;
        };
        if !robots[r].reaches(t) {
            let reach: Vec<&str> = robots[r].reach.iter().map(|&t| names[t]).collect();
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

    fn resolve_loc(
        &mut self,
        id: &Ident,
        r: RobotId,
        robots: &[Robot],
        index: &HashMap<&str, TaskId>,
        names: &[&str],
        what: &str,
    ) -> Option<Loc> {
        if id.name == "home" {
            return Some(Loc::Home);
        }
        self.resolve_reach_task(id, r, robots, index, names, what)
            .map(Loc::Task)
    }

    /// Self-dependencies (E0304), cycles (E0303, naming every task on the cycle), and a
    /// deterministic topological order (smallest index first among the ready tasks).
    fn dependencies(
        &mut self,
        tasks: &[&ast::TaskDecl],
        edges: &[Vec<(TaskId, Span)>],
    ) -> Vec<TaskId> {
        let n = tasks.len();
        let mut g: DiGraph<TaskId, Span> = DiGraph::with_capacity(n, 0);
        let nodes: Vec<NodeIndex> = (0..n).map(|i| g.add_node(i)).collect();
        let mut self_loop = false;
        for (t, deps) in edges.iter().enumerate() {
            for &(d, span) in deps {
                if d == t {
                    self_loop = true;
                    self.diags.push(
                        Diagnostic::new(
                            Code::E0304,
                            format!("task `{}` depends on itself", tasks[t].name.name),
                        )
                        .primary(span, "listed in its own `after` set")
                        .help("remove it from the set"),
                    );
                } else {
                    g.add_edge(nodes[d], nodes[t], span);
                }
            }
        }
        let mut cyclic = false;
        let mut sccs = petgraph::algo::tarjan_scc(&g);
        sccs.iter_mut().for_each(|s| s.sort());
        sccs.sort();
        for scc in sccs.iter().filter(|s| s.len() > 1) {
            cyclic = true;
            let cycle = find_cycle(&g, scc);
            let names: Vec<&str> = cycle
                .iter()
                .map(|&i| tasks[g[i]].name.name.as_str())
                .collect();
            let mut text = names.join(" -> ");
            text.push_str(&format!(" -> {}", names[0]));
            // Edge spans: the dependency entry in the `after` set of each later task.
            let mut d = Diagnostic::new(Code::E0303, format!("dependency cycle: {text}"))
                .help("none of these tasks can ever start; remove one of the dependencies");
            // The primary label goes to the dependency written first in the file.
            let first = (0..cycle.len())
                .filter_map(|k| {
                    g.find_edge(cycle[k], cycle[(k + 1) % cycle.len()])
                        .map(|e| (g[e].start, k))
                })
                .min()
                .map_or(0, |(_, k)| k);
            for (k, &node) in cycle.iter().enumerate() {
                let next = cycle[(k + 1) % cycle.len()];
                let e = g.find_edge(node, next).map(|e| g[e]);
                let msg = format!(
                    "`{}` waits for `{}`",
                    tasks[g[next]].name.name, tasks[g[node]].name.name
                );
                if let Some(span) = e {
                    d = if k == first {
                        d.primary(span, msg)
                    } else {
                        d.secondary(span, msg)
                    };
                }
            }
            self.diags.push(d);
        }
        if self_loop || cyclic {
            return (0..n).collect();
        }
        // Kahn's algorithm with a min-heap: the order is the same on every run.
        let mut indeg = vec![0usize; n];
        for deps in edges {
            let _ = deps;
        }
        for (t, deps) in edges.iter().enumerate() {
            indeg[t] = deps.len();
        }
        let mut dependents: Vec<Vec<TaskId>> = vec![Vec::new(); n];
        for (t, deps) in edges.iter().enumerate() {
            for &(d, _) in deps {
                dependents[d].push(t);
            }
        }
        let mut ready: BinaryHeap<Reverse<TaskId>> =
            (0..n).filter(|&t| indeg[t] == 0).map(Reverse).collect();
        let mut order = Vec::with_capacity(n);
        while let Some(Reverse(t)) = ready.pop() {
            order.push(t);
            for &u in &dependents[t] {
                indeg[u] -= 1;
                if indeg[u] == 0 {
                    ready.push(Reverse(u));
                }
            }
        }
        order
    }

    /// E0305: every ordered pair of distinct locations of a robot without geometry
    /// needs a `move` or a `move_time`.
    fn move_times(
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

    fn query(&mut self, q: &ast::Query, ctx: &PropCtx<'_>) -> Option<Query> {
        Some(match &q.kind {
            ast::QueryKind::ProbBound(cmp, n, path) => {
                let ok = units::require_probability(n.value, n.span, self.diags);
                let path = self.path(path, ctx);
                let cmp = match cmp {
                    ast::Cmp::Ge => Cmp::Ge,
                    ast::Cmp::Gt => Cmp::Gt,
                    ast::Cmp::Le => Cmp::Le,
                    ast::Cmp::Lt => Cmp::Lt,
                };
                if !ok {
                    return None;
                }
                Query::ProbBound(cmp, n.value, path?)
            }
            ast::QueryKind::Prob(path) => Query::Prob(self.path(path, ctx)?),
            ast::QueryKind::Reward(s) => Query::Reward(self.state(s, ctx)?),
        })
    }

    fn path(&mut self, p: &ast::Path, ctx: &PropCtx<'_>) -> Option<Path> {
        Some(match p {
            ast::Path::Eventually(bound, s) => {
                let b = bound.as_ref().map(|(n, u)| {
                    let dim = units::unit(u, self.diags);
                    match dim {
                        Some((units::Dim::Duration, f)) => {
                            let ticks = (n.value * f / self.tick_s + 1e-9)
                                .floor()
                                .clamp(0.0, u32::MAX as f64)
                                as u32;
                            if ticks == 0 && n.value > 0.0 {
                                self.diags.push(
                                    Diagnostic::new(
                                        Code::W0604,
                                        format!(
                                            "the time bound {} s is less than one {} s tick",
                                            fmt_num(n.value * f),
                                            fmt_num(self.tick_s)
                                        ),
                                    )
                                    .primary(n.span.to(u.span), "rounds down to 0 ticks")
                                    .note("the property then looks at the initial state only")
                                    .help("use a bound of at least one tick, or a finer `tick`"),
                                );
                            }
                            Some(TimeBound {
                                seconds: n.value * f,
                                ticks,
                            })
                        }
                        Some((d, _)) => {
                            self.diags.push(
                                Diagnostic::new(
                                    Code::E0201,
                                    format!("a time bound must be a duration, found {}", d.noun()),
                                )
                                .primary(u.span, "not a unit of time")
                                .help("write e.g. `F <= 30 s cycle_completed`"),
                            );
                            None
                        }
                        None => None,
                    }
                });
                let s = self.state(s, ctx);
                let b = match b {
                    Some(None) => return None,
                    Some(Some(b)) => Some(b),
                    None => None,
                };
                Path::Eventually(b, s?)
            }
            ast::Path::Globally(s) => Path::Globally(self.state(s, ctx)?),
            ast::Path::GloballyEventually(s) => Path::GloballyEventually(self.state(s, ctx)?),
            ast::Path::EventuallyGlobally(s) => Path::EventuallyGlobally(self.state(s, ctx)?),
            ast::Path::Until(a, b) => {
                let a = self.state(a, ctx);
                let b = self.state(b, ctx);
                Path::Until(a?, b?)
            }
            ast::Path::Next(s) => Path::Next(self.state(s, ctx)?),
        })
    }

    fn state(&mut self, s: &ast::State, ctx: &PropCtx<'_>) -> Option<StateExpr> {
        const ATOMS: &[&str] = &["cycle_completed", "collision"];
        const ROBOT_PREDICATES: &[&str] = &["interrupted", "idle", "busy"];
        const ALL: &[&str] = &[
            "cycle_completed",
            "collision",
            "done",
            "interrupted",
            "idle",
            "busy",
            "at",
        ];
        Some(match &s.kind {
            ast::StateKind::True => StateExpr::True,
            ast::StateKind::False => StateExpr::False,
            ast::StateKind::Atom(id) => match id.name.as_str() {
                "cycle_completed" => StateExpr::CycleCompleted,
                "collision" => StateExpr::Collision,
                name if ALL.contains(&name) => {
                    let arg = if name == "done" { "TASK" } else { "ROBOT" };
                    self.diags.push(
                        Diagnostic::new(Code::E0107, format!("`{name}` needs an argument"))
                            .primary(id.span, format!("write `{name}({arg})`")),
                    );
                    return None;
                }
                _ => {
                    let mut d =
                        Diagnostic::new(Code::E0107, format!("unknown predicate `{}`", id.name))
                            .primary(id.span, "not an atom of the property language");
                    d = match did_you_mean(&id.name, ATOMS.iter().copied()) {
                        Some(x) => d.help(format!("did you mean `{x}`?")),
                        None => d.help("the atoms are cycle_completed, collision, done(t), interrupted(R), idle(R), busy(R), at(R, loc)"),
                    };
                    if ctx.task_index.contains_key(id.name.as_str()) {
                        d = d.help(format!(
                            "to say the task is done, write `done({})`",
                            id.name
                        ));
                    }
                    self.diags.push(d);
                    return None;
                }
            },
            ast::StateKind::Call(f, a) => match f.name.as_str() {
                "done" => {
                    let t = ctx.task_index.get(a.name.as_str()).copied();
                    if t.is_none() {
                        self.diags
                            .push(unknown(Code::E0102, "task", a, ctx.task_names));
                    }
                    StateExpr::Done(t?)
                }
                name if ROBOT_PREDICATES.contains(&name) => {
                    let r = self.resolve_robot(a, ctx.robot_index, ctx.robot_names)?;
                    match name {
                        "interrupted" => StateExpr::Interrupted(r),
                        "idle" => StateExpr::Idle(r),
                        _ => StateExpr::Busy(r),
                    }
                }
                _ => {
                    let mut d =
                        Diagnostic::new(Code::E0107, format!("unknown predicate `{}`", f.name))
                            .primary(f.span, "not a predicate of the property language");
                    d = match did_you_mean(&f.name, ["done", "interrupted", "idle", "busy"]) {
                        Some(x) => d.help(format!("did you mean `{x}`?")),
                        None => d.help("the predicates are done(TASK), interrupted(ROBOT), idle(ROBOT), busy(ROBOT), at(ROBOT, LOCATION)"),
                    };
                    self.diags.push(d);
                    return None;
                }
            },
            ast::StateKind::At(r, l) => {
                let r = self.resolve_robot(r, ctx.robot_index, ctx.robot_names)?;
                let loc = self.resolve_loc(
                    l,
                    r,
                    ctx.robots,
                    ctx.task_index,
                    ctx.task_names,
                    "`at` atom",
                )?;
                StateExpr::At(r, loc)
            }
            ast::StateKind::Not(x) => StateExpr::Not(Box::new(self.state(x, ctx)?)),
            ast::StateKind::And(a, b) => {
                let a = self.state(a, ctx);
                let b = self.state(b, ctx);
                StateExpr::And(Box::new(a?), Box::new(b?))
            }
            ast::StateKind::Or(a, b) => {
                let a = self.state(a, ctx);
                let b = self.state(b, ctx);
                StateExpr::Or(Box::new(a?), Box::new(b?))
            }
        })
    }
}

struct PropCtx<'c> {
    robots: &'c [Robot],
    robot_index: &'c HashMap<&'c str, RobotId>,
    robot_names: &'c [&'c str],
    task_index: &'c HashMap<&'c str, TaskId>,
    task_names: &'c [&'c str],
}

/// One cycle through the first node of a strongly connected component, in edge order.
fn find_cycle(g: &DiGraph<TaskId, Span>, scc: &[NodeIndex]) -> Vec<NodeIndex> {
    let members: HashSet<NodeIndex> = scc.iter().copied().collect();
    let start = scc[0];
    // Breadth-first search back to `start` gives the shortest cycle through it.
    let mut prev: HashMap<NodeIndex, NodeIndex> = HashMap::new();
    let mut queue = std::collections::VecDeque::from([start]);
    while let Some(u) = queue.pop_front() {
        let mut succ: Vec<NodeIndex> = g.neighbors(u).filter(|v| members.contains(v)).collect();
        succ.sort();
        for v in succ {
            if v == start {
                let mut cycle = vec![u];
                let mut x = u;
                while x != start {
                    x = prev[&x];
                    cycle.push(x);
                }
                cycle.reverse();
                return cycle;
            }
            if let std::collections::hash_map::Entry::Vacant(e) = prev.entry(v) {
                e.insert(u);
                queue.push_back(v);
            }
        }
    }
    scc.to_vec()
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn loc_text(l: Loc, names: &[&str]) -> String {
    match l {
        Loc::Home => "home".to_string(),
        Loc::Task(t) => names[t].to_string(),
    }
}
