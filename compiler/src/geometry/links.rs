//! Swept volumes as sets of posed convex pieces, for every robot pair that has a URDF
//! robot in it: a URDF robot's motion is its links' collision shapes at every sample
//! of the motion, each grown by δ/2 (between two samples no point moves more than δ,
//! so every point of the true swept volume is within δ/2 of a sampled one); a capsule
//! robot's motion is its triangles and segments from [`super::sweep`] grown by its
//! `arm_radius`. Two motions conflict iff some piece of one and some piece of the other
//! are closer than `clearance` plus both growths (plus the `f32` margin): so every pair
//! of link poses closer than `clearance` is found.
//!
//! Culling, in three levels of parry BVHs: the motions of each robot by their boxes,
//! then for each motion pair whose boxes meet, the pieces of both motions; only the
//! piece pairs whose grown boxes meet reach GJK, and the first hit ends the pair.

use nalgebra::{Isometry3, Point3};
use parry3d::bounding_volume::{Aabb, BoundingVolume};
use parry3d::partitioning::{Bvh, BvhBuildStrategy};
use parry3d::shape::SharedShape;

use super::layout::{BitMatrix, JointPlan, ToolPath};
use super::sweep::F32_MARGIN;
use crate::kinematics::Placed;
use crate::model::Vec3;

/// One convex piece of a swept volume, posed in the cell, and how much it is grown.
pub struct Piece {
    pub shape: SharedShape,
    pub pose: Isometry3<f32>,
    pub grow: f32,
}

/// The volume swept by the motions (i, j) and (j, i) of one robot, i ≤ j.
pub struct Volume {
    pub i: usize,
    pub j: usize,
    pub pieces: Vec<Piece>,
    boxes: Vec<Aabb>,
    bvh: Bvh,
}

/// Every motion volume of one robot.
pub struct Volumes {
    pub locs: usize,
    pub volumes: Vec<Volume>,
    bvh: Bvh,
    boxes: Vec<Aabb>,
}

fn volume(i: usize, j: usize, pieces: Vec<Piece>, pad: f32) -> Volume {
    let boxes: Vec<Aabb> = pieces
        .iter()
        .map(|p| p.shape.compute_aabb(&p.pose).loosened(p.grow + pad))
        .collect();
    let bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &boxes);
    Volume {
        i,
        j,
        pieces,
        boxes,
        bvh,
    }
}

fn volumes(locs: usize, volumes: Vec<Volume>) -> Volumes {
    let boxes: Vec<Aabb> = volumes
        .iter()
        .map(|v| v.boxes.iter().fold(Aabb::new_invalid(), |a, b| a.merged(b)))
        .collect();
    let bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &boxes);
    Volumes {
        locs,
        volumes,
        bvh,
        boxes,
    }
}

/// The links of a URDF robot at one configuration, grown by `grow`.
pub fn link_pieces(p: &Placed, q: &[f64], grow: f32) -> Vec<Piece> {
    let poses = p.link_poses(q);
    let mut out = Vec::new();
    for (link, pose) in p.model.links.iter().zip(&poses) {
        for (s, local) in &link.shapes {
            out.push(Piece {
                shape: s.clone(),
                pose: pose * local,
                grow,
            });
        }
    }
    out
}

/// The volumes of a URDF robot's motions; `pad` is half the clearance plus the margin.
pub fn urdf_volumes(p: &Placed, plan: &JointPlan, pad: f32) -> Volumes {
    let n = plan.configs.len();
    let grow = (crate::kinematics::SAMPLE_STEP_M / 2.0) as f32;
    let mut out = Vec::new();
    for i in 0..n {
        for j in i..n {
            let pieces = plan.motions[i * n + j]
                .samples
                .iter()
                .flat_map(|q| link_pieces(p, q, grow))
                .collect();
            out.push(volume(i, j, pieces, pad));
        }
    }
    volumes(n, out)
}

fn pt(p: Vec3) -> Point3<f32> {
    Point3::new(p[0] as f32, p[1] as f32, p[2] as f32)
}

