//! `cellc compare`: every scheduler side by side in the seed's Table 4 layout, with the
//! improvement over random, the gap to the optimum (or the best lower bound) and the
//! optimum itself where it is known.

use std::io::Write;
use std::path::PathBuf;

use codespan_reporting::term::termcolor::WriteColor;
use serde::Serialize;

use std::sync::Arc;

use cell_runtime::model::automaton::Automaton;
use cell_runtime::sched::Evaluator;
use cell_runtime::sim::TraceEvent;
use cellc::api::cycles::{RunStats, run_cycles};
use cellc::api::schedulers::{SCHEDULERS, build};

use crate::common::{prepare, write_gantt};
use crate::progress::Terminal;

#[derive(Serialize)]
pub struct CompareRow {
    pub scheduler: String,
    pub interrupt: f64,
    pub overall_s: f64,
    pub avg_s: f64,
    /// Half width of the 95 % confidence interval of `avg_s`.
    pub ci95_s: f64,
    pub min_s: f64,
    pub max_s: f64,
    pub improvement_pct: f64,
    pub gap_pct: f64,
    /// The gap lies within the average's confidence interval: no evidence of a
    /// difference from the reference (the optimum, or the best bound).
    pub gap_within_noise: bool,
    pub train_s: f64,
    pub run_s: f64,
    /// `--exact`: the expected cycle time of the scheduler's own chain (`explore
    /// --scheduler`), with its guaranteed relative error; absent without `--exact`,
    /// `null` where the chain has more than `--max-states` states.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub exact_s: Option<Option<f64>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub exact_error: Option<Option<f64>>,
    /// The chain's states, or why there is no exact value.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub exact_states: Option<Option<u64>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub exact_note: Option<String>,
}

#[derive(Serialize)]
pub struct CompareJson {
    pub rows: Vec<CompareRow>,
    pub optimal_cycle_s: Option<f64>,
    /// The best bound known on every scheduler's mean: the optimum when it is known.
    pub lower_bound_s: f64,
    /// Each robot's interruption probability, in robot order.
    pub interrupt_per_robot: Vec<(String, f64)>,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The cell file
    pub file: PathBuf,
    /// Number of cycles per scheduler (at least 1)
    #[arg(long, default_value_t = 2000, value_parser = crate::common::at_least_one)]
    pub cycles: u64,
    /// Override every robot's interruption probability, in [0, 1]
    #[arg(long)]
    pub interrupt: Option<f64>,
    /// Seed of every random choice
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write a Gantt chart of the best learned cycle here (SVG)
    #[arg(long)]
    pub gantt: Option<PathBuf>,
    /// Print the results as JSON on stdout
    #[arg(long)]
    pub json: bool,
    /// Also give each scheduler's expected cycle time exactly, with a guaranteed error,
    /// on the chain it induces (as `explore --scheduler` does), where that chain has at
    /// most --max-states states
    #[arg(long)]
    pub exact: bool,
    /// With --exact: the largest chain explored, per scheduler (roughly 100 bytes a
    /// state while it is explored)
    #[arg(long, default_value_t = 2_000_000, requires = "exact")]
    pub max_states: usize,
}

/// `--exact`: one scheduler's exact expected cycle time on its chain.
#[derive(Clone, Debug, Default)]
struct Exact {
    seconds: Option<f64>,
    error: Option<f64>,
    states: Option<u64>,
    note: Option<String>,
}

/// The chain `sched` induces on `aut` (the whole MDP read uniformly for `random`),
/// explored up to `max_states`, and its expected cycle time. The scheduler is a copy
/// of the one that ran the cycles, so a scheduler that remembers its decisions (mcts)
/// decides as it did in every state the cycles met.
fn exact_cycle(
    aut: &Automaton,
    name: &str,
    sched: &mut dyn cell_runtime::sim::Scheduler,
    max_states: usize,
    seed: u64,
) -> Exact {
    match cellc::api::chain::chain_of(aut, name, sched, max_states, seed) {
        Ok(chain) => {
            let cycle = chain.cycle_interval(aut, name == "random");
            let (seconds, error) = cycle.seconds_and_error(aut.tick_s());
            Exact {
                seconds,
                error,
                states: Some(chain.space.stats().states),
                note: None,
            }
        }
        Err(e) => Exact {
            note: Some(e.to_string()),
            ..Exact::default()
        },
    }
}

