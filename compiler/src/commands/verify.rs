//! `cellc verify`: every property of a cell by statistical model checking on the
//! runtime automaton.
//!
//! - `P ⋈ p [φ]`: Wald's SPRT by default (`--alpha`, `--beta`, `--delta`); with
//!   `--method ci` (Student-t) or `--method apmc` (Chernoff-Hoeffding) an estimate from
//!   the APMC sample count for `--width` and `--confidence`, compared to the bound;
//! - `P =? [φ]`: that estimate (APMC by default, `--method ci` for Student-t);
//! - `R =? [F ψ]`: the mean time in seconds with a Student-t interval, from the same
//!   number of paths.
//!
//! Paths are sampled under `--scheduler` (random by default, so that the estimates agree
//! with the PRISM dtmc); `greedy`, `mcts`, `ql-paper`, `ql` and `optimal` are built
//! (and the learned ones trained, with `--episodes` and `--seed`) exactly as `cellc
//! run` builds them, so that the answer is about the schedule that is deployed. Each
//! batch of paths gets its own copy of the scheduler (a trained Q-table is shared), and
//! batches are fixed ranges of path numbers, so the answers stay independent of the
//! number of threads.
//!
//! Path `i` of every property is drawn from stream `i` of `--seed`, in parallel, so the
//! answers do not depend on the number of threads. The path lengths of the report come
//! from a second, identical pass over the same paths (each path stops exactly where the
//! checker stopped it), which also runs the invariant monitor with `--check`; the
//! reported time is that of the checking pass alone. Paths cut off at `--max-path`
//! before the property was decided make the property undecided: they are reported,
//! never counted as successes or failures.

use std::io::Write;
use std::path::Path;
use std::time::Instant;

use cell_runtime::model::automaton::Automaton;
use cell_runtime::sim::monitor::Monitor;
use cell_runtime::sim::props::{PathChecker, PathFormula, RewardChecker, StateExpr};
use cell_runtime::sim::smc::{self, Estimate, SmcError, SmcOptions, SprtParams};
use cell_runtime::sim::{PathEnd, Random, Scheduler, Simulator, path_rng};
use codespan_reporting::term::termcolor::WriteColor;
use rayon::prelude::*;
use serde::Serialize;

use super::merge::Stats;
use crate::lower::props::{RtQuery, query};
use crate::model::Query;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    Sprt,
    Ci,
    Apmc,
}

impl Method {
    pub fn from_name(s: &str) -> Option<Method> {
        [Method::Sprt, Method::Ci, Method::Apmc]
            .into_iter()
            .find(|m| m.name() == s)
    }

    pub fn name(self) -> &'static str {
        match self {
            Method::Sprt => "sprt",
            Method::Ci => "ci",
            Method::Apmc => "apmc",
        }
    }
}

#[derive(Clone, Debug)]
pub struct VerifyOptions {
    /// `None`: SPRT for bounds, APMC for `P=?`.
    pub method: Option<Method>,
    pub alpha: f64,
    pub beta: f64,
    pub delta: f64,
    pub confidence: f64,
    pub width: f64,
    pub max_path: u64,
    pub seed: u64,
    pub interrupt: Option<f64>,
    pub check: bool,
    pub json: bool,
    /// `--paths A..B`: only these paths, written as a part for `cellc merge`.
    pub paths: Option<(u64, u64)>,
    /// The scheduler whose paths are sampled (`random`, `greedy`, `mcts`, `ql-paper`,
    /// `ql`, `optimal`).
    pub scheduler: String,
    /// Training episodes of a learned scheduler (`None`: as `cellc run`).
    pub episodes: Option<u64>,
}

impl Default for VerifyOptions {
    fn default() -> Self {
        VerifyOptions {
            method: None,
            alpha: 0.01,
            beta: 0.01,
            delta: 0.01,
            confidence: 0.99,
            width: 0.01,
            max_path: cell_runtime::sim::DEFAULT_MAX_STEPS,
            seed: 0,
            interrupt: None,
            check: false,
            json: false,
            paths: None,
            scheduler: "random".into(),
            episodes: None,
        }
    }
}

#[derive(Serialize, Clone, Copy, Debug, Default)]
pub struct PathLength {
    pub avg: f64,
    pub min: u64,
    pub max: u64,
}

/// The answer to one property.
#[derive(Serialize, Clone, Debug)]
pub struct PropertyReport {
    pub name: String,
    pub query: String,
    pub method: &'static str,
    /// `true`/`false` for a bound, the estimate for `P=?` and `R=?` (`null`: undecided
    /// or infinite).
    pub result: serde_json::Value,
    pub confidence: f64,
    pub iterations: u64,
    pub path_length: PathLength,
    pub seconds: f64,
    /// The confidence interval of an estimate.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub interval: Option<[f64; 2]>,
    /// Paths cut off at `--max-path` before the property was decided.
    pub cut_off: u64,
    /// Why there is no answer, if there is none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Invariant violations seen by the monitor (`--check`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub violations: Option<u64>,
    #[serde(skip)]
    pub first_violation: Option<String>,
    /// A bound that was answered `false` (for the exit code).
    #[serde(skip)]
    pub failed: bool,
}

