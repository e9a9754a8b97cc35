//! The cycle bound (E0206), on the derived layout: whether the time of a cycle can be
//! counted exactly in ticks. Each single time is checked against the same limit where
//! the checker converts it (E0205); the move times geometry derives are checked here,
//! as part of the cycle. The pipeline runs it after [`super::derive`].

use super::layout::Layout;
use crate::check::units::MAX_TICKS;
use crate::diagnostics::{Code, Diagnostic};
use crate::model::{Cell, Loc};
use crate::text::fmt_num;

/// The time of a cycle done one task at a time: for each task, its slowest robot's
/// longest move there, its work, one repair and its longest move on. Every schedule
/// that never waits needlessly takes less, so when this fits in [`MAX_TICKS`], so does
/// every sum a scheduler or bound forms over one cycle.
pub fn serial_cycle_ticks(cell: &Cell, layout: &Layout) -> u64 {
    let mut total = 0u64;
    for (t, task) in cell.tasks.iter().enumerate() {
        let mut worst = 0u64;
        for (r, (robot, rl)) in cell.robots.iter().zip(&layout.robots).enumerate() {
            let (Some(work), Some(k)) = (task.duration_ticks[r], rl.index(Loc::Task(t))) else {
                continue;
            };
            let n = rl.len();
            let into = (0..n).map(|i| rl.move_ticks[i * n + k]).max().unwrap_or(0);
            let out = (0..n).map(|j| rl.move_ticks[k * n + j]).max().unwrap_or(0);
            let here =
                u64::from(into) + u64::from(work) + u64::from(robot.repair_ticks) + u64::from(out);
            worst = worst.max(here);
        }
        total = total.saturating_add(worst);
    }
    total
}

/// E0206 when a cycle could take more ticks than the runtime counts exactly.
pub fn cycle_bound(cell: &Cell, layout: &Layout) -> Option<Diagnostic> {
    let ticks = serial_cycle_ticks(cell, layout);
    (ticks > u64::from(MAX_TICKS)).then(|| {
        Diagnostic::new(
            Code::E0206,
            format!(
                "a cycle of cell `{}` could take {ticks} ticks of {} s, more than the {MAX_TICKS} the schedulers count",
                cell.name,
                fmt_num(cell.tick_s)
            ),
        )
        .primary(cell.span, "a cycle done one task at a time")
        .note("each task with its slowest robot: the move there, the work, one repair and the move on")
        .help("use a coarser `tick` or shorter times (`cellc show` lists the move times)")
    })
}
