//! The plans the local search's streams start from: one constructed from nothing
//! ([`construct`]), the incumbent's, and reroutes of both ([`start_plans`]).

use super::decode::{Cost, Decoder, Plan, UNPLANNED};
use super::moves::Moves;
use crate::model::automaton::{Action, Automaton, Phase, State};
use crate::plan::budget::Budget;

/// A plan for `start` built from nothing: tasks in dependency order (by depth, then
/// index), each to the robot that reaches it with the least load so far (its work
/// plus its cheapest way in).
pub fn construct(aut: &Automaton, start: &State) -> Plan {
    let spec = aut.spec();
    let n = spec.tasks.len();
    let mut robot_of = vec![UNPLANNED; n];
    let in_progress: Vec<bool> = (0..n)
        .map(|t| {
            (0..aut.n_robots()).any(|r| {
                matches!(start.robots()[r].phase, Phase::Moving | Phase::Working)
                    && aut.target_task(start, r) == Some(t)
            })
        })
        .collect();
    let mut depth = vec![0usize; n];
    for &t in &spec.topo_order() {
        depth[t] = spec.tasks[t].after.iter().map(|&d| depth[d] + 1).max().unwrap_or(0);
    }
    let mut order: Vec<u32> =
        (0..n as u32).filter(|&t| !start.is_done(t as usize) && !in_progress[t as usize]).collect();
    order.sort_by_key(|&t| (depth[t as usize], t));
    let mut load = vec![0u64; spec.robots.len()];
    for &t in &order {
        let mut best: Option<(u64, usize)> = None;
        for (r, rs) in spec.robots.iter().enumerate() {
            if let Some(l) = rs.local(t as usize) {
                let l = l as usize;
                let k = rs.locations();
                let inn =
                    (0..k).filter(|&a| a != l).map(|a| rs.move_ticks[a * k + l]).min().unwrap_or(0);
                let c = load[r] + inn as u64 + rs.work_ticks[l - 1] as u64;
                if best.is_none_or(|(bc, _)| c < bc) {
                    best = Some((c, r));
                }
            }
        }
        if let Some((c, r)) = best {
            load[r] = c;
            robot_of[t as usize] = r as u32;
        }
    }
    order.retain(|&t| robot_of[t as usize] != UNPLANNED);
    Plan { robot_of, order, flags: vec![0; n] }
}

/// Reroutes of each of the first start plans (see [`improve`]).
const REROUTES: usize = 4;

/// Iterations of a start plan's reroute: enough to settle the routes of a few
/// hundred tasks (a few milliseconds at 10 x 40).
const REROUTE_ITERS: u32 = 20_000;

/// The start plans: the incumbent's (from the schedule `init`), a constructed one, and
/// reroutes of both (see [`Moves::reroute`]: other corners of the space, which decode
/// worse at first, since their robots block one another, but climb to schedules of
/// their own), each decoded within `budget`; those that decode, best first (ties in
/// that order), and the most steps one decode took (at least 1).
pub(super) fn start_plans(
    aut: &Automaton,
    start: &State,
    init: Option<&[Action]>,
    seed: u64,
    moves: &Moves,
    dec: &mut Decoder,
    budget: &mut Budget,
) -> (Vec<(Plan, Cost)>, u64) {
    let mut cands = vec![construct(aut, start)];
    if let Some(a) = init {
        cands.insert(0, Plan::from_actions(aut.n_tasks(), a));
    }
    let mut rng = crate::sim::path_rng(seed, u64::MAX);
    for k in 0..cands.len() {
        for _ in 0..REROUTES {
            let mut p = cands[k].clone();
            moves.reroute(&mut p, REROUTE_ITERS, &mut rng);
            cands.push(p);
        }
    }
    let mut starts: Vec<(Plan, Cost)> = Vec::new();
    let mut unit = 1u64;
    for p in cands {
        let before = budget.left();
        let c = dec.run(&p, budget, None);
        unit = unit.max(before - budget.left());
        if let Some(c) = c {
            starts.push((p, c));
        }
    }
    // Best first, ties in the order above.
    starts.sort_by_key(|s| s.1);
    (starts, unit)
}
