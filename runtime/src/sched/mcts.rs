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
//! The budget is a number of iterations per decision (deterministic) and optionally a
//! wall-clock limit (then results depend on the machine). Decisions are cached per
//! exact state, so the scheduler is a fixed policy over a run of many cycles.

use super::DecisionCache;
use crate::automaton::{Action, State};
use crate::sched::eval::Evaluator;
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
}

impl Default for MctsConfig {
    fn default() -> Self {
        MctsConfig { iterations: 400, time: None, c: 0.05, seed: 1 }
    }
}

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
}

impl Mcts {
    pub fn new(ev: Arc<Evaluator>, cfg: MctsConfig) -> Mcts {
        Mcts { ev, cfg, memo: DecisionCache::new(), decisions: 0 }
    }

    fn node(&self, state: State, root: bool) -> Node {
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
                for (i, e) in self.ev.evaluate(&node.state, &node.actions).iter().enumerate() {
                    let v = e.rollout.map_or(DEAD, |x| x as f64);
                    node.n[i] = 1;
                    node.q[i] = v;
                    node.best[i] = v;
                    node.visits += 1;
                }
            } else {
                let lb: Vec<u64> = node
                    .actions
                    .iter()
                    .map(|&a| {
                        let (st, dt) = self.ev.after(&node.state, a);
                        dt + self.ev.lower_bound(&st)
                    })
                    .collect();
                node.order = (0..k).collect();
                node.order.sort_by_key(|&i| std::cmp::Reverse(lb[i]));
            }
        }
        node
    }

    /// Search from `state` and return the index into `allowed` of the action to take.
    fn search(&self, state: &State, allowed: &[Action]) -> usize {
        let aut = self.ev.automaton();
        let mut rng = path_rng(self.cfg.seed, self.decisions);
        let mut nodes = vec![self.node(state.clone(), true)];
        let scale = nodes[0].q.iter().copied().fold(f64::INFINITY, f64::min).clamp(1.0, DEAD);
        let c = self.cfg.c * scale;
        let start = Instant::now();
        let mut path: Vec<(usize, usize, u64)> = Vec::new();
        let mut buf = Vec::new();
        for it in 0..self.cfg.iterations {
            if let Some(t) = self.cfg.time {
                if it % 16 == 0 && start.elapsed() >= t {
                    break;
                }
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
                        let child = self.node(st, false);
                        value = match child.terminal {
                            Some(v) => v,
                            None => {
                                let mut s2 = child.state.clone();
                                self.ev
                                    .rollout_in_place(&mut s2, &mut buf)
                                    .map_or(DEAD, |x| x as f64)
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
                let i = self.search(state, allowed);
                self.decisions += 1;
                self.memo.remember(aut, key, allowed[i]);
                i
            }
        }
    }
}
