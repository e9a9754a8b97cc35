//! Statistical model checking, as PRISM's simulator offers it.
//!
//! - [`sprt`]: Wald's sequential probability ratio test for `P>=p`, `P>p`, `P<=p`,
//!   `P<p` with an indifference half-width `delta` and error bounds `alpha`, `beta`;
//! - [`apmc_samples`] and [`estimate_probability_apmc`]: the Chernoff-Hoeffding sample
//!   size for a given half-width and confidence, and the estimate it gives;
//! - [`estimate_probability`] and [`estimate_reward`]: `P=?` and `R=? [F target]` with
//!   a Student-t confidence interval around the sample mean.
//!
//! Path `i` always uses the generator stream `i` of the seed ([`crate::sim::path_rng`]).
//! Paths are simulated in parallel (rayon) in fixed batches and their results consumed
//! in index order, so every result, including the sample count at which the SPRT stops,
//! is the same for any number of threads.

use crate::model::automaton::Automaton;
use crate::sim::props::{PathChecker, PathFormula, RewardChecker, StateExpr};
use crate::sim::{DEFAULT_MAX_STEPS, PathRng, Scheduler, Simulator, path_rng};
use rayon::prelude::*;
use std::fmt;

#[derive(Clone, Copy, Debug)]
pub struct SmcOptions {
    pub seed: u64,
    /// Cut-off of a path, in actions.
    pub max_steps: u64,
    /// The SPRT gives up (with [`SmcError::NoDecision`]) after this many samples.
    pub max_samples: u64,
}

impl Default for SmcOptions {
    fn default() -> Self {
        SmcOptions { seed: 0, max_steps: DEFAULT_MAX_STEPS, max_samples: 10_000_000 }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum SmcError {
    /// Some paths were cut off before the property was decided on them.
    Undecided {
        paths: u64,
        of: u64,
    },
    /// The SPRT reached `max_samples` without a decision.
    NoDecision {
        samples: u64,
    },
    BadParameter(String),
}

impl fmt::Display for SmcError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SmcError::Undecided { paths, of } => write!(
                f,
                "{paths} of {of} paths were cut off before the property was decided (raise the maximal path length)"
            ),
            SmcError::NoDecision { samples } => write!(f, "no decision after {samples} samples"),
            SmcError::BadParameter(m) => write!(f, "{m}"),
        }
    }
}

impl std::error::Error for SmcError {}

/// The bound of a `P ⋈ p` query.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Comparison {
    Ge,
    Gt,
    Le,
    Lt,
}

/// Parameters of the SPRT.
#[derive(Clone, Copy, Debug)]
pub struct SprtParams {
    /// Half-width of the indifference region around the bound.
    pub delta: f64,
    /// Probability of rejecting the bound when it holds (type I error).
    pub alpha: f64,
    /// Probability of accepting the bound when it does not hold (type II error).
    pub beta: f64,
}

impl Default for SprtParams {
    fn default() -> Self {
        SprtParams { delta: 0.01, alpha: 0.01, beta: 0.01 }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SprtResult {
    /// Whether the bound `P ⋈ p` is accepted.
    pub holds: bool,
    pub samples: u64,
    pub successes: u64,
}

/// A point estimate with a confidence interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    pub mean: f64,
    pub lo: f64,
    pub hi: f64,
    pub half_width: f64,
    /// Sample standard deviation.
    pub std_dev: f64,
    pub samples: u64,
    /// Confidence level of `[lo, hi]` (e.g. 0.99).
    pub confidence: f64,
}

/// Simulate paths `range` in parallel and return `f` of each, in path order.
fn sample<S, T, F>(
    aut: &Automaton,
    sched: &S,
    opts: &SmcOptions,
    range: std::ops::Range<u64>,
    f: &F,
) -> Vec<T>
where
    S: Scheduler + Clone + Send + Sync,
    T: Send,
    F: Fn(&mut Simulator, &mut S, &mut PathRng) -> T + Sync,
{
    const CHUNK: u64 = 32;
    let (a, b) = (range.start, range.end);
    let chunks: Vec<Vec<T>> = (0..(b - a).div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            let mut sim = Simulator::new(aut).with_max_steps(opts.max_steps);
            let mut s = sched.clone();
            let lo = a + c * CHUNK;
            (lo..(lo + CHUNK).min(b))
                .map(|i| f(&mut sim, &mut s, &mut path_rng(opts.seed, i)))
                .collect()
        })
        .collect();
    chunks.into_iter().flatten().collect()
}

