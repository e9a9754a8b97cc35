//! `cellc show`: the checked, derived model as a readable report or as JSON.

use std::fmt::Write;

use serde::Serialize;

use super::layout::{Layout, Motion, MoveSource, RobotLayout};
use crate::model::{Cell, ReachSource, Robot, dist};
use crate::text::{count, fmt_len, fmt_num};

#[derive(Serialize)]
pub struct ShowJson {
    pub tick_s: f64,
    pub robots: Vec<RobotJson>,
    pub tasks: Vec<TaskJson>,
    pub moves: Vec<MoveJson>,
    /// Per robot pair: how many motion pairs conflict (always given; small).
    pub conflict_counts: Vec<ConflictCountJson>,
    /// Every conflicting pair, with `cellc show --json --conflicts pairs` (the default;
    /// millions of pairs on big cells).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub conflicts: Option<Vec<ConflictJson>>,
    /// The same relation grouped by motion, with `--conflicts grouped`: a tenth of the
    /// size of the pairs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub conflict_groups: Option<Vec<ConflictGroupJson>>,
    /// URDF robots only: robot → location (`home` and its tasks) → joint values
    /// (radians, metres for a prismatic joint), in the order of the robot's `joints`.
    #[serde(skip_serializing_if = "serde_json::Map::is_empty")]
    pub joints: serde_json::Map<String, serde_json::Value>,
}

/// A URDF robot's model as the cell places it (metres, radians, URDF conventions).
#[derive(Serialize)]
pub struct UrdfJson {
    /// The file as the cell names it (relative to the `.cell` file's folder).
    pub file: String,
    /// The root link's frame in the cell: x, y, z, roll, pitch, yaw.
    pub base: [f64; 6],
    /// The tool frame in the flange frame: x, y, z, roll, pitch, yaw.
    pub tool: [f64; 6],
    /// The moving joints from the root to the flange.
    pub joints: Vec<String>,
    pub flange: String,
}

/// One motion of robot `a.robot` and every motion of robot `b` it conflicts with.
#[derive(Serialize)]
pub struct ConflictGroupJson {
    pub a: MotionJson,
    pub b: String,
    /// The motions of `b`, as `from->to` (`t3->t3` stands at `t3`), in table order.
    pub with: Vec<String>,
    /// Those of `with` that are declared (the others are derived only).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub declared: Vec<String>,
}

/// How `cellc show --json` gives the conflict relation besides the counts per robot
/// pair.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConflictForm {
    /// Every pair, each with its source.
    Pairs,
    /// Grouped by the first robot's motion.
    Grouped,
    /// Only the counts.
    Counts,
}

#[derive(Serialize)]
pub struct ConflictCountJson {
    pub a: String,
    pub b: String,
    pub pairs: u64,
    pub derived: u64,
    pub declared: u64,
}

#[derive(Serialize)]
pub struct RobotJson {
    pub name: String,
    pub reach: Vec<String>,
    pub interrupt: f64,
    pub repair_ticks: u32,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub urdf: Option<UrdfJson>,
}

#[derive(Serialize)]
pub struct TaskJson {
    pub name: String,
    pub after: Vec<String>,
    /// Robot name → ticks, in robot order.
    pub duration_ticks: serde_json::Map<String, serde_json::Value>,
    /// The tool point, metres (absent for a task without a position).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position: Option<[f64; 3]>,
    /// The tool's approach direction (unit).
    pub normal: [f64; 3],
}

#[derive(Serialize)]
pub struct MoveJson {
    pub robot: String,
    pub from: String,
    pub to: String,
    pub ticks: u32,
    /// A URDF robot's motion: its joint-space corners, start and end included.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub waypoints: Option<Vec<Vec<f64>>>,
}

#[derive(Serialize)]
pub struct MotionJson {
    pub robot: String,
    pub from: String,
    pub to: String,
}

#[derive(Serialize)]
pub struct ConflictJson {
    pub a: MotionJson,
    pub b: MotionJson,
    pub source: &'static str,
}

fn motion_json(cell: &Cell, m: Motion) -> MotionJson {
    MotionJson {
        robot: cell.robots[m.robot].name.clone(),
        from: cell.loc_name(m.from).to_string(),
        to: cell.loc_name(m.to).to_string(),
    }
}

