//! PRISM source for external checking with PRISM or Storm, exactly SEMANTICS.md's
//! automaton ("In PRISM"): one module per robot (`loc`, `tgt`, `ph`, `rt`) and per task
//! (`done`), one command per `assign`, `home` and `recover` action, `advance` as one
//! action synchronised over every module, a label for every atom of the property
//! language, and the reward structure `"time"` in seconds.
//!
//! One cycle. Every property speaks of one cycle (docs/SEMANTICS.md, "What a property
//! means"), so by default ([`Cycles::One`]) a `cycle_completed` state is absorbing: its
//! only command is a self-loop `[cycle_end]`, and PRISM and Storm read every path
//! formula of the properties file as written, over the one cycle. [`Cycles::Repeat`]
//! keeps the older cyclic model, where a `[reset]` from `cycle_completed` starts the
//! next cycle; its properties file then translates each path formula so that it still
//! speaks of the first cycle (`F b` becomes `!"cycle_completed" U b`, and so on, see
//! [`Emitter::path`]), because on the cyclic model `F b` of any event that is possible
//! in some cycle has probability 1.
//!
//! The text is generated from the same [`CellSpec`] as the runtime automaton; the
//! checked model only supplies names and source lines for comments. Output is
//! deterministic: the same input gives byte-identical text.
//!
//! Encoding. Locations are the robot's local indices (0 = home, k = the k-th task of
//! its reach set, listed in a comment per module); `tgt = -1` means no target; phases
//! are the constants `IDLE`..`REPAIRING`. Every timing and probability is a named
//! constant at the top, so an engineer can change it by hand (keep each `rt` range
//! large enough: its bound is the largest timing of that robot).
//!
//! What PRISM cannot say:
//! - a task of zero duration would have to be marked done in the same synchronised step
//!   as the interruption draw of the robot arriving there, but the draw and `done` live
//!   in different modules; such cells are rejected with E0701 (the runtime handles
//!   them);
//! - `F <= T` bounds time, not steps, and PRISM has no time-bounded operator for steps of
//!   varying length; such properties are written in Storm's reward-bounded form
//!   (`F{"time"}<=T`) and commented out, so that PRISM can still read the file.

use std::fmt::Write;

use cell_runtime::model::spec::{CellSpec, LocalLoc, Motion, PairBlock};

use crate::diagnostics::{Code, Diagnostic};
use crate::model::{Cell, Cmp, Loc, Path, Query, StateExpr};
use crate::source::Sources;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelType {
    Mdp,
    Dtmc,
}

impl ModelType {
    pub fn keyword(self) -> &'static str {
        match self {
            ModelType::Mdp => "mdp",
            ModelType::Dtmc => "dtmc",
        }
    }
}

/// What happens after a completed cycle (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cycles {
    /// `cycle_completed` is absorbing: the model is one cycle (the default).
    One,
    /// A `reset` starts the next cycle; the properties are translated to the first.
    Repeat,
}

#[derive(Clone, Debug)]
pub struct PrismOptions {
    pub model: ModelType,
    pub cycles: Cycles,
    /// Guard every action by the conflict relation (the shield). Only tests turn this
    /// off, to see Storm find the collisions the shield otherwise prevents.
    pub shield: bool,
    /// The file name for the header comment.
    pub source_name: String,
}

impl Default for PrismOptions {
    fn default() -> Self {
        PrismOptions {
            model: ModelType::Mdp,
            cycles: Cycles::One,
            shield: true,
            source_name: String::new(),
        }
    }
}

/// The PRISM model and its properties file.
#[derive(Clone, Debug, PartialEq)]
pub struct PrismOutput {
    pub model: String,
    pub props: String,
    /// Properties the properties file cannot give PRISM as written (W0702).
    pub warnings: Vec<Diagnostic>,
}

const PHASES: [&str; 6] = [
    "IDLE",
    "MOVING",
    "WORKING",
    "BROKEN",
    "RETURNING",
    "REPAIRING",
];

