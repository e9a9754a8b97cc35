//! Properties evaluated on states and on simulated paths.
//!
//! [`StateExpr`] mirrors the atoms of the property language (labels with robot and task
//! indices). [`PathFormula`] is a path property checked on one simulated cycle.
//!
//! # Paths of one cycle
//! A property speaks of one cycle (docs/SEMANTICS.md). A simulated path is
//! `s0 s1 … sn`, where `sn` is `cycle_completed`, a deadlock, or the state where the
//! path was cut off. Time `t(si)` is the ticks elapsed on reaching `si`. A path that
//! ended (completed or deadlocked) is read as `s0 … sn sn sn …`: the last state repeats
//! for ever, as in the PRISM model, where `cycle_completed` is absorbing and Storm adds a
//! self-loop to a deadlock. Then, on a path that ended:
//! - `X φ`: `φ(s1)` (`φ(s0)` if `n = 0`);
//! - `φ U ψ` and `F ψ = true U ψ`: some `si` has `ψ`, every earlier one `φ`;
//! - `F<=T ψ`, `φ U<=T ψ`: the same over states with `t(si) <= T`, where `T` is in
//!   **ticks of time** (not steps, unlike PRISM's discrete-time bounds);
//! - `G φ`, `G<=T φ`: every `si` (with `t(si) <= T`) has `φ`;
//! - `G F φ` and `F G φ`: `φ(sn)`, the state the cycle ends in (`G F cycle_completed`:
//!   the cycle completes).
//!
//! A path cut off before the formula is decided is *undecided*.

use crate::model::automaton::{Action, Automaton, State};
use crate::model::spec::LocalLoc;
use crate::sim::{Observer, PathEnd, PathResult};

/// A state formula over the labels of SEMANTICS.md.
#[derive(Clone, Debug, PartialEq)]
pub enum StateExpr {
    True,
    False,
    CycleCompleted,
    Collision,
    Deadlock,
    /// Task `t` is done.
    Done(usize),
    /// Robot `r` is broken, returning or repairing.
    Interrupted(usize),
    Idle(usize),
    /// Moving, working, returning or repairing.
    Busy(usize),
    /// Robot `r` is at local location `loc` (0 = home).
    At(usize, LocalLoc),
    Not(Box<StateExpr>),
    And(Box<StateExpr>, Box<StateExpr>),
    Or(Box<StateExpr>, Box<StateExpr>),
}

impl StateExpr {
    /// Whether `self` holds in `s`. Atoms naming a robot or task the cell does not have
    /// are false.
    pub fn eval(&self, aut: &Automaton, s: &State) -> bool {
        match self {
            StateExpr::True => true,
            StateExpr::False => false,
            StateExpr::CycleCompleted => aut.cycle_completed(s),
            StateExpr::Collision => aut.collision(s),
            StateExpr::Deadlock => aut.is_deadlock(s),
            StateExpr::Done(t) => aut.label_done(s, *t),
            StateExpr::Interrupted(r) => aut.label_interrupted(s, *r),
            StateExpr::Idle(r) => aut.label_idle(s, *r),
            StateExpr::Busy(r) => aut.label_busy(s, *r),
            StateExpr::At(r, l) => aut.label_at(s, *r, *l),
            StateExpr::Not(e) => !e.eval(aut, s),
            StateExpr::And(a, b) => a.eval(aut, s) && b.eval(aut, s),
            StateExpr::Or(a, b) => a.eval(aut, s) || b.eval(aut, s),
        }
    }

    pub fn and(self, other: StateExpr) -> StateExpr {
        StateExpr::And(Box::new(self), Box::new(other))
    }

    pub fn or(self, other: StateExpr) -> StateExpr {
        StateExpr::Or(Box::new(self), Box::new(other))
    }
}

impl std::ops::Not for StateExpr {
    type Output = StateExpr;
    fn not(self) -> StateExpr {
        StateExpr::Not(Box::new(self))
    }
}

/// A path property (see the module documentation for its meaning on one cycle).
#[derive(Clone, Debug, PartialEq)]
pub enum PathFormula {
    Next(StateExpr),
    /// `left U right`, `U<=bound` with a bound in ticks.
    Until {
        left: StateExpr,
        right: StateExpr,
        bound: Option<u64>,
    },
    /// `G expr`, `G<=bound` with a bound in ticks.
    Globally {
        expr: StateExpr,
        bound: Option<u64>,
    },
    GloballyEventually(StateExpr),
    EventuallyGlobally(StateExpr),
}

