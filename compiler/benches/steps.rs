//! Simulation steps per second on one core under the uniform random scheduler (the
//! path sampler of statistical model checking) on the underbody cell
//! (`examples/underbody.cell`, 4 robots x 12 tasks, 1.25 % interruptions, geometry-derived
//! conflicts), with the generated 4 x 12 cell of the Table 3 benchmark for comparison.
//! A step is one automaton transition (an assign, home, recover or advance).
//!
//! `cargo bench -p cellc --bench steps` (`-- quick` for fewer runs); prints a table.

use std::path::Path;
use std::time::Instant;

use cell_runtime::model::automaton::Automaton;
use cell_runtime::sim::{Random, Simulator, path_rng, simulate_many};
use cellc::generate::{GenOptions, generated_spec};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn underbody(interrupt: Option<f64>) -> Automaton {
    let cell = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/underbody.cell");
    let spec = match cellc::api::compile::compile_file(&cell, interrupt) {
        Ok(p) => p.spec,
        Err(e) => panic!("the underbody example must compile:\n{}", e.render()),
    };
    Automaton::new(&spec).unwrap()
}

fn generated(robots: usize, tasks: usize) -> Automaton {
    let spec = generated_spec(&GenOptions {
        robots,
        tasks,
        seed: 1,
        interrupt: 0.0125,
    })
    .expect("the generator accepts the cell");
    Automaton::new(&spec).unwrap()
}

/// Steps and median seconds of `runs` runs of `paths` paths each.
fn measure(runs: usize, mut run: impl FnMut(u64) -> u64) -> (u64, f64) {
    let mut steps = 0;
    let secs = median(
        (0..runs)
            .map(|k| {
                let t0 = Instant::now();
                steps = run(k as u64);
                t0.elapsed().as_secs_f64()
            })
            .collect(),
    );
    (steps, secs)
}

fn main() {
    let quick = std::env::args().any(|a| a == "quick");
    let (runs, paths) = if quick { (3, 5_000) } else { (9, 20_000) };
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let cells = [
        ("underbody", underbody(None)),
        ("underbody p=0", underbody(Some(0.0))),
        ("gen 4x12", generated(4, 12)),
    ];
    println!(
        "{:>14} {:>14} {:>7} {:>9} {:>10} {:>10}",
        "cell", "sampler", "paths", "steps", "median s", "M steps/s"
    );
    for (name, aut) in &cells {
        let row = |sampler: &str, (steps, secs): (u64, f64)| {
            println!(
                "{:>14} {:>14} {:>7} {:>9} {:>10.4} {:>10.2}",
                name,
                sampler,
                paths,
                steps,
                secs,
                steps as f64 / secs / 1e6
            );
        };
        // The single-threaded sampler: one simulator, path i from stream i.
        let mut sim = Simulator::new(aut);
        row(
            "Simulator",
            measure(runs, |k| {
                (0..paths)
                    .map(|i| sim.run(&mut Random, &mut path_rng(k, i), &mut ()).steps)
                    .sum()
            }),
        );
        // What SMC runs: simulate_many in a rayon pool of one thread.
        row(
            "many, 1 thread",
            measure(runs, |k| {
                one.install(|| simulate_many(aut, &Random, k, paths, 10_000))
                    .iter()
                    .map(|p| p.steps)
                    .sum()
            }),
        );
    }
}
