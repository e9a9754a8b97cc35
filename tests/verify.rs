//! `cellc verify` and the statistical model checking under it: estimates agree with the
//! exact values of the explored state space, the SPRT decides known bounds correctly,
//! the JSON report has its documented shape, and the invariant monitor sees no
//! violation on many simulated cycles of every example with interruptions.

use std::path::{Path, PathBuf};

use cell_runtime::analysis::explore::{ExploreOptions, explore};
use cell_runtime::model::automaton::Automaton;
use cell_runtime::model::spec::CellSpec;
use cell_runtime::sim::monitor::Monitor;
use cell_runtime::sim::props::{PathFormula, StateExpr};
use cell_runtime::sim::smc::{self, Comparison, SmcOptions, SprtParams};
use cell_runtime::sim::{Random, Simulator, path_rng};
use cellc::api::verify::{VerifyOptions, verify_property};
use cellc::lower::props::{RtQuery, query};
use cellc::model::Cell;
use codespan_reporting::term::termcolor::NoColor;
use serde_json::Value;

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .join("examples")
        .join(format!("{name}.cell"))
}

fn compile(name: &str) -> (Cell, CellSpec) {
    let (_, compiled) = cellc_tests::compile_file(&example(name));
    let cell = compiled.cell.expect("the example compiles");
    let layout = compiled.layout.expect("the example has a layout");
    let spec = cellc::lower::automaton::spec(&cell, &layout);
    (cell, spec)
}

#[test]
fn random_cycle_time_estimate_covers_the_exact_value() {
    for name in ["small_glue", "fixture_station"] {
        let (_, spec) = compile(name);
        let aut = Automaton::new(&spec).unwrap();
        let exact = explore(&aut, &ExploreOptions::default())
            .unwrap()
            .random_expected_time()
            .initial_seconds();
        let opts = SmcOptions {
            seed: 7,
            ..SmcOptions::default()
        };
        let e = smc::estimate_reward(
            &aut,
            &Random,
            &StateExpr::CycleCompleted,
            20_000,
            0.99,
            &opts,
        )
        .unwrap();
        assert!(
            e.lo <= exact && exact <= e.hi,
            "{name}: exact random cycle time {exact} outside [{}, {}]",
            e.lo,
            e.hi
        );
        assert!(
            e.half_width < 0.05 * exact,
            "{name}: interval too wide: {e:?}"
        );
    }
}

#[test]
fn sprt_decides_known_bounds() {
    let (cell, spec) = compile("small_glue");
    let aut = Automaton::new(&spec).unwrap();
    let opts = VerifyOptions::default();
    // Every cycle of small_glue completes (no deadlock is reachable).
    let completes = RtQuery::Bound(
        Comparison::Ge,
        0.9,
        PathFormula::eventually(StateExpr::CycleCompleted),
    );
    let q = cellc::model::Query::ProbBound(
        cellc::model::Cmp::Ge,
        0.9,
        cellc::model::Path::Eventually(None, cellc::model::StateExpr::CycleCompleted),
    );
    let r = verify_property(
        &aut,
        "completes",
        "P >= 0.9 [F cycle_completed]",
        &completes,
        &q,
        &opts,
    );
    assert_eq!(r.result, Value::Bool(true), "{r:?}");
    assert!(r.error.is_none() && r.cut_off == 0 && r.iterations > 0);
    assert!((r.confidence - 0.99).abs() < 1e-12);
    // No task is done at tick 0: every task needs a move of at least one tick first.
    let t = cell.task_index("seam_b").unwrap();
    let never = PathFormula::eventually_within(StateExpr::Done(t), 0);
    let r = smc::sprt(
        &aut,
        &Random,
        &never,
        Comparison::Ge,
        0.5,
        &SprtParams::default(),
        &SmcOptions::default(),
    )
    .unwrap();
    assert!(!r.holds, "{r:?}");
    assert_eq!(r.successes, 0);
    // The same through the lowering of the cell's own properties.
    for p in &cell.properties {
        let q = query(&spec, &p.query);
        let r = verify_property(&aut, &p.name, &p.text, &q, &p.query, &opts);
        assert!(r.error.is_none(), "{}: {r:?}", p.name);
        if let RtQuery::Bound(..) = q {
            assert_eq!(r.result, Value::Bool(true), "{}", p.name);
        }
    }
}

