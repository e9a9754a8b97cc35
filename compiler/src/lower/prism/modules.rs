//! The PRISM model's modules: one per robot (`loc`, `tgt`, `ph`, `rt` and its
//! `assign`, `home`, `recover` and `advance` commands) and one per task (`done`).

use std::fmt::Write;

use cell_runtime::model::spec::LocalLoc;

use super::emitter::Emitter;
use super::options::Cycles;

impl Emitter<'_> {
    pub(super) fn robot_module(&self, o: &mut String, r: usize) {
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

    /// One module per task: `done`, set by the `advance` in which its robot finishes.
    pub(super) fn task_modules(&self, o: &mut String) {
        let s = self.spec;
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
    }
}
