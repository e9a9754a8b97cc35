//! The controller's action evaluation: for an allowed action, a cheap estimate of the
//! cycle time that remains once it is taken.
//!
//! Two estimates are offered:
//! - [`Evaluator::lower_bound`]: admissible (never above the true remaining time of any
//!   schedule, interruptions or not). The maximum of three bounds: per robot, the time
//!   it is committed to plus its shortest way home; the longest remaining dependency
//!   chain (each task at its cheapest robot, with the cheapest way in and out); and the
//!   remaining work shared evenly over all robots. It ignores conflicts.
//! - [`Evaluator::rollout`]: the rest of the cycle simulated with a fixed greedy rule
//!   ([`base_rule`]), interruptions off. It is the time of a real, shield-respecting
//!   schedule, so it is an upper estimate for a deterministic cell.
//!
//! The default ([`EvalMode::Rollout`]) is the rollout: it sees conflicts and waiting,
//! which the bound cannot, so ranking actions by it is far closer to their real worth;
//! a rollout costs one short simulation (tens of shield calls). The bound is used where
//! an optimistic value is wanted (the Q-table's initial values, UCT's first visits).
//! Neither searches: both stay cheap.

use crate::automaton::{Action, Automaton, Phase, State};
use crate::spec::HOME;

/// Which estimate ranks actions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EvalMode {
    LowerBound,
    Rollout,
}

/// The evaluation of one allowed action.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ActionEval {
    pub action: Action,
    /// Admissible lower bound on the remaining cycle time, in ticks (including the time
    /// the action itself lets pass).
    pub lower_bound: u64,
    /// Remaining time of the greedy rollout after the action, in ticks (`None`: the
    /// rollout deadlocked or was cut off).
    pub rollout: Option<u64>,
}

/// Rollouts give up after this many actions.
const ROLLOUT_MAX_STEPS: usize = 20_000;

/// Precomputed tables for evaluating actions of one cell.
#[derive(Clone, Debug)]
pub struct Evaluator {
    /// The cell as given (with its interruptions).
    aut: Automaton,
    /// The same cell with interruptions off (for rollouts).
    det: Automaton,
    /// Per robot, shortest move ticks between local locations (row-major).
    dist: Vec<Vec<u64>>,
    /// Per task: cheapest way in plus work over the robots that reach it.
    cost: Vec<u64>,
    /// Per task: cheapest way home from it over the robots that reach it.
    out: Vec<u64>,
    /// Tasks in a dependency-respecting order.
    topo: Vec<usize>,
    /// Per robot: its reach set as global tasks.
    reach: Vec<Vec<usize>>,
    mode: EvalMode,
}

impl Evaluator {
    pub fn new(aut: &Automaton) -> Evaluator {
        let spec = aut.spec();
        let mut det_spec = spec.clone();
        det_spec.set_interrupt(0.0);
        // Same structure as `aut`, only the probabilities differ: cannot fail.
        let det = Automaton::new(&det_spec).unwrap_or_else(|_| aut.clone());
        let n = spec.tasks.len();
        let mut dist = Vec::with_capacity(spec.robots.len());
        let mut cost = vec![u64::MAX; n];
        let mut out = vec![u64::MAX; n];
        for r in &spec.robots {
            let l = r.locations();
            let d = r.shortest_move_ticks();
            for (k, &t) in r.reach.iter().enumerate() {
                let loc = k + 1;
                let inn = (0..l).filter(|&i| i != loc).map(|i| d[i * l + loc]).min().unwrap_or(0);
                cost[t] = cost[t].min(inn + r.work_ticks[k] as u64);
                out[t] = out[t].min(d[loc * l]);
            }
            dist.push(d);
        }
        for c in cost.iter_mut().chain(out.iter_mut()) {
            if *c == u64::MAX {
                *c = 0;
            }
        }
        let topo = spec.topo_order();
        Evaluator {
            aut: aut.clone(),
            det,
            dist,
            cost,
            out,
            topo,
            reach: spec.robots.iter().map(|r| r.reach.clone()).collect(),
            mode: EvalMode::Rollout,
        }
    }

    pub fn with_mode(mut self, mode: EvalMode) -> Evaluator {
        self.mode = mode;
        self
    }

    pub fn mode(&self) -> EvalMode {
        self.mode
    }

    /// The cell as given.
    pub fn automaton(&self) -> &Automaton {
        &self.aut
    }

    /// The cell with interruptions off.
    pub fn deterministic(&self) -> &Automaton {
        &self.det
    }

    fn d(&self, r: usize, a: u16, b: u16) -> u64 {
        let l = self.aut.spec().robots[r].locations();
        self.dist[r][a as usize * l + b as usize]
    }

