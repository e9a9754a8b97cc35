//! Change detection for an interruption probability: a two-sided Bernoulli CUSUM
//! (Page's test) on the outcomes of a robot's arrivals.
//!
//! The reference `p0` is the current estimate (the posterior mean of the arrivals since
//! the last change); each side tests it against a probability whose odds are
//! [`ODDS_RATIO`] times larger (or smaller). The log-likelihood ratios of the arrivals
//! are summed, clipped at zero; a sum above `h` is a change. For a known `p0`, each
//! side's mean run length without a change is at least `e^h` arrivals (Lorden's bound
//! for the CUSUM), so with `h = ln(2 / RATE)` both sides together raise at most
//! [`FALSE_ALARM_RATE`] false alarms per arrival. The estimated `p0` makes this an
//! approximation, which the tests measure over 10^4-arrival runs.
//!
//! The estimated change point is the split of the arrivals since the alarming sum was
//! last zero that maximises the likelihood of a new probability after it (estimated
//! from those arrivals) against the reference: the estimate restarts from the arrivals
//! after it, not from the alarm. (The last zero alone is a poor estimate when the
//! probability is small: the sum drifts down slowly and may stay above zero for
//! hundreds of arrivals before the change.)

/// The stated false-alarm rate: at most one false alarm per 10^4 arrivals of a robot.
pub const FALSE_ALARM_RATE: f64 = 1e-4;

/// The change each side is tuned to: odds of an interruption three times larger (or
/// smaller). A tripling is what matters for a schedule (a 1 % robot at 3 %); a larger
/// change (1 % to 10 %) is found faster.
pub const ODDS_RATIO: f64 = 3.0;

/// No alarm before this many arrivals since the last (re)start: the reference is
/// then mostly the prior.
pub const WARMUP: u64 = 50;

/// Which way the probability moved.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    Up,
    Down,
}

impl Direction {
    pub fn name(self) -> &'static str {
        match self {
            Direction::Up => "up",
            Direction::Down => "down",
        }
    }
}

/// A detected change: the arrivals (and how many of them were interrupted) since the
/// estimated change point, alarm included.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Alarm {
    pub direction: Direction,
    pub arrivals: u64,
    pub interrupted: u64,
}

#[derive(Clone, Debug, Default, PartialEq)]
struct Side {
    sum: f64,
    /// The outcomes since `sum` was last zero.
    since_zero: Vec<bool>,
}

impl Side {
    fn add(&mut self, llr: f64, x: bool) {
        self.sum = (self.sum + llr).max(0.0);
        if self.sum == 0.0 {
            self.since_zero.clear();
        } else {
            // Bounded memory: a sum that stays above zero this long keeps the newer
            // half of its outcomes.
            if self.since_zero.len() >= 1 << 16 {
                self.since_zero.drain(..1 << 15);
            }
            self.since_zero.push(x);
        }
    }

    /// The arrivals and interruptions after the most likely change point among the
    /// outcomes since the last zero, against the reference `p0`.
    fn after_change(&self, p0: f64) -> (u64, u64) {
        let xs = &self.since_zero;
        let ll = |n: f64, k: f64| {
            let p = k / n;
            let term = |c: f64, q: f64, q0: f64| if c > 0.0 { c * (q / q0).ln() } else { 0.0 };
            term(k, p, p0) + term(n - k, 1.0 - p, 1.0 - p0)
        };
        let (mut best, mut best_ll) = ((0, 0), f64::NEG_INFINITY);
        let mut k = 0u64;
        for (i, &x) in xs.iter().enumerate().rev() {
            k += u64::from(x);
            let n = (xs.len() - i) as u64;
            let l = ll(n as f64, k as f64);
            if l > best_ll {
                (best, best_ll) = ((n, k), l);
            }
        }
        best
    }
}

/// The two-sided CUSUM of one robot.
#[derive(Clone, Debug, PartialEq)]
pub struct ChangeDetector {
    h: f64,
    up: Side,
    down: Side,
    seen: u64,
}

impl Default for ChangeDetector {
    fn default() -> Self {
        ChangeDetector::new(FALSE_ALARM_RATE)
    }
}

impl ChangeDetector {
    /// A detector with at most `rate` false alarms per arrival (both sides together,
    /// for a known reference).
    pub fn new(rate: f64) -> ChangeDetector {
        let rate = if rate > 0.0 && rate < 1.0 { rate } else { FALSE_ALARM_RATE };
        ChangeDetector { h: (2.0 / rate).ln(), up: Side::default(), down: Side::default(), seen: 0 }
    }

    /// The threshold `h` on the log-likelihood ratio.
    pub fn threshold(&self) -> f64 {
        self.h
    }

    /// Forget everything (after a change, or a reload).
    pub fn restart(&mut self) {
        *self = ChangeDetector { h: self.h, up: Side::default(), down: Side::default(), seen: 0 };
    }

    /// One arrival, `interrupted` or not, against the reference probability `p0`
    /// (the estimate before this arrival). A change restarts the detector.
    pub fn observe(&mut self, p0: f64, interrupted: bool) -> Option<Alarm> {
        self.seen += 1;
        if self.seen <= WARMUP {
            return None;
        }
        let p0 = p0.clamp(1e-6, 1.0 - 1e-6);
        let odds = p0 / (1.0 - p0);
        let llr = |ratio: f64| {
            let p1 = odds * ratio / (1.0 + odds * ratio);
            if interrupted { (p1 / p0).ln() } else { ((1.0 - p1) / (1.0 - p0)).ln() }
        };
        self.up.add(llr(ODDS_RATIO), interrupted);
        self.down.add(llr(1.0 / ODDS_RATIO), interrupted);
        let (direction, side) = if self.up.sum > self.h {
            (Direction::Up, &self.up)
        } else if self.down.sum > self.h {
            (Direction::Down, &self.down)
        } else {
            return None;
        };
        let (arrivals, interrupted) = side.after_change(p0);
        self.restart();
        // The arrivals after the change point are the new estimate's: they count
        // towards the next warm-up.
        self.seen = arrivals;
        Some(Alarm { direction, arrivals, interrupted })
    }
}