/// The JSON form of `cellc show --json`, with the conflict relation in `form`.
pub fn to_json(cell: &Cell, layout: &Layout, form: ConflictForm) -> ShowJson {
    let robots = cell
        .robots
        .iter()
        .map(|r| RobotJson {
            name: r.name.clone(),
            reach: r
                .reach
                .iter()
                .map(|&t| cell.tasks[t].name.clone())
                .collect(),
            interrupt: r.interrupt,
            repair_ticks: r.repair_ticks,
            urdf: r.urdf.as_ref().map(urdf_json),
        })
        .collect();
    let tasks = cell
        .tasks
        .iter()
        .map(|t| TaskJson {
            name: t.name.clone(),
            after: t
                .after
                .iter()
                .map(|&u| cell.tasks[u].name.clone())
                .collect(),
            duration_ticks: t
                .duration_ticks
                .iter()
                .enumerate()
                .filter_map(|(r, d)| Some((cell.robots[r].name.clone(), (*d)?.into())))
                .collect(),
            position: t.pos,
            normal: t.normal,
        })
        .collect();
    let mut joints = serde_json::Map::new();
    for (r, rl) in cell.robots.iter().zip(&layout.robots) {
        if let Some(plan) = &rl.joints {
            let at: serde_json::Map<String, serde_json::Value> = rl
                .locations
                .iter()
                .zip(&plan.configs)
                .map(|(&l, q)| (cell.loc_name(l).to_string(), serde_json::json!(q)))
                .collect();
            joints.insert(r.name.clone(), at.into());
        }
    }
    let mut moves = Vec::new();
    for (ri, rl) in layout.robots.iter().enumerate() {
        let n = rl.len();
        for (i, &a) in rl.locations.iter().enumerate() {
            for (j, &b) in rl.locations.iter().enumerate() {
                if i != j {
                    moves.push(MoveJson {
                        robot: cell.robots[ri].name.clone(),
                        from: cell.loc_name(a).to_string(),
                        to: cell.loc_name(b).to_string(),
                        ticks: rl.move_ticks[i * n + j],
                        waypoints: rl
                            .joints
                            .as_ref()
                            .map(|p| p.motions[i * n + j].waypoints.clone()),
                    });
                }
            }
        }
    }
    let conflict_groups = (form == ConflictForm::Grouped).then(|| groups(cell, layout));
    let conflicts = (form == ConflictForm::Pairs).then(|| {
        layout
            .conflicts()
            .map(|p| ConflictJson {
                a: motion_json(cell, p.a),
                b: motion_json(cell, p.b),
                source: p.source().as_str(),
            })
            .collect()
    });
    let conflict_counts = layout
        .blocks
        .iter()
        .map(|blk| ConflictCountJson {
            a: cell.robots[blk.a].name.clone(),
            b: cell.robots[blk.b].name.clone(),
            pairs: blk.union_count(),
            derived: blk.derived.count(),
            declared: blk.declared.count(),
        })
        .collect();
    ShowJson {
        tick_s: cell.tick_s,
        robots,
        tasks,
        moves,
        conflict_counts,
        conflicts,
        conflict_groups,
        joints,
    }
}

fn urdf_json(u: &crate::model::UrdfRobot) -> UrdfJson {
    let six = |i: &crate::kinematics::Iso| {
        let t = i.translation.vector;
        let (r, p, y) = i.rotation.euler_angles();
        [t.x, t.y, t.z, r, p, y]
    };
    UrdfJson {
        file: u.file.clone(),
        base: six(&u.placed.base),
        tool: six(&u.placed.tool),
        joints: u
            .placed
            .model
            .joints
            .iter()
            .map(|j| j.name.clone())
            .collect(),
        flange: u.placed.model.flange.clone(),
    }
}

fn groups(cell: &Cell, layout: &Layout) -> Vec<ConflictGroupJson> {
    let mut out = Vec::new();
    for blk in &layout.blocks {
        let (la, lb) = (&layout.robots[blk.a], &layout.robots[blk.b]);
        let text = |m: Motion| format!("{}->{}", cell.loc_name(m.from), cell.loc_name(m.to));
        for ma in 0..blk.derived.rows() {
            let mut with = Vec::new();
            let mut declared = Vec::new();
            for mb in blk.derived.row_union(&blk.declared, ma) {
                let t = text(lb.motion(blk.b, mb));
                if blk.declared.get(ma, mb) {
                    declared.push(t.clone());
                }
                with.push(t);
            }
            if !with.is_empty() {
                out.push(ConflictGroupJson {
                    a: motion_json(cell, la.motion(blk.a, ma)),
                    b: cell.robots[blk.b].name.clone(),
                    with,
                    declared,
                });
            }
        }
    }
    out
}

fn ticks_s(cell: &Cell, t: u32) -> String {
    fmt_num(cell.seconds(u64::from(t)))
}

