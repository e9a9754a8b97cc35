//! The schedulers' shortcuts give the answers of the plain computation: the rollout
//! memo the values of fresh rollouts, the memoised choice the plain choice.

mod common;

use cell_runtime::model::automaton::{Action, Automaton};
use cell_runtime::sched::Evaluator;
use cell_runtime::sched::eval::{DECISION_STEPS, RolloutMemo};
use cell_runtime::sim::path_rng;
use common::*;
use rand::Rng;

/// States of random walks through `aut` (interruptions as the cell has them).
fn walk_states(aut: &Automaton, walks: u64) -> Vec<cell_runtime::model::automaton::State> {
    let mut out = Vec::new();
    let mut allowed: Vec<Action> = Vec::new();
    for w in 0..walks {
        let mut rng = path_rng(7, w);
        let mut s = aut.initial();
        for _ in 0..400 {
            if aut.cycle_completed(&s) {
                break;
            }
            aut.allowed(&s, &mut allowed);
            if allowed.is_empty() {
                break;
            }
            out.push(s.clone());
            let a = allowed[rng.random_range(0..allowed.len())];
            aut.step(&mut s, a, &mut rng);
        }
    }
    out
}

#[test]
fn memoised_rollouts_and_choices_equal_the_plain_ones() {
    for spec in [seed_like(0.0), seed_like(0.2), two_by_eight(0.1), two_tasks()] {
        let aut = Automaton::new(&spec).unwrap();
        let ev = Evaluator::new(&aut);
        let states = walk_states(&aut, 30);
        assert!(states.len() > 50, "{}: the walks must see states", spec.name);
        // One memo across all states, as a scheduler keeps it; a tiny one too, so that
        // a full memo is exercised.
        for cap in [usize::MAX, 64] {
            let mut memo = RolloutMemo::new(cap);
            let mut allowed = Vec::new();
            for s in &states {
                let plain = ev.rollout(s);
                let mut st = s.clone();
                assert_eq!(ev.rollout_memo(&mut st, &mut memo), plain, "{}", spec.name);
                aut.allowed(s, &mut allowed);
                assert_eq!(
                    ev.best_memo(s, &allowed, &mut memo),
                    ev.best(s, &allowed),
                    "{}: the memoised choice differs",
                    spec.name
                );
            }
            assert!(memo.hits > 0, "{}: rollouts should meet", spec.name);
            if cap == usize::MAX {
                assert!(!memo.full, "{}", spec.name);
            }
            assert!(memo.len() <= cap);
        }
    }
}

#[test]
fn the_decision_budget_does_not_bind_on_small_cells() {
    // Every action of every state met gets its rollout: the budgeted choice is the
    // plain one there (the examples' tables do not depend on the budget).
    for spec in [seed_like(0.1), two_by_eight(0.1)] {
        let aut = Automaton::new(&spec).unwrap();
        let ev = Evaluator::new(&aut);
        assert_eq!(ev.scaled(DECISION_STEPS), DECISION_STEPS, "{}", spec.name);
        let mut memo = RolloutMemo::default();
        let (mut allowed, mut vals) = (Vec::new(), Vec::new());
        for s in walk_states(&aut, 20) {
            aut.allowed(&s, &mut allowed);
            ev.values_budget(&s, &allowed, &mut memo, DECISION_STEPS, &mut vals);
            assert_eq!(vals.len(), allowed.len(), "{}", spec.name);
        }
        // A budget of one step evaluates the base rule's choice only.
        let s = aut.initial();
        aut.allowed(&s, &mut allowed);
        let mut fresh = RolloutMemo::default();
        ev.values_budget(&s, &allowed, &mut fresh, 1, &mut vals);
        assert_eq!(vals.len(), 1, "{}", spec.name);
    }
}
