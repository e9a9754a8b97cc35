//! `cellc run`: train a scheduler where needed, run N cycles under it, report the
//! seed's Table 4 columns (overall, average, min, max cycle time) and the best cycle's
//! schedule. Shared with `cellc compare`.

use std::io::{IsTerminal, Write};
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use cell_runtime::analysis::explore::{ExploreOptions, StateSpace, explore};
use cell_runtime::model::automaton::{Action, Automaton, State};
use cell_runtime::plan::replan::Replanner;
use cell_runtime::plan::search::{self, SearchOptions};
use cell_runtime::sched::greedy::Greedy;
use cell_runtime::sched::mcts::{Mcts, MctsConfig};
use cell_runtime::sched::ql::{QLearning, QlConfig};
use cell_runtime::sched::{Evaluator, Random};
use cell_runtime::sim::monitor::Monitor;
use cell_runtime::sim::{
    PathEnd, PathRng, Scheduler, Simulator, TraceEvent, TraceRecorder, path_rng,
};
use codespan_reporting::term::termcolor::WriteColor;
use serde::Serialize;

/// The scheduler names, in the order `compare` shows them.
pub const SCHEDULERS: [&str; 6] = ["random", "greedy", "mcts", "ql-paper", "ql", "optimal"];

/// Stochastic cells up to this many states get the exact MDP policy as `optimal`.
pub const EXACT_STATES: usize = 2_000_000;
/// Expanded states per re-plan of the re-planning policy, on cells up to [`FULL_SIZE`].
pub const REPLAN_BUDGET: u64 = 2000;

/// Robots x tasks up to which the stochastic fall-backs (the exact MDP, the
/// re-planning policy and its simulation) keep their full sizes; the underbody cell
/// is 4 x 12 = 48.
pub const FULL_SIZE: u64 = 100;

/// `full` on cells up to [`FULL_SIZE`] robots x tasks; past it, `full` over the cell's
/// size in units of [`FULL_SIZE`] to the power `power`, never below `least`. What one
/// state, cycle or re-plan costs grows with robots and tasks, and so does how many of
/// them a cycle needs: this keeps each phase to seconds at 10 x 40 and bounded at
/// 20 x 200. It depends on the cell alone, never on the machine.
pub fn scaled_to_cell(aut: &Automaton, full: u64, least: u64, power: i32) -> u64 {
    let spec = aut.spec();
    scaled(
        (spec.robots.len() * spec.tasks.len()) as u64,
        full,
        least,
        power,
    )
}

/// [`scaled_to_cell`] for a cell of `size` robots x tasks.
fn scaled(size: u64, full: u64, least: u64, power: i32) -> u64 {
    if size <= FULL_SIZE {
        return full;
    }
    let f = full as f64 * (FULL_SIZE as f64 / size as f64).powi(power);
    (f as u64).clamp(least.min(full), full)
}

/// The most states the exact MDP may have on `aut`'s cell before the best-case bound
/// and the re-planning policy take over: [`EXACT_STATES`], scaled to the cell.
pub fn exact_states(aut: &Automaton) -> usize {
    scaled_to_cell(aut, EXACT_STATES as u64, 10_000, 2) as usize
}

/// The re-planning policy's budget per plan on `aut`'s cell: [`REPLAN_BUDGET`], scaled
/// to the cell.
pub fn replan_budget(aut: &Automaton) -> u64 {
    scaled_to_cell(aut, REPLAN_BUDGET, 50, 1)
}

pub struct RunOptions<'a> {
    pub scheduler: &'a str,
    pub cycles: u64,
    pub interrupt: Option<f64>,
    pub train_episodes: Option<u64>,
    pub seed: u64,
    pub gantt: Option<&'a Path>,
    pub curve: Option<&'a Path>,
    pub check: bool,
    pub json: bool,
}

/// A scheduler that can be copied for each batch of paths sampled in parallel
/// (`cellc verify --scheduler`): every scheduler `build` makes is one.
pub trait Deployable: Scheduler + Send + Sync {
    fn clone_box(&self) -> Box<dyn Deployable>;
}

