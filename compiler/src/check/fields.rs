//! The fields each declaration may set, and their evaluation into SI values.

use std::collections::BTreeMap;

use super::units::{self, Dim};
use crate::diagnostics::{Code, Diagnostic, did_you_mean};
use crate::model::Vec3;
use crate::source::Span;
use crate::syntax::ast::{Field, Ident};

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Ty {
    /// A duration; `true` when it must be positive (else zero is allowed).
    Duration(bool),
    /// A non-negative length.
    Length,
    /// A positive speed.
    Speed,
    Probability,
    Position,
    /// A vector of positive lengths.
    Size,
    TaskSet,
    /// A file name, as a string (`urdf`, `mesh`).
    File,
    /// A name (`flange`: a URDF link).
    Name,
    /// An angle (`base_yaw`).
    Angle,
    /// A direction: a bare vector, not zero, normalised (`normal`).
    Direction,
}

pub type Defs = &'static [(&'static str, Ty, &'static str)];

pub const CELL: Defs = &[
    (
        "tick",
        Ty::Duration(true),
        "time resolution of both back ends",
    ),
    ("clearance", Ty::Length, "minimum distance between two arms"),
];

pub const ROBOT: Defs = &[
    ("base", Ty::Position, "where the robot stands"),
    ("home", Ty::Position, "the tool's home position"),
    ("reach", Ty::TaskSet, "tasks this robot can do"),
    (
        "reach_radius",
        Ty::Length,
        "derive `reach`: tasks within this distance of `base`",
    ),
    ("speed", Ty::Speed, "tool speed along its path"),
    ("arm_radius", Ty::Length, "radius of the arm capsule"),
    (
        "shoulder",
        Ty::Length,
        "height of the shoulder above `base`",
    ),
    (
        "move_time",
        Ty::Duration(true),
        "move time where no geometry or `move` gives one",
    ),
    ("duration", Ty::Duration(false), "default task duration"),
    (
        "interrupt",
        Ty::Probability,
        "chance of an interruption on arriving at a task",
    ),
    (
        "repair",
        Ty::Duration(false),
        "time at home to repair after an interruption",
    ),
    ("urdf", Ty::File, "the robot's URDF model (opt-in)"),
    ("flange", Ty::Name, "the URDF link that carries the tool"),
    ("tool", Ty::Position, "the tool point, in the flange frame"),
    ("base_yaw", Ty::Angle, "the robot's turn about the vertical"),
    (
        "joint_speed",
        Ty::Probability,
        "share of the URDF joint speed limits",
    ),
];

pub const TASK: Defs = &[
    ("pos", Ty::Position, "the task's tool position"),
    ("duration", Ty::Duration(false), "how long the task takes"),
    ("after", Ty::TaskSet, "tasks that must be done first"),
    ("normal", Ty::Direction, "the tool's approach direction"),
];

pub const OBSTACLE: Defs = &[
    ("center", Ty::Position, "centre of the box"),
    ("size", Ty::Size, "edge lengths of the box"),
    ("mesh", Ty::File, "an STL mesh placed at `center`"),
];

#[derive(Clone, Debug)]
pub enum Val<'a> {
    /// A scalar in SI units (seconds, metres, metres per second, or a probability).
    Num(f64),
    Vec3(Vec3),
    Set(&'a [Ident]),
    Str(&'a str),
    Name(&'a Ident),
}

#[derive(Clone, Debug)]
pub struct FieldVal<'a> {
    /// `None` when the value was invalid (already reported): the field counts as set,
    /// so that no follow-up error claims it is missing.
    pub val: Option<Val<'a>>,
    /// The span of the value.
    pub span: Span,
}

pub type FieldMap<'a> = BTreeMap<&'static str, FieldVal<'a>>;

/// Check the fields of one declaration: unknown (E0105) and duplicate (E0109) names,
/// types and ranges; returns the evaluated fields.
pub fn eval<'a>(
    fields: &'a [Field],
    what: &str,
    defs: Defs,
    diags: &mut Vec<Diagnostic>,
) -> FieldMap<'a> {
    let mut map: FieldMap<'a> = BTreeMap::new();
    let mut first: BTreeMap<&str, Span> = BTreeMap::new();
    for f in fields {
        let Some(&(name, ty, _)) = defs.iter().find(|(n, _, _)| *n == f.name.name) else {
            let mut d = Diagnostic::new(
                Code::E0105,
                format!("unknown field `{}` in {what}", f.name.name),
            )
            .primary(f.name.span, "unknown field");
            d = match did_you_mean(&f.name.name, defs.iter().map(|(n, _, _)| *n)) {
                Some(s) => d.help(format!("did you mean `{s}`?")),
                None => d.help(format!(
                    "the fields here are: {}",
                    defs.iter()
                        .map(|(n, _, _)| format!("`{n}`"))
                        .collect::<Vec<_>>()
                        .join(", ")
                )),
            };
            diags.push(d);
            continue;
        };
        if let Some(prev) = first.get(name) {
            diags.push(
                Diagnostic::new(
                    Code::E0109,
                    format!("field `{name}` is set twice in {what}"),
                )
                .primary(f.name.span, "set again here")
                .secondary(*prev, "first set here")
                .help("keep one of them"),
            );
            continue;
        }
        first.insert(name, f.name.span);
        let val = eval_value(&f.value, name, ty, diags);
        map.insert(
            name,
            FieldVal {
                val,
                span: f.value.span,
            },
        );
    }
    map
}