/// The volumes of a capsule robot's motions (its triangles S, pₖ, pₖ₊₁ grown by the
/// arm radius, as in [`super::sweep`]).
pub fn capsule_volumes(
    shoulder: Vec3,
    arm_radius: f64,
    locs: usize,
    paths: &[ToolPath],
    pad: f32,
) -> Volumes {
    let s = pt(shoulder);
    let grow = arm_radius as f32;
    let mut out = Vec::new();
    for i in 0..locs {
        for j in i..locs {
            let pts: Vec<Point3<f32>> = paths[i * locs + j].points.iter().map(|&p| pt(p)).collect();
            let mut pieces = Vec::new();
            let seg = |a: Point3<f32>| Piece {
                shape: SharedShape::segment(s, a),
                pose: Isometry3::identity(),
                grow,
            };
            if pts.len() < 2 {
                pieces.push(seg(pts[0]));
            }
            for w in pts.windows(2) {
                if (w[1] - w[0]).norm() < 1e-6 {
                    pieces.push(seg(w[0]));
                } else {
                    pieces.push(Piece {
                        shape: SharedShape::triangle(s, w[0], w[1]),
                        pose: Isometry3::identity(),
                        grow,
                    });
                }
            }
            out.push(volume(i, j, pieces, pad));
        }
    }
    volumes(locs, out)
}

/// Whether two pieces are closer than `clearance` once grown.
fn close(a: &Piece, b: &Piece, clearance: f32) -> bool {
    let thr = clearance + a.grow + b.grow + F32_MARGIN as f32;
    // parry's dispatcher (compiled optimised in parry) rather than the generic GJK.
    parry3d::query::distance(&a.pose, a.shape.as_ref(), &b.pose, b.shape.as_ref())
        .map_or(true, |d| d < thr)
}

/// Counts of one robot pair's search.
#[derive(Default, Clone, Copy, Debug)]
pub struct Counts {
    pub broad_phase: u64,
    pub exact_queries: u64,
}

/// Mark in `out` (rows: motions of `a`, columns: motions of `b`) every pair of motions
/// whose volumes come within `clearance`.
pub fn conflicts_between(a: &Volumes, b: &Volumes, clearance: f64, out: &mut BitMatrix) -> Counts {
    let mut counts = Counts::default();
    let c = clearance as f32;
    for (la, lb) in a
        .bvh
        .leaf_pairs(&b.bvh, |n1, n2| n1.aabb().intersects(&n2.aabb()))
    {
        let (va, vb) = (&a.volumes[la as usize], &b.volumes[lb as usize]);
        if !a.boxes[la as usize].intersects(&b.boxes[lb as usize]) {
            continue;
        }
        counts.broad_phase += 1;
        let hit = va
            .bvh
            .leaf_pairs(&vb.bvh, |n1, n2| n1.aabb().intersects(&n2.aabb()))
            .any(|(pa, pb)| {
                if !va.boxes[pa as usize].intersects(&vb.boxes[pb as usize]) {
                    return false;
                }
                counts.exact_queries += 1;
                close(&va.pieces[pa as usize], &vb.pieces[pb as usize], c)
            });
        if hit {
            for (f1, t1) in [(va.i, va.j), (va.j, va.i)] {
                for (f2, t2) in [(vb.i, vb.j), (vb.j, vb.i)] {
                    out.set(f1 * a.locs + t1, f2 * b.locs + t2);
                }
            }
        }
    }
    counts
}

