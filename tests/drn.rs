//! The chain of one scheduler, exactly, two ways: `cellc explore --scheduler S` solves
//! it in-house, and `cellc prism --format drn --scheduler S` writes it for Storm, which
//! checks it without cellc's help. On small_glue, fixture_station, underbody_reduced
//! and the underbody cell itself (its greedy chain explored up to the interruptions
//! that matter, the rest bounded: Storm's numbers on that file are the upper ends,
//! within the error explore proves),
//! for greedy, ql and the uniform random scheduler, Storm on the DRN must give the
//! expected cycle time, every property of the file and the cycle-time CDF at several
//! points that explore gives, to 1e-6; and explore's distribution must agree with its
//! own expected cycle time and with the cell's time-bounded property.
//!
//! Storm runs once for every model, through `tests/storm/batch.py` with the Python named
//! by `CELLC_PYTHON` (see `tests/storm.rs`; `CELLC_SKIP_STORM=1` skips the Storm half).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Command;

use cellc_tests::{root, storm_python as python};
use serde_json::{Value, json};

const CELLC: &str = env!("CARGO_BIN_EXE_cellc-e2e");

fn cellc(args: &[&str]) -> Vec<u8> {
    let out = Command::new(CELLC).args(args).output().expect("run cellc");
    assert!(
        out.status.success(),
        "cellc {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

/// The properties of a dtmc properties file by name: the active ones, and the
/// reward-bounded forms kept for Storm in comments.
fn storm_properties(text: &str) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    for line in text.lines() {
        let l = line.trim();
        let l = l
            .strip_prefix("// ")
            .filter(|r| r.starts_with('"'))
            .unwrap_or(l);
        if let Some((name, formula)) = l.strip_prefix('"').and_then(|r| r.split_once("\": ")) {
            out.insert(name.to_string(), formula.trim_end_matches(';').to_string());
        }
    }
    out
}

/// The labels the DRN file gives some state (DRN declares a label by its use: one
/// that holds nowhere is absent, and Storm refuses a property naming it).
fn drn_labels(text: &str) -> std::collections::BTreeSet<String> {
    text.lines()
        .filter_map(|l| l.strip_prefix("state "))
        .flat_map(|l| l.split_once(']').map_or("", |x| x.1).split_whitespace())
        .map(str::to_string)
        .collect()
}

/// `formula` with every label absent from `labels` written as one that holds in no
/// state, `"init" & !"init"` (Storm parses no `false` without a program); the reward
/// models in braces are left alone.
fn absent_false(formula: &str, labels: &std::collections::BTreeSet<String>) -> String {
    let mut out = String::new();
    let mut rest = formula;
    while let Some(i) = rest.find('"') {
        let Some(j) = rest[i + 1..].find('"') else {
            break;
        };
        let name = &rest[i + 1..i + 1 + j];
        out.push_str(&rest[..i]);
        if rest[..i].ends_with('{') || labels.contains(name) {
            out.push_str(&rest[i..i + j + 2]);
        } else {
            out.push_str(r#"("init" & !"init")"#);
        }
        rest = &rest[i + j + 2..];
    }
    out.push_str(rest);
    out
}

struct Case {
    name: String,
    drn: PathBuf,
    explore: Value,
    /// Storm's property name → (formula, the value explore gives).
    checks: BTreeMap<String, (String, Value)>,
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-6 * a.abs().max(b.abs()).max(1.0)
}

#[test]
fn storm_agrees_with_explore_on_each_schedulers_chain() {
    let dir = std::env::temp_dir().join(format!("cellc-drn-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cells = [
        (
            "small_glue",
            "examples/small_glue.cell",
            &["greedy", "ql", "random"][..],
        ),
        (
            "fixture_station",
            "examples/fixture_station.cell",
            &["greedy", "ql", "random"][..],
        ),
        (
            "underbody_reduced",
            "tests/fixtures/storm/underbody_reduced.cell",
            &["greedy"][..],
        ),
        // The seed's own cell: its greedy chain explored up to the interruptions that
        // matter (far more than 100 M states whole), the rest bounded.
        ("underbody", "examples/underbody.cell", &["greedy"][..]),
    ];
    let mut cases = Vec::new();
    for (cell, file, schedulers) in cells {
        let file = root().join(file);
        let file = file.to_str().unwrap();
        for &s in schedulers {
            let mut extra = vec!["--scheduler", s];
            if s == "ql" {
                extra.extend(["--episodes", "300", "--seed", "3"]);
            }
            let mut args = vec!["explore", file, "--json"];
            args.extend(&extra);
            let explore: Value = serde_json::from_slice(&cellc(&args)).unwrap();
            let name = format!("{cell}/{s}");
            let drn = dir.join(format!("{cell}_{s}.drn"));
            let props = dir.join(format!("{cell}_{s}.props"));
            let mut args = vec!["prism", file, "--format", "drn", "-o"];
            args.push(drn.to_str().unwrap());
            args.extend(["--props", props.to_str().unwrap()]);
            args.extend(&extra);
            cellc(&args);

            // explore's own consistency: the distribution's mean is the expected time.
            let mean = explore["scheduler_cycle_s"]
                .as_f64()
                .expect("a finite cycle time");
            let d = &explore["cycle_distribution"];
            let chain = &explore["chain"];
            let beyond = chain["frontier_probability"].as_f64().unwrap_or(0.0);
            let error = explore["scheduler_cycle_error"]
                .as_f64()
                .expect("an error bound");
            assert!(error <= 1e-6, "{name}: error {error}");
            if cell == "underbody" {
                // Explored in part: the frontier is real, its weight tiny and bounded.
                assert!(chain["frontier"].as_u64().unwrap() > 0, "{name}: {chain}");
                assert!(chain["deadlock_free"] == true, "{name}: {chain}");
                assert!(beyond > 0.0 && beyond < 1e-6, "{name}: {chain}");
            }
            let left = d["left"].as_f64().unwrap();
            assert!(left <= beyond + 1e-9, "{name}: {d} vs {chain}");
            assert!(
                close(d["mean"].as_f64().unwrap(), mean),
                "{name}: {d} vs {mean}"
            );
            let cdf: Vec<(f64, f64)> = explore["cycle_cdf"]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
                .collect();
            assert!(
                cdf.windows(2)
                    .all(|w| w[0].0 < w[1].0 && w[0].1 <= w[1].1 + 1e-15)
            );

            let text = std::fs::read_to_string(&props).unwrap();
            let formulas = storm_properties(&text);
            let labels = drn_labels(&std::fs::read_to_string(&drn).unwrap());
            assert!(
                labels.contains("init") && labels.contains("cycle_completed"),
                "{name}"
            );
            let mut checks = BTreeMap::new();
            for p in explore["properties"].as_array().unwrap() {
                let pname = p["name"].as_str().unwrap();
                let formula = formulas
                    .get(pname)
                    .unwrap_or_else(|| panic!("{name}: {pname}"));
                // One choice a state (or the uniform reading): the chain's value.
                let verdict = ["P>", "P<"].iter().any(|b| formula.starts_with(b));
                let (formula, want) = if verdict && cell == "underbody" {
                    // Explored in part, a `P >= 1` may stay undecided: the probability
                    // itself is compared (within explore's error, far below 1e-6).
                    let body = &formula[formula.find('[').unwrap()..];
                    (format!("P=? {body}"), p["random"].clone())
                } else if verdict {
                    (formula.clone(), p["holds"].clone())
                } else {
                    (formula.clone(), p["random"].clone())
                };
                checks.insert(pname.to_string(), (absent_false(&formula, &labels), want));
            }
            checks.insert(
                "cycle_time".into(),
                (r#"R{"time"}=? [ F "cycle_completed" ]"#.into(), json!(mean)),
            );
            // The part left out: Storm's weight of it is within explore's bound.
            if labels.contains("frontier") {
                checks.insert(
                    "reach_frontier".into(),
                    (r#"P=? [ F "frontier" ]"#.into(), json!(beyond)),
                );
            }
            // The cell's own time bound, read off the CDF, is its property's value.
            if let Some(q) = explore["properties"]
                .as_array()
                .unwrap()
                .iter()
                .find(|p| p["name"] == "quick")
            {
                let f = cdf
                    .iter()
                    .take_while(|p| p.0 <= 15.0 + 1e-9)
                    .last()
                    .map_or(0.0, |p| p.1);
                assert!(
                    close(f, q["random"].as_f64().unwrap()),
                    "{name}: CDF(15 s) {f} vs {q}"
                );
            }
            // The uniform chain's DRN merges each state's choices, its reward the mean
            // of theirs: right for expected times and untimed properties, not for
            // reward bounds (docs/SEMANTICS.md), so its CDF is checked in-house only.
            if s == "random" {
                checks.retain(|_, (f, _)| !f.contains(r#"{"ticks"}"#));
                cases.push(Case {
                    name,
                    drn,
                    explore,
                    checks,
                });
                continue;
            }
            // Storm's reward-bounded analysis runs out of memory on the underbody
            // chain (more than 24 GB on a 200 000-state one): its CDF is checked on the three
            // smaller cells, and in-house against its own mean above.
            if cell == "underbody" {
                cases.push(Case {
                    name,
                    drn,
                    explore,
                    checks,
                });
                continue;
            }
            // The CDF at its first point, a middle one, and where it passes 0.99.
            let tick_s = d["tick_s"].as_f64().unwrap();
            let mut picks = vec![0, cdf.len() / 2];
            picks.extend(cdf.iter().position(|p| p.1 >= 0.99));
            for i in picks {
                let (x, f) = cdf[i];
                let k = (x / tick_s).round() as u64;
                checks.insert(
                    format!("cdf_{k}"),
                    (
                        format!(r#"P=? [ F{{"ticks"}}<={k} "cycle_completed" ]"#),
                        json!(f),
                    ),
                );
            }
            cases.push(Case {
                name,
                drn,
                explore,
                checks,
            });
        }
    }
    assert_eq!(cases.len(), 8);
    let Some(py) = python() else {
        let _ = std::fs::remove_dir_all(&dir);
        return;
    };
    // The solver named (Storm's default picks one for expected rewards that runs out
    // of memory on the underbody chain).
    let job = json!({
        "models": cases.iter().map(|c| json!({
            "path": c.drn.display().to_string(),
            "linear_solver": "topological",
            "properties": c.checks.iter().map(|(n, (f, _))| json!({"name": n, "formula": f})).collect::<Vec<_>>(),
        })).collect::<Vec<_>>()
    });
    let job_path = dir.join("job.json");
    std::fs::write(&job_path, job.to_string()).unwrap();
    let output = Command::new(&py)
        .arg(root().join("tests/storm/batch.py"))
        .arg(&job_path)
        .output()
        .expect("run python");
    assert!(
        output.status.success(),
        "Storm failed ({}; the models are kept in {}): {}",
        output.status,
        dir.display(),
        String::from_utf8_lossy(&output.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
    let storm: Value = serde_json::from_slice(&output.stdout).unwrap();
    let mut failures = Vec::new();
    let mut checked = 0;
    for (c, m) in cases.iter().zip(storm["models"].as_array().unwrap()) {
        assert_eq!(m["states"], c.explore["states"], "{}: states", c.name);
        for (pname, (formula, want)) in &c.checks {
            let got = &m["results"][pname];
            let ok = match (want, got) {
                (Value::Number(a), Value::Number(b)) if pname == "reach_frontier" => {
                    let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
                    b > 0.0 && b <= a
                }
                (Value::Bool(a), Value::Bool(b)) => a == b,
                (Value::Number(a), Value::Number(b)) => {
                    close(a.as_f64().unwrap(), b.as_f64().unwrap())
                }
                _ => false,
            };
            checked += 1;
            if !ok {
                failures.push(format!(
                    "{} {pname} ({formula}): explore {want}, Storm {got}",
                    c.name
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(checked >= 40, "only {checked} values checked");
}

/// The exact value of a scheduler's chain lies inside the interval `verify` samples for
/// the same scheduler, and the verdicts agree (SPRT at 99.9 %, indifference 0.01, and
/// none of these properties lies within 0.01 of its bound).
#[test]
fn explore_lies_inside_verify_for_the_same_scheduler() {
    for file in ["examples/small_glue.cell", "examples/fixture_station.cell"] {
        let file = root().join(file);
        let file = file.to_str().unwrap();
        for s in ["greedy", "random"] {
            let explore: Value =
                serde_json::from_slice(&cellc(&["explore", file, "--json", "--scheduler", s]))
                    .unwrap();
            let verify: Value = serde_json::from_slice(&cellc(&[
                "verify",
                file,
                "--json",
                "--scheduler",
                s,
                "--confidence",
                "0.999",
                "--width",
                "0.01",
                "--seed",
                "5",
            ]))
            .unwrap();
            let exact = explore["properties"].as_array().unwrap();
            let sampled = verify["properties"].as_array().unwrap();
            assert_eq!(exact.len(), sampled.len(), "{file} {s}");
            for (e, v) in exact.iter().zip(sampled) {
                let name = format!("{file} {s} {}", e["name"]);
                assert_eq!(e["name"], v["name"], "{name}");
                let value = e["random"].as_f64().unwrap();
                match v["interval"].as_array() {
                    Some(iv) => {
                        let (lo, hi) = (iv[0].as_f64().unwrap(), iv[1].as_f64().unwrap());
                        assert!(
                            lo <= value && value <= hi,
                            "{name}: exact {value} outside the sampled [{lo}, {hi}]"
                        );
                    }
                    None => assert_eq!(e["holds"], v["result"], "{name}: {e} vs {v}"),
                }
            }
        }
    }
}

/// `cellc explore` past `--max-states`: not an error but a proved interval on the
/// optimum (JSON `optimal_cycle_interval`, and `partial` saying how), which holds the
/// exact optimum a whole exploration finds; the text says it is an interval.
#[test]
fn explore_past_its_budget_bounds_the_optimum() {
    let file = root().join("examples/small_glue.cell");
    let file = file.to_str().unwrap();
    let whole: Value = serde_json::from_slice(&cellc(&["explore", "-q", file, "--json"])).unwrap();
    let v = whole["optimal_cycle_s"]
        .as_f64()
        .expect("the exact optimum");
    let part: Value = serde_json::from_slice(&cellc(&[
        "explore",
        "-q",
        file,
        "--json",
        "--max-states",
        "3000",
        "--bound-states",
        "3000",
    ]))
    .unwrap();
    let lo = part["optimal_cycle_interval"][0]
        .as_f64()
        .expect("a lower end");
    let hi = part["optimal_cycle_interval"][1]
        .as_f64()
        .expect("an upper end");
    assert!(lo <= v && v <= hi, "[{lo}, {hi}] holds the optimum {v}");
    assert!(
        part["optimal_cycle_s"].is_null(),
        "no exact optimum claimed"
    );
    assert_eq!(part["partial"]["guide"], "greedy");
    assert!(part["partial"]["frontier"].as_u64().unwrap() > 0);
    // Every property has its intervals, holding the whole exploration's values.
    let exact = whole["properties"].as_array().unwrap();
    for (b, x) in part["properties"].as_array().unwrap().iter().zip(exact) {
        for side in ["min", "max", "random"] {
            let iv = &b[format!("{side}_interval")];
            let lo = iv[0].as_f64().unwrap_or(0.0);
            let hi = iv[1].as_f64().unwrap_or(f64::INFINITY);
            let v = x[side].as_f64().unwrap_or(f64::INFINITY);
            assert!(
                lo <= v + 1e-9 && v <= hi + 1e-9,
                "{} {side}: {v} in [{lo}, {hi}]",
                x["name"]
            );
        }
    }
    let text = String::from_utf8(cellc(&[
        "explore",
        "-q",
        file,
        "--max-states",
        "3000",
        "--bound-states",
        "3000",
    ]))
    .unwrap();
    assert!(text.contains("optimal cycle time     in ["), "{text}");
    assert!(
        text.contains("cycle = R =? [ F cycle_completed ]: min in ["),
        "{text}"
    );
}
