//! Reading a URDF file (urdf-rs) into a [`RobotModel`]: the chain of moving joints from
//! the root link to the flange, the links hanging on it through fixed or mimic joints,
//! their collision shapes (boxes, cylinders, spheres, capsules, and STL meshes read
//! with stl_io and replaced by their convex hulls, which contain them), and the sweep
//! radii. Every problem is a [`LoadError`] for the caller to turn into a diagnostic.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d::shape::SharedShape;

use super::{Iso, Joint, Link, RobotModel, Step};

/// Why a model could not be loaded.
#[derive(Clone, Debug, PartialEq)]
pub enum LoadError {
    /// A file cannot be read (the path as tried, and why).
    Missing(String, String),
    /// A file is not valid URDF or STL, or the links do not form a tree.
    Invalid(String, String),
    /// The flange names no link of the file (the links, sorted).
    UnknownLink(String, Vec<String>),
    /// No link of the arm has collision geometry.
    NoCollision,
    /// A moving joint of the chain without usable limits (its name, and what is wrong).
    NoLimits(String, String),
}

fn iso_of(p: &urdf_rs::Pose) -> Iso {
    Iso::from_parts(
        Translation3::new(p.xyz[0], p.xyz[1], p.xyz[2]),
        UnitQuaternion::from_euler_angles(p.rpy[0], p.rpy[1], p.rpy[2]),
    )
}

fn io_text(e: &std::io::Error) -> String {
    match e.kind() {
        std::io::ErrorKind::NotFound => "no such file".into(),
        _ => e.to_string(),
    }
}

/// SHA-256 of a file's bytes: what the geometry cache keys a model file by.
pub fn digest(bytes: &[u8]) -> [u8; 32] {
    use sha2::Digest;
    sha2::Sha256::digest(bytes).into()
}

/// The triangles of a mesh.
pub type Triangles = Vec<[Point3<f32>; 3]>;

/// The triangles of an STL file, binary or ASCII, scaled.
pub fn load_stl(path: &Path, scale: [f64; 3]) -> Result<Triangles, LoadError> {
    load_stl_digest(path, scale).map(|(tris, _)| tris)
}

/// [`load_stl`], and the [`digest`] of the file's bytes.
pub fn load_stl_digest(path: &Path, scale: [f64; 3]) -> Result<(Triangles, [u8; 32]), LoadError> {
    let shown = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| LoadError::Missing(shown.clone(), io_text(&e)))?;
    let mesh = stl_io::read_stl(&mut std::io::Cursor::new(&bytes))
        .map_err(|e| LoadError::Invalid(shown.clone(), e.to_string()))?;
    let v = |i: usize| {
        let p = mesh.vertices[i];
        Point3::new(
            (f64::from(p[0]) * scale[0]) as f32,
            (f64::from(p[1]) * scale[1]) as f32,
            (f64::from(p[2]) * scale[2]) as f32,
        )
    };
    let tris: Vec<[Point3<f32>; 3]> = mesh
        .faces
        .iter()
        .map(|t| [v(t.vertices[0]), v(t.vertices[1]), v(t.vertices[2])])
        .collect();
    if tris.is_empty() {
        return Err(LoadError::Invalid(
            shown,
            "the mesh has no triangles".into(),
        ));
    }
    Ok((tris, digest(&bytes)))
}

/// Where a mesh named in a URDF file lies: `package://PKG/rest` and plain relative
/// names are looked up relative to the URDF's folder and then its parents.
fn mesh_path(urdf_dir: &Path, name: &str) -> PathBuf {
    if let Some(abs) = name.strip_prefix("file://") {
        return PathBuf::from(abs);
    }
    let rel = match name.strip_prefix("package://") {
        Some(rest) => rest.split_once('/').map_or(rest, |(_, r)| r),
        None => name,
    };
    let mut dir = Some(urdf_dir);
    while let Some(d) = dir {
        let p = d.join(rel);
        if p.exists() {
            return p;
        }
        dir = d.parent();
    }
    urdf_dir.join(rel)
}

