//! Tabular Q-learning over cycles (episodes), then run greedily on the learned table.
//!
//! Reward is minus the ticks each action lets pass, γ = 1, so a Q value is minus the
//! expected remaining cycle time. Q values are initialised from the controller
//! evaluation ([`Evaluator`]) the first time a state is seen, and states never met in
//! training fall back to the evaluation too. Two presets:
//! - [`QlConfig::paper`], the seed's section 5.3: state (CL_r, RT_r normalised to
//!   [0, 5], RS_r, TT_r, TS_t), ε = max(0.02, e^(−0.01 t)), α = 0.1, γ = 1, Q from the
//!   controller's (rollout) evaluation. The normalised remaining time aliases states
//!   that differ only in how much of a phase is left.
//! - [`QlConfig::default`]: the exact state (no aliasing), Q initialised from the
//!   greedy rollout (a reachable cycle time, so learning starts from a good policy),
//!   α = max(0.05, 1/n) over the n visits of the pair, and the seed's ε schedule. On
//!   the examples it matches or beats `ql-paper`; an optimistic start from the lower
//!   bound was tried and learnt too slowly in 2000 episodes.
//!
//! [`QLearning::warm_start`] seeds the table with a schedule (`ql` in the scheduler
//! registry seeds it with the search's), so that learning starts from the plan.

use super::cache::{Map, new_map};
use crate::model::automaton::{Action, Automaton, State};
use crate::sched::eval::{EvalMode, Evaluator, NoRng, RolloutMemo};
use crate::sim::{PathRng, Scheduler, path_rng};
use rand::Rng;
use std::sync::Arc;

