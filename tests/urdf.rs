//! The URDF underbody cell (`examples/underbody_urdf.cell`: four IRB 6640 models with
//! their link meshes) against the capsule model on the same layout: the same cell with
//! the URDF kind replaced by `std.robots`' `spot_welder` (a capsule from the shoulder to
//! the tool point), the same bases, homes, tasks and reach sets, so that motion `m` of
//! robot `r` is the same motion in both. The body mesh is left out of the capsule copy
//! (its bounding box holds every weld point, E0501); the URDF robots' motions do not go
//! around it (no joint move of that cell is planned around an obstacle), so it changes
//! none of their conflicts.
//!
//! Printed: the counts (both, only capsule, only URDF) per robot pair and the examples
//! that differ most, with the closest approach of the links and of the capsules.
//! Asserted, for every motion pair of every robot pair:
//! - the compiler's URDF conflicts are conservative: a pair it finds in conflict has two
//!   sampled link poses closer than `clearance + δ` (δ the sampling step; that closest
//!   approach is reported); a pair it finds clear has none, which keeps every pose in
//!   between beyond `clearance` (no point of a link moves more than δ between two
//!   samples), and the clear pairs that come nearest are checked again at ten times the
//!   sampling density: no two links within `clearance`, and no nearer than δ below the
//!   sampled closest approach;
//! - the capsule conflicts are the capsules' distance below `clearance`;
//! - the relation is the same for a motion and its reverse, and the counts add up to
//!   the compiler's.

use std::sync::OnceLock;

use cellc::geometry::Layout;
use cellc::geometry::links::{self, Piece};
use cellc::geometry::sweep::F32_MARGIN;
use cellc::kinematics::{Placed, SAMPLE_STEP_M};
use cellc::model::Cell;
use cellc::source::{Origin, Sources};
use cellc_tests::root;
use parry3d::bounding_volume::{Aabb, BoundingVolume};

/// The URDF cell's text with its robots as capsules (`spot_welder`), for the same path.
fn capsule_copy(urdf: &str) -> String {
    let mut out = String::from("import std.robots;\n");
    let mut in_kind = false;
    for line in urdf.lines() {
        let t = line.trim();
        if t.starts_with("kind irb6640_gun") {
            in_kind = true;
        }
        let skip = in_kind || t.starts_with("base_yaw") || t.starts_with("obstacle body");
        if in_kind && t == "}" {
            in_kind = false;
        }
        if !skip {
            out.push_str(&line.replace(": irb6640_gun", ": spot_welder"));
            out.push('\n');
        }
    }
    out
}

fn compile(name: &str, text: String) -> (Cell, Layout) {
    let path = root().join("examples").join(name);
    let mut sources = Sources::new();
    let id = sources.add(path.display().to_string(), text, Origin::Disk(path.clone()));
    let c = cellc::pipeline::compile(&mut sources, id);
    match (c.cell, c.layout) {
        (Some(cell), Some(layout)) => (cell, layout),
        _ => panic!(
            "{name} does not compile:\n{}",
            cellc::diagnostics::render_plain(&sources, &c.diagnostics)
        ),
    }
}

struct Cells {
    urdf: (Cell, Layout),
    capsule: (Cell, Layout),
}

fn cells() -> &'static Cells {
    static CELLS: OnceLock<Cells> = OnceLock::new();
    CELLS.get_or_init(|| {
        let text = std::fs::read_to_string(root().join("examples/underbody_urdf.cell")).unwrap();
        let capsule = capsule_copy(&text);
        assert!(!capsule.contains("urdf =") && capsule.contains(": spot_welder"));
        Cells {
            urdf: compile("underbody_urdf.cell", text),
            capsule: compile("underbody_urdf_capsules.cell", capsule),
        }
    })
}

/// Whether motions `ma` of robot `a` and `mb` of robot `b > a` conflict by geometry.
fn derived(l: &Layout, a: usize, ma: usize, b: usize, mb: usize) -> bool {
    l.blocks
        .iter()
        .find(|blk| (blk.a, blk.b) == (a, b))
        .is_some_and(|blk| blk.derived.get(ma, mb))
}

