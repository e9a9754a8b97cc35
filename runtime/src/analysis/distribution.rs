//! The distribution of the cycle time on an explored chain: P(cycle ≤ x) for every
//! cycle time x the chain can take, with its mean, spread and quantiles.
//!
//! The chain is a [`StateSpace`] explored under one scheduler
//! ([`super::explore::explore_policy`]: one choice a state), or the whole MDP read
//! under the uniform scheduler (every choice of a state weighted alike, the PRISM
//! dtmc). Probability mass is pushed forward in time from the initial state: the mass
//! at each (state, time) pair moves along the state's choices, an `advance` of `dt`
//! ticks to the pairs `dt` later, a zero-time action (assign, home, recover) to the same
//! time. Within one time the zero-time moves are applied in waves, merging the mass of
//! equal states after each wave, so the work is bounded by the pairs, not the paths.
//! Mass that reaches a `cycle_completed` state at time t is the probability that the
//! cycle takes t ticks; mass in a deadlock never completes.
//!
//! The cycle time is unbounded whenever a robot can be interrupted again after each
//! repair, so the push stops once the mass still on its way is below
//! [`DistOptions::tail`] (or the time or memory bound is hit): every CDF value is then
//! exact up to that mass `left` (with the mass that enters the frontier of a chain
//! explored in part, [`super::levels`]), which is reported (a lower bound on each P(cycle ≤ x),
//! `left` above it the upper one). Sums are in `f64` and their rounding is not part of
//! the bound.

use std::collections::BTreeMap;

/// Probability mass per state index, hashed with foldhash's fixed seed (deterministic,
/// and hashbrown's own default hasher is not among the features this crate asks for).
type Mass = hashbrown::HashMap<u32, f64, foldhash::fast::FixedState>;

use super::explore::StateSpace;

/// When the push stops.
#[derive(Clone, Copy, Debug)]
pub struct DistOptions {
    /// Stop when at most this much probability is still on its way.
    pub tail: f64,
    /// Stop past this many ticks.
    pub max_ticks: u64,
    /// Stop when more than this many (state, time) pairs wait at once (memory).
    pub max_pending: usize,
}

impl Default for DistOptions {
    fn default() -> Self {
        DistOptions { tail: 1e-12, max_ticks: u64::MAX, max_pending: 50_000_000 }
    }
}

/// Why the push stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stop {
    /// Nothing is left on its way (the cycle time is bounded).
    Done,
    /// At most [`DistOptions::tail`] is left.
    Tail,
    /// The time bound [`DistOptions::max_ticks`].
    Ticks,
    /// The memory bound [`DistOptions::max_pending`].
    Memory,
}

/// The cycle-time distribution of a chain.
#[derive(Clone, Debug)]
pub struct CycleDistribution {
    /// Every cycle time found (ticks, ascending) with its probability.
    pub points: Vec<(u64, f64)>,
    /// The probability that the cycle never completes (a deadlock is reached).
    pub stuck: f64,
    /// The probability still unaccounted for when the push stopped: paths longer than
    /// the last time of `points`, and paths into the frontier of a chain explored only
    /// in part ([`super::levels`]).
    pub left: f64,
    pub stop: Stop,
    /// Seconds per tick.
    pub tick_s: f64,
    /// The most (state, time) pairs that waited at once.
    pub peak_pending: usize,
}

