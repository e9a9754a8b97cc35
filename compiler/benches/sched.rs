//! The schedulers side by side in one run: training time (2000 episodes for the
//! learned ones) and decisions per second while running 500 cycles, on the underbody
//! cell with the seed's 1.25 % interruptions and without.
//! Run with `cargo bench -p cellc --bench sched`; prints a table.

use std::path::Path;

use cellc::commands::run::{build, prepare, run_cycles};
use codespan_reporting::term::termcolor::NoColor;

const SCHEDULERS: &[&str] = &["random", "greedy", "mcts", "ql-paper", "ql", "optimal"];

fn main() {
    let cell = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/underbody.cell");
    println!(
        "{:>10} {:>10} {:>10} {:>12} {:>14} {:>10}",
        "interrupt", "scheduler", "train s", "avg cycle s", "decisions/s", "cycles"
    );
    for interrupt in [None, Some(0.0)] {
        let mut err = NoColor::new(Vec::new());
        let Ok((aut, ev)) = prepare(&cell, interrupt, &mut err) else {
            panic!("the underbody example must compile");
        };
        for name in SCHEDULERS {
            let mut built = build(name, &aut, &ev, None, 0).expect("known scheduler");
            let cycles = 500;
            let st = run_cycles(&aut, &mut *built.sched, cycles, 0, false);
            println!(
                "{:>10} {:>10} {:>10.3} {:>12.3} {:>14.0} {:>10}",
                interrupt.map_or("1.25 %".to_string(), |p| format!("{p}")),
                name,
                built.train_s,
                st.avg_s,
                st.decisions as f64 / st.run_s.max(1e-9),
                st.completed
            );
        }
    }
}
