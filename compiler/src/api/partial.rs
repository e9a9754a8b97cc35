//! The answer of `cellc explore` when a cell's MDP is too large to explore whole: a
//! proved interval on the optimum over all schedulers, from the part of the MDP the
//! greedy scheduler makes most likely ([`cell_runtime::analysis::partial`]), its
//! unexplored states valued from below by the schedulers' admissible bound and from
//! above by the fallback schedule's exact expected time. The lower end is the better of
//! that and the best-case search's bound on every policy's mean (what `cellc optimal`
//! reports as its lower bound): the least cycle time of any run, raised by the
//! interruptions that must occur.

use std::sync::Arc;

use super::explore::{ExploreJson, PartialJson};
use cell_runtime::model::automaton::Automaton;

/// The interval on the optimum of `aut` from at most about `max_states` explored
/// states, as a report of `cellc explore`; `reason` says why the MDP is not explored
/// whole. Every property gets an error saying it needs the whole MDP.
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
    let iv = cell_runtime::analysis::partial::optimal_interval(aut, max_states, &mut guide, &lower)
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
    let properties = cell.map_or_else(Vec::new, |cell| {
        cell.properties
            .iter()
            .map(|p| super::explore::PropertyJson {
                error: Some(format!("not computed: {reason}; `cellc verify` samples it")),
                ..super::explore::PropertyJson::of(p)
            })
            .collect()
    });
    Ok(ExploreJson {
        states: iv.states,
        transitions: iv.transitions,
        // Not computed (`null` in the JSON): the properties need the whole MDP.
        max_collision_probability: f64::NAN,
        explore_seconds: iv.seconds,
        model_bytes: iv.bytes,
        properties,
        optimal_cycle_interval: Some([lower.is_finite().then_some(lower), secs(iv.upper)]),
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
