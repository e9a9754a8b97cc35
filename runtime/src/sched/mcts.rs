//! Monte Carlo tree search (UCT) at every decision, on the automaton itself.
//!
//! The tree is rooted at the current state; an edge is an allowed action. `advance` is
//! a chance edge: every visit samples the interruptions (the cell's own probabilities)
//! and the outcome found is a child of its own, so the tree holds chance nodes with
//! sampled outcomes. A new leaf is valued by the controller's greedy rollout
//! (interruptions off); the root's actions start from the controller evaluation (one
//! rollout each, as a first visit), and new inner actions are tried in the order of
//! their lower bound. Selection minimises mean cost-to-go minus an exploration bonus
//! (UCB1, scaled by the root's estimate). The chosen action is the one with the least
//! cost seen on any sampled path: exact for a deterministic cell, and, with
//! interruptions, better than the least mean cost, which mixes in the exploration of
//! poor actions deeper in the tree and the noise of rare repairs (measured with
//! `cellc compare`: underbody at 1.25 % 9.04 s by mean, 8.82 s by most visits, 7.91 s
//! by least cost; small_glue and fixture_station at 20 % within 1.5 % and 1.8 % of
//! the exact MDP optimum, where ql is within 4.5 % and 5.5 %).
//!
//! [`Mcts::with_plan`] makes a schedule the search's default policy where it applies
//! (`mcts` in the scheduler registry takes the search's, as `ql` does).
//!
//! The budget is a number of iterations per decision (deterministic) and optionally a
//! wall-clock limit (then results depend on the machine). Decisions are cached per
//! exact state, so the scheduler is a fixed policy over a run of many cycles.

use super::cache::DecisionCache;
use crate::model::automaton::{Action, State};
use crate::sched::eval::{Evaluator, NoRng, RolloutMemo};
use crate::sim::{PathRng, Scheduler, path_rng};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MctsConfig {
    /// Iterations per decision.
    pub iterations: u32,
    /// Optional wall-clock budget per decision (stops earlier than `iterations`).
    pub time: Option<Duration>,
    /// Exploration constant (relative to the root's estimated remaining time).
    pub c: f64,
    pub seed: u64,
    /// Work per decision, in simulated steps (rollout steps, plus one per action whose
    /// lower bound a new node computes), [`Evaluator::scaled`] to the cell: the search
    /// stops there, so that a decision on a large cell is bounded (deterministically).
    /// It does not bind on the examples.
    pub max_steps: u64,
}

/// [`MctsConfig::max_steps`] by default.
pub const MCTS_STEPS: u64 = 100_000;

impl Default for MctsConfig {
    fn default() -> Self {
        MctsConfig { iterations: 400, time: None, c: 0.05, seed: 1, max_steps: MCTS_STEPS }
    }
}

/// Per state along a schedule (its packed key): the schedule's action there and the
/// ticks it still takes.
type PlanValues = std::collections::HashMap<Vec<u8>, (Action, u64)>;

/// Cost of a path that deadlocks or does not complete.
const DEAD: f64 = 1e9;

struct Node {
    state: State,
    actions: Vec<Action>,
    n: Vec<u32>,
    /// Mean cost-to-go via each action (ticks).
    q: Vec<f64>,
    /// Least cost-to-go seen via each action.
    best: Vec<f64>,
    /// Order in which untried actions are tried.
    order: Vec<usize>,
    visits: u32,
    children: Vec<Vec<usize>>,
    /// Cost-to-go of a terminal node (0 completed, DEAD deadlock).
    terminal: Option<f64>,
}

#[derive(Clone)]
pub struct Mcts {
    ev: Arc<Evaluator>,
    cfg: MctsConfig,
    memo: DecisionCache,
    decisions: u64,
    /// Leaf and root rollouts, shared across decisions (see [`RolloutMemo`]).
    rollouts: RolloutMemo,
    /// [`Mcts::with_plan`]: per state along a schedule (its packed key), the
    /// schedule's action there and the ticks it still takes.
    plan: Option<Arc<PlanValues>>,
}

/// Scratch of one decision's search.
struct Work<'a> {
    memo: &'a mut RolloutMemo,
    /// Work done (see [`MctsConfig::max_steps`]), beyond the memo's rollout steps.
    extra: u64,
    start_steps: u64,
    scratch: State,
    vals: Vec<(usize, u64, Option<u64>)>,
}