    /// An admissible lower bound on the ticks from `s` to `cycle_completed`.
    pub fn lower_bound(&self, s: &State) -> u64 {
        let spec = self.aut.spec();
        let n = spec.tasks.len();
        let nr = spec.robots.len().max(1) as u64;
        let mut best = 0u64;
        let mut committed_sum = 0u64;
        // Finish time of tasks in progress.
        let mut finish: Vec<Option<u64>> = vec![None; n];
        for (r, rs) in s.robots().iter().enumerate() {
            let rsp = &spec.robots[r];
            let rt = rs.rt as u64;
            let home = |l: u16| self.d(r, l, HOME);
            let (busy, tail) = match rs.phase {
                Phase::Idle => (0, home(rs.loc)),
                Phase::Broken => (home(rs.loc) + rsp.repair_ticks as u64, 0),
                Phase::Returning => (rt + rsp.repair_ticks as u64, 0),
                Phase::Repairing => (rt, 0),
                Phase::Working => {
                    if let Some(t) = self.aut.task_at(s, r) {
                        finish[t] = Some(rt);
                    }
                    (rt, home(rs.loc))
                }
                Phase::Moving => match (rs.tgt, self.aut.target_task(s, r)) {
                    (Some(l), Some(t)) if l != HOME => {
                        let work = rsp.work_ticks[l as usize - 1] as u64;
                        let via_work = work + home(l);
                        let total = if rsp.interrupt > 0.0 {
                            via_work.min(home(l) + rsp.repair_ticks as u64)
                        } else {
                            via_work
                        };
                        // Interrupted, the task is redone later, by a robot that needs
                        // at least its cheapest way in and work.
                        finish[t] = Some(rt + work.min(self.cost[t]));
                        (rt + total - home(l), home(l))
                    }
                    _ => (rt, 0),
                },
            };
            best = best.max(busy + tail);
            committed_sum += busy;
        }
        // Dependency chains and the work to share.
        let mut ef = vec![0u64; n];
        let mut work = committed_sum;
        for &t in &self.topo {
            if s.is_done(t) {
                continue;
            }
            let start = spec.tasks[t]
                .after
                .iter()
                .filter(|&&d| !s.is_done(d))
                .map(|&d| ef[d])
                .max()
                .unwrap_or(0);
            ef[t] = match finish[t] {
                Some(f) => f.max(start),
                None => {
                    let targeted = s.robots().iter().enumerate().any(|(r, rs)| {
                        matches!(rs.phase, Phase::Moving | Phase::Working)
                            && self.aut.target_task(s, r) == Some(t)
                    });
                    if !targeted {
                        work += self.cost[t];
                    }
                    start + self.cost[t]
                }
            };
            best = best.max(ef[t] + self.out[t]);
        }
        best.max(work.div_ceil(nr))
    }

    /// Remaining ticks of the greedy rollout from `s`, interruptions off (`None` if it
    /// deadlocks or runs too long).
    pub fn rollout(&self, s: &State) -> Option<u64> {
        let mut st = s.clone();
        let mut allowed = Vec::new();
        self.rollout_in_place(&mut st, &mut allowed)
    }

    /// [`Evaluator::rollout`] with caller buffers; `st` ends in the final state.
    pub fn rollout_in_place(&self, st: &mut State, allowed: &mut Vec<Action>) -> Option<u64> {
        self.rollout_counted(st, allowed, ROLLOUT_MAX_STEPS).0
    }

    /// The rollout of at most `max_steps` actions; its remaining ticks (as
    /// [`Evaluator::rollout_in_place`]) and the actions it took.
    fn rollout_counted(
        &self,
        st: &mut State,
        allowed: &mut Vec<Action>,
        max_steps: usize,
    ) -> (Option<u64>, u64) {
        let det = &self.det;
        let mut ticks = 0u64;
        let mut rng = NoRng;
        for i in 0..max_steps {
            if det.cycle_completed(st) {
                return (Some(ticks), i as u64);
            }
            det.allowed(st, allowed);
            if allowed.is_empty() {
                return (None, i as u64);
            }
            let a = allowed[base_rule(self, st, allowed)];
            ticks += det.step(st, a, &mut rng) as u64;
        }
        (None, max_steps as u64)
    }

    /// The state after `a` with interruptions off, and the ticks it let pass.
    pub fn after(&self, s: &State, a: Action) -> (State, u64) {
        let mut st = s.clone();
        let dt = self.det.step(&mut st, a, &mut NoRng) as u64;
        (st, dt)
    }

