//! The exact exploration against Storm's explicit builder, on cells both can build:
//! states per second and bytes per state.
//!
//! For each cell, `cellc explore --json` (release) reports the reachable MDP's states,
//! transitions, the exploration's seconds and the model's bytes; Storm (through
//! stormpy, the Python of `scripts/test`'s `.venv`, or `$CELLC_PYTHON`) parses the PRISM
//! model `cellc prism` writes and builds it with its explicit builder (sparse matrices,
//! every label and reward model). Storm's bytes are the growth of its process's peak
//! resident memory while parsing and building, so they include the builder's working
//! memory; cellc's are its model's own size (the peak during exploration also holds the
//! state hash table, about a quarter more). Both count the same states and transitions
//! (the bench checks it). Three runs each, medians; the ratio is measured side by side
//! in one run.
//!
//! A second table gives the exact chain of each scheduler on the underbody cell
//! (`cellc explore --scheduler S`, explored as deep in interruptions as its 1e-6 error
//! needs): its expected cycle time with the proved error, p99, states, the wall time
//! of the whole command (compile, training, exploration, solution and distribution)
//! and its peak resident memory (GNU time's `%M`), against the targets of 10 s and
//! 1 GB. Medians of three runs.
//!
//! Run with `cargo bench -p cellc-cli --bench exact`.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

const CELLC: &str = env!("CARGO_BIN_EXE_cellc");
const RUNS: usize = 3;

const STORM_BUILD: &str = r#"
import json, resource, sys, time
import stormpy
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
program = stormpy.parse_prism_program(sys.argv[1])
t1 = time.perf_counter()
model = stormpy.build_model(program)
t2 = time.perf_counter()
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"states": model.nr_states, "transitions": model.nr_transitions,
                  "parse_s": t1 - t0, "build_s": t2 - t1, "rss_kib": peak - base}))
"#;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("the workspace")
}

