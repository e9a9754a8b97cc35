//! The greedy scheduler: in every state, the allowed action with the best controller
//! evaluation ([`Evaluator::best`]). Decisions are cached per exact state, so a run of
//! many cycles evaluates each state once, and the rollouts share a [`RolloutMemo`]: the
//! rollouts of one decision and of the next mostly meet, so most end after a few steps.
//! A decision spends at most [`DECISION_STEPS`] rollout steps ([`Evaluator::best_budget`],
//! [`Evaluator::scaled`] to the cell):
//! on cells of tens of tasks this never binds; on hundreds it keeps a decision within
//! milliseconds.

use super::cache::DecisionCache;
use crate::model::automaton::{Action, State};
use crate::sched::eval::{DECISION_STEPS, Evaluator, RolloutMemo};
use crate::sim::{PathRng, Scheduler};
use std::sync::Arc;

#[derive(Clone)]
pub struct Greedy {
    ev: Arc<Evaluator>,
    memo: DecisionCache,
    rollouts: RolloutMemo,
    /// Whether decisions are cached (off when each state is asked once).
    cache: bool,
}

impl Greedy {
    pub fn new(ev: Arc<Evaluator>) -> Greedy {
        Greedy { ev, memo: DecisionCache::new(), rollouts: RolloutMemo::default(), cache: true }
    }
}

impl Scheduler for Greedy {
    fn choose(&mut self, state: &State, allowed: &[Action], _: &mut PathRng) -> usize {
        let aut = self.ev.automaton();
        let budget = self.ev.scaled(DECISION_STEPS);
        if !self.cache {
            return self.ev.best_budget(state, allowed, &mut self.rollouts, budget);
        }
        match self.memo.lookup(aut, state, allowed) {
            Ok(i) => i,
            Err(key) => {
                let i = self.ev.best_budget(state, allowed, &mut self.rollouts, budget);
                self.memo.remember(aut, key, allowed[i]);
                i
            }
        }
    }

    fn asks_each_state_once(&mut self) {
        self.cache = false;
        self.memo = DecisionCache::new();
    }
}
