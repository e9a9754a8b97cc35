//! The schedulers side by side, and how they scale. Four tables:
//!
//! - `underbody`: training time (2000 episodes for the learned ones) and decisions per
//!   second while running 500 cycles, on the underbody cell with the seed's 1.25 %
//!   interruptions and without;
//! - `10x40`: generated cells of 10 robots and 40 tasks (`cellc gen --robots 10 --tasks
//!   40 --seed S`, seeds 0 to 2): ql's training time for 2000 episodes (without the
//!   warm start), its table and rollout work, the cycle of greedy, mcts, ql (both as
//!   the registry builds them: started from the search's schedule) and the search's
//!   schedule (`cellc optimal`) and the best learned scheduler's gap to it;
//! - `compare`: the wall time of `cellc compare --cycles 200` on the same cells;
//! - `20x200`: generated cells of 20 robots and 200 tasks (seeds 0 and 1): the set-up,
//!   the median and largest time of one decision of greedy and of ql (after its bounded
//!   training), and the time of one cycle of mcts and of ql (`run --cycles 1`).
//!
//! Medians over the seeds close each table. Run with `cargo bench -p cellc-cli --bench
//! sched`; arguments after `--` keep only the tables named, e.g. `-- 10x40 compare`.
//! Everything is deterministic but the times.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use cell_runtime::model::automaton::{Action, Automaton, State};
use cell_runtime::plan::search::{self, SearchOptions};
use cell_runtime::sched::Evaluator;
use cell_runtime::sim::{PathRng, Scheduler};
use cellc::api::compile::prepare;
use cellc::api::cycles::run_cycles;
use cellc::api::progress::Silent;
use cellc::api::schedulers::build;
use cellc::generate::{GenOptions, generate};
use codespan_reporting::term::termcolor::NoColor;

const SCHEDULERS: &[&str] = &["random", "greedy", "mcts", "ql-paper", "ql", "optimal"];

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => (v[n / 2 - 1] + v[n / 2]) / 2.0,
    }
}

/// A scheduler that times every decision of the one it wraps.
struct Timed<'a> {
    inner: &'a mut dyn Scheduler,
    times: Vec<f64>,
}

impl Scheduler for Timed<'_> {
    fn choose(&mut self, s: &State, allowed: &[Action], rng: &mut PathRng) -> usize {
        let t = Instant::now();
        let i = self.inner.choose(s, allowed, rng);
        self.times.push(t.elapsed().as_secs_f64());
        i
    }
}

fn gen_cell(dir: &Path, robots: usize, tasks: usize, seed: u64) -> PathBuf {
    let text = generate(&GenOptions {
        robots,
        tasks,
        seed,
        interrupt: 0.0,
    })
    .expect("the generator makes valid cells");
    let path = dir.join(format!("gen_{robots}x{tasks}_{seed}.cell"));
    std::fs::write(&path, text).expect("temporary directory writable");
    path
}

fn load(path: &Path) -> (Arc<Automaton>, Arc<Evaluator>) {
    match prepare(path, None) {
        Ok(x) => x,
        Err(e) => panic!("{}: {e}", path.display()),
    }
}

/// One cycle under scheduler `name` (built, trained where it learns): (cycle s,
/// build s, run s, decision times).
fn one_cycle(name: &str, aut: &Arc<Automaton>, ev: &Arc<Evaluator>) -> (f64, f64, f64, Vec<f64>) {
    let mut built = build(name, aut, ev, None, 0, &Silent).expect("known scheduler");
    let mut timed = Timed {
        inner: &mut *built.sched,
        times: Vec::new(),
    };
    let st = run_cycles(aut, &mut timed, 1, 0, false, &Silent);
    (st.avg_s, built.train_s, st.run_s, timed.times)
}

