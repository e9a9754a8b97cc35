//! The property corpus (`tests/fixtures/props/*.props`): property cases added to small
//! cells of the repository, each checked four ways, all over one cycle:
//! - Storm on the emitted mdp (`Pmin`, `Pmax`, and `P >= p` for every scheduler) and on
//!   the emitted dtmc (the random scheduler) equals `cellc explore`'s exact min, max and
//!   random values and its verdict, to 1e-6 relative;
//! - Storm on the cyclic model (`cellc prism --cycles repeat`) with its translated
//!   properties gives the same numbers (the translation reads the first cycle);
//! - `cellc verify` under the random scheduler (fixed seed) contains Storm's dtmc value
//!   in its interval.
//!
//! Time bounds: the properties file keeps `F <= T` in Storm's reward-bounded form
//! (commented out for PRISM, W0702), which Storm checks on the mdp here. On the dtmc
//! Storm's reward-bounded engine does not finish even for a bound of 2 ticks (stormpy
//! 2.0), so for the dtmc the test adds a clock to the emitted model (a variable counting
//! the ticks of every `advance`, capped above the bound) and checks `F (s & clk <= N)`.
//!
//! Storm runs once for the whole corpus, through `tests/storm/batch.py` with the Python
//! named by `CELLC_PYTHON` (see `tests/storm.rs`; `CELLC_SKIP_STORM=1` skips).
//! `cargo test -p cellc-tests --test props -- --nocapture` prints the table.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use cell_runtime::analysis::exact::{Exact, Values};
use cell_runtime::analysis::explore::{ExploreOptions, explore};
use cell_runtime::model::automaton::Automaton;
use cell_runtime::model::spec::CellSpec;
use cellc::api::explore::exact_properties;
use cellc::api::verify::{VerifyOptions, verify_property, verify_property_with};
use cellc::lower::prism::{self, Cycles, ModelType, PrismOptions};
use cellc::lower::props::{RtQuery, query};
use cellc::model::{Cell, Query};
use cellc::pipeline;
use cellc::source::{Origin, Sources};
use cellc_tests::{root, storm_python as python};
use serde_json::{Value, json};

/// One `.props` file: its cell with the cases added.
struct Case {
    name: String,
    cell: Cell,
    spec: CellSpec,
    sources: Sources,
}

/// The cell named on the `// base:` line with every `property` line of the file added
/// before its closing brace (imports resolve next to the base cell).
fn load(path: &Path) -> Case {
    let text = std::fs::read_to_string(path).unwrap();
    let base = text
        .lines()
        .find_map(|l| l.trim().strip_prefix("// base:"))
        .unwrap_or_else(|| panic!("{}: no `// base:` line", path.display()))
        .trim();
    let base_path = root().join(base);
    let base_text = std::fs::read_to_string(&base_path).unwrap();
    let added: Vec<&str> = text
        .lines()
        .filter(|l| l.trim_start().starts_with("property "))
        .collect();
    assert!(!added.is_empty(), "{}: no properties", path.display());
    let end = base_text.rfind('}').expect("a cell");
    let cell_text = format!(
        "{}\n  // Added by {}:\n  {}\n{}",
        &base_text[..end],
        path.display(),
        added.join("\n  "),
        &base_text[end..]
    );
    let mut sources = Sources::new();
    let id = sources.add(base.to_string(), cell_text, Origin::Disk(base_path.clone()));
    let compiled = pipeline::compile(&mut sources, id);
    let (Some(cell), Some(layout)) = (&compiled.cell, &compiled.layout) else {
        panic!(
            "{} does not compile:\n{}",
            path.display(),
            cellc::diagnostics::render_plain(&sources, &compiled.diagnostics)
        );
    };
    let spec = cellc::lower::automaton::spec(cell, layout);
    Case {
        name: path.file_stem().unwrap().to_string_lossy().to_string(),
        cell: cell.clone(),
        spec,
        sources,
    }
}

fn cases() -> Vec<Case> {
    let dir = root().join("tests/fixtures/props");
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "props"))
        .collect();
    paths.sort();
    paths.iter().map(|p| load(p)).collect()
}

