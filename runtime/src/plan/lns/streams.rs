//! The local search's streams: late-acceptance hill climbing ([`climb`]) in seeded
//! streams on threads, epoch by epoch, their best merged in stream order, restarts of
//! stale streams ([`improve`]). A result depends on seed, steps and thread count only.

use super::decode::{ACTIONS_PER_STEP, Cost, Decoder, Plan, Timing, max_decode_actions};
use super::moves::Moves;
use super::start::start_plans;
use crate::model::automaton::{Action, Automaton, State};
use crate::plan::budget::{Budget, Limit};

/// How the local search runs.
#[derive(Clone, Copy, Debug)]
pub struct LnsOptions {
    pub seed: u64,
    /// Streams, each on a thread of its own (at least 1).
    pub threads: usize,
    /// Steps in all (all streams together).
    pub max_steps: u64,
    /// A lower bound on the cycle: reaching it ends the search.
    pub floor: u64,
    /// When the search ends at the latest, from the start of the parent budget's
    /// clock (`None`: the parent's deadline alone).
    pub deadline: Option<std::time::Duration>,
}

/// One stream's state, kept from epoch to epoch.
struct Stream {
    cur: Plan,
    cur_cost: Cost,
    /// The late-acceptance history.
    hist: Vec<Cost>,
    it: usize,
    best: Plan,
    best_cost: Cost,
    /// Epochs since this stream's best last improved.
    stale: u32,
    /// Random moves to make before the next epoch climbs (a restart's kick).
    kick: u32,
    /// The timing of `cur`'s schedule.
    tm: Timing,
}

impl Stream {
    fn new(plan: &Plan, cost: Cost) -> Stream {
        Stream {
            cur: plan.clone(),
            cur_cost: cost,
            hist: vec![cost; HISTORY],
            it: 0,
            best: plan.clone(),
            best_cost: cost,
            stale: 0,
            kick: 0,
            tm: Timing::default(),
        }
    }
}

/// Decodes per stream and epoch at most (the streams share their best plan this
/// often).
const EPOCH_DECODES: u64 = 400;

/// Late-acceptance history length.
const HISTORY: usize = 64;

/// The worst start plan a stream starts from, as a fraction of the best start's
/// cycle (see [`improve`]).
const START_SPREAD: (u64, u64) = (3, 2);

/// One stream's epoch: late-acceptance hill climbing within `budget`.
fn climb(
    dec: &mut Decoder,
    moves: &Moves,
    st: &mut Stream,
    budget: &mut Budget,
    rng: &mut crate::sim::PathRng,
    floor: u64,
) {
    let mut cand = st.cur.clone();
    let improved_before = st.best_cost;
    // The timing of the current plan (a stream's state keeps none from the last epoch).
    if dec.run(&st.cur, budget, None).is_some() {
        st.tm.clone_from(dec.timing());
    }
    if st.kick > 0 {
        // A restart: a few random moves at once, kept whatever they cost.
        for _ in 0..st.kick {
            moves.perturb(&mut cand, &st.tm, rng);
        }
        st.kick = 0;
        if let Some(c) = dec.run(&cand, budget, None) {
            std::mem::swap(&mut st.cur, &mut cand);
            st.cur_cost = c;
            st.tm.clone_from(dec.timing());
            st.hist.iter_mut().for_each(|h| *h = c);
        }
    }
    while budget.left() > 0 && st.best_cost.0 > floor {
        cand.clone_from(&st.cur);
        moves.perturb(&mut cand, &st.tm, rng);
        let Some(c) = dec.run(&cand, budget, None) else {
            if budget.hit.is_some() {
                break;
            }
            continue;
        };
        let v = st.it % HISTORY;
        st.it += 1;
        if c <= st.cur_cost || c <= st.hist[v] {
            std::mem::swap(&mut st.cur, &mut cand);
            st.cur_cost = c;
            st.tm.clone_from(dec.timing());
            if c < st.best_cost {
                st.best.clone_from(&st.cur);
                st.best_cost = c;
            }
        }
        st.hist[v] = st.cur_cost;
    }
    if st.best_cost < improved_before {
        st.stale = 0;
    } else {
        st.stale += 1;
    }
}

/// Epochs without a better plan after which a stream starts again from the best of
/// all, kicked by [`KICK`] to twice as many random moves.
const RESTART_AFTER: u32 = 10;