fn motion_text(cell: &Cell, m: Motion) -> String {
    if m.from == m.to {
        format!("at {}", cell.loc_name(m.from))
    } else {
        format!("{}->{}", cell.loc_name(m.from), cell.loc_name(m.to))
    }
}

/// The readable report of `cellc show`.
pub fn report(cell: &Cell, layout: &Layout) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "cell {}: {}, {}, {}; tick {} ms, clearance {} mm",
        cell.name,
        count(cell.robots.len() as u64, "robot"),
        count(cell.tasks.len() as u64, "task"),
        count(cell.obstacles.len() as u64, "obstacle"),
        fmt_num(cell.tick_s * 1000.0),
        fmt_num(cell.clearance_m * 1000.0)
    );
    for (r, rl) in cell.robots.iter().zip(&layout.robots) {
        robot_report(&mut s, cell, r, rl);
    }
    tasks_report(&mut s, cell);
    conflicts_report(&mut s, cell, layout);
    let _ = writeln!(
        s,
        "\n(`cellc show --json` lists every conflicting pair, `--json --conflicts grouped` the same grouped by motion, `--json --conflicts counts` only the counts; time per tick {} s)",
        ticks_s(cell, 1)
    );
    s
}

/// A robot: its kind, geometry, interruptions and reach, then its moves.
fn robot_report(s: &mut String, cell: &Cell, r: &Robot, rl: &RobotLayout) {
    let _ = writeln!(s);
    let kind = r
        .kind
        .as_deref()
        .map(|k| format!(" : {k}"))
        .unwrap_or_default();
    let _ = write!(s, "robot {}{kind}", r.name);
    if let (true, Some(u)) = (r.uses_geometry, &r.urdf) {
        // A URDF robot moves by its joints: no tool speed, arm radius or shoulder.
        let m = &u.placed.model;
        let _ = write!(
            s,
            " (geometry: URDF `{}`, {} joints to flange `{}`, joint speed {} %)",
            u.file,
            m.dof(),
            m.flange,
            fmt_num((u.joint_speed * 1000.0).round() / 10.0)
        );
    } else if r.uses_geometry {
        let _ = write!(
            s,
            " (geometry: speed {} m/s, arm_radius {} mm, shoulder {} m)",
            fmt_num(r.speed_mps.unwrap_or(0.0)),
            fmt_num(r.arm_radius_m * 1000.0),
            fmt_num(r.shoulder_m)
        );
    } else {
        let _ = write!(s, " (no geometry)");
    }
    let _ = writeln!(
        s,
        "\n  interrupt {}, repair {}",
        fmt_num(r.interrupt),
        count(u64::from(r.repair_ticks), "tick")
    );
    let how = match r.reach_source {
        ReachSource::Explicit(_) => "explicit".to_string(),
        ReachSource::Radius => format!(
            "within reach_radius {} m",
            fmt_num(r.reach_radius_m.unwrap_or(0.0))
        ),
        ReachSource::None => "none".to_string(),
        ReachSource::Kinematics => "by inverse kinematics".to_string(),
    };
    let names: Vec<&str> = r
        .reach
        .iter()
        .map(|&t| cell.tasks[t].name.as_str())
        .collect();
    let _ = writeln!(s, "  reach ({how}): {}", names.join(", "));
    moves_report(s, cell, rl);
}

/// A robot's move-time table and its detours around obstacles.
fn moves_report(s: &mut String, cell: &Cell, rl: &RobotLayout) {
    // The move-time table.
    let labels: Vec<&str> = rl.locations.iter().map(|&l| cell.loc_name(l)).collect();
    // Wide enough for the longest label and the longest entry (ticks and a mark),
    // with a space between columns.
    let widest_ticks = rl
        .move_ticks
        .iter()
        .max()
        .map_or(1, |t| t.to_string().len())
        + 1;
    let w = labels
        .iter()
        .map(|l| l.len())
        .max()
        .unwrap_or(4)
        .max(4)
        .max(widest_ticks)
        + 1;
    let _ = writeln!(
        s,
        "  move ticks (row: from, column: to; d = declared move, * = detour, m = move_time):"
    );
    let _ = write!(s, "    {:w$}", "");
    for l in &labels {
        let _ = write!(s, "{l:>w$}");
    }
    let _ = writeln!(s);
    let n = rl.len();
    for (i, li) in labels.iter().enumerate() {
        let _ = write!(s, "    {li:w$}");
        for j in 0..n {
            let m = i * n + j;
            let cellv = if i == j {
                "-".to_string()
            } else {
                let mark = match rl.move_source[m] {
                    MoveSource::Declared => "d",
                    MoveSource::MoveTime => "m",
                    MoveSource::Geometry if rl.paths[m].detour => "*",
                    MoveSource::Geometry => "",
                };
                format!("{}{mark}", rl.move_ticks[m])
            };
            let _ = write!(s, "{cellv:>w$}");
        }
        let _ = writeln!(s);
    }
    let detours: Vec<String> = (0..n)
        .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
        .filter(|&(i, j)| rl.paths.get(i * n + j).is_some_and(|p| p.detour))
        .map(|(i, j)| {
            let p = &rl.paths[i * n + j];
            let a = p.points[0];
            let b = p.points[p.points.len() - 1];
            format!(
                "{} <-> {} {} m (straight {} m)",
                labels[i],
                labels[j],
                fmt_len(p.length_m),
                fmt_len(dist(a, b))
            )
        })
        .collect();
    if !detours.is_empty() {
        let _ = writeln!(s, "  detours around obstacles:");
        for d in detours {
            let _ = writeln!(s, "    {d}");
        }
    }
}

