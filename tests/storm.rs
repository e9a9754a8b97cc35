//! Cross-checks with Storm: the PRISM that cellc emits parses and builds in Storm as an
//! mdp and as a dtmc, the shield is safe (`Pmax=? [F "collision"]` = 0), no scheduler
//! can prevent completion (`Pmin=? [F "cycle_completed"]` = 1), the optimal expected
//! cycle time is finite, and every property of the cell parses. A model emitted without
//! the shield lets Storm find collisions: the check can fail.
//!
//! Storm runs through `tests/storm/check.py` with the Python named by `CELLC_PYTHON`
//! (the test command, `scripts/test`, installs stormpy and sets it). Without it these
//! tests fail, unless `CELLC_SKIP_STORM=1` says to skip them (and they say so).

use std::path::{Path, PathBuf};
use std::process::Command;

use cell_runtime::analysis::explore::{ExploreOptions, explore};
use cell_runtime::model::automaton::Automaton;
use cell_runtime::model::spec::CellSpec;
use cellc::lower::prism::{self, ModelType, PrismOptions, PrismOutput};
use cellc::pipeline;
use cellc::source::{Origin, Sources};
use cellc_tests::{root, storm_python as python};
use serde_json::Value;

/// Compile a cell file (imports resolve next to it) to the runtime spec and PRISM;
/// `None` for a cell PRISM cannot express (a zero-duration task, E0701).
fn try_emit(path: &Path, model: ModelType, shield: bool) -> Option<(CellSpec, PrismOutput)> {
    let name = path.display().to_string();
    let mut sources = Sources::new();
    let text = std::fs::read_to_string(path).unwrap();
    let id = sources.add(name.clone(), text, Origin::Disk(path.to_path_buf()));
    let compiled = pipeline::compile(&mut sources, id);
    let (Some(cell), Some(layout)) = (&compiled.cell, &compiled.layout) else {
        panic!(
            "{name} does not compile:\n{}",
            cellc::diagnostics::render_plain(&sources, &compiled.diagnostics)
        );
    };
    let spec = cellc::lower::automaton::spec(cell, layout);
    let opts = PrismOptions {
        model,
        shield,
        source_name: name.clone(),
        ..PrismOptions::default()
    };
    match prism::emit(&spec, cell, &sources, &opts) {
        Ok(out) => Some((spec, out)),
        Err(d) if d.iter().all(|d| d.code == cellc::diagnostics::Code::E0701) => None,
        Err(d) => panic!("{name}: {}", cellc::diagnostics::render_plain(&sources, &d)),
    }
}

fn emit(path: &Path, model: ModelType, shield: bool) -> (CellSpec, PrismOutput) {
    try_emit(path, model, shield).unwrap_or_else(|| panic!("{} has no PRISM form", path.display()))
}

struct StormRun {
    json: Value,
}

impl StormRun {
    fn value(&self, property: &str) -> &Value {
        let results = self.json["results"].as_array().expect("results");
        &results
            .iter()
            .find(|r| r["property"].as_str() == Some(property))
            .unwrap_or_else(|| panic!("no result for {property}; have {results:?}"))["value"]
    }

    fn number(&self, property: &str) -> f64 {
        self.value(property)
            .as_f64()
            .unwrap_or_else(|| panic!("{property} is not a number"))
    }

    fn states(&self) -> u64 {
        self.json["states"].as_u64().unwrap()
    }
}