/// The least distance between two sets of pieces, ungrown (for tests and reports).
pub fn min_distance(a: &[Piece], b: &[Piece]) -> f32 {
    let mut best = f32::INFINITY;
    for x in a {
        for y in b {
            if let Ok(d) =
                parry3d::query::distance(&x.pose, x.shape.as_ref(), &y.pose, y.shape.as_ref())
            {
                best = best.min(d);
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use std::path::Path;
    use std::sync::Arc;

    use super::*;
    use crate::geometry::layout::JointMotion;
    use crate::kinematics::world::World;
    use crate::kinematics::{RobotModel, SAMPLE_STEP_M, load::load_urdf};

    fn model() -> Arc<RobotModel> {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../examples/robots/abb_irb4600_60_205/irb4600_60_205.urdf");
        Arc::new(load_urdf(&path, None).unwrap())
    }

    /// A robot with two locations, the arm leaning forward (`a`) and a little further
    /// out (`b`): a short move, so that ten times its samples stay few.
    fn plan(p: &Placed, step: f64) -> JointPlan {
        let a = vec![0.0, 0.5, -0.2, 0.0, 0.3, 0.0];
        let b = vec![0.04, 0.54, -0.16, 0.0, 0.34, 0.0];
        let m = |x: &Vec<f64>, y: &Vec<f64>| JointMotion {
            waypoints: vec![x.clone(), y.clone()],
            samples: if x == y {
                vec![x.clone()]
            } else {
                p.sample_path(&[x.clone(), y.clone()], step)
            },
            time_s: 1.0,
            planned: false,
        };
        JointPlan {
            motions: vec![m(&a, &a), m(&a, &b), m(&b, &a), m(&b, &b)],
            configs: vec![a, b],
        }
    }

    fn facing(model: &Arc<RobotModel>, gap_x: f64) -> (Placed, Placed) {
        let left = Placed::new(model.clone(), [0.0, 0.0, 0.0], 0.0, [0.0; 3]);
        let right = Placed::new(
            model.clone(),
            [gap_x, 0.3, 0.0],
            std::f64::consts::PI,
            [0.0; 3],
        );
        (left, right)
    }

    /// The least distance between the links of two robots over every sample pair, or
    /// infinity when none comes within `within` (their boxes apart).
    fn closest(pa: &Placed, ma: &JointMotion, pb: &Placed, mb: &JointMotion, within: f32) -> f32 {
        let boxed = |p: &Placed, q: &Vec<f64>| {
            let pieces = link_pieces(p, q, 0.0);
            let bb = pieces.iter().fold(Aabb::new_invalid(), |a, x| {
                a.merged(&x.shape.compute_aabb(&x.pose))
            });
            (pieces, bb)
        };
        let lb: Vec<_> = mb.samples.iter().map(|q| boxed(pb, q)).collect();
        let mut best = f32::INFINITY;
        for qa in &ma.samples {
            let (la, ba) = boxed(pa, qa);
            for (pieces, bb) in &lb {
                if ba.loosened(within).intersects(bb) {
                    best = best.min(min_distance(&la, pieces));
                }
            }
        }
        best
    }

    #[test]
    fn swept_link_conflicts_appear_and_disappear_and_are_conservative() {
        let model = model();
        let clearance = 0.05;
        let pad = ((clearance + F32_MARGIN) / 2.0) as f32;
        for (gap_x, stretched_meet) in [(2.6, true), (6.0, false)] {
            let (left, right) = facing(&model, gap_x);
            let (pl, pr) = (plan(&left, SAMPLE_STEP_M), plan(&right, SAMPLE_STEP_M));
            let (vl, vr) = (
                urdf_volumes(&left, &pl, pad),
                urdf_volumes(&right, &pr, pad),
            );
            let mut out = BitMatrix::new(4, 4);
            conflicts_between(&vl, &vr, clearance, &mut out);
            // Both stretched out towards each other (motion b -> b, index 3).
            assert_eq!(out.get(3, 3), stretched_meet, "at {gap_x} m");
            // Ten times denser samples: a pair found clear never comes within
            // clearance; a pair found in conflict reports its closest approach.
            let (dl, dr) = (
                plan(&left, SAMPLE_STEP_M / 10.0),
                plan(&right, SAMPLE_STEP_M / 10.0),
            );
            for ma in 0..4 {
                for mb in 0..4 {
                    let d = closest(&left, &dl.motions[ma], &right, &dr.motions[mb], 0.2);
                    if out.get(ma, mb) {
                        // Found: within clearance plus at most δ of sampling slack.
                        assert!(
                            f64::from(d) < clearance + SAMPLE_STEP_M + 1e-3,
                            "{ma},{mb}: {d}"
                        );
                    } else {
                        assert!(f64::from(d) >= clearance, "{ma},{mb} missed: {d} m");
                    }
                }
            }
        }
    }

    #[test]
    fn an_obstacle_in_the_way_blocks_a_joint_move_and_moved_away_frees_it() {
        let model = model();
        let p = Placed::new(model, [0.0; 3], 0.0, [0.0; 3]);
        let pl = plan(&p, SAMPLE_STEP_M);
        let (a, b) = (&pl.configs[0], &pl.configs[1]);
        let gap = crate::kinematics::obstacle_gap(0.05);
        // A crate at the tool point of `b` is hit...
        let tool = p.tcp(b).translation.vector;
        let boxed = |c: [f64; 3]| World::new(std::iter::once((c, [0.3, 0.3, 0.3], None)));
        let near = boxed([tool.x, tool.y, tool.z]);
        assert!(near.hit(&p, b, gap).is_some());
        assert!(!near.segment_free(&p, a, b, gap));
        // ...and two metres away it is not, along the whole move.
        let far = boxed([tool.x, tool.y - 1.5, tool.z]);
        assert!(far.hit(&p, b, gap).is_none());
        assert!(far.segment_free(&p, a, b, gap));
    }
}
