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

pub mod cache;
pub mod cycle;
pub mod joints;
pub mod links;
pub mod plan;
pub mod plot;
pub mod reach;
pub mod show;
pub mod sweep;
pub mod timings;

mod codec;
mod deadlock;
mod layout;
mod rrt;

pub use layout::{
    BitMatrix, ConflictBlock, ConflictPair, Layout, Motion, MoveSource, RobotLayout, Source, Stats,
    ToolPath,
};

use std::collections::BTreeMap;

use rayon::prelude::*;

use crate::check::units::ticks;
use crate::diagnostics::{Code, Diagnostic, has_errors};
use crate::model::{Cell, Loc, RobotId, Vec3, dist};
pub use cache::Cache;
use plan::{InflatedBox, Roadmap};
pub use timings::Timings;

/// Derive the layout of a checked cell. `None` when any error was found (the
/// diagnostics say which); warnings come with a layout. Uses the geometry cache as the
/// environment sets it ([`cache::Cache::from_env`]).
pub fn derive(cell: &Cell) -> (Option<Layout>, Vec<Diagnostic>) {
    let (layout, diags, _) = derive_with(cell, &Cache::from_env());
    (layout, diags)
}

/// [`derive_all`] with a given cache, keeping only a layout without errors, and the
/// time each phase took.
pub fn derive_with(cell: &Cell, cache: &Cache) -> (Option<Layout>, Vec<Diagnostic>, Timings) {
    let (layout, diags, t) = derive_all_with(cell, cache);
    if has_errors(&diags) {
        (None, diags, t)
    } else {
        (layout, diags, t)
    }
}

/// Like [`derive`], but keeps the layout when only the deadlock checks (E0503) failed,
/// so that `cellc plot` can show why. `None` only when paths cannot be planned.
pub fn derive_all(cell: &Cell) -> (Option<Layout>, Vec<Diagnostic>) {
    let (layout, diags, _) = derive_all_with(cell, &Cache::from_env());
    (layout, diags)
}

/// [`derive_all`] with a given cache, and the time each phase took.
pub fn derive_all_with(cell: &Cell, cache: &Cache) -> (Option<Layout>, Vec<Diagnostic>, Timings) {
    let start = std::time::Instant::now();
    let mut t = Timings::default();
    let mut diags = Vec::new();
    reach::check_radius(cell, &mut diags);
    let paths = timings::timed(&mut t.capsule_paths, || plan_all(cell, &mut diags));
    // The cache applies once the capsule paths are planned without errors.
    let key = (cache.dir.is_some() && cache::applies(cell) && !has_errors(&diags))
        .then(|| cache::key(cell, &paths));
    let hit = key.and_then(|k| timings::timed(&mut t.cache_io, || cache::load(cache, &k, cell)));
    let plans: Vec<Option<joints::JointPlan>> = match &hit {
        Some(e) => cell
            .robots
            .iter()
            .zip(&e.plans)
            .map(|(r, p)| Some(joints::restore(r.urdf.as_ref()?, p.as_ref()?)))
            .collect(),
        None => plan_joints(cell, &mut diags, &mut t),
    };
    if has_errors(&diags) {
        crate::diagnostics::sort(&mut diags);
        if key.is_some() {
            t.cache = cache::Outcome::Failed;
        }
        t.total = start.elapsed();
        return (None, diags, t);
    }
    let robots = robot_layouts(cell, plans, &paths);
    let (blocks, stats) = match hit {
        Some(e) => {
            t.cache = cache::Outcome::Hit;
            let derived = derived_from_entry(&robots, e.derived);
            conflict_blocks(cell, &robots, derived, e.counts)
        }
        None => {
            let (derived, counts) = derived_conflicts(cell, &robots, &mut t);
            t.distance_queries = counts[2];
            let out = conflict_blocks(cell, &robots, derived, counts);
            if let Some(k) = &key {
                let entry = cache::Entry {
                    plans: robots
                        .iter()
                        .map(|rl| rl.joints.as_ref().map(cache::StoredPlan::of))
                        .collect(),
                    derived: out
                        .0
                        .iter()
                        .filter(|b| b.derived.count() > 0)
                        .map(|b| (b.a, b.b, b.derived.clone()))
                        .collect(),
                    counts,
                };
                let stored = timings::timed(&mut t.cache_io, || cache::store(cache, k, &entry));
                t.cache = if stored {
                    cache::Outcome::Stored
                } else {
                    cache::Outcome::Unwritable
                };
            }
            out
        }
    };
    let layout = Layout {
        robots,
        blocks,
        stats,
    };
    deadlock::check(cell, &layout, &mut diags);
    crate::diagnostics::sort(&mut diags);
    t.total = start.elapsed();
    (Some(layout), diags, t)
}

