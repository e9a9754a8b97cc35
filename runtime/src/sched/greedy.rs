//! The greedy scheduler: in every state, the allowed action with the best controller
//! evaluation ([`Evaluator::best`]). Decisions are cached per exact state, so a run of
//! many cycles evaluates each state once.

use super::{Map, new_map};
use crate::automaton::{Action, State};
use crate::sched::eval::Evaluator;
use crate::sim::{PathRng, Scheduler};
use std::sync::Arc;

#[derive(Clone)]
pub struct Greedy {
    ev: Arc<Evaluator>,
    memo: Map<Box<[u8]>, u32>,
}

impl Greedy {
    pub fn new(ev: Arc<Evaluator>) -> Greedy {
        Greedy { ev, memo: new_map() }
    }
}

impl Scheduler for Greedy {
    fn choose(&mut self, state: &State, allowed: &[Action], _: &mut PathRng) -> usize {
        let aut = self.ev.automaton();
        let key = aut.key(state).into_boxed_slice();
        if let Some(&id) = self.memo.get(&key) {
            if let Some(i) = allowed.iter().position(|&a| aut.action_id(a) == Some(id)) {
                return i;
            }
        }
        let i = self.ev.best(state, allowed);
        if let Some(id) = aut.action_id(allowed[i]) {
            self.memo.insert(key, id);
        }
        i
    }
}