impl<T: Scheduler + Clone + Send + Sync + 'static> Deployable for T {
    fn clone_box(&self) -> Box<dyn Deployable> {
        Box::new(self.clone())
    }
}

/// A built scheduler as a `Clone` value (each clone an independent copy).
pub struct Deployed(pub Box<dyn Deployable>);

impl Clone for Deployed {
    fn clone(&self) -> Self {
        Deployed(self.0.clone_box())
    }
}

impl Scheduler for Deployed {
    fn choose(&mut self, s: &State, allowed: &[Action], rng: &mut PathRng) -> usize {
        self.0.choose(s, allowed, rng)
    }
}

/// A trained Q-table shared by every copy (the policy only reads it); in a state
/// training never met, the greedy controller decides (with its own rollout memo and
/// decision budget).
#[derive(Clone)]
struct SharedQl(Arc<QLearning>, Greedy);

impl Scheduler for SharedQl {
    fn choose(&mut self, s: &State, allowed: &[Action], rng: &mut PathRng) -> usize {
        match self.0.decide_known(s, allowed) {
            Some(i) => i,
            None => self.1.choose(s, allowed, rng),
        }
    }
}

/// The exact optimal policy of an explored MDP, owning what it reads.
#[derive(Clone)]
struct ExactPolicy {
    aut: Arc<Automaton>,
    space: Arc<StateSpace>,
    policy: Arc<Vec<Option<u32>>>,
}

impl Scheduler for ExactPolicy {
    fn choose(&mut self, s: &State, allowed: &[Action], _: &mut PathRng) -> usize {
        let id = self
            .space
            .index_of(&self.aut, s)
            .and_then(|i| self.policy[i]);
        id.and_then(|id| {
            allowed
                .iter()
                .position(|&a| self.aut.action_id(a) == Some(id))
        })
        .unwrap_or(0)
    }
}

/// A fixed schedule (the proven optimum of a deterministic cell) as a policy: the
/// action planned in each state on its path; off the path, re-planning.
#[derive(Clone)]
struct PlanFollower {
    aut: Arc<Automaton>,
    plan: std::collections::HashMap<Vec<u8>, Action>,
    fallback: Replanner,
}

impl Scheduler for PlanFollower {
    fn choose(&mut self, s: &State, allowed: &[Action], rng: &mut PathRng) -> usize {
        if let Some(a) = self.plan.get(&self.aut.key(s)) {
            if let Some(i) = allowed.iter().position(|b| b == a) {
                return i;
            }
        }
        self.fallback.choose(s, allowed, rng)
    }
}

/// What the optimum is known to be.
#[derive(Clone, Copy, Debug, Default)]
pub struct OptimumInfo {
    /// Proven optimum (deterministic search) or exact MDP optimum, seconds.
    pub optimal_s: Option<f64>,
    /// The best proven lower bound: the search's on a deterministic cell, the best case
    /// ([`search::best_case`]) for re-planning.
    pub lower_bound_s: Option<f64>,
    /// How `optimal` decides: "search", "exact-mdp" or "replanning".
    pub method: &'static str,
}

/// A trained (or ready) scheduler with its training time and learning curve.
pub struct Built {
    pub sched: Box<dyn Deployable>,
    pub train_s: f64,
    pub curve: Vec<f64>,
    pub optimum: OptimumInfo,
    /// What the user should know about how it was built (training cut short by its
    /// step budget), for stderr.
    pub note: Option<String>,
}

fn progress_bar(len: u64, msg: &str) -> Option<indicatif::ProgressBar> {
    if !std::io::stderr().is_terminal() || len < 200 {
        return None;
    }
    let pb = indicatif::ProgressBar::new(len);
    pb.set_message(msg.to_string());
    if let Ok(st) = indicatif::ProgressStyle::with_template("{msg} {bar:40} {pos}/{len} {eta}") {
        pb.set_style(st);
    }
    Some(pb)
}