/// Emit the model and the properties. Errors (E0701) when the cell has a task of zero
/// duration, which PRISM's synchronised step cannot express.
pub fn emit(
    spec: &CellSpec,
    cell: &Cell,
    sources: &Sources,
    opts: &PrismOptions,
) -> Result<PrismOutput, Vec<Diagnostic>> {
    let mut errors = Vec::new();
    for (r, robot) in spec.robots.iter().enumerate() {
        for (i, &t) in robot.reach.iter().enumerate() {
            if robot.work_ticks[i] == 0 {
                errors.push(
                    Diagnostic::new(
                        Code::E0701,
                        format!("task `{}` takes zero time for robot `{}`, which PRISM cannot express", spec.tasks[t].name, robot.name),
                    )
                    .primary(cell.tasks[t].span, "zero duration")
                    .secondary(cell.robots[r].span, "this robot can do it")
                    .help("give the task a duration of at least one tick; the runtime back end accepts it as it is"),
                );
            }
        }
    }
    if !errors.is_empty() {
        return Err(errors);
    }
    // Per robot, the conflicts of its motions with each other robot's (ascending), read
    // from the relation's bit blocks: the block itself for the lower robot of a pair,
    // its transpose for the higher one.
    let mut transposed: Vec<PairBlock> = Vec::new();
    for blk in spec.conflicts.blocks() {
        transposed.push(blk.transposed());
    }
    let mut oriented: Vec<Vec<&PairBlock>> = vec![Vec::new(); spec.robots.len()];
    for blk in spec.conflicts.blocks().iter().chain(&transposed) {
        oriented[blk.a()].push(blk);
    }
    for o in &mut oriented {
        o.sort_by_key(|blk| blk.b());
    }
    let e = Emitter {
        spec,
        cell,
        sources,
        opts,
        oriented,
    };
    let mut warnings = Vec::new();
    for p in &cell.properties {
        if let Some(b) = time_bound(&p.query) {
            warnings.push(
                Diagnostic::new(
                    Code::W0702,
                    format!(
                        "property `{}` has a time bound ({} s), which PRISM cannot check",
                        p.name,
                        crate::check::fmt_num(b)
                    ),
                )
                .primary(p.span, "time-bounded")
                .help("the properties file keeps it in Storm's reward-bounded form, commented out; check it with Storm, `cellc explore` or `cellc verify`"),
            );
        }
        if opts.cycles == Cycles::Repeat && !reward_expressible(&p.query) {
            warnings.push(
                Diagnostic::new(
                    Code::W0703,
                    format!(
                        "property `{}`: the cyclic model (--cycles repeat) cannot express an expected time until a state other than cycle_completed",
                        p.name
                    ),
                )
                .primary(p.span, "left out of the properties file")
                .help("emit the default one-cycle model (without --cycles repeat), where `R =? [ F s ]` is the expected time until `s` within the cycle"),
            );
        }
    }
    Ok(PrismOutput {
        model: e.model(),
        props: e.props(),
        warnings,
    })
}

/// Whether the cyclic model (`--cycles repeat`) can express a query: an expected time
/// only until `cycle_completed` (the first such state ends the first cycle).
fn reward_expressible(q: &Query) -> bool {
    !matches!(q, Query::Reward(s) if *s != StateExpr::CycleCompleted)
}

/// The time bound of a query in seconds, if it has one.
fn time_bound(q: &Query) -> Option<f64> {
    match q {
        Query::ProbBound(_, _, Path::Eventually(Some(b), _))
        | Query::Prob(Path::Eventually(Some(b), _)) => Some(b.seconds),
        _ => None,
    }
}

struct Emitter<'a> {
    spec: &'a CellSpec,
    cell: &'a Cell,
    sources: &'a Sources,
    opts: &'a PrismOptions,
    /// Per robot `r`, one bit matrix per other robot `o` with any conflict (ascending
    /// `o`): rows are the motions of `r`, columns those of `o` (`a()` is `r`).
    oriented: Vec<Vec<&'a PairBlock>>,
}

