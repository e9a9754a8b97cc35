//! Values with units: dimensions, the units the language knows, conversion to SI, the
//! checks of a value's sign and range, and seconds to ticks. It uses nothing else of
//! the checker, so that the later stages (geometry's move times, the editor's hovers,
//! the command line's durations) take their units from here without the checker.

use crate::diagnostics::{Code, Diagnostic, did_you_mean};
use crate::model::Vec3;
use crate::source::Span;
use crate::syntax::ast::{Ident, Number, Unit, UnitKind, Value, ValueKind};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dim {
    Duration,
    Length,
    Speed,
    Probability,
    /// An angle (cellc's `base_yaw`): `deg` or `rad`, in radians.
    Angle,
}

impl Dim {
    pub fn noun(self) -> &'static str {
        match self {
            Dim::Duration => "a duration",
            Dim::Length => "a length",
            Dim::Speed => "a speed",
            Dim::Probability => "a probability",
            Dim::Angle => "an angle",
        }
    }

    fn example(self) -> &'static str {
        match self {
            Dim::Duration => "`1.5 s` or `200 ms`",
            Dim::Length => "`50 mm` or `1.2 m`",
            Dim::Speed => "`1.2 m/s` or `500 mm/s`",
            Dim::Probability => "`0.0125` or `1.25 %`",
            Dim::Angle => "`90 deg` or `1.57 rad`",
        }
    }
}

/// Every unit the language knows: text, dimension, factor to SI (s, m, m/s, 1).
pub const UNITS: &[(&str, Dim, f64)] = &[
    ("ms", Dim::Duration, 1e-3),
    ("s", Dim::Duration, 1.0),
    ("min", Dim::Duration, 60.0),
    ("h", Dim::Duration, 3600.0),
    ("mm", Dim::Length, 1e-3),
    ("cm", Dim::Length, 1e-2),
    ("m", Dim::Length, 1.0),
    ("mm/s", Dim::Speed, 1e-3),
    ("cm/s", Dim::Speed, 1e-2),
    ("m/s", Dim::Speed, 1.0),
    ("%", Dim::Probability, 1e-2),
    ("deg", Dim::Angle, std::f64::consts::PI / 180.0),
    ("rad", Dim::Angle, 1.0),
];

/// Look a unit up; an unknown one is reported (E0106).
pub fn unit(u: &Unit, diags: &mut Vec<Diagnostic>) -> Option<(Dim, f64)> {
    let text = u.text();
    if let Some((_, d, f)) = UNITS.iter().find(|(n, _, _)| *n == text) {
        return Some((*d, *f));
    }
    let mut d = Diagnostic::new(Code::E0106, format!("unknown unit `{text}`"))
        .primary(u.span, "not a unit of the cell language");
    if let Some(s) = did_you_mean(&text, UNITS.iter().map(|(n, _, _)| *n)) {
        d = d.help(format!("did you mean `{s}`?"));
    } else if let UnitKind::Per(..) = u.kind {
        d = d.help("speeds are written `mm/s`, `cm/s` or `m/s`");
    } else {
        d = d.help("durations: ms, s, min, h; lengths: mm, cm, m; speeds: mm/s, cm/s, m/s; probabilities: %");
    }
    diags.push(d);
    None
}

/// What kind of value is written, for "expected X, found Y" messages.
pub fn describe(v: &Value) -> String {
    match &v.kind {
        ValueKind::Quantity(_, None) => "a plain number".into(),
        ValueKind::Quantity(_, Some(u)) => match UNITS.iter().find(|(n, _, _)| *n == u.text()) {
            Some((_, d, _)) => format!("{} (`{}`)", d.noun(), u.text()),
            None => format!("a number with unit `{}`", u.text()),
        },
        ValueKind::Vector(..) => "a vector `(x, y, z)`".into(),
        ValueKind::Set(_) => "a set `{…}`".into(),
        ValueKind::Name(i) => format!("the name `{}`", i.name),
        ValueKind::Bool(b) => format!("`{b}`"),
        ValueKind::Str(_) => "a string".into(),
    }
}

pub fn wrong_type(v: &Value, expected: &str, help: Option<String>) -> Diagnostic {
    let mut d = Diagnostic::new(
        Code::E0201,
        format!("expected {expected}, found {}", describe(v)),
    )
    .primary(v.span, format!("expected {expected}"));
    if let Some(h) = help {
        d = d.help(h);
    }
    d
}

fn finite(n: &Number, diags: &mut Vec<Diagnostic>) -> Option<f64> {
    if n.value.is_finite() {
        Some(n.value)
    } else {
        diags.push(
            Diagnostic::new(Code::E0005, "number too large")
                .primary(n.span, "this overflows a 64-bit float"),
        );
        None
    }
}

/// A scalar of the given dimension, in SI units.
pub fn quantity(v: &Value, dim: Dim, diags: &mut Vec<Diagnostic>) -> Option<f64> {
    match &v.kind {
        ValueKind::Quantity(n, None) => {
            if dim == Dim::Probability {
                finite(n, diags)
            } else {
                let n = finite(n, diags)?;
                diags.push(wrong_type(
                    v,
                    dim.noun(),
                    Some(format!("add a unit, e.g. {}", dim.example())),
                ));
                let _ = n;
                None
            }
        }
        ValueKind::Quantity(n, Some(u)) => {
            let (d, factor) = unit(u, diags)?;
            let x = finite(n, diags)?;
            if d != dim {
                diags.push(
                    Diagnostic::new(
                        Code::E0201,
                        format!(
                            "expected {}, found {} (`{}`)",
                            dim.noun(),
                            d.noun(),
                            u.text()
                        ),
                    )
                    .primary(u.span, format!("this unit makes {}", d.noun()))
                    .help(format!(
                        "write {}, e.g. {}",
                        dim.noun(),
                        dim.example()
                    )),
                );
                return None;
            }
            Some(x * factor)
        }
        _ => {
            diags.push(wrong_type(
                v,
                dim.noun(),
                Some(format!("e.g. {}", dim.example())),
            ));
            None
        }
    }
}