pub fn eval_value<'a>(
    v: &'a crate::syntax::ast::Value,
    name: &str,
    ty: Ty,
    diags: &mut Vec<Diagnostic>,
) -> Option<Val<'a>> {
    // A field name is quoted as code; a description ("the move time") is not.
    let what = if name.contains(' ') {
        name.to_string()
    } else {
        format!("`{name}`")
    };
    match ty {
        Ty::Duration(positive) => {
            let x = units::quantity(v, Dim::Duration, diags)?;
            units::require_sign(x, positive, &what, v.span, diags).then_some(Val::Num(x))
        }
        Ty::Length => {
            let x = units::quantity(v, Dim::Length, diags)?;
            units::require_sign(x, false, &what, v.span, diags).then_some(Val::Num(x))
        }
        Ty::Speed => {
            let x = units::quantity(v, Dim::Speed, diags)?;
            units::require_sign(x, true, &what, v.span, diags).then_some(Val::Num(x))
        }
        Ty::Probability => {
            let x = units::quantity(v, Dim::Probability, diags)?;
            units::require_probability(x, v.span, diags).then_some(Val::Num(x))
        }
        Ty::Position => units::length_vector(v, diags).map(Val::Vec3),
        Ty::Size => {
            let s = units::length_vector(v, diags)?;
            let ok = s
                .iter()
                .all(|&x| units::require_sign(x, true, "every edge of `size`", v.span, diags));
            ok.then_some(Val::Vec3(s))
        }
        Ty::TaskSet => units::name_set(v, diags).map(Val::Set),
        Ty::File => match &v.kind {
            crate::syntax::ast::ValueKind::Str(s) if !s.is_empty() => Some(Val::Str(s)),
            _ => {
                diags.push(units::wrong_type(
                    v,
                    "a file name in quotes",
                    Some(format!("e.g. {what} = \"robots/irb6640.urdf\";")),
                ));
                None
            }
        },
        Ty::Name => match &v.kind {
            crate::syntax::ast::ValueKind::Name(i) => Some(Val::Name(i)),
            _ => {
                diags.push(units::wrong_type(
                    v,
                    "a link name",
                    Some("e.g. `flange = tool0;`".into()),
                ));
                None
            }
        },
        Ty::Angle => units::quantity(v, Dim::Angle, diags).map(Val::Num),
        Ty::Direction => units::direction(v, diags).map(Val::Vec3),
    }
}

impl<'a> FieldVal<'a> {
    pub fn num(&self) -> Option<f64> {
        match self.val {
            Some(Val::Num(x)) => Some(x),
            _ => None,
        }
    }

    pub fn vec3(&self) -> Option<Vec3> {
        match self.val {
            Some(Val::Vec3(v)) => Some(v),
            _ => None,
        }
    }

    pub fn str(&self) -> Option<&'a str> {
        match self.val {
            Some(Val::Str(s)) => Some(s),
            _ => None,
        }
    }

    pub fn name(&self) -> Option<&'a Ident> {
        match self.val {
            Some(Val::Name(i)) => Some(i),
            _ => None,
        }
    }

    pub fn set(&self) -> Option<&'a [Ident]> {
        match self.val {
            Some(Val::Set(s)) => Some(s),
            _ => None,
        }
    }
}
