//! Values over an explored state space ([`StateSpace`]): the minimum expected time,
//! the random scheduler's expected time, the maximum collision probability
//! ([`Solution`]), and the optimal scheduler read off them ([`Optimal`]).
//!
//! The analyses decompose the graph into strongly connected components (Tarjan) and
//! solve them in reverse topological order, so every successor outside a component is
//! final when the component is solved. Without interruptions every component is a
//! single state and one pass gives the exact values. A component with cycles (an
//! interrupted robot repaired and back where it was) is solved by Gauss-Seidel sweeps
//! until the largest relative change is below 1e-12: the lower bound, the value
//! reported; [`crate::analysis::interval`] proves an upper bound beside it, so that
//! [`Solution::error`] is a guaranteed error. States from which the target is
//! not reached with probability 1 (under the best scheduler for `Rmin`, under the
//! uniform one for the dtmc) get an infinite expected time, found by graph analysis
//! first, as PRISM and Storm do.

use super::explore::{Sccs, StateSpace, bit, set};
use super::interval::{self, Problem, Scale};
use crate::model::automaton::{Action, Automaton, State};
use crate::sim::{PathRng, Scheduler};

impl StateSpace {
    /// For each state: can it reach a state of `target` at all?
    fn can_reach(&self, sccs: &Sccs, target: &[u64]) -> Vec<u64> {
        let n = self.n_states();
        let mut reach = vec![0u64; n.div_ceil(64)];
        for comp in sccs.components() {
            let yes = comp.iter().any(|&s| {
                bit(target, s as usize)
                    || self.successors(s as usize).iter().any(|&t| bit(&reach, t as usize))
            });
            if yes {
                for &s in comp {
                    set(&mut reach, s as usize);
                }
            }
        }
        reach
    }

    /// DTMC (uniform choices): states that reach the goal with probability 1.
    fn prob1_uniform(&self, sccs: &Sccs) -> Vec<u64> {
        let n = self.n_states();
        let mut good = vec![0u64; n.div_ceil(64)];
        let reach = self.can_reach(sccs, &self.goal);
        // The states of the components already decided. A successor of a state of the
        // current component is either in it or decided (reverse topological order), so
        // "not decided" means "in the current component".
        let mut decided = vec![0u64; n.div_ceil(64)];
        for comp in sccs.components() {
            let first = comp[0] as usize;
            // Edges inside the component lead to states of the same verdict; edges out
            // lead to states already decided.
            let ok = bit(&reach, first)
                && comp.iter().all(|&s| {
                    bit(&self.goal, s as usize)
                        || self.successors(s as usize).iter().all(|&t| {
                            bit(&good, t as usize)
                                || !bit(&decided, t as usize) && bit(&reach, t as usize)
                        })
                });
            for &s in comp {
                if ok {
                    set(&mut good, s as usize);
                }
                set(&mut decided, s as usize);
            }
        }
        good
    }

    /// MDP: states from which some scheduler reaches the goal with probability 1: the
    /// greatest fixed point `u` of "reaches the goal with choices that stay in `u`".
    /// Each round computes that backward reachability component by component in reverse
    /// topological order (the successors outside a component are final), sweeping a
    /// cyclic component until nothing is added; this needs no predecessor lists.
    fn prob1_exists(&self, sccs: &Sccs, target: &[u64]) -> Vec<u64> {
        let n = self.n_states();
        let words = n.div_ceil(64);
        let mut u = vec![!0u64; words];
        // Clear the padding bits of the last word, so that `u` compares with `r`.
        if n % 64 != 0 {
            u[words - 1] &= (1u64 << (n % 64)) - 1;
        }
        loop {
            let mut r = vec![0u64; words];
            for comp in sccs.components() {
                loop {
                    let mut added = false;
                    for &s in comp {
                        let s = s as usize;
                        if bit(&r, s) {
                            continue;
                        }
                        // A choice counts if all its branches stay in `u` and one of
                        // them is already in `r`.
                        let yes = bit(target, s)
                            || bit(&u, s)
                                && self.choices(s).any(|c| {
                                    let mut hit = false;
                                    for b in self.branches(c) {
                                        let t = self.target[b] as usize;
                                        if !bit(&u, t) {
                                            return false;
                                        }
                                        hit |= bit(&r, t);
                                    }
                                    hit
                                });
                        if yes {
                            set(&mut r, s);
                            added = true;
                        }
                    }
                    // A single state is decided in one pass (a self-loop cannot add it).
                    if !added || comp.len() == 1 {
                        break;
                    }
                }
            }
            if r == u {
                return u;
            }
            u = r;
        }
    }