    /// Evaluate every action in `allowed` (both estimates).
    pub fn evaluate(&self, s: &State, allowed: &[Action]) -> Vec<ActionEval> {
        let mut buf = Vec::new();
        allowed
            .iter()
            .map(|&a| {
                let (mut st, dt) = self.after(s, a);
                let lower_bound = dt + self.lower_bound(&st);
                let rollout = self.rollout_in_place(&mut st, &mut buf).map(|x| x + dt);
                ActionEval { action: a, lower_bound, rollout }
            })
            .collect()
    }

    /// The estimate of the configured mode for action `a` in `s` (ticks; a failed
    /// rollout counts as very long).
    pub fn estimate(&self, s: &State, a: Action) -> f64 {
        let (st, dt) = self.after(s, a);
        dt as f64
            + match self.mode {
                EvalMode::LowerBound => self.lower_bound(&st) as f64,
                EvalMode::Rollout => self.rollout(&st).map_or(1e12, |x| x as f64),
            }
    }

    /// Index of the allowed action with the smallest estimate (ties: the smaller lower
    /// bound, then the first).
    pub fn best(&self, s: &State, allowed: &[Action]) -> usize {
        self.best_within(s, allowed, u64::MAX).0.unwrap_or(0)
    }

    /// [`Evaluator::best`] within `max_steps` rollout actions in all: the index
    /// (`None` when the rollouts would take more) and the steps taken (one per action
    /// evaluated, plus the rollouts' actions).
    pub fn best_within(
        &self,
        s: &State,
        allowed: &[Action],
        max_steps: u64,
    ) -> (Option<usize>, u64) {
        let mut best = (f64::INFINITY, u64::MAX, 0usize);
        let mut steps = 0u64;
        let mut buf = Vec::new();
        for (i, &a) in allowed.iter().enumerate() {
            let (mut st, dt) = self.after(s, a);
            steps += 1;
            let lb = dt + self.lower_bound(&st);
            let e = match self.mode {
                EvalMode::LowerBound => lb as f64,
                EvalMode::Rollout => {
                    let left = max_steps.saturating_sub(steps).min(ROLLOUT_MAX_STEPS as u64);
                    let (r, n) = self.rollout_counted(&mut st, &mut buf, left as usize);
                    steps += n;
                    if r.is_none() && n >= left && left < ROLLOUT_MAX_STEPS as u64 {
                        return (None, steps); // cut off by `max_steps`
                    }
                    r.map_or(1e12, |x| (x + dt) as f64)
                }
            };
            if (e, lb) < (best.0, best.1) {
                best = (e, lb, i);
            }
        }
        if steps > max_steps {
            return (None, steps);
        }
        (Some(best.2), steps)
    }

    /// Whether robot `r` still has an undone task in reach that nobody else has taken.
    pub(crate) fn has_work(&self, s: &State, r: usize) -> bool {
        self.reach[r].iter().any(|&t| {
            !s.is_done(t)
                && !s.robots().iter().enumerate().any(|(o, os)| {
                    o != r
                        && matches!(os.phase, Phase::Moving | Phase::Working)
                        && self.aut.target_task(s, o) == Some(t)
                })
        })
    }
}

/// The fixed greedy rule of the rollouts: recover a broken robot; send a robot with
/// nothing left to do home; otherwise assign the job that ends soonest (move + work);
/// otherwise let time pass; otherwise send someone home to clear the way.
pub fn base_rule(ev: &Evaluator, s: &State, allowed: &[Action]) -> usize {
    let spec = ev.aut.spec();
    let mut best = (u8::MAX, u64::MAX, 0usize);
    for (i, &a) in allowed.iter().enumerate() {
        let key = match a {
            Action::Recover { .. } => (0, 0),
            Action::Home { robot } if !ev.has_work(s, robot as usize) => (1, 0),
            Action::Assign { robot, task } => {
                let r = robot as usize;
                let rs = &s.robots()[r];
                let rsp = &spec.robots[r];
                let l = rsp.local(task as usize).unwrap_or(HOME);
                let w = if l == HOME { 0 } else { rsp.work_ticks[l as usize - 1] as u64 };
                (2, rsp.move_time(rs.loc, l) as u64 + w)
            }
            Action::Advance => (3, 0),
            Action::Home { .. } => (4, 0),
        };
        if (key.0, key.1) < (best.0, best.1) {
            best = (key.0, key.1, i);
        }
    }
    best.2
}

/// A generator that is never drawn from when interruptions are off (it answers zeros).
struct NoRng;

impl rand::RngCore for NoRng {
    fn next_u32(&mut self) -> u32 {
        0
    }
    fn next_u64(&mut self) -> u64 {
        0
    }
    fn fill_bytes(&mut self, dst: &mut [u8]) {
        dst.fill(0);
    }
}
