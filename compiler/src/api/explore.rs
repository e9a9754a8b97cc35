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
    /// On a cell too large to explore whole (`api::partial`): proved intervals
    /// `[lower, upper]` on `min`, `max` and `random` (`upper` `null` when unbounded),
    /// which are then `null`; `holds` is decided where the interval decides it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_interval: Option<[Option<f64>; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_interval: Option<[Option<f64>; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub random_interval: Option<[Option<f64>; 2]>,
}

impl PropertyJson {
    /// Property `p` with no value yet.
    pub fn of(p: &crate::model::Property) -> PropertyJson {
        PropertyJson {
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
            min_interval: None,
            max_interval: None,
            random_interval: None,
        }
    }
}

/// Whether `P ⋈ p` holds for every scheduler, given the least and greatest value.
pub(super) fn holds_for_all(c: Cmp, p: f64, min: f64, max: f64) -> bool {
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
            let mut out = PropertyJson::of(p);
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

/// The interval two readings give one value: their least and greatest, each widened by
/// its proved error (absolute for a probability, relative for a time; `None` above:
/// unbounded).
fn interval(a: f64, ea: f64, b: f64, eb: f64, time: bool) -> [Option<f64>; 2] {
    let (lo, hi) = (a.min(b), a.max(b));
    let e = if ea.is_finite() && eb.is_finite() {
        ea.max(eb)
    } else {
        f64::INFINITY
    };
    if time {
        let hi = hi * (1.0 + e);
        [lo.is_finite().then_some(lo), hi.is_finite().then_some(hi)]
    } else {
        let hi = (hi + e).min(1.0);
        [Some((lo - e.min(1.0)).max(0.0)), Some(hi)]
    }
}

/// Every property of `cell` bounded on the partial exploration `space`; the expected
/// cycle time's least value is `cycle` (seconds), the interval on the optimum. A
/// probability that `facts` (proved for the whole cell) decide is that value exactly.
pub(super) fn bounded_properties(
    aut: &cell_runtime::model::automaton::Automaton,
    space: &cell_runtime::analysis::explore::StateSpace,
    cell: &crate::model::Cell,
    cycle: [Option<f64>; 2],
    facts: &cell_runtime::analysis::tail::Facts,
) -> Vec<PropertyJson> {
    let spec = aut.spec();
    let (low, high) = (
        cell_runtime::analysis::exact::Exact::bounding(aut, space, false),
        cell_runtime::analysis::exact::Exact::bounding(aut, space, true),
    );
    cell.properties
        .iter()
        .map(|p| {
            let mut out = PropertyJson::of(p);
            let q = query(spec, &p.query);
            let decided = match &q {
                RtQuery::Bound(_, _, f) | RtQuery::Prob(f) => facts.decide(f),
                RtQuery::Reward(_) => None,
            };
            if let Some(v) = decided {
                let iv = Some([Some(v), Some(v)]);
                (out.min_interval, out.max_interval, out.random_interval) = (iv, iv, iv);
                if let Query::ProbBound(c, bound, _) = &p.query {
                    out.holds = Some(holds_for_all(*c, *bound, v, v));
                }
                return out;
            }
            let eval = |ex: &cell_runtime::analysis::exact::Exact| match &q {
                RtQuery::Bound(_, _, f) | RtQuery::Prob(f) => ex.probability_bounded(f),
                RtQuery::Reward(t) => Ok(ex.expected_time_bounded(t)),
            };
            let (a, b): (
                cell_runtime::analysis::exact::Bounded,
                cell_runtime::analysis::exact::Bounded,
            ) = match (eval(&low), eval(&high)) {
                (Ok(a), Ok(b)) => (a, b),
                (Err(e), _) | (_, Err(e)) => {
                    out.error = Some(e.to_string());
                    return out;
                }
            };
            let time = matches!(q, RtQuery::Reward(_));
            let (v, w, e, f) = (a.values, b.values, a.error, b.error);
            out.min_interval = Some(interval(v.min, e.min, w.min, f.min, time));
            out.max_interval = Some(interval(v.max, e.max, w.max, f.max, time));
            out.random_interval = Some(interval(v.random, e.random, w.random, f.random, time));
            if matches!(
                q,
                RtQuery::Reward(cell_runtime::sim::props::StateExpr::CycleCompleted)
            ) {
                out.min_interval = Some(cycle);
            }
            // The greatest value is at least the least one's lower end, and the least at
            // most the greatest's upper end.
            if let (Some([min_lo, min_hi]), Some([max_lo, max_hi])) =
                (out.min_interval, out.max_interval)
            {
                let up = |a: Option<f64>, b: Option<f64>| match (a, b) {
                    (Some(a), Some(b)) => Some(a.min(b)),
                    (a, None) | (None, a) => a,
                };
                // A lower end `None` is infinite.
                let low = max_lo.zip(min_lo).map(|(a, b)| a.max(b));
                out.max_interval = Some([low, max_hi]);
                out.min_interval = Some([min_lo, up(min_hi, max_hi)]);
            }
            if let (
                Query::ProbBound(c, bound, _),
                Some([Some(min_lo), Some(min_hi)]),
                Some([Some(max_lo), Some(max_hi)]),
            ) = (&p.query, out.min_interval, out.max_interval)
            {
                if holds_for_all(*c, *bound, min_lo, max_hi) {
                    out.holds = Some(true);
                } else if !holds_for_all(*c, *bound, min_hi, max_lo) {
                    out.holds = Some(false);
                }
            }
            out
        })
        .collect()
}

/// The report of `cellc explore --json` (also the Python package's `Cell.explore()`).
#[derive(Serialize, Default)]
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
    /// With `--scheduler`: its name (the state space is then the chain it induces, and
    /// `min`, `max` and `random` of each property are all its value; `optimal_cycle_s`
    /// and `random_cycle_s` are `null` but for `random`, whose chain is the whole MDP).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scheduler: Option<String>,
    /// The scheduler's expected cycle time, seconds (`null` when infinite).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scheduler_cycle_s: Option<f64>,
    /// Its guaranteed relative error, as `optimal_cycle_error`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scheduler_cycle_error: Option<f64>,
    /// Seconds spent building (training) the scheduler.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scheduler_train_s: Option<f64>,
    /// The distribution of the scheduler's cycle time.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cycle_distribution: Option<DistributionJson>,
    /// P(cycle ≤ x) at every cycle time x found: `[x seconds, probability]`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cycle_cdf: Option<Vec<[f64; 2]>>,
    /// When the MDP is too large to explore whole: a proved interval `[lower, upper]`
    /// (seconds) on the least expected cycle time over all schedulers (`upper` `null`
    /// when none was proved); `optimal_cycle_s` is then `null`. See [`PartialJson`] and
    /// `api::partial`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub optimal_cycle_interval: Option<[Option<f64>; 2]>,
    /// How that interval was found.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub partial: Option<PartialJson>,
    /// With `--scheduler`: how its chain was explored (how many interruptions deep,
    /// and what bounds the rest; see `api::chain`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub chain: Option<ChainJson>,
    /// Whether value iteration converged everywhere (not in the JSON).
    #[serde(skip)]
    pub converged: bool,
}

