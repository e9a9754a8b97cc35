//! The greedy scheduler: in every state, the allowed action with the best controller
//! evaluation ([`Evaluator::best`]). Decisions are cached per exact state, so a run of
//! many cycles evaluates each state once.

use super::DecisionCache;
use crate::automaton::{Action, State};
use crate::sched::eval::Evaluator;
use crate::sim::{PathRng, Scheduler};
use std::sync::Arc;

#[derive(Clone)]
pub struct Greedy {
    ev: Arc<Evaluator>,
    memo: DecisionCache,
}

impl Greedy {
    pub fn new(ev: Arc<Evaluator>) -> Greedy {
        Greedy { ev, memo: DecisionCache::new() }
    }
}

impl Scheduler for Greedy {
    fn choose(&mut self, state: &State, allowed: &[Action], _: &mut PathRng) -> usize {
        let aut = self.ev.automaton();
        match self.memo.lookup(aut, state, allowed) {
            Ok(i) => i,
            Err(key) => {
                let i = self.ev.best(state, allowed);
                self.memo.remember(aut, key, allowed[i]);
                i
            }
        }
    }
}