impl Work<'_> {
    fn spent(&self) -> u64 {
        self.memo.steps - self.start_steps + self.extra
    }
}

impl Mcts {
    pub fn new(ev: Arc<Evaluator>, cfg: MctsConfig) -> Mcts {
        Mcts {
            ev,
            cfg,
            memo: DecisionCache::new(),
            decisions: 0,
            rollouts: RolloutMemo::default(),
            plan: None,
        }
    }

    /// The search's default policy follows a schedule where it can: `plan`, actions
    /// from the initial state of the cell without interruptions (the search's schedule,
    /// `cellc optimal`). A state along it is valued by the least of its greedy rollout
    /// and the plan's remaining ticks, both on the cell without interruptions and both
    /// attained there, and at the root the plan's action starts with that value. Since
    /// the action chosen is the one of least cost seen, mcts takes the plan's action
    /// unless its tree finds a better one. A `plan` that is not a complete cycle of
    /// allowed actions is ignored.
    pub fn with_plan(mut self, plan: &[Action]) -> Mcts {
        let Some(path) = self.ev.plan_path(plan) else {
            return self;
        };
        let det = self.ev.deterministic();
        let mut map = std::collections::HashMap::with_capacity(path.len());
        // A state met twice keeps the later (shorter) rest of the plan.
        for (state, a, remaining) in path.into_iter().rev() {
            map.entry(det.key(&state)).or_insert((a, remaining));
        }
        self.plan = Some(Arc::new(map));
        self
    }

    /// The plan's action in `state` and the ticks it still takes, if `state` is on it.
    fn planned(&self, state: &State) -> Option<(Action, u64)> {
        let plan = self.plan.as_ref()?;
        plan.get(&self.ev.automaton().key(state)).copied()
    }

    fn node(&self, state: State, root: bool, w: &mut Work) -> Node {
        let aut = self.ev.automaton();
        let mut actions = Vec::new();
        aut.allowed(&state, &mut actions);
        let k = actions.len();
        let terminal = if aut.cycle_completed(&state) {
            Some(0.0)
        } else if actions.is_empty() {
            Some(DEAD)
        } else {
            None
        };
        let mut node = Node {
            n: vec![0; k],
            q: vec![0.0; k],
            best: vec![f64::INFINITY; k],
            order: Vec::new(),
            visits: 0,
            children: vec![Vec::new(); k],
            terminal,
            actions,
            state,
        };
        if terminal.is_none() {
            if root {
                // The root's actions start from their rollouts (a first visit each); on
                // a large cell those the decision's budget leaves out are tried first,
                // in the order of their lower bound, as an inner node's.
                let budget = self.ev.scaled(self.cfg.max_steps) / 2;
                self.ev.values_budget(&node.state, &node.actions, w.memo, budget, &mut w.vals);
                let mut seen = vec![false; k];
                for &(i, _, v) in &w.vals {
                    let v = v.map_or(DEAD, |x| x as f64);
                    node.n[i] = 1;
                    node.q[i] = v;
                    node.best[i] = v;
                    node.visits += 1;
                    seen[i] = true;
                }
                if let Some((a, rem)) = self.planned(&node.state)
                    && let Some(i) = node.actions.iter().position(|&b| b == a)
                {
                    let v = rem as f64;
                    if !seen[i] {
                        seen[i] = true;
                        node.n[i] = 1;
                        node.q[i] = v;
                        node.visits += 1;
                    }
                    node.q[i] = node.q[i].min(v);
                    node.best[i] = node.best[i].min(v);
                }
                let rest: Vec<usize> = (0..k).filter(|&i| !seen[i]).collect();
                self.order_by_bound(&mut node, rest, w);
            } else {
                self.order_by_bound(&mut node, (0..k).collect(), w);
            }
        }
        node
    }

    /// Set `node.order` to `untried`, the action of least lower bound last (popped
    /// first).
    fn order_by_bound(&self, node: &mut Node, mut untried: Vec<usize>, w: &mut Work) {
        let det = self.ev.deterministic();
        let mut lb = vec![0u64; node.actions.len()];
        for &i in &untried {
            w.scratch.clone_from(&node.state);
            let dt = det.step(&mut w.scratch, node.actions[i], &mut NoRng) as u64;
            lb[i] = dt + self.ev.lower_bound(&w.scratch);
        }
        w.extra += untried.len() as u64;
        untried.sort_by_key(|&i| std::cmp::Reverse(lb[i]));
        node.order = untried;
    }