/// The least number of random moves of a restart.
const KICK: u32 = 4;

/// Improve on the schedule `init` (actions from `start`) by the local search of the
/// module documentation, within `opts` and the `parent` budget (its deadline and steps;
/// the steps taken are added to it). The best schedule found, if better than `init`'s
/// decoded plan or than nothing: its actions and cycle ticks.
pub(crate) fn improve(
    aut: &Automaton,
    start: &State,
    init: Option<&[Action]>,
    opts: &LnsOptions,
    parent: &mut Budget,
) -> Option<(Vec<Action>, u64)> {
    let threads = opts.threads.max(1);
    let max_actions = max_decode_actions(aut);
    let moves = Moves::new(aut, start);
    let mut dec = Decoder::new(aut, start, max_actions);
    // The child counts decoded actions; the parent gets them as steps.
    let mut budget = parent.child(u64::MAX, opts.deadline);
    budget.set_max_steps(opts.max_steps.min(parent.left().saturating_mul(ACTIONS_PER_STEP)));
    let (starts, unit) = start_plans(aut, start, init, opts.seed, &moves, &mut dec, &mut budget);
    let Some((mut best, mut best_cost)) = starts.first().cloned() else {
        parent.absorb_scaled(&budget, ACTIONS_PER_STEP);
        return None;
    };
    // Epochs: enough of them for the streams to share progress, each long enough to
    // climb (a few hundred decodes).
    let epoch_steps = (budget.left() / 8 / threads as u64).min(EPOCH_DECODES * unit).max(1);
    // Stream `k` climbs from the `k`-th best start plan (round again when there are
    // fewer) among those within [`START_SPREAD`] of the best: streams that set out
    // apart explore apart until a restart joins them, where streams from one plan
    // soon follow the same path (measured at 10 x 40: cycles 1 to 6 % shorter). A
    // plan far behind would spend the stream's time on catching up (at 20 x 200,
    // three times the best's cycle, still a third behind after ten seconds).
    let near = starts
        .iter()
        .take_while(|s| s.1.0 * START_SPREAD.1 <= best_cost.0 * START_SPREAD.0)
        .count();
    let mut streams: Vec<Stream> = (0..threads)
        .map(|k| {
            let (p, c) = &starts[k % near];
            Stream::new(p, *c)
        })
        .collect();
    let mut epoch = 0u64;
    while budget.left() > 0 && best_cost.0 > opts.floor {
        let share = epoch_steps.min(budget.left() / threads as u64).max(1);
        let budgets: Vec<Budget> = std::thread::scope(|sc| {
            let handles: Vec<_> = streams
                .iter_mut()
                .enumerate()
                .map(|(k, st)| {
                    let mut b = budget.child(share, None);
                    let moves = &moves;
                    let (floor, seed) = (opts.floor, opts.seed);
                    sc.spawn(move || {
                        let mut dec = Decoder::new(aut, start, max_actions);
                        let mut rng = crate::sim::path_rng(seed, epoch * threads as u64 + k as u64);
                        climb(&mut dec, moves, st, &mut b, &mut rng, floor);
                        b
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().expect("a search stream panicked")).collect()
        });
        let mut timed_out = false;
        for b in &budgets {
            budget.absorb(b);
            timed_out |= b.hit == Some(Limit::Time);
        }
        // The best of the streams, ties to the first; streams that are behind and
        // stale start again from it.
        for st in &streams {
            if st.best_cost < best_cost {
                best.clone_from(&st.best);
                best_cost = st.best_cost;
            }
        }
        // Streams stuck for long start again from the best plan, kicked by a few
        // random moves (iterated local search).
        for (k, st) in streams.iter_mut().enumerate() {
            if st.stale >= RESTART_AFTER {
                *st = Stream::new(&best, best_cost);
                st.kick = KICK + (epoch as u32 + k as u32) % KICK;
            }
        }
        epoch += 1;
        if timed_out {
            break;
        }
    }
    let mut actions = Vec::new();
    let mut free = Budget::unlimited();
    let c = dec.run(&best, &mut free, Some(&mut actions));
    parent.absorb_scaled(&budget, ACTIONS_PER_STEP);
    c.map(|c| (actions, c.0))
}