/// Build scheduler `name` for `aut` (training the learned ones). `Err`: unknown name.
pub fn build(
    name: &str,
    aut: &Arc<Automaton>,
    ev: &Arc<Evaluator>,
    episodes: Option<u64>,
    seed: u64,
) -> Result<Built, String> {
    let t0 = Instant::now();
    let plain = |sched: Box<dyn Deployable>| Built {
        sched,
        train_s: 0.0,
        curve: Vec::new(),
        note: None,
        optimum: OptimumInfo::default(),
    };
    let train_seed = seed ^ 0x7261_696e;
    let built = match name {
        "random" => plain(Box::new(Random)),
        "greedy" => plain(Box::new(Greedy::new(ev.clone()))),
        "mcts" => plain(Box::new(Mcts::new(
            ev.clone(),
            MctsConfig {
                seed,
                ..Default::default()
            },
        ))),
        "ql" | "ql-paper" => {
            let cfg = if name == "ql" {
                QlConfig::default_with(episodes.unwrap_or(QlConfig::default().episodes))
            } else {
                QlConfig::paper(episodes.unwrap_or(2000))
            };
            let mut q = QLearning::new(ev.clone(), cfg);
            let pb = progress_bar(cfg.episodes, &format!("training {name}"));
            q.train(train_seed, |n| {
                if let Some(pb) = &pb {
                    if n % 64 == 0 {
                        pb.set_position(n);
                    }
                }
            });
            if let Some(pb) = pb {
                pb.finish_and_clear();
            }
            let curve = q.curve().to_vec();
            let note = q.cut_short().then(|| {
                format!(
                    "{name} trained {} of {} episodes: training stops at {} simulated steps \
                     (episodes and rollouts), so that it is bounded on a cell this large; \
                     states it never met are decided by the greedy controller",
                    q.episodes_trained(),
                    cfg.episodes,
                    q.train_limit()
                )
            });
            Built {
                sched: Box::new(SharedQl(Arc::new(q), Greedy::new(ev.clone()))),
                train_s: t0.elapsed().as_secs_f64(),
                curve,
                note,
                optimum: OptimumInfo::default(),
            }
        }
        "optimal" => {
            let deterministic = aut
                .spec()
                .robots
                .iter()
                .all(|r| r.interrupt <= 0.0 || r.interrupt >= 1.0);
            if deterministic {
                // A step budget, not a time limit: the schedule followed (and so every
                // number `run` and `compare` report for it) is the same on every machine.
                let opts = SearchOptions {
                    max_steps: Some(search::default_steps(aut)),
                    ..Default::default()
                };
                let res =
                    crate::commands::optimal::search_with_progress(aut, &opts, aut.tick_s(), false)
                        .map_err(|e| e.to_string())?;
                let mut plan = std::collections::HashMap::new();
                let mut s = aut.initial();
                let mut rng = path_rng(0, 0);
                for &a in &res.actions {
                    plan.insert(aut.key(&s), a);
                    aut.step(&mut s, a, &mut rng);
                }
                let optimal_s = res
                    .proven
                    .then(|| res.cycle_ticks.map(|t| t as f64 * aut.tick_s()))
                    .flatten();
                Built {
                    sched: Box::new(PlanFollower {
                        aut: aut.clone(),
                        plan,
                        fallback: Replanner::new(aut, replan_budget(aut)),
                    }),
                    train_s: t0.elapsed().as_secs_f64(),
                    curve: Vec::new(),
                    note: None,
                    optimum: OptimumInfo {
                        optimal_s,
                        lower_bound_s: Some(res.lower_bound_s(aut.tick_s())),
                        method: "search",
                    },
                }
            } else {
                match explore(
                    aut,
                    &ExploreOptions {
                        max_states: exact_states(aut),
                    },
                ) {
                    Ok(space) => {
                        let v = space.min_expected_time();
                        let policy = space.min_policy(&v);
                        let optimal_s = Some(v.initial_seconds()).filter(|x| x.is_finite());
                        Built {
                            sched: Box::new(ExactPolicy {
                                aut: aut.clone(),
                                space: Arc::new(space),
                                policy: Arc::new(policy),
                            }),
                            train_s: t0.elapsed().as_secs_f64(),
                            curve: Vec::new(),
                            note: None,
                            optimum: OptimumInfo {
                                optimal_s,
                                lower_bound_s: None,
                                method: "exact-mdp",
                            },
                        }
                    }
                    Err(_) => {
                        // The best case of any run bounds every policy's mean.
                        // Steps, not time, bound it: the bound is the same everywhere.
                        let opts = SearchOptions {
                            max_steps: Some(search::default_steps(aut)),
                            ..Default::default()
                        };
                        let best = crate::commands::optimal::search_with_progress(
                            aut,
                            &opts,
                            aut.tick_s(),
                            true,
                        )
                        .map_err(|e| e.to_string())?;
                        Built {
                            sched: Box::new(Replanner::new(aut, replan_budget(aut))),
                            // The time of the best-case search that gives its bound.
                            train_s: t0.elapsed().as_secs_f64(),
                            curve: Vec::new(),
                            note: None,
                            optimum: OptimumInfo {
                                optimal_s: None,
                                lower_bound_s: Some(best.mean_lower_bound_s(aut)),
                                method: "replanning",
                            },
                        }
                    }
                }
            }
        }
        other => {
            return Err(format!(
                "unknown scheduler `{other}` (one of: {})",
                SCHEDULERS.join(", ")
            ));
        }
    };
    Ok(built)
}

