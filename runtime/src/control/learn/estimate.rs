//! The estimators: a Beta posterior for a probability per arrival, and a robust mean
//! with a Student-t interval for a time.

use statrs::distribution::{Beta, ContinuousCDF, StudentsT};

/// The probability of the intervals.
pub const LEVEL: f64 = 0.95;

/// Fewer arrivals than this give "not enough data" for an interruption probability.
pub const MIN_ARRIVALS: u64 = 20;

/// Fewer observations (outliers not counted) than this give "not enough data" for a
/// time.
pub const MIN_TIMES: u64 = 5;

/// The weight of the cell's value in the interruption prior, in arrivals. See
/// [`BetaEstimate::with_prior`] for why.
pub const PRIOR_ARRIVALS: f64 = 50.0;

/// An observed time more than this many times the median of its parameter (or the
/// tick, if larger) is an outlier: reported, not averaged.
pub const OUTLIER_FACTOR: f64 = 3.0;

/// What is known of one parameter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Estimate {
    /// Too few observations to say anything (`count` of them, `needed` wanted).
    NotEnough { count: u64, needed: u64 },
    /// The mean with its interval at [`LEVEL`], from `count` observations.
    Value { mean: f64, low: f64, high: f64, count: u64 },
}

impl Estimate {
    pub fn count(&self) -> u64 {
        match *self {
            Estimate::NotEnough { count, .. } | Estimate::Value { count, .. } => count,
        }
    }

    /// The mean, when there is enough data.
    pub fn mean(&self) -> Option<f64> {
        match *self {
            Estimate::Value { mean, .. } => Some(mean),
            Estimate::NotEnough { .. } => None,
        }
    }

    /// True when there is an interval and `value` lies outside it (with a tolerance
    /// of a millionth of a second or of a probability, so that a time measured as
    /// 1.5000000000000002 s does not exclude 1.5 s).
    pub fn excludes(&self, value: f64) -> bool {
        match *self {
            Estimate::Value { low, high, .. } => {
                let tol = 1e-6 * value.abs().max(1.0);
                value < low - tol || value > high + tol
            }
            Estimate::NotEnough { .. } => false,
        }
    }
}

/// The probability of an interruption per arrival at a task: a Beta posterior.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BetaEstimate {
    /// The prior's parameters.
    prior_a: f64,
    prior_b: f64,
    arrivals: u64,
    interrupted: u64,
}

impl BetaEstimate {
    /// The prior Beta(0.5 + w·p, 0.5 + w·(1 − p)) with w = [`PRIOR_ARRIVALS`] and p the
    /// cell's value: the cell's figure counts as much as 50 observed arrivals, on top
    /// of Jeffreys' Beta(½, ½), which keeps the prior proper when the cell says 0 or 1.
    ///
    /// Why 50: it is a few cycles of a typical cell (the underbody cell has about three
    /// arrivals per robot and cycle), so the engineer's figure is not thrown over by
    /// the first interruption (one interruption in the first ten arrivals moves a
    /// 1.25 % prior to 2.6 %, not to 10 %), and after 500 arrivals the data carry 90 %
    /// of the weight. The prior's pull on the mean is w·(p − p̂)/(n + w): below a
    /// tenth of the interval's half-width once n is in the thousands.
    pub fn with_prior(p: f64) -> BetaEstimate {
        let p = if p.is_finite() { p.clamp(0.0, 1.0) } else { 0.0 };
        BetaEstimate {
            prior_a: 0.5 + PRIOR_ARRIVALS * p,
            prior_b: 0.5 + PRIOR_ARRIVALS * (1.0 - p),
            arrivals: 0,
            interrupted: 0,
        }
    }

    pub fn observe(&mut self, interrupted: bool) {
        self.arrivals += 1;
        self.interrupted += u64::from(interrupted);
    }

    /// Forget the observations, keep the prior.
    pub fn restart(&mut self) {
        self.arrivals = 0;
        self.interrupted = 0;
    }