/// The convex collision shapes of one URDF link, with their poses in the link frame.
///
/// Built with `SharedShape`'s own constructors rather than `SharedShape::new`: the
/// shapes' trait objects (their support maps, which the distance queries spend their
/// time in) are then made inside parry, which the workspace compiles optimised even in
/// debug builds, instead of in this crate at the debug build's opt-level 0.
fn shapes_of(
    link: &urdf_rs::Link,
    urdf_dir: &Path,
    files: &mut Vec<[u8; 32]>,
) -> Result<Vec<(SharedShape, Isometry3<f32>)>, LoadError> {
    let mut out = Vec::new();
    for c in &link.collision {
        let at = iso_of(&c.origin).cast::<f32>();
        // parry's cylinders and `new_y` capsules lie along y; URDF's along z.
        let y_to_z = at * UnitQuaternion::from_euler_angles(std::f32::consts::FRAC_PI_2, 0.0, 0.0);
        match &c.geometry {
            urdf_rs::Geometry::Box { size } => out.push((
                SharedShape::cuboid(
                    size[0] as f32 / 2.0,
                    size[1] as f32 / 2.0,
                    size[2] as f32 / 2.0,
                ),
                at,
            )),
            urdf_rs::Geometry::Cylinder { radius, length } => out.push((
                SharedShape::cylinder(*length as f32 / 2.0, *radius as f32),
                y_to_z,
            )),
            urdf_rs::Geometry::Capsule { radius, length } => out.push((
                SharedShape::capsule_y(*length as f32 / 2.0, *radius as f32),
                y_to_z,
            )),
            urdf_rs::Geometry::Sphere { radius } => {
                out.push((SharedShape::ball(*radius as f32), at));
            }
            urdf_rs::Geometry::Mesh { filename, scale } => {
                let path = mesh_path(urdf_dir, filename);
                let s = scale.map_or([1.0; 3], |s| [s[0], s[1], s[2]]);
                let (tris, d) = load_stl_digest(&path, s)?;
                files.push(d);
                let pts: Vec<Point3<f32>> = tris.iter().flatten().copied().collect();
                let hull = SharedShape::convex_hull(&pts).ok_or_else(|| {
                    LoadError::Invalid(path.display().to_string(), "the mesh is flat".into())
                })?;
                out.push((hull, at));
            }
        }
    }
    Ok(out)
}

/// How far the shapes reach from their link frame's origin.
fn extent(shapes: &[(SharedShape, Isometry3<f32>)]) -> f64 {
    shapes
        .iter()
        .map(|(s, at)| {
            let bb = s.compute_aabb(at);
            bb.vertices()
                .iter()
                .map(|v| f64::from(v.coords.norm()))
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max)
}

/// The translation length of an isometry.
fn reach_of(i: &Iso) -> f64 {
    i.translation.vector.norm()
}

/// The joints from the root down to a link; `None` when they form a loop.
fn to_root<'r>(
    parent_of: &BTreeMap<&str, &'r urdf_rs::Joint>,
    l: &str,
) -> Option<Vec<&'r urdf_rs::Joint>> {
    let mut out = Vec::new();
    let mut at = l.to_string();
    while let Some(j) = parent_of.get(at.as_str()) {
        out.push(*j);
        at = j.parent.link.clone();
        if out.len() > parent_of.len() {
            return None;
        }
    }
    out.reverse();
    Some(out)
}

