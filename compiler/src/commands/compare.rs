//! `cellc compare`: every scheduler side by side in the seed's Table 4 layout, with the
//! improvement over random, the gap to the optimum (or the best lower bound) and the
//! optimum itself where it is known.

use std::io::Write;
use std::path::Path;

use codespan_reporting::term::termcolor::WriteColor;
use serde::Serialize;

use super::run::{SCHEDULERS, build, run_cycles, write_gantt};

#[derive(Serialize)]
pub struct CompareRow {
    pub scheduler: String,
    pub interrupt: f64,
    pub overall_s: f64,
    pub avg_s: f64,
    pub min_s: f64,
    pub max_s: f64,
    pub improvement_pct: f64,
    pub gap_pct: f64,
    pub train_s: f64,
    pub run_s: f64,
}

#[derive(Serialize)]
pub struct CompareJson {
    pub rows: Vec<CompareRow>,
    pub optimal_cycle_s: Option<f64>,
    pub lower_bound_s: f64,
}

pub struct CompareOptions<'a> {
    pub cycles: u64,
    pub interrupt: Option<f64>,
    pub seed: u64,
    pub gantt: Option<&'a Path>,
    pub json: bool,
}

pub fn run(
    path: &Path,
    o: &CompareOptions,
    stdout: &mut dyn Write,
    stderr: &mut dyn WriteColor,
) -> i32 {
    let (aut, ev) = match super::run::prepare(path, o.interrupt, stderr) {
        Ok(x) => x,
        Err(c) => return c,
    };
    let interrupt = aut
        .spec()
        .robots
        .iter()
        .map(|r| r.interrupt)
        .fold(0.0, f64::max);
    let mut lower_bound_s = ev.lower_bound(&aut.initial()) as f64 * aut.tick_s();
    let mut stats = Vec::new();
    let mut optimal_cycle_s = None;
    let mut best_events = (f64::INFINITY, String::new(), Vec::new());
    for name in SCHEDULERS {
        let mut built = match build(name, &aut, &ev, None, o.seed) {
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
        let st = run_cycles(&aut, &mut *built.sched, o.cycles, o.seed, true);
        if st.violations > 0 {
            let _ = writeln!(
                stderr,
                "error: {name}: the monitor saw {} violations",
                st.violations
            );
            return 1;
        }
        if name != "optimal" && name != "random" && st.min_s < best_events.0 {
            best_events = (st.min_s, name.to_string(), st.best_events.clone());
        }
        stats.push((name, st, built.train_s));
    }
    let random_avg = stats
        .iter()
        .find(|s| s.0 == "random")
        .map_or(f64::NAN, |s| s.1.avg_s);
    let reference = optimal_cycle_s.unwrap_or(lower_bound_s);
    let rows: Vec<CompareRow> = stats
        .iter()
        .map(|(name, st, train_s)| CompareRow {
            scheduler: name.to_string(),
            interrupt,
            overall_s: st.overall_s,
            avg_s: st.avg_s,
            min_s: st.min_s,
            max_s: st.max_s,
            improvement_pct: 100.0 * (random_avg - st.avg_s) / random_avg,
            gap_pct: 100.0 * (st.avg_s - reference) / reference,
            train_s: *train_s,
            run_s: st.run_s,
        })
        .collect();
    if let Some(g) = o.gantt {
        let title = format!(
            "{}: best cycle ({}, {:.1} s)",
            aut.spec().name,
            best_events.1,
            best_events.0
        );
        if let Err(e) = write_gantt(&aut, &title, &best_events.2, g) {
            let _ = writeln!(stderr, "error: {e}");
            return 2;
        }
    }
    let out = CompareJson {
        rows,
        optimal_cycle_s,
        lower_bound_s,
    };
    if o.json {
        let _ = serde_json::to_writer_pretty(&mut *stdout, &out);
        let _ = writeln!(stdout);
        return 0;
    }
    let _ = writeln!(
        stdout,
        "cell `{}`, {} cycles, interruption probability {:.2} %",
        aut.spec().name,
        o.cycles,
        100.0 * interrupt
    );
    let _ = writeln!(
        stdout,
        "| scheduler | overall (s) | average (s) | min (s) | max (s) | vs random | gap to {} | train (s) | run (s) |",
        if optimal_cycle_s.is_some() {
            "optimum"
        } else {
            "lower bound"
        }
    );
    let _ = writeln!(stdout, "|---|---:|---:|---:|---:|---:|---:|---:|---:|");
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
            "| {} | {:.1} | {} | {} | {} | {} | {} | {:.3} | {:.3} |",
            r.scheduler,
            r.overall_s,
            num(r.avg_s, 3, "", false),
            num(r.min_s, 1, "", false),
            num(r.max_s, 1, "", false),
            num(r.improvement_pct, 1, " %", true),
            num(r.gap_pct, 2, " %", true),
            r.train_s,
            r.run_s
        );
    }
    if lower_bound_s.is_infinite() {
        let _ = writeln!(stdout, "no cycle can complete (the search proves it)");
    } else if let Some(x) = optimal_cycle_s {
        let _ = writeln!(stdout, "optimum {x:.3} s; lower bound {lower_bound_s:.3} s");
    } else {
        let _ = writeln!(stdout, "optimum unknown; lower bound {lower_bound_s:.3} s");
    }
    0
}