/// The `"name": formula;` lines of a properties file; with `commented`, also those
/// kept in comments (the reward-bounded forms).
fn prop_lines(props: &str, commented: bool) -> Vec<(String, String)> {
    props
        .lines()
        .filter_map(|l| {
            let l = l.trim();
            let l = if commented {
                l.strip_prefix("// ")
                    .filter(|r| r.starts_with('"'))
                    .unwrap_or(l)
            } else {
                l
            };
            let rest = l.strip_prefix('"')?;
            let (name, formula) = rest.split_once("\": ")?;
            Some((name.to_string(), formula.trim_end_matches(';').to_string()))
        })
        .collect()
}

/// `P>=p [ path ]` as the query of its value: `P<op>=? [ path ]`.
fn value_query(bound: &str, op: &str) -> String {
    let (_, path) = bound.split_once('[').unwrap();
    format!("P{op}=? [{path}")
}

/// `P=? [ F{"ticks"}<=N s ]` as `P=? [ F ((s) & clk<=N) ]` on the model with a clock,
/// and N.
fn clocked(formula: &str) -> (String, u64) {
    let (head, rest) = formula.split_once("F{\"ticks\"}<=").unwrap();
    let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
    let n: u64 = digits.parse().unwrap();
    let target = rest[digits.len()..].trim().trim_end_matches(']').trim();
    (format!("{head}F (({target}) & clk<={n}) ]"), n)
}

fn emit(case: &Case, model: ModelType, cycles: Cycles) -> prism::PrismOutput {
    let opts = PrismOptions {
        model,
        cycles,
        shield: true,
        source_name: case.name.clone(),
    };
    prism::emit(&case.spec, &case.cell, &case.sources, &opts).expect("PRISM form")
}

/// A Storm job: a model file and its named properties.
struct Job {
    case: usize,
    kind: &'static str,
    path: PathBuf,
    properties: Vec<(String, String)>,
}

/// The value Storm gave, as a number (infinity for "inf") or a bool.
#[derive(Clone, Debug, PartialEq)]
enum Answer {
    Num(f64),
    Bool(bool),
}

fn answer(v: &Value) -> Answer {
    match v {
        Value::Bool(b) => Answer::Bool(*b),
        Value::String(s) if s == "inf" => Answer::Num(f64::INFINITY),
        v => Answer::Num(v.as_f64().unwrap_or_else(|| panic!("not a value: {v}"))),
    }
}

fn close(a: f64, b: f64) -> bool {
    (a.is_infinite() && b.is_infinite() && a.signum() == b.signum())
        || (a - b).abs() <= 1e-6 * a.abs().max(b.abs()).max(1e-9)
}

fn num(x: Option<f64>) -> f64 {
    x.unwrap_or(f64::INFINITY)
}

fn show(x: f64) -> String {
    if x.is_infinite() {
        "inf".into()
    } else {
        format!("{x:.6}")
    }
}

