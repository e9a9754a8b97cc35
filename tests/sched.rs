//! The schedulers through the command line, in-process: every scheduler runs whole
//! cycles under the shield with the invariant monitor on and sees no violation, the
//! learned ones do not average worse than random, `compare` has the documented JSON
//! shape and is deterministic from `--seed`, and on the small cells the exact optimum
//! is never beaten (it cannot be) while the learned schedulers come close to it: the
//! schedulers' targets (within 1 % of the proven optimum on the underbody
//! cell without interruptions, within 2 % of the exact MDP optimum on the small
//! examples at 5 %, within 1 % of re-planning on the underbody cell at 1.25 %).

use cellc_tests::root;
use codespan_reporting::term::termcolor::NoColor;
use serde_json::Value;

/// Run `cellc ARGS` in-process; (exit code, stdout).
fn cellc(args: &[&str]) -> (i32, String) {
    let mut out = Vec::new();
    let mut err = NoColor::new(Vec::new());
    let mut argv = vec!["cellc"];
    argv.extend_from_slice(args);
    let code = cellc_cli::run(argv, &mut out, &mut err);
    (code, String::from_utf8(out).unwrap())
}

fn example(name: &str) -> String {
    root().join("examples").join(name).display().to_string()
}

const SCHEDULERS: &[&str] = &["random", "greedy", "mcts", "ql-paper", "ql", "optimal"];

#[test]
fn every_scheduler_runs_safely_under_the_monitor() {
    for cell in ["small_glue.cell", "fixture_station.cell"] {
        let path = example(cell);
        let mut random_avg = None;
        for s in SCHEDULERS {
            let (code, out) = cellc(&[
                "run",
                &path,
                "--scheduler",
                s,
                "--cycles",
                "60",
                "--check",
                "--json",
            ]);
            assert_eq!(code, 0, "{cell} {s}: exit {code}: {out}");
            let v: Value = serde_json::from_str(&out).unwrap();
            assert_eq!(v["violations"].as_u64(), Some(0), "{cell} {s}");
            assert_eq!(
                v["completed"].as_u64(),
                Some(60),
                "{cell} {s}: every cycle completes"
            );
            let avg = v["avg_s"].as_f64().unwrap();
            assert!(v["min_s"].as_f64().unwrap() <= avg && avg <= v["max_s"].as_f64().unwrap());
            assert!(
                !v["schedule"].as_array().unwrap().is_empty(),
                "{cell} {s}: best cycle's schedule"
            );
            if *s == "random" {
                random_avg = Some(avg);
            }
            if s.starts_with("ql") {
                let r = random_avg.unwrap();
                assert!(avg <= r + 1e-9, "{cell} {s}: {avg} worse than random {r}");
            }
        }
    }
}

#[test]
fn compare_shape_and_determinism() {
    let path = example("small_glue.cell");
    let args = [
        "compare",
        path.as_str(),
        "--cycles",
        "80",
        "--seed",
        "3",
        "--json",
    ];
    let (code, out) = cellc(&args);
    assert_eq!(code, 0, "{out}");
    let (_, again) = cellc(&args);
    let strip = |s: &str| -> Value {
        let mut v: Value = serde_json::from_str(s).unwrap();
        for row in v["rows"].as_array_mut().unwrap() {
            // Wall-clock times differ between runs; everything else must not.
            row["train_s"] = Value::Null;
            row["run_s"] = Value::Null;
        }
        v
    };
    assert_eq!(strip(&out), strip(&again), "same seed, same results");
    let v: Value = serde_json::from_str(&out).unwrap();
    let rows = v["rows"].as_array().unwrap();
    let names: Vec<&str> = rows
        .iter()
        .map(|r| r["scheduler"].as_str().unwrap())
        .collect();
    assert_eq!(names, SCHEDULERS);
    for r in rows {
        for key in [
            "interrupt",
            "overall_s",
            "avg_s",
            "min_s",
            "max_s",
            "improvement_pct",
            "gap_pct",
            "train_s",
            "run_s",
        ] {
            assert!(r.get(key).is_some(), "missing {key} in {r}");
        }
    }
    // small_glue is small enough for the exact MDP optimum.
    let opt = v["optimal_cycle_s"].as_f64().expect("exact optimum known");
    let lb = v["lower_bound_s"].as_f64().unwrap();
    assert!(lb <= opt + 1e-9, "bound {lb} above optimum {opt}");
    let (_, other) = cellc(&[
        "compare",
        path.as_str(),
        "--cycles",
        "80",
        "--seed",
        "4",
        "--json",
    ]);
    assert_ne!(
        strip(&out),
        strip(&other),
        "a different seed samples different cycles"
    );
}

