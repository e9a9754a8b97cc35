//! Swept volumes of motions and the conflicts derived from them.
//!
//! SEMANTICS.md: the volume a motion sweeps is the union of the arm capsules
//! (segment from the shoulder point S to the tool point p, radius `arm_radius`) for the
//! tool points p sampled along the tool path, finely enough that consecutive capsules
//! overlap; two motions of different robots conflict when their volumes come closer
//! than `clearance`.
//!
//! We take the sampling to its limit, which is both exact and cheaper: for a straight
//! leg p0→p1 of the tool path, the union of the segments S→p over every p on the leg is
//! exactly the triangle (S, p0, p1), so the swept volume of a motion is the union of the
//! triangles (S, pₖ, pₖ₊₁) over the legs of its polyline, grown by `arm_radius` (a
//! standing motion is the single segment S→p grown by `arm_radius`). Every capsule of
//! every sampling, however fine, lies inside this volume, and every point of the volume
//! lies in the capsule of some pose the arm really passes through; so the relation
//! computed here is the conservative one (any pose pair closer than clearance
//! conflicts) with no sampling gap to argue about, and the "consecutive samples
//! overlap" condition holds trivially (the samples are continuous).
//!
//! Two motions conflict iff the distance between their triangle sets is below
//! `clearance + arm_radius_a + arm_radius_b`. parry3d computes the distances (its
//! closed-form segment–segment distance as a quick accept, GJK for triangles); parry3d
//! works in `f32`, so the threshold carries a margin of [`F32_MARGIN`]: a pair closer
//! than the threshold in exact arithmetic is never missed, and a pair reported is
//! within half a millimetre of conflicting.
//!
//! The volume of (a, b) equals that of (b, a) (the path of (b, a) is the reverse of
//! (a, b)), so volumes are computed per unordered pair of locations and expanded to both
//! directions. Broad phase: each robot's volumes go into a parry `Bvh` of their AABBs
//! grown by `arm_radius + clearance / 2 + margin`; the two trees of a robot pair are
//! traversed together, and only the leaf pairs whose boxes overlap reach the exact test.

use nalgebra::{Isometry3, Point3};
use parry3d::bounding_volume::{Aabb, BoundingVolume};
use parry3d::partitioning::{Bvh, BvhBuildStrategy};
use parry3d::query::details::{distance_segment_segment, distance_support_map_support_map};
use parry3d::shape::SupportMap;
use parry3d::shape::{Segment, Triangle};

use super::layout::{BitMatrix, ToolPath};
use crate::model::Vec3;

/// Extra distance, in metres, added to every conflict threshold to cover `f32` rounding.
pub const F32_MARGIN: f64 = 5e-4;

/// One convex piece of a swept volume (before growing by the arm radius).
enum Piece {
    Seg(Segment),
    Tri(Triangle),
}

impl Piece {
    fn shape(&self) -> &dyn SupportMap {
        match self {
            Piece::Seg(s) => s,
            Piece::Tri(t) => t,
        }
    }
}

/// The volume swept by the motions (i, j) and (j, i) of one robot, i ≤ j.
struct Volume {
    i: usize,
    j: usize,
    pieces: Vec<Piece>,
}

/// Everything the conflict search needs of one robot with geometry.
pub struct RobotSweep {
    /// Number of locations (home first).
    pub locs: usize,
    pub arm_radius: f64,
    volumes: Vec<Volume>,
    /// The arm standing at each location: S→pₗ.
    standing: Vec<Segment>,
    bvh: Bvh,
    root: Aabb,
}

fn pt(p: Vec3) -> Point3<f32> {
    Point3::new(p[0] as f32, p[1] as f32, p[2] as f32)
}

