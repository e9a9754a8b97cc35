//! Sound bounds on the optimum of a cell whose MDP is too large to explore whole: an
//! interval `[lower, upper]` that provably contains the least expected cycle time over
//! all schedulers.
//!
//! The exploration is partial and guided. A first pass follows a *guide* scheduler (the
//! greedy one, say) from the initial state, most probable states first, and expands each
//! state it reaches with all its choices, until the states found (those expanded and
//! their successors) reach the budget. A second pass builds that part as an ordinary
//! [`StateSpace`] ([`super::explore::explore_within`]): the expanded states with all
//! their choices, and the states beyond them as the *frontier*, without choices.
//!
//! The frontier is then valued twice, and the explored part solved for the least
//! expected time each time ([`super::explore::StateSpace::min_expected_time_with`]):
//! - with an admissible lower bound of the time left in each frontier state (the
//!   caller's, e.g. the schedulers' relaxation bound): since the Bellman operator is
//!   monotone, the least expected time of the initial state in that model is at most the
//!   true one, and value iteration from below stays under it;
//! - with the exact expected time of the [`Fallback`] schedule from each frontier state:
//!   switching to it at the frontier is a scheduler of the cell, so the optimum is at
//!   most that model's value, of which interval iteration proves an upper bound.
//!
//! How tight the interval is depends on how much probability the explored part holds:
//! the guide's most likely states are explored, so the upper bound is close to the
//! guide's own expected time; the lower bound is as good as the lower-bound function
//! wherever a different choice leaves the explored part.

use super::explore::{ExploreError, ExploreOptions, KeySet, StateSpace, bit, explore_within, set};
use super::fallback::Fallback;
use crate::model::automaton::{Action, Automaton, Outcomes, State};
use rayon::prelude::*;
use std::time::Instant;

/// The interval on the optimum and what it took.
#[derive(Clone, Debug)]
pub struct OptimalInterval {
    /// A lower bound on the least expected cycle time over all schedulers, ticks.
    pub lower: f64,
    /// An upper bound on it, ticks (infinite when none was proved).
    pub upper: f64,
    /// States of the explored part (expanded and frontier).
    pub states: u64,
    /// States valued by bounds (the frontier).
    pub frontier: u64,
    /// Frontier states where the fallback schedule may get stuck (valued infinite).
    pub fallback_stuck: u64,
    /// Transitions of the explored part.
    pub transitions: u64,
    /// Seconds: the guided pass, the build of the explored part, the frontier's
    /// values, and the two solutions.
    pub seconds: f64,
    /// Bytes of the explored part's arrays at the end.
    pub bytes: u64,
    pub tick_s: f64,
}

/// How much less likely than the guide's choice another choice is taken to be, when
/// ordering the states to expand: the guide's states come first, then the other
/// choices near the most likely ones (which is what raises the lower bound).
const DEVIATION: f64 = 1e-3;

fn weight(guided: bool) -> f64 {
    if guided { 1.0 } else { DEVIATION }
}

