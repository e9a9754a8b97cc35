//! The runtime automaton's input, built from the checked model and its layout.

use cell_runtime::spec::{CellSpec, LocalLoc, Motion, RobotSpec, TaskSpec};

use crate::geometry::{self, Layout};
use crate::model::{Cell, Loc};

/// The normalized cell: local location indices (0 = home, then the reach set in order,
/// as in [`Layout`]), move and work times in ticks, conflicts as motion pairs.
pub fn spec(cell: &Cell, layout: &Layout) -> CellSpec {
    let robots = cell
        .robots
        .iter()
        .enumerate()
        .map(|(r, robot)| RobotSpec {
            name: robot.name.clone(),
            reach: robot.reach.clone(),
            move_ticks: layout.robots[r].move_ticks.clone(),
            // The checker guarantees a duration for every robot that reaches a task.
            work_ticks: robot
                .reach
                .iter()
                .map(|&t| cell.tasks[t].duration_ticks[r].unwrap_or(0))
                .collect(),
            interrupt: robot.interrupt,
            repair_ticks: robot.repair_ticks,
        })
        .collect();
    let tasks = cell
        .tasks
        .iter()
        .map(|t| TaskSpec {
            name: t.name.clone(),
            after: t.after.clone(),
        })
        .collect();
    let local = |m: geometry::Motion| -> Motion {
        let rl = &layout.robots[m.robot];
        let ix = |l: Loc| rl.index(l).unwrap_or(0) as LocalLoc;
        Motion {
            robot: m.robot,
            from: ix(m.from),
            to: ix(m.to),
        }
    };
    let conflicts = layout
        .conflicts()
        .map(|p| (local(p.a), local(p.b)))
        .collect();
    CellSpec {
        name: cell.name.clone(),
        tick_s: cell.tick_s,
        robots,
        tasks,
        conflicts,
    }
}