#[derive(Serialize)]
struct VerifyJson<'a> {
    cell: &'a str,
    scheduler: &'a str,
    /// Seconds spent building (training) the scheduler before sampling.
    train_s: f64,
    seed: u64,
    properties: &'a [PropertyReport],
}

/// What a path is checked for.
enum Check<'a> {
    Path(&'a PathFormula),
    Reward(&'a StateExpr),
}

/// Simulate paths `0..n` again exactly as the checking pass did, collecting their
/// lengths, the undecided cut-offs and (with `monitor`) the invariant violations.
#[allow(clippy::too_many_arguments)]
fn path_stats<S: Scheduler + Clone + Send + Sync>(
    aut: &Automaton,
    sched: &S,
    check: &Check,
    n: u64,
    seed: u64,
    max_steps: u64,
    monitor: bool,
) -> Stats {
    const CHUNK: u64 = 256;
    (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            let mut sim = Simulator::new(aut).with_max_steps(max_steps);
            let mut sched = sched.clone();
            let mut mon = monitor.then(|| Monitor::new(aut.spec(), max_steps));
            let mut st = Stats::default();
            for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                let mut rng = path_rng(seed, i);
                let (r, decided) = match check {
                    Check::Path(f) => {
                        let mut pc = PathChecker::new(aut, f);
                        let r = match mon.as_mut() {
                            Some(m) => sim.run(&mut sched, &mut rng, &mut (&mut pc, m)),
                            None => sim.run(&mut sched, &mut rng, &mut pc),
                        };
                        (r, pc.finish(&r).is_some())
                    }
                    Check::Reward(t) => {
                        let mut rc = RewardChecker::new(aut, t);
                        let r = match mon.as_mut() {
                            Some(m) => sim.run(&mut sched, &mut rng, &mut (&mut rc, m)),
                            None => sim.run(&mut sched, &mut rng, &mut rc),
                        };
                        (r, rc.finish(&r).is_some())
                    }
                };
                st.merge(&Stats {
                    paths: 1,
                    steps: r.steps,
                    min: r.steps,
                    max: r.steps,
                    cut_off: u64::from(!decided && r.end == PathEnd::CutOff),
                    ..Stats::default()
                });
            }
            if let Some(m) = mon {
                st.violations = m.count();
                st.first_violation = m.violations().first().map(|v| v.to_string());
            }
            st
        })
        .reduce(Stats::default, |mut a, b| {
            a.merge(&b);
            a
        })
}

fn number(x: f64) -> serde_json::Value {
    serde_json::Number::from_f64(x).map_or(serde_json::Value::Null, serde_json::Value::Number)
}

/// Check one property of `aut` under the random scheduler (the whole of `cellc verify`
/// for one line of its table).
pub fn verify_property(
    aut: &Automaton,
    name: &str,
    text: &str,
    q: &RtQuery,
    model_query: &Query,
    o: &VerifyOptions,
) -> PropertyReport {
    verify_property_with(aut, &Random, name, text, q, model_query, o)
}