/// One motion's links at each sample: the pieces and their boxes; per run of `CHUNK`
/// samples the box of each piece over the run and of all of them; the whole box.
struct Swept {
    pieces: Vec<Vec<Piece>>,
    piece_boxes: Vec<Vec<Aabb>>,
    chunk_piece_boxes: Vec<Vec<Aabb>>,
    chunks: Vec<Aabb>,
    whole: Aabb,
}

const CHUNK: usize = 8;

/// How near a clear pair counts as a near miss, metres, and how many near misses are
/// checked at ten times the sampling density.
const NEAR: f32 = 0.1;
const DENSE: usize = 20;

fn merged<'a>(it: impl IntoIterator<Item = &'a Aabb>) -> Aabb {
    it.into_iter().fold(Aabb::new_invalid(), |a, b| a.merged(b))
}

fn swept(p: &Placed, samples: &[Vec<f64>]) -> Swept {
    let pieces: Vec<Vec<Piece>> = samples
        .iter()
        .map(|q| links::link_pieces(p, q, 0.0))
        .collect();
    let piece_boxes: Vec<Vec<Aabb>> = pieces
        .iter()
        .map(|ps| ps.iter().map(|x| x.shape.compute_aabb(&x.pose)).collect())
        .collect();
    let k = piece_boxes[0].len();
    let chunk_piece_boxes: Vec<Vec<Aabb>> = piece_boxes
        .chunks(CHUNK)
        .map(|run| (0..k).map(|i| merged(run.iter().map(|s| &s[i]))).collect())
        .collect();
    let chunks: Vec<Aabb> = chunk_piece_boxes.iter().map(merged).collect();
    let whole = merged(&chunks);
    Swept {
        pieces,
        piece_boxes,
        chunk_piece_boxes,
        chunks,
        whole,
    }
}

