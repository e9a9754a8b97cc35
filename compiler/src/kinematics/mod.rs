//! Robot models from URDF files: the kinematic chain from the robot's root link to its
//! flange, forward kinematics, the links' collision shapes, and the bound on how far
//! any point of a link moves per radian of each joint (what the sweeps sample by).
//!
//! The kinematics are written on nalgebra (`f64`) rather than taken from a crate: the
//! cell needs only a serial chain with mimic side links (the counterweight cylinders
//! of heavy robots), a damped least-squares solver that honours joint limits and
//! prefers the solution closest to a reference configuration, and a bound on link
//! motion per joint; a general multibody crate would add far more than it gives here.
//! The collision shapes are parry3d's (`f32`), as in the rest of the geometry stage.
//!
//! Frames follow URDF: metres, radians, the robot's root link is frame 0, frame `k`
//! is the child frame of the `k`-th moving joint of the chain (fixed joints folded into
//! the next moving joint's origin), and the flange is a fixed offset from the last
//! frame.

pub mod ik;
pub mod load;
pub mod world;

use std::sync::Arc;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use parry3d::shape::SharedShape;

pub type Iso = Isometry3<f64>;

/// δ: the most any point of a link moves between two samples of a motion, metres.
pub const SAMPLE_STEP_M: f64 = 0.02;

/// The gap to obstacles a configuration must keep: `clearance + δ/2` (between two
/// samples of a motion every point is within δ/2 of where one of them has it). The
/// checker's derived reach sets and the geometry stage's motions use the same gap.
pub fn obstacle_gap(clearance_m: f64) -> f32 {
    (clearance_m + SAMPLE_STEP_M / 2.0) as f32
}

/// A moving joint of the chain.
#[derive(Clone, Debug)]
pub struct Joint {
    pub name: String,
    /// From the previous chain frame (fixed joints folded in) to this joint's frame at 0.
    pub origin: Iso,
    /// Unit axis in the joint frame.
    pub axis: Vector3<f64>,
    pub prismatic: bool,
    pub lower: f64,
    pub upper: f64,
    /// Velocity limit, rad/s (m/s for a prismatic joint).
    pub velocity: f64,
}

impl Joint {
    fn motion(&self, q: f64) -> Iso {
        if self.prismatic {
            Iso::from_parts(
                Translation3::from(self.axis * q),
                UnitQuaternion::identity(),
            )
        } else {
            Iso::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_scaled_axis(self.axis * q),
            )
        }
    }
}

/// One step from a link's chain frame to the link's own frame.
#[derive(Clone, Debug)]
pub enum Step {
    Fixed(Iso),
    /// A joint that mimics chain joint `master`: its value is `mult * q + offset`.
    Mimic {
        origin: Iso,
        axis: Vector3<f64>,
        prismatic: bool,
        master: usize,
        mult: f64,
        offset: f64,
    },
}

/// A link with collision geometry, where it hangs on the chain.
#[derive(Clone)]
pub struct Link {
    pub name: String,
    /// The chain frame it is carried by (0: the root, `k`: after the `k`-th moving joint).
    pub frame: usize,
    pub steps: Vec<Step>,
    /// Convex collision shapes with their poses in the link frame.
    pub shapes: Vec<(SharedShape, Isometry3<f32>)>,
    /// No point of the shapes is farther than this from the chain frame's origin.
    pub extent: f64,
}

/// A robot model loaded from URDF.
#[derive(Clone)]
pub struct RobotModel {
    /// The `name` of the URDF `<robot>`.
    pub name: String,
    /// The moving joints from the root to the flange.
    pub joints: Vec<Joint>,
    pub root: String,
    pub flange: String,
    /// From the last chain frame to the flange link's frame.
    pub flange_offset: Iso,
    pub links: Vec<Link>,
    /// Per joint, a bound on how far any point of any link (and the flange) moves per
    /// unit of that joint: the distance bound from the joint's axis.
    pub sweep_radius: Vec<f64>,
    /// Every link name of the file, sorted (for "unknown link" messages).
    pub all_links: Vec<String>,
    /// SHA-256 over the digests of every file the model was read from (the URDF, then
    /// its meshes in the order read): the geometry cache's key for the model.
    pub files_digest: [u8; 32],
}

impl std::fmt::Debug for RobotModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RobotModel")
            .field("name", &self.name)
            .field("joints", &self.joints.len())
            .field("flange", &self.flange)
            .finish()
    }
}

impl RobotModel {
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The chain frames at configuration `q` (`dof + 1` of them, the root first).
    pub fn frames(&self, q: &[f64]) -> Vec<Iso> {
        let mut out = Vec::with_capacity(self.joints.len() + 1);
        let mut t = Iso::identity();
        out.push(t);
        for (j, &x) in self.joints.iter().zip(q) {
            t = t * j.origin * j.motion(x);
            out.push(t);
        }
        out
    }

