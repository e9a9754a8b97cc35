//! The geometry stage: from a checked [`Cell`] to the derived [`Layout`] that the
//! back ends consume — tool paths, move times and the conflict relation — and the
//! geometric checks that can reject a cell (E0501, E0502, E0503) or warn about it
//! (W0504, W0505).
//!
//! Invariants of a [`Layout`] returned by [`derive`] (no error was found):
//! - `layout.robots[r]` describes robot `r`; its `locations` are home (index 0) then
//!   the robot's reach set in order (`Robot::locations`), and every per-motion table is
//!   indexed `from * n + to` with `n = locations.len()`;
//! - `move_ticks[from * n + to]` is 0 exactly on the diagonal, at least 1 elsewhere,
//!   taken from the declared `move`, else the tool path length / `speed` rounded up to
//!   whole ticks, else `move_time` ([`MoveSource`] says which);
//! - for a robot with geometry, `paths` holds the tool path of every motion (a single
//!   point for a standing motion), the path of (b, a) is the path of (a, b) reversed,
//!   and every path stays out of the open interior of every obstacle inflated by the
//!   robot's `arm_radius + clearance`; for a robot without geometry `paths` is empty;
//! - the conflict relation is symmetric, relates only motions of different robots, and
//!   is stored once per unordered robot pair (lower index first) as bit matrices over
//!   their motions; a robot without geometry has only declared conflicts;
//! - a derived conflict holds whenever some pose of one arm along its motion and some
//!   pose of the other along its motion are closer than `clearance` (see [`sweep`]);
//! - no robot standing at home conflicts with any motion of another robot (E0503).
//!
//! Everything is deterministic: no hash-map order reaches the output.

pub mod cycle;
pub mod joints;
pub mod links;
pub mod plan;
pub mod plot;
pub mod reach;
pub mod show;
pub mod sweep;

mod deadlock;
mod layout;
mod rrt;

pub use layout::{
    BitMatrix, ConflictBlock, ConflictPair, Layout, Motion, MoveSource, RobotLayout, Source, Stats,
    ToolPath,
};

use std::collections::BTreeMap;

use crate::check::units::ticks;
use crate::diagnostics::{Code, Diagnostic, has_errors};
use crate::model::{Cell, Loc, RobotId, Vec3, dist};
use plan::{InflatedBox, Roadmap};

/// Derive the layout of a checked cell. `None` when any error was found (the
/// diagnostics say which); warnings come with a layout.
pub fn derive(cell: &Cell) -> (Option<Layout>, Vec<Diagnostic>) {
    let (layout, diags) = derive_all(cell);
    if has_errors(&diags) {
        (None, diags)
    } else {
        (layout, diags)
    }
}

/// Like [`derive`], but keeps the layout when only the deadlock checks (E0503) failed,
/// so that `cellc plot` can show why. `None` only when paths cannot be planned.
pub fn derive_all(cell: &Cell) -> (Option<Layout>, Vec<Diagnostic>) {
    let mut diags = Vec::new();
    reach::check_radius(cell, &mut diags);
    let paths = plan_all(cell, &mut diags);
    let world = crate::kinematics::world::World::new(
        cell.obstacles
            .iter()
            .map(|o| (o.center, o.size, o.mesh.as_ref().map(|m| &m.mesh))),
    );
    let plans: Vec<Option<joints::JointPlan>> = cell
        .robots
        .iter()
        .enumerate()
        .map(|(ri, r)| {
            (r.uses_geometry && r.urdf.is_some())
                .then(|| joints::plan_robot(cell, ri, &world, &mut diags))
                .flatten()
        })
        .collect();
    if has_errors(&diags) {
        crate::diagnostics::sort(&mut diags);
        return (None, diags);
    }
    let robots: Vec<RobotLayout> = cell
        .robots
        .iter()
        .enumerate()
        .map(|(ri, r)| {
            let locations: Vec<Loc> = r.locations().collect();
            let n = locations.len();
            let plan = plans[ri].clone();
            let paths = match (&plan, &r.urdf) {
                (Some(pl), Some(u)) => pl
                    .motions
                    .iter()
                    .map(|m| joints::tool_path(&u.placed, m))
                    .collect(),
                _ => paths[ri].clone().unwrap_or_default(),
            };
            let mut move_ticks = vec![0; n * n];
            let mut move_source = vec![MoveSource::MoveTime; n * n];
            for (i, &a) in locations.iter().enumerate() {
                for (j, &b) in locations.iter().enumerate() {
                    if i == j {
                        continue;
                    }
                    let m = i * n + j;
                    let (t, src) = if let Some(d) = cell.declared_move(ri, a, b) {
                        (d.ticks, MoveSource::Declared)
                    } else if let Some(pl) = &plan {
                        (
                            ticks(pl.motions[m].time_s, cell.tick_s).0,
                            MoveSource::Geometry,
                        )
                    } else if let (Some(p), Some(v)) = (paths.get(m), r.speed_mps) {
                        (ticks(p.length_m / v, cell.tick_s).0, MoveSource::Geometry)
                    } else {
                        // The checker guarantees a `move_time` here (E0305 otherwise).
                        (r.move_time_ticks.unwrap_or(1), MoveSource::MoveTime)
                    };
                    move_ticks[m] = t.max(1);
                    move_source[m] = src;
                }
            }
            RobotLayout {
                locations,
                move_ticks,
                move_source,
                paths,
                joints: plan,
            }
        })
        .collect();
    let (blocks, stats) = conflicts(cell, &robots);
    let layout = Layout {
        robots,
        blocks,
        stats,
    };
    deadlock::check(cell, &layout, &mut diags);
    crate::diagnostics::sort(&mut diags);
    (Some(layout), diags)
}