fn check_path<S: Scheduler>(
    aut: &Automaton,
    formula: &PathFormula,
) -> impl Fn(&mut Simulator, &mut S, &mut PathRng) -> Option<bool> + Sync {
    move |sim, s, rng| {
        let mut c = PathChecker::new(aut, formula);
        let r = sim.run(s, rng, &mut c);
        c.finish(&r)
    }
}

fn prob_param(name: &str, x: f64, open: bool) -> Result<(), SmcError> {
    let ok = if open { x > 0.0 && x < 1.0 } else { (0.0..=1.0).contains(&x) };
    if ok {
        Ok(())
    } else {
        Err(SmcError::BadParameter(format!("{name} = {x} is outside its range")))
    }
}

/// The parameters of a Student-t estimate: a confidence in (0, 1), two samples at least.
fn estimate_params(samples: u64, confidence: f64) -> Result<(), SmcError> {
    prob_param("confidence", confidence, true)?;
    if samples < 2 {
        return Err(SmcError::BadParameter("at least 2 samples are needed".into()));
    }
    Ok(())
}

/// Wald's SPRT for `P ⋈ p [formula]`.
///
/// With the indifference region `[p - delta, p + delta]` (clamped to `[0, 1]`), it
/// tests `H0: P >= p + delta` against `H1: P <= p - delta`, adding
/// `ln(p1/p0)` per success and `ln((1-p1)/(1-p0))` per failure to the log-likelihood
/// ratio, accepting H0 when the ratio falls to `ln(beta/(1-alpha))` and H1 when it
/// reaches `ln((1-beta)/alpha)`. `P>=p` and `P>p` hold when H0 is accepted, `P<=p` and
/// `P<p` when H1 is.
pub fn sprt<S: Scheduler + Clone + Send + Sync>(
    aut: &Automaton,
    sched: &S,
    formula: &PathFormula,
    cmp: Comparison,
    p: f64,
    params: &SprtParams,
    opts: &SmcOptions,
) -> Result<SprtResult, SmcError> {
    let mut test = Sprt::new(cmp, p, params)?;
    let f = check_path::<S>(aut, formula);
    let mut batch = 64u64;
    while test.samples() < opts.max_samples {
        let n = test.samples();
        let end = (n + batch).min(opts.max_samples);
        let results = sample(aut, sched, opts, n..end, &f);
        for v in results {
            let Some(v) = v else {
                return Err(SmcError::Undecided { paths: 1, of: test.samples() + 1 });
            };
            if let Some(r) = test.feed(v) {
                return Ok(r);
            }
        }
        batch = test.next_batch();
    }
    Err(SmcError::NoDecision { samples: test.samples() })
}

/// The state of Wald's test (see [`sprt`]) as path outcomes are fed to it in path
/// order: whoever simulated the paths (this process, other threads, other machines),
/// the same outcomes in the same order give the same decision at the same sample.
#[derive(Clone, Debug)]
pub struct Sprt {
    cmp: Comparison,
    on_success: f64,
    on_failure: f64,
    accept_h0: f64,
    accept_h1: f64,
    llr: f64,
    n: u64,
    k: u64,
}