/// The first pass: the states to expand, found by following `guide` most probable
/// first until `max_states` states are known. Returns the known keys and which of them
/// are to be expanded.
fn guided(
    aut: &Automaton,
    max_states: usize,
    guide: &mut dyn FnMut(&State, &[Action]) -> usize,
) -> Result<(KeySet, Vec<u64>), ExploreError> {
    let len = aut.key_len();
    let mut known = KeySet::new(len);
    let mut expand: Vec<u64> = Vec::new();
    let mut key = vec![0u8; len];
    let mut state = aut.initial();
    aut.pack(&state, &mut key);
    known.intern_within(&key, usize::MAX)?;
    // Probabilities are non-negative, so their bits order as the numbers do.
    let mut heap = std::collections::BinaryHeap::new();
    heap.push((1f64.to_bits(), 0u32));
    let (mut actions, mut outcomes, mut succ) = (Vec::new(), Outcomes::new(), aut.initial());
    while let Some((p, i)) = heap.pop() {
        if known.n() >= max_states {
            break;
        }
        if expand.len() * 64 <= i as usize {
            expand.resize(i as usize / 64 + 1, 0);
        }
        if bit(&expand, i as usize) {
            continue;
        }
        set(&mut expand, i as usize);
        aut.unpack(known.get(i), &mut state);
        if aut.cycle_completed(&state) {
            continue;
        }
        aut.allowed(&state, &mut actions);
        if actions.is_empty() {
            continue;
        }
        let chosen = if actions.len() > 1 { guide(&state, &actions) } else { 0 };
        let p = f64::from_bits(p);
        for (k, &a) in actions.iter().enumerate() {
            if a == Action::Advance {
                aut.advance_outcomes(&state, &mut outcomes)
                    .map_err(|e| ExploreError::TooManyBranches { arriving: e.arriving })?;
                for (s, q) in outcomes.iter() {
                    aut.pack(s, &mut key);
                    let (j, new) = known.intern_within(&key, usize::MAX)?;
                    if k == chosen || new {
                        heap.push(((p * q * weight(k == chosen)).to_bits(), j));
                    }
                }
            } else {
                succ.clone_from(&state);
                aut.apply(&mut succ, a);
                aut.pack(&succ, &mut key);
                let (j, new) = known.intern_within(&key, usize::MAX)?;
                if k == chosen || new {
                    heap.push(((p * weight(k == chosen)).to_bits(), j));
                }
            }
        }
    }
    expand.resize(known.n().div_ceil(64), 0);
    Ok((known, expand))
}

/// The interval on the least expected cycle time of `aut` over all schedulers, from at
/// most about `max_states` explored states (see the module documentation): `guide`
/// chooses which states are explored, `lower_bound` must never exceed the least
/// expected ticks from a state to `cycle_completed`. The explored part comes back beside
/// it, for the properties' bounds ([`super::exact::Exact::bounding`]).
pub fn optimal_interval(
    aut: &Automaton,
    max_states: usize,
    guide: &mut dyn FnMut(&State, &[Action]) -> usize,
    lower_bound: &(dyn Fn(&State) -> f64 + Sync),
) -> Result<(OptimalInterval, StateSpace), ExploreError> {
    let start = Instant::now();
    let (known, expand) = guided(aut, max_states, guide)?;
    let opts = ExploreOptions { max_states: known.n() + 1 };
    let accept = |key: &[u8]| known.find(key).is_some_and(|i| bit(&expand, i as usize));
    let space = explore_within(aut, &opts, &accept)?;
    drop((known, expand));
    let n = space.n_states();
    let frontier: Vec<u32> = (0..n).filter(|&s| space.is_frontier(s)).map(|s| s as u32).collect();
    // The frontier's two values, in parallel chunks (each with its own fallback memo).
    let pairs: Vec<(f64, f64)> = frontier
        .par_chunks(4096)
        .flat_map_iter(|chunk| {
            let mut fb = Fallback::new(aut);
            chunk
                .iter()
                .map(|&s| match space.state(aut, s as usize) {
                    Some(st) => (lower_bound(&st), fb.value(&st)),
                    None => (0.0, f64::INFINITY),
                })
                .collect::<Vec<_>>()
        })
        .collect();
    let mut low = vec![f64::NAN; n];
    let mut high = vec![f64::NAN; n];
    let mut stuck = 0u64;
    for (&s, &(l, h)) in frontier.iter().zip(&pairs) {
        low[s as usize] = l;
        high[s as usize] = h;
        stuck += u64::from(h.is_infinite());
    }
    drop(pairs);
    let lower = space.min_expected_time_with(&low);
    drop(low);
    let upper = space.min_expected_time_with(&high);
    let upper_ticks = upper.upper.first().copied().unwrap_or(f64::INFINITY);
    let iv = OptimalInterval {
        lower: lower.initial(),
        upper: if upper.converged { upper_ticks } else { f64::INFINITY },
        states: n as u64,
        frontier: frontier.len() as u64,
        fallback_stuck: stuck,
        transitions: space.stats().transitions,
        seconds: start.elapsed().as_secs_f64(),
        bytes: space.bytes() as u64,
        tick_s: space.tick_s(),
    };
    Ok((iv, space))
}
