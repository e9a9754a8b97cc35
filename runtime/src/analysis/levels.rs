//! The chain of one scheduler explored by *level*, the number of interruptions on the
//! way to a state, up to a level chosen so that what lies beyond is provably negligible.
//!
//! Under a deterministic scheduler the cell is a Markov chain, but with interruptions
//! it is still huge: every interruption shifts the robots' phases against each other,
//! and the underbody cell's greedy chain has far more than 100 M states. Almost all of
//! them lie behind several interruptions, each of probability 1.25 %. So the chain is
//! explored level by level (a 0-1 breadth-first search: an interruption costs one, every
//! other step nothing), each state at the least level it can be reached with, and the
//! deeper levels are explored only while they look like fitting in a small budget; the
//! states found but not expanded are the *frontier*.
//!
//! Every path into the frontier has at least as many interruptions as the least level of
//! a frontier state (more than `K`), so the frontier is reached with probability at most
//! [`TailBound::interruptions_at_least`]`(tasks, that level)`
//! under any scheduler. Valuing each frontier state at 0 and at [`TailBound::ticks_left`]
//! (an upper bound for every scheduler, given [`super::tail::deadlock_free`]) and solving
//! the chain twice brackets the scheduler's expected cycle time; [`choose_level`] picks
//! the least `K` whose bracket is below the error asked for. A chain that reaches no new
//! state past some level is explored whole, and then its values are exact.
//!
//! The first pass asks the scheduler once per state and keeps its choice (a `u16` per
//! state) beside the level; the second builds the [`StateSpace`] with the exploration's
//! own builder, expanding the states the first expanded and taking their recorded
//! choices, so the scheduler, the costly part, is asked once.

use super::explore::{ExploreError, ExploreOptions, KeySet, Policy, StateSpace, build};
use super::tail::TailBound;
use crate::model::automaton::{Action, Automaton, Outcomes, Phase, State};
use std::collections::VecDeque;
use std::time::Instant;

/// How the level-bounded chain was explored.
#[derive(Clone, Debug, Default)]
pub struct Levelled {
    /// Every level up to this one was explored whole (`K`); the frontier's states lie
    /// deeper.
    pub max_level: u32,
    /// States found at each level (their least level), the frontier's among them.
    pub per_level: Vec<u64>,
    /// States found but left unexpanded, all deeper than `max_level`.
    pub frontier: u64,
    /// An upper bound on the probability of reaching the frontier (0 without one).
    pub frontier_probability: f64,
    /// Seconds of the first pass (the scheduler's decisions) and of the build.
    pub decide_seconds: f64,
    pub build_seconds: f64,
}

/// Interruptions on the step from `s` to `t`: the robots broken in `t` that were not.
fn interruptions(s: &State, t: &State) -> u32 {
    s.robots()
        .iter()
        .zip(t.robots())
        .filter(|(a, b)| b.phase == Phase::Broken && a.phase != Phase::Broken)
        .count() as u32
}

/// A lower bound on the cycle time in ticks under any scheduler, cheap and crude (it
/// only picks the level): every task's least work time, shared among the robots, and
/// the longest of them with a tick to get there and one back.
pub fn cycle_floor(aut: &Automaton) -> f64 {
    let spec = aut.spec();
    let mut least = vec![f64::INFINITY; spec.tasks.len()];
    for r in &spec.robots {
        for (k, &t) in r.reach.iter().enumerate() {
            least[t] = least[t].min(r.work_ticks[k] as f64);
        }
    }
    let least: Vec<f64> = least.into_iter().filter(|x| x.is_finite()).collect();
    let load = least.iter().sum::<f64>() / spec.robots.len().max(1) as f64;
    let one = least.iter().fold(0.0f64, |a, &b| a.max(b + 2.0));
    load.max(one)
}

