//! The optimal (or best found) schedule of a cell with its distance to the optimum or
//! to a lower bound, as `cellc optimal` and Python's `Cell.optimal` report it.
//!
//! * Deterministic cell (no interruptions, or `--interrupt 0`): A* search
//!   ([`cell_runtime::plan::search`]) within the budget.
//! * Stochastic cell whose state space fits within [`super::scale::exact_states`]: the
//!   exact optimal policy of the MDP (`explore` + `min_expected_time`).
//! * Larger stochastic cells: the re-planning policy ([`cell_runtime::plan::replan`]), its
//!   expected cycle time by simulation. The lower bound is the best case
//!   ([`search::best_case`]): the least cycle time of any run, interruptions' outcomes
//!   chosen as well, which no policy's expected cycle time can beat.
//!
//! In every case the schedule shown is the cycle without interruptions.

use std::time::Duration;

use cell_runtime::analysis::explore::{ExploreOptions, explore};
use cell_runtime::model::automaton::Automaton;
use cell_runtime::plan::replan::Replanner;
use cell_runtime::plan::search::{self, SearchOptions, SearchResult};
use cell_runtime::sim::TraceEvent;
use serde::Serialize;

use super::cycles::{Row, schedule_table};
use super::progress::Progress;
use super::scale::{exact_states, replan_budget, replan_cycles};
use super::search::search_with_progress;

/// How long the searches may run, and their seeds.
#[derive(Clone, Debug)]
pub struct OptimalOptions {
    /// The time limit that cuts the anytime searches off (`None`: only `steps`).
    pub budget: Option<Duration>,
    /// The step budget of each search ([`SearchOptions::max_steps`]); `None`: the
    /// default ([`search::default_steps`]) without `budget`, no step budget with it.
    pub steps: Option<u64>,
    /// Seed of the local search ([`SearchOptions::seed`]) and of the re-planning
    /// policy's simulation.
    pub seed: u64,
    /// Streams of the local search ([`SearchOptions::threads`]).
    pub threads: usize,
}

impl Default for OptimalOptions {
    fn default() -> Self {
        OptimalOptions {
            budget: None,
            steps: None,
            seed: 0,
            threads: search::DEFAULT_THREADS,
        }
    }
}

/// The answer, as `cellc optimal --json` prints it.
#[derive(Serialize)]
pub struct OptimalReport {
    pub cycle_s: Option<f64>,
    pub lower_bound_s: f64,
    pub proven: bool,
    pub expanded_states: u64,
    pub seconds: f64,
    /// "search", "exact-mdp" or "replanning".
    pub method: &'static str,
    /// Half width of the 95 % confidence interval of `cycle_s` (re-planning only).
    pub ci95_s: Option<f64>,
    /// The cycle time of the schedule shown (without interruptions).
    pub schedule_cycle_s: Option<f64>,
    /// Re-planning only: whether `lower_bound_s` is the best case itself (`true`) or
    /// the best case search's bound when its budget ran out (`false`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lower_bound_proven_best_case: Option<bool>,
    /// The search stopped at its memory bound (`search::DEFAULT_MAX_BYTES`).
    pub stopped_by_memory: bool,
    /// What stopped the schedule search before it proved its result: "steps",
    /// "expansions", "time" (then the numbers depend on the machine's load) or
    /// "memory"; `null` when it ran to its end.
    pub stopped_by: Option<&'static str>,
    /// Steps the schedule search took (`--steps` bounds them).
    pub steps: u64,
    /// Re-planning only: what stopped the best-case search (as `stopped_by`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub best_case_stopped_by: Option<Option<&'static str>>,
    pub schedule: Vec<Row>,
    /// Re-planning only: the best-case search's expanded states, steps, seconds and
    /// what stopped it.
    #[serde(skip)]
    pub best_case_search: Option<(u64, u64, f64, Option<cell_runtime::plan::budget::Limit>)>,
    /// Re-planning only: the best case of any run (seconds), from which
    /// `lower_bound_s` follows ([`search::expected_lower_bound`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub best_case_s: Option<f64>,
    /// The schedule search's own result.
    #[serde(skip)]
    pub search: Option<SearchResult>,
    /// The schedule shown, as the simulator traced it (for a Gantt chart).
    #[serde(skip)]
    pub events: Vec<TraceEvent>,
    /// What the user should be told beside the answer.
    #[serde(skip)]
    pub warnings: Vec<String>,
}

