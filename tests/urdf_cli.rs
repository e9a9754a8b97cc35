//! The back ends downstream of the URDF geometry, through the `cellc` program as a user
//! runs it: on `examples/underbody_urdf_reduced.cell` (two IRB 6640 models, small
//! enough for Storm) Storm on the PRISM that `cellc prism` writes agrees with `cellc
//! explore` on the states, the optimal, worst and random expected cycle times and every
//! property, to 1e-6; on the full `examples/underbody_urdf.cell`, `cellc prism` writes
//! a model of all four robots, `cellc explore` stops at its state bound with a clear
//! message, `cellc optimal` finds a schedule no shorter than its lower bound, and `cellc
//! serve` with `cellc twin` plays cycles with no two conflicting motions overlapping.

#[path = "bridge_common.rs"]
mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use cellc_tests::{root, storm_python};
use common::{CELLC, Proc, wait_for};
use serde_json::Value;

fn example(name: &str) -> PathBuf {
    root().join("examples").join(name)
}

/// `cellc ARGS…`: exit code, stdout, stderr.
fn cellc(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(CELLC).args(args).output().expect("run cellc");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cellc-urdf-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `cellc prism --model MODEL` on `cell`, then Storm on it: the states and each
/// property's value by its name in the properties file.
fn storm(py: &Path, cell: &Path, model: &str, dir: &Path) -> (u64, Vec<(String, Value)>) {
    let (m, p) = (
        dir.join(format!("{model}.prism")),
        dir.join(format!("{model}.props")),
    );
    let (code, _, err) = cellc(&[
        "prism",
        cell.to_str().unwrap(),
        "-q",
        "--model",
        model,
        "-o",
        m.to_str().unwrap(),
        "--props",
        p.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "cellc prism: {err}");
    let out = Command::new(py)
        .arg(root().join("tests/storm/check.py"))
        .args([&m, &p])
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "Storm: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: Value = serde_json::from_slice(&out.stdout).unwrap();
    // check.py answers in the file's order of properties.
    let names: Vec<String> = std::fs::read_to_string(&p)
        .unwrap()
        .lines()
        .filter_map(|l| Some(l.strip_prefix('"')?.split_once('"')?.0.to_string()))
        .collect();
    let results = json["results"].as_array().unwrap();
    assert_eq!(names.len(), results.len(), "{names:?}");
    let values = names
        .into_iter()
        .zip(results.iter().map(|r| r["value"].clone()))
        .collect();
    (json["states"].as_u64().unwrap(), values)
}

fn get<'a>(values: &'a [(String, Value)], name: &str) -> &'a Value {
    &values
        .iter()
        .find(|(n, _)| n == name)
        .unwrap_or_else(|| panic!("no property {name} in {values:?}"))
        .1
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-6 * a.abs().max(b.abs()).max(1.0)
}

#[test]
fn storm_agrees_with_explore_on_the_reduced_urdf_cell() {
    let Some(py) = storm_python() else { return };
    let cell = example("underbody_urdf_reduced.cell");
    let (code, out, err) = cellc(&["explore", cell.to_str().unwrap(), "--json", "-q"]);
    assert_eq!(code, 0, "cellc explore: {err}");
    let ex: Value = serde_json::from_str(&out).unwrap();
    let states = ex["states"].as_u64().unwrap();
    assert!(
        states < 400_000,
        "{states} states: too many for Storm in a test"
    );
    let dir = scratch("storm");
    let (mdp_states, mdp) = storm(&py, &cell, "mdp", &dir);
    let (dtmc_states, dtmc) = storm(&py, &cell, "dtmc", &dir);
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(mdp_states, states, "reachable states, Storm vs explore");
    assert_eq!(dtmc_states, states);
    let num = |v: &Value| v.as_f64().unwrap_or_else(|| panic!("{v} is not a number"));
    let optimal = num(&ex["optimal_cycle_s"]);
    let random = num(&ex["random_cycle_s"]);
    assert!(close(num(get(&mdp, "std_cycle_time")), optimal));
    assert!(close(num(get(&dtmc, "std_cycle_time")), random));
    assert_eq!(num(get(&mdp, "std_collision")), 0.0);
    assert_eq!(num(&ex["max_collision_probability"]), 0.0);
    assert_eq!(num(get(&mdp, "std_completion")), 1.0);
    // Every property of the cell, min and max (mdp) and random (dtmc).
    let props = ex["properties"].as_array().unwrap();
    assert_eq!(props.len(), 4);
    for p in props {
        let name = p["name"].as_str().unwrap();
        if let Some(holds) = p["holds"].as_bool() {
            assert_eq!(get(&mdp, name).as_bool(), Some(holds), "{name} (mdp)");
            assert_eq!(get(&dtmc, name).as_bool(), Some(holds), "{name} (dtmc)");
        } else {
            for (storm_v, ours) in [
                (get(&mdp, &format!("{name}_min")), &p["min"]),
                (get(&mdp, &format!("{name}_max")), &p["max"]),
                (get(&dtmc, name), &p["random"]),
            ] {
                assert!(
                    close(num(storm_v), num(ours)),
                    "{name}: Storm {storm_v}, explore {ours}"
                );
            }
        }
    }
    eprintln!(
        "underbody_urdf_reduced: {states} states; optimal {optimal:.6} s, random {random:.6} s, worst {} s: Storm and explore agree",
        props[3]["max"]
    );
}

