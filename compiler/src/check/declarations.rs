//! The checker's first phase, the declarations: the kinds of every library, the items
//! of the cell sorted by sort (duplicates E0108, a task called `home` E0110), the cell's
//! own fields (`tick`, E0204; `clearance`), the obstacles (E0111), and the warning for
//! a cell with nothing to schedule (W0602).

use super::checker::{Checker, KindInfo, duplicate};
use super::fields::{self, FieldVal};
use super::load;
use crate::diagnostics::{Code, Diagnostic};
use crate::model::Obstacle;
use crate::syntax::ast::{self, Item};

/// The items of a cell, by sort, each name once (a second declaration is reported).
pub(super) struct Items<'a> {
    pub(super) cell_fields: Vec<ast::Field>,
    pub(super) robots: Vec<&'a ast::RobotDecl>,
    pub(super) tasks: Vec<&'a ast::TaskDecl>,
    pub(super) obstacles: Vec<&'a ast::ObstacleDecl>,
    pub(super) conflicts: Vec<&'a ast::ConflictDecl>,
    pub(super) moves: Vec<&'a ast::MoveDecl>,
    pub(super) props: Vec<&'a ast::PropertyDecl>,
}

/// The kinds of every library file loaded (each checked once, where it is declared).
pub(super) fn collect_kinds<'a>(
    loaded: &'a load::Loaded,
    diags: &mut Vec<Diagnostic>,
) -> Vec<KindInfo<'a>> {
    let mut out: Vec<KindInfo<'a>> = Vec::new();
    for (_, file) in &loaded.files {
        let decls: Vec<&ast::KindDecl> = match &file.body {
            ast::Body::Kinds(ks) => ks.iter().collect(),
            ast::Body::Cell(_) => continue,
        };
        for k in decls {
            push_kind(&mut out, k, diags);
        }
    }
    out
}

fn push_kind<'a>(out: &mut Vec<KindInfo<'a>>, k: &'a ast::KindDecl, diags: &mut Vec<Diagnostic>) {
    let fields = fields::eval(
        &k.fields,
        &format!("kind `{}`", k.name.name),
        fields::ROBOT,
        diags,
    );
    if let Some(prev) = out.iter_mut().find(|p| p.decl.name.name == k.name.name) {
        diags.push(duplicate("kind", &k.name, prev.decl.name.span));
        prev.ambiguous = true;
        return;
    }
    out.push(KindInfo {
        decl: k,
        fields,
        ambiguous: false,
    });
}