/// The optimal schedule of `aut` (see the module's documentation). `Err`: an internal
/// error (a search that fails, a schedule that is not safe).
pub fn optimal(
    aut: &Automaton,
    opts: &OptimalOptions,
    progress: &dyn Progress,
) -> Result<OptimalReport, String> {
    let spec = aut.spec();
    let stochastic = spec
        .robots
        .iter()
        .any(|r| r.interrupt > 0.0 && r.interrupt < 1.0);
    // The deterministic cell shares the conflict tables of `aut`.
    let det = if stochastic {
        aut.with_interrupt(0.0)
    } else {
        aut.clone()
    };
    let sopts = SearchOptions {
        time_limit: opts.budget,
        max_steps: match (opts.steps, opts.budget) {
            (Some(n), _) => Some(n),
            (None, Some(_)) => None,
            (None, None) => Some(search::default_steps(&det)),
        },
        seed: opts.seed,
        threads: opts.threads,
        ..Default::default()
    };
    let res = search_with_progress(&det, &sopts, false, progress)
        .map_err(|e| format!("internal error: {e}"))?;
    let tick = spec.tick_s;
    let replay = search::replay(&det, &res.actions)
        .map_err(|e| format!("internal error: the schedule found is not safe: {e}"))?;
    let sched_s = res.cycle_ticks.map(|t| t as f64 * tick);
    let mut out = OptimalReport {
        cycle_s: sched_s,
        lower_bound_s: res.lower_bound_s(tick),
        proven: res.proven,
        expanded_states: res.expanded,
        seconds: res.seconds,
        method: "search",
        ci95_s: None,
        schedule_cycle_s: sched_s,
        lower_bound_proven_best_case: None,
        best_case_search: None,
        best_case_s: None,
        stopped_by_memory: res.stopped_by_memory,
        stopped_by: res.stopped_by.map(|l| l.name()),
        steps: res.steps,
        best_case_stopped_by: None,
        schedule: schedule_table(&det, &replay.events),
        search: None,
        events: replay.events,
        warnings: Vec::new(),
    };
    if stochastic {
        let t0 = std::time::Instant::now();
        match explore(
            aut,
            &ExploreOptions {
                max_states: exact_states(aut),
            },
        ) {
            Ok(space) => {
                let v = space.min_expected_time().initial_seconds();
                out.cycle_s = v.is_finite().then_some(v);
                if v.is_finite() {
                    out.lower_bound_s = v;
                }
                out.method = "exact-mdp";
                out.proven = v.is_finite();
                out.expanded_states = space.n_states() as u64;
            }
            Err(_) => replanning(aut, &sopts, opts.seed, progress, &mut out)?,
        }
        out.seconds += t0.elapsed().as_secs_f64();
    }
    out.search = Some(res);
    Ok(out)
}

/// A stochastic cell past the exact MDP: the best case bounds every policy's mean, and
/// the re-planning policy's mean is simulated.
fn replanning(
    aut: &Automaton,
    sopts: &SearchOptions,
    seed: u64,
    progress: &dyn Progress,
    out: &mut OptimalReport,
) -> Result<(), String> {
    let tick = aut.tick_s();
    // Bounded by the same steps: the bound is a result, the same on every machine
    // unless `--budget` cuts it off (then it says so).
    let best = search_with_progress(aut, sopts, true, progress)
        .map_err(|e| format!("internal error: {e}"))?;
    out.best_case_stopped_by = Some(best.stopped_by.map(|l| l.name()));
    // The best case, raised by the interruptions that must happen.
    out.lower_bound_s = best.mean_lower_bound_s(aut);
    out.best_case_s = Some(best.lower_bound_s(tick)).filter(|b| b.is_finite());
    out.lower_bound_proven_best_case = Some(best.proven);
    out.best_case_search = Some((best.expanded, best.steps, best.seconds, best.stopped_by));
    let sched = Replanner::new(aut, replan_budget(aut));
    let cycles = replan_cycles(aut);
    let phase = progress.begin(
        &format!("simulating {cycles} cycles of the re-planning policy"),
        None,
    );
    let paths = cell_runtime::sim::simulate_many(
        aut,
        &sched,
        seed,
        cycles,
        cell_runtime::sim::DEFAULT_MAX_STEPS * 10,
    );
    drop(phase);
    let done: Vec<f64> = paths
        .iter()
        .filter(|p| p.completed())
        .map(|p| p.seconds(aut))
        .collect();
    if done.len() < paths.len() {
        out.warnings.push(format!(
            "{} of {} simulated cycles did not complete",
            paths.len() - done.len(),
            paths.len()
        ));
    }
    let n = done.len() as f64;
    if n > 0.0 {
        let mean = done.iter().sum::<f64>() / n;
        let var = done.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
        out.cycle_s = Some(mean);
        out.ci95_s = Some(1.96 * (var / n).sqrt());
    } else {
        out.cycle_s = None;
    }
    out.method = "replanning";
    out.proven = false;
    Ok(())
}