impl RobotSweep {
    /// The volumes of every unordered location pair of a robot, from its tool paths
    /// (`paths[i * locs + j]`) and shoulder point.
    pub fn new(
        shoulder: Vec3,
        arm_radius: f64,
        locs: usize,
        paths: &[ToolPath],
        grow: f64,
    ) -> RobotSweep {
        let s = pt(shoulder);
        let standing = (0..locs)
            .map(|l| Segment::new(s, pt(paths[l * locs + l].points[0])))
            .collect();
        let mut volumes = Vec::with_capacity(locs * (locs + 1) / 2);
        let mut boxes = Vec::with_capacity(locs * (locs + 1) / 2);
        for i in 0..locs {
            for j in i..locs {
                let path = &paths[i * locs + j];
                let pts: Vec<Point3<f32>> = path.points.iter().map(|&p| pt(p)).collect();
                let first = pts[0];
                let mut pieces = Vec::new();
                if pts.len() < 2 {
                    pieces.push(Piece::Seg(Segment::new(s, first)));
                } else {
                    for w in pts.windows(2) {
                        if (w[1] - w[0]).norm() < 1e-6 {
                            pieces.push(Piece::Seg(Segment::new(s, w[0])));
                        } else {
                            pieces.push(Piece::Tri(Triangle::new(s, w[0], w[1])));
                        }
                    }
                }
                let mut aabb = Aabb::from_points(std::iter::once(s).chain(pts.iter().copied()));
                aabb = aabb.loosened(grow as f32);
                boxes.push(aabb);
                volumes.push(Volume { i, j, pieces });
            }
        }
        let root = boxes
            .iter()
            .fold(Aabb::new_invalid(), |acc, b| acc.merged(b));
        let bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &boxes);
        RobotSweep {
            locs,
            arm_radius,
            volumes,
            standing,
            bvh,
            root,
        }
    }
}

/// Counts of one robot pair's search, in motion pairs.
#[derive(Default, Clone, Copy, Debug)]
pub struct PairCounts {
    pub broad_phase: u64,
    pub exact_queries: u64,
}

/// How many ordered motions a volume (i, j) stands for.
fn multiplicity(v: &Volume) -> u64 {
    if v.i == v.j { 1 } else { 2 }
}

/// Mark in `out` (rows: motions of `a`, columns: motions of `b`, index
/// `from * locs + to`) every pair of motions whose volumes come closer than
/// `clearance`.
pub fn conflicts_between(
    a: &RobotSweep,
    b: &RobotSweep,
    clearance: f64,
    out: &mut BitMatrix,
) -> PairCounts {
    let mut counts = PairCounts::default();
    if !a.root.intersects(&b.root) {
        return counts;
    }
    let thr = (clearance + a.arm_radius + b.arm_radius + F32_MARGIN) as f32;
    let id = Isometry3::identity();
    // Standing arms of every location pair: the ends of every volume, so a quick
    // accept for the volume pairs (a volume contains the arm at both of its ends).
    let stand: Vec<bool> = a
        .standing
        .iter()
        .flat_map(|sa| {
            b.standing
                .iter()
                .map(move |sb| distance_segment_segment(&id, sa, sb) < thr)
        })
        .collect();
    let nb = b.locs;
    for (la, lb) in a
        .bvh
        .leaf_pairs(&b.bvh, |n1, n2| n1.aabb().intersects(&n2.aabb()))
    {
        let va = &a.volumes[la as usize];
        let vb = &b.volumes[lb as usize];
        let m = multiplicity(va) * multiplicity(vb);
        counts.broad_phase += m;
        let hit = stand[va.i * nb + vb.i]
            || stand[va.i * nb + vb.j]
            || stand[va.j * nb + vb.i]
            || stand[va.j * nb + vb.j]
            || {
                counts.exact_queries += 1;
                va.pieces.iter().any(|pa| {
                    vb.pieces.iter().any(|pb| {
                        distance_support_map_support_map(&id, pa.shape(), pb.shape()) < thr
                    })
                })
            };
        if hit {
            let (la_n, lb_n) = (a.locs, b.locs);
            for (f1, t1) in [(va.i, va.j), (va.j, va.i)] {
                for (f2, t2) in [(vb.i, vb.j), (vb.j, vb.i)] {
                    out.set(f1 * la_n + t1, f2 * lb_n + t2);
                }
            }
        }
    }
    counts
}