impl<'a> Checker<'a, '_> {
    /// Sort the items of the cell; kinds declared in it join the library kinds.
    pub(super) fn items(&mut self, c: &'a ast::CellDecl) -> Items<'a> {
        let mut cell_fields = Vec::new();
        let mut robots: Vec<&'a ast::RobotDecl> = Vec::new();
        let mut tasks: Vec<&'a ast::TaskDecl> = Vec::new();
        let mut obstacles: Vec<&'a ast::ObstacleDecl> = Vec::new();
        let mut conflicts = Vec::new();
        let mut moves = Vec::new();
        let mut props: Vec<&'a ast::PropertyDecl> = Vec::new();
        for item in &c.items {
            match item {
                Item::Field(f) => cell_fields.push(f.clone()),
                Item::Kind(k) => push_kind(&mut self.kinds, k, self.diags),
                Item::Robot(r) => {
                    if let Some(p) = robots.iter().find(|p| p.name.name == r.name.name) {
                        self.diags.push(duplicate("robot", &r.name, p.name.span));
                    } else {
                        robots.push(r);
                    }
                }
                Item::Task(t) => {
                    if t.name.name == "home" {
                        self.diags.push(
                            Diagnostic::new(Code::E0110, "no task may be called `home`")
                                .primary(
                                    t.name.span,
                                    "`home` always means the robot's home position",
                                )
                                .help("rename the task"),
                        );
                    } else if let Some(p) = tasks.iter().find(|p| p.name.name == t.name.name) {
                        self.diags.push(duplicate("task", &t.name, p.name.span));
                    } else {
                        tasks.push(t);
                    }
                }
                Item::Obstacle(o) => {
                    if let Some(p) = obstacles.iter().find(|p| p.name.name == o.name.name) {
                        self.diags.push(duplicate("obstacle", &o.name, p.name.span));
                    } else {
                        obstacles.push(o);
                    }
                }
                Item::Conflict(x) => conflicts.push(x),
                Item::Move(m) => moves.push(m),
                Item::Property(p) => {
                    if let Some(q) = props.iter().find(|q| q.name.name == p.name.name) {
                        self.diags.push(duplicate("property", &p.name, q.name.span));
                    } else {
                        props.push(p);
                    }
                }
            }
        }
        Items {
            cell_fields,
            robots,
            tasks,
            obstacles,
            conflicts,
            moves,
            props,
        }
    }

    /// The cell's own fields: sets the tick; the clearance in metres.
    pub(super) fn cell_fields(&mut self, c: &ast::CellDecl, cell_fields: &[ast::Field]) -> f64 {
        let cf = fields::eval(
            cell_fields,
            &format!("cell `{}`", c.name.name),
            fields::CELL,
            self.diags,
        );
        if let Some(f) = cf.get("tick") {
            match f.num() {
                Some(t) => self.tick_s = t,
                None => {
                    // An invalid tick was reported; E0204 says why for the zero case.
                    if let Some(ast::Field { value, .. }) =
                        cell_fields.iter().find(|f| f.name.name == "tick")
                    {
                        self.tick_problem(value);
                    }
                }
            }
        }
        cf.get("clearance").and_then(FieldVal::num).unwrap_or(0.020)
    }

    fn tick_problem(&mut self, value: &ast::Value) {
        if let ast::ValueKind::Quantity(n, _) = &value.kind {
            if n.value <= 0.0 {
                // Replace the generic sign error by the specific one.
                self.diags.retain(|d| {
                    !(d.code == Code::E0203
                        && d.primary.as_ref().is_some_and(|p| p.span == value.span))
                });
                self.diags.push(
                    Diagnostic::new(Code::E0204, "`tick` must be a positive duration")
                        .primary(value.span, if n.value < 0.0 { "this is negative" } else { "this is zero" })
                        .help("the tick is the time resolution of both back ends, e.g. `tick = 100 ms;`"),
                );
            }
        }
    }

    /// The obstacles, each with its `center` and `size` (E0111 without them).
    pub(super) fn obstacles(&mut self, obstacles: &[&ast::ObstacleDecl]) -> Vec<Obstacle> {
        let mut model_obstacles = Vec::new();
        for o in obstacles {
            let what = format!("obstacle `{}`", o.name.name);
            let f = fields::eval(&o.fields, &what, fields::OBSTACLE, self.diags);
            let mut missing = Vec::new();
            let mesh_file = f.get("mesh").map(|m| (m.str(), m.span));
            let needs: &[&str] = if mesh_file.is_some() {
                &["center"]
            } else {
                &["center", "size"]
            };
            for &need in needs {
                if !f.contains_key(need) {
                    missing.push(need);
                }
            }
            if !missing.is_empty() {
                let list = missing
                    .iter()
                    .map(|m| format!("`{m}`"))
                    .collect::<Vec<_>>()
                    .join(" and ");
                self.diags.push(
                    Diagnostic::new(Code::E0111, format!("{what} has no {list}"))
                        .primary(o.name.span, format!("missing {list}"))
                        .help("an obstacle is a box: give its `center = (x, y, z) m;` and `size = (dx, dy, dz) m;`"),
                );
                continue;
            }
            if let Some((file, span)) = mesh_file {
                let (Some(file), Some(center)) = (file, f["center"].vec3()) else {
                    continue;
                };
                if let Some(mesh) = self.obstacle_mesh(file, span, center) {
                    let bb = mesh.trimesh().local_aabb();
                    let (c, s) = (bb.center(), bb.extents());
                    model_obstacles.push(Obstacle {
                        name: o.name.name.clone(),
                        span: o.name.span,
                        center: [c.x.into(), c.y.into(), c.z.into()],
                        size: [s.x.into(), s.y.into(), s.z.into()],
                        mesh: Some(mesh),
                    });
                }
            } else if let (Some(center), Some(size)) = (f["center"].vec3(), f["size"].vec3()) {
                model_obstacles.push(Obstacle {
                    name: o.name.name.clone(),
                    span: o.name.span,
                    center,
                    size,
                    mesh: None,
                });
            }
        }
        model_obstacles
    }

    /// W0602 when the cell declares no robots or no tasks.
    pub(super) fn nothing_to_schedule(
        &mut self,
        c: &ast::CellDecl,
        no_robots: bool,
        no_tasks: bool,
    ) {
        if no_robots || no_tasks {
            let what = match (no_robots, no_tasks) {
                (true, true) => "no robots and no tasks",
                (true, false) => "no robots",
                _ => "no tasks",
            };
            self.diags.push(
                Diagnostic::new(
                    Code::W0602,
                    format!("cell `{}` declares {what}", c.name.name),
                )
                .primary(c.name.span, "nothing to schedule"),
            );
        }
    }
}
