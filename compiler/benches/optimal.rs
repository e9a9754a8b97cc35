//! How close `cellc optimal` gets at scale: the search over generated cells (`cellc
//! gen`, no interruptions) from 2 robots × 8 tasks to 20 × 200, each size with three
//! seeds of the generator and a wall-clock budget per cell (as `cellc optimal
//! --interrupt 0 --budget B`). Prints one row per cell (proven or not, cycle time,
//! lower bound, the bound at the start, the greedy seed, gap, expanded states, steps,
//! seconds) and, per size and budget, the medians over the seeds.
//!
//! Run with `cargo bench -p cellc --bench optimal`; the whole table takes about 25
//! minutes (most rows run to their budget: 60 s for 3 × 16 to 10 × 40 and 20 × 200,
//! 10 s for the small rows and for 10 × 40 and 20 × 200 once more). Arguments after
//! `--` keep only the sizes named, e.g. `cargo bench -p cellc --bench optimal -- 10x40
//! 20x200`.

use cell_runtime::model::automaton::Automaton;
use cell_runtime::plan::search::{SearchOptions, optimal};
use cellc::generate::{GenOptions, generate};
use std::time::Duration;

const SEEDS: [u64; 3] = [0, 1, 2];

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        f64::NAN
    } else if v.len() % 2 == 1 {
        v[v.len() / 2]
    } else {
        (v[v.len() / 2 - 1] + v[v.len() / 2]) / 2.0
    }
}

fn main() {
    // (robots, tasks, budget in seconds)
    let rows: [(usize, usize, u64); 10] = [
        (2, 8, 10),
        (3, 12, 10),
        (3, 16, 60),
        (4, 20, 60),
        (5, 24, 60),
        (6, 30, 60),
        (10, 40, 10),
        (10, 40, 60),
        (20, 200, 10),
        (20, 200, 60),
    ];
    let only: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let dir = std::env::temp_dir().join(format!("cellc-bench-optimal-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    println!(
        "{:>6} {:>5} {:>4} {:>7} {:>6} {:>9} {:>9} {:>9} {:>9} {:>7} {:>10} {:>10} {:>7}",
        "robots",
        "tasks",
        "seed",
        "budget",
        "proven",
        "cycle_s",
        "bound_s",
        "root_s",
        "greedy_s",
        "gap_%",
        "expanded",
        "steps",
        "secs"
    );
    let mut summary = Vec::new();
    for (robots, tasks, budget) in rows {
        let name = format!("{robots}x{tasks}");
        if !only.is_empty() && !only.contains(&name) {
            continue;
        }
        let (mut cycles, mut bounds, mut gaps, mut secs, mut proven) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), 0);
        for seed in SEEDS {
            let text = match generate(&GenOptions {
                robots,
                tasks,
                seed,
                interrupt: 0.0,
            }) {
                Ok(t) => t,
                Err(e) => {
                    println!("{name} seed {seed}: gen failed: {e}");
                    continue;
                }
            };
            let path = dir.join(format!("gen_{name}_{seed}.cell"));
            if std::fs::write(&path, text).is_err() {
                continue;
            }
            let Ok(cellc::api::compile::Program { spec, .. }) =
                cellc::api::compile::compile_file(&path, Some(0.0))
            else {
                println!("{name} seed {seed}: does not compile");
                continue;
            };
            let aut = Automaton::new(&spec).expect("valid spec");
            // What a wall-clock budget buys, as `--budget`: no step budget.
            let opts = SearchOptions {
                time_limit: Some(Duration::from_secs(budget)),
                max_steps: None,
                ..Default::default()
            };
            let r = optimal(&aut, &opts).expect("deterministic");
            let t = spec.tick_s;
            let c = r.cycle_ticks.map_or(f64::NAN, |c| c as f64 * t);
            let lb = r.lower_bound_ticks as f64 * t;
            let gap = if lb > 0.0 { 100.0 * (c - lb) / lb } else { 0.0 };
            println!(
                "{:>6} {:>5} {:>4} {:>6}s {:>6} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>7.1} {:>10} {:>10} {:>7.2}",
                robots,
                tasks,
                seed,
                budget,
                r.proven,
                c,
                lb,
                r.root_bound_ticks as f64 * t,
                r.greedy_ticks.map_or(f64::NAN, |g| g as f64 * t),
                gap,
                r.expanded,
                r.steps,
                r.seconds
            );
            cycles.push(c);
            bounds.push(lb);
            gaps.push(gap);
            secs.push(r.seconds);
            proven += r.proven as usize;
        }
        let n = cycles.len();
        summary.push((
            robots,
            tasks,
            budget,
            proven,
            n,
            median(&mut cycles),
            median(&mut bounds),
            median(&mut gaps),
            median(&mut secs),
        ));
    }
    println!();
    println!("medians over the seeds {SEEDS:?}:");
    println!(
        "{:>6} {:>5} {:>7} {:>8} {:>9} {:>9} {:>7} {:>7}",
        "robots", "tasks", "budget", "proven", "cycle_s", "bound_s", "gap_%", "secs"
    );
    for (robots, tasks, budget, proven, n, c, b, g, s) in summary {
        println!(
            "{:>6} {:>5} {:>6}s {:>8} {:>9.2} {:>9.2} {:>7.1} {:>7.2}",
            robots,
            tasks,
            budget,
            format!("{proven}/{n}"),
            c,
            b,
            g,
            s
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