/// The least level `K` such that stopping there leaves at most `rel_error` (relative) on
/// the expected cycle time: the chance of more than `K` interruptions times the bound
/// on the time left from the start, against `lower_ticks`, a lower bound on the cycle
/// time (half the error is asked for, since the frontier's time left can exceed the
/// start's). Capped at 64; 0 without interruptions.
pub fn choose_level(aut: &Automaton, tail: &TailBound, lower_ticks: f64, rel_error: f64) -> u32 {
    let open = aut.n_tasks();
    let start = tail.ticks_left(&aut.initial());
    let target = 0.5 * rel_error * lower_ticks.max(1.0);
    (0..64u32).find(|&k| tail.interruptions_at_least(open, k + 1) * start <= target).unwrap_or(64)
}

/// Explore the chain `policy` induces on `aut`: every level up to `max_level` (`None`:
/// every level, the whole chain), then deeper levels while they look like fitting in
/// `more` states (the growth of the last level taken for the next's; so that a small
/// chain is explored whole, and exactly), at most `opts.max_states` states in all.
pub fn explore_levels(
    aut: &Automaton,
    opts: &ExploreOptions,
    max_level: Option<u32>,
    more: usize,
    policy: Policy,
) -> Result<(StateSpace, Levelled), ExploreError> {
    let t0 = Instant::now();
    let cap = max_level.unwrap_or(u32::MAX);
    let first = decide(aut, opts.max_states, cap, more, policy)?;
    let decide_seconds = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let Decided { known, choice, per_level, expanded, frontier_level } = first;
    let mut key = vec![0u8; aut.key_len()];
    let mut recorded = |s: &State, _: &[Action]| {
        aut.pack(s, &mut key);
        known.find(&key).map_or(0, |i| choice[i as usize] as usize)
    };
    let expand =
        |k: &[u8]| known.find(k).is_some_and(|i| super::explore::bit(&expanded, i as usize));
    let space = build(
        aut,
        &ExploreOptions { max_states: known.n() + 1 },
        Some(&mut recorded),
        frontier_level.is_some().then_some(&expand as &dyn Fn(&[u8]) -> bool),
    )?;
    let frontier_probability = frontier_level
        .map_or(0.0, |l| TailBound::new(aut).interruptions_at_least(aut.n_tasks(), l));
    let frontier = space.stats().frontier;
    Ok((
        space,
        Levelled {
            max_level: frontier_level.map_or(per_level.len().saturating_sub(1) as u32, |l| l - 1),
            frontier,
            per_level,
            frontier_probability,
            decide_seconds,
            build_seconds: t1.elapsed().as_secs_f64(),
        },
    ))
}

/// The first pass: the states found with their least level, which of them were
/// expanded, and the scheduler's choice in each expanded one.
struct Decided {
    known: KeySet,
    choice: Vec<u16>,
    expanded: Vec<u64>,
    /// States found at each level.
    per_level: Vec<u64>,
    /// The least level of a state found but not expanded (`None`: the whole chain).
    frontier_level: Option<u32>,
}