#[test]
fn ql_and_mcts_start_from_the_searchs_schedule_and_keep_it() {
    // A generated line where greedy is far from the search's schedule (8.8 s against
    // 7.4 s): ql, warm-started from that schedule, runs it after a short training, and
    // mcts, whose default policy follows it, too.
    let (code, text) = cellc(&["gen", "--robots", "5", "--tasks", "16", "--seed", "4"]);
    assert_eq!(code, 0);
    let dir = std::env::temp_dir().join(format!("cellc-warm-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("line.cell");
    std::fs::write(&path, text).unwrap();
    let path = path.display().to_string();
    let json = |args: &[&str]| -> Value {
        let (code, out) = cellc(args);
        assert_eq!(code, 0, "{args:?}: {out}");
        serde_json::from_str(&out).unwrap()
    };
    let search = json(&["optimal", &path, "--interrupt", "0", "--json", "-q"]);
    let plan = search["schedule_cycle_s"].as_f64().unwrap();
    let cycle = |s: &str| {
        json(&[
            "run",
            &path,
            "--interrupt",
            "0",
            "--scheduler",
            s,
            "--cycles",
            "1",
            "--train-episodes",
            "50",
            "--json",
            "-q",
        ])["avg_s"]
            .as_f64()
            .unwrap()
    };
    let greedy = json(&[
        "run",
        &path,
        "--interrupt",
        "0",
        "--scheduler",
        "greedy",
        "--cycles",
        "1",
        "--json",
        "-q",
    ])["avg_s"]
        .as_f64()
        .unwrap();
    assert!(
        greedy > plan + 0.5,
        "greedy {greedy} s is not far from the plan's {plan} s"
    );
    for s in ["ql", "mcts"] {
        let c = cycle(s);
        assert!(
            (c - plan).abs() < 1e-9,
            "{s} {c} s, the search's schedule {plan} s"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn compare_exact_gives_each_schedulers_own_chain() {
    let path = example("small_glue.cell");
    let json = |args: &[&str]| -> Value {
        let (code, out) = cellc(args);
        assert_eq!(code, 0, "{args:?}: {out}");
        serde_json::from_str(&out).unwrap()
    };
    let v = json(&[
        "compare", &path, "--cycles", "50", "--seed", "2", "--json", "--exact",
    ]);
    let opt = v["optimal_cycle_s"].as_f64().expect("exact optimum known");
    for r in v["rows"].as_array().unwrap() {
        let s = r["scheduler"].as_str().unwrap();
        let exact = r["exact_s"].as_f64().unwrap_or_else(|| panic!("{s}: {r}"));
        assert!(r["exact_error"].as_f64().unwrap() <= 1e-6, "{s}: {r}");
        assert!(r["exact_states"].as_u64().unwrap() > 0, "{s}: {r}");
        assert!(exact >= opt - 1e-9, "{s}: {exact} below the optimum {opt}");
        if s == "optimal" {
            // The exact MDP policy's chain has the optimum's value.
            assert!((exact - opt).abs() <= 1e-6 * opt, "{exact} vs {opt}");
        }
        // explore --scheduler on the same cell and seed: the same chain.
        if ["random", "greedy"].contains(&s) {
            let e = json(&["explore", &path, "--json", "--scheduler", s, "--seed", "2"]);
            let want = e["scheduler_cycle_s"].as_f64().unwrap();
            assert!(
                (exact - want).abs() <= 1e-9 * want,
                "{s}: {exact} vs {want}"
            );
        }
    }
    // A chain above --max-states has no exact value, and says why.
    let v = json(&[
        "compare",
        &path,
        "--cycles",
        "5",
        "--json",
        "--exact",
        "--max-states",
        "10",
    ]);
    for r in v["rows"].as_array().unwrap() {
        assert!(r["exact_s"].is_null(), "{r}");
        assert!(
            r["exact_note"].as_str().unwrap().contains("more than 10"),
            "{r}"
        );
    }
    // Without --exact the rows keep their shape.
    let v = json(&["compare", &path, "--cycles", "5", "--json"]);
    assert!(v["rows"][0].get("exact_s").is_none(), "{v}");
}

#[test]
fn learned_schedulers_reach_the_deterministic_optimum_on_small_cells() {
    for cell in ["small_glue.cell", "fixture_station.cell"] {
        let path = example(cell);
        let (code, out) = cellc(&[
            "compare",
            &path,
            "--interrupt",
            "0",
            "--cycles",
            "20",
            "--json",
        ]);
        assert_eq!(code, 0);
        let v: Value = serde_json::from_str(&out).unwrap();
        let opt = v["optimal_cycle_s"].as_f64().expect("optimum known");
        for r in v["rows"].as_array().unwrap() {
            let s = r["scheduler"].as_str().unwrap();
            let avg = r["avg_s"].as_f64().unwrap();
            assert!(
                avg >= opt - 1e-9,
                "{cell} {s}: {avg} beats the proven optimum {opt}"
            );
            if s == "ql" {
                assert!(
                    avg <= opt * 1.01 + 1e-9,
                    "{cell} ql: {avg} not within 1 % of {opt}"
                );
            }
        }
    }
}

/// The rows of `cellc compare FILE ARGS --json`: scheduler name to average cycle, and
/// the JSON itself.
fn compare_rows(file: &str, args: &[&str]) -> (Vec<(String, f64)>, Value) {
    let path = example(file);
    let mut argv = vec!["compare", path.as_str()];
    argv.extend_from_slice(args);
    argv.push("--json");
    let (code, out) = cellc(&argv);
    assert_eq!(code, 0, "{file} {args:?}");
    let v: Value = serde_json::from_str(&out).unwrap();
    let rows = v["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["scheduler"].as_str().unwrap().to_string(),
                r["avg_s"].as_f64().unwrap_or(f64::NAN),
            )
        })
        .collect();
    (rows, v)
}

fn best_learned(rows: &[(String, f64)]) -> f64 {
    rows.iter()
        .filter(|(s, _)| s == "ql" || s == "mcts")
        .map(|r| r.1)
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn underbody_without_interruptions_learned_within_one_percent_of_the_proven_optimum() {
    let (rows, v) = compare_rows("underbody.cell", &["--interrupt", "0", "--cycles", "20"]);
    let opt = v["optimal_cycle_s"]
        .as_f64()
        .expect("the optimum is proven");
    assert!((v["lower_bound_s"].as_f64().unwrap() - opt).abs() < 1e-9);
    let best = best_learned(&rows);
    assert!(best >= opt - 1e-9, "{best} beats the proven optimum {opt}");
    assert!(
        best <= opt * 1.01,
        "best of ql and mcts {best} vs optimum {opt}"
    );
}

#[test]
fn small_examples_with_interruptions_learned_within_two_percent_of_the_exact_mdp() {
    for cell in ["small_glue.cell", "fixture_station.cell"] {
        let (rows, v) = compare_rows(cell, &["--interrupt", "0.05", "--cycles", "2000"]);
        let opt = v["optimal_cycle_s"].as_f64().expect("exact MDP optimum");
        let best = best_learned(&rows);
        assert!(
            best <= opt * 1.02,
            "{cell}: best of ql and mcts {best} vs exact {opt}"
        );
        let random = rows.iter().find(|r| r.0 == "random").unwrap().1;
        let ql = rows.iter().find(|r| r.0 == "ql").unwrap().1;
        assert!(ql <= random, "{cell}: ql {ql} worse than random {random}");
    }
}

#[test]
fn underbody_learned_within_one_percent_of_replanning() {
    let (rows, v) = compare_rows("underbody.cell", &["--cycles", "2000"]);
    let replan = rows.iter().find(|r| r.0 == "optimal").unwrap().1;
    let best = best_learned(&rows);
    assert!(
        best <= replan * 1.01,
        "best learned {best} vs re-planning {replan}"
    );
    // The bound is reported and is below every scheduler's average.
    let lb = v["lower_bound_s"].as_f64().unwrap();
    assert!(rows.iter().all(|r| r.1 >= lb), "{rows:?} vs bound {lb}");
}

#[test]
fn a_cell_without_robots_is_a_clear_error_for_every_runtime_command() {
    let dir = std::env::temp_dir().join(format!("cellc-no-robots-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("x.cell");
    std::fs::write(
        &path,
        "cell x {\n  tick = 100 ms;\n  task t0 { duration = 1 s; }\n}\n",
    )
    .unwrap();
    let p = path.display().to_string();
    for cmd in ["explore", "verify", "optimal", "run", "compare", "evaluate"] {
        let mut out = Vec::new();
        let mut err = NoColor::new(Vec::new());
        let code = cellc_cli::run(vec!["cellc", cmd, &p], &mut out, &mut err);
        let msg = String::from_utf8(err.into_inner()).unwrap();
        assert_eq!(code, 1, "{cmd}: {msg}");
        assert!(
            msg.contains("cannot run: task t0 is reached by no robot"),
            "{cmd}: {msg}"
        );
        assert!(!msg.contains("internal error"), "{cmd}: {msg}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn when_no_cycle_can_complete_compare_and_optimal_say_so() {
    // Every arrival interrupted: no task is ever done. The structural analysis says so
    // before anything runs (exit 1, nothing on stdout, not even JSON with empty rows).
    let path = example("small_glue.cell");
    for cmd in ["compare", "optimal"] {
        let mut out = Vec::new();
        let mut err = NoColor::new(Vec::new());
        let argv = ["cellc", cmd, path.as_str(), "--interrupt", "1", "--json"];
        let code = cellc_cli::run(argv, &mut out, &mut err);
        let err = String::from_utf8(err.into_inner()).unwrap();
        assert_eq!(code, 1, "{cmd}: {err}");
        assert!(out.is_empty(), "{cmd}");
        assert!(
            err.contains("no cycle of cell `small_glue` can complete"),
            "{cmd}: {err}"
        );
    }
}
