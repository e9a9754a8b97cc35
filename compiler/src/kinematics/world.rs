//! The obstacles as a URDF robot's links meet them: boxes as parry cuboids, meshes as
//! parry triangle meshes, and the test of a configuration against them.

use nalgebra::{Isometry3, Translation3};
use parry3d::bounding_volume::{Aabb, BoundingVolume};
use parry3d::shape::SharedShape;

use super::Placed;

/// Every obstacle of the cell, with its bounding box.
#[derive(Clone, Default)]
pub struct World {
    pub shapes: Vec<(SharedShape, Isometry3<f32>, Aabb)>,
}

impl World {
    /// From each obstacle's box (centre, size), or its mesh (already in the cell frame).
    pub fn new<'m>(
        obstacles: impl Iterator<Item = ([f64; 3], [f64; 3], Option<&'m SharedShape>)>,
    ) -> World {
        let shapes = obstacles
            .map(|(c, s, mesh)| {
                let (shape, at) = match mesh {
                    Some(m) => (m.clone(), Isometry3::identity()),
                    None => (
                        SharedShape::cuboid(
                            s[0] as f32 / 2.0,
                            s[1] as f32 / 2.0,
                            s[2] as f32 / 2.0,
                        ),
                        Isometry3::from_parts(
                            Translation3::new(c[0] as f32, c[1] as f32, c[2] as f32),
                            nalgebra::UnitQuaternion::identity(),
                        ),
                    ),
                };
                let bb = shape.compute_aabb(&at);
                (shape, at, bb)
            })
            .collect();
        World { shapes }
    }

    /// The first obstacle (by index) that some link comes closer to than `gap` when
    /// the robot stands at `poses` (its link poses, [`Placed::link_poses`]).
    pub fn hit_at(&self, placed: &Placed, poses: &[Isometry3<f32>], gap: f32) -> Option<usize> {
        for (k, (shape, at, bb)) in self.shapes.iter().enumerate() {
            for (link, pose) in placed.model.links.iter().zip(poses) {
                for (s, local) in &link.shapes {
                    let p = pose * local;
                    if !s.compute_aabb(&p).loosened(gap).intersects(bb) {
                        continue;
                    }
                    let d =
                        parry3d::query::distance(&p, s.as_ref(), at, shape.as_ref()).unwrap_or(0.0);
                    if d < gap {
                        return Some(k);
                    }
                }
            }
        }
        None
    }

    /// Whether every sample of the straight joint move `a → b` (δ apart) keeps `gap`.
    pub fn segment_free(&self, placed: &Placed, a: &[f64], b: &[f64], gap: f32) -> bool {
        placed
            .sample_segment(a, b, super::SAMPLE_STEP_M)
            .iter()
            .all(|q| self.hit(placed, q, gap).is_none())
    }

    /// [`Self::hit_at`] for configuration `q`.
    pub fn hit(&self, placed: &Placed, q: &[f64], gap: f32) -> Option<usize> {
        self.hit_at(placed, &placed.link_poses(q), gap)
    }
}
