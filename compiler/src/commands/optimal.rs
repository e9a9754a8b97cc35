//! `cellc optimal`: the optimal (or best found) schedule with its distance to the
//! optimum or to a lower bound.
//!
//! * Deterministic cell (no interruptions, or `--interrupt 0`): A* search
//!   ([`cell_runtime::plan::search`]) within the budget.
//! * Stochastic cell whose state space fits within [`super::run::exact_states`]: the exact optimal
//!   policy of the MDP (`explore` + `min_expected_time`).
//! * Larger stochastic cells: the re-planning policy ([`cell_runtime::plan::replan`]),
//!   its expected cycle time by simulation. The lower bound is the best case
//!   ([`search::best_case`]): the least cycle time of any run, interruptions' outcomes
//!   chosen as well, which no policy's expected cycle time can beat.
//!
//! In every case the schedule shown is the cycle without interruptions.

use std::io::Write;
use std::path::Path;
use std::time::Duration;

use cell_runtime::analysis::explore::{ExploreOptions, explore};
use cell_runtime::model::automaton::Automaton;
use cell_runtime::plan::replan::Replanner;
use cell_runtime::plan::search::{self, SearchOptions, SearchResult};

use super::run::Row;
use codespan_reporting::term::termcolor::WriteColor;
use serde::Serialize;

/// Cycles simulated for the re-planning policy, on cells up to
/// [`super::run::FULL_SIZE`] robots x tasks (scaled down past it, never below 50).
pub const REPLAN_CYCLES: u64 = 2000;

pub struct OptimalOptions<'a> {
    pub interrupt: Option<f64>,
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
    pub gantt: Option<&'a Path>,
    pub json: bool,
}

#[derive(Serialize)]
struct OptimalJson {
    cycle_s: Option<f64>,
    lower_bound_s: f64,
    proven: bool,
    expanded_states: u64,
    seconds: f64,
    /// "search", "exact-mdp" or "replanning".
    method: &'static str,
    /// Half width of the 95 % confidence interval of `cycle_s` (re-planning only).
    ci95_s: Option<f64>,
    /// The cycle time of the schedule shown (without interruptions).
    schedule_cycle_s: Option<f64>,
    /// Re-planning only: whether `lower_bound_s` is the best case itself (`true`) or
    /// the best case search's bound when its budget ran out (`false`).
    #[serde(skip_serializing_if = "Option::is_none")]
    lower_bound_proven_best_case: Option<bool>,
    /// The search stopped at its memory bound (`search::DEFAULT_MAX_BYTES`).
    stopped_by_memory: bool,
    /// What stopped the schedule search before it proved its result: "steps",
    /// "expansions", "time" (then the numbers depend on the machine's load) or
    /// "memory"; `null` when it ran to its end.
    stopped_by: Option<&'static str>,
    /// Steps the schedule search took (`--steps` bounds them).
    steps: u64,
    /// Re-planning only: what stopped the best-case search (as `stopped_by`).
    #[serde(skip_serializing_if = "Option::is_none")]
    best_case_stopped_by: Option<Option<&'static str>>,
    schedule: Vec<Row>,
    /// Re-planning only: the best-case search's expanded states, steps, seconds and
    /// what stopped it.
    #[serde(skip)]
    best_case_search: Option<(u64, u64, f64, Option<cell_runtime::plan::budget::Limit>)>,
    /// Re-planning only: the best case of any run (seconds), from which
    /// `lower_bound_s` follows ([`search::expected_lower_bound`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    best_case_s: Option<f64>,
}

/// Parse a budget: a number and any duration unit of the cell language (`ms`, `s`,
/// `min`, `h`; `10s`, `1.5 s`, `500ms`, `10min`), or a plain number of seconds.
pub fn parse_budget(s: &str) -> Result<Duration, String> {
    crate::pipeline::parse_duration(s).map_err(|e| format!("budget {e}"))
}

/// Parse `--threads`: a whole number from 1 to 256.
pub fn parse_threads(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if (1..=256).contains(&n) => Ok(n),
        _ => Err(format!(
            "threads must be a whole number from 1 to 256, not `{s}`"
        )),
    }
}

/// The schedule search (or with `best_case` the best-case search) with a spinner on the
/// terminal past a second: expanded states, steps, the best schedule and bound so far.
pub fn search_with_progress(
    aut: &Automaton,
    opts: &SearchOptions,
    tick: f64,
    best_case: bool,
) -> Result<SearchResult, search::SearchError> {
    let what = if best_case {
        "best-case search"
    } else {
        "search"
    };
    let phase = crate::progress::Phase::start(&format!("{what}: seed schedules"));
    let mut show = |p: &search::Progress| {
        phase.set_message(format!(
            "{what}: {} expanded, {} of {} steps, best {}, bound {:.3} s",
            p.expanded,
            p.steps,
            opts.max_steps
                .map_or("unlimited".to_string(), |m| m.to_string()),
            p.incumbent_ticks
                .map_or("none".to_string(), |t| format!("{:.3} s", t as f64 * tick)),
            p.bound_ticks as f64 * tick
        ));
    };
    if best_case {
        Ok(search::best_case_with_progress(aut, opts, &mut show))
    } else {
        search::optimal_with_progress(aut, opts, &mut show)
    }
}