/// Statistics of a run of cycles (seconds).
#[derive(Clone, Debug, Default, Serialize)]
pub struct RunStats {
    pub cycles: u64,
    pub completed: u64,
    pub overall_s: f64,
    pub avg_s: f64,
    pub min_s: f64,
    pub max_s: f64,
    /// Half width of the 95 % confidence interval of `avg_s` (normal approximation;
    /// NaN below two completed cycles).
    pub ci95_s: f64,
    pub violations: u64,
    pub decisions: u64,
    pub run_s: f64,
    #[serde(skip)]
    pub best_events: Vec<TraceEvent>,
    #[serde(skip)]
    pub first_violation: Option<String>,
}

/// Run cycles `0..n` (cycle i draws from `path_rng(seed, i)`), sequentially so that a
/// learned or caching scheduler is one policy across the run.
pub fn run_cycles(
    aut: &Automaton,
    sched: &mut dyn Scheduler,
    n: u64,
    seed: u64,
    check: bool,
) -> RunStats {
    let t0 = Instant::now();
    let mut sim = Simulator::new(aut);
    let mut monitor = Monitor::new(aut.spec(), cell_runtime::sim::DEFAULT_MAX_STEPS);
    let mut st = RunStats {
        cycles: n,
        min_s: f64::INFINITY,
        ..Default::default()
    };
    let mut best = u64::MAX;
    let mut total = 0u64;
    let mut sum_sq = 0.0f64;
    let pb = progress_bar(n, "running");
    for i in 0..n {
        let mut rng = path_rng(seed, i);
        let mut rec = TraceRecorder::new(aut);
        let res = if check {
            monitor.clear();
            let r = sim.run(&mut *sched, &mut rng, &mut (&mut monitor, &mut rec));
            if monitor.count() > 0 {
                st.violations += monitor.count();
                if st.first_violation.is_none() {
                    st.first_violation = monitor
                        .violations()
                        .first()
                        .map(|v| format!("cycle {i}: {v}"));
                }
            }
            r
        } else {
            sim.run(&mut *sched, &mut rng, &mut rec)
        };
        st.decisions += res.steps;
        if res.end == PathEnd::Completed {
            st.completed += 1;
            total += res.ticks;
            sum_sq += res.seconds(aut).powi(2);
            st.min_s = st.min_s.min(res.seconds(aut));
            st.max_s = st.max_s.max(res.seconds(aut));
            if res.ticks < best {
                best = res.ticks;
                st.best_events = rec.finish();
            }
        }
        if let Some(pb) = &pb {
            if i % 64 == 0 {
                pb.set_position(i);
            }
        }
    }
    if let Some(pb) = pb {
        pb.finish_and_clear();
    }
    st.overall_s = total as f64 * aut.tick_s();
    st.avg_s = if st.completed > 0 {
        st.overall_s / st.completed as f64
    } else {
        f64::NAN
    };
    st.ci95_s = if st.completed >= 2 {
        let k = st.completed as f64;
        let var = ((sum_sq - k * st.avg_s * st.avg_s) / (k - 1.0)).max(0.0);
        1.96 * (var / k).sqrt()
    } else {
        f64::NAN
    };
    if st.completed == 0 {
        st.min_s = f64::NAN;
        st.max_s = f64::NAN;
    }
    st.run_s = t0.elapsed().as_secs_f64();
    st
}

