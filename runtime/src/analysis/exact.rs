//! Exact values of the properties of a cell on its explored state space: the in-house
//! twin of Storm on the emitted PRISM model.
//!
//! Every property is read over one cycle (docs/SEMANTICS.md, and [`crate::sim::props`] for
//! the same reading on simulated paths): the explored MDP gives `cycle_completed` and
//! deadlock states no choices, so a path ends there and its last state repeats for ever.
//! For a path formula this module computes three probabilities from the initial state:
//! the least and the greatest over all schedulers (`Pmin`, `Pmax` of the PRISM mdp), and
//! the one under the uniform random scheduler (`P` of the PRISM dtmc); for
//! `R =? [F ψ]` the same three expected times. This is what `cellc explore` prints and
//! what the tests compare with Storm, property by property.
//!
//! # How
//! Each formula becomes a reachability question on the graph:
//! - `φ U ψ` (and `F ψ`): reach a `ψ` state through `φ` states; `X ψ`: one step;
//! - `G φ = ¬F¬φ`: one minus the reachability of `¬φ` (min and max swap);
//! - `G F φ`, `F G φ`: the path ends in a state with `φ` (the last state repeats). A
//!   path that never ends (a robot interrupted with certainty on every arrival) has
//!   neither; such cells get [`ExactError::Unsupported`] for these two operators;
//! - a time bound `U<=T` (in ticks) adds the time left to the state: the values for a
//!   budget `b` come from those for `b - dt` over each `advance` of `dt` ticks, and
//!   within one budget the zero-time choices (`assign`, `home`, `recover`) form an
//!   acyclic graph, solved in one pass in topological order.
//!
//! As PRISM and Storm do, the states with probability exactly 0 and 1 are found by
//! graph analysis first (so that `P >= 1` is decided exactly), then the others by
//! Gauss-Seidel value iteration over the strongly connected components in reverse
//! topological order, until the largest relative change is below 1e-12, with a proved
//! upper bound beside it ([`crate::analysis::interval`]): the `*_bounded` methods give
//! each value's guaranteed error (absolute for probabilities, relative for times; the
//! value is the lower bound). Expected times
//! are infinite where the target is not reached with probability 1 (under the best
//! scheduler for the minimum, under some scheduler for the maximum, under the uniform
//! one for the random value). Every cycle of the state graph lets time pass (an
//! interrupted robot returns and is repaired), so value iteration from zero converges
//! to the expected times.

use crate::analysis::explore::StateSpace;
use crate::analysis::interval::{self, Problem, Scale};
use crate::analysis::values::SLACK;
use crate::model::automaton::Automaton;
use crate::sim::props::{PathFormula, StateExpr};

/// The three values of a probability or an expected time (seconds, possibly infinite).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Values {
    /// The least over all schedulers.
    pub min: f64,
    /// The greatest over all schedulers.
    pub max: f64,
    /// Under the uniform random scheduler (the PRISM dtmc).
    pub random: f64,
}

/// The three values with their guaranteed errors: the true value lies within
/// `error` of the value, absolutely for a probability, relatively (a fraction of the
/// value) for an expected time; 0 where the value is computed in finitely many steps
/// (`X`, time bounds, graph analysis), infinite where no bound was proved.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounded {
    pub values: Values,
    pub error: Values,
}

#[derive(Clone, Debug, PartialEq)]
pub enum ExactError {
    /// The formula has no exact evaluation here (the message says why).
    Unsupported(String),
    /// A time-bounded formula would need more memory than allowed.
    TooLarge { entries: u64 },
}

impl std::fmt::Display for ExactError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ExactError::Unsupported(why) => write!(f, "{why}"),
            ExactError::TooLarge { entries } => write!(
                f,
                "the time bound needs {entries} values (states times bound), more than exact analysis allows"
            ),
        }
    }
}

impl std::error::Error for ExactError {}

