//! The re-planning policy for stochastic cells too large for exact exploration: follow
//! the deterministic optimum (interruptions switched off) and, whenever the state is
//! one the current plan did not foresee (an interruption happened), search again from
//! there with a small budget. Plans are cached by packed state, so a state met again
//! (on this path or a later one) reuses its plan.
//!
//! Plans are computed with a budget in expanded states, never wall time, so a policy
//! is a deterministic function of the state and simulation stays reproducible.

use crate::model::automaton::{Action, Automaton, State};
use crate::plan::search::{SearchOptions, search_from};
use crate::sim::{PathRng, Scheduler};
use std::collections::HashMap;
use std::sync::Arc;

/// A [`Scheduler`] that re-plans the deterministic optimum after every interruption.
#[derive(Clone)]
pub struct Replanner {
    /// The cell with every interruption probability set to 0.
    det: Arc<Automaton>,
    /// Expanded states allowed per re-plan.
    budget: u64,
    /// Packed state -> action id to take there.
    plan: HashMap<Vec<u8>, u32>,
    replans: u64,
    key: Vec<u8>,
}

impl Replanner {
    /// A re-planner for cells of `aut`'s spec, with `budget` expanded states per plan.
    pub fn new(aut: &Automaton, budget: u64) -> Replanner {
        let det = aut.with_interrupt(0.0);
        Replanner { det: Arc::new(det), budget, plan: HashMap::new(), replans: 0, key: Vec::new() }
    }

    /// How many searches this scheduler (this clone) ran.
    pub fn replans(&self) -> u64 {
        self.replans
    }

    /// Plan from `s` and remember the action of every state along the plan.
    fn plan_from(&mut self, s: &State) {
        self.replans += 1;
        let opts = SearchOptions {
            time_limit: None,
            max_expansions: Some(self.budget),
            dive_every: 256,
            // Many small plans: the local search would cost more than it buys.
            improve: false,
            ..Default::default()
        };
        let Ok(r) = search_from(&self.det, s, &opts) else { return };
        let mut t = s.clone();
        let mut rng = crate::sim::seeded_rng(0);
        for a in r.actions {
            let k = self.det.key(&t);
            let Some(id) = self.det.action_id(a) else { return };
            self.plan.entry(k).or_insert(id);
            self.det.step(&mut t, a, &mut rng);
        }
    }
}

impl Scheduler for Replanner {
    fn choose(&mut self, state: &State, allowed: &[Action], _: &mut PathRng) -> usize {
        self.key.resize(self.det.key_len(), 0);
        self.det.pack(state, &mut self.key);
        if !self.plan.contains_key(&self.key) {
            self.plan_from(state);
        }
        let id = self.plan.get(&self.key).copied();
        id.and_then(|id| allowed.iter().position(|&a| self.det.action_id(a) == Some(id)))
            .unwrap_or_else(|| {
                // No plan (the search found none): prefer anything but waiting forever.
                allowed.iter().position(|a| !matches!(a, Action::Home { .. })).unwrap_or(0)
            })
    }
}