impl Sprt {
    pub fn new(cmp: Comparison, p: f64, params: &SprtParams) -> Result<Sprt, SmcError> {
        prob_param("p", p, false)?;
        prob_param("alpha", params.alpha, true)?;
        prob_param("beta", params.beta, true)?;
        if !(params.delta > 0.0 && params.delta < 1.0) {
            return Err(SmcError::BadParameter(format!(
                "delta = {} is outside (0, 1)",
                params.delta
            )));
        }
        let p0 = (p + params.delta).min(1.0);
        let p1 = (p - params.delta).max(0.0);
        Ok(Sprt {
            cmp,
            on_success: (p1 / p0).ln(),
            on_failure: ((1.0 - p1) / (1.0 - p0)).ln(),
            accept_h0: (params.beta / (1.0 - params.alpha)).ln(),
            accept_h1: ((1.0 - params.beta) / params.alpha).ln(),
            llr: 0.0,
            n: 0,
            k: 0,
        })
    }

    /// Samples fed so far.
    pub fn samples(&self) -> u64 {
        self.n
    }

    /// Feed the next path's outcome; the decision once the ratio crosses a boundary.
    pub fn feed(&mut self, success: bool) -> Option<SprtResult> {
        self.n += 1;
        if success {
            self.k += 1;
            self.llr += self.on_success;
        } else {
            self.llr += self.on_failure;
        }
        let h0 = self.llr <= self.accept_h0;
        (h0 || self.llr >= self.accept_h1).then_some(SprtResult {
            holds: matches!(self.cmp, Comparison::Ge | Comparison::Gt) == h0,
            samples: self.n,
            successes: self.k,
        })
    }

    /// How many more samples are worth simulating before the next look (see
    /// [`next_batch`]).
    pub fn next_batch(&self) -> u64 {
        next_batch(
            self.n,
            self.k,
            self.llr,
            self.on_success,
            self.on_failure,
            self.accept_h0,
            self.accept_h1,
        )
    }
}

/// The size of the SPRT's next batch: the number of samples the log-likelihood ratio
/// needs to reach the boundary it drifts towards at the success rate seen so far
/// (between 32 and 8192). Simulating much beyond the stopping sample only wastes time;
/// the decision itself does not depend on the batch size, since results are consumed
/// in path order.
fn next_batch(
    n: u64,
    k: u64,
    llr: f64,
    on_success: f64,
    on_failure: f64,
    accept_h0: f64,
    accept_h1: f64,
) -> u64 {
    let rate = k as f64 / n.max(1) as f64;
    let mut drift = 0.0;
    if k > 0 {
        drift += rate * on_success;
    }
    if k < n {
        drift += (1.0 - rate) * on_failure;
    }
    let rem = if drift < 0.0 {
        (llr - accept_h0) / -drift
    } else if drift > 0.0 {
        (accept_h1 - llr) / drift
    } else {
        f64::INFINITY
    };
    if rem.is_nan() { 64 } else { rem.ceil().clamp(32.0, 8192.0) as u64 }
}

/// Chernoff-Hoeffding (APMC) sample count: with `N = ceil(ln(2 / (1 - confidence)) /
/// (2 half_width²))` samples, the estimate is within `half_width` of the true
/// probability with probability at least `confidence`.
pub fn apmc_samples(half_width: f64, confidence: f64) -> Result<u64, SmcError> {
    prob_param("confidence", confidence, true)?;
    if !(half_width > 0.0 && half_width < 1.0) {
        return Err(SmcError::BadParameter(format!("half-width {half_width} is outside (0, 1)")));
    }
    Ok(((2.0 / (1.0 - confidence)).ln() / (2.0 * half_width * half_width)).ceil() as u64)
}

fn count_undecided<T>(v: &[Option<T>]) -> Result<(), SmcError> {
    let bad = v.iter().filter(|x| x.is_none()).count() as u64;
    if bad > 0 { Err(SmcError::Undecided { paths: bad, of: v.len() as u64 }) } else { Ok(()) }
}