/// The tasks: durations per robot and dependencies.
fn tasks_report(s: &mut String, cell: &Cell) {
    let _ = writeln!(s, "\ntasks (duration in ticks per robot):");
    let tw = cell.tasks.iter().map(|t| t.name.len()).max().unwrap_or(1);
    for t in &cell.tasks {
        let durs: Vec<String> = t
            .duration_ticks
            .iter()
            .enumerate()
            .filter_map(|(r, d)| Some(format!("{} {}", cell.robots[r].name, (*d)?)))
            .collect();
        let _ = write!(s, "  {:tw$}  {}", t.name, durs.join(", "));
        if !t.after.is_empty() {
            let deps: Vec<&str> = t
                .after
                .iter()
                .map(|&u| cell.tasks[u].name.as_str())
                .collect();
            let _ = write!(s, "; after {}", deps.join(", "));
        }
        let _ = writeln!(s);
    }
}

/// The conflicts: counts per robot pair, the standing pairs spelled out, declared ones.
fn conflicts_report(s: &mut String, cell: &Cell, layout: &Layout) {
    let st = &layout.stats;
    let _ = writeln!(
        s,
        "\nconflicts: {} motion pairs ({} derived, {} declared)",
        st.conflicts, st.derived, st.declared
    );
    let _ = writeln!(
        s,
        "  search: {} motion pairs of robots with geometry, {} past the broad phase ({} exact volume tests)",
        st.motion_pairs, st.broad_phase_pairs, st.exact_queries
    );
    for blk in &layout.blocks {
        let (ra, rb) = (&cell.robots[blk.a], &cell.robots[blk.b]);
        let _ = writeln!(
            s,
            "  {} x {}: {} pairs ({} derived, {} declared)",
            ra.name,
            rb.name,
            blk.union_count(),
            blk.derived.count(),
            blk.declared.count()
        );
        // Only the pairs of two standing motions are spelled out: read them directly
        // (motion (k, k) has table index k * n + k) instead of walking every pair.
        let (la, lb) = (&layout.robots[blk.a], &layout.robots[blk.b]);
        let standing: Vec<(usize, usize)> = (0..la.len())
            .flat_map(|i| (0..lb.len()).map(move |j| (i, j)))
            .collect();
        let at = |rl: &RobotLayout, k: usize| k * rl.len() + k;
        let words: Vec<String> = standing
            .iter()
            .filter(|&&(i, j)| blk.derived.get(at(la, i), at(lb, j)))
            .map(|&(i, j)| {
                format!(
                    "{}/{}",
                    cell.loc_name(la.locations[i]),
                    cell.loc_name(lb.locations[j])
                )
            })
            .collect();
        if !words.is_empty() {
            let _ = writeln!(
                s,
                "    both standing ({} at / {} at): {}",
                ra.name,
                rb.name,
                words.join(", ")
            );
        }
        for &(i, j) in &standing {
            let (ma, mb) = (at(la, i), at(lb, j));
            if blk.declared.get(ma, mb) {
                let _ = writeln!(
                    s,
                    "    declared: {} {} <-> {} {}{} and every motion ending there",
                    ra.name,
                    motion_text(cell, la.motion(blk.a, ma)),
                    rb.name,
                    motion_text(cell, lb.motion(blk.b, mb)),
                    if blk.derived.get(ma, mb) {
                        " (also derived)"
                    } else {
                        ""
                    }
                );
            }
        }
    }
}