/// The closest approach of two swept motions: the least distance between a link of
/// one and a link of the other over the pairs of samples where their boxes come within
/// `within` (infinity when none do), with the pieces' indices. It stops at the first
/// pair closer than `stop`.
fn closest(a: &Swept, b: &Swept, within: f32, stop: f32) -> (f32, usize, usize) {
    let mut best = (f32::INFINITY, 0, 0);
    if !a.whole.loosened(within).intersects(&b.whole) {
        return best;
    }
    for (ca, box_a) in a.chunks.iter().enumerate() {
        let box_a = box_a.loosened(within);
        for (cb, box_b) in b.chunks.iter().enumerate() {
            if !box_a.intersects(box_b) {
                continue;
            }
            for (ka, pa) in a.chunk_piece_boxes[ca].iter().enumerate() {
                let pa = pa.loosened(within);
                for (kb, pb) in b.chunk_piece_boxes[cb].iter().enumerate() {
                    if !pa.intersects(pb) {
                        continue;
                    }
                    for sa in ca * CHUNK..((ca + 1) * CHUNK).min(a.pieces.len()) {
                        let ba = a.piece_boxes[sa][ka].loosened(within);
                        let x = &a.pieces[sa][ka];
                        for sb in cb * CHUNK..((cb + 1) * CHUNK).min(b.pieces.len()) {
                            if !ba.intersects(&b.piece_boxes[sb][kb]) {
                                continue;
                            }
                            let y = &b.pieces[sb][kb];
                            let d = parry3d::query::distance(
                                &x.pose,
                                x.shape.as_ref(),
                                &y.pose,
                                y.shape.as_ref(),
                            )
                            .unwrap_or(0.0);
                            if d < best.0 {
                                best = (d, ka, kb);
                                if d < stop {
                                    return best;
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    best
}

/// The names of the links, in the order of `link_pieces`' pieces.
fn piece_links(p: &Placed) -> Vec<String> {
    p.model
        .links
        .iter()
        .flat_map(|l| l.shapes.iter().map(|_| l.name.clone()))
        .collect()
}

/// The swept motions (i, j), i ≤ j, of each robot, at the compiler's sampling and at
/// ten times its density; index `i * n + j`.
struct Robot<'a> {
    placed: &'a Placed,
    n: usize,
    sparse: Vec<Option<Swept>>,
    dense: Vec<Option<Swept>>,
}

fn robot<'a>(cell: &'a Cell, layout: &'a Layout, r: usize) -> Robot<'a> {
    let placed = &cell.robots[r].urdf.as_ref().expect("a URDF robot").placed;
    let plan = layout.robots[r].joints.as_ref().expect("joint motions");
    let n = plan.configs.len();
    let mut sparse = Vec::new();
    let mut dense = Vec::new();
    for i in 0..n {
        for j in 0..n {
            if j < i {
                sparse.push(None);
                dense.push(None);
                continue;
            }
            let m = &plan.motions[i * n + j];
            sparse.push(Some(swept(placed, &m.samples)));
            let fine = if i == j {
                m.samples.clone()
            } else {
                placed.sample_path(&m.waypoints, SAMPLE_STEP_M / 10.0)
            };
            dense.push(Some(swept(placed, &fine)));
        }
    }
    Robot {
        placed,
        n,
        sparse,
        dense,
    }
}

fn motion_name(cell: &Cell, layout: &Layout, r: usize, m: usize) -> String {
    let mo = layout.robots[r].motion(r, m);
    let loc = |l: cellc::model::Loc| match l {
        cellc::model::Loc::Home => "home".to_string(),
        cellc::model::Loc::Task(t) => cell.tasks[t].name.clone(),
    };
    format!("{} {}->{}", cell.robots[r].name, loc(mo.from), loc(mo.to))
}

/// One motion pair on which the two models disagree.
struct Differs {
    a: usize,
    ma: usize,
    b: usize,
    mb: usize,
    /// The capsules' closest approach (negative: they overlap), metres.
    capsule_m: f32,
}

#[derive(Default, Debug)]
struct Counts {
    both: u64,
    only_capsule: u64,
    only_urdf: u64,
    neither: u64,
}

#[test]
fn urdf_conflicts_against_the_capsule_model_are_conservative() {
    let started = std::time::Instant::now();
    let c = cells();
    let ((ucell, ulay), (ccell, clay)) = (&c.urdf, &c.capsule);
    let clearance = ucell.clearance_m as f32;
    // A conflict of the compiler: two sampled link poses within clearance + δ (each
    // sample grown by δ/2), plus the f32 margin.
    let witness = (ucell.clearance_m + SAMPLE_STEP_M + F32_MARGIN) as f32;
    // The body mesh left out of the capsule copy changes none of the URDF motions.
    for rl in &ulay.robots {
        let plan = rl.joints.as_ref().expect("a URDF robot");
        assert!(
            plan.motions.iter().all(|m| !m.planned),
            "a move around an obstacle"
        );
    }
    let robots: Vec<Robot> = (0..ucell.robots.len())
        .map(|r| robot(ucell, ulay, r))
        .collect();
    let names: Vec<Vec<String>> = robots.iter().map(|r| piece_links(r.placed)).collect();
    let capsules: Vec<(links::Volumes, f32)> = (0..ccell.robots.len())
        .map(|r| {
            let rb = &ccell.robots[r];
            let rl = &clay.robots[r];
            let v = links::capsule_volumes(
                rb.shoulder_point().unwrap(),
                rb.arm_radius_m,
                rl.len(),
                &rl.paths,
                0.0,
            );
            (v, rb.arm_radius_m as f32)
        })
        .collect();
    let capsule_volume = |r: usize, i: usize, j: usize| {
        capsules[r]
            .0
            .volumes
            .iter()
            .find(|v| (v.i, v.j) == (i, j))
            .expect("a volume per motion")
    };
    eprintln!("swept {:.1} s", started.elapsed().as_secs_f64());
    let mut total = Counts::default();
    let mut differs: (Vec<Differs>, Vec<Differs>) = (Vec::new(), Vec::new());
    let mut witnessed = 0u64;
    // Pairs only the links find whose sampled poses come within clearance itself (the
    // others only within clearance + δ: the sampling's margin).
    let mut only_urdf_within = 0u64;
    let mut near: Vec<(f32, usize, usize, usize, usize)> = Vec::new();
    for a in 0..robots.len() {
        for b in a + 1..robots.len() {
            let (ra, rb) = (&robots[a], &robots[b]);
            let (na, nb) = (ra.n, rb.n);
            assert_eq!((na, nb), (clay.robots[a].len(), clay.robots[b].len()));
            let mut pair = Counts::default();
            for (i, j) in (0..na).flat_map(|i| (i..na).map(move |j| (i, j))) {
                for (k, l) in (0..nb).flat_map(|k| (k..nb).map(move |l| (k, l))) {
                    let (ma, mb) = (i * na + j, k * nb + l);
                    let u = derived(ulay, a, ma, b, mb);
                    let cp = derived(clay, a, ma, b, mb);
                    for (x, y) in [(i, j), (j, i)] {
                        for (z, w) in [(k, l), (l, k)] {
                            assert_eq!(derived(ulay, a, x * na + y, b, z * nb + w), u);
                            assert_eq!(derived(clay, a, x * na + y, b, z * nb + w), cp);
                        }
                    }
                    let (va, vb) = (capsule_volume(a, i, j), capsule_volume(b, k, l));
                    let cap =
                        links::min_distance(&va.pieces, &vb.pieces) - capsules[a].1 - capsules[b].1;
                    let what = || {
                        format!(
                            "{} / {}",
                            motion_name(ucell, ulay, a, ma),
                            motion_name(ucell, ulay, b, mb)
                        )
                    };
                    if cp {
                        assert!(cap < clearance + 1e-3, "capsules {}: {cap} m", what());
                    } else {
                        assert!(cap >= clearance - 1e-3, "capsules {}: {cap} m", what());
                    }
                    let (sa, sb) = (
                        ra.sparse[ma].as_ref().unwrap(),
                        rb.sparse[mb].as_ref().unwrap(),
                    );
                    let mut links_m = f32::INFINITY;
                    if u {
                        // Conflicting: two sampled poses closer than clearance + δ
                        // (where only the links conflict: closer than clearance?).
                        let stop = if cp { witness } else { clearance };
                        let (d, _, _) = closest(sa, sb, witness, stop);
                        links_m = d;
                        assert!(
                            d < witness,
                            "{}: in conflict, closest approach {d} m",
                            what()
                        );
                        witnessed += 1;
                    } else {
                        // Clear: no two sampled poses within clearance + δ (the near
                        // ones kept for the dense check).
                        let (d, _, _) = closest(sa, sb, NEAR, f32::NEG_INFINITY);
                        assert!(
                            d >= witness,
                            "{}: found clear, closest approach {d} m",
                            what()
                        );
                        near.push((d, a, ma, b, mb));
                    }
                    let weight = u64::from(1 + u8::from(i != j)) * u64::from(1 + u8::from(k != l));
                    let d = Differs {
                        a,
                        ma,
                        b,
                        mb,
                        capsule_m: cap,
                    };
                    match (cp, u) {
                        (true, true) => pair.both += weight,
                        (true, false) => {
                            pair.only_capsule += weight;
                            differs.0.push(d);
                        }
                        (false, true) => {
                            pair.only_urdf += weight;
                            if links_m < clearance {
                                only_urdf_within += weight;
                            }
                            differs.1.push(d);
                        }
                        (false, false) => pair.neither += weight,
                    }
                }
            }
            eprintln!(
                "{} x {}: {pair:?}",
                ucell.robots[a].name, ucell.robots[b].name
            );
            total.both += pair.both;
            total.only_capsule += pair.only_capsule;
            total.only_urdf += pair.only_urdf;
            total.neither += pair.neither;
        }
    }
    eprintln!(
        "total: {total:?} ({:.1} s)",
        started.elapsed().as_secs_f64()
    );
    // Ten times the samples on the clear pairs that come nearest.
    near.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut dense_checked = 0;
    for &(d, a, ma, b, mb) in near.iter().take(DENSE) {
        let (da, db) = (
            robots[a].dense[ma].as_ref().unwrap(),
            robots[b].dense[mb].as_ref().unwrap(),
        );
        // Only poses within a few millimetres of the sampled closest approach can come
        // nearer: the search is bounded there.
        let (fine, ka, kb) = closest(da, db, d + 0.005, f32::NEG_INFINITY);
        let what = format!(
            "{} / {}",
            motion_name(ucell, ulay, a, ma),
            motion_name(ucell, ulay, b, mb)
        );
        assert!(
            fine >= clearance,
            "{what}: found clear, but at ten times the samples {} and {} come within {fine} m",
            names[a][ka],
            names[b][kb]
        );
        // Between two samples no point moves more than δ.
        assert!(
            fine >= d - SAMPLE_STEP_M as f32 - 1e-4,
            "{what}: {fine} m dense, {d} m sampled"
        );
        if dense_checked < 3 {
            eprintln!(
                "  near miss {what}: {:.0} mm sampled, {:.0} mm at ten times the samples",
                d * 1000.0,
                fine * 1000.0
            );
        }
        dense_checked += 1;
    }
    let near_count = near.iter().filter(|n| n.0.is_finite()).count();
    eprintln!(
        "{witnessed} conflicting motion volume pairs with a witness within clearance + δ; {} clear ones, {near_count} within {NEAR} m, the {dense_checked} nearest clear at ten times the samples ({:.1} s)",
        near.len(),
        started.elapsed().as_secs_f64()
    );
    assert!(dense_checked >= DENSE.min(near.len()) && dense_checked > 0);
    eprintln!(
        "of the {} pairs only the links find, {only_urdf_within} come within clearance at sampled poses, {} only within clearance + δ",
        total.only_urdf,
        total.only_urdf - only_urdf_within
    );
    // The counts add up to the compiler's own.
    assert_eq!(total.both + total.only_urdf, ulay.stats.derived);
    assert_eq!(total.both + total.only_capsule, clay.stats.derived);
    let sum = total.both + total.only_capsule + total.only_urdf + total.neither;
    assert_eq!(sum, ulay.stats.motion_pairs);

    // Per robot pair, the example that differs most: the capsules overlapping deepest
    // where the links keep clear, the capsules furthest apart where the links come
    // close.
    differs
        .0
        .sort_by(|x, y| x.capsule_m.total_cmp(&y.capsule_m));
    differs
        .1
        .sort_by(|x, y| y.capsule_m.total_cmp(&x.capsule_m));
    for (title, list, within) in [
        ("only the capsules conflict", &differs.0, NEAR),
        ("only the links conflict", &differs.1, witness + 0.01),
    ] {
        eprintln!("{title}:");
        let mut shown = std::collections::BTreeSet::new();
        for d in list.iter().filter(|d| shown.insert((d.a, d.b))) {
            let (ra, rb) = (&robots[d.a], &robots[d.b]);
            // The sampled closest approach first: at ten times the samples, only poses
            // within δ of it can come nearer, so the dense search is bounded there.
            let (coarse, _, _) = closest(
                ra.sparse[d.ma].as_ref().unwrap(),
                rb.sparse[d.mb].as_ref().unwrap(),
                within,
                f32::NEG_INFINITY,
            );
            let (dist, ka, kb) = closest(
                ra.dense[d.ma].as_ref().unwrap(),
                rb.dense[d.mb].as_ref().unwrap(),
                within.min(coarse + 0.005),
                f32::NEG_INFINITY,
            );
            // The links' closest approach is reported: where they conflict, within
            // clearance + δ (and found clear, beyond clearance).
            assert!(
                (title.starts_with("only the links") && dist < within)
                    || (title.starts_with("only the capsules") && dist >= clearance),
                "{title}: {dist} m"
            );
            eprintln!(
                "  {} / {}: capsules {:.0} mm apart, links {:.0} mm ({} of {}, {} of {})",
                motion_name(ucell, ulay, d.a, d.ma),
                motion_name(ucell, ulay, d.b, d.mb),
                d.capsule_m * 1000.0,
                dist * 1000.0,
                names[d.a][ka],
                ucell.robots[d.a].name,
                names[d.b][kb],
                ucell.robots[d.b].name,
            );
        }
    }
    eprintln!("done in {:.1} s", started.elapsed().as_secs_f64());
}