/// One row of a schedule as `run` and `optimal` print it (and as their JSON has it).
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub robot: String,
    pub task: String,
    pub start_s: f64,
    pub end_s: f64,
}

/// The working phases of `events` as rows, by name and in seconds.
pub fn schedule_table(aut: &Automaton, events: &[TraceEvent]) -> Vec<Row> {
    let spec = aut.spec();
    search::schedule_rows(events)
        .iter()
        .map(|r| Row {
            robot: spec
                .robots
                .get(r.robot)
                .map_or("?".into(), |x| x.name.clone()),
            task: spec
                .tasks
                .get(r.task)
                .map_or("?".into(), |x| x.name.clone()),
            start_s: r.start as f64 * aut.tick_s(),
            end_s: r.end as f64 * aut.tick_s(),
        })
        .collect()
}

pub fn write_gantt(
    aut: &Automaton,
    title: &str,
    events: &[TraceEvent],
    out: &Path,
) -> Result<usize, String> {
    let spec = aut.spec();
    let robots: Vec<String> = spec.robots.iter().map(|r| r.name.clone()).collect();
    let tasks: Vec<String> = spec.tasks.iter().map(|t| t.name.clone()).collect();
    let svg = crate::report::gantt::gantt_svg(title, &robots, &tasks, events, aut.tick_s());
    std::fs::write(out, &svg).map_err(|e| format!("cannot write `{}`: {e}", out.display()))?;
    Ok(svg.len())
}

fn error(stderr: &mut dyn WriteColor, msg: &str) -> i32 {
    let _ = writeln!(stderr, "error: {msg}");
    2
}

/// Compile `path` and make the automaton and evaluator (exit code on failure).
pub fn prepare(
    path: &Path,
    interrupt: Option<f64>,
    stderr: &mut dyn WriteColor,
) -> Result<(Arc<Automaton>, Arc<Evaluator>), i32> {
    let (_sources, _cell, spec) = crate::pipeline::compile_spec(path, interrupt, stderr)?;
    let aut = crate::pipeline::runnable_automaton(&spec, interrupt, stderr)?;
    let ev = Arc::new(Evaluator::new(&aut));
    Ok((Arc::new(aut), ev))
}

#[derive(Serialize)]
struct RunJson<'a> {
    scheduler: &'a str,
    interrupt: Option<f64>,
    #[serde(flatten)]
    stats: &'a RunStats,
    train_s: f64,
    schedule: Vec<Row>,
}