#[test]
fn verify_json_shape() {
    let mut out = Vec::new();
    let mut err = NoColor::new(Vec::new());
    let file = example("small_glue");
    let argv = [
        "cellc",
        "verify",
        file.to_str().unwrap(),
        "--json",
        "--check",
        "--seed",
        "3",
    ];
    let code = cellc_cli::run(argv, &mut out, &mut err);
    let stderr = String::from_utf8_lossy(err.get_ref()).to_string();
    assert_eq!(code, 0, "{stderr}");
    let v: Value = serde_json::from_slice(&out).unwrap();
    let props = v["properties"].as_array().unwrap();
    assert_eq!(props.len(), 5);
    for p in props {
        for key in [
            "name",
            "query",
            "method",
            "result",
            "confidence",
            "iterations",
            "seconds",
        ] {
            assert!(p.get(key).is_some(), "missing {key} in {p}");
        }
        let len = &p["path_length"];
        assert!(len["avg"].as_f64().unwrap() >= len["min"].as_f64().unwrap());
        assert!(len["max"].as_u64().unwrap() >= len["min"].as_u64().unwrap());
        assert!(p["iterations"].as_u64().unwrap() > 0);
        assert_eq!(p["violations"].as_u64(), Some(0));
        assert_eq!(p["cut_off"].as_u64(), Some(0));
    }
    assert_eq!(props[0]["method"], "sprt");
    assert_eq!(props[0]["result"], Value::Bool(true));
    assert_eq!(props[2]["method"], "apmc");
    assert!(props[2]["result"].is_number());
    assert_eq!(props[3]["method"], "ci");
    // The same seed gives the same answers.
    let mut again = Vec::new();
    let mut err = NoColor::new(Vec::new());
    cellc_cli::run(argv, &mut again, &mut err);
    let w: Value = serde_json::from_slice(&again).unwrap();
    for (a, b) in props.iter().zip(w["properties"].as_array().unwrap()) {
        assert_eq!(a["result"], b["result"]);
        assert_eq!(a["iterations"], b["iterations"]);
    }
}

/// `--scheduler`: the report names the scheduler the paths were sampled under, the
/// greedy scheduler's cycle (deterministic choices) is faster than the random one's, and
/// an unknown name is a usage error.
#[test]
fn verify_under_a_deployed_scheduler() {
    let file = example("small_glue");
    let cycle = |sched: &str| -> (String, f64) {
        let mut out = Vec::new();
        let mut err = NoColor::new(Vec::new());
        let argv = [
            "cellc",
            "verify",
            file.to_str().unwrap(),
            "--json",
            "--scheduler",
            sched,
            "--width",
            "0.05",
        ];
        let code = cellc_cli::run(argv, &mut out, &mut err);
        assert_eq!(code, 0, "{}", String::from_utf8_lossy(err.get_ref()));
        let v: Value = serde_json::from_slice(&out).unwrap();
        let p = v["properties"].as_array().unwrap();
        let c = p.iter().find(|p| p["name"] == "cycle").unwrap();
        (
            v["scheduler"].as_str().unwrap().to_string(),
            c["result"].as_f64().unwrap(),
        )
    };
    let (name, random) = cycle("random");
    assert_eq!(name, "random");
    let (name, greedy) = cycle("greedy");
    assert_eq!(name, "greedy");
    assert!(
        greedy < random - 1.0,
        "greedy {greedy} s, random {random} s"
    );
    let mut out = Vec::new();
    let mut err = NoColor::new(Vec::new());
    let argv = [
        "cellc",
        "verify",
        file.to_str().unwrap(),
        "--scheduler",
        "fastest",
    ];
    assert_eq!(cellc_cli::run(argv, &mut out, &mut err), 2);
}