/// Check one property of `aut` on paths sampled under `sched` (each batch of paths
/// starts from its own copy of it).
pub fn verify_property_with<S: Scheduler + Clone + Send + Sync>(
    aut: &Automaton,
    sched: &S,
    name: &str,
    text: &str,
    q: &RtQuery,
    model_query: &Query,
    o: &VerifyOptions,
) -> PropertyReport {
    let smc_opts = SmcOptions {
        seed: o.seed,
        max_steps: o.max_path,
        ..SmcOptions::default()
    };
    let mut rep = PropertyReport {
        name: name.to_string(),
        query: text.to_string(),
        method: "sprt",
        result: serde_json::Value::Null,
        confidence: 0.0,
        iterations: 0,
        path_length: PathLength::default(),
        seconds: 0.0,
        interval: None,
        cut_off: 0,
        error: None,
        violations: None,
        first_violation: None,
        failed: false,
    };
    let estimate = |f: &PathFormula, m: Method| -> Result<Estimate, SmcError> {
        let n = smc::apmc_samples(o.width, o.confidence)?;
        match m {
            Method::Ci => smc::estimate_probability(aut, sched, f, n, o.confidence, &smc_opts),
            _ => smc::estimate_probability_apmc(aut, sched, f, o.width, o.confidence, &smc_opts),
        }
    };
    let t0 = Instant::now();
    // The number of paths the checking pass used (also when it failed).
    let outcome: Result<u64, SmcError> = match q {
        RtQuery::Bound(cmp, p, f) => match o.method.unwrap_or(Method::Sprt) {
            Method::Sprt => {
                let params = SprtParams {
                    delta: o.delta,
                    alpha: o.alpha,
                    beta: o.beta,
                };
                smc::sprt(aut, sched, f, *cmp, *p, &params, &smc_opts).map(|r| {
                    rep.result = serde_json::Value::Bool(r.holds);
                    rep.failed = !r.holds;
                    // A wrong "false" has probability at most alpha, a wrong "true"
                    // at most beta.
                    rep.confidence = if r.holds { 1.0 - o.beta } else { 1.0 - o.alpha };
                    r.samples
                })
            }
            m => {
                rep.method = m.name();
                estimate(f, m).map(|e| {
                    let holds = match model_query {
                        Query::ProbBound(c, _, _) => c.holds(e.mean, *p),
                        _ => false,
                    };
                    rep.result = serde_json::Value::Bool(holds);
                    rep.failed = !holds;
                    rep.confidence = e.confidence;
                    rep.interval = Some([e.lo, e.hi]);
                    e.samples
                })
            }
        },
        RtQuery::Prob(f) => {
            let m = match o.method {
                Some(Method::Ci) => Method::Ci,
                _ => Method::Apmc,
            };
            rep.method = m.name();
            estimate(f, m).map(|e| {
                rep.result = number(e.mean);
                rep.confidence = e.confidence;
                rep.interval = Some([e.lo, e.hi]);
                e.samples
            })
        }
        RtQuery::Reward(t) => {
            rep.method = "ci";
            smc::apmc_samples(o.width, o.confidence)
                .and_then(|n| smc::estimate_reward(aut, sched, t, n, o.confidence, &smc_opts))
                .map(|e| {
                    rep.result = number(e.mean);
                    rep.confidence = e.confidence;
                    rep.interval = e.mean.is_finite().then_some([e.lo, e.hi]);
                    e.samples
                })
        }
    };
    rep.seconds = t0.elapsed().as_secs_f64();
    let n = match outcome {
        Ok(n) => n,
        Err(e) => {
            rep.error = Some(e.to_string());
            rep.failed = true;
            match e {
                SmcError::Undecided { of, .. } => of,
                SmcError::NoDecision { samples } => samples,
                SmcError::BadParameter(_) => 0,
            }
        }
    };
    let check = match q {
        RtQuery::Bound(_, _, f) | RtQuery::Prob(f) => Check::Path(f),
        RtQuery::Reward(t) => Check::Reward(t),
    };
    let st = path_stats(aut, sched, &check, n, o.seed, o.max_path, o.check);
    rep.iterations = st.paths;
    rep.path_length = st.length();
    rep.cut_off = st.cut_off;
    if o.check {
        rep.violations = Some(st.violations);
        rep.first_violation = st.first_violation;
    }
    rep
}

fn result_text(r: &PropertyReport) -> String {
    match (&r.result, &r.error) {
        (_, Some(_)) => "undecided".into(),
        (serde_json::Value::Bool(b), _) => b.to_string(),
        (serde_json::Value::Number(x), _) => {
            let x = x.as_f64().unwrap_or(f64::NAN);
            match r.interval {
                Some([lo, hi]) => format!("{x:.6} [{lo:.6}, {hi:.6}]"),
                None => format!("{x:.6}"),
            }
        }
        _ => "infinite".into(),
    }
}

fn bad_probability(name: &str, x: f64, open: bool) -> Option<String> {
    let ok = if open {
        x > 0.0 && x < 1.0
    } else {
        (0.0..=1.0).contains(&x)
    };
    (!ok).then(|| {
        format!(
            "--{name} must be in {}, not {x}",
            if open { "(0, 1)" } else { "[0, 1]" }
        )
    })
}