/// Storm on the emitted model with its properties; the time-bounded properties, in
/// Storm's reward-bounded form (commented out in the file for PRISM's sake), are only
/// parsed: Storm's reward-bounded engine exhausts memory on these models even for a
/// bound of 2 ticks (seen with stormpy 2.0), so their numbers come from the runtime.
fn storm(py: &Path, name: &str, out: &PrismOutput) -> StormRun {
    let dir = std::env::temp_dir().join(format!("cellc-storm-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let model = dir.join("model.prism");
    let props = dir.join("model.props");
    std::fs::write(&model, &out.model).unwrap();
    std::fs::write(&props, &out.props).unwrap();
    let storm_only: Vec<String> = out
        .props
        .lines()
        .filter_map(|l| l.strip_prefix("// \""))
        .map(|l| format!("\"{l}"))
        .collect();
    let output = Command::new(py)
        .arg(root().join("tests/storm/check.py"))
        .arg(&model)
        .arg(&props)
        .args(&storm_only)
        .output()
        .expect("run python");
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        output.status.success(),
        "Storm failed on {name}: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let json: Value = serde_json::from_slice(&output.stdout).expect("json from check.py");
    let n = json["results"].as_array().unwrap().len();
    let expected = out.props.lines().filter(|l| l.starts_with('"')).count();
    assert_eq!(
        n, expected,
        "{name}: every property must be parsed and checked"
    );
    assert_eq!(
        json["parsed_only"].as_u64(),
        Some(storm_only.len() as u64),
        "{name}: time-bounded properties parse"
    );
    StormRun { json }
}

/// The cells Storm checks: every example small enough for exact analysis, every valid
/// fixture, and the reduced copy of the underbody cell (`tests/fixtures/storm`; the full
/// cell has far more states than Storm can build, see that file).
fn cells() -> Vec<PathBuf> {
    let mut out = Vec::new();
    for dir in ["examples", "tests/fixtures/ok", "tests/fixtures/storm"] {
        let mut paths: Vec<PathBuf> = std::fs::read_dir(root().join(dir))
            .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
            .unwrap_or_default();
        paths.sort();
        for p in paths
            .into_iter()
            .filter(|p| p.extension().is_some_and(|e| e == "cell"))
        {
            if p.file_name().is_some_and(|n| n == "underbody.cell") {
                continue;
            }
            let text = std::fs::read_to_string(&p).unwrap();
            // Libraries (kinds only) have nothing to check.
            if text.lines().any(|l| l.trim_start().starts_with("cell ")) {
                out.push(p);
            }
        }
    }
    out
}

/// Cells with more reachable states than this are left to the runtime (Storm takes
/// about a minute and gigabytes of memory per million states of these models).
const STORM_MAX_STATES: usize = 400_000;

fn rel_close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-6 * a.abs().max(b.abs()).max(1e-12)
}

/// Storm on every cell, and the runtime's exact analysis on the same spec: the same
/// numbers of states, choices and transitions, the same optimal (Rmin) and random (dtmc)
/// expected cycle times to 1e-6 relative.
#[test]
fn storm_confirms_every_cell() {
    let Some(py) = python() else { return };
    let mut checked = Vec::new();
    let mut skipped = Vec::new();
    for path in cells() {
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        let Some((spec, model)) = try_emit(&path, ModelType::Mdp, true) else {
            eprintln!("{name}: has a zero-duration task, which PRISM cannot express (E0701)");
            skipped.push(name);
            continue;
        };
        // Build size permitting: the runtime explores first, bounded; a cell beyond the
        // bound is too large for Storm in a test (it is checked by sampling elsewhere).
        let aut = Automaton::new(&spec).expect("valid spec");
        let space = match explore(
            &aut,
            &ExploreOptions {
                max_states: STORM_MAX_STATES,
            },
        ) {
            Ok(space) => space,
            Err(e) => {
                eprintln!("{name}: {e}: too large for Storm in a test, skipped here");
                skipped.push(name);
                continue;
            }
        };
        let mdp = storm(&py, &format!("{name}-mdp"), &model);
        assert_eq!(
            mdp.number("Pmax=? [F \"collision\"]"),
            0.0,
            "{name}: the shield must be safe"
        );
        assert_eq!(
            mdp.number("Pmin=? [F \"cycle_completed\"]"),
            1.0,
            "{name}: completion"
        );
        let rmin = mdp.number("R{\"time\"}min=? [F \"cycle_completed\"]");
        assert!(rmin.is_finite() && rmin > 0.0, "{name}: Rmin = {rmin}");
        assert_eq!(
            mdp.value("P>=1 [G F \"cycle_completed\"]"),
            &Value::Bool(true),
            "{name}"
        );
        assert_eq!(mdp.json["deadlocks"].as_u64(), Some(0), "{name}: deadlocks");
        let (_, model) = emit(&path, ModelType::Dtmc, true);
        let dtmc = storm(&py, &format!("{name}-dtmc"), &model);
        assert_eq!(
            dtmc.states(),
            mdp.states(),
            "{name}: same state space as mdp and dtmc"
        );
        assert_eq!(dtmc.number("P=? [F \"collision\"]"), 0.0, "{name}");
        let random = dtmc.number("R{\"time\"}=? [F \"cycle_completed\"]");
        assert!(
            random >= rmin - 1e-9,
            "{name}: random {random} beats optimal {rmin}"
        );

        // The runtime's own exact analysis of the same cell.
        let st = space.stats();
        assert_eq!(
            st.states,
            mdp.states(),
            "{name}: reachable states, runtime vs Storm"
        );
        assert_eq!(
            st.choices,
            mdp.json["choices"].as_u64().unwrap(),
            "{name}: choices"
        );
        assert_eq!(
            st.transitions,
            mdp.json["transitions"].as_u64().unwrap(),
            "{name}: transitions"
        );
        let opt = space.min_expected_time().initial_seconds();
        let rnd = space.random_expected_time().initial_seconds();
        assert!(
            rel_close(opt, rmin),
            "{name}: optimal {opt} (runtime) vs {rmin} (Storm)"
        );
        assert!(
            rel_close(rnd, random),
            "{name}: random {rnd} (runtime) vs {random} (Storm)"
        );
        assert_eq!(space.max_collision_probability().initial(), 0.0, "{name}");
        eprintln!(
            "{name}: {} states, Rmin {rmin:.6} s, random {random:.6} s (runtime and Storm agree)",
            mdp.states()
        );
        checked.push(name);
    }
    eprintln!(
        "Storm checked {} cells: {checked:?}; too large: {skipped:?}",
        checked.len()
    );
    for must in [
        "small_glue",
        "fixture_station",
        "underbody_reduced",
        "underbody_urdf_reduced",
    ] {
        assert!(
            checked.iter().any(|c| c == must),
            "{must} must be checked by Storm"
        );
    }
}

#[test]
fn storm_finds_collisions_without_the_shield() {
    let Some(py) = python() else { return };
    let (_, model) = emit(
        &root().join("examples/small_glue.cell"),
        ModelType::Mdp,
        false,
    );
    let unsafe_model = storm(&py, "small_glue-noshield", &model);
    let p = unsafe_model.number("Pmax=? [F \"collision\"]");
    assert!(
        p > 0.0,
        "without the shield some scheduler must be able to collide, got {p}"
    );
}