    /// Search from `state` and return the index into `allowed` of the action to take.
    fn search(&self, state: &State, allowed: &[Action], memo: &mut RolloutMemo) -> usize {
        let aut = self.ev.automaton();
        let mut rng = path_rng(self.cfg.seed, self.decisions);
        let start_steps = memo.steps;
        let mut w = Work { memo, extra: 0, start_steps, scratch: state.clone(), vals: Vec::new() };
        let max_steps = self.ev.scaled(self.cfg.max_steps);
        let mut nodes = vec![self.node(state.clone(), true, &mut w)];
        let root = &nodes[0];
        let scale = (0..root.q.len())
            .filter(|&i| root.n[i] > 0)
            .map(|i| root.q[i])
            .fold(f64::INFINITY, f64::min)
            .clamp(1.0, DEAD);
        let c = self.cfg.c * scale;
        let start = Instant::now();
        let mut path: Vec<(usize, usize, u64)> = Vec::new();
        for it in 0..self.cfg.iterations {
            if let Some(t) = self.cfg.time {
                if it % 16 == 0 && start.elapsed() >= t {
                    break;
                }
            }
            if w.spent() >= max_steps {
                break;
            }
            path.clear();
            let mut at = 0usize;
            let value;
            loop {
                if let Some(v) = nodes[at].terminal {
                    value = v;
                    break;
                }
                let nd = &mut nodes[at];
                let i = match nd.order.pop() {
                    Some(i) => i,
                    None => {
                        let ln = (nd.visits.max(1) as f64).ln();
                        let mut best = (f64::INFINITY, 0);
                        for i in 0..nd.actions.len() {
                            let s = nd.q[i] - c * (ln / nd.n[i].max(1) as f64).sqrt();
                            if s < best.0 {
                                best = (s, i);
                            }
                        }
                        best.1
                    }
                };
                let mut st = nd.state.clone();
                let dt = aut.step(&mut st, nd.actions[i], &mut rng) as u64;
                path.push((at, i, dt));
                let found = nodes[at].children[i].iter().copied().find(|&c| nodes[c].state == st);
                match found {
                    Some(ch) => at = ch,
                    None => {
                        let child = self.node(st, false, &mut w);
                        value = match child.terminal {
                            Some(v) => v,
                            None => {
                                w.scratch.clone_from(&child.state);
                                let r = self
                                    .ev
                                    .rollout_memo(&mut w.scratch, w.memo)
                                    .map_or(DEAD, |x| x as f64);
                                match self.planned(&child.state) {
                                    Some((_, rem)) => r.min(rem as f64),
                                    None => r,
                                }
                            }
                        };
                        nodes.push(child);
                        let ch = nodes.len() - 1;
                        nodes[at].children[i].push(ch);
                        break;
                    }
                }
            }
            let mut g = value;
            for &(nd, i, dt) in path.iter().rev() {
                g += dt as f64;
                let node = &mut nodes[nd];
                node.visits += 1;
                node.n[i] += 1;
                node.q[i] += (g - node.q[i]) / node.n[i] as f64;
                node.best[i] = node.best[i].min(g);
            }
        }
        let root = &nodes[0];
        // The least cost seen (see the module documentation).
        let mut best = (f64::INFINITY, 0usize);
        for i in 0..root.actions.len() {
            if root.n[i] > 0 && root.best[i] < best.0 {
                best = (root.best[i], i);
            }
        }
        let a = root.actions.get(best.1).copied();
        a.and_then(|a| allowed.iter().position(|&b| b == a)).unwrap_or(0)
    }
}

impl Scheduler for Mcts {
    fn choose(&mut self, state: &State, allowed: &[Action], _: &mut PathRng) -> usize {
        let aut = self.ev.automaton();
        match self.memo.lookup(aut, state, allowed) {
            Ok(i) => i,
            Err(key) => {
                let mut memo = std::mem::take(&mut self.rollouts);
                let i = self.search(state, allowed, &mut memo);
                self.rollouts = memo;
                self.decisions += 1;
                self.memo.remember(aut, key, allowed[i]);
                i
            }
        }
    }
}