/// A vector of lengths `(x, y, z) m`, in metres.
pub fn length_vector(v: &Value, diags: &mut Vec<Diagnostic>) -> Option<Vec3> {
    match &v.kind {
        ValueKind::Vector(xs, u) => {
            let factor = match u {
                None => {
                    diags.push(
                        wrong_type(
                            v,
                            "a position in metres",
                            Some(
                                "add a length unit after the vector, e.g. `(0.3, -0.6, 0.9) m`"
                                    .into(),
                            ),
                        )
                        .note("a vector's unit applies to all three coordinates"),
                    );
                    return None;
                }
                Some(u) => {
                    let (d, f) = unit(u, diags)?;
                    if d != Dim::Length {
                        diags.push(
                            Diagnostic::new(
                                Code::E0201,
                                format!(
                                    "expected a length vector, found {} (`{}`)",
                                    d.noun(),
                                    u.text()
                                ),
                            )
                            .primary(u.span, format!("this unit makes {}", d.noun()))
                            .help("positions and sizes take `mm`, `cm` or `m`"),
                        );
                        return None;
                    }
                    f
                }
            };
            let mut out = [0.0; 3];
            for (o, x) in out.iter_mut().zip(xs) {
                *o = finite(x, diags)? * factor;
            }
            Some(out)
        }
        _ => {
            diags.push(wrong_type(
                v,
                "a position `(x, y, z) m`",
                Some("e.g. `(0.3, -0.6, 0.9) m`".into()),
            ));
            None
        }
    }
}

/// A set of names `{a, b}`.
/// A direction: a bare vector `(x, y, z)` (no unit), not zero; returned normalised.
pub fn direction(v: &Value, diags: &mut Vec<Diagnostic>) -> Option<Vec3> {
    let ValueKind::Vector(xs, None) = &v.kind else {
        diags.push(wrong_type(
            v,
            "a direction `(x, y, z)` without a unit",
            Some("e.g. `normal = (0, 0, -1);` for straight down".into()),
        ));
        return None;
    };
    let mut out = [0.0; 3];
    for (o, x) in out.iter_mut().zip(xs) {
        *o = finite(x, diags)?;
    }
    let n = (out[0] * out[0] + out[1] * out[1] + out[2] * out[2]).sqrt();
    if n < 1e-9 {
        diags.push(
            Diagnostic::new(Code::E0203, "a direction must not be zero")
                .primary(v.span, "this vector has no direction")
                .help("e.g. `(0, 0, -1)` points straight down"),
        );
        return None;
    }
    Some([out[0] / n, out[1] / n, out[2] / n])
}

pub fn name_set<'a>(v: &'a Value, diags: &mut Vec<Diagnostic>) -> Option<&'a [Ident]> {
    match &v.kind {
        ValueKind::Set(s) => Some(s),
        ValueKind::Name(i) => {
            diags.push(wrong_type(
                v,
                "a set of tasks",
                Some(format!("write `{{{}}}`", i.name)),
            ));
            None
        }
        _ => {
            diags.push(wrong_type(
                v,
                "a set of tasks `{…}`",
                Some("e.g. `{t0, t1}`".into()),
            ));
            None
        }
    }
}

/// Require `x > 0` (positive) or `x >= 0`.
pub fn require_sign(
    x: f64,
    positive: bool,
    what: &str,
    span: Span,
    diags: &mut Vec<Diagnostic>,
) -> bool {
    let ok = if positive { x > 0.0 } else { x >= 0.0 };
    if !ok {
        let need = if positive {
            "positive"
        } else {
            "zero or positive"
        };
        diags.push(
            Diagnostic::new(Code::E0203, format!("{what} must be {need}")).primary(
                span,
                if x < 0.0 {
                    "this is negative"
                } else {
                    "this is zero"
                },
            ),
        );
    }
    ok
}

/// A probability in [0, 1].
pub fn require_probability(x: f64, span: Span, diags: &mut Vec<Diagnostic>) -> bool {
    let ok = (0.0..=1.0).contains(&x);
    if !ok {
        diags.push(
            Diagnostic::new(Code::E0202, format!("probability {x} is outside [0, 1]"))
                .primary(span, "a probability lies between 0 and 1")
                .help("write it as a bare number such as `0.0125`, or as a percentage such as `1.25 %`"),
        );
    }
    ok
}

/// The longest single time, in ticks, that the cell may hold, and the longest cycle
/// bound: the runtime's own limit ([`cell_runtime::model::spec::MAX_TICKS`]).
pub const MAX_TICKS: u32 = cell_runtime::model::spec::MAX_TICKS;

/// Convert seconds to whole ticks, rounding up. Returns the ticks and whether it
/// rounded (a value within a relative 1e-9 of a whole number of ticks is taken as exact,
/// so that `1.5 s / 100 ms` is 15 despite floating point).
pub fn ticks(seconds: f64, tick_s: f64) -> (u32, bool) {
    let ratio = seconds / tick_s;
    let nearest = ratio.round();
    if (ratio - nearest).abs() <= 1e-9 * nearest.abs().max(1.0) {
        (nearest.clamp(0.0, u32::MAX as f64) as u32, false)
    } else {
        (ratio.ceil().clamp(0.0, u32::MAX as f64) as u32, true)
    }
}
