//! The seed paper's Table 3 on generated cells: SPRT time for
//! `P >= 0.98 [F cycle_completed]` (alpha = beta = delta = 0.01), time per path, path
//! lengths (actions) and steps per second on one core, and the speed-up of a second
//! core (rayon pools of 1 and 2 threads side by side). Medians of several runs.
//!
//! `cargo bench -p cellc --bench table3` (`-- quick` for fewer runs).

use std::time::Instant;

use cell_runtime::model::automaton::Automaton;
use cell_runtime::sim::props::{PathFormula, StateExpr};
use cell_runtime::sim::smc::{self, Comparison, SmcOptions, SprtParams};
use cell_runtime::sim::{Random, Simulator, path_rng, simulate_many};
use cellc::generate::{GenOptions, generated_spec};

const GRID: [(usize, usize); 21] = [
    (2, 8),
    (2, 12),
    (2, 20),
    (2, 30),
    (2, 40),
    (3, 12),
    (3, 30),
    (3, 40),
    (4, 12),
    (4, 30),
    (4, 40),
    (5, 30),
    (5, 50),
    (6, 30),
    (6, 40),
    (7, 50),
    (7, 60),
    (8, 40),
    (9, 50),
    (10, 40),
    (20, 200),
];

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn automaton(robots: usize, tasks: usize) -> Automaton {
    let spec = generated_spec(&GenOptions {
        robots,
        tasks,
        seed: 1,
        interrupt: 0.0125,
    })
    .expect("the generator accepts the grid");
    Automaton::new(&spec).unwrap()
}

fn main() {
    let quick = std::env::args().any(|a| a == "quick");
    let runs = if quick { 3 } else { 7 };
    let pool = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    };
    let (one, two) = (pool(1), pool(2));
    let formula = PathFormula::eventually(StateExpr::CycleCompleted);
    println!(
        "{:>9} {:>11} {:>6} {:>12} {:>8} {:>5} {:>5} {:>10} {:>8}",
        "cell", "SPRT ms", "paths", "us/path", "avg len", "min", "max", "Msteps/s", "2-core"
    );
    for (r, t) in GRID {
        let aut = automaton(r, t);
        // SPRT on one core.
        let mut sprt_ms = Vec::new();
        let mut samples = 0;
        for _ in 0..runs {
            let t0 = Instant::now();
            let res = one.install(|| {
                smc::sprt(
                    &aut,
                    &Random,
                    &formula,
                    Comparison::Ge,
                    0.98,
                    &SprtParams::default(),
                    &SmcOptions::default(),
                )
            });
            sprt_ms.push(t0.elapsed().as_secs_f64() * 1e3);
            samples = res.map_or(0, |x| x.samples);
        }
        // Paths on one core, in this thread.
        let n = if r * t > 1000 { 200 } else { 2000 };
        let mut sim = Simulator::new(&aut);
        let (mut steps, mut lo, mut hi) = (0u64, u64::MAX, 0u64);
        let mut per_path = Vec::new();
        let mut rate = Vec::new();
        for run in 0..runs {
            let mut s = 0;
            let t0 = Instant::now();
            for i in 0..n {
                let p = sim.run(&mut Random, &mut path_rng(run as u64, i), &mut ());
                s += p.steps;
                lo = lo.min(p.steps);
                hi = hi.max(p.steps);
            }
            let secs = t0.elapsed().as_secs_f64();
            per_path.push(secs / n as f64 * 1e6);
            rate.push(s as f64 / secs / 1e6);
            steps += s;
        }
        // One against two threads on the same paths.
        let m = 4 * n;
        let time_in = |p: &rayon::ThreadPool| {
            median(
                (0..runs)
                    .map(|_| {
                        let t0 = Instant::now();
                        p.install(|| simulate_many(&aut, &Random, 9, m, 10_000));
                        t0.elapsed().as_secs_f64()
                    })
                    .collect(),
            )
        };
        let speedup = time_in(&one) / time_in(&two);
        println!(
            "{:>9} {:>11.3} {:>6} {:>12.2} {:>8.1} {:>5} {:>5} {:>10.2} {:>7.2}x",
            format!("{r}x{t}"),
            median(sprt_ms),
            samples,
            median(per_path),
            steps as f64 / (n * runs as u64) as f64,
            lo,
            hi,
            median(rate),
            speedup
        );
    }
}