impl Emitter<'_> {
    fn line(&self, span: crate::source::Span) -> usize {
        self.sources.line_col(span.file, span.start).0
    }

    fn rname(&self, r: usize) -> &str {
        &self.spec.robots[r].name
    }

    fn loc_name(&self, r: usize, l: LocalLoc) -> &str {
        match self.spec.robots[r].task_at(l) {
            None => "home",
            Some(t) => &self.spec.tasks[t].name,
        }
    }

    fn mid(&self, m: Motion) -> usize {
        motion_id(self.spec, m)
    }

    /// "The current motion of robot `robot` is one of `ids`", as a disjunction.
    /// Runs of three or more consecutive ids become one range test.
    /// (Written into one buffer: the conflict formulas are most of a large model.)
    fn current_in(&self, robot: usize, ids: &[usize]) -> String {
        let n = self.rname(robot);
        let mut out = String::with_capacity(ids.len() * (n.len() + 10));
        let mut i = 0;
        while i < ids.len() {
            let mut j = i;
            while j + 1 < ids.len() && ids[j + 1] == ids[j] + 1 {
                j += 1;
            }
            let sep = |out: &mut String| {
                if !out.is_empty() {
                    out.push_str(" | ");
                }
            };
            if j - i >= 2 {
                sep(&mut out);
                let _ = write!(out, "(mid_{n}>={} & mid_{n}<={})", ids[i], ids[j]);
            } else {
                for m in &ids[i..=j] {
                    sep(&mut out);
                    let _ = write!(out, "mid_{n}={m}");
                }
            }
            i = j + 1;
        }
        out
    }

    fn model(&self) -> String {
        // Long formulas start on their own line; no trailing blank after `=`: each
        // ` = \n` loses its last space, in place (the text of a large model is a quarter
        // of a gigabyte, which a `replace` would copy).
        let mut bytes = self.model_text().into_bytes();
        let (mut w, mut p2, mut p1) = (0, 0u8, 0u8);
        for r in 0..bytes.len() {
            let b = bytes[r];
            let drop = b == b' ' && p1 == b'=' && p2 == b' ' && bytes.get(r + 1) == Some(&b'\n');
            (p2, p1) = (p1, b);
            if !drop {
                bytes[w] = b;
                w += 1;
            }
        }
        bytes.truncate(w);
        // Only ASCII spaces were taken out of valid UTF-8.
        String::from_utf8(bytes).unwrap_or_default()
    }

    fn model_text(&self) -> String {
        let s = self.spec;
        let mut o = String::new();
        let _ = writeln!(
            o,
            "// PRISM model of cell `{}`, generated by cellc {} from {}.",
            s.name,
            env!("CARGO_PKG_VERSION"),
            self.opts.source_name
        );
        let _ = writeln!(
            o,
            "// One tick is {} s; every timing below is in ticks.",
            crate::check::fmt_num(s.tick_s)
        );
        let _ = writeln!(
            o,
            "// Semantics: docs/SEMANTICS.md of the cellc project (assign/home/recover are the"
        );
        match self.opts.cycles {
            Cycles::One => {
                let _ = writeln!(
                    o,
                    "// scheduler's choices, `advance` lets time pass). One cycle: a cycle_completed state is"
                );
                let _ = writeln!(
                    o,
                    "// absorbing, so every property is read over the cycle, as cellc reads it."
                );
            }
            Cycles::Repeat => {
                let _ = writeln!(
                    o,
                    "// scheduler's choices, `advance` lets time pass). Repeated cycles (--cycles repeat):"
                );
                let _ = writeln!(
                    o,
                    "// `reset` starts the next cycle; the properties file reads the first cycle."
                );
            }
        }
        if !self.opts.shield {
            let _ = writeln!(
                o,
                "// WARNING: generated WITHOUT the shield (conflict guards dropped), for testing only."
            );
        }
        let _ = writeln!(o, "\n{}\n", self.opts.model.keyword());

        // Constants.
        let _ = writeln!(o, "// Phases of a robot.");
        for (i, p) in PHASES.iter().enumerate() {
            let _ = writeln!(o, "const int {p} = {i};");
        }
        let _ = writeln!(
            o,
            "\n// Seconds per tick (the reward \"time\" counts seconds).\nconst double TICK = {};",
            s.tick_s
        );
        let mut inf = 1u32;
        for (r, robot) in s.robots.iter().enumerate() {
            let name = self.rname(r);
            let rl = &self.cell.robots[r];
            let _ = writeln!(o, "\n// Robot {name} (line {}).", self.line(rl.span));
            let _ = writeln!(
                o,
                "const double INT_{name} = {}; // interruption probability on arriving at a task",
                robot.interrupt
            );
            let _ = writeln!(
                o,
                "const int REPAIR_{name} = {}; // repair ticks at home",
                robot.repair_ticks
            );
            for (i, &t) in robot.reach.iter().enumerate() {
                let tn = &s.tasks[t].name;
                let _ = writeln!(
                    o,
                    "const int WORK_{name}_{tn} = {}; // task {tn} (line {})",
                    robot.work_ticks[i],
                    self.line(self.cell.tasks[t].span)
                );
            }
            let n = robot.locations();
            for a in 0..n {
                for b in 0..n {
                    if a == b {
                        continue;
                    }
                    let (fa, fb) = (
                        self.loc_name(r, a as LocalLoc),
                        self.loc_name(r, b as LocalLoc),
                    );
                    let why = self.move_origin(r, a as LocalLoc, b as LocalLoc);
                    let _ = writeln!(
                        o,
                        "const int MOVE_{name}_{fa}_{fb} = {}; // {why}",
                        robot.move_time(a as LocalLoc, b as LocalLoc)
                    );
                }
            }
            inf = inf.max(self.rt_max(r) + 1);
        }
        let _ = writeln!(
            o,
            "\n// Larger than any remaining time.\nconst int INF = {inf};"
        );

        // Formulas.
        let _ = writeln!(
            o,
            "\n// A robot is busy while it moves, works, returns or is repaired; its current motion"
        );
        let _ = writeln!(
            o,
            "// is (loc, tgt) while it moves or returns, and standing at loc otherwise."
        );
        for r in 0..s.robots.len() {
            let n = self.rname(r);
            let _ = writeln!(
                o,
                "formula busy_{n} = ph_{n}=MOVING | ph_{n}=WORKING | ph_{n}=RETURNING | ph_{n}=REPAIRING;"
            );
            let _ = writeln!(o, "formula moving_{n} = ph_{n}=MOVING | ph_{n}=RETURNING;");
        }
        let _ = writeln!(
            o,
            "// The current motion of R as one number: from * L + to, with L the number of R's"
        );
        let _ = writeln!(o, "// locations (standing at l is l * L + l).");
        for (r, robot) in s.robots.iter().enumerate() {
            let n = self.rname(r);
            let l = robot.locations();
            let _ = writeln!(
                o,
                "formula mid_{n} = moving_{n} ? loc_{n}*{l} + tgt_{n} : loc_{n}*{};",
                l + 1
            );
        }
        let any: Vec<String> = (0..s.robots.len())
            .map(|r| format!("busy_{}", self.rname(r)))
            .collect();
        let _ = writeln!(o, "formula any_busy = {};", or_list(&any));
        let dts: Vec<String> = (0..s.robots.len())
            .map(|r| {
                let n = self.rname(r);
                format!("(busy_{n} ? rt_{n} : INF)")
            })
            .collect();
        let dt = if dts.len() == 1 {
            dts[0].clone()
        } else {
            format!("min({})", dts.join(", "))
        };
        let _ = writeln!(
            o,
            "// The time that passes on `advance`: until the first busy robot finishes its phase."
        );
        let _ = writeln!(o, "formula dt = {dt};");

        let _ = writeln!(
            o,
            "\n// A task can be assigned when it is not done, nobody has it as target, and its"
        );
        let _ = writeln!(o, "// dependencies are done.");
        for (t, task) in s.tasks.iter().enumerate() {
            let tn = &task.name;
            let takers: Vec<String> = s
                .robots
                .iter()
                .enumerate()
                .filter_map(|(r, robot)| {
                    robot.local(t).map(|k| format!("tgt_{}={k}", self.rname(r)))
                })
                .collect();
            let _ = writeln!(o, "formula taken_{tn} = {};", or_list(&takers));
            let mut ready = vec![format!("!done_{tn}"), format!("!taken_{tn}")];
            ready.extend(
                task.after
                    .iter()
                    .map(|&d| format!("done_{}", s.tasks[d].name)),
            );
            let _ = writeln!(o, "formula ready_{tn} = {};", ready.join(" & "));
        }

        let _ = writeln!(
            o,
            "\n// The shield: a motion may start only if it conflicts with no other robot's current"
        );
        let _ = writeln!(
            o,
            "// motion. blocked_R_x: robot R may not now move from where it stands to x."
        );
        for (r, robot) in s.robots.iter().enumerate() {
            let n = self.rname(r);
            for to in 0..robot.locations() as LocalLoc {
                let blocked = self.blocked(r, to);
                let _ = writeln!(
                    o,
                    "formula blocked_{n}_{} = {blocked};",
                    self.loc_name(r, to)
                );
            }
        }
        let _ = writeln!(o, "\n// Move time from where the robot stands to x.");
        for (r, robot) in s.robots.iter().enumerate() {
            let n = self.rname(r);
            for to in 0..robot.locations() as LocalLoc {
                let mut expr = String::new();
                let froms: Vec<LocalLoc> = (0..robot.locations() as LocalLoc)
                    .filter(|&a| a != to)
                    .collect();
                for (i, &a) in froms.iter().enumerate() {
                    let c = format!("MOVE_{n}_{}_{}", self.loc_name(r, a), self.loc_name(r, to));
                    if i + 1 == froms.len() {
                        expr.push_str(&c);
                    } else {
                        let _ = write!(expr, "loc_{n}={a} ? {c} : ");
                    }
                }
                if expr.is_empty() {
                    expr.push('0');
                }
                let _ = writeln!(o, "formula mv_{n}_{} = {expr};", self.loc_name(r, to));
            }
        }
        let _ = writeln!(o, "\n// A robot working on task t finishes in this step.");
        for (t, task) in s.tasks.iter().enumerate() {
            let fin: Vec<String> = s
                .robots
                .iter()
                .enumerate()
                .filter_map(|(r, robot)| {
                    robot.local(t).map(|k| {
                        let n = self.rname(r);
                        format!("(ph_{n}=WORKING & tgt_{n}={k} & rt_{n}=dt)")
                    })
                })
                .collect();
            let _ = writeln!(o, "formula fin_{} = {};", task.name, or_list(&fin));
        }
        let mut cc: Vec<String> = s.tasks.iter().map(|t| format!("done_{}", t.name)).collect();
        cc.extend((0..s.robots.len()).map(|r| {
            let n = self.rname(r);
            format!("ph_{n}=IDLE & loc_{n}=0")
        }));
        let _ = writeln!(o, "\n// Every task done, every robot idle at home.");
        let _ = writeln!(o, "formula cycle_completed = {};", and_list(&cc));
        let _ = writeln!(
            o,
            "\n// No action is allowed and the cycle is not complete: a deadlock. A cycle ends in a"
        );
        let _ = writeln!(o, "// cycle_completed or a stuck state.");
        for (r, robot) in s.robots.iter().enumerate() {
            let n = self.rname(r);
            let guard = |to: LocalLoc| {
                if self.opts.shield {
                    format!(" & !blocked_{n}_{}", self.loc_name(r, to))
                } else {
                    String::new()
                }
            };
            let mut assign: Vec<String> = robot
                .reach
                .iter()
                .enumerate()
                .map(|(i, &t)| format!("(ready_{}{})", s.tasks[t].name, guard(i as LocalLoc + 1)))
                .collect();
            assign.push(format!("(loc_{n}!=0{})", guard(0)));
            let _ = writeln!(
                o,
                "formula can_{n} = (ph_{n}=IDLE & ({})) | (ph_{n}=BROKEN{});",
                assign.join(" | "),
                guard(0)
            );
        }
        let cans: Vec<String> = (0..s.robots.len())
            .map(|r| format!("!can_{}", self.rname(r)))
            .collect();
        let _ = writeln!(
            o,
            "formula stuck = !cycle_completed & !any_busy & {};",
            and_list(&cans)
        );

        // Robot modules.
        for r in 0..s.robots.len() {
            self.robot_module(&mut o, r);
        }
        // Task modules.
        for (t, task) in s.tasks.iter().enumerate() {
            let tn = &task.name;
            let by: Vec<&str> = s
                .robots
                .iter()
                .filter(|robot| robot.local(t).is_some())
                .map(|robot| robot.name.as_str())
                .collect();
            let _ = writeln!(
                o,
                "\n// Task {tn} (line {}), done by {}.",
                self.line(self.cell.tasks[t].span),
                by.join(", ")
            );
            let _ = writeln!(o, "module task_{tn}\n  done_{tn} : bool init false;\n");
            let _ = writeln!(o, "  [advance] any_busy & fin_{tn} -> (done_{tn}'=true);");
            let _ = writeln!(o, "  [advance] any_busy & !fin_{tn} -> true;");
            if self.opts.cycles == Cycles::Repeat {
                let _ = writeln!(o, "  [reset] cycle_completed -> (done_{tn}'=false);");
            }
            let _ = writeln!(o, "endmodule");
        }

        // Labels.
        let _ = writeln!(o, "\n// Atoms of the property language.");
        let _ = writeln!(o, "label \"cycle_completed\" = cycle_completed;");
        let _ = writeln!(o, "label \"stuck\" = stuck;");
        // One disjunct per motion of the lower robot of a pair that conflicts with
        // something: (mid_R = m & (mid_S = … | …)), written straight into the model
        // (most of a large model's text: no list of disjuncts beside it).
        let _ = writeln!(
            o,
            "// Two current motions conflict (from the conflict relation, not the guards)."
        );
        let rows = || {
            s.conflicts.blocks().iter().flat_map(|blk| {
                (0..blk.rows()).filter_map(move |m| {
                    let ids: Vec<usize> = blk.row(m).collect();
                    (!ids.is_empty()).then_some((blk, m, ids))
                })
            })
        };
        let disjunct = |(blk, m, ids): (&PairBlock, usize, Vec<usize>)| {
            format!(
                "(mid_{}={} & ({}))",
                self.rname(blk.a()),
                m,
                self.current_in(blk.b(), &ids)
            )
        };
        let _ = write!(o, "label \"collision\" = ");
        match rows().take(2).count() {
            0 => o.push_str("false"),
            1 => rows().take(1).for_each(|r| o.push_str(&disjunct(r))),
            _ => {
                for (i, r) in rows().enumerate() {
                    o.push_str(if i == 0 { "\n    " } else { "\n  | " });
                    o.push_str(&disjunct(r));
                }
            }
        }
        let _ = writeln!(o, ";");
        for task in &s.tasks {
            let _ = writeln!(o, "label \"done_{0}\" = done_{0};", task.name);
        }
        for (r, robot) in s.robots.iter().enumerate() {
            let n = self.rname(r);
            let _ = writeln!(
                o,
                "label \"interrupted_{n}\" = ph_{n}=BROKEN | ph_{n}=RETURNING | ph_{n}=REPAIRING;"
            );
            let _ = writeln!(o, "label \"idle_{n}\" = ph_{n}=IDLE;");
            let _ = writeln!(o, "label \"busy_{n}\" = busy_{n};");
            for l in 0..robot.locations() as LocalLoc {
                let _ = writeln!(o, "label \"at_{n}_{}\" = loc_{n}={l};", self.loc_name(r, l));
            }
        }
        let _ = writeln!(o, "\n// Time in seconds, counted on advance.");
        let _ = writeln!(
            o,
            "rewards \"time\"\n  [advance] true : dt * TICK;\nendrewards"
        );
        let _ = writeln!(
            o,
            "\n// Time in ticks, for time bounds (Storm's reward-bounded F{{\"ticks\"}}<=N)."
        );
        let _ = writeln!(o, "rewards \"ticks\"\n  [advance] true : dt;\nendrewards");
        o
    }

    fn rt_max(&self, r: usize) -> u32 {
        let robot = &self.spec.robots[r];
        let m = robot.move_ticks.iter().copied().max().unwrap_or(0);
        let w = robot.work_ticks.iter().copied().max().unwrap_or(0);
        m.max(w).max(robot.repair_ticks).max(1)
    }

    fn move_origin(&self, r: usize, a: LocalLoc, b: LocalLoc) -> String {
        let to_loc = |l: LocalLoc| match self.spec.robots[r].task_at(l) {
            None => Loc::Home,
            Some(t) => Loc::Task(t),
        };
        if let Some(m) = self.cell.declared_move(r, to_loc(a), to_loc(b)) {
            return format!("declared move (line {})", self.line(m.span));
        }
        if self.cell.robots[r].uses_geometry {
            "tool path / speed".to_string()
        } else {
            "move_time".to_string()
        }
    }

    /// "Robot `r` may not start towards `to` from where it is": for each start, the
    /// other robots' current motions that conflict with the move.
    fn blocked(&self, r: usize, to: LocalLoc) -> String {
        let n = self.rname(r);
        let l = self.spec.robots[r].locations();
        let mut parts: Vec<String> = Vec::new();
        for from in (0..l as LocalLoc).filter(|&f| f != to) {
            let m = self.mid(Motion { robot: r, from, to });
            let alts: Vec<String> = self.oriented[r]
                .iter()
                .filter_map(|blk| {
                    let ids: Vec<usize> = blk.row(m).collect();
                    (!ids.is_empty()).then(|| self.current_in(blk.b(), &ids))
                })
                .collect();
            if !alts.is_empty() {
                parts.push(format!("(loc_{n}={from} & ({}))", alts.join(" | ")));
            }
        }
        if parts.is_empty() {
            return "false".into();
        }
        or_list_lines(&parts)
    }

    fn robot_module(&self, o: &mut String, r: usize) {
        let s = self.spec;
        let robot = &s.robots[r];
        let rl = &self.cell.robots[r];
        let n = self.rname(r);
        let last = robot.locations() - 1;
        let locs: Vec<String> = (0..robot.locations() as LocalLoc)
            .map(|l| format!("{l} = {}", self.loc_name(r, l)))
            .collect();
        let kind = rl
            .kind
            .as_ref()
            .map(|k| format!(" : {k}"))
            .unwrap_or_default();
        let _ = writeln!(
            o,
            "\n// Robot {n}{kind} (line {}). Locations: {}.",
            self.line(rl.span),
            locs.join(", ")
        );
        let _ = writeln!(o, "module robot_{n}");
        let _ = writeln!(o, "  loc_{n} : [0..{last}] init 0;");
        let _ = writeln!(o, "  tgt_{n} : [-1..{last}] init -1;");
        let _ = writeln!(o, "  ph_{n} : [0..5] init IDLE;");
        let _ = writeln!(o, "  rt_{n} : [0..{}] init 0;\n", self.rt_max(r));
        let guard = |blocked: String| {
            if self.opts.shield {
                format!(" & !{blocked}")
            } else {
                String::new()
            }
        };
        for (i, &t) in robot.reach.iter().enumerate() {
            let k = i + 1;
            let tn = &s.tasks[t].name;
            let _ = writeln!(
                o,
                "  // assign {n} to task {tn} (line {})",
                self.line(self.cell.tasks[t].span)
            );
            let _ = writeln!(
                o,
                "  [{n}_{tn}] ph_{n}=IDLE & ready_{tn}{} -> (tgt_{n}'={k}) & (ph_{n}'=MOVING) & (rt_{n}'=mv_{n}_{tn});",
                guard(format!("blocked_{n}_{tn}"))
            );
        }
        let _ = writeln!(o, "  // send {n} home (to finish, or to clear the way)");
        let _ = writeln!(
            o,
            "  [{n}_home] ph_{n}=IDLE & loc_{n}!=0{} -> (tgt_{n}'=0) & (ph_{n}'=MOVING) & (rt_{n}'=mv_{n}_home);",
            guard(format!("blocked_{n}_home"))
        );
        let _ = writeln!(
            o,
            "  // recover: an interrupted {n} returns home to be repaired"
        );
        let _ = writeln!(
            o,
            "  [{n}_recover] ph_{n}=BROKEN{} -> (tgt_{n}'=0) & (ph_{n}'=RETURNING) & (rt_{n}'=mv_{n}_home);",
            guard(format!("blocked_{n}_home"))
        );
        let _ = writeln!(
            o,
            "\n  // advance: time passes until the first busy robot finishes its phase"
        );
        let _ = writeln!(o, "  [advance] any_busy & !busy_{n} -> true;");
        let _ = writeln!(
            o,
            "  [advance] busy_{n} & rt_{n}>dt -> (rt_{n}'=rt_{n}-dt);"
        );
        for (i, &t) in robot.reach.iter().enumerate() {
            let k = i + 1;
            let tn = &s.tasks[t].name;
            let _ = writeln!(
                o,
                "  [advance] ph_{n}=MOVING & tgt_{n}={k} & rt_{n}=dt -> INT_{n} : (loc_{n}'={k}) & (ph_{n}'=BROKEN) & (tgt_{n}'=-1) & (rt_{n}'=0)\n      + 1-INT_{n} : (loc_{n}'={k}) & (ph_{n}'=WORKING) & (rt_{n}'=WORK_{n}_{tn});"
            );
        }
        let _ = writeln!(
            o,
            "  [advance] ph_{n}=MOVING & tgt_{n}=0 & rt_{n}=dt -> (loc_{n}'=0) & (ph_{n}'=IDLE) & (tgt_{n}'=-1) & (rt_{n}'=0);"
        );
        let _ = writeln!(
            o,
            "  [advance] ph_{n}=WORKING & rt_{n}=dt -> (ph_{n}'=IDLE) & (tgt_{n}'=-1) & (rt_{n}'=0);"
        );
        let _ = writeln!(
            o,
            "  [advance] ph_{n}=RETURNING & rt_{n}=dt -> (loc_{n}'=0) & (ph_{n}'=(REPAIR_{n}>0 ? REPAIRING : IDLE)) & (tgt_{n}'=(REPAIR_{n}>0 ? 0 : -1)) & (rt_{n}'=REPAIR_{n});"
        );
        let _ = writeln!(
            o,
            "  [advance] ph_{n}=REPAIRING & rt_{n}=dt -> (ph_{n}'=IDLE) & (tgt_{n}'=-1) & (rt_{n}'=0);"
        );
        match self.opts.cycles {
            Cycles::Repeat => {
                let _ = writeln!(
                    o,
                    "\n  // reset: the next cycle starts (every robot is idle at home already)"
                );
                let _ = writeln!(o, "  [reset] cycle_completed -> true;");
            }
            Cycles::One if r == 0 => {
                let _ = writeln!(
                    o,
                    "\n  // the cycle is over: a completed cycle stays completed (one cycle, as every"
                );
                let _ = writeln!(o, "  // property reads it)");
                let _ = writeln!(o, "  [cycle_end] cycle_completed -> true;");
            }
            Cycles::One => {}
        }
        let _ = writeln!(o, "endmodule");
    }

    fn props(&self) -> String {
        let mdp = self.opts.model == ModelType::Mdp;
        let mut o = String::new();
        let _ = writeln!(
            o,
            "// Properties of cell `{}` ({}), generated by cellc {} from {}.",
            self.spec.name,
            self.opts.model.keyword(),
            env!("CARGO_PKG_VERSION"),
            self.opts.source_name
        );
        match self.opts.cycles {
            Cycles::One => {
                let _ = writeln!(
                    o,
                    "// Every property speaks of one cycle; the model ends there (cycle_completed is absorbing)."
                );
            }
            Cycles::Repeat => {
                let _ = writeln!(
                    o,
                    "// Every property speaks of the first cycle: on this cyclic model each path formula is"
                );
                let _ = writeln!(
                    o,
                    "// translated to stop at the first \"cycle_completed\" (or \"stuck\") state."
                );
            }
        }
        if mdp {
            let _ = writeln!(
                o,
                "// On an mdp, P>=p holds when it holds for every scheduler; =? queries are given as min and max."
            );
        }
        for p in &self.cell.properties {
            let _ = writeln!(
                o,
                "\n// {} = {} (line {})",
                p.name,
                p.text.split_whitespace().collect::<Vec<_>>().join(" "),
                self.line(p.span)
            );
            if self.opts.cycles == Cycles::Repeat && !reward_expressible(&p.query) {
                let _ = writeln!(
                    o,
                    "// The expected time until a state other than cycle_completed, within the first cycle, has no"
                );
                let _ = writeln!(
                    o,
                    "// form on the cyclic model (W0703): see the default model (without --cycles repeat)."
                );
                continue;
            }
            for (suffix, q) in self.query(&p.query, mdp) {
                let line = format!("\"{}{suffix}\": {q};", p.name);
                if q.contains("{\"ticks\"}") {
                    let _ = writeln!(
                        o,
                        "// PRISM has no time bound for steps of varying length (W0702); Storm's reward-bounded form:"
                    );
                    let _ = writeln!(o, "// {line}");
                } else {
                    let _ = writeln!(o, "{line}");
                }
            }
        }
        let _ = writeln!(
            o,
            "\n// Standard checks: the shield is safe, no scheduler can prevent completion, the best"
        );
        let _ = writeln!(
            o,
            "// expected cycle time, and the cycle completes (the seed paper's property)."
        );
        let std = |p: Path| Query::Prob(p);
        let collision = Path::Eventually(None, StateExpr::Collision);
        let completes = Path::Eventually(None, StateExpr::CycleCompleted);
        let every = Query::ProbBound(
            Cmp::Ge,
            1.0,
            Path::GloballyEventually(StateExpr::CycleCompleted),
        );
        let time = Query::Reward(StateExpr::CycleCompleted);
        let pick = |q: &Query, which: &str| -> String {
            let all = self.query(q, mdp);
            let one = all.iter().find(|(s, _)| *s == which).unwrap_or(&all[0]);
            one.1.clone()
        };
        let _ = writeln!(o, "\"std_collision\": {};", pick(&std(collision), "_max"));
        let _ = writeln!(o, "\"std_completion\": {};", pick(&std(completes), "_min"));
        let _ = writeln!(o, "\"std_cycle_time\": {};", pick(&time, "_min"));
        let _ = writeln!(o, "\"std_every_cycle\": {};", pick(&every, ""));
        o
    }

    /// The PRISM form(s) of a query: a name suffix and the text.
    fn query(&self, q: &Query, mdp: bool) -> Vec<(&'static str, String)> {
        match q {
            Query::ProbBound(cmp, p, path) => vec![(
                "",
                format!("P{}{} [ {} ]", cmp_text(*cmp), p, self.path(path)),
            )],
            Query::Prob(path) if mdp => vec![
                ("_min", format!("Pmin=? [ {} ]", self.path(path))),
                ("_max", format!("Pmax=? [ {} ]", self.path(path))),
            ],
            Query::Prob(path) => vec![("", format!("P=? [ {} ]", self.path(path)))],
            Query::Reward(s) if mdp => vec![
                (
                    "_min",
                    format!("R{{\"time\"}}min=? [ F {} ]", self.state(s)),
                ),
                (
                    "_max",
                    format!("R{{\"time\"}}max=? [ F {} ]", self.state(s)),
                ),
            ],
            Query::Reward(s) => vec![("", format!("R{{\"time\"}}=? [ F {} ]", self.state(s)))],
        }
    }

    /// A path formula as PRISM and Storm read it over one cycle. On the absorbing model
    /// (the default) it is the formula as written: the path of the cycle ends in a
    /// `cycle_completed` (or stuck) state that repeats for ever, which is exactly how
    /// cellc reads it. On the cyclic model (`--cycles repeat`) the `reset` would let the
    /// path go on into later cycles, so each operator is stopped at the end of the first:
    /// `F b` is `!cc U b`, `a U b` is `(a & !cc) U b`, `G a` is `a U (end & a)`, and `G F a`
    /// and `F G a` (which on one cycle say that `a` holds where the cycle ends) are
    /// `!cc U (end & a)`, with `cc` = `"cycle_completed"` and `end` = `cc | "stuck"`. `X a`
    /// is unchanged (the first cycle has at least one step).
    fn path(&self, p: &Path) -> String {
        const CC: &str = "\"cycle_completed\"";
        const END: &str = "(\"cycle_completed\" | \"stuck\")";
        if self.opts.cycles == Cycles::Repeat {
            return match p {
                Path::Eventually(None, s) => format!("!{CC} U {}", self.state_atomic(s)),
                Path::Eventually(Some(b), s) => {
                    format!("!{CC} U{{\"ticks\"}}<={} {}", b.ticks, self.state_atomic(s))
                }
                Path::Globally(s) => {
                    let a = self.state_atomic(s);
                    format!("{a} U ({END} & {a})")
                }
                Path::GloballyEventually(s) | Path::EventuallyGlobally(s) => {
                    format!("!{CC} U ({END} & {})", self.state_atomic(s))
                }
                Path::Until(a, b) => format!(
                    "({} & !{CC}) U {}",
                    self.state_atomic(a),
                    self.state_atomic(b)
                ),
                Path::Next(s) => format!("X {}", self.state_atomic(s)),
            };
        }
        match p {
            Path::Eventually(None, s) => format!("F {}", self.state_atomic(s)),
            Path::Eventually(Some(b), s) => {
                format!("F{{\"ticks\"}}<={} {}", b.ticks, self.state_atomic(s))
            }
            Path::Globally(s) => format!("G {}", self.state_atomic(s)),
            Path::GloballyEventually(s) => format!("G F {}", self.state_atomic(s)),
            Path::EventuallyGlobally(s) => format!("F G {}", self.state_atomic(s)),
            Path::Until(a, b) => format!("{} U {}", self.state_atomic(a), self.state_atomic(b)),
            Path::Next(s) => format!("X {}", self.state_atomic(s)),
        }
    }

    fn state(&self, s: &StateExpr) -> String {
        let robot = |r: usize| self.cell.robots[r].name.as_str();
        match s {
            StateExpr::True => "true".into(),
            StateExpr::False => "false".into(),
            StateExpr::CycleCompleted => "\"cycle_completed\"".into(),
            StateExpr::Collision => "\"collision\"".into(),
            StateExpr::Done(t) => format!("\"done_{}\"", self.cell.tasks[*t].name),
            StateExpr::Interrupted(r) => format!("\"interrupted_{}\"", robot(*r)),
            StateExpr::Idle(r) => format!("\"idle_{}\"", robot(*r)),
            StateExpr::Busy(r) => format!("\"busy_{}\"", robot(*r)),
            StateExpr::At(r, l) => format!("\"at_{}_{}\"", robot(*r), self.cell.loc_name(*l)),
            StateExpr::Not(x) => format!("!{}", self.state_atomic(x)),
            StateExpr::And(a, b) => format!("{} & {}", self.state_atomic(a), self.state_atomic(b)),
            StateExpr::Or(a, b) => format!("{} | {}", self.state_atomic(a), self.state_atomic(b)),
        }
    }

    /// A state formula, parenthesised unless it is an atom.
    fn state_atomic(&self, s: &StateExpr) -> String {
        match s {
            StateExpr::And(..) | StateExpr::Or(..) => format!("({})", self.state(s)),
            _ => self.state(s),
        }
    }
}

/// The id of a motion of its robot, as the formula `mid_R` numbers them.
fn motion_id(spec: &CellSpec, m: Motion) -> usize {
    m.from as usize * spec.robots[m.robot].locations() + m.to as usize
}

fn cmp_text(c: Cmp) -> &'static str {
    c.text()
}

fn or_list(xs: &[String]) -> String {
    if xs.is_empty() {
        "false".into()
    } else {
        xs.join(" | ")
    }
}

fn and_list(xs: &[String]) -> String {
    if xs.is_empty() {
        "true".into()
    } else {
        xs.join(" & ")
    }
}

/// A long disjunction, one disjunct a line.
fn or_list_lines(xs: &[String]) -> String {
    match xs.len() {
        0 => "false".into(),
        1 => xs[0].clone(),
        _ => format!("\n    {}", xs.join("\n  | ")),
    }
}
