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
    /// On a cell too large to explore whole ([`super::partial`]): proved intervals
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
    /// [`super::partial`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub optimal_cycle_interval: Option<[Option<f64>; 2]>,
    /// How that interval was found.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub partial: Option<PartialJson>,
    /// Whether value iteration converged everywhere (not in the JSON).
    #[serde(skip)]
    pub converged: bool,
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

/// Which scheduler `cellc explore --scheduler` builds, as `cellc run` builds it.
#[derive(Clone, Debug)]
pub struct SchedulerChoice {
    pub name: String,
    /// Training episodes of ql and ql-paper (`None`: as `cellc run`).
    pub episodes: Option<u64>,
    pub seed: u64,
}

/// Explore the chain `aut` induces under one scheduler and solve it exactly: its
/// expected cycle time, every property of `cell`, and the cycle time's distribution.
///
/// The scheduler is built (and trained) by [`super::schedulers::build`]; the chain is
/// built on the fly from the initial state, asking the scheduler once in each state it
/// reaches ([`cell_runtime::analysis::explore::explore_policy`]), so only what the
/// scheduler reaches is stored. A scheduler whose choice in a state is a function of
/// the state (greedy, ql's greedy policy, the exact optimal policy, the searched plan
/// with its re-planning) gives exactly the chain it runs; mcts caches its first
/// decision in each state, and that decision depends on the decisions made before it,
/// here in breadth-first order, so the chain is that of an mcts whose cache was filled
/// in this order. `random` is the uniform scheduler: its chain is the whole MDP read
/// with every choice weighted alike (the PRISM dtmc).
pub fn analyse_scheduler(
    aut: &std::sync::Arc<cell_runtime::model::automaton::Automaton>,
    max_states: usize,
    choice: &SchedulerChoice,
    cell: Option<(&crate::model::Cell, &cell_runtime::model::spec::CellSpec)>,
    progress: &dyn super::progress::Progress,
) -> Result<ExploreJson, String> {
    use cell_runtime::analysis::distribution::DistOptions;
    let (space, train_s) = scheduler_space(aut, max_states, choice, progress)?;
    let mut out = report(aut, &space, cell);
    out.scheduler = Some(choice.name.clone());
    if choice.name == "random" {
        out.scheduler_cycle_s = out.random_cycle_s;
        out.scheduler_cycle_error = out.random_cycle_error;
    } else {
        // One choice a state: the least expected time is the scheduler's.
        out.scheduler_cycle_s = out.optimal_cycle_s.take();
        out.scheduler_cycle_error = out.optimal_cycle_error.take();
        out.random_cycle_s = None;
        out.random_cycle_error = None;
    }
    out.scheduler_train_s = Some(train_s);
    with_distribution(&mut out, &space, &DistOptions::default());
    Ok(out)
}

/// The chain of one scheduler (see [`analyse_scheduler`]) and the seconds spent
/// building (training) the scheduler; for `random`, the whole MDP (its chain is the
/// uniform reading of it).
pub fn scheduler_space(
    aut: &std::sync::Arc<cell_runtime::model::automaton::Automaton>,
    max_states: usize,
    choice: &SchedulerChoice,
    progress: &dyn super::progress::Progress,
) -> Result<(cell_runtime::analysis::explore::StateSpace, f64), String> {
    if choice.name == "random" {
        let space = cell_runtime::analysis::explore::explore(
            aut,
            &cell_runtime::analysis::explore::ExploreOptions { max_states },
        );
        return Ok((space.map_err(|e| e.to_string())?, 0.0));
    }
    let ev = std::sync::Arc::new(cell_runtime::sched::Evaluator::new(aut));
    let built = super::schedulers::build(
        &choice.name,
        aut,
        &ev,
        choice.episodes,
        choice.seed,
        progress,
    )?;
    let mut sched = built.sched;
    let phase = progress.begin(&format!("exploring the chain of {}", choice.name), None);
    let space = chain_of(aut, &choice.name, &mut *sched, max_states, choice.seed);
    drop(phase);
    Ok((space.map_err(|e| e.to_string())?, built.train_s))
}

/// The chain `sched` (named `name`) induces on `aut`, explored up to `max_states`
/// states: each state's choice asked once of `sched`, its random draws from `seed`'s
/// first stream. For `random`, the whole MDP (its chain is the uniform reading of it).
pub fn chain_of(
    aut: &cell_runtime::model::automaton::Automaton,
    name: &str,
    sched: &mut dyn cell_runtime::sim::Scheduler,
    max_states: usize,
    seed: u64,
) -> Result<
    cell_runtime::analysis::explore::StateSpace,
    cell_runtime::analysis::explore::ExploreError,
> {
    use cell_runtime::analysis::explore::{ExploreOptions, explore, explore_policy};
    let opts = ExploreOptions { max_states };
    if name == "random" {
        return explore(aut, &opts);
    }
    let mut rng = cell_runtime::sim::path_rng(seed, 0);
    let mut policy = |s: &cell_runtime::model::automaton::State,
                      allowed: &[cell_runtime::model::automaton::Action]| {
        sched.choose(s, allowed, &mut rng)
    };
    explore_policy(aut, &opts, &mut policy)
}

/// Today's report of `space` (its values and the properties of `cell`).
fn report(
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
    }
}

fn with_distribution(
    out: &mut ExploreJson,
    space: &cell_runtime::analysis::explore::StateSpace,
    opts: &cell_runtime::analysis::distribution::DistOptions,
) {
    let t0 = std::time::Instant::now();
    let d = cell_runtime::analysis::distribution::cycle_distribution(space, opts);
    out.solve_seconds += t0.elapsed().as_secs_f64();
    out.cycle_distribution = Some(DistributionJson::of(&d));
    out.cycle_cdf = Some(d.cdf_points().into_iter().map(|(x, p)| [x, p]).collect());
}
