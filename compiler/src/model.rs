//! The checked model: the compiler's intermediate form that every later stage
//! (geometry, PRISM, the runtime automaton) consumes.
//!
//! Invariants, established by `crate::check` and relied on everywhere after it:
//! - names are resolved to indices (`RobotId`, `TaskId`), unique within their sort;
//! - every duration is in whole ticks (`ceil(value / tick)`), every length in metres,
//!   every speed in metres per second, every probability in [0, 1];
//! - kinds are merged into their robots;
//! - `reach` of each robot is sorted and duplicate-free, and every task is in some
//!   robot's reach;
//! - `Task::duration_ticks[r]` is `Some` exactly when robot `r` reaches the task;
//! - the `after` relation is acyclic (so `topo_order` exists).

use crate::source::{FileId, Span};

pub type RobotId = usize;
pub type TaskId = usize;
pub type Vec3 = [f64; 3];

/// The distance between two points, in metres.
pub fn dist(a: Vec3, b: Vec3) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// A location of a robot: its home, or one of the tasks it can reach.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Loc {
    Home,
    Task(TaskId),
}

#[derive(Clone, Debug, PartialEq)]
pub struct Cell {
    pub name: String,
    pub file: FileId,
    pub span: Span,
    pub tick_s: f64,
    pub clearance_m: f64,
    pub robots: Vec<Robot>,
    pub tasks: Vec<Task>,
    pub obstacles: Vec<Obstacle>,
    pub conflicts: Vec<DeclaredConflict>,
    pub moves: Vec<DeclaredMove>,
    pub properties: Vec<Property>,
    /// Tasks in an order where every task comes after all of its `after` tasks.
    pub topo_order: Vec<TaskId>,
}

/// How a robot's reach set came about.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ReachSource {
    /// Written as `reach = {…}` (on the robot or its kind), at this span.
    Explicit(Span),
    /// Derived from `reach_radius` around `base`.
    Radius,
    /// Neither: the robot reaches nothing.
    None,
    /// A URDF robot without `reach`: every positioned task that inverse kinematics
    /// reaches, within the joint limits and clear of the obstacles.
    Kinematics,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Robot {
    pub name: String,
    pub span: Span,
    pub kind: Option<String>,
    pub base: Option<Vec3>,
    pub home: Option<Vec3>,
    /// Where `home` was written (the robot or its kind), for diagnostics.
    pub home_span: Option<Span>,
    pub reach: Vec<TaskId>,
    pub reach_source: ReachSource,
    pub reach_radius_m: Option<f64>,
    pub speed_mps: Option<f64>,
    pub arm_radius_m: f64,
    pub shoulder_m: f64,
    pub move_time_ticks: Option<u32>,
    pub duration_ticks: Option<u32>,
    pub interrupt: f64,
    pub repair_ticks: u32,
    /// LANGUAGE.md: a robot uses geometry when it has `base`, `home` and `speed` and
    /// every task in its reach has a position.
    pub uses_geometry: bool,
    /// cellc's `urdf` field: the robot's URDF model, placed (None: the capsule model).
    pub urdf: Option<UrdfRobot>,
}

/// A robot's URDF model as the cell places it.
#[derive(Clone, Debug)]
pub struct UrdfRobot {
    /// The file as written in the cell.
    pub file: String,
    /// Where the `urdf` field's value was written.
    pub span: Span,
    pub placed: crate::kinematics::Placed,
    /// `base_yaw`, radians.
    pub yaw: f64,
    /// `tool`: the tool point in the flange frame, metres.
    pub tool: Vec3,
    /// `joint_speed`: the share of the URDF velocity limits the robot moves at.
    pub joint_speed: f64,
}

impl PartialEq for UrdfRobot {
    fn eq(&self, o: &UrdfRobot) -> bool {
        self.file == o.file
            && self.span == o.span
            && self.yaw == o.yaw
            && self.tool == o.tool
            && self.joint_speed == o.joint_speed
            && self.placed.model.flange == o.placed.model.flange
    }
}

impl Robot {
    pub fn reaches(&self, t: TaskId) -> bool {
        self.reach.binary_search(&t).is_ok()
    }