    /// Forget the observations and the cell's value: after a detected change the
    /// file's figure describes the robot before it, so the estimate starts again from
    /// Jeffreys' Beta(½, ½) alone.
    pub fn restart_uninformed(&mut self) {
        self.restart();
        self.prior_a = 0.5;
        self.prior_b = 0.5;
    }

    pub fn arrivals(&self) -> u64 {
        self.arrivals
    }

    pub fn interrupted(&self) -> u64 {
        self.interrupted
    }

    /// The posterior mean, whatever the count (the change detector's reference).
    pub fn posterior_mean(&self) -> f64 {
        let (a, b) = self.posterior();
        a / (a + b)
    }

    fn posterior(&self) -> (f64, f64) {
        (
            self.prior_a + self.interrupted as f64,
            self.prior_b + (self.arrivals - self.interrupted) as f64,
        )
    }

    /// How well the data agree with `value` as the true probability: twice the
    /// posterior's smaller tail at `value` (1 at its median, small where `value` is far
    /// in a tail), the Bayesian counterpart of a two-sided p-value; `None` below
    /// [`MIN_ARRIVALS`].
    pub fn p_value(&self, value: f64) -> Option<f64> {
        if self.arrivals < MIN_ARRIVALS {
            return None;
        }
        let (a, b) = self.posterior();
        let c = Beta::new(a, b).ok()?.cdf(value.clamp(0.0, 1.0));
        Some((2.0 * c.min(1.0 - c)).min(1.0))
    }

    /// The posterior mean and its equal-tailed credible interval at [`LEVEL`].
    pub fn estimate(&self) -> Estimate {
        if self.arrivals < MIN_ARRIVALS {
            return Estimate::NotEnough { count: self.arrivals, needed: MIN_ARRIVALS };
        }
        let (a, b) = self.posterior();
        let tail = (1.0 - LEVEL) / 2.0;
        let (low, high) = match Beta::new(a, b) {
            Ok(d) => (d.inverse_cdf(tail), d.inverse_cdf(1.0 - tail)),
            // Not reachable with a, b >= 0.5; an empty interval would flag everything.
            Err(_) => (0.0, 1.0),
        };
        Estimate::Value { mean: a / (a + b), low, high, count: self.arrivals }
    }
}

/// A time (seconds): every observation is kept, so that the outlier rule can use the
/// median of all of them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TimeEstimate {
    obs: Vec<f64>,
}

/// A time's estimate with its outliers.
#[derive(Clone, Debug, PartialEq)]
pub struct TimeSummary {
    pub estimate: Estimate,
    /// The standard error of the mean (with enough observations).
    pub std_error: Option<f64>,
    /// The observations left out as outliers.
    pub outliers: Vec<f64>,
    /// Every observation, outliers included.
    pub observed: u64,
}

impl TimeEstimate {
    pub fn observe(&mut self, seconds: f64) {
        if seconds.is_finite() {
            self.obs.push(seconds.max(0.0));
        }
    }

    pub fn count(&self) -> u64 {
        self.obs.len() as u64
    }

    /// The mean of the observations that are not outliers, with a Student-t interval
    /// at [`LEVEL`]. An outlier is a time above [`OUTLIER_FACTOR`] times the median of
    /// all observations (or of the tick `tick_s`, if that is larger): a stop or an
    /// intervention, not the motion the model describes. Only long times are
    /// outliers: a robot is not three times faster than its median, and a zero-length
    /// task takes zero time.
    pub fn summary(&self, tick_s: f64) -> TimeSummary {
        let mut sorted = self.obs.clone();
        sorted.sort_by(f64::total_cmp);
        let n = sorted.len();
        let median = match n {
            0 => 0.0,
            _ if n % 2 == 1 => sorted[n / 2],
            _ => (sorted[n / 2 - 1] + sorted[n / 2]) / 2.0,
        };
        let limit = OUTLIER_FACTOR * median.max(tick_s);
        let cut = sorted.partition_point(|&x| x <= limit);
        let (kept, outliers) = sorted.split_at(cut);
        let k = kept.len() as u64;
        let mut std_error = None;
        let estimate = if k < MIN_TIMES {
            Estimate::NotEnough { count: k, needed: MIN_TIMES }
        } else {
            let mean = kept.iter().sum::<f64>() / k as f64;
            let var = kept.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (k - 1) as f64;
            let t = StudentsT::new(0.0, 1.0, (k - 1) as f64)
                .map(|d| d.inverse_cdf(1.0 - (1.0 - LEVEL) / 2.0))
                .unwrap_or(f64::INFINITY);
            let se = (var / k as f64).sqrt();
            std_error = Some(se);
            let half = t * se;
            Estimate::Value { mean, low: (mean - half).max(0.0), high: mean + half, count: k }
        };
        TimeSummary { estimate, std_error, outliers: outliers.to_vec(), observed: n as u64 }
    }
}

