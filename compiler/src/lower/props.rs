//! Lowering of the checked model's properties to the runtime's path and state formulas
//! ([`cell_runtime::sim::props`]). Robots and tasks keep their indices; `at(r, t)` becomes
//! robot `r`'s local location of `t` (its position in the reach set, after home), and a
//! time bound becomes its whole number of ticks.

use cell_runtime::model::spec::{CellSpec, HOME};
use cell_runtime::sim::props::{PathFormula, StateExpr as RtExpr};
use cell_runtime::sim::smc::Comparison;

use crate::model::{Cmp, Loc, Path, Query, StateExpr};

/// A property as the runtime checks it.
#[derive(Clone, Debug, PartialEq)]
pub enum RtQuery {
    /// `P ⋈ p [formula]`.
    Bound(Comparison, f64, PathFormula),
    /// `P =? [formula]`.
    Prob(PathFormula),
    /// `R =? [F target]`, in seconds.
    Reward(RtExpr),
}

pub fn comparison(c: Cmp) -> Comparison {
    match c {
        Cmp::Ge => Comparison::Ge,
        Cmp::Gt => Comparison::Gt,
        Cmp::Le => Comparison::Le,
        Cmp::Lt => Comparison::Lt,
    }
}

pub fn query(spec: &CellSpec, q: &Query) -> RtQuery {
    match q {
        Query::ProbBound(c, p, path) => {
            RtQuery::Bound(comparison(*c), *p, path_formula(spec, path))
        }
        Query::Prob(path) => RtQuery::Prob(path_formula(spec, path)),
        Query::Reward(e) => RtQuery::Reward(state(spec, e)),
    }
}

pub fn path_formula(spec: &CellSpec, p: &Path) -> PathFormula {
    match p {
        Path::Eventually(bound, e) => PathFormula::Until {
            left: RtExpr::True,
            right: state(spec, e),
            bound: bound.map(|b| u64::from(b.ticks)),
        },
        Path::Globally(e) => PathFormula::globally(state(spec, e)),
        Path::GloballyEventually(e) => PathFormula::GloballyEventually(state(spec, e)),
        Path::EventuallyGlobally(e) => PathFormula::EventuallyGlobally(state(spec, e)),
        Path::Until(a, b) => PathFormula::Until {
            left: state(spec, a),
            right: state(spec, b),
            bound: None,
        },
        Path::Next(e) => PathFormula::Next(state(spec, e)),
    }
}

pub fn state(spec: &CellSpec, e: &StateExpr) -> RtExpr {
    let b = |e: &StateExpr| Box::new(state(spec, e));
    match e {
        StateExpr::True => RtExpr::True,
        StateExpr::False => RtExpr::False,
        StateExpr::CycleCompleted => RtExpr::CycleCompleted,
        StateExpr::Collision => RtExpr::Collision,
        StateExpr::Done(t) => RtExpr::Done(*t),
        StateExpr::Interrupted(r) => RtExpr::Interrupted(*r),
        StateExpr::Idle(r) => RtExpr::Idle(*r),
        StateExpr::Busy(r) => RtExpr::Busy(*r),
        StateExpr::At(r, Loc::Home) => RtExpr::At(*r, HOME),
        // A robot is never at a task outside its reach.
        StateExpr::At(r, Loc::Task(t)) => match spec.robots.get(*r).and_then(|rs| rs.local(*t)) {
            Some(l) => RtExpr::At(*r, l),
            None => RtExpr::False,
        },
        StateExpr::Not(x) => RtExpr::Not(b(x)),
        StateExpr::And(x, y) => RtExpr::And(b(x), b(y)),
        StateExpr::Or(x, y) => RtExpr::Or(b(x), b(y)),
    }
}
