//! What a new user hit at the edges of the command line (issue 17): impossible cells
//! refused before running, `check --json` with an unreadable file, `compare`'s rates,
//! intervals and bound, and the small things (counts, negative numbers, units of
//! budgets, learning curves, "wrote …", plurals, `--quiet`, `show` at scale).

use serde_json::Value;

use super::cli::run;

const GLUE: &str = "../examples/small_glue.cell";

/// A fresh directory under the target directory's temp space for files a test writes.
fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("cellc-edges-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// small_glue with its two robots' interruption rates replaced by `g1` and `g2`.
fn glue_with_rates(dir: &std::path::Path, g1: &str, g2: &str) -> String {
    let text = std::fs::read_to_string(GLUE).unwrap();
    let first = text.find("interrupt = 5 %;").unwrap();
    let second = text.rfind("interrupt = 5 %;").unwrap();
    assert!(first < second, "small_glue has two robots with 5 %");
    let text = format!(
        "{}interrupt = {g1};{}interrupt = {g2};{}",
        &text[..first],
        &text[first + 16..second],
        &text[second + 16..]
    );
    // The import of std.robots resolves against the file's folder: keep it a stdlib one.
    let p = dir.join("glue.cell");
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

#[test]
fn impossible_cells_are_refused_at_once_with_the_reason() {
    // Every arrival interrupted: no task is ever done. Each command that runs cycles
    // says so and exits 1 before simulating or searching.
    for cmd in ["run", "verify", "compare", "optimal"] {
        let (code, out, err) = run(&[cmd, GLUE, "--interrupt", "1"]);
        assert_eq!(code, 1, "{cmd}: {out}{err}");
        assert!(
            err.contains("no cycle of cell `small_glue` can complete")
                && err.contains("task `seam_a` is reached only by G1")
                && err.contains("interrupted on every arrival"),
            "{cmd}: {err}"
        );
        assert!(
            err.contains("--interrupt"),
            "{cmd}: the help names the override: {err}"
        );
        assert!(out.is_empty(), "{cmd}: nothing was run: {out}");
    }
    // One robot always interrupted is no problem when another reaches its tasks, but
    // G1 alone reaches seam_a: refused, naming the cell's own rate.
    let dir = scratch("impossible");
    let p = glue_with_rates(&dir, "1", "5 %");
    let (code, _, err) = run(&["run", &p, "--cycles", "5"]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("task `seam_a`") && err.contains("neither can 1 other task"),
        "{err}"
    );
    assert!(
        err.contains("give one of those robots an `interrupt` below 1"),
        "{err}"
    );
    // A rate just below 1 is possible (if slow): not refused by the analysis.
    let p = glue_with_rates(&dir, "0.5", "5 %");
    let (code, out, err) = run(&["run", &p, "--cycles", "3", "--scheduler", "greedy"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("completed   3"), "{out}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn check_json_reports_an_unreadable_file_and_keeps_the_others() {
    let good = "fixtures/err/W0601_rounded_up.cell";
    let (code, out, err) = run(&["check", "--json", good, "fixtures/no/such.cell"]);
    assert_eq!(code, 2, "an I/O problem: {err}");
    let v: Value = serde_json::from_str(&out).expect("valid JSON on stdout");
    let diags = v["diagnostics"].as_array().unwrap();
    assert!(
        diags.iter().filter(|d| d["code"] == "W0601").count() >= 3,
        "the good file's diagnostics are kept: {v}"
    );
    let missing: Vec<&Value> = diags.iter().filter(|d| d["code"] == "E0006").collect();
    assert_eq!(missing.len(), 1, "{v}");
    assert_eq!(missing[0]["file"], "fixtures/no/such.cell");
    assert_eq!(missing[0]["severity"], "error");
    // Text mode: the message, and the files after the unreadable one are still checked.
    let (code, _, err) = run(&["check", "fixtures/no/such.cell", "fixtures/ok/moves.cell"]);
    assert_eq!(code, 2);
    assert!(err.contains("cannot read `fixtures/no/such.cell`"), "{err}");
    assert!(err.contains("ok: fixtures/ok/moves.cell"), "{err}");
}

#[test]
fn an_empty_file_declares_nothing() {
    let dir = scratch("empty");
    let p = dir.join("empty.cell");
    std::fs::write(&p, "").unwrap();
    let p = p.display().to_string();
    let (code, _, err) = run(&["check", &p]);
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("warning[W0603]") && err.contains("declares nothing"),
        "{err}"
    );
    assert!(!err.contains("(a library"), "{err}");
    let (code, _, err) = run(&["run", &p]);
    assert_eq!(code, 2);
    assert!(err.contains("declares nothing"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn compare_lists_the_rates_gives_intervals_and_the_best_bound() {
    let dir = scratch("compare");
    let p = glue_with_rates(&dir, "1 %", "2 %");
    let gantt = dir.join("best.svg");
    let g = gantt.display().to_string();
    let (code, out, err) = run(&["compare", &p, "--cycles", "40", "--gantt", &g]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("interruption probability per robot: G1 1.00 %, G2 2.00 %"),
        "{out}"
    );
    assert!(!out.contains("interruption probability 2.00 %"), "{out}");
    // The exact optimum is known (small cell): it is the bound shown, no looser one.
    assert!(out.contains("(exact), the best bound"), "{out}");
    assert!(!out.contains("lower bound"), "{out}");
    assert!(out.contains(&format!("wrote {g}")), "{out}");
    assert!(gantt.exists());
    let (code, out, err) = run(&["compare", &p, "--cycles", "40", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    let optimum = v["optimal_cycle_s"].as_f64().expect("an exact optimum");
    assert_eq!(
        v["lower_bound_s"].as_f64(),
        Some(optimum),
        "the best bound is the optimum"
    );
    assert_eq!(v["interrupt_per_robot"][1][1].as_f64(), Some(0.02), "{v}");
    for r in v["rows"].as_array().unwrap() {
        let (avg, ci) = (r["avg_s"].as_f64().unwrap(), r["ci95_s"].as_f64().unwrap());
        assert!(ci > 0.0 && ci < avg, "{r}");
        // "Within noise" exactly when the optimum lies in the average's interval.
        assert_eq!(
            r["gap_within_noise"].as_bool(),
            Some((avg - optimum).abs() <= ci),
            "{r}"
        );
        // A negative gap is never claimed as a real one.
        if r["gap_pct"].as_f64().unwrap() < 0.0 {
            assert_eq!(r["gap_within_noise"], true, "{r}");
        }
    }
    // Equal rates: one probability in the header.
    let (_, out, _) = run(&["compare", GLUE, "--cycles", "5"]);
    assert!(
        out.contains("5 cycles, interruption probability 5.00 %"),
        "{out}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn counts_signs_units_and_curves_are_checked() {
    for cmd in ["run", "compare"] {
        let (code, _, err) = run(&[cmd, GLUE, "--cycles", "0"]);
        assert_eq!(code, 2, "{cmd}");
        assert!(err.contains("at least 1"), "{cmd}: {err}");
    }
    // A negative number: no "use '-- -5'" tip, which would only make a file name of it.
    for args in [
        &["run", GLUE, "--cycles", "-5"][..],
        &["run", GLUE, "--interrupt", "-0.5"][..],
        &["gen", "--robots", "-2"][..],
    ] {
        let (code, _, err) = run(args);
        assert_eq!(code, 2, "{args:?}");
        assert!(!err.contains("'-- -"), "{args:?}: {err}");
        assert!(
            err.contains("no option of cellc takes a negative number"),
            "{err}"
        );
    }
    // Every duration unit of the language in a budget.
    for (b, secs) in [
        ("10min", 600.0),
        ("1 h", 3600.0),
        ("500ms", 0.5),
        ("2.5s", 2.5),
        ("3", 3.0),
    ] {
        let d = cellc::pipeline::parse_duration(b).unwrap_or_else(|e| panic!("{b}: {e}"));
        assert!((d.as_secs_f64() - secs).abs() < 1e-9, "{b}");
    }
    let (code, out, err) = run(&["optimal", GLUE, "--interrupt", "0", "--budget", "10min"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("proven optimal"), "{out}");
    let (code, _, err) = run(&["optimal", GLUE, "--budget", "2m"]);
    assert_eq!(code, 2);
    assert!(err.contains("minutes are `min`"), "{err}");
    let (code, _, err) = run(&["optimal", GLUE, "--budget", "10 parsecs"]);
    assert_eq!(code, 2);
    assert!(err.contains("ms, s, min or h"), "{err}");
    // A learning curve from a scheduler that does not learn is refused, not drawn empty.
    let dir = scratch("curve");
    let curve = dir.join("curve.svg");
    let c = curve.display().to_string();
    let (code, _, err) = run(&["run", GLUE, "--scheduler", "greedy", "--curve", &c]);
    assert_eq!(code, 2);
    assert!(err.contains("greedy does not learn"), "{err}");
    assert!(!curve.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_command_that_writes_a_file_says_so() {
    let dir = scratch("wrote");
    let path = |n: &str| dir.join(n).display().to_string();
    let (model, props, gantt, curve) = (
        path("m.prism"),
        path("m.props"),
        path("g.svg"),
        path("c.svg"),
    );
    let (code, out, err) = run(&["prism", GLUE, "-o", &model, "--props", &props]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains(&format!("wrote {model}")) && out.contains(&format!("wrote {props}")),
        "{out}"
    );
    // The model on stdout: what else was written goes to stderr.
    let (code, out, err) = run(&["prism", GLUE, "--props", &props]);
    assert_eq!(code, 0);
    assert!(out.starts_with("//") || out.contains("mdp"), "the model");
    assert!(!out.contains("wrote"), "{out}");
    assert!(err.contains(&format!("wrote {props}")), "{err}");
    let (code, out, err) = run(&[
        "run",
        GLUE,
        "--scheduler",
        "ql",
        "--train-episodes",
        "50",
        "--cycles",
        "5",
        "--gantt",
        &gantt,
        "--curve",
        &curve,
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains(&format!("wrote {gantt}")) && out.contains(&format!("wrote {curve}")),
        "{out}"
    );
    // JSON on stdout stays JSON: the note goes to stderr.
    let (code, out, err) = run(&[
        "run",
        GLUE,
        "--cycles",
        "5",
        "--scheduler",
        "greedy",
        "--gantt",
        &gantt,
        "--json",
    ]);
    assert_eq!(code, 0);
    serde_json::from_str::<Value>(&out).expect("JSON");
    assert!(err.contains(&format!("wrote {gantt}")), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn plurals_and_quiet() {
    // "1 robot, 1 task, 1 property", "1 tick".
    let (_, _, err) = run(&["check", "fixtures/err/W0604_time_bound_zero.cell"]);
    assert!(
        err.contains("1 robot, 1 task, 1 property, 1 warning"),
        "{err}"
    );
    let (_, out, _) = run(&[
        "run",
        GLUE,
        "--cycles",
        "2",
        "--scheduler",
        "greedy",
        "--check",
    ]);
    assert!(out.contains("monitor     0 violations"), "{out}");
    let dir = scratch("plural");
    let p = dir.join("one.cell");
    std::fs::write(
        &p,
        "cell one { tick = 1 s; robot A { reach = {a}; move_time = 1 s; duration = 1 s; } task a { duration = 0.5 s; } }",
    )
    .unwrap();
    let p = p.display().to_string();
    let (code, _, err) = run(&["check", &p]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("rounded up to 1 tick (1 s)"), "{err}");
    // --quiet silences the repeated warnings of the commands that are not `check`.
    let (code, _, err) = run(&["run", &p, "--cycles", "1", "--scheduler", "greedy"]);
    assert_eq!(code, 0);
    assert!(err.contains("warning[W0601]"), "{err}");
    for args in [&["--quiet", "run", &p][..], &["run", &p, "-q"][..]] {
        let mut a = args.to_vec();
        a.extend(["--cycles", "1", "--scheduler", "greedy"]);
        let (code, out, err) = run(&a);
        assert_eq!(code, 0, "{err}");
        assert!(err.is_empty(), "{a:?}: {err}");
        assert!(out.contains("completed   1"), "{out}");
    }
    // Errors are still reported under --quiet.
    let (code, _, err) = run(&["--quiet", "run", "fixtures/err/E0102_unknown_task.cell"]);
    assert_eq!(code, 1);
    assert!(err.contains("error[E0102]"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn show_keeps_columns_apart_and_offers_compact_json() {
    let dir = scratch("show");
    let p = dir.join("slow.cell");
    // Nine-digit tick counts (1e8 ticks of 1 ms; ten digits no longer fit a cycle's
    // limit, E0206).
    std::fs::write(
        &p,
        "cell slow { tick = 1 ms; robot A { reach = {a, b}; move_time = 100000 s; duration = 1 s; } task a; task b; }",
    )
    .unwrap();
    let p = p.display().to_string();
    let (code, out, err) = run(&["show", &p]);
    assert_eq!(code, 0, "{err}");
    let row = out
        .lines()
        .filter(|l| l.trim_start().starts_with("home "))
        .nth(1)
        .expect("a home row below the header");
    let cells: Vec<&str> = row.split_whitespace().collect();
    assert_eq!(cells, ["home", "-", "100000000m", "100000000m"], "{out}");
    // Compact JSON: the counts per robot pair, no list of pairs.
    let (code, out, _) = run(&["show", "--json", "--conflicts", "counts", GLUE]);
    assert_eq!(code, 0);
    let v: Value = serde_json::from_str(&out).unwrap();
    assert!(v.get("conflicts").is_none(), "{v}");
    assert_eq!(v["conflict_counts"][0]["pairs"], 16, "{v}");
    let (_, out, _) = run(&["show", "--json", GLUE]);
    let full: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(full["conflicts"].as_array().unwrap().len(), 16);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `explore` on a cell whose state space provably exceeds `--max-states` says so at
/// once, with the proof, instead of filling memory up to the limit first, and bounds
/// the optimum from a partial exploration instead.
#[test]
fn explore_bounds_a_provably_too_large_cell_without_exploring_it_whole() {
    let dir = scratch("floor");
    let (c, text, err) = run(&["gen", "--robots", "2", "--tasks", "20", "--seed", "1"]);
    assert_eq!(c, 0, "{err}");
    let p = dir.join("gen.cell");
    std::fs::write(&p, text).unwrap();
    let p = p.display().to_string();
    let (code, out, err) = run(&[
        "explore",
        &p,
        "--max-states",
        "1000",
        "--bound-states",
        "1000",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("known before exploring"), "{err}");
    assert!(err.contains("at least 2^"), "{err}");
    assert!(out.contains("optimal cycle time     in ["), "{out}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `show --json --conflicts grouped` holds the relation of `--conflicts pairs`, pair
/// for pair with the same sources, in a fraction of the text.
#[test]
fn show_json_groups_the_same_pairs_by_motion() {
    for file in [GLUE, "../examples/underbody.cell"] {
        let (code, out, err) = run(&["show", "--json", file]);
        assert_eq!(code, 0, "{err}");
        let full: Value = serde_json::from_str(&out).unwrap();
        let (code, grouped_text, err) = run(&["show", "--json", "--conflicts", "grouped", file]);
        assert_eq!(code, 0, "{err}");
        let grouped: Value = serde_json::from_str(&grouped_text).unwrap();
        assert!(grouped.get("conflicts").is_none());
        let motion = |m: &Value| {
            format!(
                "{} {}->{}",
                m["robot"].as_str().unwrap(),
                m["from"].as_str().unwrap(),
                m["to"].as_str().unwrap()
            )
        };
        let mut pairs: Vec<(String, String, bool)> = full["conflicts"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| (motion(&p["a"]), motion(&p["b"]), p["source"] == "declared"))
            .collect();
        let mut from_groups = Vec::new();
        for g in grouped["conflict_groups"].as_array().unwrap() {
            let declared: Vec<&str> = g["declared"]
                .as_array()
                .map_or(vec![], |d| d.iter().map(|x| x.as_str().unwrap()).collect());
            for w in g["with"].as_array().unwrap() {
                let w = w.as_str().unwrap();
                let b = format!("{} {w}", g["b"].as_str().unwrap());
                from_groups.push((motion(&g["a"]), b, declared.contains(&w)));
            }
        }
        pairs.sort();
        from_groups.sort();
        assert!(pairs.len() >= 16, "{file}: {}", pairs.len());
        assert_eq!(pairs, from_groups, "{file}");
        assert!(pairs.iter().any(|p| p.2), "{file}: some declared pairs");
        if pairs.len() > 1000 {
            assert!(
                grouped_text.len() * 4 < out.len(),
                "{} vs {}",
                grouped_text.len(),
                out.len()
            );
        }
    }
}

#[test]
fn search_results_are_bounded_by_steps_and_the_same_every_time() {
    // A generated cell too big to prove in 3000 steps: the step budget stops the search
    // (said in the JSON), it is kept to within one expansion, and the result does not
    // depend on how fast the machine is: two runs agree on every number but the time.
    let dir = scratch("steps");
    // (4 x 12 is proven at the start state since the root bound has the Lagrangian
    // relaxations; 4 x 20 is not.)
    let (code, cell, _) = run(&["gen", "--robots", "4", "--tasks", "20", "--seed", "1"]);
    assert_eq!(code, 0);
    let p = dir.join("g.cell");
    std::fs::write(&p, cell).unwrap();
    let p = p.display().to_string();
    let args = [
        "optimal",
        &p,
        "--interrupt",
        "0",
        "--steps",
        "3000",
        "--json",
    ];
    let runs: Vec<Value> = (0..2)
        .map(|_| {
            let (code, out, err) = run(&args);
            assert_eq!(code, 0, "{err}");
            serde_json::from_str(&out).unwrap()
        })
        .collect();
    let v = &runs[0];
    assert_eq!(v["stopped_by"], "steps", "{v}");
    assert_eq!(v["proven"], false);
    let steps = v["steps"].as_u64().unwrap();
    assert!((3000..3000 + 200).contains(&steps), "{steps} steps");
    for key in [
        "cycle_s",
        "lower_bound_s",
        "steps",
        "expanded_states",
        "schedule",
    ] {
        assert_eq!(runs[0][key], runs[1][key], "{key} differs between two runs");
    }
    // A wall-clock budget may cut the search off too, and then the output says that
    // the numbers depend on the machine.
    // (Within 1 ms it may not even find a schedule: exit 1, and the same words.)
    let (_, out, _) = run(&["optimal", &p, "--interrupt", "0", "--budget", "1ms"]);
    assert!(
        out.contains("time budget (a result that depends on the machine and its load)"),
        "{out}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn stochastic_optimal_is_bounded_past_exact_sizes() {
    // With interruptions a 10 x 40 cell is far past the exact MDP: the exact attempt,
    // the best-case search and the re-planning policy's simulation are each bounded by
    // the cell's size and the step budget (before, the first and the last were not, and
    // the command ran for minutes whatever its budget), and the result is the policy's
    // simulated mean with a lower bound below it.
    let dir = scratch("stochastic");
    let (code, cell, _) = run(&["gen", "--robots", "10", "--tasks", "40", "--seed", "0"]);
    assert_eq!(code, 0);
    let p = dir.join("line.cell");
    std::fs::write(&p, cell).unwrap();
    let p = p.display().to_string();
    let args = [
        "optimal",
        &p,
        "--interrupt",
        "0.0125",
        "--steps",
        "20000",
        "--json",
    ];
    let (code, out, err) = run(&args);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["method"], "replanning", "{v}");
    assert_eq!(v["proven"], false);
    let (mean, ci, bound) = (
        v["cycle_s"].as_f64().unwrap(),
        v["ci95_s"].as_f64().unwrap(),
        v["lower_bound_s"].as_f64().unwrap(),
    );
    assert!(
        ci > 0.0 && mean - ci > bound,
        "{mean} ± {ci} against {bound}"
    );
    // The schedule without interruptions never beats the bound either.
    assert!(v["schedule_cycle_s"].as_f64().unwrap() >= bound, "{v}");
    let _ = std::fs::remove_dir_all(&dir);
}