#[test]
fn prism_explore_and_optimal_run_on_the_urdf_cell() {
    let cell = example("underbody_urdf.cell");
    let cell = cell.to_str().unwrap();
    let dir = scratch("prism");
    let model = dir.join("m.prism");
    let (code, _, err) = cellc(&["prism", cell, "-q", "-o", model.to_str().unwrap()]);
    assert_eq!(code, 0, "cellc prism: {err}");
    let text = std::fs::read_to_string(&model).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let modules: Vec<&str> = text
        .lines()
        .filter_map(|l| l.strip_prefix("module "))
        .collect();
    for r in ["R00", "R01", "R02", "R03"] {
        assert!(
            modules.contains(&format!("robot_{r}").as_str()),
            "{modules:?}"
        );
    }
    assert_eq!(
        modules.len(),
        4 + 12,
        "a module per robot and per task: {modules:?}"
    );
    // Four robots at 100 ms ticks: beyond exact analysis, said so, and bounded instead.
    let (code, out, err) = cellc(&[
        "explore",
        cell,
        "-q",
        "--max-states",
        "200000",
        "--bound-states",
        "20000",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("200000"), "{err}");
    assert!(out.contains("optimal cycle time     in ["), "{out}");
    // Without interruptions the search proves its schedule optimal.
    let optimal = |extra: &[&str]| {
        let mut args = vec!["optimal", cell, "-q", "--json", "--steps", "20000"];
        args.extend_from_slice(extra);
        let (code, out, err) = cellc(&args);
        assert_eq!(code, 0, "cellc optimal: {err}");
        serde_json::from_str::<Value>(&out).unwrap()
    };
    let num = |v: &Value, k: &str| {
        v[k].as_f64()
            .unwrap_or_else(|| panic!("no number {k}: {v}"))
    };
    let det = optimal(&["--interrupt", "0"]);
    let (schedule, bound) = (num(&det, "schedule_cycle_s"), num(&det, "lower_bound_s"));
    assert_eq!(det["proven"], true, "{det}");
    assert!(bound > 0.0 && (schedule - bound).abs() < 1e-9, "{det}");
    let entries = det["schedule"].as_array().unwrap();
    // Every task once (twelve weld points), within the cycle.
    let mut tasks: Vec<&str> = entries
        .iter()
        .map(|e| e["task"].as_str().unwrap())
        .collect();
    tasks.sort();
    tasks.dedup();
    assert_eq!((entries.len(), tasks.len()), (12, 12), "{det}");
    assert!(
        entries.iter().all(|e| num(e, "end_s") <= schedule + 1e-9),
        "{det}"
    );
    // With the cell's interruptions: the re-planning policy's expected cycle time, no
    // less than the lower bound (within its 95 % interval).
    let sto = optimal(&[]);
    let (expected, ci, lower) = (
        num(&sto, "cycle_s"),
        num(&sto, "ci95_s"),
        num(&sto, "lower_bound_s"),
    );
    assert_eq!(sto["method"], "replanning", "{sto}");
    assert!(expected + ci >= lower && expected >= schedule, "{sto}");
    eprintln!(
        "underbody_urdf: optimal schedule {schedule:.1} s (proven); with interruptions {expected:.3} ± {ci:.3} s, lower bound {lower:.3} s"
    );
}

#[test]
fn serve_and_twin_play_the_urdf_cell_without_violations() {
    let cell = example("underbody_urdf.cell");
    let cell = cell.to_str().unwrap();
    let dir = scratch("serve");
    let journal = dir.join("journal.jsonl");
    let serve = Proc::spawn(
        &[
            "serve",
            cell,
            "-q",
            "--listen",
            "127.0.0.1:0",
            "--journal",
            journal.to_str().unwrap(),
        ],
        false,
    );
    let mut addr = String::new();
    wait_for("serve to listen", 60, || {
        addr = serve
            .log()
            .iter()
            .find_map(|l| l.strip_prefix("serve: listening on "))
            .unwrap_or_default()
            .to_string();
        !addr.is_empty()
    });
    let mut twin = Proc::spawn(
        &[
            "twin",
            cell,
            "-q",
            "--connect",
            &addr,
            "--json",
            "--speed",
            "200",
            "--noise",
            "0.2",
            "--cycles",
            "5",
            "--timeout",
            "30",
        ],
        true,
    );
    let (code, out) = twin.output();
    let s: Value = serde_json::from_str(&out)
        .unwrap_or_else(|e| panic!("twin summary ({e}): {out}\n{}", twin.log().join("\n")));
    assert_eq!(s["violations"], 0, "{s}");
    assert_eq!(code, Some(0), "{s}");
    assert_eq!(s["cycles"], 5, "{s}");
    let mean = s["mean_cycle_s"].as_f64().unwrap();
    assert!(mean > 0.0, "{s}");
    let _ = std::fs::remove_dir_all(&dir);
    eprintln!("underbody_urdf: 5 cycles played by the twin, mean {mean:.2} s, 0 violations");
}
