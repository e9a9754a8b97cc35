//! The model at run time, measured on its core (`cell_runtime::control::executor`, no I/O):
//!
//! - decision latency: the time from an event line handed to the executor to the
//!   commands it answers with (the shield, the ticks-left estimate, the scheduler's
//!   choices, the journal records), p50 and p99, for greedy, ql and mcts (its 400
//!   iterations, and `--decision-ms 1`: at most 1 ms per decision), on the
//!   underbody cell and on a generated cell of 10 robots and 40 tasks
//!   (`cellc gen --robots 10 --tasks 40`);
//! - throughput on replayed events: a journal of a greedy run replayed by
//!   `Executor::resume` (what a restart after a crash does), and the same events
//!   handed to a fresh executor line by line, deciding after each.
//!
//! The cell is played in-process by a small discrete-event loop: every phase takes the
//! model's duration, interruptions are drawn with the cell's probabilities.
//! Run with `cargo bench -p cellc-cli --bench serve`; prints a table. Targets: p99 below
//! 1 ms for greedy and ql, below 20 ms for mcts; replay above 10^5 events/s.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use cell_runtime::control::executor::journal::{self, Header};
use cell_runtime::control::executor::protocol::Event;
use cell_runtime::control::executor::{Config, Executor, Mode, Session};
use cell_runtime::model::automaton::{Automaton, Phase};
use cell_runtime::model::spec::HOME;
use cell_runtime::sched::Evaluator;
use cell_runtime::sched::mcts::{Mcts, MctsConfig};
use cell_runtime::sim::seeded_rng;
use cellc::api::compile::prepare;
use cellc::api::progress::Silent;
use cellc::api::schedulers::build;
use rand::Rng;

const HELLO: &str = r#"{"type":"hello","protocol":1,"role":"cell"}"#;

/// A cell played by a discrete-event loop against an executor.
struct Player {
    /// Per robot, the cell time its current phase ends (busy robots only).
    end: Vec<Option<f64>>,
    now: f64,
    rng: cell_runtime::sim::PathRng,
}

impl Player {
    fn new(n: usize, seed: u64) -> Player {
        Player {
            end: vec![None; n],
            now: 0.0,
            rng: seeded_rng(seed),
        }
    }

    /// Give every robot that became busy its end time.
    fn schedule(&mut self, x: &Executor) {
        let spec = x.automaton().spec();
        for (r, rs) in x.state().robots().iter().enumerate() {
            if !rs.phase.is_busy() {
                self.end[r] = None;
                continue;
            }
            if self.end[r].is_some() {
                continue;
            }
            let rob = &spec.robots[r];
            let ticks = match rs.phase {
                Phase::Moving | Phase::Returning => rob.move_time(rs.loc, rs.tgt.unwrap_or(HOME)),
                Phase::Working => rob.work_ticks[rs.loc as usize - 1],
                Phase::Repairing => rob.repair_ticks,
                Phase::Idle | Phase::Broken => 0,
            };
            self.end[r] = Some(self.now + ticks as f64 * spec.tick_s);
        }
    }

    /// The next event (the robot whose phase ends first), or `None` if nobody is busy.
    fn next(&mut self, x: &Executor) -> Option<String> {
        let spec = x.automaton().spec();
        let (r, t) = self
            .end
            .iter()
            .enumerate()
            .filter_map(|(r, e)| e.map(|t| (r, t)))
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        self.now = t;
        self.end[r] = None;
        let rs = x.state().robots()[r];
        let robot = spec.robots[r].name.clone();
        let name = |l| match spec.robots[r].task_at(l) {
            Some(t) => spec.tasks[t].name.clone(),
            None => "home".to_string(),
        };
        let e = match rs.phase {
            Phase::Moving | Phase::Returning => {
                let to = rs.tgt.unwrap_or(HOME);
                let p = spec.robots[r].interrupt;
                if rs.phase == Phase::Moving && to != HOME && self.rng.random::<f64>() < p {
                    Event::Interrupted {
                        robot,
                        at: name(to),
                        time: t,
                    }
                } else {
                    Event::Arrived {
                        robot,
                        at: name(to),
                        time: t,
                    }
                }
            }
            Phase::Working => Event::Done {
                robot,
                task: name(rs.loc),
                time: t,
            },
            Phase::Repairing => Event::Repaired { robot, time: t },
            Phase::Idle | Phase::Broken => return None,
        };
        Some(e.to_line())
    }
}