/// The distribution of the cycle time of `space` from its initial state, a state's
/// choices weighted alike (a chain explored under a policy has one a state).
pub fn cycle_distribution(space: &StateSpace, opts: &DistOptions) -> CycleDistribution {
    let mut pending: BTreeMap<u64, Mass> = BTreeMap::new();
    pending.entry(0).or_default().insert(0, 1.0);
    let mut waiting = 1usize;
    let mut on_way = 1.0f64;
    let mut points = Vec::new();
    let mut stuck = 0.0;
    let mut beyond = 0.0;
    let mut peak = 1usize;
    let mut stop = Stop::Done;
    let mut wave = Mass::default();
    let mut next = Mass::default();
    while let Some((t, now)) = pending.pop_first() {
        if on_way <= opts.tail {
            pending.insert(t, now);
            stop = Stop::Tail;
            break;
        }
        if t > opts.max_ticks {
            pending.insert(t, now);
            stop = Stop::Ticks;
            break;
        }
        waiting -= now.len();
        wave.clear();
        wave.extend(now);
        let mut done_now = 0.0;
        while !wave.is_empty() {
            next.clear();
            for (&s, &m) in &wave {
                let s = s as usize;
                if space.is_goal(s) {
                    done_now += m;
                    on_way -= m;
                    continue;
                }
                let cs = space.choices(s);
                if cs.is_empty() {
                    // A frontier state (left unexplored) is not stuck: its mass is
                    // unaccounted for, like the mass still on its way at the end.
                    if space.is_frontier(s) {
                        beyond += m;
                    } else {
                        stuck += m;
                    }
                    on_way -= m;
                    continue;
                }
                let w = m / cs.len() as f64;
                for c in cs {
                    let dt = space.reward(s, c) as u64;
                    for b in space.branches(c) {
                        let (to, p) = space.branch(b);
                        let mass = w * p;
                        if dt == 0 {
                            *next.entry(to as u32).or_insert(0.0) += mass;
                        } else {
                            let slot = pending.entry(t + dt).or_default();
                            let e = slot.entry(to as u32).or_insert_with(|| {
                                waiting += 1;
                                0.0
                            });
                            *e += mass;
                        }
                    }
                }
            }
            std::mem::swap(&mut wave, &mut next);
        }
        if done_now > 0.0 {
            points.push((t, done_now));
        }
        peak = peak.max(waiting);
        if waiting > opts.max_pending {
            stop = Stop::Memory;
            break;
        }
    }
    // What is still on its way, summed from the pairs (not the running difference,
    // which carries the rounding of every subtraction).
    let left = pending.values().flat_map(|m| m.values()).sum::<f64>() + beyond;
    CycleDistribution { points, stuck, left, stop, tick_s: space.tick_s(), peak_pending: peak }
}

impl CycleDistribution {
    /// The probability that the cycle completes (found so far).
    pub fn completed(&self) -> f64 {
        self.points.iter().map(|p| p.1).sum()
    }

    /// P(cycle ≤ x seconds), a lower bound within [`CycleDistribution::left`].
    pub fn cdf(&self, x_s: f64) -> f64 {
        self.points
            .iter()
            .take_while(|p| p.0 as f64 * self.tick_s <= x_s + 1e-12)
            .map(|p| p.1)
            .sum()
    }

    /// The (x seconds, P(cycle ≤ x)) pairs, one per cycle time found.
    pub fn cdf_points(&self) -> Vec<(f64, f64)> {
        let mut acc = 0.0;
        self.points
            .iter()
            .map(|&(t, p)| {
                acc += p;
                (t as f64 * self.tick_s, acc)
            })
            .collect()
    }

    /// The mean cycle time of the completed cycles, seconds (the mass found; `None`
    /// when none completes).
    pub fn mean_s(&self) -> Option<f64> {
        let c = self.completed();
        (c > 0.0)
            .then(|| self.points.iter().map(|&(t, p)| t as f64 * p).sum::<f64>() / c * self.tick_s)
    }

    /// The standard deviation of the completed cycles' time, seconds.
    pub fn std_s(&self) -> Option<f64> {
        let c = self.completed();
        let mean = self.mean_s()? / self.tick_s;
        let var = self.points.iter().map(|&(t, p)| (t as f64 - mean).powi(2) * p).sum::<f64>() / c;
        Some(var.max(0.0).sqrt() * self.tick_s)
    }

    /// The `q`-quantile of the cycle time, seconds: the least x with P(cycle ≤ x) ≥ q,
    /// over all cycles (one that never completes counts as longer than any); `None`
    /// when the mass found does not reach `q`.
    pub fn quantile_s(&self, q: f64) -> Option<f64> {
        let mut acc = 0.0;
        for &(t, p) in &self.points {
            acc += p;
            if acc >= q - 1e-15 {
                return Some(t as f64 * self.tick_s);
            }
        }
        None
    }

    /// Whether the `q`-quantile is decided: the mass `left` cannot move it (the
    /// quantile read from the lower CDF and from the upper one agree).
    pub fn quantile_exact(&self, q: f64) -> bool {
        let mut acc = 0.0;
        for &(_, p) in &self.points {
            let before = acc;
            acc += p;
            if acc >= q - 1e-15 {
                // The upper CDF (lower plus `left`) reaches q at this point too, and
                // not before it.
                return before + self.left < q - 1e-15;
            }
        }
        false
    }

    /// The least cycle time found, seconds.
    pub fn min_s(&self) -> Option<f64> {
        self.points.first().map(|p| p.0 as f64 * self.tick_s)
    }

    /// The greatest cycle time, seconds, when it is bounded (nothing left on its way).
    pub fn max_s(&self) -> Option<f64> {
        if self.stop == Stop::Done {
            self.points.last().map(|p| p.0 as f64 * self.tick_s)
        } else {
            None
        }
    }
}
