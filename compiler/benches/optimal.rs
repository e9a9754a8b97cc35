//! Where the optimum stops being provable: `cellc optimal` over generated cells
//! (`cellc gen`, no interruptions), from 2 robots × 8 tasks to 6 × 30, with a time
//! budget per cell. Prints a table: proven or not, cycle time, lower bound, the
//! bound at the start, the greedy seed, gap,
//! expanded states, seconds. Run with `cargo bench -p cellc --bench optimal`.

use cell_runtime::automaton::Automaton;
use cell_runtime::search::{SearchOptions, optimal};
use cellc::generate::{GenOptions, generate};
use codespan_reporting::term::termcolor::NoColor;
use std::time::Duration;

fn main() {
    let sizes: [(usize, usize, u64); 11] = [
        (2, 8, 10),
        (2, 12, 10),
        (3, 10, 10),
        (3, 12, 10),
        (3, 16, 10),
        (4, 12, 10),
        (4, 16, 10),
        (4, 20, 10),
        (5, 24, 10),
        (6, 24, 10),
        (6, 30, 10),
    ];
    let dir = std::env::temp_dir().join(format!("cellc-bench-optimal-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    println!(
        "{:>6} {:>5} {:>7} {:>6} {:>9} {:>9} {:>9} {:>9} {:>7} {:>10} {:>7}",
        "robots",
        "tasks",
        "budget",
        "proven",
        "cycle_s",
        "bound_s",
        "root_s",
        "greedy_s",
        "gap_%",
        "expanded",
        "secs"
    );
    for (robots, tasks, budget) in sizes {
        let text = match generate(&GenOptions {
            robots,
            tasks,
            seed: 1,
            interrupt: 0.0,
        }) {
            Ok(t) => t,
            Err(e) => {
                println!("{robots} x {tasks}: gen failed: {e}");
                continue;
            }
        };
        let path = dir.join(format!("gen_{robots}x{tasks}.cell"));
        if std::fs::write(&path, text).is_err() {
            continue;
        }
        let mut err = NoColor::new(Vec::new());
        let Ok((_, _, spec)) = cellc::pipeline::compile_spec(&path, Some(0.0), &mut err) else {
            println!("{robots} x {tasks}: does not compile");
            continue;
        };
        let aut = Automaton::new(&spec).expect("valid spec");
        // The bench measures what a wall-clock budget buys: no step budget.
        let opts = SearchOptions {
            time_limit: Some(Duration::from_secs(budget)),
            max_steps: None,
            ..Default::default()
        };
        let r = optimal(&aut, &opts).expect("deterministic");
        let t = spec.tick_s;
        let c = r.cycle_ticks.map_or(f64::NAN, |c| c as f64 * t);
        let lb = r.lower_bound_ticks as f64 * t;
        println!(
            "{:>6} {:>5} {:>6}s {:>6} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>7.1} {:>10} {:>7.2}",
            robots,
            tasks,
            budget,
            r.proven,
            c,
            lb,
            r.root_bound_ticks as f64 * t,
            r.greedy_ticks.map_or(f64::NAN, |g| g as f64 * t),
            if lb > 0.0 { 100.0 * (c - lb) / lb } else { 0.0 },
            r.expanded,
            r.seconds
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
