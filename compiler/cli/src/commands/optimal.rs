//! `cellc optimal`: the optimal (or best found) schedule with its distance to the
//! optimum or to a lower bound ([`cellc::api::optimal`] says how each kind of cell is
//! answered), as text or JSON, and its Gantt chart.

use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

use cell_runtime::plan::search::{self, SearchResult};
use cellc::api::optimal::{OptimalOptions, OptimalReport, optimal};
use codespan_reporting::term::termcolor::WriteColor;

use crate::common::{compile_spec, runnable_automaton, usage_error as error};
use crate::progress::Terminal;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The cell file
    pub file: PathBuf,
    /// Override every robot's interruption probability, in [0, 1]
    #[arg(long)]
    pub interrupt: Option<f64>,
    /// Time limit of the search, e.g. 10s, 500ms or 10min (none by default; given
    /// alone, it replaces the default step budget). It cuts the anytime search off
    /// early, and the output then says that its numbers depend on the machine's load
    #[arg(long, value_parser = parse_budget)]
    pub budget: Option<std::time::Duration>,
    /// Step budget of the search (every state generated or simulated counts one):
    /// a result within it is the same on every machine. Default: 4e8 over robots x
    /// tasks, within 2e4 and 4e6, unless `--budget` is given. The search also stops
    /// at 2 GiB of states and says so
    #[arg(long)]
    pub steps: Option<u64>,
    /// Seed of the search's local search and of the simulation of the re-planning
    /// policy
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Streams of the local search, one thread each. The result depends on it, on
    /// the seed and on the step budget, not on the machine
    #[arg(long, default_value_t = cell_runtime::plan::search::DEFAULT_THREADS,
          value_parser = parse_threads)]
    pub threads: usize,
    /// Write a Gantt chart of the schedule as SVG here
    #[arg(long)]
    pub gantt: Option<PathBuf>,
    /// Print the results as JSON on stdout
    #[arg(long)]
    pub json: bool,
}

/// Parse a budget: a number and any duration unit of the cell language (`ms`, `s`,
/// `min`, `h`; `10s`, `1.5 s`, `500ms`, `10min`), or a plain number of seconds.
pub fn parse_budget(s: &str) -> Result<Duration, String> {
    cellc::pipeline::parse_duration(s).map_err(|e| format!("budget {e}"))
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

pub fn run(a: &Args, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    let (_sources, _cell, spec) = match compile_spec(&a.file, a.interrupt, stderr) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let aut = match runnable_automaton(&spec, a.interrupt, stderr) {
        Ok(a) => a,
        Err(code) => return code,
    };
    let opts = OptimalOptions {
        budget: a.budget,
        steps: a.steps,
        seed: a.seed,
        threads: a.threads,
    };
    let out = match optimal(&aut, &opts, &Terminal) {
        Ok(out) => out,
        Err(e) => return error(stderr, &e),
    };
    for w in &out.warnings {
        let _ = writeln!(stderr, "warning: {w}");
    }
    let Some(res) = out.search.as_ref() else {
        return error(stderr, "internal error: no search result");
    };
    if let Some(p) = &a.gantt {
        let title = format!(
            "{}: {} schedule",
            spec.name,
            if res.proven { "optimal" } else { "best found" }
        );
        let robots: Vec<String> = spec.robots.iter().map(|r| r.name.clone()).collect();
        let tasks: Vec<String> = spec.tasks.iter().map(|t| t.name.clone()).collect();
        let svg =
            cellc::report::gantt::gantt_svg(&title, &robots, &tasks, &out.events, spec.tick_s);
        if let Err(e) = std::fs::write(p, svg) {
            return error(stderr, &format!("cannot write `{}`: {e}", p.display()));
        }
    }
    if a.json {
        let _ = serde_json::to_writer_pretty(&mut *stdout, &out);
        let _ = writeln!(stdout);
    } else {
        print_text(stdout, &spec.name, &out, res, spec.tick_s);
        if let Some(p) = &a.gantt {
            let _ = writeln!(stdout, "wrote {}", p.display());
        }
    }
    if out.cycle_s.is_none() { 1 } else { 0 }
}

fn print_text(w: &mut dyn Write, name: &str, out: &OptimalReport, res: &SearchResult, tick: f64) {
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
