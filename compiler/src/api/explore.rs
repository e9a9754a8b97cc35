//! Exact analysis by explicit state-space exploration, and the exact value of every
//! property of the cell over one cycle (the in-house twin of Storm: `P =?` as the
//! minimum and maximum over schedulers and under the random scheduler, `P >= p`
//! decided for every scheduler, `R =?` likewise; see [`cell_runtime::analysis::exact`]): what
//! `cellc explore` and Python's `Cell.explore` report.

use serde::Serialize;

use crate::lower::props::{RtQuery, query};
use crate::model::{Cmp, Query};

/// The exact answer to one property.
#[derive(Serialize, Clone, Debug, PartialEq)]
pub struct PropertyJson {
    pub name: String,
    pub query: String,
    /// Over all schedulers (probabilities; expected times in seconds, `null` when
    /// infinite or when there is no exact value, see `error`).
    pub min: Option<f64>,
    pub max: Option<f64>,
    /// Under the uniform random scheduler (the PRISM dtmc).
    pub random: Option<f64>,
    /// The guaranteed error of `min`, `max` and `random`: the true value lies within
    /// this much of the value, absolutely for a probability, as a fraction of the value
    /// for an expected time (docs/SEMANTICS.md); `null` when there is no value, or no
    /// bound was proved.
    pub min_error: Option<f64>,
    pub max_error: Option<f64>,
    pub random_error: Option<f64>,
    /// For `P ⋈ p`: whether the bound holds for every scheduler; `null` otherwise.
    pub holds: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// Whether `P ⋈ p` holds for every scheduler, given the least and greatest value.
fn holds_for_all(c: Cmp, p: f64, min: f64, max: f64) -> bool {
    match c {
        Cmp::Ge | Cmp::Gt => c.holds(min, p),
        Cmp::Le | Cmp::Lt => c.holds(max, p),
    }
}

/// The exact values of every property of `cell` on the explored `space`.
pub fn exact_properties(
    aut: &cell_runtime::Automaton,
    space: &cell_runtime::analysis::explore::StateSpace,
    cell: &crate::model::Cell,
    spec: &cell_runtime::model::spec::CellSpec,
) -> Vec<PropertyJson> {
    let ex = cell_runtime::analysis::exact::Exact::new(aut, space);
    cell.properties
        .iter()
        .map(|p| {
            let mut out = PropertyJson {
                name: p.name.clone(),
                query: p.text.split_whitespace().collect::<Vec<_>>().join(" "),
                min: None,
                max: None,
                random: None,
                min_error: None,
                max_error: None,
                random_error: None,
                holds: None,
                error: None,
            };
            let values = match query(spec, &p.query) {
                RtQuery::Bound(_, _, f) | RtQuery::Prob(f) => ex.probability_bounded(&f),
                RtQuery::Reward(t) => Ok(ex.expected_time_bounded(&t)),
            };
            match values {
                Ok(b) => {
                    let (v, e) = (b.values, b.error);
                    out.min_error = finite(v.min).and(finite(e.min));
                    out.max_error = finite(v.max).and(finite(e.max));
                    out.random_error = finite(v.random).and(finite(e.random));
                    out.min = finite(v.min);
                    out.max = finite(v.max);
                    out.random = finite(v.random);
                    if let Query::ProbBound(c, b, _) = &p.query {
                        out.holds = Some(holds_for_all(*c, *b, v.min, v.max));
                    }
                }
                Err(e) => out.error = Some(e.to_string()),
            }
            out
        })
        .collect()
}

/// The report of `cellc explore --json` (also the Python package's `Cell.explore()`).
#[derive(Serialize)]
pub struct ExploreJson {
    pub states: u64,
    pub transitions: u64,
    pub choices: u64,
    pub deadlocks: u64,
    pub optimal_cycle_s: Option<f64>,
    pub random_cycle_s: Option<f64>,
    pub max_collision_probability: f64,
    /// The guaranteed relative error of `optimal_cycle_s`: the true value lies in
    /// `[v, v * (1 + error)]`; `null` when no bound was proved (0 for an infinite time,
    /// decided by graph analysis).
    pub optimal_cycle_error: Option<f64>,
    /// The same for `random_cycle_s`.
    pub random_cycle_error: Option<f64>,
    /// The guaranteed absolute error of `max_collision_probability`: the true value
    /// lies in `[p, p + error]`.
    pub max_collision_probability_error: Option<f64>,
    pub explore_seconds: f64,
    pub solve_seconds: f64,
    pub model_bytes: u64,
    /// The exact value of every property of the cell (one cycle).
    pub properties: Vec<PropertyJson>,
    /// Whether value iteration converged everywhere (not in the JSON).
    #[serde(skip)]
    pub converged: bool,
}

/// Explore `aut` and solve it: the report of `cellc explore`, without properties.
pub fn analyse(
    aut: &cell_runtime::model::automaton::Automaton,
    max_states: usize,
) -> Result<ExploreJson, cell_runtime::analysis::explore::ExploreError> {
    analyse_with_properties(aut, max_states, None)
}

/// Explore `aut` and solve it, with the exact value of every property of `cell` (whose
/// runtime spec is `spec`) when given: the report of `cellc explore`.
pub fn analyse_with_properties(
    aut: &cell_runtime::model::automaton::Automaton,
    max_states: usize,
    cell: Option<(&crate::model::Cell, &cell_runtime::model::spec::CellSpec)>,
) -> Result<ExploreJson, cell_runtime::analysis::explore::ExploreError> {
    use cell_runtime::analysis::explore::{ExploreOptions, explore};
    let space = explore(aut, &ExploreOptions { max_states })?;
    let t0 = std::time::Instant::now();
    let optimal = space.min_expected_time();
    let random = space.random_expected_time();
    let collision = space.max_collision_probability();
    let properties = cell.map_or_else(Vec::new, |(cell, spec)| {
        exact_properties(aut, &space, cell, spec)
    });
    let solve_seconds = t0.elapsed().as_secs_f64();
    let st = *space.stats();
    Ok(ExploreJson {
        states: st.states,
        transitions: st.transitions,
        choices: st.choices,
        deadlocks: st.deadlocks,
        optimal_cycle_s: finite(optimal.initial_seconds()),
        random_cycle_s: finite(random.initial_seconds()),
        max_collision_probability: collision.initial(),
        optimal_cycle_error: finite(optimal.error()),
        random_cycle_error: finite(random.error()),
        max_collision_probability_error: finite(collision.error()),
        explore_seconds: st.seconds,
        solve_seconds,
        model_bytes: st.bytes,
        properties,
        converged: optimal.converged && random.converged,
    })
}

/// A finite number, or `None` for an infinite expectation (JSON has no infinity).
fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}