/// `P=? [formula]` from `samples` paths with the Chernoff-Hoeffding bound: `[mean -
/// half_width, mean + half_width]` holds with probability `confidence`.
pub fn estimate_probability_apmc<S: Scheduler + Clone + Send + Sync>(
    aut: &Automaton,
    sched: &S,
    formula: &PathFormula,
    half_width: f64,
    confidence: f64,
    opts: &SmcOptions,
) -> Result<Estimate, SmcError> {
    let n = apmc_samples(half_width, confidence)?;
    let v = sample(aut, sched, opts, 0..n, &check_path::<S>(aut, formula));
    count_undecided(&v)?;
    let k = v.iter().filter(|x| **x == Some(true)).count() as u64;
    Ok(apmc_estimate(k, n, half_width, confidence))
}

/// The Chernoff-Hoeffding estimate from `successes` of `n` paths (as
/// [`estimate_probability_apmc`] gives it): the sample mean, the interval `mean ±
/// half_width` clamped to `[0, 1]`, and the sample standard deviation.
pub fn apmc_estimate(successes: u64, n: u64, half_width: f64, confidence: f64) -> Estimate {
    let mut e = Moments::of_bools(successes, n).estimate(1.0, confidence);
    e.half_width = half_width;
    e.lo = (e.mean - half_width).max(0.0);
    e.hi = (e.mean + half_width).min(1.0);
    e
}

/// The Student-t estimate from `successes` of `n` paths (as [`estimate_probability`]
/// gives it), its interval clamped to `[0, 1]`.
pub fn ci_estimate(successes: u64, n: u64, confidence: f64) -> Estimate {
    let mut e = Moments::of_bools(successes, n).estimate(1.0, confidence);
    e.lo = e.lo.max(0.0);
    e.hi = e.hi.min(1.0);
    e
}

/// `P=? [formula]` from `samples` paths with a Student-t confidence interval.
pub fn estimate_probability<S: Scheduler + Clone + Send + Sync>(
    aut: &Automaton,
    sched: &S,
    formula: &PathFormula,
    samples: u64,
    confidence: f64,
    opts: &SmcOptions,
) -> Result<Estimate, SmcError> {
    estimate_params(samples, confidence)?;
    let v = sample(aut, sched, opts, 0..samples, &check_path::<S>(aut, formula));
    count_undecided(&v)?;
    let k = v.iter().filter(|x| **x == Some(true)).count() as u64;
    Ok(ci_estimate(k, samples, confidence))
}

/// `R=? [F target]` with the time reward, in **seconds**, from `samples` paths with a
/// Student-t confidence interval. A path that completes or deadlocks without reaching
/// `target` has an infinite reward, which makes the estimate infinite.
pub fn estimate_reward<S: Scheduler + Clone + Send + Sync>(
    aut: &Automaton,
    sched: &S,
    target: &StateExpr,
    samples: u64,
    confidence: f64,
    opts: &SmcOptions,
) -> Result<Estimate, SmcError> {
    estimate_params(samples, confidence)?;
    let f = |sim: &mut Simulator, s: &mut S, rng: &mut PathRng| {
        let mut c = RewardChecker::new(aut, target);
        let r = sim.run(s, rng, &mut c);
        c.finish(&r)
    };
    let v = sample(aut, sched, opts, 0..samples, &f);
    count_undecided(&v)?;
    let mut m = Moments::default();
    for t in v.into_iter().flatten() {
        m.add(t);
    }
    Ok(m.estimate(aut.tick_s(), confidence))
}

/// The sufficient statistics of a sample of non-negative integers (successes as 1,
/// failures as 0; or times in ticks, `u64::MAX` for an infinite one): count, sum, sum
/// of squares, all exact, so that samples of disjoint path ranges merge into exactly
/// the statistics of the whole range whatever the order, and every estimate of the
/// whole is the same number however it was split.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Moments {
    pub n: u64,
    pub sum: u128,
    pub sum_sq: u128,
    /// Values that were infinite (`u64::MAX`), not in the sums.
    pub infinite: u64,
}

impl Moments {
    /// `successes` ones among `n` values of 0 or 1.
    pub fn of_bools(successes: u64, n: u64) -> Moments {
        Moments { n, sum: successes as u128, sum_sq: successes as u128, infinite: 0 }
    }

