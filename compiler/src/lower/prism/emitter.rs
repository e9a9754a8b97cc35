//! The PRISM printer's state and what every section of its output uses: names of
//! robots and locations, source lines for comments, and motion ids.

use std::fmt::Write;

use cell_runtime::model::spec::{CellSpec, LocalLoc, Motion, PairBlock};

use super::options::PrismOptions;
use crate::model::Cell;
use crate::source::{Sources, Span};

pub(super) struct Emitter<'a> {
    pub(super) spec: &'a CellSpec,
    pub(super) cell: &'a Cell,
    pub(super) sources: &'a Sources,
    pub(super) opts: &'a PrismOptions,
    /// Per robot `r`, one bit matrix per other robot `o` with any conflict (ascending
    /// `o`): rows are the motions of `r`, columns those of `o` (`a()` is `r`).
    pub(super) oriented: Vec<Vec<&'a PairBlock>>,
}

impl Emitter<'_> {
    pub(super) fn line(&self, span: Span) -> usize {
        self.sources.line_col(span.file, span.start).0
    }

    pub(super) fn rname(&self, r: usize) -> &str {
        &self.spec.robots[r].name
    }

    pub(super) fn loc_name(&self, r: usize, l: LocalLoc) -> &str {
        match self.spec.robots[r].task_at(l) {
            None => "home",
            Some(t) => &self.spec.tasks[t].name,
        }
    }

    pub(super) fn mid(&self, m: Motion) -> usize {
        motion_id(self.spec, m)
    }

    /// "The current motion of robot `robot` is one of `ids`", as a disjunction.
    /// Runs of three or more consecutive ids become one range test.
    /// (Written into one buffer: the conflict formulas are most of a large model.)
    pub(super) fn current_in(&self, robot: usize, ids: &[usize]) -> String {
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

    pub(super) fn rt_max(&self, r: usize) -> u32 {
        let robot = &self.spec.robots[r];
        let m = robot.move_ticks.iter().copied().max().unwrap_or(0);
        let w = robot.work_ticks.iter().copied().max().unwrap_or(0);
        m.max(w).max(robot.repair_ticks).max(1)
    }
}

/// The id of a motion of its robot, as the formula `mid_R` numbers them.
fn motion_id(spec: &CellSpec, m: Motion) -> usize {
    m.from as usize * spec.robots[m.robot].locations() + m.to as usize
}