    #[allow(clippy::needless_range_loop)] // indices into several parallel arrays
    fn solve(&self, kind: Kind, frontier: Option<&[f64]>) -> Solution {
        let n = self.n_states();
        let sccs = self.sccs.get_or_init(|| self.sccs());
        let mut v = vec![0.0; n];
        // Fixed states: not part of the iteration.
        let mut fixed = vec![0u64; n.div_ceil(64)];
        match kind {
            Kind::MinTime | Kind::RandomTime => {
                // The target of the graph analysis: the goal, and the frontier states
                // given a finite value (they are ends of the explored part).
                let mut target = self.goal.clone();
                for s in 0..n {
                    if let Some(x) = frontier.filter(|_| bit(&self.frontier, s)).map(|f| f[s]) {
                        v[s] = x;
                        if x.is_finite() {
                            set(&mut target, s);
                        }
                    }
                    if bit(&target, s) || bit(&self.frontier, s) && frontier.is_some() {
                        set(&mut fixed, s);
                    }
                }
                if sccs.cyclic {
                    let good = if kind == Kind::MinTime {
                        self.prob1_exists(sccs, &target)
                    } else {
                        self.prob1_uniform(sccs)
                    };
                    for s in 0..n {
                        if !bit(&good, s) {
                            v[s] = f64::INFINITY;
                            set(&mut fixed, s);
                        }
                    }
                }
            }
            Kind::MaxCollision => {
                let reach = self.can_reach(sccs, &self.collision);
                for s in 0..n {
                    if bit(&self.collision, s) {
                        v[s] = 1.0;
                        set(&mut fixed, s);
                    } else if !bit(&reach, s) {
                        set(&mut fixed, s);
                    }
                }
            }
        }
        let fixed: Vec<Option<f64>> =
            (0..n).map(|s| if bit(&fixed, s) { Some(v[s]) } else { None }).collect();
        let (scale, top) = match kind {
            Kind::MaxCollision => (Scale::Absolute, 1.0),
            Kind::MinTime | Kind::RandomTime => (Scale::Relative, f64::INFINITY),
        };
        let problem =
            Problem { scale, tolerance: 1e-12, max_sweeps: MAX_SWEEPS, slack: SLACK, top };
        let acyclic =
            |comp: &[u32]| comp.len() == 1 && !self.successors(comp[0] as usize).contains(&comp[0]);
        let b = interval::solve(sccs.components(), acyclic, &fixed, &problem, |s, v| {
            self.update(kind, s, v)
        });
        Solution {
            values: b.lower,
            upper: b.upper,
            scale,
            converged: b.converged,
            sweeps: b.sweeps,
            tick_s: self.tick_s,
        }
    }

    #[inline]
    fn update(&self, kind: Kind, s: usize, v: &[f64]) -> f64 {
        let choices = self.choices(s);
        if choices.is_empty() {
            // A deadlock: the goal is never reached, a collision neither.
            return if kind == Kind::MaxCollision { 0.0 } else { f64::INFINITY };
        }
        let k = choices.len() as f64;
        let mut acc = match kind {
            Kind::MinTime => f64::INFINITY,
            Kind::RandomTime | Kind::MaxCollision => 0.0,
        };
        for c in choices {
            let mut x = self.reward(s, c);
            if kind == Kind::MaxCollision {
                x = 0.0;
            }
            for b in self.branches(c) {
                let p = self.probs[self.prob_id[b] as usize];
                x += p * v[self.target[b] as usize];
            }
            acc = match kind {
                Kind::MinTime => acc.min(x),
                Kind::RandomTime => acc + x / k,
                Kind::MaxCollision => acc.max(x),
            };
        }
        acc
    }

    /// `Rmin=? [F cycle_completed]` with the time reward: the least expected cycle time
    /// over all schedulers, per state, in ticks.
    pub fn min_expected_time(&self) -> Solution {
        self.solve(Kind::MinTime, None)
    }