/// `cellc verify FILE`.
pub fn run(
    path: &Path,
    o: &VerifyOptions,
    stdout: &mut dyn Write,
    stderr: &mut dyn WriteColor,
) -> i32 {
    for (name, x) in [
        ("alpha", o.alpha),
        ("beta", o.beta),
        ("delta", o.delta),
        ("confidence", o.confidence),
        ("width", o.width),
    ] {
        if let Some(msg) = bad_probability(name, x, true) {
            let _ = writeln!(stderr, "error: {msg}");
            return 2;
        }
    }
    if o.max_path == 0 {
        let _ = writeln!(stderr, "error: --max-path must be at least 1");
        return 2;
    }
    let (_sources, cell, spec) = match crate::pipeline::compile_spec(path, o.interrupt, stderr) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let aut = match crate::pipeline::runnable_automaton(&spec, o.interrupt, stderr) {
        Ok(a) => std::sync::Arc::new(a),
        Err(code) => return code,
    };
    // The scheduler is built (trained) once, as `cellc run` builds it.
    let ev = std::sync::Arc::new(cell_runtime::sched::Evaluator::new(&aut));
    let built = match super::run::build(&o.scheduler, &aut, &ev, o.episodes, o.seed) {
        Ok(b) => b,
        Err(e) => {
            let _ = writeln!(stderr, "error: {e}");
            return 2;
        }
    };
    let sched = super::run::Deployed(built.sched);
    if let Some((a, b)) = o.paths {
        let part = super::merge::part(&aut, &sched, &cell, o, a..b, None);
        return super::merge::write_part(&part, stdout);
    }
    let reports: Vec<PropertyReport> = cell
        .properties
        .iter()
        .map(|p| {
            let q = query(&spec, &p.query);
            verify_property_with(&aut, &sched, &p.name, &p.text, &q, &p.query, o)
        })
        .collect();
    let code = report(&cell.name, &reports, o, built.train_s, stdout, stderr);
    if cell.properties.is_empty() {
        let _ = writeln!(stderr, "warning: cell `{}` has no properties", cell.name);
    }
    code
}

/// Print the reports (a table, or JSON, as `o.json` says) and the errors and warnings;
/// the exit code. `train_s`: the seconds spent building the scheduler.
pub fn report(
    cell: &str,
    reports: &[PropertyReport],
    o: &VerifyOptions,
    train_s: f64,
    stdout: &mut dyn Write,
    stderr: &mut dyn WriteColor,
) -> i32 {
    if o.json {
        let out = VerifyJson {
            cell,
            scheduler: &o.scheduler,
            train_s,
            seed: o.seed,
            properties: reports,
        };
        let _ = serde_json::to_writer_pretty(&mut *stdout, &out);
        let _ = writeln!(stdout);
    } else {
        print_table(cell, reports, o, train_s, stdout);
    }
    let mut code = 0;
    for r in reports {
        if let Some(e) = &r.error {
            let _ = writeln!(stderr, "error: property `{}`: {e}", r.name);
            code = 1;
        }
        if r.cut_off > 0 && r.error.is_none() {
            let _ = writeln!(
                stderr,
                "warning: property `{}`: {} paths were cut off at {} actions",
                r.name, r.cut_off, o.max_path
            );
        }
        if r.failed {
            code = 1;
        }
        if let Some(v) = r.violations.filter(|&v| v > 0) {
            let _ = writeln!(
                stderr,
                "error: property `{}`: the invariant monitor saw {v} violation{} on the sampled paths; first: {}",
                r.name,
                if v == 1 { "" } else { "s" },
                r.first_violation.as_deref().unwrap_or("?")
            );
            code = 1;
        }
    }
    code
}

fn print_table(
    cell: &str,
    reports: &[PropertyReport],
    o: &VerifyOptions,
    train_s: f64,
    out: &mut dyn Write,
) {
    let trained = if train_s >= 0.0005 {
        format!(" (built in {train_s:.2} s)")
    } else {
        String::new()
    };
    let _ = writeln!(
        out,
        "cell `{cell}`: statistical model checking, {} scheduler{trained}, seed {}{}",
        o.scheduler,
        o.seed,
        if o.check {
            ", invariant monitor on"
        } else {
            ""
        }
    );
    let rows: Vec<[String; 9]> = reports
        .iter()
        .map(|r| {
            [
                format!("{} = {}", r.name, r.query),
                r.method.to_string(),
                result_text(r),
                format!("{}", r.confidence),
                r.iterations.to_string(),
                format!("{:.1}", r.path_length.avg),
                r.path_length.min.to_string(),
                r.path_length.max.to_string(),
                format!("{:.2} ms", r.seconds * 1e3),
            ]
        })
        .collect();
    let head = [
        "property",
        "method",
        "result",
        "confidence",
        "paths",
        "avg len",
        "min",
        "max",
        "time",
    ];
    let mut w: Vec<usize> = head.iter().map(|h| h.chars().count()).collect();
    for row in &rows {
        for (i, c) in row.iter().enumerate() {
            w[i] = w[i].max(c.chars().count());
        }
    }
    let line = |cells: Vec<&str>, out: &mut dyn Write| {
        let mut s = String::new();
        for (i, c) in cells.iter().enumerate() {
            let pad = w[i] - c.chars().count();
            if i == 0 || i == 2 || i == 1 {
                s.push_str(c);
                s.push_str(&" ".repeat(pad));
            } else {
                s.push_str(&" ".repeat(pad));
                s.push_str(c);
            }
            s.push_str("  ");
        }
        let _ = writeln!(out, "{}", s.trim_end());
    };
    line(head.to_vec(), out);
    for row in &rows {
        line(row.iter().map(String::as_str).collect(), out);
    }
}
