//! The runtime automaton's input, built from the checked model and its layout.

use cell_runtime::model::spec::{CellSpec, Conflicts, RobotSpec, TaskSpec};

use crate::geometry::Layout;
use crate::model::Cell;

/// The normalized cell: local location indices (0 = home, then the reach set in order,
/// as in [`Layout`]), move and work times in ticks, and the conflict relation as the
/// layout's bit matrices (derived or declared), copied word by word.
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
    let mut conflicts = Conflicts::new();
    for blk in &layout.blocks {
        let (la, lb) = (layout.robots[blk.a].len(), layout.robots[blk.b].len());
        let words: Vec<u64> = blk.union_words().collect();
        // The layout's blocks have the spec's shape (home, then the reach set in order)
        // by its invariants; a mismatch would be a bug of the geometry stage.
        conflicts
            .insert_words((blk.a, la), (blk.b, lb), &words)
            .expect("the layout's conflict blocks match its robots");
    }
    CellSpec {
        name: cell.name.clone(),
        tick_s: cell.tick_s,
        robots,
        tasks,
        conflicts,
    }
}