/// Play `events` events against an executor running `sched`; the latency of each
/// event in seconds, the event lines, and the journal text.
fn play(
    aut: &Arc<Automaton>,
    ev: &Arc<Evaluator>,
    sched: &str,
    events: usize,
) -> (Vec<f64>, Vec<String>, String, f64, u64) {
    let t0 = Instant::now();
    let built: Box<dyn cell_runtime::sim::Scheduler> = match sched {
        // `cellc serve --scheduler mcts --decision-ms 1`
        "mcts 1 ms" => Box::new(Mcts::new(
            ev.clone(),
            MctsConfig {
                time: Some(Duration::from_millis(1)),
                ..Default::default()
            },
        )),
        _ => {
            build(sched, aut, ev, None, 0, &Silent)
                .expect("known scheduler")
                .sched
        }
    };
    let train_s = t0.elapsed().as_secs_f64();
    let mut x = Executor::new(
        aut.clone(),
        ev.clone(),
        built,
        Config {
            mode: Mode::Control,
            seed: 0,
        },
    );
    let mut journal_text = Header::new(aut.spec(), 0).to_line() + "\n";
    let mut session = Session::default();
    x.handle_line(&mut session, HELLO);
    let mut p = Player::new(aut.n_robots(), 1);
    let mut lat = Vec::with_capacity(events);
    let mut lines = Vec::with_capacity(events);
    for r in x.take_journal() {
        journal_text += &(r.to_line() + "\n");
    }
    p.schedule(&x);
    while lat.len() < events {
        let Some(line) = p.next(&x) else { break };
        let t = Instant::now();
        let out = x.handle_line(&mut session, &line);
        let recs = x.take_journal();
        lat.push(t.elapsed().as_secs_f64());
        std::hint::black_box(&out);
        for r in recs {
            journal_text += &(r.to_line() + "\n");
        }
        lines.push(line);
        p.schedule(&x);
    }
    (lat, lines, journal_text, train_s, x.cycles())
}

fn pct(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[i]
}

fn generated() -> PathBuf {
    let text = cellc::generate::generate(&cellc::generate::GenOptions {
        robots: 10,
        tasks: 40,
        seed: 0,
        interrupt: 0.0125,
    })
    .expect("generate a cell");
    let p = std::env::temp_dir().join(format!("cellc-bench-serve-{}.cell", std::process::id()));
    std::fs::write(&p, text).expect("write the generated cell");
    p
}

fn main() {
    let underbody = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/underbody.cell");
    let gen_path = generated();
    println!("decision latency, event to commands (the executor's core, no I/O)");
    println!(
        "{:>14} {:>9} {:>9} {:>10} {:>10} {:>10} {:>8} {:>9}",
        "cell", "scheduler", "events", "p50 µs", "p99 µs", "max µs", "cycles", "train s"
    );
    for (cell, path) in [
        ("underbody", underbody.as_path()),
        ("gen 10x40", gen_path.as_path()),
    ] {
        let (aut, ev) = prepare(path, None).unwrap_or_else(|e| panic!("{cell} must compile: {e}"));
        for sched in ["greedy", "ql", "mcts", "mcts 1 ms"] {
            let n = if sched.starts_with("mcts") {
                1_000
            } else {
                10_000
            };
            let (mut lat, _, _, train_s, cycles) = play(&aut, &ev, sched, n);
            lat.sort_by(f64::total_cmp);
            println!(
                "{:>14} {:>9} {:>9} {:>10.1} {:>10.1} {:>10.1} {:>8} {:>9.2}",
                cell,
                sched,
                lat.len(),
                pct(&lat, 0.5) * 1e6,
                pct(&lat, 0.99) * 1e6,
                lat.last().copied().unwrap_or(f64::NAN) * 1e6,
                cycles,
                train_s
            );
        }
    }
    let _ = std::fs::remove_file(&gen_path);

    println!();
    println!("throughput on replayed events (underbody, a greedy run of 100 000 events)");
    println!("{:>44} {:>10} {:>14}", "", "events", "events/s");
    let (aut, ev) = prepare(&underbody, None).expect("underbody compiles");
    let (_, lines, text, _, _) = play(&aut, &ev, "greedy", 100_000);
    let t = Instant::now();
    let j = journal::read(text.as_bytes()).expect("the journal reads back");
    let read_s = t.elapsed().as_secs_f64();
    println!(
        "{:>44} {:>10} {:>14.0}",
        "read the journal (JSON to records)",
        lines.len(),
        lines.len() as f64 / read_s
    );
    let built = build("greedy", &aut, &ev, None, 0, &Silent).expect("greedy");
    let t1 = Instant::now();
    let x = Executor::resume(
        aut.clone(),
        ev.clone(),
        built.sched,
        Config {
            mode: Mode::Control,
            seed: 0,
        },
        &j,
    )
    .expect("the journal replays");
    let apply_s = t1.elapsed().as_secs_f64();
    std::hint::black_box(x.cycles());
    println!(
        "{:>44} {:>10} {:>14.0}",
        "resume: apply the records (events, commands)",
        lines.len(),
        lines.len() as f64 / apply_s
    );
    println!(
        "{:>44} {:>10} {:>14.0}",
        "resume from the journal (read + apply)",
        lines.len(),
        lines.len() as f64 / (read_s + apply_s)
    );
    // The same events, one line at a time, deciding after each (greedy).
    let built = build("greedy", &aut, &ev, None, 0, &Silent).expect("greedy");
    let mut x = Executor::new(
        aut.clone(),
        ev.clone(),
        built.sched,
        Config {
            mode: Mode::Control,
            seed: 0,
        },
    );
    let mut session = Session::default();
    x.handle_line(&mut session, HELLO);
    let t = Instant::now();
    let mut applied = 0usize;
    for l in &lines {
        let out = x.handle_line(&mut session, l);
        if !matches!(
            out.last().map(|o| o.msg()),
            Some(cell_runtime::control::executor::protocol::Outgoing::Error { .. })
        ) {
            applied += 1;
        }
        x.take_journal();
    }
    let s = t.elapsed().as_secs_f64();
    println!(
        "{:>44} {:>10} {:>14.0}",
        "handle_line, deciding with greedy",
        applied,
        applied as f64 / s
    );
}
