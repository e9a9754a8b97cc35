//! Reach sets and `reach_radius`.
//!
//! A robot with no `reach` set reaches the tasks within `reach_radius` of its `base`;
//! the checker derives that set (it needs reach sets for E0301 before geometry runs,
//! using [`within_radius`] so that both stages agree on the boundary). Here we warn
//! (W0505) where an explicit `reach` set names a task beyond the robot's radius.

use crate::diagnostics::{Code, Diagnostic};
use crate::model::{Cell, ReachSource, Vec3, dist};
use crate::text::fmt_len;

/// Slack on the radius comparison, so that a task written exactly at the radius is
/// within it despite floating point.
pub const RADIUS_EPS: f64 = 1e-12;

/// Whether `pos` is within `radius` of `base` (the boundary counts as within).
pub fn within_radius(base: Vec3, pos: Vec3, radius: f64) -> bool {
    dist(base, pos) <= radius + RADIUS_EPS
}

/// W0505: tasks in an explicit reach set that lie beyond the robot's `reach_radius`.
pub fn check_radius(cell: &Cell, diags: &mut Vec<Diagnostic>) {
    for r in &cell.robots {
        let (ReachSource::Explicit(set_span), Some(radius), Some(base)) =
            (r.reach_source, r.reach_radius_m, r.base)
        else {
            continue;
        };
        let far: Vec<(usize, f64)> = r
            .reach
            .iter()
            .filter_map(|&t| {
                let p = cell.tasks[t].pos?;
                (!within_radius(base, p, radius)).then(|| (t, dist(base, p)))
            })
            .collect();
        let Some(&(t0, d0)) = far.first() else {
            continue;
        };
        let names: Vec<String> = far
            .iter()
            .map(|&(t, d)| format!("`{}` ({} m)", cell.tasks[t].name, fmt_len(d)))
            .collect();
        let task = &cell.tasks[t0];
        let mut d = Diagnostic::new(
            Code::W0505,
            format!(
                "robot `{}`'s reach set names {} beyond its reach_radius of {} m",
                r.name,
                if far.len() == 1 {
                    "a task".to_string()
                } else {
                    format!("{} tasks", far.len())
                },
                fmt_len(radius)
            ),
        )
        .primary(set_span, "this reach set");
        if let Some(ps) = task.pos_span {
            d = d.secondary(
                ps,
                format!(
                    "`{}` is {} m from `{}`'s base",
                    task.name,
                    fmt_len(d0),
                    r.name
                ),
            );
        }
        diags.push(
            d.note(format!("beyond the radius: {}", names.join(", ")))
                .help(
                    "check the task positions and the robot's `base`, or raise its `reach_radius`",
                ),
        );
    }
}