impl PathFormula {
    /// `F e`.
    pub fn eventually(e: StateExpr) -> PathFormula {
        PathFormula::Until { left: StateExpr::True, right: e, bound: None }
    }

    /// `F<=ticks e`.
    pub fn eventually_within(e: StateExpr, ticks: u64) -> PathFormula {
        PathFormula::Until { left: StateExpr::True, right: e, bound: Some(ticks) }
    }

    /// `G e`.
    pub fn globally(e: StateExpr) -> PathFormula {
        PathFormula::Globally { expr: e, bound: None }
    }
}

/// Checks a [`PathFormula`] on a path as it is simulated; stops the path as soon as the
/// verdict is known.
pub struct PathChecker<'a> {
    aut: &'a Automaton,
    formula: &'a PathFormula,
    verdict: Option<bool>,
    steps: u64,
    /// The operand in the last state seen.
    last: bool,
    first: Option<bool>,
}

impl<'a> PathChecker<'a> {
    pub fn new(aut: &'a Automaton, formula: &'a PathFormula) -> PathChecker<'a> {
        PathChecker { aut, formula, verdict: None, steps: 0, last: false, first: None }
    }

    fn see(&mut self, s: &State, ticks: u64) -> bool {
        let aut = self.aut;
        match self.formula {
            PathFormula::Next(e) => {
                let v = e.eval(aut, s);
                if self.steps == 0 {
                    self.first = Some(v);
                } else {
                    self.verdict = Some(v);
                }
            }
            PathFormula::Until { left, right, bound } => {
                if bound.is_some_and(|b| ticks > b) {
                    self.verdict = Some(false);
                } else if right.eval(aut, s) {
                    self.verdict = Some(true);
                } else if !left.eval(aut, s) {
                    self.verdict = Some(false);
                }
            }
            PathFormula::Globally { expr, bound } => {
                if bound.is_some_and(|b| ticks > b) {
                    self.verdict = Some(true);
                } else if !expr.eval(aut, s) {
                    self.verdict = Some(false);
                }
            }
            PathFormula::GloballyEventually(e) | PathFormula::EventuallyGlobally(e) => {
                self.last = e.eval(aut, s);
            }
        }
        self.steps += 1;
        self.verdict.is_none()
    }

    /// The verdict on a path that ended as `r` (`None`: undecided).
    pub fn finish(&self, r: &PathResult) -> Option<bool> {
        if self.verdict.is_some() {
            return self.verdict;
        }
        let ended = matches!(r.end, PathEnd::Completed | PathEnd::Deadlock);
        if !ended {
            return None;
        }
        Some(match self.formula {
            // The path ended in its first state: the next state is that state again.
            PathFormula::Next(_) => self.first.unwrap_or(false),
            PathFormula::Until { .. } => false,
            PathFormula::Globally { .. } => true,
            // The last state repeats for ever.
            PathFormula::GloballyEventually(_) | PathFormula::EventuallyGlobally(_) => self.last,
        })
    }
}

impl Observer for PathChecker<'_> {
    fn start(&mut self, s: &State) -> bool {
        self.verdict = None;
        self.steps = 0;
        self.first = None;
        self.see(s, 0)
    }
    fn step(&mut self, _: Action, s: &State, ticks: u64) -> bool {
        self.see(s, ticks)
    }
}

/// Measures the reward of `R=? [F target]`: the ticks until the first `target` state.
pub struct RewardChecker<'a> {
    aut: &'a Automaton,
    target: &'a StateExpr,
    reached: Option<u64>,
}

impl<'a> RewardChecker<'a> {
    pub fn new(aut: &'a Automaton, target: &'a StateExpr) -> RewardChecker<'a> {
        RewardChecker { aut, target, reached: None }
    }

    /// Ticks until `target` on a path that ended as `r`: infinite (`u64::MAX`) if the
    /// path completed or deadlocked without reaching it, `None` if it was cut off first.
    pub fn finish(&self, r: &PathResult) -> Option<u64> {
        match (self.reached, r.end) {
            (Some(t), _) => Some(t),
            (None, PathEnd::Completed | PathEnd::Deadlock) => Some(u64::MAX),
            _ => None,
        }
    }
}

impl Observer for RewardChecker<'_> {
    fn start(&mut self, s: &State) -> bool {
        self.reached = self.target.eval(self.aut, s).then_some(0);
        self.reached.is_none()
    }
    fn step(&mut self, _: Action, s: &State, ticks: u64) -> bool {
        if self.target.eval(self.aut, s) {
            self.reached = Some(ticks);
        }
        self.reached.is_none()
    }
}