/// Every scheduler's cycles, in the order of [`SCHEDULERS`].
struct Measured {
    stats: Vec<(&'static str, RunStats, f64, Option<Exact>)>,
    optimal_cycle_s: Option<f64>,
    lower_bound_s: f64,
    /// The best learned cycle: its time, its scheduler and its trace.
    best_events: (f64, String, Vec<TraceEvent>),
}

/// Build each scheduler and run its cycles under the monitor; exit code 1 on a
/// violation.
fn measure(
    o: &Args,
    aut: &Arc<Automaton>,
    ev: &Arc<Evaluator>,
    stderr: &mut dyn WriteColor,
) -> Result<Measured, i32> {
    let mut lower_bound_s = ev.lower_bound(&aut.initial()) as f64 * aut.tick_s();
    let mut stats = Vec::new();
    let mut optimal_cycle_s = None;
    let mut best_events = (f64::INFINITY, String::new(), Vec::new());
    // On a large cell a scheduler takes seconds to minutes: say what runs, past a
    // second (stderr; stdout stays the table alone).
    let started = std::time::Instant::now();
    let slow = |t: &std::time::Instant| t.elapsed().as_secs_f64() >= 1.0;
    for (k, name) in SCHEDULERS.iter().enumerate() {
        let name = *name;
        if slow(&started) {
            let _ = writeln!(
                stderr,
                "compare: {name} ({} of {}), {:.1} s so far",
                k + 1,
                SCHEDULERS.len(),
                started.elapsed().as_secs_f64()
            );
        }
        let mut built = match build(name, aut, ev, None, o.seed, &Terminal) {
            Ok(b) => b,
            Err(e) => {
                let _ = writeln!(stderr, "warning: {name}: {e}");
                continue;
            }
        };
        if name == "optimal" {
            optimal_cycle_s = built.optimum.optimal_s;
            // The search's proven bound is at least the controller's bound.
            if let Some(lb) = built.optimum.lower_bound_s {
                lower_bound_s = lower_bound_s.max(lb);
            }
        }
        if let Some(n) = &built.note {
            let _ = writeln!(stderr, "note: {n}");
        }
        let st = run_cycles(aut, &mut *built.sched, o.cycles, o.seed, true, &Terminal);
        if st.violations > 0 {
            let _ = writeln!(
                stderr,
                "error: {name}: the monitor saw {} violations",
                st.violations
            );
            return Err(1);
        }
        if name != "optimal" && name != "random" && st.min_s < best_events.0 {
            best_events = (st.min_s, name.to_string(), st.best_events.clone());
        }
        let exact = o.exact.then(|| {
            if slow(&started) {
                let _ = writeln!(
                    stderr,
                    "compare: {name}'s chain, exactly (at most {} states)",
                    o.max_states
                );
            }
            let mut copy = built.sched.clone_box();
            exact_cycle(aut, name, &mut *copy, o.max_states, o.seed)
        });
        stats.push((name, st, built.train_s, exact));
    }
    Ok(Measured {
        stats,
        optimal_cycle_s,
        lower_bound_s,
        best_events,
    })
}

pub fn run(a: &Args, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    let (path, o) = (&a.file, a);

    let (aut, ev) = match prepare(path, o.interrupt, stderr) {
        Ok(x) => x,
        Err(c) => return c,
    };
    let interrupt = aut
        .spec()
        .robots
        .iter()
        .map(|r| r.interrupt)
        .fold(0.0, f64::max);
    let Measured {
        stats,
        optimal_cycle_s,
        mut lower_bound_s,
        best_events,
    } = match measure(o, &aut, &ev, stderr) {
        Ok(m) => m,
        Err(code) => return code,
    };
    let random_avg = stats
        .iter()
        .find(|s| s.0 == "random")
        .map_or(f64::NAN, |s| s.1.avg_s);
    // The optimum, when known, is itself the best bound on every scheduler's mean.
    if let Some(x) = optimal_cycle_s {
        lower_bound_s = lower_bound_s.max(x);
    }
    let reference = optimal_cycle_s.unwrap_or(lower_bound_s);
    let rows: Vec<CompareRow> = stats
        .iter()
        .map(|(name, st, train_s, exact)| CompareRow {
            scheduler: name.to_string(),
            interrupt,
            overall_s: st.overall_s,
            avg_s: st.avg_s,
            ci95_s: st.ci95_s,
            min_s: st.min_s,
            max_s: st.max_s,
            improvement_pct: 100.0 * (random_avg - st.avg_s) / random_avg,
            gap_pct: 100.0 * (st.avg_s - reference) / reference,
            gap_within_noise: (st.avg_s - reference).abs() <= st.ci95_s,
            train_s: *train_s,
            run_s: st.run_s,
            exact_s: exact.as_ref().map(|e| e.seconds),
            exact_error: exact.as_ref().map(|e| e.error),
            exact_states: exact.as_ref().map(|e| e.states),
            exact_note: exact.as_ref().and_then(|e| e.note.clone()),
        })
        .collect();
    let mut wrote = None;
    if let Some(g) = &o.gantt {
        let title = format!(
            "{}: best cycle ({}, {:.1} s)",
            aut.spec().name,
            best_events.1,
            best_events.0
        );
        match write_gantt(&aut, &title, &best_events.2, g) {
            Ok(n) => wrote = Some(crate::common::wrote(g, n)),
            Err(e) => {
                let _ = writeln!(stderr, "error: {e}");
                return 2;
            }
        }
    }
    let out = CompareJson {
        rows,
        optimal_cycle_s,
        lower_bound_s,
        interrupt_per_robot: aut
            .spec()
            .robots
            .iter()
            .map(|r| (r.name.clone(), r.interrupt))
            .collect(),
    };
    if o.json {
        let _ = serde_json::to_writer_pretty(&mut *stdout, &out);
        let _ = writeln!(stdout);
        if let Some(w) = &wrote {
            let _ = writeln!(stderr, "{w}");
        }
        return 0;
    }
    print_table(&aut.spec().name, o.cycles, &out, stdout);
    if let Some(w) = &wrote {
        let _ = writeln!(stdout, "{w}");
    }
    0
}

/// "interruption probability 1.25 %" when every robot has the same, else the rates per
/// robot (a range when there are many robots).
/// The table of `cellc compare` (Markdown), with the optimum or the best bound.
fn print_table(name: &str, cycles: u64, out: &CompareJson, stdout: &mut dyn Write) {
    let _ = writeln!(
        stdout,
        "cell `{}`, {}, {}",
        name,
        cellc::text::count(cycles, "cycle"),
        interrupt_header(&out.interrupt_per_robot)
    );
    let exact = out.rows.iter().any(|r| r.exact_s.is_some());
    let _ = writeln!(
        stdout,
        "| scheduler | overall (s) | average ± 95 % (s) |{} min (s) | max (s) | vs random | gap to {} | train (s) | run (s) |",
        if exact { " exact (s) |" } else { "" },
        if out.optimal_cycle_s.is_some() {
            "optimum"
        } else {
            "lower bound"
        }
    );
    let _ = writeln!(
        stdout,
        "|---|---:|---:|{}---:|---:|---:|---:|---:|---:|",
        if exact { "---:|" } else { "" }
    );
    // A scheduler that completed no cycle has no average: "-" (null in the JSON).
    let num = |x: f64, prec: usize, unit: &str, sign: bool| {
        if !x.is_finite() {
            "-".to_string()
        } else if sign {
            format!("{x:+.prec$}{unit}")
        } else {
            format!("{x:.prec$}{unit}")
        }
    };
    for r in &out.rows {
        let _ = writeln!(
            stdout,
            "| {} | {:.1} | {} |{} {} | {} | {} | {} | {:.3} | {:.3} |",
            r.scheduler,
            r.overall_s,
            if r.ci95_s.is_finite() {
                format!("{} ± {:.3}", num(r.avg_s, 3, "", false), r.ci95_s)
            } else {
                num(r.avg_s, 3, "", false)
            },
            if exact { exact_cell(r) } else { String::new() },
            num(r.min_s, 1, "", false),
            num(r.max_s, 1, "", false),
            num(r.improvement_pct, 1, " %", true),
            if r.gap_within_noise {
                format!("{} (within noise)", num(r.gap_pct, 2, " %", true))
            } else {
                num(r.gap_pct, 2, " %", true)
            },
            r.train_s,
            r.run_s
        );
    }
    if out.lower_bound_s.is_infinite() {
        let _ = writeln!(stdout, "no cycle can complete (the search proves it)");
    } else if let Some(x) = out.optimal_cycle_s {
        let _ = writeln!(
            stdout,
            "optimum {x:.3} s (exact), the best bound on every scheduler's mean"
        );
    } else {
        // Every scheduler's exact expected cycle time (its proved upper end) is at
        // least the optimum: the best of them bounds it from above.
        let best = out
            .rows
            .iter()
            .filter(|r| r.scheduler != "random")
            .filter_map(|r| {
                let (x, e) = (r.exact_s.flatten()?, r.exact_error.flatten()?);
                Some((x * (1.0 + e), r.scheduler.as_str()))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0));
        match best {
            Some((u, name)) => {
                let _ = writeln!(
                    stdout,
                    "optimum in [{:.3}, {u:.6}] s: the best lower bound known, and {name}'s exact expected cycle time (a scheduler's, so at least the optimum)",
                    out.lower_bound_s
                );
            }
            None => {
                let _ = writeln!(
                    stdout,
                    "optimum unknown; best lower bound known {:.3} s",
                    out.lower_bound_s
                );
            }
        }
    }
    let _ = writeln!(
        stdout,
        "(± : 95 % confidence interval of the average; within noise: the gap is inside it)"
    );
    if exact {
        let _ = writeln!(
            stdout,
            "(exact: the expected cycle time of the scheduler's own chain, relative error \
             guaranteed below the figure after ±; \"-\": the chain is larger than --max-states)"
        );
        for r in &out.rows {
            if let Some(n) = &r.exact_note {
                let _ = writeln!(stdout, "{}: no exact value: {n}", r.scheduler);
            }
        }
    }
}

/// The `exact (s)` cell of a row: `11.670413 ± 1e-12` (the relative error bound).
fn exact_cell(r: &CompareRow) -> String {
    match (r.exact_s.flatten(), r.exact_error.flatten()) {
        (Some(x), Some(0.0)) => format!(" {x:.6} ± 0 |"),
        (Some(x), Some(e)) => format!(" {x:.6} ± {e:.0e} |"),
        (Some(x), None) => format!(" {x:.6} (no upper bound) |"),
        _ => " - |".to_string(),
    }
}

fn interrupt_header(rates: &[(String, f64)]) -> String {
    let lo = rates.iter().map(|r| r.1).fold(f64::INFINITY, f64::min);
    let hi = rates.iter().map(|r| r.1).fold(0.0, f64::max);
    if rates.is_empty() || lo == hi {
        return format!("interruption probability {:.2} %", 100.0 * hi);
    }
    if rates.len() <= 6 {
        let each: Vec<String> = rates
            .iter()
            .map(|(n, p)| format!("{n} {:.2} %", 100.0 * p))
            .collect();
        format!("interruption probability per robot: {}", each.join(", "))
    } else {
        format!(
            "interruption probability per robot from {:.2} % to {:.2} % (`cellc show` lists them)",
            100.0 * lo,
            100.0 * hi
        )
    }
}