    /// The least expected time to `cycle_completed` (ticks) when every frontier state
    /// `s` ([`StateSpace::is_frontier`]) is given the value `frontier[s]` (ticks; read
    /// for frontier states only, infinite allowed): with values that bound the true ones
    /// from below (above) at the frontier, a lower (upper) bound on the true least
    /// expected time of every explored state, as the Bellman operator is monotone.
    pub fn min_expected_time_with(&self, frontier: &[f64]) -> Solution {
        self.solve(Kind::MinTime, Some(frontier))
    }

    /// The expected cycle time under the uniform random scheduler (the `dtmc`).
    pub fn random_expected_time(&self) -> Solution {
        self.solve(Kind::RandomTime, None)
    }

    /// `Pmax=? [F "collision"]` within one cycle (`cycle_completed` absorbing, as in the
    /// PRISM model).
    pub fn max_collision_probability(&self) -> Solution {
        self.solve(Kind::MaxCollision, None)
    }

    /// For each state, the id of an action attaining `values` for `Rmin` (the best
    /// action), `None` for goal and deadlock states.
    pub fn min_policy(&self, values: &Solution) -> Vec<Option<u32>> {
        (0..self.n_states())
            .map(|s| {
                let mut best: Option<(f64, u32)> = None;
                for c in self.choices(s) {
                    let x = self.reward(s, c)
                        + self
                            .branches(c)
                            .map(|b| {
                                self.probs[self.prob_id[b] as usize]
                                    * values.values[self.target[b] as usize]
                            })
                            .sum::<f64>();
                    if best.is_none_or(|(y, _)| x < y) {
                        best = Some((x, self.choice_action[c] as u32));
                    }
                }
                best.map(|(_, a)| a)
            })
            .collect()
    }
}

const MAX_SWEEPS: u64 = 10_000_000;
/// The first candidate upper bound's slack (relative for times, absolute for
/// probabilities): well inside the default error of 1e-6.
pub const SLACK: f64 = 1e-9;
/// The error [`Solution::error`] is checked against by the tests and the docs' claim.
pub const EPSILON: f64 = 1e-6;

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Kind {
    MinTime,
    RandomTime,
    MaxCollision,
}

/// Values per state of an analysis (expected ticks, or a probability).
#[derive(Clone, Debug)]
pub struct Solution {
    /// The lower bounds (value iteration from 0): the values reported.
    pub values: Vec<f64>,
    /// Proved upper bounds: the true value of state `s` lies in
    /// `[values[s], upper[s]]`.
    pub upper: Vec<f64>,
    /// How [`Solution::error`] is measured: relative for times, absolute for
    /// probabilities.
    pub scale: Scale,
    /// False if some component did not converge within the sweep limit.
    pub converged: bool,
    /// Gauss-Seidel sweeps over all components (one per acyclic state).
    pub sweeps: u64,
    tick_s: f64,
}

impl Solution {
    /// The value in the initial state.
    pub fn initial(&self) -> f64 {
        self.values.first().copied().unwrap_or(0.0)
    }

    /// The guaranteed error of [`Solution::initial`]: the true value lies in
    /// `[initial, initial + error]` (absolute for probabilities) or
    /// `[initial, initial * (1 + error)]` (relative for times); infinite when no upper
    /// bound was proved.
    pub fn error(&self) -> f64 {
        let upper = self.upper.first().copied().unwrap_or(0.0);
        interval::error(self.initial(), upper, self.scale)
    }

    /// The value in the initial state, ticks converted to seconds.
    pub fn initial_seconds(&self) -> f64 {
        self.initial() * self.tick_s
    }
}

/// The optimal (time-minimising) scheduler read off an explored state space.
pub struct Optimal<'a> {
    aut: &'a Automaton,
    space: &'a StateSpace,
    policy: Vec<Option<u32>>,
}

impl<'a> Optimal<'a> {
    pub fn new(aut: &'a Automaton, space: &'a StateSpace) -> Optimal<'a> {
        let v = space.min_expected_time();
        Optimal { aut, space, policy: space.min_policy(&v) }
    }
}

impl Scheduler for Optimal<'_> {
    fn choose(&mut self, state: &State, allowed: &[Action], _: &mut PathRng) -> usize {
        let best = self.space.index_of(self.aut, state).and_then(|i| self.policy[i]);
        best.and_then(|id| allowed.iter().position(|&a| self.aut.action_id(a) == Some(id)))
            .unwrap_or(0)
    }
}

impl Clone for Optimal<'_> {
    fn clone(&self) -> Self {
        Optimal { aut: self.aut, space: self.space, policy: self.policy.clone() }
    }
}