/// A location of one robot inside an inflated obstacle, for E0501.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Place {
    Home(RobotId),
    Task(usize),
}

/// Plan the tool paths of every robot with geometry (`None` for the others),
/// reporting E0501 and E0502.
fn plan_all(cell: &Cell, diags: &mut Vec<Diagnostic>) -> Vec<Option<Vec<ToolPath>>> {
    // Roadmaps are shared by robots with the same inflation (keyed by its bits).
    let mut roadmaps: BTreeMap<u64, (Vec<InflatedBox>, Option<Roadmap>)> = BTreeMap::new();
    // E0501, grouped per place: (robot, obstacle, inflation) of each box it is in.
    let mut inside: BTreeMap<Place, Vec<(RobotId, usize, f64)>> = BTreeMap::new();
    let mut out = Vec::with_capacity(cell.robots.len());
    for (ri, r) in cell.robots.iter().enumerate() {
        let (Some(home), true) = (r.home, r.uses_geometry && r.urdf.is_none()) else {
            out.push(None);
            continue;
        };
        let inflation = r.arm_radius_m + cell.clearance_m;
        let entry = roadmaps
            .entry(inflation.to_bits())
            .or_insert_with(|| (plan::inflate(&cell.obstacles, inflation), None));
        let locs: Vec<Loc> = r.locations().collect();
        let pos: Vec<Vec3> = locs
            .iter()
            .map(|&l| match l {
                Loc::Home => home,
                Loc::Task(t) => cell.tasks[t].pos.unwrap_or(home),
            })
            .collect();
        let mut bad = false;
        for (&l, &p) in locs.iter().zip(&pos) {
            for bx in entry.0.iter().filter(|bx| bx.contains(p)) {
                let place = match l {
                    Loc::Home => Place::Home(ri),
                    Loc::Task(t) => Place::Task(t),
                };
                inside
                    .entry(place)
                    .or_default()
                    .push((ri, bx.obstacle, inflation));
                bad = true;
            }
        }
        if bad {
            out.push(None);
            continue;
        }
        let n = locs.len();
        let mut paths: Vec<Option<ToolPath>> = vec![None; n * n];
        let mut blocked = Vec::new();
        for i in 0..n {
            paths[i * n + i] = Some(ToolPath {
                points: vec![pos[i]],
                length_m: 0.0,
                detour: false,
            });
            for j in i + 1..n {
                if plan::segment_clear(&entry.0, pos[i], pos[j]) {
                    paths[i * n + j] = Some(ToolPath {
                        points: vec![pos[i], pos[j]],
                        length_m: dist(pos[i], pos[j]),
                        detour: false,
                    });
                } else {
                    blocked.push((i, j));
                }
            }
        }
        if !blocked.is_empty() {
            let boxes = &entry.0;
            let base = entry.1.get_or_insert_with(|| Roadmap::new(boxes));
            let rm = base.with_locations(boxes, &pos);
            // Every location must be reachable from home (the roadmap is undirected,
            // so then every pair is connected); report those that are not.
            let mut unreachable = vec![false; n];
            for &(i, j) in &blocked {
                if i == 0 {
                    if let Some((len, pts)) = rm.shortest(0, j) {
                        paths[j] = Some(ToolPath {
                            points: pts,
                            length_m: len,
                            detour: true,
                        });
                    } else {
                        unreachable[j] = true;
                    }
                }
            }
            let mut failed = false;
            for j in 1..n {
                if !unreachable[j] {
                    continue;
                }
                failed = true;
                let Loc::Task(t) = locs[j] else { continue };
                let task = &cell.tasks[t];
                let mut d = Diagnostic::new(
                    Code::E0502,
                    format!(
                        "robot `{}` cannot reach task `{}`: no tool path gets there around the obstacles",
                        r.name, task.name
                    ),
                )
                .primary(
                    task.pos_span.unwrap_or(task.span),
                    format!("no path from `{}`'s home to here", r.name),
                );
                if let Some(hs) = r.home_span {
                    d = d.secondary(hs, format!("`{}`'s home", r.name));
                }
                diags.push(d.note(format!(
                    "obstacles are inflated by `{}`'s arm_radius + clearance = {} mm",
                    r.name,
                    crate::text::fmt_num(inflation * 1000.0)
                ))
                .help("move the task or the obstacles, or declare `move`s if the robot really gets there another way"));
            }
            if failed {
                out.push(None);
                continue;
            }
            for &(i, j) in &blocked {
                if i == 0 {
                    continue;
                }
                let found = rm.shortest(i, j).map(|(len, pts)| ToolPath {
                    points: pts,
                    length_m: len,
                    detour: true,
                });
                // Both ends are connected to home, so a path exists; should A* still
                // find none, the way through home is a valid (longer) path.
                paths[i * n + j] = Some(found.unwrap_or_else(|| via_home(&paths, n, i, j)));
            }
        }
        // (b, a) is (a, b) reversed.
        for i in 0..n {
            for j in i + 1..n {
                let mut rev = paths[i * n + j].clone().expect("planned above");
                rev.points.reverse();
                paths[j * n + i] = Some(rev);
            }
        }
        out.push(Some(
            paths
                .into_iter()
                .map(|p| p.expect("every motion planned"))
                .collect(),
        ));
    }
    for (place, hits) in inside {
        diags.push(inside_diag(cell, place, &hits));
    }
    out
}