/// Load a URDF file; the flange is `flange`, or else the end of the longest chain of
/// moving joints from the root.
pub fn load_urdf(path: &Path, flange: Option<&str>) -> Result<RobotModel, LoadError> {
    let shown = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| LoadError::Missing(shown.clone(), io_text(&e)))?;
    let text = String::from_utf8(bytes)
        .map_err(|_| LoadError::Invalid(shown.clone(), "the file is not UTF-8 text".into()))?;
    let mut files = vec![digest(text.as_bytes())];
    let robot: urdf_rs::Robot = urdf_rs::read_from_string(&text)
        .map_err(|e| LoadError::Invalid(shown.clone(), e.to_string()))?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let links: BTreeMap<&str, &urdf_rs::Link> =
        robot.links.iter().map(|l| (l.name.as_str(), l)).collect();
    let mut all_links: Vec<String> = links.keys().map(|s| s.to_string()).collect();
    all_links.sort();
    let parent_of: BTreeMap<&str, &urdf_rs::Joint> = robot
        .joints
        .iter()
        .map(|j| (j.child.link.as_str(), j))
        .collect();
    let bad_tree = |why: String| LoadError::Invalid(shown.clone(), why);
    for j in &robot.joints {
        for l in [&j.parent.link, &j.child.link] {
            if !links.contains_key(l.as_str()) {
                return Err(bad_tree(format!("joint `{}` names no link `{l}`", j.name)));
            }
        }
    }
    let roots: Vec<&str> = links
        .keys()
        .copied()
        .filter(|l| !parent_of.contains_key(l))
        .collect();
    let [root] = roots[..] else {
        return Err(bad_tree(format!(
            "the links form {} trees, not one",
            roots.len()
        )));
    };
    let moving = |j: &urdf_rs::Joint| {
        j.mimic.is_none() && !matches!(j.joint_type, urdf_rs::JointType::Fixed)
    };
    let path_to_root =
        |l: &str| to_root(&parent_of, l).ok_or_else(|| bad_tree("the joints form a loop".into()));
    let flange_name = match flange {
        Some(f) => {
            if !links.contains_key(f) {
                return Err(LoadError::UnknownLink(f.to_string(), all_links));
            }
            f.to_string()
        }
        None => {
            let mut best = (0usize, root.to_string());
            for l in links.keys() {
                let n = path_to_root(l)?.iter().filter(|j| moving(j)).count();
                // Longest chain; on a tie the deeper link (more fixed joints: `tool0`).
                let depth = path_to_root(l)?.len();
                let key = n * 1000 + depth;
                if key > best.0 {
                    best = (key, l.to_string());
                }
            }
            best.1
        }
    };
    let chain = path_to_root(&flange_name)?;
    let mut joints = Vec::new();
    let mut frame_of: BTreeMap<&str, (usize, Iso)> = BTreeMap::new();
    frame_of.insert(root, (0, Iso::identity()));
    let mut acc = Iso::identity();
    for j in &chain {
        let origin = acc * iso_of(&j.origin);
        if moving(j) {
            let axis = Vector3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]);
            let axis = axis
                .try_normalize(1e-12)
                .ok_or_else(|| bad_tree(format!("joint `{}` has a zero axis", j.name)))?;
            let (lo, hi, v) = (j.limit.lower, j.limit.upper, j.limit.velocity);
            let what = match j.joint_type {
                urdf_rs::JointType::Continuous => {
                    Some("a `continuous` joint has no position limits".to_string())
                }
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Prismatic => {
                    if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                        Some(format!("its limits are lower = {lo}, upper = {hi}"))
                    } else if !(v.is_finite() && v > 0.0) {
                        Some(format!("its velocity limit is {v}"))
                    } else {
                        None
                    }
                }
                _ => Some("cellc moves only revolute and prismatic joints".to_string()),
            };
            if let Some(w) = what {
                return Err(LoadError::NoLimits(j.name.clone(), w));
            }
            joints.push(Joint {
                name: j.name.clone(),
                origin,
                axis,
                prismatic: matches!(j.joint_type, urdf_rs::JointType::Prismatic),
                lower: lo,
                upper: hi,
                velocity: v,
            });
            acc = Iso::identity();
        } else {
            acc = origin;
        }
        frame_of.insert(j.child.link.as_str(), (joints.len(), acc));
    }
    let flange_offset = acc;
    let model_links = side_links(&links, &parent_of, &frame_of, &joints, dir, &mut files)?;
    if model_links.iter().all(|l| l.frame == 0) {
        return Err(LoadError::NoCollision);
    }
    let sweep_radius = sweep_radii(&joints, &model_links);
    Ok(RobotModel {
        name: robot.name.clone(),
        joints,
        root: root.to_string(),
        flange: flange_name,
        flange_offset,
        links: model_links,
        sweep_radius,
        all_links,
        files_digest: digest(&files.concat()),
    })
}