/// At most this many values (states × ticks of the largest step) for a time bound.
const MAX_BOUNDED_ENTRIES: u64 = 200_000_000;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Opt {
    Min,
    Max,
    Uniform,
}

const OPTS: [Opt; 3] = [Opt::Min, Opt::Max, Opt::Uniform];

/// Exact evaluation of formulas on one explored state space.
pub struct Exact<'a> {
    aut: &'a Automaton,
    space: &'a StateSpace,
    /// A fixed memoryless policy (an action id per state, `None`: every choice stays
    /// open), or `None` for the values over all schedulers.
    policy: Option<&'a [Option<u32>]>,
    /// On a partial exploration: whether the frontier states count at their best for
    /// the formula rather than at their worst ([`Exact::bounding`]).
    high: bool,
}

type Bits = Vec<bool>;

/// Values computed in finitely many exact steps: no error.
fn exact(values: Values) -> Bounded {
    Bounded { values, error: Values { min: 0.0, max: 0.0, random: 0.0 } }
}

fn bounded(v: [f64; 3], e: [f64; 3]) -> Bounded {
    Bounded {
        values: Values { min: v[0], max: v[1], random: v[2] },
        error: Values { min: e[0], max: e[1], random: e[2] },
    }
}

impl<'a> Exact<'a> {
    pub fn new(aut: &'a Automaton, space: &'a StateSpace) -> Exact<'a> {
        Exact { aut, space, policy: None, high: false }
    }

    /// Evaluation on a partial exploration ([`super::partial`]), whose frontier states
    /// have no choices and unknown values: with `high`, every frontier state counts as
    /// reaching what the formula looks for (the probability 1 there, `G` violated there,
    /// `G F` and `F G` fulfilled there; a time to the target infinite), else as a dead
    /// end that reaches nothing (a probability 0, `G` kept, a time to the target 0).
    /// Every true value lies between the values of the two readings (the least and
    /// greatest of them, for each of min, max and random: which reading gives which end
    /// depends on the formula), as the values are monotone in those of the frontier.
    /// Without frontier states both readings are [`Exact::new`].
    pub fn bounding(aut: &'a Automaton, space: &'a StateSpace, high: bool) -> Exact<'a> {
        Exact { aut, space, policy: None, high }
    }

    /// The frontier states of a partial exploration (none of a whole one).
    fn front(&self) -> Bits {
        (0..self.n()).map(|s| self.space.is_frontier(s)).collect()
    }

    /// Evaluation under a fixed memoryless policy: in each state with `policy[s] =
    /// Some(id)` only the choice of action `id` is kept (as [`StateSpace::min_policy`]
    /// gives them), so `min`, `max` and `random` are all the value of that policy where
    /// it decides every state the path can reach.
    pub fn with_policy(
        aut: &'a Automaton,
        space: &'a StateSpace,
        policy: &'a [Option<u32>],
    ) -> Exact<'a> {
        Exact { aut, space, policy: Some(policy), high: false }
    }

    /// The choices of state `s` that are kept (a range of the state space's choices).
    fn choices(&self, s: usize) -> std::ops::Range<usize> {
        let all = self.space.choices(s);
        match self.policy.and_then(|p| p.get(s).copied().flatten()) {
            Some(id) => {
                all.clone().find(|&c| self.space.choice_action(c) == id).map_or(all, |c| c..c + 1)
            }
            None => all,
        }
    }

    fn n(&self) -> usize {
        self.space.n_states()
    }

    /// For each state, whether `e` holds there.
    fn sat(&self, e: &StateExpr) -> Bits {
        (0..self.n())
            .map(|i| self.space.state(self.aut, i).is_some_and(|s| e.eval(self.aut, &s)))
            .collect()
    }

    /// States where a path ends (no choices: `cycle_completed` or a deadlock).
    fn ends(&self) -> Bits {
        (0..self.n()).map(|s| self.choices(s).is_empty()).collect()
    }

    /// The probability that `f` holds on the cycle from the initial state.
    pub fn probability(&self, f: &PathFormula) -> Result<Values, ExactError> {
        self.probability_bounded(f).map(|b| b.values)
    }

    /// [`Exact::probability`] with its errors.
    pub fn probability_bounded(&self, f: &PathFormula) -> Result<Bounded, ExactError> {
        match f {
            PathFormula::Next(e) => Ok(exact(self.next(&self.sat(e)))),
            PathFormula::Until { left, right, bound } => {
                let (l, mut r) = (self.sat(left), self.sat(right));
                if self.high {
                    r.iter_mut().zip(self.front()).for_each(|(x, f)| *x |= f);
                }
                match bound {
                    None => Ok(self.until(&l, &r)),
                    Some(b) => self.bounded_until(&l, &r, *b).map(exact),
                }
            }
            PathFormula::Globally { expr, bound } => {
                // G φ = ¬(true U ¬φ).
                let mut not: Bits = self.sat(expr).iter().map(|&x| !x).collect();
                if self.high {
                    not.iter_mut().zip(self.front()).for_each(|(x, f)| *x |= f);
                }
                let all = vec![true; self.n()];
                let Bounded { values: v, error: e } = match bound {
                    None => self.until(&all, &not),
                    Some(b) => exact(self.bounded_until(&all, &not, *b)?),
                };
                Ok(Bounded {
                    values: Values { min: 1.0 - v.max, max: 1.0 - v.min, random: 1.0 - v.random },
                    error: Values { min: e.max, max: e.min, random: e.random },
                })
            }
            PathFormula::GloballyEventually(e) | PathFormula::EventuallyGlobally(e) => {
                if self.aut.spec().robots.iter().any(|r| r.interrupt >= 1.0) {
                    return Err(ExactError::Unsupported(
                        "a robot is interrupted on every arrival, so a cycle may never end; `G F` and `F G` are evaluated only on cells whose cycles end".into(),
                    ));
                }
                // With every interruption probability below 1, a path ends with
                // probability 1 under every scheduler (every cycle of the graph passes
                // an arrival that may succeed instead); it then ends in a state with φ.
                let sat = self.sat(e);
                let (front, ends) = (self.front(), self.ends());
                let target: Bits = (0..self.n())
                    .map(|s| if front[s] { self.high } else { ends[s] && sat[s] })
                    .collect();
                Ok(self.until(&vec![true; self.n()], &target))
            }
        }
    }

    /// `R =? [F target]`: expected seconds until `target` within the cycle (infinite
    /// where it is not reached with probability 1).
    pub fn expected_time(&self, target: &StateExpr) -> Values {
        self.expected_time_bounded(target).values
    }

    /// [`Exact::expected_time`] with its (relative) errors.
    pub fn expected_time_bounded(&self, target: &StateExpr) -> Bounded {
        let mut t = self.sat(target);
        if !self.high {
            t.iter_mut().zip(self.front()).for_each(|(x, f)| *x |= f);
        }
        let all = vec![true; self.n()];
        let tick = self.aut.tick_s();
        let (mut out, mut err) = ([0.0; 3], [0.0; 3]);
        for (k, opt) in OPTS.into_iter().enumerate() {
            // Where the target is reached with probability 1: under some scheduler for
            // the minimum, under every one for the maximum, under the uniform one.
            let sure = match opt {
                Opt::Min => self.prob1_exists(&all, &t),
                Opt::Max => self.prob1_all(&all, &t),
                Opt::Uniform => self.prob1_uniform(&all, &t),
            };
            let fixed: Vec<Option<f64>> = (0..self.n())
                .map(|s| {
                    if t[s] {
                        Some(0.0)
                    } else if !sure[s] {
                        Some(f64::INFINITY)
                    } else {
                        None
                    }
                })
                .collect();
            let (v, e) = self.iterate(&fixed, opt, true);
            (out[k], err[k]) = (v * tick, e);
        }
        bounded(out, err)
    }

    fn next(&self, sat: &Bits) -> Values {
        let sp = self.space;
        let cs = self.choices(0);
        if cs.is_empty() {
            let v = if sat.first().copied().unwrap_or(false) { 1.0 } else { 0.0 };
            return Values { min: v, max: v, random: v };
        }
        let k = cs.len() as f64;
        let (mut min, mut max, mut sum) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
        for c in cs {
            let x: f64 = sp
                .branches(c)
                .map(|b| {
                    let (t, p) = sp.branch(b);
                    if sat[t] { p } else { 0.0 }
                })
                .sum();
            min = min.min(x);
            max = max.max(x);
            sum += x / k;
        }
        Values { min, max, random: sum }
    }

    /// `left U right`, unbounded.
    fn until(&self, left: &Bits, right: &Bits) -> Bounded {
        let (mut out, mut err) = ([0.0; 3], [0.0; 3]);
        for (k, opt) in OPTS.into_iter().enumerate() {
            let (zero, one) = match opt {
                Opt::Min => (self.prob0_exists(left, right), self.prob1_all(left, right)),
                Opt::Max => (self.prob0_all(left, right), self.prob1_exists(left, right)),
                Opt::Uniform => (self.prob0_all(left, right), self.prob1_uniform(left, right)),
            };
            let fixed: Vec<Option<f64>> = (0..self.n())
                .map(|s| {
                    if one[s] {
                        Some(1.0)
                    } else if zero[s] {
                        Some(0.0)
                    } else {
                        None
                    }
                })
                .collect();
            (out[k], err[k]) = self.iterate(&fixed, opt, false);
        }
        bounded(out, err)
    }

    /// Whether state `s` continues a `left U right` path: not yet decided, with choices.
    fn open(&self, left: &Bits, right: &Bits, s: usize) -> bool {
        !right[s] && left[s] && !self.choices(s).is_empty()
    }

    /// The least set holding every state where `seed` holds and every state that
    /// continues a `left U right` path ([`Exact::open`]) for which `enters(s, set)`
    /// holds, the set so far given: the backward fixed point of every graph analysis
    /// below. Computed component by component, successors' components first (as
    /// [`StateSpace::components`] lists them), a cyclic component swept until nothing
    /// is added; no predecessor lists needed.
    fn backward(
        &self,
        left: &Bits,
        right: &Bits,
        seed: impl Fn(usize) -> bool,
        enters: impl Fn(usize, &Bits) -> bool,
    ) -> Bits {
        let mut set = vec![false; self.n()];
        for comp in self.space.components() {
            loop {
                let mut added = false;
                for &s in comp {
                    let s = s as usize;
                    if set[s] {
                        continue;
                    }
                    if seed(s) || self.open(left, right, s) && enters(s, &set) {
                        set[s] = true;
                        added = true;
                    }
                }
                if !added || comp.len() == 1 {
                    break;
                }
            }
        }
        set
    }

    /// Whether some choice of `s` has a branch into `set`.
    fn some_choice_may_enter(&self, s: usize, set: &Bits) -> bool {
        let sp = self.space;
        self.choices(s).any(|c| sp.branches(c).any(|b| set[sp.branch(b).0]))
    }

    /// Whether every choice of `s` has a branch into `set`.
    fn every_choice_may_enter(&self, s: usize, set: &Bits) -> bool {
        let sp = self.space;
        self.choices(s).all(|c| sp.branches(c).any(|b| set[sp.branch(b).0]))
    }

    /// States from which `right` is reached through `left` with positive probability
    /// under some scheduler (the complement: probability 0 under every scheduler).
    fn reach_some(&self, left: &Bits, right: &Bits) -> Bits {
        self.backward(left, right, |s| right[s], |s, set| self.some_choice_may_enter(s, set))
    }

    /// Probability 0 under every scheduler.
    fn prob0_all(&self, left: &Bits, right: &Bits) -> Bits {
        self.reach_some(left, right).iter().map(|&x| !x).collect()
    }

    /// Probability 0 under some scheduler: the complement of the least set containing
    /// `right` and every open state all of whose choices have a branch into the set.
    fn prob0_exists(&self, left: &Bits, right: &Bits) -> Bits {
        let pos =
            self.backward(left, right, |s| right[s], |s, set| self.every_choice_may_enter(s, set));
        pos.iter().map(|&x| !x).collect()
    }

    /// The states that cannot reach `zero` with positive probability through open
    /// states under any scheduler: the complement of the least set containing `zero`
    /// and every open state with a choice that may enter the set.
    fn never_reach(&self, left: &Bits, right: &Bits, zero: &Bits) -> Bits {
        let bad =
            self.backward(left, right, |s| zero[s], |s, set| self.some_choice_may_enter(s, set));
        bad.iter().map(|&x| !x).collect()
    }

    /// Probability 1 under every scheduler: no scheduler can reach, with positive
    /// probability and before `right`, a state from which some scheduler avoids `right`
    /// for sure (a minimising memoryless scheduler that misses `right` with positive
    /// probability ends, with positive probability, among such states).
    fn prob1_all(&self, left: &Bits, right: &Bits) -> Bits {
        let zero = self.prob0_exists(left, right);
        // Reach `zero` through open states.
        self.never_reach(left, right, &zero)
    }

    /// Probability 1 under the uniform scheduler: the chain cannot reach a state of
    /// probability 0 before `right`.
    fn prob1_uniform(&self, left: &Bits, right: &Bits) -> Bits {
        // Under the uniform scheduler every choice has positive probability, so the
        // probability-0 states are those that cannot reach `right` at all.
        let zero = self.prob0_all(left, right);
        self.never_reach(left, right, &zero)
    }

    /// Probability 1 under some scheduler: the greatest set `u` such that from each of
    /// its states some scheduler staying in `u` reaches `right` (nested fixed point:
    /// each round the least set reaching `right` by choices whose branches all stay in
    /// `u` and one of which is in the set).
    fn prob1_exists(&self, left: &Bits, right: &Bits) -> Bits {
        let sp = self.space;
        let mut u = vec![true; self.n()];
        loop {
            let stays = |s: usize, r: &Bits| {
                u[s] && self.choices(s).any(|c| {
                    let mut any = false;
                    for b in sp.branches(c) {
                        let t = sp.branch(b).0;
                        if !u[t] {
                            return false;
                        }
                        any |= r[t];
                    }
                    any
                })
            };
            let r = self.backward(left, right, |s| right[s], stays);
            if r == u {
                return u;
            }
            u = r;
        }
    }

    /// Value iteration with proved bounds ([`interval::solve`]): `fixed` states keep
    /// their value, the others take the `opt` over their choices of (ticks, if
    /// `reward`) plus the expected successor value, component by component in reverse
    /// topological order, the lower bound from 0. The initial state's lower bound (the
    /// value reported) and its error (relative for times, absolute for probabilities).
    fn iterate(&self, fixed: &[Option<f64>], opt: Opt, reward: bool) -> (f64, f64) {
        let sp = self.space;
        let (scale, top) =
            if reward { (Scale::Relative, f64::INFINITY) } else { (Scale::Absolute, 1.0) };
        let problem = Problem { scale, tolerance: 1e-12, max_sweeps: 1_000_000, slack: SLACK, top };
        let acyclic = |comp: &[u32]| {
            let s = comp[0] as usize;
            comp.len() == 1 && !self.choices(s).any(|c| sp.branches(c).any(|b| sp.branch(b).0 == s))
        };
        let update = |s: usize, v: &[f64]| {
            let cs = self.choices(s);
            let k = cs.len() as f64;
            let mut acc = match opt {
                Opt::Min => f64::INFINITY,
                Opt::Max => f64::NEG_INFINITY,
                Opt::Uniform => 0.0,
            };
            for c in cs {
                let mut x = if reward { sp.reward(s, c) } else { 0.0 };
                for b in sp.branches(c) {
                    let (t, p) = sp.branch(b);
                    x += p * v[t];
                }
                acc = match opt {
                    Opt::Min => acc.min(x),
                    Opt::Max => acc.max(x),
                    Opt::Uniform => acc + x / k,
                };
            }
            if acc.is_nan() { 0.0 } else { acc }
        };
        let b = interval::solve(sp.components(), acyclic, fixed, &problem, update);
        (b.lower[0], interval::error(b.lower[0], b.upper[0], scale))
    }

    /// `left U<=bound right`, the bound in ticks of time.
    fn bounded_until(&self, left: &Bits, right: &Bits, bound: u64) -> Result<Values, ExactError> {
        let sp = self.space;
        let n = self.n();
        // Steps of time are at most the largest dt; keep that many budgets back.
        let mut max_dt = 1u64;
        for s in 0..n {
            for c in self.choices(s) {
                max_dt = max_dt.max(sp.reward(s, c) as u64);
            }
        }
        let window = max_dt.min(bound) + 1;
        let entries = window.saturating_mul(n as u64) * 3;
        if entries > MAX_BOUNDED_ENTRIES {
            return Err(ExactError::TooLarge { entries });
        }
        let order = self.zero_time_order();
        let w = window as usize;
        // ring[b % w][s] for each optimisation.
        let mut ring: Vec<Vec<[f64; 3]>> = vec![vec![[0.0; 3]; n]; w];
        for b in 0..=bound {
            let cur = (b % window) as usize;
            for &s in &order {
                let s = s as usize;
                let val = if right[s] {
                    [1.0; 3]
                } else if !left[s] || self.choices(s).is_empty() {
                    [0.0; 3]
                } else {
                    let cs = self.choices(s);
                    let k = cs.len() as f64;
                    let mut acc = [f64::INFINITY, f64::NEG_INFINITY, 0.0];
                    for c in cs {
                        let dt = sp.reward(s, c) as u64;
                        let mut x = [0.0; 3];
                        if dt <= b {
                            let row = &ring[((b - dt) % window) as usize];
                            for br in sp.branches(c) {
                                let (t, p) = sp.branch(br);
                                // A zero-time successor is already solved for budget b
                                // (topological order), a timed one for budget b - dt.
                                for j in 0..3 {
                                    x[j] += p * row[t][j];
                                }
                            }
                        }
                        acc[0] = acc[0].min(x[0]);
                        acc[1] = acc[1].max(x[1]);
                        acc[2] += x[2] / k;
                    }
                    acc
                };
                ring[cur][s] = val;
            }
        }
        let last = ring[(bound % window) as usize][0];
        Ok(Values { min: last[0], max: last[1], random: last[2] })
    }

    /// The states in an order where every zero-time successor (over `assign`, `home`
    /// and `recover`) comes first: a depth-first post-order of the zero-time graph,
    /// which is acyclic (each such action makes a robot busy until time passes).
    fn zero_time_order(&self) -> Vec<u32> {
        let sp = self.space;
        let n = self.n();
        let mut seen = vec![false; n];
        let mut order = Vec::with_capacity(n);
        let mut stack: Vec<(usize, usize)> = Vec::new();
        let zero_succ = |s: usize, i: usize| -> Option<usize> {
            // The i-th zero-time successor of s, if any.
            self.choices(s)
                .filter(|&c| sp.choice_action(c) != 0)
                .flat_map(|c| sp.branches(c))
                .nth(i)
                .map(|b| sp.branch(b).0)
        };
        for root in 0..n {
            if seen[root] {
                continue;
            }
            seen[root] = true;
            stack.push((root, 0));
            while let Some(&mut (s, ref mut i)) = stack.last_mut() {
                match zero_succ(s, *i) {
                    Some(t) => {
                        *i += 1;
                        if !seen[t] {
                            seen[t] = true;
                            stack.push((t, 0));
                        }
                    }
                    None => {
                        order.push(s as u32);
                        stack.pop();
                    }
                }
            }
        }
        order
    }
}