fn via_home(paths: &[Option<ToolPath>], n: usize, i: usize, j: usize) -> ToolPath {
    let to_i = paths[i].as_ref().expect("home paths planned first");
    let to_j = paths[j].as_ref().expect("home paths planned first");
    let mut points: Vec<Vec3> = to_i.points.iter().rev().copied().collect();
    points.extend(to_j.points.iter().skip(1).copied());
    let _ = n;
    ToolPath {
        points,
        length_m: to_i.length_m + to_j.length_m,
        detour: true,
    }
}

fn inside_diag(cell: &Cell, place: Place, hits: &[(RobotId, usize, f64)]) -> Diagnostic {
    let (r0, o0, infl) = hits[0];
    let obstacle = &cell.obstacles[o0];
    let robot = &cell.robots[r0];
    let mut robots: Vec<&str> = hits
        .iter()
        .map(|h| cell.robots[h.0].name.as_str())
        .collect();
    robots.dedup();
    let mm = crate::text::fmt_num(infl * 1000.0);
    let (what, span) = match place {
        Place::Home(_) => (
            format!("the home of robot `{}`", robot.name),
            robot.home_span.unwrap_or(robot.span),
        ),
        Place::Task(t) => (
            format!("task `{}`", cell.tasks[t].name),
            cell.tasks[t].pos_span.unwrap_or(cell.tasks[t].span),
        ),
    };
    let mut d = Diagnostic::new(
        Code::E0501,
        format!(
            "{what} lies inside obstacle `{}` inflated by {mm} mm",
            obstacle.name
        ),
    )
    .primary(span, format!("inside `{}` grown by {mm} mm", obstacle.name))
    .secondary(obstacle.span, "this obstacle");
    d = d.note(format!(
        "the box is grown by `{}`'s arm_radius + the cell's clearance, so that the arm never touches it",
        robot.name
    ));
    if robots.len() > 1 {
        d = d.note(format!("the robots that reach it: {}", robots.join(", ")));
    }
    d.help("move the position out of the grown box, or shrink the obstacle")
}