impl TimeSummary {
    /// The two-sided p-value of Student's t-test of the mean against `value` (the
    /// tolerance of [`Estimate::excludes`] makes equal times agree); `None` without
    /// enough observations.
    pub fn p_value(&self, value: f64) -> Option<f64> {
        let (Estimate::Value { mean, count, .. }, Some(se)) = (self.estimate, self.std_error)
        else {
            return None;
        };
        let diff = (mean - value).abs() - 1e-6 * value.abs().max(1.0);
        if diff <= 0.0 {
            return Some(1.0);
        }
        if se == 0.0 {
            return Some(0.0);
        }
        let t = StudentsT::new(0.0, 1.0, (count - 1) as f64).ok()?;
        Some((2.0 * (1.0 - t.cdf(diff / se))).clamp(0.0, 1.0))
    }
}

/// Holm's step-down correction of the tests with these p-values, for a family-wise
/// error rate of `alpha`: which of them are rejected (the value the cell declares is
/// then wrong), with the chance that any true one is rejected at most `alpha` however
/// many are tested. Sorted ascending, the i-th smallest (from 0) is rejected while
/// every one before it was and it is at most `alpha / (m - i)`.
pub fn holm(p_values: &[f64], alpha: f64) -> Vec<bool> {
    let m = p_values.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| p_values[a].total_cmp(&p_values[b]));
    let mut rejected = vec![false; m];
    for (i, &k) in order.iter().enumerate() {
        if p_values[k] > alpha / (m - i) as f64 {
            break;
        }
        rejected[k] = true;
    }
    rejected
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beta_interval_matches_known_quantiles() {
        // Beta(0.5 + 50 * 0.1, 0.5 + 50 * 0.9) after 100 arrivals with 10 interrupted:
        // Beta(15.5, 135.5); quantiles from the regularised incomplete beta function.
        let mut e = BetaEstimate::with_prior(0.1);
        for i in 0..100 {
            e.observe(i % 10 == 0);
        }
        let Estimate::Value { mean, low, high, count } = e.estimate() else {
            panic!("enough data")
        };
        assert_eq!(count, 100);
        assert!((mean - 15.5 / 151.0).abs() < 1e-12);
        assert!(low < mean && mean < high);
        // Beta(15.5, 135.5)'s 2.5 % and 97.5 % quantiles, by numerical integration of
        // its density (midpoint rule, 2·10^5 points).
        assert!((low - 0.059626).abs() < 2e-5, "{low}");
        assert!((high - 0.155611).abs() < 2e-5, "{high}");
    }

    #[test]
    fn holm_rejects_step_down_and_never_more_than_bonferroni_allows_at_first() {
        // m = 4 at 5 %: thresholds 0.0125, 0.0167, 0.025, 0.05 for the sorted p-values.
        assert_eq!(holm(&[0.01, 0.04, 0.03, 0.005], 0.05), vec![true, false, false, true]);
        assert_eq!(holm(&[0.01, 0.015, 0.02, 0.04], 0.05), vec![true, true, true, true]);
        // The smallest fails its threshold: nothing is rejected.
        assert_eq!(holm(&[0.02, 0.018, 0.5], 0.05), vec![false, false, false]);
        assert!(holm(&[], 0.05).is_empty());
    }

    #[test]
    fn p_values_of_times_and_probabilities() {
        let mut t = TimeEstimate::default();
        for x in [1.0, 1.1, 0.9, 1.05, 0.95, 1.0] {
            t.observe(x);
        }
        let s = t.summary(0.1);
        assert!(s.p_value(1.0).unwrap() > 0.9);
        assert!(s.p_value(2.0).unwrap() < 1e-4);
        // Equal times: agree exactly with their value, disagree with any other.
        let mut e = TimeEstimate::default();
        (0..6).for_each(|_| e.observe(1.5));
        assert_eq!(e.summary(0.1).p_value(1.5), Some(1.0));
        assert_eq!(e.summary(0.1).p_value(1.0), Some(0.0));
        let mut b = BetaEstimate::with_prior(0.1);
        for i in 0..400 {
            b.observe(i % 10 == 0);
        }
        assert!(b.p_value(0.1).unwrap() > 0.5);
        assert!(b.p_value(0.3).unwrap() < 1e-6);
        assert_eq!(BetaEstimate::with_prior(0.1).p_value(0.1), None);
    }

    #[test]
    fn too_few_arrivals_is_not_a_number() {
        let mut e = BetaEstimate::with_prior(0.0125);
        for _ in 0..MIN_ARRIVALS - 1 {
            e.observe(false);
        }
        assert_eq!(
            e.estimate(),
            Estimate::NotEnough { count: MIN_ARRIVALS - 1, needed: MIN_ARRIVALS }
        );
        e.observe(true);
        assert!(e.estimate().mean().is_some());
    }

    #[test]
    fn prior_of_zero_and_one_is_proper() {
        for p in [0.0, 1.0, f64::NAN] {
            let mut e = BetaEstimate::with_prior(p);
            (0..30).for_each(|_| e.observe(false));
            let m = e.estimate().mean().unwrap();
            assert!((0.0..1.0).contains(&m), "{p}: {m}");
        }
    }

    #[test]
    fn outliers_are_reported_not_averaged() {
        let mut t = TimeEstimate::default();
        for i in 0..20 {
            t.observe(2.0 + 0.01 * (i % 5) as f64);
        }
        t.observe(20.0); // ten times the model's time
        let s = t.summary(0.1);
        assert_eq!(s.outliers, vec![20.0]);
        assert_eq!(s.observed, 21);
        let Estimate::Value { mean, low, high, count } = s.estimate else { panic!() };
        assert_eq!(count, 20);
        assert!((mean - 2.02).abs() < 1e-9);
        assert!(low < 2.02 && high > 2.02 && high < 2.05);
        assert!(s.estimate.excludes(2.5));
        assert!(!s.estimate.excludes(2.02));
    }

    #[test]
    fn equal_times_give_a_point_interval_that_tolerates_rounding() {
        let mut t = TimeEstimate::default();
        (0..10).for_each(|_| t.observe(15.0 * 0.1));
        let s = t.summary(0.1);
        assert!(!s.estimate.excludes(1.5));
        assert!(s.estimate.excludes(1.6));
    }

    #[test]
    fn few_times_are_not_enough() {
        let mut t = TimeEstimate::default();
        (0..4).for_each(|_| t.observe(1.0));
        t.observe(f64::NAN); // ignored
        assert_eq!(t.summary(0.1).estimate, Estimate::NotEnough { count: 4, needed: MIN_TIMES });
    }

    #[test]
    fn zero_times_are_not_outliers() {
        let mut t = TimeEstimate::default();
        (0..6).for_each(|_| t.observe(0.0));
        t.observe(0.2); // under three ticks: kept
        let s = t.summary(0.1);
        assert!(s.outliers.is_empty());
        assert_eq!(s.estimate.count(), 7);
    }
}
