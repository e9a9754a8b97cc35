//! The checker's phase over the model files: a robot's `urdf` (E0404, E0405, E0112,
//! E0506, E0507) and an obstacle's `mesh` (E0404, E0405), read once per check and
//! resolved relative to the folder of the file that names them.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::{Point3, Translation3};
use parry3d::shape::SharedShape;

use super::checker::Checker;
use crate::diagnostics::{Code, Diagnostic, did_you_mean};
use crate::kinematics::RobotModel;
use crate::kinematics::load::{LoadError, load_stl_digest, load_urdf};
use crate::model::{ObstacleMesh, Vec3};
use crate::source::{Origin, Span};

impl<'a> Checker<'a, '_> {
    /// The path to read (relative to the naming file's folder) and the path to show
    /// (relative to how that file is shown, so diagnostics read alike on every machine).
    /// A text that is not on disk reads them next to the path it is named by (the
    /// Python package's `compile(path, text=…)`, a cell shipped to a worker); an
    /// unnamed text, from the working directory.
    fn model_path(&self, rel: &str, at: Span) -> (PathBuf, PathBuf) {
        let shown_dir = Path::new(self.sources.name(at.file)).parent();
        let dir = match self.sources.origin(at.file) {
            Origin::Memory => shown_dir.map(PathBuf::from),
            _ => self.sources.dir(at.file).map(PathBuf::from),
        }
        .unwrap_or_default();
        let shown = shown_dir.map_or_else(|| PathBuf::from(rel), |p| p.join(rel));
        (dir.join(rel), shown)
    }

    /// A robot's URDF model (the cache keeps each file read once); problems reported.
    pub(super) fn urdf_model(
        &mut self,
        rel: &str,
        at: Span,
        flange: Option<(&str, Span)>,
    ) -> Option<Arc<RobotModel>> {
        let (path, shown) = self.model_path(rel, at);
        let key = (path.clone(), flange.map(|f| f.0.to_string()));
        let res = self
            .models
            .entry(key)
            .or_insert_with(|| load_urdf(&path, flange.map(|f| f.0)).map(Arc::new))
            .clone();
        match res {
            Ok(m) => Some(m),
            Err(e) => {
                let d = self.load_error(e, rel, at, &path, &shown, flange);
                self.diags.push(d);
                None
            }
        }
    }

    fn load_error(
        &self,
        e: LoadError,
        rel: &str,
        at: Span,
        path: &Path,
        shown: &Path,
        flange: Option<(&str, Span)>,
    ) -> Diagnostic {
        // Paths inside messages are shown as the cell shows them.
        let real_dir = path
            .parent()
            .map(|p| p.display().to_string())
            .unwrap_or_default();
        let shown_dir = shown
            .parent()
            .map(|p| p.display().to_string())
            .unwrap_or_default();
        let fix = |s: String| {
            if real_dir.is_empty() {
                s
            } else {
                s.replace(&real_dir, &shown_dir)
            }
        };
        match e {
            LoadError::Missing(p, why) => Diagnostic::new(Code::E0404, format!("cannot read `{}`", fix(p.clone())))
                .primary(at, format!("{}: {why}", fix(p)))
                .help("paths are relative to the folder of the `.cell` file; meshes named in a URDF file, relative to the URDF's folder"),
            LoadError::Invalid(p, why) => Diagnostic::new(Code::E0405, format!("`{}` is not a valid model file", fix(p)))
                .primary(at, "this file")
                .note(fix(why))
                .help("re-export the file as URDF (links, joints) or STL"),
            LoadError::UnknownLink(name, links) => {
                let span = flange.map_or(at, |f| f.1);
                let mut d = Diagnostic::new(Code::E0112, format!("unknown link `{name}` in `{rel}`"))
                    .primary(span, "no link of this name")
                    .secondary(at, "the URDF file");
                d = match did_you_mean(&name, links.iter().map(String::as_str)) {
                    Some(s) => d.help(format!("did you mean `{s}`?")),
                    None => d.help("name the link that carries the tool, or leave `flange` out"),
                };
                d.note(format!("the links of the file: {}", links.join(", ")))
            }
            LoadError::NoCollision => Diagnostic::new(Code::E0506, format!("the arm in `{rel}` has no collision geometry"))
                .primary(at, "no link of its arm has a `<collision>` element")
                .help("add `<collision>` boxes, cylinders, spheres or meshes to the links"),
            LoadError::NoLimits(joint, why) => Diagnostic::new(Code::E0507, format!("joint `{joint}` in `{rel}` has no usable limits"))
                .primary(at, why)
                .help("give the joint `<limit lower=… upper=… velocity=…/>` from the robot's data sheet"),
        }
    }

    /// An obstacle's mesh, placed with its origin at `center`; problems reported.
    pub(super) fn obstacle_mesh(
        &mut self,
        rel: &str,
        at: Span,
        center: Vec3,
    ) -> Option<ObstacleMesh> {
        let (path, shown) = self.model_path(rel, at);
        match load_stl_digest(&path, [1.0; 3]) {
            Ok((tris, digest)) => {
                let place = Translation3::new(center[0] as f32, center[1] as f32, center[2] as f32);
                let mut verts: Vec<Point3<f32>> = Vec::with_capacity(tris.len() * 3);
                let mut idx = Vec::with_capacity(tris.len());
                for t in &tris {
                    let base = verts.len() as u32;
                    verts.extend(t.iter().map(|p| place * p));
                    idx.push([base, base + 1, base + 2]);
                }
                match SharedShape::trimesh(verts, idx) {
                    Ok(mesh) => Some(ObstacleMesh {
                        file: rel.to_string(),
                        mesh,
                        digest,
                    }),
                    Err(e) => {
                        let d = self.load_error(
                            LoadError::Invalid(path.display().to_string(), e.to_string()),
                            rel,
                            at,
                            &path,
                            &shown,
                            None,
                        );
                        self.diags.push(d);
                        None
                    }
                }
            }
            Err(e) => {
                let d = self.load_error(e, rel, at, &path, &shown, None);
                self.diags.push(d);
                None
            }
        }
    }
}