/// The derived and declared conflict blocks and the counts.
fn conflicts(cell: &Cell, robots: &[RobotLayout]) -> (Vec<ConflictBlock>, Stats) {
    let mut stats = Stats::default();
    let sweeps: Vec<Option<sweep::RobotSweep>> = cell
        .robots
        .iter()
        .zip(robots)
        .map(|(r, rl)| {
            let shoulder = r.shoulder_point()?;
            if rl.paths.is_empty() || r.urdf.is_some() {
                return None;
            }
            let grow = r.arm_radius_m + (cell.clearance_m + sweep::F32_MARGIN) / 2.0;
            Some(sweep::RobotSweep::new(
                shoulder,
                r.arm_radius_m,
                rl.len(),
                &rl.paths,
                grow,
            ))
        })
        .collect();
    // Robot pairs with a URDF robot compare posed pieces (`links`).
    let any_urdf = cell.robots.iter().any(|r| r.urdf.is_some());
    let pad = ((cell.clearance_m + sweep::F32_MARGIN) / 2.0) as f32;
    let pieces: Vec<Option<links::Volumes>> = cell
        .robots
        .iter()
        .zip(robots)
        .map(|(r, rl)| {
            if !any_urdf {
                return None;
            }
            match (&r.urdf, &rl.joints) {
                (Some(u), Some(pl)) => Some(links::urdf_volumes(&u.placed, pl, pad)),
                (None, _) if !rl.paths.is_empty() => Some(links::capsule_volumes(
                    r.shoulder_point()?,
                    r.arm_radius_m,
                    rl.len(),
                    &rl.paths,
                    pad,
                )),
                _ => None,
            }
        })
        .collect();
    let mut blocks = Vec::new();
    for a in 0..robots.len() {
        for b in a + 1..robots.len() {
            let (na, nb) = (robots[a].len(), robots[b].len());
            let mut derived = BitMatrix::new(na * na, nb * nb);
            let with_urdf = cell.robots[a].urdf.is_some() || cell.robots[b].urdf.is_some();
            if let (true, Some(pa), Some(pb)) = (with_urdf, &pieces[a], &pieces[b]) {
                stats.motion_pairs += (na * na * nb * nb) as u64;
                let c = links::conflicts_between(pa, pb, cell.clearance_m, &mut derived);
                stats.broad_phase_pairs += c.broad_phase;
                stats.exact_queries += c.exact_queries;
            } else if let (false, Some(sa), Some(sb)) = (with_urdf, &sweeps[a], &sweeps[b]) {
                stats.motion_pairs += (na * na * nb * nb) as u64;
                let c = sweep::conflicts_between(sa, sb, cell.clearance_m, &mut derived);
                stats.broad_phase_pairs += c.broad_phase;
                stats.exact_queries += c.exact_queries;
            }
            let declared = BitMatrix::new(na * na, nb * nb);
            blocks.push(ConflictBlock {
                a,
                b,
                derived,
                declared,
            });
        }
    }
    // Declared: every motion of ra ending at ta × every motion of rb ending at tb.
    let index_of = |a: RobotId, b: RobotId| {
        let n = robots.len();
        a * n - a * (a + 1) / 2 + (b - a - 1)
    };
    for dc in &cell.conflicts {
        let ((ra, ta), (rb, tb)) = if dc.a.0 < dc.b.0 {
            (dc.a, dc.b)
        } else {
            (dc.b, dc.a)
        };
        if ra == rb {
            continue;
        }
        let (la, lb) = (&robots[ra], &robots[rb]);
        let (Some(ja), Some(jb)) = (la.index(Loc::Task(ta)), lb.index(Loc::Task(tb))) else {
            continue;
        };
        let blk = &mut blocks[index_of(ra, rb)];
        for fa in 0..la.len() {
            for fb in 0..lb.len() {
                blk.declared.set(fa * la.len() + ja, fb * lb.len() + jb);
            }
        }
    }
    for blk in &blocks {
        stats.derived += blk.derived.count();
        stats.declared += blk.declared.count();
        stats.conflicts += blk.union_count();
    }
    blocks.retain(|blk| blk.derived.count() + blk.declared.count() > 0);
    (blocks, stats)
}
