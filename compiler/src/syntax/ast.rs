//! The syntax tree, exactly as written: every node carries its source span.
//! Names are not resolved here and values carry their units as written; the checker
//! (`crate::check`) turns this into the checked model.

use crate::source::Span;

#[derive(Clone, Debug, PartialEq)]
pub struct Ident {
    pub name: String,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct File {
    pub imports: Vec<Import>,
    pub body: Body,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Body {
    Cell(CellDecl),
    /// A library: only kind declarations (possibly none).
    Kinds(Vec<KindDecl>),
}

#[derive(Clone, Debug, PartialEq)]
pub struct Import {
    pub target: ImportTarget,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub enum ImportTarget {
    /// `import std.robots;`
    Path(Vec<Ident>),
    /// `import "file.cell";`
    File(String, Span),
}

#[derive(Clone, Debug, PartialEq)]
pub struct CellDecl {
    pub name: Ident,
    pub items: Vec<Item>,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Item {
    Field(Field),
    Kind(KindDecl),
    Robot(RobotDecl),
    Task(TaskDecl),
    Obstacle(ObstacleDecl),
    Conflict(ConflictDecl),
    Move(MoveDecl),
    Property(PropertyDecl),
}

#[derive(Clone, Debug, PartialEq)]
pub struct Field {
    pub name: Ident,
    pub value: Value,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Value {
    pub kind: ValueKind,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub enum ValueKind {
    Quantity(Number, Option<Unit>),
    Vector([Number; 3], Option<Unit>),
    Set(Vec<Ident>),
    Name(Ident),
    Bool(bool),
    /// `"path/to/file"`: a file name (cellc's `urdf` and `mesh` fields).
    Str(String),
}

/// A number as written (sign included).
#[derive(Clone, Debug, PartialEq)]
pub struct Number {
    pub value: f64,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Unit {
    pub kind: UnitKind,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub enum UnitKind {
    Name(Ident),
    Per(Ident, Ident),
    Percent,
}

impl Unit {
    pub fn text(&self) -> String {
        match &self.kind {
            UnitKind::Name(a) => a.name.clone(),
            UnitKind::Per(a, b) => format!("{}/{}", a.name, b.name),
            UnitKind::Percent => "%".into(),
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct KindDecl {
    pub name: Ident,
    pub fields: Vec<Field>,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct RobotDecl {
    pub name: Ident,
    pub kind: Option<Ident>,
    pub fields: Vec<Field>,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct TaskDecl {
    pub name: Ident,
    /// The position after `at`.
    pub at: Option<Value>,
    pub fields: Vec<Field>,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct ObstacleDecl {
    pub name: Ident,
    pub fields: Vec<Field>,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct ConflictDecl {
    pub a: (Ident, Ident),
    pub b: (Ident, Ident),
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct MoveDecl {
    pub robot: Ident,
    pub from: Ident,
    pub to: Ident,
    /// `<->`: both directions.
    pub both: bool,
    pub value: Value,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct PropertyDecl {
    pub name: Ident,
    pub query: Query,
    pub span: Span,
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
}

#[derive(Clone, Debug, PartialEq)]
pub enum QueryKind {
    /// `P >= 0.98 [ path ]`
    ProbBound(Cmp, Number, Path),
    /// `P =? [ path ]`
    Prob(Path),
    /// `R =? [ F state ]`
    Reward(State),
}

#[derive(Clone, Debug, PartialEq)]
pub struct Query {
    pub kind: QueryKind,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Path {
    /// `F state`, or `F <= 30 s state`.
    Eventually(Option<(Number, Unit)>, State),
    Globally(State),
    GloballyEventually(State),
    EventuallyGlobally(State),
    Until(State, State),
    Next(State),
}

#[derive(Clone, Debug, PartialEq)]
pub struct State {
    pub kind: StateKind,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub enum StateKind {
    True,
    False,
    /// `cycle_completed`, `collision`.
    Atom(Ident),
    /// `done(t)`, `interrupted(R)`, `idle(R)`, `busy(R)`.
    Call(Ident, Ident),
    /// `at(R, loc)`.
    At(Ident, Ident),
    Not(Box<State>),
    And(Box<State>, Box<State>),
    Or(Box<State>, Box<State>),
}