    pub fn add(&mut self, x: u64) {
        self.n += 1;
        if x == u64::MAX {
            self.infinite += 1;
        } else {
            self.sum += x as u128;
            self.sum_sq += x as u128 * x as u128;
        }
    }

    pub fn merge(&mut self, o: &Moments) {
        self.n += o.n;
        self.sum += o.sum;
        self.sum_sq += o.sum_sq;
        self.infinite += o.infinite;
    }

    /// Sample mean of the values times `scale`, and the Student-t interval at
    /// `confidence` (infinite when a value is). The variance comes from the exact
    /// integer sums (`n Σx² - (Σx)²`), not from floating-point accumulation.
    pub fn estimate(&self, scale: f64, confidence: f64) -> Estimate {
        let n = self.n as f64;
        let (mean, var) = if self.infinite > 0 {
            (f64::INFINITY, f64::NAN)
        } else {
            let num = (self.n as u128 * self.sum_sq).saturating_sub(self.sum * self.sum);
            (self.sum as f64 * scale / n, num as f64 / (n * (n - 1.0)) * scale * scale)
        };
        let sd = var.sqrt();
        let half = student_t_quantile(0.5 + confidence / 2.0, n - 1.0) * sd / n.sqrt();
        let half = if mean.is_finite() { half } else { f64::INFINITY };
        Estimate {
            mean,
            lo: mean - half,
            hi: mean + half,
            half_width: half,
            std_dev: sd,
            samples: self.n,
            confidence,
        }
    }
}

/// Quantile of the standard normal distribution: Acklam's rational approximation
/// (relative error below 1.2e-9), written out here rather than pulling in a statistics
/// crate for two functions.
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    if p <= 0.0 {
        return f64::NEG_INFINITY;
    }
    if p >= 1.0 {
        return f64::INFINITY;
    }
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

/// Quantile of Student's t distribution with `df` degrees of freedom: exact for 1 and
/// 2, else the Cornish-Fisher expansion around the normal quantile (Abramowitz and
/// Stegun 26.7.5), good to about 1e-4 from 5 degrees of freedom on.
pub fn student_t_quantile(p: f64, df: f64) -> f64 {
    if df.is_nan() || df <= 0.0 {
        return f64::NAN;
    }
    if df < 1.5 {
        return (std::f64::consts::PI * (p - 0.5)).tan();
    }
    if df < 2.5 {
        return (2.0 * p - 1.0) / (2.0 * p * (1.0 - p)).sqrt();
    }
    let z = normal_quantile(p);
    let (z2, v) = (z * z, df);
    let g1 = (z2 + 1.0) * z / 4.0;
    let g2 = ((5.0 * z2 + 16.0) * z2 + 3.0) * z / 96.0;
    let g3 = (((3.0 * z2 + 19.0) * z2 + 17.0) * z2 - 15.0) * z / 384.0;
    let g4 = ((((79.0 * z2 + 776.0) * z2 + 1482.0) * z2 - 1920.0) * z2 - 945.0) * z / 92160.0;
    z + g1 / v + g2 / (v * v) + g3 / (v * v * v) + g4 / (v * v * v * v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles() {
        assert!((normal_quantile(0.975) - 1.959_963_984_540_054).abs() < 1e-8);
        assert!((normal_quantile(0.005) + 2.575_829_303_548_901).abs() < 1e-8);
        assert!((student_t_quantile(0.975, 10.0) - 2.228_138_851_986_273).abs() < 2e-4);
        assert!((student_t_quantile(0.995, 30.0) - 2.749_995_653_567_67).abs() < 1e-4);
        assert!((student_t_quantile(0.975, 1.0) - 12.706_204_736_174_7).abs() < 1e-9);
        assert!((student_t_quantile(0.975, 2.0) - 4.302_652_729_749_464).abs() < 1e-9);
    }

    #[test]
    fn apmc_count() {
        // ln(2 / 0.01) / (2 * 0.01^2) = 26491.6
        assert_eq!(apmc_samples(0.01, 0.99).unwrap(), 26492);
        assert!(apmc_samples(0.0, 0.99).is_err());
    }
}