/// How a state is turned into a table key.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Abstraction {
    /// The exact packed state.
    Exact,
    /// The seed's features, remaining times normalised to 0..=5.
    Paper,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Alpha {
    Const(f64),
    /// 1 for a deterministic cell; else max(floor, 1/n).
    Visits {
        floor: f64,
    },
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QlConfig {
    pub abstraction: Abstraction,
    pub episodes: u64,
    pub alpha: Alpha,
    /// ε_t = max(eps_floor, e^(−eps_rate t)) in episode t.
    pub eps_floor: f64,
    pub eps_rate: f64,
    /// Which estimate initialises Q.
    pub init: EvalMode,
    /// Actions per training episode before it is cut off.
    pub max_steps: u64,
    /// Rollout steps that initialise one new table entry (see [`QLearning`]).
    pub init_steps: u64,
    /// Simulated steps (episodes' and rollouts') of all training, [`Evaluator::scaled`]
    /// to the cell: training ends early there, so that it is bounded on any cell
    /// (deterministically: steps, not time).
    pub train_steps: u64,
}

/// Rollout steps per new entry by default (as [`crate::sched::eval::DECISION_STEPS`]):
/// above what a cell of 40 tasks needs, so it binds only on large cells.
pub const INIT_STEPS: u64 = 10_000;

/// Simulated steps of training by default: 2000 episodes at 10 × 40 take about a
/// quarter of it (6 to 9 M on the generator's seeds 0 to 2).
pub const TRAIN_STEPS: u64 = 40_000_000;

impl QlConfig {
    /// The seed's Q-learning (section 5.3).
    pub fn paper(episodes: u64) -> QlConfig {
        QlConfig {
            abstraction: Abstraction::Paper,
            episodes,
            alpha: Alpha::Const(0.1),
            eps_floor: 0.02,
            eps_rate: 0.01,
            init: EvalMode::Rollout,
            max_steps: 10_000,
            init_steps: INIT_STEPS,
            train_steps: TRAIN_STEPS,
        }
    }

    /// The default: exact states (no aliasing), Q initialised from the greedy rollout
    /// (a real, reachable cycle time, so learning starts from a good policy and only
    /// improves on it), a visit-count learning rate, the seed's ε schedule.
    pub fn default_with(episodes: u64) -> QlConfig {
        QlConfig {
            abstraction: Abstraction::Exact,
            episodes,
            alpha: Alpha::Visits { floor: 0.05 },
            eps_floor: 0.02,
            eps_rate: 0.01,
            init: EvalMode::Rollout,
            max_steps: 10_000,
            init_steps: INIT_STEPS,
            train_steps: TRAIN_STEPS,
        }
    }
}

impl Default for QlConfig {
    fn default() -> Self {
        QlConfig::default_with(2000)
    }
}

/// Q values of one table entry: (action id, value, visits).
type Entry = Vec<(u32, f64, u32)>;

/// Value given to an action whose rollout never completes.
const DEAD: f64 = -1e9;

#[derive(Clone)]
pub struct QLearning {
    ev: Arc<Evaluator>,
    cfg: QlConfig,
    index: Map<Box<[u8]>, u32>,
    entries: Vec<Entry>,
    /// Per robot: the largest phase length, for normalising remaining times.
    max_rt: Vec<u32>,
    deterministic: bool,
    curve: Vec<f64>,
    init_ev: Arc<Evaluator>,
    /// Rollouts shared by the initial values (training only).
    memo: RolloutMemo,
    /// Scratch: the key of the state at hand, a state after an action (no allocation
    /// per step).
    key_buf: Vec<u8>,
    after_buf: State,
    vals_buf: Vec<(usize, u64, Option<u64>)>,
    /// Steps of the training episodes so far (the memo counts the rollouts').
    steps: u64,
    /// Whether training stopped at its step budget before the last episode.
    cut: bool,
    /// [`QLearning::warm_start`]'s schedule, asserted again after training on a
    /// deterministic cell.
    plan: Option<Vec<Action>>,
}

impl QLearning {
    pub fn new(ev: Arc<Evaluator>, cfg: QlConfig) -> QLearning {
        let spec = ev.automaton().spec();
        let max_rt = spec
            .robots
            .iter()
            .map(|r| {
                r.move_ticks.iter().chain(&r.work_ticks).chain([&r.repair_ticks]).copied().max()
            })
            .map(|m| m.unwrap_or(1).max(1))
            .collect();
        let deterministic = spec.robots.iter().all(|r| r.interrupt <= 0.0 || r.interrupt >= 1.0);
        let init_ev = Arc::new((*ev).clone().with_mode(cfg.init));
        QLearning {
            ev,
            cfg,
            index: new_map(),
            entries: Vec::new(),
            max_rt,
            deterministic,
            curve: Vec::new(),
            init_ev,
            memo: RolloutMemo::default(),
            key_buf: Vec::new(),
            after_buf: State::default(),
            vals_buf: Vec::new(),
            steps: 0,
            cut: false,
            plan: None,
        }
    }

    /// Seed the table with a schedule: `plan`, actions from the initial state of the
    /// cell without interruptions (the search's schedule, `cellc optimal`). Each state
    /// along it gets its entry (initialised as usual), and the plan's action there the
    /// plan's remaining ticks as its value, where that is better than the entry's. The
    /// value is on the same scale as the rollouts that initialise every entry (the cell
    /// without interruptions), and it is attained: following the plan takes exactly that
    /// long there. So the greedy policy starts on the plan, and training moves off it
    /// only where it finds better. On a deterministic cell the plan's values are put
    /// back after training too, so the policy keeps at least the plan's cycle time.
    /// Returns false (and changes nothing) if `plan` is not a complete cycle of the
    /// cell's allowed actions.
    pub fn warm_start(&mut self, plan: &[Action]) -> bool {
        let ev = self.ev.clone();
        let Some(path) = ev.plan_path(plan) else {
            return false;
        };
        let aut = ev.automaton();
        let mut allowed = Vec::new();
        for (state, a, remaining) in path.iter().rev() {
            aut.allowed(state, &mut allowed);
            let e = self.entry(state, &allowed);
            let id = aut.action_id(*a);
            let v = -(*remaining as f64);
            if let Some(x) = self.entries[e].iter_mut().find(|x| Some(x.0) == id)
                && v > x.1
            {
                x.1 = v;
            }
        }
        self.plan = Some(plan.to_vec());
        true
    }

    /// Cycle time (seconds) of every training episode so far.
    pub fn curve(&self) -> &[f64] {
        &self.curve
    }

    /// Simulated steps training took (episodes' and rollouts').
    pub fn train_steps(&self) -> u64 {
        self.steps + self.memo.steps
    }

    /// Episodes trained (fewer than configured when the step budget ended training).
    pub fn episodes_trained(&self) -> u64 {
        self.curve.len() as u64
    }

    /// The simulated steps training may take on this cell: [`QlConfig::train_steps`]
    /// [`Evaluator::scaled`] to it.
    pub fn train_limit(&self) -> u64 {
        self.ev.scaled(self.cfg.train_steps)
    }

    /// Whether training stopped at [`QLearning::train_limit`].
    pub fn cut_short(&self) -> bool {
        self.cut
    }

    /// Number of table entries (distinct keys seen).
    pub fn table_len(&self) -> usize {
        self.entries.len()
    }

    /// The rollouts the initial values ran (for benches and tests).
    pub fn memo(&self) -> &RolloutMemo {
        &self.memo
    }

    /// The table key of `s`, written into `k` (cleared first).
    fn key_into(&self, aut: &Automaton, s: &State, k: &mut Vec<u8>) {
        k.clear();
        match self.cfg.abstraction {
            Abstraction::Exact => {
                k.resize(aut.key_len(), 0);
                aut.pack(s, k);
            }
            Abstraction::Paper => {
                for (r, rs) in s.robots().iter().enumerate() {
                    let m = self.max_rt[r] as u64;
                    let q = ((5 * rs.rt as u64 + m / 2) / m).min(5) as u8;
                    k.extend_from_slice(&rs.loc.to_le_bytes());
                    k.extend_from_slice(&rs.tgt.map_or(u16::MAX, |t| t).to_le_bytes());
                    k.push(rs.phase as u8);
                    k.push(q);
                }
                for w in s.done_words() {
                    k.extend_from_slice(&w.to_le_bytes());
                }
            }
        }
    }

    fn key(&self, aut: &Automaton, s: &State) -> Vec<u8> {
        let mut k = Vec::new();
        self.key_into(aut, s, &mut k);
        k
    }

    fn init_value(&self, s: &State, a: Action) -> f64 {
        let e = self.init_ev.estimate(s, a);
        if e >= 1e12 { DEAD } else { -e }
    }

    /// [`QLearning::init_value`] in training: rollouts through the memo (the same
    /// values, see [`Evaluator::rollout_memo`]).
    fn init_value_mut(&mut self, s: &State, a: Action) -> f64 {
        if self.cfg.init != EvalMode::Rollout {
            return self.init_value(s, a);
        }
        let ev = &*self.init_ev;
        self.after_buf.clone_from(s);
        let dt = ev.deterministic().step(&mut self.after_buf, a, &mut NoRng) as u64;
        match ev.rollout_memo(&mut self.after_buf, &mut self.memo) {
            Some(x) => -((x + dt) as f64),
            None => DEAD,
        }
    }

    /// The entry of `s`, created (and initialised for `allowed`) if new.
    fn entry(&mut self, s: &State, allowed: &[Action]) -> usize {
        let ev = self.ev.clone();
        let aut = ev.automaton();
        let mut key = std::mem::take(&mut self.key_buf);
        self.key_into(aut, s, &mut key);
        let i = match self.index.get(key.as_slice()) {
            Some(&i) => i as usize,
            None => {
                let i = self.entries.len();
                self.index.insert(key.as_slice().into(), i as u32);
                self.entries.push(Vec::with_capacity(allowed.len()));
                i
            }
        };
        self.key_buf = key;
        if self.entries[i].is_empty() && self.cfg.init == EvalMode::Rollout {
            self.init_entry(i, s, allowed);
            return i;
        }
        // With an abstraction, an aliased state may allow actions the entry lacks.
        for &a in allowed {
            let Some(id) = aut.action_id(a) else { continue };
            if !self.entries[i].iter().any(|e| e.0 == id) {
                let v = self.init_value_mut(s, a);
                self.entries[i].push((id, v, 0));
            }
        }
        i
    }

    /// Initialise new entry `e` of `s` from the rollouts of its actions, at most
    /// [`QlConfig::init_steps`] rollout steps (through the memo, so mostly far fewer).
    /// When that binds (large cells), the base rule's choice and the actions of least
    /// lower bound are evaluated and the rest start at the worst value found: learning
    /// tries them only by exploration.
    fn init_entry(&mut self, e: usize, s: &State, allowed: &[Action]) {
        let ev = self.init_ev.clone();
        let aut = ev.automaton();
        let mut vals = std::mem::take(&mut self.vals_buf);
        let budget = ev.scaled(self.cfg.init_steps);
        ev.values_budget(s, allowed, &mut self.memo, budget, &mut vals);
        let value = |v: Option<u64>| v.map_or(DEAD, |x| -(x as f64));
        let worst = vals.iter().map(|x| value(x.2)).fold(f64::INFINITY, f64::min);
        let entry = &mut self.entries[e];
        for (i, &a) in allowed.iter().enumerate() {
            let Some(id) = aut.action_id(a) else { continue };
            let v = vals.iter().find(|x| x.0 == i).map_or(worst, |x| value(x.2));
            entry.push((id, v, 0));
        }
        self.vals_buf = vals;
    }

    fn q(&self, e: usize, a: Action) -> f64 {
        let id = self.ev.automaton().action_id(a);
        self.entries[e].iter().find(|x| Some(x.0) == id).map_or(DEAD, |x| x.1)
    }

    fn argmax(&self, e: usize, allowed: &[Action]) -> usize {
        let mut best = (f64::NEG_INFINITY, 0);
        for (i, &a) in allowed.iter().enumerate() {
            let q = self.q(e, a);
            if q > best.0 {
                best = (q, i);
            }
        }
        best.1
    }

    /// Train for the configured number of episodes (cycles from the initial state) on
    /// the cell as given, interruptions included. `progress` is called after each
    /// episode with the number done. Episode `t` draws from `path_rng(seed, t)`.
    pub fn train(&mut self, seed: u64, mut progress: impl FnMut(u64)) {
        let aut = self.ev.automaton().clone();
        let limit = self.train_limit();
        let mut s = aut.initial();
        let mut allowed = Vec::new();
        let mut next_allowed = Vec::new();
        for ep in 0..self.cfg.episodes {
            if self.train_steps() >= limit {
                self.cut = true;
                break;
            }
            let mut rng: PathRng = path_rng(seed, ep);
            let eps = (-self.cfg.eps_rate * ep as f64).exp().max(self.cfg.eps_floor);
            aut.reset(&mut s);
            let mut ticks = 0u64;
            aut.allowed(&s, &mut allowed);
            let mut cur = self.entry(&s, &allowed);
            for _ in 0..self.cfg.max_steps {
                if aut.cycle_completed(&s) || allowed.is_empty() {
                    break;
                }
                if self.train_steps() >= limit {
                    self.cut = true;
                    break;
                }
                let i = if allowed.len() == 1 {
                    0
                } else if rng.random::<f64>() < eps {
                    rng.random_range(0..allowed.len())
                } else {
                    self.argmax(cur, &allowed)
                };
                let a = allowed[i];
                let dt = aut.step(&mut s, a, &mut rng) as u64;
                self.steps += 1;
                ticks += dt;
                let done = aut.cycle_completed(&s);
                aut.allowed(&s, &mut next_allowed);
                let (future, next) = if done {
                    (0.0, None)
                } else if next_allowed.is_empty() {
                    (DEAD, None)
                } else {
                    let n = self.entry(&s, &next_allowed);
                    let m = next_allowed.iter().map(|&b| self.q(n, b)).fold(f64::MIN, f64::max);
                    (m, Some(n))
                };
                let target = -(dt as f64) + future;
                let det = self.deterministic;
                let alpha_cfg = self.cfg.alpha;
                let id = aut.action_id(a);
                if let Some(x) = self.entries[cur].iter_mut().find(|x| Some(x.0) == id) {
                    x.2 = x.2.saturating_add(1);
                    let alpha = match alpha_cfg {
                        Alpha::Const(c) => c,
                        Alpha::Visits { .. } if det => 1.0,
                        Alpha::Visits { floor } => (1.0 / x.2 as f64).max(floor),
                    };
                    x.1 += alpha * (target - x.1);
                }
                std::mem::swap(&mut allowed, &mut next_allowed);
                match next {
                    Some(n) => cur = n,
                    None => break,
                }
            }
            if self.cut {
                break; // an unfinished episode has no cycle time
            }
            self.curve.push(ticks as f64 * aut.tick_s());
            progress(ep + 1);
        }
        if self.deterministic
            && let Some(plan) = self.plan.take()
        {
            self.warm_start(&plan);
        }
    }
}

impl Scheduler for QLearning {
    fn choose(&mut self, state: &State, allowed: &[Action], _: &mut PathRng) -> usize {
        self.decide(state, allowed)
    }
}

impl QLearning {
    /// The learned policy's choice (index into `allowed`): what [`Scheduler::choose`]
    /// returns, without mutating the learner, so one trained table can be shared.
    pub fn decide(&self, state: &State, allowed: &[Action]) -> usize {
        self.decide_known(state, allowed).unwrap_or_else(|| self.ev.best(state, allowed))
    }

    /// The learned choice in a state the table has (`None` for a state training never
    /// met: [`QLearning::decide`] then asks the controller evaluation).
    pub fn decide_known(&self, state: &State, allowed: &[Action]) -> Option<usize> {
        let aut = self.ev.automaton();
        let key = self.key(aut, state);
        match self.index.get(key.as_slice()) {
            Some(&e) => {
                let e = e as usize;
                // Actions the (aliased) entry lacks are valued by the evaluation.
                let mut best = (f64::NEG_INFINITY, 0);
                for (i, &a) in allowed.iter().enumerate() {
                    let id = aut.action_id(a);
                    let q = match self.entries[e].iter().find(|x| Some(x.0) == id) {
                        Some(x) => x.1,
                        None => self.init_value(state, a),
                    };
                    if q > best.0 {
                        best = (q, i);
                    }
                }
                Some(best.1)
            }
            None => None,
        }
    }
}