/// `cellc explore --json` gives every property's exact min, max and random value, and
/// for a bound whether it holds for every scheduler.
#[test]
fn explore_json_has_every_property() {
    let file = example("small_glue");
    let mut out = Vec::new();
    let mut err = NoColor::new(Vec::new());
    let argv = ["cellc", "explore", file.to_str().unwrap(), "--json"];
    assert_eq!(cellc_cli::run(argv, &mut out, &mut err), 0);
    let v: Value = serde_json::from_slice(&out).unwrap();
    let props = v["properties"].as_array().unwrap();
    let names: Vec<&str> = props.iter().map(|p| p["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["completes", "safe", "quick", "cycle", "g1_first"]);
    for p in props {
        for key in ["name", "query", "min", "max", "random", "holds"] {
            assert!(p.get(key).is_some(), "missing {key} in {p}");
        }
        let (lo, hi, r) = (
            p["min"].as_f64().unwrap(),
            p["max"].as_f64().unwrap(),
            p["random"].as_f64().unwrap(),
        );
        assert!(lo <= r + 1e-12 && r <= hi + 1e-12, "{p}");
    }
    assert_eq!(props[0]["holds"], Value::Bool(true));
    assert_eq!(props[2]["holds"], Value::Null);
    // The expected cycle time: Rmin and the random scheduler's, as explore prints them.
    assert_eq!(props[3]["min"], v["optimal_cycle_s"]);
    assert_eq!(props[3]["random"], v["random_cycle_s"]);
    // Every number carries its proved error, within the promised 1e-6.
    for key in [
        "optimal_cycle_error",
        "random_cycle_error",
        "max_collision_probability_error",
    ] {
        let e = v[key].as_f64().unwrap_or_else(|| panic!("no {key} in {v}"));
        assert!((0.0..=1e-6).contains(&e), "{key} = {e}");
    }
    for p in props {
        for key in ["min_error", "max_error", "random_error"] {
            let e = p[key].as_f64().unwrap_or_else(|| panic!("no {key} in {p}"));
            assert!((0.0..=1e-6).contains(&e), "{key} = {e} in {p}");
        }
    }
    assert_eq!(props[3]["min_error"], v["optimal_cycle_error"]);
}

#[test]
fn verify_rejects_bad_parameters_without_panicking() {
    let file = example("small_glue");
    for bad in [["--alpha", "0"], ["--width", "2"], ["--max-path", "0"]] {
        let mut out = Vec::new();
        let mut err = NoColor::new(Vec::new());
        let mut argv = vec!["cellc", "verify", file.to_str().unwrap()];
        argv.extend(bad);
        assert_eq!(cellc_cli::run(argv, &mut out, &mut err), 2, "{bad:?}");
    }
}

/// 100 000 cycles in all, shared among the examples, each with interruptions (at least
/// 5 % per arrival). Workspace crates build without optimisation in `cargo test`, and
/// this still takes only a few seconds there.
#[test]
fn monitor_sees_no_violation_in_100k_cycles() {
    let names = ["small_glue", "fixture_station", "underbody"];
    let per = 100_000 / names.len() as u64 + 1;
    let mut total = 0;
    for name in names {
        let (_, mut spec) = compile(name);
        if spec.robots.iter().all(|r| r.interrupt < 0.05) {
            spec.set_interrupt(0.05);
        }
        let aut = Automaton::new(&spec).unwrap();
        let mut mon = Monitor::new(&spec, 10_000);
        let mut sim = Simulator::new(&aut);
        let mut completed = 0;
        for i in 0..per {
            let r = sim.run(&mut Random, &mut path_rng(11, i), &mut mon);
            completed += u64::from(r.completed());
        }
        assert_eq!(
            mon.count(),
            0,
            "{name}: {:?}",
            &mon.violations()[..mon.violations().len().min(5)]
        );
        assert_eq!(completed, per, "{name}: some cycles did not complete");
        total += per;
    }
    assert!(total >= 100_000);
}
