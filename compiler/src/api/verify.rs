//! Statistical model checking of a cell's properties on the runtime automaton, under
//! any scheduler of the registry: what `cellc verify` reports, and the one sampler that
//! both its answers and the shards of `super::shard` come from.
//!
//! - `P ⋈ p [φ]`: Wald's SPRT by default (`alpha`, `beta`, `delta`); with
//!   [`Method::Ci`] (Student-t) or [`Method::Apmc`] (Chernoff-Hoeffding) an estimate
//!   from the APMC sample count for `width` and `confidence`, compared to the bound;
//! - `P =? [φ]`: that estimate (APMC by default, `ci` for Student-t);
//! - `R =? [F ψ]`: the mean time in seconds with a Student-t interval, from the same
//!   number of paths.
//!
//! Path `i` of every property is drawn from stream `i` of the seed, in parallel, in
//! fixed chunks of path numbers, each with its own copy of the scheduler (a trained
//! Q-table is shared), so the answers do not depend on the number of threads. The path
//! lengths of the report come from a second, identical pass over the same paths (each
//! path stops exactly where the checker stopped it), which also runs the invariant
//! monitor with `check`; the reported time is that of the checking pass alone. Paths
//! cut off at `max_path` before the property was decided make the property undecided:
//! they are reported, never counted as successes or failures.

use std::ops::Range;
use std::time::Instant;

use cell_runtime::model::automaton::Automaton;
use cell_runtime::sim::monitor::Monitor;
use cell_runtime::sim::props::{PathChecker, PathFormula, RewardChecker, StateExpr};
use cell_runtime::sim::smc::{self, Estimate, SmcError, SmcOptions, SprtParams};
use cell_runtime::sim::{PathEnd, Random, Scheduler, Simulator, path_rng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::lower::props::{RtQuery, query};
use crate::model::{Cell, Query};

/// How a property is decided or estimated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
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

/// The options of a verification. A shard keeps them (as JSON) and every shard of one
/// merge must have the same.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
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
    /// The scheduler whose paths are sampled (`random`, `greedy`, `mcts`, `ql-paper`,
    /// `ql`, `optimal`).
    #[serde(default = "random_name")]
    pub scheduler: String,
    /// Training episodes of a learned scheduler (`None`: as `cellc run`).
    #[serde(default)]
    pub episodes: Option<u64>,
}

fn random_name() -> String {
    "random".into()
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
            scheduler: "random".into(),
            episodes: None,
        }
    }
}

/// An option out of its range: which (its field name) and what is wrong with it.
#[derive(Clone, Debug, PartialEq)]
pub struct BadOption {
    pub option: &'static str,
    pub problem: String,
}

impl VerifyOptions {
    /// Refuse options out of range: the SPRT's and the estimates' parameters are
    /// probabilities in (0, 1), and a path needs at least one action.
    pub fn validate(&self) -> Result<(), BadOption> {
        for (option, x) in [
            ("alpha", self.alpha),
            ("beta", self.beta),
            ("delta", self.delta),
            ("confidence", self.confidence),
            ("width", self.width),
        ] {
            if !(x > 0.0 && x < 1.0) {
                return Err(BadOption {
                    option,
                    problem: format!("must be in (0, 1), not {x}"),
                });
            }
        }
        if self.max_path == 0 {
            return Err(BadOption {
                option: "max_path",
                problem: "must be at least 1".into(),
            });
        }
        Ok(())
    }

