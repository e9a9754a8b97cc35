//! Schedules followed greedily from a state, for the search's incumbent: the seeds at
//! the start and the dives from expanded states. Each action taken or tried counts a
//! step of the [`Budget`].

use super::bound::Bound;
use crate::model::automaton::{Action, Automaton, State};
use crate::plan::budget::{Budget, take};
use crate::sched::eval::Evaluator;

/// Follow `pick` (`None`: give up) from `start` until `cycle_completed`; the actions
/// and ticks. `None` if it gives up, runs into a deadlock, does not finish within
/// `max_actions`, or would take more than `cap` steps or the budget's rest. `pick`
/// gets the steps it may take and returns its choice and the steps it took (each
/// action taken counts one more).
fn follow(
    aut: &Automaton,
    start: &State,
    max_actions: usize,
    budget: &mut Budget,
    cap: u64,
    mut pick: impl FnMut(&State, &[Action], u64) -> (Option<Action>, u64),
) -> Option<(Vec<Action>, u64)> {
    let mut s = start.clone();
    let mut acts = Vec::new();
    let mut path = Vec::new();
    let mut g = 0u64;
    let mut used = 0u64;
    for _ in 0..max_actions {
        if aut.cycle_completed(&s) {
            return Some((path, g));
        }
        aut.allowed(&s, &mut acts);
        let allowance = cap.saturating_sub(used).min(budget.left());
        let (a, n) = pick(&s, &acts, allowance);
        used = used.saturating_add(n + 1);
        if !budget.spend(n + 1) || used > cap {
            return None;
        }
        let a = a?;
        g += take(aut, &mut s, a);
        path.push(a);
    }
    None
}

/// A greedy schedule from `start`: per instant, take the assign with the least
/// `g + bound` (then recover, then advance, then home, the least `g + bound` first).
/// `None` if it runs into a deadlock, does not finish within `max_actions` or runs
/// out of budget (each action tried counts a step).
pub(super) fn greedy(
    aut: &Automaton,
    bound: &Bound,
    start: &State,
    max_actions: usize,
    budget: &mut Budget,
    cap: u64,
) -> Option<(Vec<Action>, u64)> {
    let mut buf = Vec::new();
    let mut t = start.clone();
    let rank = |a: &Action| match a {
        Action::Assign { .. } => 0,
        Action::Recover { .. } => 1,
        Action::Advance => 2,
        Action::Home { .. } => 3,
    };
    follow(aut, start, max_actions, budget, cap, |s, acts, _| {
        let Some(best_rank) = acts.iter().map(rank).min() else { return (None, 0) };
        let mut best: Option<(u64, Action)> = None;
        let mut n = 0;
        for &a in acts.iter().filter(|a| rank(a) == best_rank) {
            t.clone_from(s);
            let dt = take(aut, &mut t, a);
            n += 1;
            let f = dt + bound.eval(aut, &t, &mut buf);
            if best.is_none_or(|(bf, _)| f < bf) {
                best = Some((f, a));
            }
        }
        (best.map(|b| b.1), n)
    })
}

/// The schedule that the controller evaluation's greedy policy follows from `start`:
/// at each step the allowed action with the least estimated remaining time (every
/// action of its rollouts counts a step).
pub(super) fn rollout_schedule(
    aut: &Automaton,
    ev: &Evaluator,
    start: &State,
    max_actions: usize,
    budget: &mut Budget,
    cap: u64,
) -> Option<(Vec<Action>, u64)> {
    follow(aut, start, max_actions, budget, cap, |s, acts, left| {
        if acts.is_empty() {
            return (None, 0);
        }
        let (i, n) = ev.best_within(s, acts, left);
        (i.map(|i| acts[i]), n)
    })
}