/// How a scheduler's chain was explored (`chain` in `cellc explore --json`).
#[derive(Serialize, Clone, Debug, PartialEq)]
pub struct ChainJson {
    /// The chain holds every state reached with at most this many interruptions
    /// (`null`: the whole chain).
    pub max_interruptions: Option<u32>,
    /// States first reached with 0, 1, 2, … interruptions.
    pub states_per_level: Vec<u64>,
    /// States reached with one interruption more, left unexplored and bounded.
    pub frontier: u64,
    /// A bound on the probability that a cycle reaches them (any scheduler).
    pub frontier_probability: f64,
    /// Whether no state of the cell can be a deadlock (proved on the whole state space;
    /// without it the unexplored part has no upper bound on its time).
    pub deadlock_free: bool,
    /// Seconds: the scheduler's decisions (the first pass) and the chain's build.
    pub decide_seconds: f64,
    pub build_seconds: f64,
}

/// How `optimal_cycle_interval` was found.
#[derive(Serialize, Clone, Debug, PartialEq)]
pub struct PartialJson {
    /// Why the MDP was not explored whole.
    pub reason: String,
    /// The scheduler whose most likely states were explored.
    pub guide: String,
    /// States of the explored part valued by bounds (not expanded).
    pub frontier: u64,
    /// Frontier states where the fallback schedule may get stuck (so valued infinite in
    /// the upper bound).
    pub fallback_stuck: u64,
    /// What bounds each end of the interval.
    pub lower_from: String,
    pub upper_from: String,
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
    Ok(report(aut, &space, cell))
}