fn decide(
    aut: &Automaton,
    max_states: usize,
    cap: u32,
    more: usize,
    policy: Policy,
) -> Result<Decided, ExploreError> {
    // Levels are kept in a byte: past 250 the chain is explored whole in practice.
    let cap = cap.min(250);
    let mut known = KeySet::new(aut.key_len());
    let (mut level, mut choice): (Vec<u8>, Vec<u16>) = (Vec::new(), Vec::new());
    let mut expanded: Vec<u64> = Vec::new();
    let mut key = vec![0u8; aut.key_len()];
    let (mut state, mut succ) = (aut.initial(), aut.initial());
    let (mut actions, mut outcomes) = (Vec::new(), Outcomes::new());
    aut.pack(&state, &mut key);
    known.intern_within(&key, max_states)?;
    level.push(0);
    choice.push(0);
    // One queue per level: the current one grows with the steps that cost nothing.
    let mut queues: Vec<VecDeque<u32>> = vec![VecDeque::from([0u32])];
    let mut l = 0usize;
    // States known at the end of each level, to guess the next level's growth.
    let mut ends: Vec<usize> = Vec::new();
    'levels: while l < queues.len() && l <= 250 {
        // Past the levels asked for, a level is begun only if it looks like fitting.
        if l as u32 > cap && l >= 1 {
            let last = ends[l - 1] as f64;
            let growth = if l >= 2 { last / ends[l - 2].max(1) as f64 } else { 2.0 };
            if last * growth.max(1.0) > more as f64 {
                break 'levels;
            }
        }
        while let Some(i) = queues[l].pop_front() {
            let iu = i as usize;
            if expanded.len() * 64 <= iu {
                expanded.resize(iu / 64 + 1, 0);
            }
            if super::explore::bit(&expanded, iu) || level[iu] as usize != l {
                continue;
            }
            // Past the levels asked for, only while the chain is small.
            if l as u32 > cap && known.n() >= more {
                queues[l].push_front(i);
                break 'levels;
            }
            super::explore::set(&mut expanded, iu);
            aut.unpack(known.get(i), &mut state);
            if aut.cycle_completed(&state) {
                continue;
            }
            aut.allowed(&state, &mut actions);
            if actions.is_empty() {
                continue;
            }
            let k =
                if actions.len() > 1 { policy(&state, &actions).min(actions.len() - 1) } else { 0 };
            choice[iu] = u16::try_from(k).map_err(|_| ExploreError::TooLarge)?;
            let mut reach = |s: &State, cost: u32, key: &mut Vec<u8>| -> Result<(), ExploreError> {
                aut.pack(s, key);
                let at = (l as u32 + cost).min(255) as u8;
                let (j, new) = known.intern_within(key, max_states)?;
                if new {
                    level.push(at);
                    choice.push(0);
                } else if level[j as usize] <= at {
                    return Ok(());
                } else {
                    level[j as usize] = at;
                }
                if queues.len() <= at as usize {
                    queues.resize(at as usize + 1, VecDeque::new());
                }
                queues[at as usize].push_back(j);
                Ok(())
            };
            match actions[k] {
                Action::Advance => {
                    aut.advance_outcomes(&state, &mut outcomes)
                        .map_err(|e| ExploreError::TooManyBranches { arriving: e.arriving })?;
                    for (s, _) in outcomes.iter() {
                        reach(s, interruptions(&state, s), &mut key)?;
                    }
                }
                a => {
                    succ.clone_from(&state);
                    aut.apply(&mut succ, a);
                    reach(&succ, 0, &mut key)?;
                }
            }
        }
        ends.push(known.n());
        l += 1;
    }
    expanded.resize(known.n().div_ceil(64), 0);
    let mut per_level: Vec<u64> = Vec::new();
    let mut frontier_level: Option<u32> = None;
    for (i, &v) in level.iter().enumerate() {
        if per_level.len() <= v as usize {
            per_level.resize(v as usize + 1, 0);
        }
        per_level[v as usize] += 1;
        if !super::explore::bit(&expanded, i) {
            frontier_level = Some(frontier_level.map_or(v as u32, |f| f.min(v as u32)));
        }
    }
    Ok(Decided { known, choice, expanded, per_level, frontier_level })
}

/// The expected cycle time of the level-bounded chain `space` brackets, in ticks: `[lower, upper]`, each
/// with interval iteration's own proof. The frontier is valued at 0 below and at
/// [`TailBound::ticks_left`] above when `deadlock_free` holds (else the upper end is
/// infinite: an unexplored state might deadlock).
pub fn expected_time_bounds(
    aut: &Automaton,
    space: &StateSpace,
    deadlock_free: bool,
) -> (super::values::Solution, super::values::Solution) {
    let n = space.n_states();
    let tail = TailBound::new(aut);
    let mut low = vec![f64::NAN; n];
    let mut high = vec![f64::NAN; n];
    for i in (0..n).filter(|&i| space.is_frontier(i)) {
        low[i] = 0.0;
        high[i] = match space.state(aut, i) {
            Some(s) if deadlock_free => tail.ticks_left(&s),
            _ => f64::INFINITY,
        };
    }
    let lower = space.min_expected_time_with(&low);
    drop(low);
    (lower, space.min_expected_time_with(&high))
}