fn python() -> PathBuf {
    std::env::var_os("CELLC_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join(".venv/bin/python"))
}

fn run(cmd: &mut Command) -> Vec<u8> {
    let out = cmd.output().expect("start the command");
    assert!(
        out.status.success(),
        "{cmd:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

struct Row {
    states: u64,
    transitions: u64,
    cellc_s: f64,
    cellc_bytes: f64,
    storm_s: f64,
    storm_bytes: f64,
}

fn measure(name: &str, cell: &Path, dir: &Path) -> Row {
    let cell_s = cell.to_str().unwrap();
    let mut cellc = Vec::new();
    let mut explored = Value::Null;
    for _ in 0..RUNS {
        explored = serde_json::from_slice(&run(
            Command::new(CELLC).args(["explore", cell_s, "--json", "-q"])
        ))
        .expect("explore's JSON");
        cellc.push(explored["explore_seconds"].as_f64().unwrap());
    }
    let prism = dir.join(format!("{name}.prism"));
    run(Command::new(CELLC).args(["prism", cell_s, "-q", "-o", prism.to_str().unwrap()]));
    let mut storm = Vec::new();
    let mut rss = Vec::new();
    let mut built = Value::Null;
    for _ in 0..RUNS {
        built = serde_json::from_slice(&run(Command::new(python())
            .arg("-c")
            .arg(STORM_BUILD)
            .arg(&prism)))
        .expect("the Storm script's JSON");
        storm.push(built["build_s"].as_f64().unwrap());
        rss.push(built["rss_kib"].as_f64().unwrap() * 1024.0);
    }
    let states = explored["states"].as_u64().unwrap();
    let transitions = explored["transitions"].as_u64().unwrap();
    assert_eq!(
        (states, transitions),
        (
            built["states"].as_u64().unwrap(),
            built["transitions"].as_u64().unwrap()
        ),
        "{name}: cellc and Storm count different models"
    );
    Row {
        states,
        transitions,
        cellc_s: median(cellc),
        cellc_bytes: explored["model_bytes"].as_f64().unwrap(),
        storm_s: median(storm),
        storm_bytes: median(rss),
    }
}

fn main() {
    // Only `cargo bench` runs this (a `cargo test` of the benches passes `--test`
    // through: nothing to do then).
    if std::env::args().any(|a| a == "--test") {
        return;
    }
    let dir = std::env::temp_dir().join(format!("cellc-bench-exact-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let line = dir.join("gen_2x8_s0.cell");
    let text = run(Command::new(CELLC).args([
        "gen",
        "--robots",
        "2",
        "--tasks",
        "8",
        "--seed",
        "0",
        "--interrupt",
        "0.0125",
    ]));
    std::fs::write(&line, text).unwrap();
    let cells = [
        (
            "small_glue",
            "small_glue",
            root().join("examples/small_glue.cell"),
        ),
        (
            "fixture_station",
            "fixture_station",
            root().join("examples/fixture_station.cell"),
        ),
        (
            "underbody_reduced",
            "underbody_reduced",
            root().join("tests/fixtures/storm/underbody_reduced.cell"),
        ),
        ("gen 2 x 8, 1.25 %", "gen_2x8", line),
    ];
    println!("## the MDP's exploration: cellc explore against Storm's explicit builder");
    println!(
        "| cell | states | transitions | cellc s | cellc states/s | cellc B/state | Storm s | Storm states/s | Storm B/state | speed ratio | memory ratio |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    let mut speed = Vec::new();
    for (name, stem, path) in cells {
        let r = measure(stem, &path, &dir);
        let n = r.states as f64;
        speed.push(r.storm_s / r.cellc_s);
        println!(
            "| {} | {} | {} | {:.3} | {:.0} | {:.1} | {:.3} | {:.0} | {:.1} | {:.1}x | {:.1}x |",
            name,
            r.states,
            r.transitions,
            r.cellc_s,
            n / r.cellc_s,
            r.cellc_bytes / n,
            r.storm_s,
            n / r.storm_s,
            r.storm_bytes / n,
            r.storm_s / r.cellc_s,
            r.storm_bytes / r.cellc_bytes
        );
    }
    println!(
        "median speed ratio (Storm's build time / cellc's exploration time): {:.1}x",
        median(speed)
    );
    let _ = std::fs::remove_dir_all(&dir);
    chains();
}

/// The underbody cell's chain under each scheduler, exactly (see the module
/// documentation).
fn chains() {
    let cell = root().join("examples/underbody.cell");
    let cell = cell.to_str().unwrap();
    println!();
    println!("## the underbody cell's chain of each scheduler, exactly (targets: < 10 s, < 1 GB)");
    println!(
        "| scheduler | states | interruptions explored | frontier weight | expected cycle (s) | error (rel.) | p99 (s) | wall s | peak MB |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    for s in ["greedy", "ql", "ql-paper", "optimal", "mcts"] {
        let (mut wall, mut peak) = (Vec::new(), Vec::new());
        let mut out = Value::Null;
        for _ in 0..RUNS {
            let o = Command::new("/usr/bin/time")
                .args(["-f", "%e %M", CELLC, "explore", cell, "--json", "-q"])
                .args(["--scheduler", s])
                .output()
                .expect("run GNU time and cellc");
            assert!(
                o.status.success(),
                "{s}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            out = serde_json::from_slice(&o.stdout).expect("explore's JSON");
            let err = String::from_utf8_lossy(&o.stderr);
            let last = err.lines().last().unwrap_or_default().to_string();
            let mut it = last.split_whitespace();
            wall.push(it.next().and_then(|x| x.parse().ok()).unwrap_or(f64::NAN));
            peak.push(
                it.next()
                    .and_then(|x| x.parse::<f64>().ok())
                    .unwrap_or(f64::NAN)
                    / 1024.0,
            );
        }
        let chain = &out["chain"];
        println!(
            "| {s} | {} | {} | {:.1e} | {:.6} | {:.1e} | {:.1} | {:.2} | {:.0} |",
            out["states"],
            chain["max_interruptions"],
            chain["frontier_probability"].as_f64().unwrap_or(f64::NAN),
            out["scheduler_cycle_s"].as_f64().unwrap_or(f64::NAN),
            out["scheduler_cycle_error"].as_f64().unwrap_or(f64::NAN),
            out["cycle_distribution"]["p99"]
                .as_f64()
                .unwrap_or(f64::NAN),
            median(wall),
            median(peak)
        );
    }
}