/// A finite number, or `None` for an infinite expectation (JSON has no infinity).
fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// The cycle time's distribution under one scheduler (seconds), from
/// [`cell_runtime::analysis::distribution`]: every number is exact up to `left`, the
/// probability of the paths longer than the last cycle time found.
#[derive(Serialize, Clone, Debug, PartialEq)]
pub struct DistributionJson {
    pub min: Option<f64>,
    /// The mean of the completed cycles (with `stuck` 0 and `left` tiny, the expected
    /// cycle time).
    pub mean: Option<f64>,
    pub std: Option<f64>,
    pub p50: Option<f64>,
    pub p90: Option<f64>,
    pub p99: Option<f64>,
    pub p999: Option<f64>,
    /// `null` when the cycle time is unbounded (a robot may be interrupted again after
    /// every repair).
    pub max: Option<f64>,
    /// The probability that the cycle never completes (a deadlock).
    pub stuck: f64,
    /// The probability not accounted for when the computation stopped.
    pub left: f64,
    /// Whether every quantile above is decided despite `left`.
    pub quantiles_exact: bool,
    /// Seconds per tick: every cycle time is a whole number of ticks.
    pub tick_s: f64,
}

impl DistributionJson {
    pub fn of(d: &cell_runtime::analysis::distribution::CycleDistribution) -> DistributionJson {
        let qs = [0.5, 0.9, 0.99, 0.999];
        DistributionJson {
            min: d.min_s(),
            mean: d.mean_s(),
            std: d.std_s(),
            p50: d.quantile_s(qs[0]),
            p90: d.quantile_s(qs[1]),
            p99: d.quantile_s(qs[2]),
            p999: d.quantile_s(qs[3]),
            max: d.max_s(),
            stuck: d.stuck,
            left: d.left,
            quantiles_exact: qs.iter().all(|&q| d.quantile_exact(q)),
            tick_s: d.tick_s,
        }
    }
}

/// Today's report of `space` (its values and the properties of `cell`).
pub(super) fn report(
    aut: &cell_runtime::model::automaton::Automaton,
    space: &cell_runtime::analysis::explore::StateSpace,
    cell: Option<(&crate::model::Cell, &cell_runtime::model::spec::CellSpec)>,
) -> ExploreJson {
    let t0 = std::time::Instant::now();
    let optimal = space.min_expected_time();
    let random = space.random_expected_time();
    let collision = space.max_collision_probability();
    let properties = cell.map_or_else(Vec::new, |(cell, spec)| {
        exact_properties(aut, space, cell, spec)
    });
    let solve_seconds = t0.elapsed().as_secs_f64();
    let st = *space.stats();
    ExploreJson {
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
        scheduler: None,
        scheduler_cycle_s: None,
        scheduler_cycle_error: None,
        scheduler_train_s: None,
        cycle_distribution: None,
        cycle_cdf: None,
        optimal_cycle_interval: None,
        partial: None,
        chain: None,
    }
}
