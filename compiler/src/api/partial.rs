//! The answer of `cellc explore` when a cell's MDP is too large to explore whole: a
//! proved interval on the optimum over all schedulers, from the part of the MDP the
//! greedy scheduler makes most likely ([`cell_runtime::analysis::partial`]), its
//! unexplored states valued from below by the schedulers' admissible bound and from
//! above by the fallback schedule's exact expected time. The lower end is the better of
//! that and the best-case search's bound on every policy's mean (what `cellc optimal`
//! reports as its lower bound): the least cycle time of any run, raised by the
//! interruptions that must occur.
//!
//! Every property gets an interval too, from the two readings of the frontier
//! ([`cell_runtime::analysis::exact::Exact::bounding`]): at its worst and at its best
//! for the formula; the expected cycle time's least value is the interval above.

use std::sync::Arc;

use super::explore::{ExploreJson, PartialJson, PropertyJson, holds_for_all};
use crate::lower::props::{RtQuery, query};
use crate::model::Query;
use cell_runtime::analysis::exact::{Bounded, Exact};
use cell_runtime::analysis::explore::StateSpace;
use cell_runtime::model::automaton::Automaton;
use cell_runtime::sim::props::StateExpr;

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
/// cycle time's least value is `cycle` (seconds), the interval on the optimum.
pub(super) fn bounded_properties(
    aut: &Automaton,
    space: &StateSpace,
    cell: &crate::model::Cell,
    cycle: [Option<f64>; 2],
) -> Vec<PropertyJson> {
    let spec = aut.spec();
    let (low, high) = (
        Exact::bounding(aut, space, false),
        Exact::bounding(aut, space, true),
    );
    cell.properties
        .iter()
        .map(|p| {
            let mut out = PropertyJson::of(p);
            let q = query(spec, &p.query);
            let eval = |ex: &Exact| match &q {
                RtQuery::Bound(_, _, f) | RtQuery::Prob(f) => ex.probability_bounded(f),
                RtQuery::Reward(t) => Ok(ex.expected_time_bounded(t)),
            };
            let (a, b): (Bounded, Bounded) = match (eval(&low), eval(&high)) {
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
            if matches!(q, RtQuery::Reward(StateExpr::CycleCompleted)) {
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

/// The interval on the optimum of `aut` from at most about `max_states` explored
/// states, as a report of `cellc explore`; `reason` says why the MDP is not explored
/// whole. Every property gets its interval ([`bounded_properties`]).
pub fn analyse_partial(
    aut: &Arc<Automaton>,
    max_states: usize,
    reason: &str,
    cell: Option<&crate::model::Cell>,
    progress: &dyn super::progress::Progress,
) -> Result<ExploreJson, String> {
    use cell_runtime::plan::search::{self, SearchOptions};
    // The best case under the same step budget as `cellc optimal`'s: a result, the same
    // on every machine.
    let sopts = SearchOptions {
        max_steps: Some(search::default_steps(&aut.with_interrupt(0.0))),
        ..Default::default()
    };
    let best = super::search::search_with_progress(aut, &sopts, true, progress)
        .map_err(|e| format!("internal error: {e}"))?;
    let best_lower = best.mean_lower_bound_s(aut);
    let ev = Arc::new(cell_runtime::sched::Evaluator::new(aut));
    let mut greedy = cell_runtime::sched::greedy::Greedy::new(ev.clone());
    let mut rng = cell_runtime::sim::path_rng(0, 0);
    let mut guide = |s: &cell_runtime::model::automaton::State,
                     allowed: &[cell_runtime::model::automaton::Action]| {
        cell_runtime::sim::Scheduler::choose(&mut greedy, s, allowed, &mut rng)
    };
    let lower = |s: &cell_runtime::model::automaton::State| ev.lower_bound(s) as f64;
    let (iv, space) =
        cell_runtime::analysis::partial::optimal_interval(aut, max_states, &mut guide, &lower)
            .map_err(|e| e.to_string())?;
    let secs = |t: f64| t.is_finite().then_some(t * iv.tick_s);
    let explored_lower = iv.lower * iv.tick_s;
    let (lower, lower_from) = if best_lower > explored_lower {
        (
            best_lower,
            format!(
                "the best-case search: every run takes at least {:.3} s, raised by the interruptions that must occur (the explored part gives {explored_lower:.3} s)",
                best.lower_bound_s(aut.tick_s())
            ),
        )
    } else {
        (
            explored_lower,
            "the schedulers' admissible bound on the time left, at the unexplored states"
                .to_string(),
        )
    };
    let cycle = [lower.is_finite().then_some(lower), secs(iv.upper)];
    let t0 = std::time::Instant::now();
    let properties = cell.map_or_else(Vec::new, |cell| {
        bounded_properties(aut, &space, cell, cycle)
    });
    let solve_seconds = t0.elapsed().as_secs_f64();
    Ok(ExploreJson {
        states: iv.states,
        transitions: iv.transitions,
        // Not computed (`null` in the JSON): the `safe`-style properties bound it.
        max_collision_probability: f64::NAN,
        solve_seconds,
        explore_seconds: iv.seconds,
        model_bytes: iv.bytes,
        properties,
        optimal_cycle_interval: Some(cycle),
        partial: Some(PartialJson {
            reason: reason.to_string(),
            guide: "greedy".to_string(),
            frontier: iv.frontier,
            fallback_stuck: iv.fallback_stuck,
            lower_from,
            upper_from: "the fallback schedule (all robots home, then one trip at a time), exactly, at the unexplored states".to_string(),
        }),
        converged: true,
        ..Default::default()
    })
}