    /// The flange frame at `q`, in the root frame.
    pub fn flange_pose(&self, q: &[f64]) -> Iso {
        let mut t = Iso::identity();
        for (j, &x) in self.joints.iter().zip(q) {
            t = t * j.origin * j.motion(x);
        }
        t * self.flange_offset
    }

    /// The pose of each link with geometry, in the root frame, from the chain frames.
    pub fn link_poses(&self, frames: &[Iso], q: &[f64]) -> Vec<Iso> {
        self.links
            .iter()
            .map(|l| {
                let mut t = frames[l.frame];
                for s in &l.steps {
                    t *= match s {
                        Step::Fixed(o) => *o,
                        Step::Mimic {
                            origin,
                            axis,
                            prismatic,
                            master,
                            mult,
                            offset,
                        } => {
                            let v = mult * q[*master] + offset;
                            let m = if *prismatic {
                                Iso::from_parts(
                                    Translation3::from(axis * v),
                                    UnitQuaternion::identity(),
                                )
                            } else {
                                Iso::from_parts(
                                    Translation3::identity(),
                                    UnitQuaternion::from_scaled_axis(axis * v),
                                )
                            };
                            origin * m
                        }
                    };
                }
                t
            })
            .collect()
    }

    /// The joint midpoints, clamped (a neutral seed).
    pub fn zero_config(&self) -> Vec<f64> {
        self.joints
            .iter()
            .map(|j| 0.0f64.clamp(j.lower, j.upper))
            .collect()
    }

    /// Time of a synchronous point-to-point move from `a` to `b` at `share` of the
    /// velocity limits: the slowest joint's time (every joint starts and stops together).
    pub fn ptp_time(&self, a: &[f64], b: &[f64], share: f64) -> f64 {
        self.joints
            .iter()
            .zip(a.iter().zip(b))
            .map(|(j, (x, y))| (y - x).abs() / (j.velocity * share))
            .fold(0.0, f64::max)
    }

    /// A bound on how far any point of any link moves between `a` and `b` along the
    /// straight joint-space segment.
    pub fn max_displacement(&self, a: &[f64], b: &[f64]) -> f64 {
        self.sweep_radius
            .iter()
            .zip(a.iter().zip(b))
            .map(|(r, (x, y))| r * (y - x).abs())
            .sum()
    }
}

/// A URDF robot as the cell places it: the model, its pose in the cell, the tool point.
#[derive(Clone, Debug)]
pub struct Placed {
    pub model: Arc<RobotModel>,
    /// The robot's root frame in the cell: `base` turned by `base_yaw` about z.
    pub base: Iso,
    /// The tool frame in the flange frame (a translation).
    pub tool: Iso,
}

impl Placed {
    pub fn new(model: Arc<RobotModel>, base: [f64; 3], yaw: f64, tool: [f64; 3]) -> Placed {
        Placed {
            model,
            base: Iso::from_parts(
                Translation3::new(base[0], base[1], base[2]),
                UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            ),
            tool: Iso::translation(tool[0], tool[1], tool[2]),
        }
    }

    /// The tool frame at `q`, in the cell.
    pub fn tcp(&self, q: &[f64]) -> Iso {
        self.base * self.model.flange_pose(q) * self.tool
    }

    /// The configurations along the straight joint move `a → b`, no point of any link
    /// moving more than `step` between two of them (both ends included).
    pub fn sample_segment(&self, a: &[f64], b: &[f64], step: f64) -> Vec<Vec<f64>> {
        let d = self.model.max_displacement(a, b);
        let n = ((d / step).ceil() as usize).max(1);
        (0..=n)
            .map(|k| {
                let s = k as f64 / n as f64;
                a.iter().zip(b).map(|(x, y)| x + s * (y - x)).collect()
            })
            .collect()
    }

    /// The samples of a polyline of joint waypoints (each corner once).
    pub fn sample_path(&self, waypoints: &[Vec<f64>], step: f64) -> Vec<Vec<f64>> {
        let mut out = vec![waypoints[0].clone()];
        for w in waypoints.windows(2) {
            out.extend(self.sample_segment(&w[0], &w[1], step).into_iter().skip(1));
        }
        out
    }

    /// The link poses at `q`, in the cell, in `f32` for parry.
    pub fn link_poses(&self, q: &[f64]) -> Vec<Isometry3<f32>> {
        let frames = self.model.frames(q);
        self.model
            .link_poses(&frames, q)
            .into_iter()
            .map(|p| (self.base * p).cast::<f32>())
            .collect()
    }
}
