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
use parry3d::query::details::distance_support_map_support_map;
use parry3d::shape::{Segment, SharedShape, Triangle};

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
                shape: SharedShape::new(Segment::new(s, a)),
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
                        shape: SharedShape::new(Triangle::new(s, w[0], w[1])),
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
    let (Some(sa), Some(sb)) = (a.shape.as_support_map(), b.shape.as_support_map()) else {
        return true;
    };
    distance_support_map_support_map(&a.pose.inv_mul(&b.pose), sa, sb) < thr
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
                counts.exact_queries += 1;
                va.boxes[pa as usize].intersects(&vb.boxes[pb as usize])
                    && close(&va.pieces[pa as usize], &vb.pieces[pb as usize], c)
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
            if let (Some(sa), Some(sb)) = (x.shape.as_support_map(), y.shape.as_support_map()) {
                best = best.min(distance_support_map_support_map(
                    &x.pose.inv_mul(&y.pose),
                    sa,
                    sb,
                ));
            }
        }
    }
    best
}