    pub(crate) fn sprt_params(&self) -> SprtParams {
        SprtParams {
            delta: self.delta,
            alpha: self.alpha,
            beta: self.beta,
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

impl PropertyReport {
    /// The report of property `name` (its query `text`) before any answer.
    pub(crate) fn new(name: &str, text: &str, method: &'static str) -> PropertyReport {
        PropertyReport {
            name: name.to_string(),
            query: text.to_string(),
            method,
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
        }
    }

    /// The paths' count, lengths and cut-offs, and with `check` the monitor's
    /// violations.
    pub(crate) fn set_paths(&mut self, st: Stats, check: bool) {
        self.iterations = st.paths;
        self.path_length = st.length();
        self.cut_off = st.cut_off;
        if check {
            self.violations = Some(st.violations);
            self.first_violation = st.first_violation;
        }
    }
}

/// What a path is checked for.
pub(crate) enum Check<'a> {
    Path(&'a PathFormula),
    Reward(&'a StateExpr),
}

impl<'a> Check<'a> {
    pub(crate) fn of(q: &'a RtQuery) -> Check<'a> {
        match q {
            RtQuery::Bound(_, _, f) | RtQuery::Prob(f) => Check::Path(f),
            RtQuery::Reward(t) => Check::Reward(t),
        }
    }
}

/// One simulated path: its value (1/0, or ticks for a reward; `None`: undecided).
pub(crate) struct PathRec {
    pub(crate) value: Option<u64>,
    pub(crate) steps: u64,
    pub(crate) cut_off: bool,
    pub(crate) violations: u64,
    pub(crate) first_violation: Option<String>,
}

/// Length, cut-off and monitor statistics of a range of paths (also what `cellc verify`
/// collects in its second pass).
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct Stats {
    pub paths: u64,
    pub steps: u64,
    pub min: u64,
    pub max: u64,
    pub cut_off: u64,
    pub violations: u64,
    pub first_violation: Option<String>,
}

impl Stats {
    pub(crate) fn push(&mut self, r: &PathRec) {
        self.min = if self.paths == 0 {
            r.steps
        } else {
            self.min.min(r.steps)
        };
        self.max = self.max.max(r.steps);
        self.paths += 1;
        self.steps += r.steps;
        self.cut_off += u64::from(r.cut_off);
        self.violations += r.violations;
        if self.first_violation.is_none() {
            self.first_violation.clone_from(&r.first_violation);
        }
    }

    /// `self` followed by `o` (in path order).
    pub(crate) fn merge(&mut self, o: &Stats) {
        if o.paths > 0 {
            self.min = if self.paths == 0 {
                o.min
            } else {
                self.min.min(o.min)
            };
            self.max = self.max.max(o.max);
        }
        self.paths += o.paths;
        self.steps += o.steps;
        self.cut_off += o.cut_off;
        self.violations += o.violations;
        if self.first_violation.is_none() {
            self.first_violation.clone_from(&o.first_violation);
        }
    }

    pub(crate) fn length(&self) -> PathLength {
        PathLength {
            avg: if self.paths == 0 {
                0.0
            } else {
                self.steps as f64 / self.paths as f64
            },
            min: self.min,
            max: self.max,
        }
    }
}

/// Simulate paths `range` as `cellc verify` does (the checker alone decides where a
/// path stops; the monitor only watches), folding each chunk's paths with `push`, and
/// return the chunks' accumulators in path order.
pub(crate) fn simulate<S, A>(
    aut: &Automaton,
    sched: &S,
    check: &Check,
    range: Range<u64>,
    o: &VerifyOptions,
    push: impl Fn(&mut A, u64, PathRec) + Sync,
) -> Vec<A>
where
    S: Scheduler + Clone + Send + Sync,
    A: Default + Send,
{
    const CHUNK: u64 = 256;
    let (a, b) = (range.start, range.end.max(range.start));
    (0..(b - a).div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            let mut sim = Simulator::new(aut).with_max_steps(o.max_path);
            let mut mon = o.check.then(|| Monitor::new(aut.spec(), o.max_path));
            let mut s = sched.clone();
            let mut acc = A::default();
            let lo = a + c * CHUNK;
            for i in lo..(lo + CHUNK).min(b) {
                let mut rng = path_rng(o.seed, i);
                let (r, value) = match check {
                    Check::Path(f) => {
                        let mut pc = PathChecker::new(aut, f);
                        let r = match mon.as_mut() {
                            Some(m) => sim.run(&mut s, &mut rng, &mut (&mut pc, m)),
                            None => sim.run(&mut s, &mut rng, &mut pc),
                        };
                        (r, pc.finish(&r).map(u64::from))
                    }
                    Check::Reward(t) => {
                        let mut rc = RewardChecker::new(aut, t);
                        let r = match mon.as_mut() {
                            Some(m) => sim.run(&mut s, &mut rng, &mut (&mut rc, m)),
                            None => sim.run(&mut s, &mut rng, &mut rc),
                        };
                        (r, rc.finish(&r))
                    }
                };
                let (violations, first_violation) = match mon.as_mut() {
                    Some(m) => {
                        let v = (m.count(), m.violations().first().map(|v| v.to_string()));
                        m.clear();
                        v
                    }
                    None => (0, None),
                };
                let rec = PathRec {
                    value,
                    steps: r.steps,
                    cut_off: value.is_none() && r.end == PathEnd::CutOff,
                    violations,
                    first_violation,
                };
                push(&mut acc, i, rec);
            }
            acc
        })
        .collect()
}

pub(crate) fn number(x: f64) -> serde_json::Value {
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
    let mut rep = PropertyReport::new(name, text, "sprt");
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
                smc::sprt(aut, sched, f, *cmp, *p, &o.sprt_params(), &smc_opts).map(|r| {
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
    let chunks = simulate(
        aut,
        sched,
        &Check::of(q),
        0..n,
        o,
        |st: &mut Stats, _, r| st.push(&r),
    );
    let st = chunks.into_iter().fold(Stats::default(), |mut a, b| {
        a.merge(&b);
        a
    });
    rep.set_paths(st, o.check);
    rep
}

/// Every property of `cell` (whose runtime spec is `aut`'s) on paths sampled under
/// `sched`, in the order of the file.
pub fn verify_cell<S: Scheduler + Clone + Send + Sync>(
    aut: &Automaton,
    sched: &S,
    cell: &Cell,
    o: &VerifyOptions,
) -> Vec<PropertyReport> {
    cell.properties
        .iter()
        .map(|p| {
            let q = query(aut.spec(), &p.query);
            verify_property_with(aut, sched, &p.name, &p.text, &q, &p.query, o)
        })
        .collect()
}