fn underbody() {
    let cell = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/underbody.cell");
    println!("## underbody: 500 cycles per scheduler");
    println!(
        "{:>10} {:>10} {:>10} {:>12} {:>14} {:>10}",
        "interrupt", "scheduler", "train s", "avg cycle s", "decisions/s", "cycles"
    );
    for interrupt in [None, Some(0.0)] {
        let Ok((aut, ev)) = prepare(&cell, interrupt) else {
            panic!("the underbody example must compile");
        };
        for name in SCHEDULERS {
            let mut built = build(name, &aut, &ev, None, 0, &Silent).expect("known scheduler");
            let cycles = 500;
            let st = run_cycles(&aut, &mut *built.sched, cycles, 0, false, &Silent);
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

fn ten_by_forty(dir: &Path) {
    println!("\n## 10 x 40: ql's training (2000 episodes) and the schedules found");
    println!(
        "{:>4} {:>9} {:>8} {:>12} {:>9} {:>8} {:>8} {:>8} {:>9} {:>7}",
        "seed",
        "ql_train",
        "table",
        "roll_steps",
        "greedy_s",
        "mcts_s",
        "ql_s",
        "search_s",
        "search_t",
        "gap_%"
    );
    let (mut train, mut gaps) = (Vec::new(), Vec::new());
    for seed in [0, 1, 2] {
        let path = gen_cell(dir, 10, 40, seed);
        let (aut, ev) = load(&path);
        let mut q = cell_runtime::sched::ql::QLearning::new(ev.clone(), Default::default());
        let t = Instant::now();
        q.train(0x7261_696e, |_| {});
        let train_s = t.elapsed().as_secs_f64();
        let (greedy_s, ..) = one_cycle("greedy", &aut, &ev);
        let (mcts_s, ..) = one_cycle("mcts", &aut, &ev);
        let (ql_s, ..) = one_cycle("ql", &aut, &ev);
        // The search as `cellc optimal` runs it (its default step budget).
        let t = Instant::now();
        let opts = SearchOptions {
            max_steps: Some(search::default_steps(&aut)),
            ..Default::default()
        };
        let r = search::optimal(&aut, &opts).expect("deterministic cell");
        let search_t = t.elapsed().as_secs_f64();
        let search_s = r.cycle_ticks.map_or(f64::NAN, |c| c as f64 * aut.tick_s());
        let learned = mcts_s.min(ql_s);
        let gap = 100.0 * (learned - search_s) / search_s;
        println!(
            "{:>4} {:>8.2}s {:>8} {:>12} {:>9.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2}s {:>7.2}",
            seed,
            train_s,
            q.table_len(),
            q.memo().steps,
            greedy_s,
            mcts_s,
            ql_s,
            search_s,
            search_t,
            gap
        );
        train.push(train_s);
        gaps.push(gap);
    }
    println!(
        "median: ql training {:.2} s; best learned (mcts or ql) {:+.2} % from the search's schedule",
        median(&mut train),
        median(&mut gaps)
    );
}

fn compare_200(dir: &Path) {
    println!("\n## cellc compare --cycles 200 at 10 x 40 (every scheduler, monitor on)");
    println!("{:>4} {:>9}", "seed", "wall_s");
    let mut walls = Vec::new();
    for seed in [0, 1, 2] {
        let path = gen_cell(dir, 10, 40, seed);
        let t = Instant::now();
        let mut out = Vec::new();
        let mut err = NoColor::new(Vec::new());
        let args = [
            "cellc".to_string(),
            "compare".into(),
            path.display().to_string(),
            "--cycles".into(),
            "200".into(),
            "--json".into(),
        ];
        let code = cellc_cli::run(args, &mut out, &mut err);
        assert_eq!(code, 0, "{}", String::from_utf8_lossy(&err.into_inner()));
        let wall = t.elapsed().as_secs_f64();
        println!("{:>4} {:>8.2}s", seed, wall);
        walls.push(wall);
    }
    println!("median: {:.2} s", median(&mut walls));
}

fn twenty_by_two_hundred(dir: &Path) {
    println!("\n## 20 x 200: decisions and one cycle");
    println!(
        "{:>4} {:>8} {:>10} {:>12} {:>12} {:>9} {:>12} {:>12} {:>9} {:>9} {:>9}",
        "seed",
        "setup_s",
        "scheduler",
        "median_ms",
        "max_ms",
        "decisions",
        "train_s",
        "run_s",
        "cycle_s",
        "",
        ""
    );
    let (mut g_med, mut q_med, mut m_cycle, mut q_cycle) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for seed in [0, 1] {
        let path = gen_cell(dir, 20, 200, seed);
        let t = Instant::now();
        let (aut, ev) = load(&path);
        let setup = t.elapsed().as_secs_f64();
        for name in ["greedy", "ql", "mcts"] {
            let (cycle_s, train_s, run_s, mut times) = one_cycle(name, &aut, &ev);
            let n = times.len();
            let max = times.iter().copied().fold(0.0, f64::max);
            let med = median(&mut times);
            println!(
                "{:>4} {:>8.1} {:>10} {:>12.3} {:>12.3} {:>9} {:>12.2} {:>12.2} {:>9.2}",
                seed,
                setup,
                name,
                1e3 * med,
                1e3 * max,
                n,
                train_s,
                run_s,
                cycle_s
            );
            match name {
                "greedy" => g_med.push(1e3 * med),
                "ql" => {
                    q_med.push(1e3 * med);
                    q_cycle.push(train_s + run_s);
                }
                _ => m_cycle.push(train_s + run_s),
            }
        }
    }
    println!(
        "median: decision greedy {:.3} ms, ql {:.3} ms; one cycle (training included) ql {:.1} s, mcts {:.1} s",
        median(&mut g_med),
        median(&mut q_med),
        median(&mut q_cycle),
        median(&mut m_cycle)
    );
}

fn main() {
    let only: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let want = |t: &str| only.is_empty() || only.iter().any(|o| o == t);
    let dir = std::env::temp_dir().join(format!("cellc-bench-sched-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    if want("underbody") {
        underbody();
    }
    if want("10x40") {
        ten_by_forty(&dir);
    }
    if want("compare") {
        compare_200(&dir);
    }
    if want("20x200") {
        twenty_by_two_hundred(&dir);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
