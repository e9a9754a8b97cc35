//! The answer of `cellc explore` when a cell's MDP is too large to explore whole: a
//! proved interval on the optimum over all schedulers, from the part of the MDP the
//! greedy scheduler makes most likely ([`cell_runtime::analysis::partial`]), its
//! unexplored states valued from below by the schedulers' admissible bound and from
//! above by the fallback schedule's exact expected time. The lower end is the better of
//! that and the best-case search's bound on every policy's mean (what `cellc optimal`
//! reports as its lower bound): the least cycle time of any run, raised by the
//! interruptions that must occur. The upper end is the least of the fallback's bound
//! and the proved upper ends of the exact chains of greedy and of the re-planning
//! optimal (any scheduler's expected cycle time is at least the optimum).
//!
//! Every property gets an interval too, from the two readings of the frontier
//! ([`cell_runtime::analysis::exact::Exact::bounding`]): at its worst and at its best
//! for the formula; the expected cycle time's least value is the interval above.

use std::sync::Arc;

use super::explore::{ExploreJson, PartialJson, bounded_properties};
use cell_runtime::model::automaton::Automaton;

/// What bounds the upper end when the fallback schedule does.
const UPPER_FALLBACK: &str = "the fallback schedule (all robots home, then one trip at a time), exactly, at the unexplored states";

/// The proved upper end (seconds) of the expected cycle time of scheduler `name`'s
/// chain, `None` when it cannot be built or has no upper bound.
fn chain_upper(
    aut: &Arc<Automaton>,
    ev: &Arc<cell_runtime::sched::Evaluator>,
    name: &str,
    max_states: usize,
    progress: &dyn super::progress::Progress,
) -> Option<f64> {
    let built = super::schedulers::build(name, aut, ev, None, 0, progress).ok()?;
    let mut sched = built.sched;
    let chain = super::chain::chain_of(aut, name, &mut *sched, max_states, 0).ok()?;
    let u = chain.cycle_interval(aut, false).upper * aut.tick_s();
    u.is_finite().then_some(u)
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
    // Every scheduler's exact expected cycle time is at least the optimum: the chains
    // of greedy and of the re-planning optimal, each explored as deep in interruptions
    // as its error needs, may close the interval further than the fallback does.
    let mut upper = (
        secs(iv.upper).unwrap_or(f64::INFINITY),
        UPPER_FALLBACK.to_string(),
    );
    for name in ["greedy", "optimal"] {
        if let Some(u) = chain_upper(aut, &ev, name, max_states, progress).filter(|&u| u < upper.0)
        {
            upper = (
                u,
                format!(
                    "the exact expected cycle time of {name}'s chain (its upper end), below the fallback schedule's bound"
                ),
            );
        }
    }
    let cycle = [
        lower.is_finite().then_some(lower),
        upper.0.is_finite().then_some(upper.0),
    ];
    let t0 = std::time::Instant::now();
    let facts = cell_runtime::analysis::tail::Facts::of(aut, super::chain::DEADLOCK_CONFIGS);
    let properties = cell.map_or_else(Vec::new, |cell| {
        bounded_properties(aut, &space, cell, cycle, &facts)
    });
    let solve_seconds = t0.elapsed().as_secs_f64();
    Ok(ExploreJson {
        states: iv.states,
        transitions: iv.transitions,
        // Proved 0 for the whole cell, or not computed (`null` in the JSON: the
        // `safe`-style properties bound it).
        max_collision_probability: if facts.collision_free { 0.0 } else { f64::NAN },
        max_collision_probability_error: facts.collision_free.then_some(0.0),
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
            upper_from: upper.1,
        }),
        converged: true,
        ..Default::default()
    })
}