    /// The robot's locations: home first, then its reach set in order.
    pub fn locations(&self) -> impl Iterator<Item = Loc> + '_ {
        std::iter::once(Loc::Home).chain(self.reach.iter().map(|&t| Loc::Task(t)))
    }

    /// The shoulder point, `base + (0, 0, shoulder)`, where geometry is known.
    pub fn shoulder_point(&self) -> Option<Vec3> {
        self.base.map(|b| [b[0], b[1], b[2] + self.shoulder_m])
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Task {
    pub name: String,
    pub span: Span,
    pub pos: Option<Vec3>,
    pub pos_span: Option<Span>,
    /// cellc's `normal`: the tool's approach direction at the task (unit; straight
    /// down, `(0, 0, -1)`, by default). Only URDF robots use it.
    pub normal: Vec3,
    pub after: Vec<TaskId>,
    /// Duration per robot, `Some` exactly for the robots that reach the task.
    pub duration_ticks: Vec<Option<u32>>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Obstacle {
    pub name: String,
    pub span: Span,
    pub center: Vec3,
    pub size: Vec3,
    /// cellc's `mesh`: an STL mesh whose origin is put at the declared `center`;
    /// `center` and `size` above are then its bounding box, which the capsule model
    /// plans around.
    pub mesh: Option<ObstacleMesh>,
}

/// A mesh obstacle: its triangles in the cell frame.
#[derive(Clone, Debug)]
pub struct ObstacleMesh {
    pub file: String,
    /// A parry `TriMesh` (made by `SharedShape::trimesh`, so that its trait object is
    /// compiled in parry).
    pub mesh: parry3d::shape::SharedShape,
    /// SHA-256 of the file's bytes (the geometry cache's key for it).
    pub digest: [u8; 32],
}

impl ObstacleMesh {
    pub fn trimesh(&self) -> &parry3d::shape::TriMesh {
        self.mesh
            .as_trimesh()
            .expect("an obstacle mesh is a TriMesh")
    }
}

impl PartialEq for ObstacleMesh {
    fn eq(&self, o: &ObstacleMesh) -> bool {
        self.file == o.file && self.trimesh().vertices() == o.trimesh().vertices()
    }
}

/// `conflict R00.t11 <-> R02.t0;`
#[derive(Clone, Debug, PartialEq)]
pub struct DeclaredConflict {
    pub a: (RobotId, TaskId),
    pub b: (RobotId, TaskId),
    pub span: Span,
}

/// One direction of a `move` declaration.
#[derive(Clone, Debug, PartialEq)]
pub struct DeclaredMove {
    pub robot: RobotId,
    pub from: Loc,
    pub to: Loc,
    pub ticks: u32,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Property {
    pub name: String,
    pub span: Span,
    /// The query as written in the source, for reports.
    pub text: String,
    pub query: Query,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cmp {
    Ge,
    Gt,
    Le,
    Lt,
}

impl Cmp {
    pub fn text(self) -> &'static str {
        match self {
            Cmp::Ge => ">=",
            Cmp::Gt => ">",
            Cmp::Le => "<=",
            Cmp::Lt => "<",
        }
    }

    pub fn holds(self, value: f64, bound: f64) -> bool {
        match self {
            Cmp::Ge => value >= bound,
            Cmp::Gt => value > bound,
            Cmp::Le => value <= bound,
            Cmp::Lt => value < bound,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum Query {
    /// `P >= p [ path ]`
    ProbBound(Cmp, f64, Path),
    /// `P =? [ path ]`
    Prob(Path),
    /// `R =? [ F state ]`: expected time in seconds until `state`.
    Reward(StateExpr),
}

#[derive(Clone, Debug, PartialEq)]
pub enum Path {
    /// `F state`, or `F <= bound state` with the bound in whole ticks (rounded down:
    /// the state must hold within that much time).
    Eventually(Option<TimeBound>, StateExpr),
    Globally(StateExpr),
    GloballyEventually(StateExpr),
    EventuallyGlobally(StateExpr),
    Until(StateExpr, StateExpr),
    Next(StateExpr),
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimeBound {
    pub seconds: f64,
    pub ticks: u32,
}

#[derive(Clone, Debug, PartialEq)]
pub enum StateExpr {
    True,
    False,
    CycleCompleted,
    Collision,
    Done(TaskId),
    Interrupted(RobotId),
    Idle(RobotId),
    Busy(RobotId),
    At(RobotId, Loc),
    Not(Box<StateExpr>),
    And(Box<StateExpr>, Box<StateExpr>),
    Or(Box<StateExpr>, Box<StateExpr>),
}

impl Cell {
    pub fn robot_index(&self, name: &str) -> Option<RobotId> {
        self.robots.iter().position(|r| r.name == name)
    }

    pub fn task_index(&self, name: &str) -> Option<TaskId> {
        self.tasks.iter().position(|t| t.name == name)
    }

    pub fn loc_name(&self, loc: Loc) -> &str {
        match loc {
            Loc::Home => "home",
            Loc::Task(t) => &self.tasks[t].name,
        }
    }

    /// The declared move time for one direction, if any.
    pub fn declared_move(&self, robot: RobotId, from: Loc, to: Loc) -> Option<&DeclaredMove> {
        self.moves
            .iter()
            .find(|m| m.robot == robot && m.from == from && m.to == to)
    }

    /// Seconds in `ticks` ticks.
    pub fn seconds(&self, ticks: u64) -> f64 {
        ticks as f64 * self.tick_s
    }
}