fn error(stderr: &mut dyn WriteColor, msg: &str) -> i32 {
    let _ = writeln!(stderr, "error: {msg}");
    2
}

pub fn run(
    path: &Path,
    opts: &OptimalOptions,
    stdout: &mut dyn Write,
    stderr: &mut dyn WriteColor,
) -> i32 {
    let (_sources, _cell, spec) = match crate::pipeline::compile_spec(path, opts.interrupt, stderr)
    {
        Ok(x) => x,
        Err(code) => return code,
    };
    let aut = match crate::pipeline::runnable_automaton(&spec, opts.interrupt, stderr) {
        Ok(a) => a,
        Err(code) => return code,
    };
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
    let res: SearchResult = match search_with_progress(&det, &sopts, spec.tick_s, false) {
        Ok(r) => r,
        Err(e) => return error(stderr, &format!("internal error: {e}")),
    };
    let tick = spec.tick_s;
    let replay = match search::replay(&det, &res.actions) {
        Ok(r) => r,
        Err(e) => {
            return error(
                stderr,
                &format!("internal error: the schedule found is not safe: {e}"),
            );
        }
    };
    let rows = super::run::schedule_table(&det, &replay.events);
    let sched_s = res.cycle_ticks.map(|t| t as f64 * tick);
    let mut out = OptimalJson {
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
        schedule: rows,
    };
    if stochastic {
        let t0 = std::time::Instant::now();
        match explore(
            &aut,
            &ExploreOptions {
                max_states: super::run::exact_states(&aut),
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
            Err(_) => {
                // Bounded by the same steps: the bound is a result, the same on every
                // machine unless `--budget` cuts it off (then it says so).
                let best = match search_with_progress(&aut, &sopts, tick, true) {
                    Ok(b) => b,
                    Err(e) => return error(stderr, &format!("internal error: {e}")),
                };
                out.best_case_stopped_by = Some(best.stopped_by.map(|l| l.name()));
                // The best case, raised by the interruptions that must happen.
                out.lower_bound_s = best.mean_lower_bound_s(&aut);
                out.best_case_s = Some(best.lower_bound_s(tick)).filter(|b| b.is_finite());
                out.lower_bound_proven_best_case = Some(best.proven);
                out.best_case_search =
                    Some((best.expanded, best.steps, best.seconds, best.stopped_by));
                let sched = Replanner::new(&aut, super::run::replan_budget(&aut));
                let cycles = super::run::scaled_to_cell(&aut, REPLAN_CYCLES, 50, 2);
                let _phase = crate::progress::Phase::start(&format!(
                    "simulating {cycles} cycles of the re-planning policy"
                ));
                let paths = cell_runtime::sim::simulate_many(
                    &aut,
                    &sched,
                    opts.seed,
                    cycles,
                    cell_runtime::sim::DEFAULT_MAX_STEPS * 10,
                );
                let done: Vec<f64> = paths
                    .iter()
                    .filter(|p| p.completed())
                    .map(|p| p.seconds(&aut))
                    .collect();
                if done.len() < paths.len() {
                    let _ = writeln!(
                        stderr,
                        "warning: {} of {} simulated cycles did not complete",
                        paths.len() - done.len(),
                        paths.len()
                    );
                }
                let n = done.len() as f64;
                if n > 0.0 {
                    let mean = done.iter().sum::<f64>() / n;
                    let var =
                        done.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
                    out.cycle_s = Some(mean);
                    out.ci95_s = Some(1.96 * (var / n).sqrt());
                } else {
                    out.cycle_s = None;
                }
                out.method = "replanning";
                out.proven = false;
            }
        }
        out.seconds += t0.elapsed().as_secs_f64();
    }
    if let Some(p) = opts.gantt {
        let robots: Vec<String> = spec.robots.iter().map(|r| r.name.clone()).collect();
        let tasks: Vec<String> = spec.tasks.iter().map(|t| t.name.clone()).collect();
        let title = format!(
            "{}: {} schedule",
            spec.name,
            if res.proven { "optimal" } else { "best found" }
        );
        let svg = crate::report::gantt::gantt_svg(&title, &robots, &tasks, &replay.events, tick);
        if let Err(e) = std::fs::write(p, svg) {
            return error(stderr, &format!("cannot write `{}`: {e}", p.display()));
        }
    }
    if opts.json {
        let _ = serde_json::to_writer_pretty(&mut *stdout, &out);
        let _ = writeln!(stdout);
    } else {
        print_text(stdout, &spec.name, &out, &res, tick);
        if let Some(p) = opts.gantt {
            let _ = writeln!(stdout, "wrote {}", p.display());
        }
    }
    if out.cycle_s.is_none() { 1 } else { 0 }
}

fn print_text(w: &mut dyn Write, name: &str, out: &OptimalJson, res: &SearchResult, tick: f64) {
    let wr = out
        .schedule
        .iter()
        .map(|r| r.robot.len())
        .max()
        .unwrap_or(5)
        .max(5);
    let wt = out
        .schedule
        .iter()
        .map(|r| r.task.len())
        .max()
        .unwrap_or(4)
        .max(4);
    if out.schedule_cycle_s.is_none() {
        // No schedule to show: say so first, not under a schedule heading.
        let _ = writeln!(w, "cell `{name}`:");
    } else {
        let _ = writeln!(w, "cell `{name}`: schedule without interruptions");
        let _ = writeln!(
            w,
            "  {:wr$}  {:wt$}  {:>9}  {:>9}",
            "robot", "task", "start [s]", "end [s]"
        );
    }
    for r in &out.schedule {
        let _ = writeln!(
            w,
            "  {:wr$}  {:wt$}  {:>9.3}  {:>9.3}",
            r.robot, r.task, r.start_s, r.end_s
        );
    }
    let gap = |c: f64, lb: f64| {
        if lb > 0.0 {
            format!("{:.2} %", 100.0 * (c - lb) / lb)
        } else {
            "-".into()
        }
    };
    match out.method {
        "search" => match out.cycle_s {
            Some(c) => {
                let _ = writeln!(w, "  cycle time        {c:.3} s");
                let _ = writeln!(
                    w,
                    "  lower bound       {:.3} s ({}; gap {})",
                    out.lower_bound_s,
                    if out.proven {
                        "proven optimal".to_string()
                    } else {
                        format!("optimum not proven: {}", stop_text(res))
                    },
                    gap(c, out.lower_bound_s)
                );
            }
            None => {
                if out.proven {
                    let _ = writeln!(w, "  no complete schedule exists (proven)");
                } else {
                    let _ = writeln!(
                        w,
                        "  no complete schedule found: {} (lower bound {:.3} s)",
                        stop_text(res),
                        out.lower_bound_s
                    );
                }
            }
        },
        method => {
            if let Some(c) = out.schedule_cycle_s {
                let _ = writeln!(w, "  cycle time without interruptions {c:.3} s");
            }
            let what = if method == "exact-mdp" {
                "exact optimal policy of the MDP"
            } else {
                "re-planning policy, simulated"
            };
            match (out.cycle_s, out.ci95_s) {
                (Some(c), Some(ci)) => {
                    let _ = writeln!(w, "  expected cycle    {c:.3} s ± {ci:.3} s (95 %; {what})");
                }
                (Some(c), None) => {
                    let _ = writeln!(w, "  expected cycle    {c:.6} s ({what})");
                }
                _ => {
                    let _ = writeln!(w, "  expected cycle    infinite ({what})");
                }
            }
            let basis = match (out.lower_bound_proven_best_case, out.best_case_s) {
                (None, _) => "the exact optimum".to_string(),
                (Some(proven), Some(b)) => format!(
                    "on any policy's mean: {} {b:.3} s, raised by the interruptions that must occur",
                    if proven {
                        "the best case of any run,"
                    } else {
                        "a bound on every run,"
                    }
                ),
                (Some(_), None) => "no cycle can complete".to_string(),
            };
            let _ = writeln!(
                w,
                "  lower bound       {:.3} s ({basis}{})",
                out.lower_bound_s,
                out.cycle_s.map_or(String::new(), |c| format!(
                    "; gap {}",
                    gap(c, out.lower_bound_s)
                ))
            );
            if let Some((n, steps, secs, stop)) = out.best_case_search {
                let _ = writeln!(
                    w,
                    "  best-case search  {n} expanded, {steps} steps, {secs:.3} s (interruption outcomes branched{})",
                    stop.map_or(String::new(), |l| format!("; stopped at {}", l.describe()))
                );
            }
        }
    }
    let _ = writeln!(
        w,
        "  {}{} expanded, {} generated states, {} steps, {:.3} s (bound at the start {:.3} s, greedy {})",
        if out.method == "search" {
            "search            "
        } else {
            "schedule search   "
        },
        res.expanded,
        res.generated,
        res.steps,
        res.seconds,
        res.root_bound_ticks as f64 * tick,
        res.greedy_ticks
            .map_or("none".into(), |g| format!("{:.3} s", g as f64 * tick))
    );
    if res.stopped_by_memory {
        let _ = writeln!(
            w,
            "  memory            stopped at {:.0} MiB (the bound is {} MiB)",
            res.bytes as f64 / (1u64 << 20) as f64,
            search::DEFAULT_MAX_BYTES >> 20
        );
    }
}

/// Why a search that did not prove its result stopped, for the report.
fn stop_text(res: &SearchResult) -> String {
    match res.stopped_by {
        Some(l) => format!(
            "the search stopped at {} after {} steps",
            l.describe(),
            res.steps
        ),
        None => "the search stopped early".to_string(),
    }
}