#[test]
fn storm_explore_and_verify_agree_on_every_property() {
    let cases = cases();
    let total: usize = cases.iter().map(|c| c.cell.properties.len()).sum();
    assert!(
        total >= 30,
        "the corpus has {total} properties, at least 30 are needed"
    );
    let Some(py) = python() else { return };
    let dir = std::env::temp_dir().join(format!("cellc-props-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();

    // Every model of every case, written out, and its properties.
    let mut jobs: Vec<Job> = Vec::new();
    for (ci, case) in cases.iter().enumerate() {
        for (kind, model, cycles) in [
            ("mdp", ModelType::Mdp, Cycles::One),
            ("dtmc", ModelType::Dtmc, Cycles::One),
            ("mdp-repeat", ModelType::Mdp, Cycles::Repeat),
            ("dtmc-repeat", ModelType::Dtmc, Cycles::Repeat),
        ] {
            let out = emit(case, model, cycles);
            let mdp = model == ModelType::Mdp;
            // The reward-bounded forms: on the one-cycle mdp only (see the module doc).
            let lines = prop_lines(&out.props, mdp && cycles == Cycles::One);
            let mut props = Vec::new();
            for (name, f) in lines {
                if f.starts_with("P>") || f.starts_with("P<") {
                    if mdp {
                        props.push((format!("{name}#min"), value_query(&f, "min")));
                        props.push((format!("{name}#max"), value_query(&f, "max")));
                    } else {
                        props.push((format!("{name}#p"), value_query(&f, "")));
                    }
                }
                props.push((name, f));
            }
            let path = dir.join(format!("{}-{kind}.prism", case.name));
            std::fs::write(&path, &out.model).unwrap();
            jobs.push(Job {
                case: ci,
                kind,
                path,
                properties: props,
            });
            // Time bounds on the dtmc: the same model with a clock.
            let timed: Vec<(String, String)> = prop_lines(&out.props, true)
                .into_iter()
                .filter(|(_, f)| f.contains("{\"ticks\"}"))
                .collect();
            if !mdp && cycles == Cycles::One && !timed.is_empty() {
                let mut clock_props = Vec::new();
                let mut cap = 0;
                for (name, f) in &timed {
                    if f.starts_with("P>") || f.starts_with("P<") {
                        clock_props.push((format!("{name}#p"), clocked(&value_query(f, "")).0));
                    }
                    let (g, n) = clocked(f);
                    cap = cap.max(n + 1);
                    clock_props.push((name.clone(), g));
                }
                let model = format!(
                    "{}\n// Test only: the ticks elapsed, capped at {cap}.\nmodule clock\n  clk : [0..{cap}] init 0;\n  [advance] true -> (clk'=min({cap}, clk+dt));\nendmodule\n",
                    out.model
                );
                let path = dir.join(format!("{}-dtmc-clock.prism", case.name));
                std::fs::write(&path, model).unwrap();
                jobs.push(Job {
                    case: ci,
                    kind: "dtmc",
                    path,
                    properties: clock_props,
                });
            }
        }
    }
    let job = json!({
        "models": jobs.iter().map(|j| json!({
            "path": j.path.display().to_string(),
            "properties": j.properties.iter().map(|(n, f)| json!({"name": n, "formula": f})).collect::<Vec<_>>(),
        })).collect::<Vec<_>>()
    });
    let job_path = dir.join("job.json");
    std::fs::write(&job_path, job.to_string()).unwrap();
    let output = Command::new(&py)
        .arg(root().join("tests/storm/batch.py"))
        .arg(&job_path)
        .output()
        .expect("run python");
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        output.status.success(),
        "Storm failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let storm: Value = serde_json::from_slice(&output.stdout).expect("json from batch.py");
    // (case, kind) -> name -> answer
    let mut got: BTreeMap<(usize, &str), BTreeMap<String, Answer>> = BTreeMap::new();
    for (j, m) in jobs.iter().zip(storm["models"].as_array().unwrap()) {
        let results = m["results"].as_object().unwrap();
        assert_eq!(results.len(), j.properties.len(), "{}", j.path.display());
        let e = got.entry((j.case, j.kind)).or_default();
        for (k, v) in results {
            e.insert(k.clone(), answer(v));
        }
    }
    let storm_num = |ci: usize, kind: &str, key: &str| -> Option<f64> {
        match got.get(&(ci, kind)).and_then(|m| m.get(key)) {
            Some(Answer::Num(x)) => Some(*x),
            Some(Answer::Bool(b)) => panic!("{kind} {key}: a verdict ({b}), not a number"),
            None => None,
        }
    };

    let mut table = Vec::new();
    let mut failures = Vec::new();
    let mut repeat_checked = 0;
    for (ci, case) in cases.iter().enumerate() {
        let aut = Automaton::new(&case.spec).expect("valid spec");
        let space = explore(&aut, &ExploreOptions::default()).expect("explorable");
        let exact = exact_properties(&aut, &space, &case.cell, &case.spec);
        let verify_opts = VerifyOptions {
            seed: 20_261_216,
            ..VerifyOptions::default()
        };
        for (p, ex) in case.cell.properties.iter().zip(&exact) {
            let n = &p.name;
            assert!(ex.error.is_none(), "{}/{n}: {:?}", case.name, ex.error);
            let (emin, emax, ernd) = (num(ex.min), num(ex.max), num(ex.random));
            let (kmin, kmax, krnd) = match &p.query {
                Query::ProbBound(..) => (format!("{n}#min"), format!("{n}#max"), format!("{n}#p")),
                _ => (format!("{n}_min"), format!("{n}_max"), n.clone()),
            };
            let smin = storm_num(ci, "mdp", &kmin).unwrap_or_else(|| panic!("{n}: no Storm min"));
            let smax = storm_num(ci, "mdp", &kmax).unwrap_or_else(|| panic!("{n}: no Storm max"));
            let srnd = storm_num(ci, "dtmc", &krnd).unwrap_or_else(|| panic!("{n}: no Storm dtmc"));
            for (what, s, e) in [
                ("min", smin, emin),
                ("max", smax, emax),
                ("random", srnd, ernd),
            ] {
                if !close(s, e) {
                    failures.push(format!(
                        "{}/{n} {what}: Storm {s} vs explore {e}",
                        case.name
                    ));
                }
            }
            if let Query::ProbBound(..) = &p.query {
                let verdict = got[&(ci, "mdp")].get(n.as_str()).cloned();
                if verdict != Some(Answer::Bool(ex.holds.unwrap())) {
                    failures.push(format!(
                        "{}/{n}: Storm says {verdict:?} for every scheduler, explore {:?}",
                        case.name, ex.holds
                    ));
                }
            }
            // The cyclic model with its translated formulas (those it has).
            for (kind, key, e) in [
                ("mdp-repeat", &kmin, emin),
                ("mdp-repeat", &kmax, emax),
                ("dtmc-repeat", &krnd, ernd),
            ] {
                let Some(s) = storm_num(ci, kind, key) else {
                    continue;
                };
                repeat_checked += 1;
                if !close(s, e) {
                    failures.push(format!(
                        "{}/{n} {kind} {key}: Storm {s} vs explore {e}",
                        case.name
                    ));
                }
            }
            // Sampling under the random scheduler: the interval holds Storm's dtmc value.
            let (q, mq) = match (&p.query, query(&case.spec, &p.query)) {
                (Query::ProbBound(_, _, path), RtQuery::Bound(_, _, f)) => {
                    (RtQuery::Prob(f), Query::Prob(path.clone()))
                }
                (mq, q) => (q, mq.clone()),
            };
            let estimate = if srnd.is_finite() {
                let rep = verify_property(&aut, n, &p.text, &q, &mq, &verify_opts);
                assert!(rep.error.is_none(), "{}/{n}: {:?}", case.name, rep.error);
                assert_eq!(rep.cut_off, 0, "{}/{n}: paths cut off", case.name);
                let [lo, hi] = rep.interval.expect("an interval");
                if !(lo - 1e-9 <= srnd && srnd <= hi + 1e-9) {
                    failures.push(format!(
                        "{}/{n}: verify [{lo}, {hi}] misses Storm's dtmc value {srnd}",
                        case.name
                    ));
                }
                format!("{} [{lo:.4}, {hi:.4}]", rep.result)
            } else {
                "(infinite: not sampled)".into()
            };
            table.push(format!(
                "| {}/{n} | `{}` | {} / {} / {} | {} / {} / {} | {estimate} |",
                case.name,
                ex.query,
                show(smin),
                show(smax),
                show(srnd),
                show(emin),
                show(emax),
                show(ernd)
            ));
        }
    }
    eprintln!(
        "| property | query | Storm min / max / random | explore min / max / random | verify (random) |"
    );
    eprintln!("| --- | --- | --- | --- | --- |");
    for row in &table {
        eprintln!("{row}");
    }
    eprintln!("{repeat_checked} values also checked on the cyclic model (--cycles repeat)");
    // Every property without a time bound (W0702) or an expected time until a state
    // other than cycle_completed (W0703) is checked there too.
    assert!(
        repeat_checked >= 2 * total,
        "only {repeat_checked} values on the cyclic model"
    );
    assert!(
        failures.is_empty(),
        "{} disagreements:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// Verifying the scheduler that is deployed: under `--scheduler optimal` on a small
/// stochastic cell (the exact optimal policy of the explored MDP), the exact value of
/// each property under that fixed policy lies in the interval `verify` samples.
#[test]
fn verify_under_the_optimal_policy_matches_its_exact_values() {
    let case = cases()
        .into_iter()
        .find(|c| c.name == "small_glue")
        .unwrap();
    let aut = std::sync::Arc::new(Automaton::new(&case.spec).unwrap());
    let ev = std::sync::Arc::new(cell_runtime::sched::Evaluator::new(&aut));
    let built =
        cellc::api::schedulers::build("optimal", &aut, &ev, None, 0, &cellc::api::progress::Silent)
            .unwrap();
    assert_eq!(built.optimum.method, "exact-mdp");
    let sched = cellc::api::schedulers::Deployed(built.sched);
    // The same policy, evaluated exactly.
    let space = explore(&aut, &ExploreOptions::default()).unwrap();
    let policy = space.min_policy(&space.min_expected_time());
    let fixed = Exact::with_policy(&aut, &space, &policy);
    let all = Exact::new(&aut, &space);
    let opts = VerifyOptions {
        seed: 11,
        ..VerifyOptions::default()
    };
    let mut differs = 0;
    for name in [
        "int_g1",
        "g1_at_c",
        "b_before_d",
        "quick10",
        "never_both_busy",
        "t_seam_b",
        "cycle",
    ] {
        let p = case
            .cell
            .properties
            .iter()
            .find(|p| p.name == name)
            .unwrap();
        let q = query(&case.spec, &p.query);
        let (v, range): (Values, Values) = match &q {
            RtQuery::Prob(f) | RtQuery::Bound(_, _, f) => {
                (fixed.probability(f).unwrap(), all.probability(f).unwrap())
            }
            RtQuery::Reward(t) => (fixed.expected_time(t), all.expected_time(t)),
        };
        // One policy: one value, between the least and the greatest.
        assert!(
            close(v.min, v.max) && close(v.min, v.random),
            "{name}: {v:?}"
        );
        assert!(
            range.min - 1e-9 <= v.min && v.min <= range.max + 1e-9,
            "{name}"
        );
        if !close(v.min, range.random) {
            differs += 1;
        }
        let rep = verify_property_with(&aut, &sched, name, &p.text, &q, &p.query, &opts);
        let [lo, hi] = rep.interval.expect("an interval");
        eprintln!(
            "{name}: exact under the optimal policy {:.6}, verify --scheduler optimal {} [{lo:.6}, {hi:.6}]",
            v.min, rep.result
        );
        assert!(
            lo - 1e-9 <= v.min && v.min <= hi + 1e-9,
            "{name}: exact {} outside [{lo}, {hi}]",
            v.min
        );
    }
    // The check means something only if the policy is not the random scheduler.
    assert!(
        differs >= 3,
        "the optimal policy's values equal the random ones"
    );
}

/// A property on a cell without an exact form for `G F` (a robot interrupted on every
/// arrival) says so instead of giving a number.
#[test]
fn no_exact_value_is_an_error_not_a_number() {
    let mut case = cases()
        .into_iter()
        .find(|c| c.name == "properties")
        .unwrap();
    for r in &mut case.spec.robots {
        r.interrupt = 1.0;
    }
    // A cell whose cycle can never complete; exploration still ends (finite states).
    let aut = Automaton::new(&case.spec).unwrap();
    let space = explore(&aut, &ExploreOptions::default()).unwrap();
    let ex = Exact::new(&aut, &space);
    let gf = cell_runtime::sim::props::PathFormula::GloballyEventually(
        cell_runtime::sim::props::StateExpr::CycleCompleted,
    );
    assert!(ex.probability(&gf).is_err());
}