/// The joint plans of the URDF robots that use geometry (`None` for the others),
/// reporting E0508 and E0509.
fn plan_joints(
    cell: &Cell,
    diags: &mut Vec<Diagnostic>,
    t: &mut Timings,
) -> Vec<Option<joints::JointPlan>> {
    let world = crate::kinematics::world::World::new(
        cell.obstacles
            .iter()
            .map(|o| (o.center, o.size, o.mesh.as_ref().map(|m| &m.mesh))),
    );
    cell.robots
        .iter()
        .enumerate()
        .map(|(ri, r)| {
            (r.uses_geometry && r.urdf.is_some())
                .then(|| joints::plan_robot(cell, ri, &world, diags, t))
                .flatten()
        })
        .collect()
}

/// Each robot's locations, move times and tool paths, from its joint plan or its
/// capsule tool paths.
fn robot_layouts(
    cell: &Cell,
    plans: Vec<Option<joints::JointPlan>>,
    paths: &[Option<Vec<ToolPath>>],
) -> Vec<RobotLayout> {
    cell.robots
        .iter()
        .zip(plans)
        .enumerate()
        .map(|(ri, (r, plan))| {
            let locations: Vec<Loc> = r.locations().collect();
            let n = locations.len();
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
        .collect()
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

/// The derived conflicts of every robot pair `a < b` (in that order) and the search's
/// counts: motion pairs, broad-phase pairs, exact queries.
fn derived_conflicts(
    cell: &Cell,
    robots: &[RobotLayout],
    t: &mut Timings,
) -> (Vec<BitMatrix>, [u64; 3]) {
    let sweep_start = std::time::Instant::now();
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
        .par_iter()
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
    t.sweeping += sweep_start.elapsed();
    let tests_start = std::time::Instant::now();
    // Robot pairs are independent: searched in parallel, collected in order.
    let pairs: Vec<(RobotId, RobotId)> = (0..robots.len())
        .flat_map(|a| (a + 1..robots.len()).map(move |b| (a, b)))
        .collect();
    let results: Vec<(BitMatrix, [u64; 3])> = pairs
        .par_iter()
        .map(|&(a, b)| {
            let (na, nb) = (robots[a].len(), robots[b].len());
            let mut derived = BitMatrix::new(na * na, nb * nb);
            let mut counts = [0u64; 3];
            let with_urdf = cell.robots[a].urdf.is_some() || cell.robots[b].urdf.is_some();
            if let (true, Some(pa), Some(pb)) = (with_urdf, &pieces[a], &pieces[b]) {
                counts[0] = (na * na * nb * nb) as u64;
                let c = links::conflicts_between(pa, pb, cell.clearance_m, &mut derived);
                counts[1] = c.broad_phase;
                counts[2] = c.exact_queries;
            } else if let (false, Some(sa), Some(sb)) = (with_urdf, &sweeps[a], &sweeps[b]) {
                counts[0] = (na * na * nb * nb) as u64;
                let c = sweep::conflicts_between(sa, sb, cell.clearance_m, &mut derived);
                counts[1] = c.broad_phase;
                counts[2] = c.exact_queries;
            }
            (derived, counts)
        })
        .collect();
    let mut counts = [0u64; 3];
    let mut out = Vec::with_capacity(results.len());
    for (m, c) in results {
        for k in 0..3 {
            counts[k] += c[k];
        }
        out.push(m);
    }
    t.pair_tests += tests_start.elapsed();
    (out, counts)
}

/// The derived matrices of every robot pair from a cache entry's non-empty ones.
fn derived_from_entry(
    robots: &[RobotLayout],
    mut stored: Vec<(RobotId, RobotId, BitMatrix)>,
) -> Vec<BitMatrix> {
    stored.reverse();
    let mut out = Vec::new();
    for a in 0..robots.len() {
        for b in a + 1..robots.len() {
            let (na, nb) = (robots[a].len(), robots[b].len());
            match stored.last() {
                Some((x, y, _)) if (*x, *y) == (a, b) => {
                    out.push(stored.pop().expect("just seen").2);
                }
                _ => out.push(BitMatrix::new(na * na, nb * nb)),
            }
        }
    }
    out
}

/// The conflict blocks from the derived matrices of every robot pair and the declared
/// conflicts, with the counts.
fn conflict_blocks(
    cell: &Cell,
    robots: &[RobotLayout],
    derived: Vec<BitMatrix>,
    counts: [u64; 3],
) -> (Vec<ConflictBlock>, Stats) {
    let mut stats = Stats {
        motion_pairs: counts[0],
        broad_phase_pairs: counts[1],
        exact_queries: counts[2],
        ..Stats::default()
    };
    let mut derived = derived.into_iter();
    let mut blocks = Vec::new();
    for a in 0..robots.len() {
        for b in a + 1..robots.len() {
            let (na, nb) = (robots[a].len(), robots[b].len());
            let derived = derived
                .next()
                .unwrap_or_else(|| BitMatrix::new(na * na, nb * nb));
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