/// Every link with collision geometry whose path to the chain has only fixed joints and
/// mimics of chain joints, hung on its chain frame.
fn side_links(
    links: &BTreeMap<&str, &urdf_rs::Link>,
    parent_of: &BTreeMap<&str, &urdf_rs::Joint>,
    frame_of: &BTreeMap<&str, (usize, Iso)>,
    joints: &[Joint],
    dir: &Path,
    files: &mut Vec<[u8; 32]>,
) -> Result<Vec<Link>, LoadError> {
    let chain_names: Vec<&str> = joints.iter().map(|j| j.name.as_str()).collect();
    let mut model_links = Vec::new();
    for (name, l) in links {
        let mut steps = Vec::new();
        let mut at = *name;
        let mut ok = true;
        while !frame_of.contains_key(at) {
            let Some(j) = parent_of.get(at) else {
                ok = false;
                break;
            };
            let origin = iso_of(&j.origin);
            let axis = Vector3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]);
            match (&j.joint_type, &j.mimic) {
                (urdf_rs::JointType::Fixed, _) => steps.push(Step::Fixed(origin)),
                (_, Some(m)) => match chain_names.iter().position(|n| *n == m.joint) {
                    Some(master) => steps.push(Step::Mimic {
                        origin,
                        axis: axis.try_normalize(1e-12).unwrap_or(Vector3::z()),
                        prismatic: matches!(j.joint_type, urdf_rs::JointType::Prismatic),
                        master,
                        mult: m.multiplier.unwrap_or(1.0),
                        offset: m.offset.unwrap_or(0.0),
                    }),
                    None => ok = false,
                },
                _ => ok = false,
            }
            if !ok {
                break;
            }
            at = j.parent.link.as_str();
        }
        if !ok {
            continue;
        }
        let (frame, fixed) = frame_of[at];
        steps.push(Step::Fixed(fixed));
        steps.reverse();
        let shapes = shapes_of(l, dir, files)?;
        if shapes.is_empty() {
            continue;
        }
        let e = steps
            .iter()
            .map(|s| match s {
                Step::Fixed(o) => reach_of(o),
                Step::Mimic { origin, .. } => reach_of(origin),
            })
            .sum::<f64>()
            + extent(&shapes);
        model_links.push(Link {
            name: name.to_string(),
            frame,
            steps,
            shapes,
            extent: e,
        });
    }
    Ok(model_links)
}

/// Per joint `i`, the most any link point can be from joint `i`'s axis: the lengths of
/// the later joint origins plus the link's extent (a prismatic joint moves points by
/// its own travel: radius 1). A mimic link adds twice its extent times its multiplier to
/// master joint.
fn sweep_radii(joints: &[Joint], links: &[Link]) -> Vec<f64> {
    let n = joints.len();
    let mut r = vec![0.0f64; n];
    for l in links {
        for (i, ri) in r.iter_mut().enumerate() {
            if l.frame <= i {
                continue;
            }
            let chain: f64 = joints[i + 1..l.frame]
                .iter()
                .map(|j| reach_of(&j.origin))
                .sum();
            let v = if joints[i].prismatic {
                1.0
            } else {
                chain + l.extent
            };
            *ri = ri.max(v);
        }
        for s in &l.steps {
            if let Step::Mimic { master, mult, .. } = s {
                r[*master] += mult.abs() * 2.0 * l.extent;
            }
        }
    }
    r
}