pub fn run(
    path: &Path,
    o: &RunOptions,
    stdout: &mut dyn Write,
    stderr: &mut dyn WriteColor,
) -> i32 {
    if o.curve.is_some()
        && !matches!(o.scheduler, "ql" | "ql-paper")
        && SCHEDULERS.contains(&o.scheduler)
    {
        return error(
            stderr,
            &format!(
                "--curve: scheduler {} does not learn, so it has no learning curve (ql and ql-paper do)",
                o.scheduler
            ),
        );
    }
    let (aut, ev) = match prepare(path, o.interrupt, stderr) {
        Ok(x) => x,
        Err(c) => return c,
    };
    let mut written = Vec::new();
    let mut built = match build(o.scheduler, &aut, &ev, o.train_episodes, o.seed) {
        Ok(b) => b,
        Err(e) => return error(stderr, &e),
    };
    if let Some(n) = &built.note {
        let _ = writeln!(stderr, "note: {n}");
    }
    let st = run_cycles(&aut, &mut *built.sched, o.cycles, o.seed, o.check);
    let rows = schedule_table(&aut, &st.best_events);
    if let Some(g) = o.gantt {
        let title = format!(
            "{}: best cycle under {} ({:.1} s)",
            aut.spec().name,
            o.scheduler,
            st.min_s
        );
        match write_gantt(&aut, &title, &st.best_events, g) {
            Ok(n) => written.push(crate::pipeline::wrote(g, n)),
            Err(e) => return error(stderr, &e),
        }
    }
    if let Some(c) = o.curve {
        let svg = crate::report::curve::curve_svg(
            &format!("{}: {} training", aut.spec().name, o.scheduler),
            &built.curve,
        );
        if let Err(e) = std::fs::write(c, &svg) {
            return error(stderr, &format!("cannot write `{}`: {e}", c.display()));
        }
        written.push(crate::pipeline::wrote(c, svg.len()));
    }
    if o.json {
        let out = RunJson {
            scheduler: o.scheduler,
            interrupt: o.interrupt,
            stats: &st,
            train_s: built.train_s,
            schedule: rows,
        };
        let _ = serde_json::to_writer_pretty(&mut *stdout, &out);
        let _ = writeln!(stdout);
    } else {
        let _ = writeln!(
            stdout,
            "cell `{}`, scheduler {}, {} cycles",
            aut.spec().name,
            o.scheduler,
            o.cycles
        );
        let _ = writeln!(stdout, "  completed   {}", st.completed);
        let _ = writeln!(stdout, "  overall     {:.1} s", st.overall_s);
        if st.completed == 0 {
            let _ = writeln!(stdout, "  average     - (no cycle completed)");
        } else {
            let _ = writeln!(stdout, "  average     {:.3} s", st.avg_s);
            let _ = writeln!(
                stdout,
                "  min / max   {:.1} s / {:.1} s",
                st.min_s, st.max_s
            );
        }
        let _ = writeln!(
            stdout,
            "  training    {:.3} s, run {:.3} s",
            built.train_s, st.run_s
        );
        if o.check {
            let _ = writeln!(
                stdout,
                "  monitor     {}",
                crate::pipeline::count(st.violations, "violation")
            );
        }
        if st.completed > 0 {
            let _ = writeln!(stdout, "best cycle ({:.1} s):", st.min_s);
            let _ = writeln!(
                stdout,
                "  {:<8} {:<12} {:>8} {:>8}",
                "robot", "task", "start", "end"
            );
            for r in &rows {
                let _ = writeln!(
                    stdout,
                    "  {:<8} {:<12} {:>8.1} {:>8.1}",
                    r.robot, r.task, r.start_s, r.end_s
                );
            }
        }
    }
    for w in &written {
        if o.json {
            let _ = writeln!(stderr, "{w}");
        } else {
            let _ = writeln!(stdout, "{w}");
        }
    }
    if o.check && st.violations > 0 {
        let _ = writeln!(
            stderr,
            "error: the monitor saw {} violations ({})",
            st.violations,
            st.first_violation.as_deref().unwrap_or("")
        );
        return 1;
    }
    if st.completed < st.cycles {
        let _ = writeln!(
            stderr,
            "warning: {} of {} cycles did not complete",
            st.cycles - st.completed,
            st.cycles
        );
    }
    0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stochastic_fallbacks_scale_with_the_cell_past_full_size() {
        // Up to FULL_SIZE (the underbody cell is 48) nothing changes.
        for size in [1, 48, FULL_SIZE] {
            assert_eq!(
                scaled(size, EXACT_STATES as u64, 10_000, 2),
                EXACT_STATES as u64
            );
            assert_eq!(scaled(size, REPLAN_BUDGET, 50, 1), REPLAN_BUDGET);
        }
        // 10 x 40: a sixteenth of the states, a quarter of the re-plan budget.
        assert_eq!(scaled(400, EXACT_STATES as u64, 10_000, 2), 125_000);
        assert_eq!(scaled(400, REPLAN_BUDGET, 50, 1), 500);
        assert_eq!(scaled(400, 2000, 50, 2), 125);
        // 20 x 200: the floors.
        assert_eq!(scaled(4000, EXACT_STATES as u64, 10_000, 2), 10_000);
        assert_eq!(scaled(4000, REPLAN_BUDGET, 50, 1), 50);
        assert_eq!(scaled(4000, 2000, 50, 2), 50);
        // Never above full, even with a floor above it.
        assert_eq!(scaled(4000, 30, 50, 2), 30);
    }
}
