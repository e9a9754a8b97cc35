//! The motions of URDF robots: a configuration per location by inverse kinematics
//! (E0508 when there is none, saying which joint limit or obstacle stops it), and per
//! pair of locations a synchronous point-to-point joint move (every joint starts and
//! stops together, timed by the slowest joint at `joint_speed` of its limit), sampled so
//! that no point of any link moves more than [`SAMPLE_STEP_M`] between two samples. A
//! move whose samples come within `clearance + δ/2` of an obstacle is planned around it
//! in joint space ([`super::rrt`]); E0509 when that fails.

use nalgebra::Vector3;

use super::cache::StoredPlan;
use super::layout::ToolPath;
pub use super::layout::{JointMotion, JointPlan};
use super::rrt;
use super::timings::{Timings, timed};
use crate::diagnostics::{Code, Diagnostic};
use crate::kinematics::world::World;
use crate::kinematics::{Placed, ik};
use crate::model::{Cell, Loc, Robot, UrdfRobot, Vec3};
use crate::text::fmt_num;

pub use crate::kinematics::SAMPLE_STEP_M;

/// The gap to obstacles a sampled configuration must keep (see
/// [`crate::kinematics::obstacle_gap`]).
pub fn obstacle_gap(cell: &Cell) -> f32 {
    crate::kinematics::obstacle_gap(cell.clearance_m)
}

fn tcp_point(p: &Placed, q: &[f64]) -> Vec3 {
    let t = p.tcp(q).translation.vector;
    [t.x, t.y, t.z]
}

/// The tool path (the tool point at every sample) of a motion.
pub fn tool_path(p: &Placed, m: &JointMotion) -> ToolPath {
    let points: Vec<Vec3> = m.samples.iter().map(|q| tcp_point(p, q)).collect();
    let length_m = points
        .windows(2)
        .map(|w| crate::model::dist(w[0], w[1]))
        .sum();
    ToolPath {
        points: if m.samples.len() == 1 {
            points[..1].to_vec()
        } else {
            points
        },
        length_m,
        detour: m.planned,
    }
}

/// Why a URDF robot cannot take a pose, as the label of E0508.
fn why_unreachable(
    p: &Placed,
    world: &World,
    cell: &Cell,
    t: &ik::Target,
    reference: &[f64],
) -> String {
    let gap = obstacle_gap(cell);
    if let Some(q) = ik::solve(p, t, reference, &mut |_| true) {
        if let Some(o) = world.hit(p, &q, gap) {
            return format!(
                "the arm would come within {} mm of obstacle `{}`",
                fmt_num((f64::from(gap) * 1000.0).round()),
                cell.obstacles[o].name
            );
        }
    }
    match ik::blocking_limit(p, t, reference) {
        Some((k, v)) => {
            let j = &p.model.joints[k];
            let (side, lim) = if v > j.upper {
                ("upper", j.upper)
            } else {
                ("lower", j.lower)
            };
            format!(
                "joint `{}` would have to turn to {} rad, beyond its {side} limit of {} rad",
                j.name,
                fmt_num((v * 1000.0).round() / 1000.0),
                fmt_num(lim)
            )
        }
        None => "the pose is beyond the arm's reach".to_string(),
    }
}

/// The configurations of a URDF robot at its locations, E0508 for those it cannot take.
fn configs(
    cell: &Cell,
    r: &Robot,
    p: &Placed,
    world: &World,
    diags: &mut Vec<Diagnostic>,
) -> Option<Vec<Vec<f64>>> {
    let gap = obstacle_gap(cell);
    let mut free = |q: &[f64]| world.hit(p, q, gap).is_none();
    let zero = p.model.zero_config();
    let home = r.home?;
    let down = ik::target(home, [0.0, 0.0, -1.0]);
    let mut out = Vec::new();
    let mut ok = true;
    let home_q = ik::solve(p, &down, &zero, &mut free);
    if home_q.is_none() {
        ok = false;
        diags.push(
            Diagnostic::new(
                Code::E0508,
                format!("robot `{}` cannot put its tool at its home", r.name),
            )
            .primary(
                r.home_span.unwrap_or(r.span),
                why_unreachable(p, world, cell, &down, &zero),
            )
            .note("at home the tool points straight down")
            .help("move the home, or the robot's `base`"),
        );
    }
    let reference = home_q.clone().unwrap_or(zero);
    out.push(reference.clone());
    for &t in &r.reach {
        let task = &cell.tasks[t];
        let pos = task.pos?;
        let target = ik::target(pos, task.normal);
        match ik::solve(p, &target, &reference, &mut free) {
            Some(q) => out.push(q),
            None => {
                ok = false;
                let n = Vector3::from(task.normal);
                diags.push(
                    Diagnostic::new(
                        Code::E0508,
                        format!("robot `{}` cannot put its tool at task `{}`", r.name, task.name),
                    )
                    .primary(task.pos_span.unwrap_or(task.span), why_unreachable(p, world, cell, &target, &reference))
                    .secondary(r.span, format!("`{}` is a URDF robot ({})", r.name, p.model.name))
                    .note(format!(
                        "the tool's z axis must point along ({}, {}, {})",
                        fmt_num((n.x * 1000.0).round() / 1000.0),
                        fmt_num((n.y * 1000.0).round() / 1000.0),
                        fmt_num((n.z * 1000.0).round() / 1000.0)
                    ))
                    .help("move the task or the robot, change the task's `normal`, or take the task out of the robot's `reach`"),
                );
            }
        }
    }
    ok.then_some(out)
}

