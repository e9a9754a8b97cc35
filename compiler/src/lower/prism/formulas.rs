//! The PRISM model's formulas: busy robots, their current motions and the time of an
//! `advance`; tasks ready to be assigned; the shield; the end of a cycle and deadlocks.

use std::fmt::Write;

use cell_runtime::model::spec::{LocalLoc, Motion};

use super::emitter::Emitter;

impl Emitter<'_> {
    /// Busy and moving robots, each robot's current motion as one number, and `dt`, the time an `advance` lets pass.
    pub(super) fn motion_formulas(&self, o: &mut String) {
        let s = self.spec;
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
    }

    /// Per task: taken (some robot has it as target) and ready to be assigned.
    pub(super) fn task_formulas(&self, o: &mut String) {
        let s = self.spec;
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
    }

    /// The shield (`blocked_R_x`) and the move times from where a robot stands.
    pub(super) fn shield_formulas(&self, o: &mut String) {
        let s = self.spec;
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
    }

    /// Tasks finishing in this step, `cycle_completed`, and `stuck` (no action and the cycle not complete).
    pub(super) fn end_formulas(&self, o: &mut String) {
        let s = self.spec;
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