/// The motion of a URDF robot along joint `waypoints` (a standing motion when
/// `standing`): sampled δ apart, timed at `joint_speed`. The geometry cache stores
/// only the waypoints and rebuilds every motion with this.
pub fn motion(
    p: &Placed,
    joint_speed: f64,
    waypoints: Vec<Vec<f64>>,
    planned: bool,
    standing: bool,
) -> JointMotion {
    let samples = if standing {
        vec![waypoints[0].clone()]
    } else {
        p.sample_path(&waypoints, SAMPLE_STEP_M)
    };
    let time_s = waypoints
        .windows(2)
        .map(|w| p.model.ptp_time(&w[0], &w[1], joint_speed))
        .sum();
    JointMotion {
        waypoints,
        samples,
        time_s,
        planned,
    }
}

/// A motion run backwards: (b, a) from (a, b).
fn reversed(m: &JointMotion) -> JointMotion {
    let mut rev = m.clone();
    rev.waypoints.reverse();
    rev.samples.reverse();
    rev
}

/// The joint plan of a URDF robot from what the cache stored (see
/// [`super::cache::StoredPlan`]): the same plan [`plan_robot`] made, bit for bit.
pub fn restore(u: &UrdfRobot, stored: &StoredPlan) -> JointPlan {
    let n = stored.configs.len();
    let mut motions: Vec<Option<JointMotion>> = vec![None; n * n];
    let mut k = 0;
    for i in 0..n {
        let a = &stored.configs[i];
        motions[i * n + i] = Some(motion(
            &u.placed,
            u.joint_speed,
            vec![a.clone(), a.clone()],
            false,
            true,
        ));
        for j in i + 1..n {
            let (w, planned) = &stored.moves[k];
            k += 1;
            let m = motion(&u.placed, u.joint_speed, w.clone(), *planned, false);
            motions[j * n + i] = Some(reversed(&m));
            motions[i * n + j] = Some(m);
        }
    }
    JointPlan {
        configs: stored.configs.clone(),
        motions: motions.into_iter().map(|m| m.expect("restored")).collect(),
    }
}

/// Plan every motion of a URDF robot; `None` after reporting E0508 or E0509. The time
/// of inverse kinematics and of the moves goes to `t`.
pub fn plan_robot(
    cell: &Cell,
    ri: usize,
    world: &World,
    diags: &mut Vec<Diagnostic>,
    t: &mut Timings,
) -> Option<JointPlan> {
    let r = &cell.robots[ri];
    let u = r.urdf.as_ref()?;
    let p = &u.placed;
    let configs = timed(&mut t.ik, || configs(cell, r, p, world, diags))?;
    let start = std::time::Instant::now();
    let plan = plan_moves(cell, ri, world, diags, configs, t);
    t.planning += start.elapsed();
    plan
}

fn plan_moves(
    cell: &Cell,
    ri: usize,
    world: &World,
    diags: &mut Vec<Diagnostic>,
    configs: Vec<Vec<f64>>,
    t: &mut Timings,
) -> Option<JointPlan> {
    let r = &cell.robots[ri];
    let u = r.urdf.as_ref()?;
    let p = &u.placed;
    let locs: Vec<Loc> = r.locations().collect();
    let n = configs.len();
    let gap = obstacle_gap(cell);
    let mut motions: Vec<Option<JointMotion>> = vec![None; n * n];
    let mut failed = false;
    for i in 0..n {
        for j in i..n {
            let (a, b) = (&configs[i], &configs[j]);
            let (waypoints, planned) = if i == j || world.segment_free(p, a, b, gap) {
                (vec![a.clone(), b.clone()], false)
            } else {
                t.planned_motions += 1;
                match rrt::plan(p, world, a, b, gap, (ri * 1000 + i * n + j) as u64) {
                    Some(w) => (w, true),
                    None => {
                        failed = true;
                        let what = |l: Loc| match l {
                            Loc::Home => "its home".to_string(),
                            Loc::Task(t) => format!("task `{}`", cell.tasks[t].name),
                        };
                        let span = match locs[j] {
                            Loc::Task(t) => cell.tasks[t].pos_span.unwrap_or(cell.tasks[t].span),
                            Loc::Home => r.home_span.unwrap_or(r.span),
                        };
                        diags.push(
                            Diagnostic::new(
                                Code::E0509,
                                format!(
                                    "robot `{}` finds no joint motion from {} to {}",
                                    r.name,
                                    what(locs[i]),
                                    what(locs[j])
                                ),
                            )
                            .primary(span, "the straight joint move to here is blocked and the planner found no way around")
                            .help("move the task, the home or the obstacle, or take the task out of the robot's `reach`"),
                        );
                        continue;
                    }
                }
            };
            let m = motion(p, u.joint_speed, waypoints, planned, i == j);
            motions[j * n + i] = Some(reversed(&m));
            motions[i * n + j] = Some(m);
        }
    }
    if failed {
        return None;
    }
    Some(JointPlan {
        configs,
        motions: motions.into_iter().map(|m| m.expect("planned")).collect(),
    })
}
