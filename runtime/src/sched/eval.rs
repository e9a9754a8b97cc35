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

use super::memo::HashTable;
use crate::model::automaton::{Action, Automaton, Phase, State};
use crate::model::spec::HOME;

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

/// Rollout steps one decision of the greedy scheduler may spend
/// ([`Evaluator::best_budget`]). A cell of 10 robots and 40 tasks needs well under it
/// (its rollouts mostly end in the memo after tens of steps), so it binds only on
/// larger cells; at 20 × 200 it keeps a decision at a few milliseconds.
pub const DECISION_STEPS: u64 = 10_000;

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
    /// Per robot and global task (row-major): the local location, `HOME` if out of reach.
    local: Vec<u16>,
    /// Per robot and local location (row-major): move ticks from every location to it
    /// plus its work, for the base rule's key (`base_job[r][from * L + to]`).
    base_job: Vec<Vec<u64>>,
    /// Per robot, its reach as a mask of tasks, on a cell of at most 64 tasks (empty
    /// otherwise), for [`Evaluator::has_work`].
    reach_mask: Vec<u64>,
    mode: EvalMode,
}

impl Evaluator {
    pub fn new(aut: &Automaton) -> Evaluator {
        let spec = aut.spec();
        // The same cell without interruptions, sharing `aut`'s conflict tables.
        let det = aut.with_interrupt(0.0);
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
        let mut local = vec![HOME; spec.robots.len() * n];
        let mut base_job = Vec::with_capacity(spec.robots.len());
        for (r, rsp) in spec.robots.iter().enumerate() {
            for (k, &t) in rsp.reach.iter().enumerate() {
                local[r * n + t] = (k + 1) as u16;
            }
            let l = rsp.locations();
            let mut job = vec![0u64; l * l];
            for from in 0..l {
                for to in 0..l {
                    let w = if to == HOME as usize { 0 } else { rsp.work_ticks[to - 1] as u64 };
                    job[from * l + to] = rsp.move_time(from as u16, to as u16) as u64 + w;
                }
            }
            base_job.push(job);
        }
        Evaluator {
            aut: aut.clone(),
            det,
            dist,
            cost,
            out,
            topo,
            reach: spec.robots.iter().map(|r| r.reach.clone()).collect(),
            local,
            base_job,
            reach_mask: if n <= 64 {
                spec.robots.iter().map(|r| r.reach.iter().fold(0, |m, &t| m | 1 << t)).collect()
            } else {
                Vec::new()
            },
            mode: EvalMode::Rollout,
        }
    }

    /// A budget of `steps` simulated steps, as meant for a cell of up to 10 robots and
    /// 64 tasks, scaled to this cell: divided by (robots × task words) / 10 beyond that,
    /// since a step (the shield over every robot, the done set word by word) costs about
    /// that much more. The budgets stay counts of steps (deterministic), and one that
    /// does not bind on the examples does not bind there after scaling either.
    pub fn scaled(&self, steps: u64) -> u64 {
        let spec = self.aut.spec();
        let size = (spec.robots.len() * spec.tasks.len().div_ceil(64)).max(10) as u64;
        steps.saturating_mul(10) / size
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

    /// A schedule walked on the cell without interruptions: per action of `plan`, the
    /// state it is taken in, the action, and the ticks from that state to the cycle's
    /// end along the plan. `None` unless `plan` is a complete cycle of allowed actions
    /// from the initial state.
    pub fn plan_path(&self, plan: &[Action]) -> Option<Vec<(State, Action, u64)>> {
        let det = &self.det;
        let mut s = det.initial();
        let mut allowed = Vec::new();
        let mut path = Vec::with_capacity(plan.len());
        for &a in plan {
            det.allowed(&s, &mut allowed);
            if !allowed.contains(&a) {
                return None;
            }
            let before = s.clone();
            let dt = det.step(&mut s, a, &mut NoRng) as u64;
            path.push((before, a, dt));
        }
        if !det.cycle_completed(&s) {
            return None;
        }
        let mut remaining = 0u64;
        for step in path.iter_mut().rev() {
            remaining += step.2;
            step.2 = remaining;
        }
        Some(path)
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

    /// [`Evaluator::rollout_in_place`] remembering what it learns in `memo`: every
    /// state a completed rollout passes through is stored with its remaining ticks, and
    /// a rollout that reaches a stored state stops there. The rollout is a function of
    /// its start state alone (interruptions off, a fixed rule), so the value is the one
    /// [`Evaluator::rollout`] gives; only its cost differs. Rollouts after neighbouring
    /// actions soon meet (assignments the rule would make anyway commute), so most of
    /// them end after a few steps.
    pub fn rollout_memo(&self, st: &mut State, memo: &mut RolloutMemo) -> Option<u64> {
        self.rollout_memo_within(st, memo, ROLLOUT_MAX_STEPS).flatten()
    }

    /// [`Evaluator::rollout_memo`] of at most `max_steps` simulated steps: `None` when
    /// cut off, else `Some` of the rollout's value.
    pub fn rollout_memo_within(
        &self,
        st: &mut State,
        memo: &mut RolloutMemo,
        max_steps: usize,
    ) -> Option<Option<u64>> {
        let det = &self.det;
        let mut ticks = 0u64;
        let mut rng = NoRng;
        memo.trail.clear();
        // `Some(Some(total))` completed, `Some(None)` deadlocked, `None` cut off.
        let mut end: Option<Option<u64>> = None;
        for _ in 0..max_steps.min(ROLLOUT_MAX_STEPS) {
            if det.cycle_completed(st) {
                end = Some(Some(ticks));
                break;
            }
            let h = state_hash(st);
            // The memo's slots are far from the caches: ask for them, and choose the
            // step's action while they come (wasted only on a hit, once a rollout).
            memo.prefetch(h);
            let a = self.base_action(st);
            if let Some(left) = memo.get(h) {
                memo.hits += 1;
                end = Some((left != u64::MAX).then_some(ticks + left));
                break;
            }
            memo.trail.push((h, ticks));
            let Some(a) = a else {
                end = Some(None);
                break;
            };
            ticks += det.step(st, a, &mut rng) as u64;
        }
        memo.rollouts += 1;
        memo.steps += memo.trail.len() as u64;
        // A rollout cut off by its step limit is not remembered: from a later start it
        // might complete.
        let end = end?;
        let trail = std::mem::take(&mut memo.trail);
        for (i, &(h, t)) in trail.iter().enumerate() {
            // A few inserts ahead, the slot of a later one is asked for.
            if let Some(&(ahead, _)) = trail.get(i + 4) {
                memo.new.prefetch(ahead);
            }
            memo.insert(h, end.map_or(u64::MAX, |total| total - t));
        }
        memo.trail = trail;
        Some(end)
    }

    /// The base rule's action in `s` (`None`: nothing is allowed), as
    /// `allowed[base_rule(self, s, allowed)]` but without collecting the allowed
    /// actions: the shield's actions are ranked as they are enumerated.
    fn base_action(&self, s: &State) -> Option<Action> {
        let n = self.aut.n_tasks();
        let mut best: Option<(u8, u64, Action)> = None;
        let mut targets = None;
        self.det.for_each_allowed(s, |a| {
            let key = self.base_key(s, a, n, &mut targets);
            if best.is_none_or(|b| (key.0, key.1) < (b.0, b.1)) {
                best = Some((key.0, key.1, a));
            }
            key.0 != 0 // nothing ranks before a recovery
        });
        best.map(|b| b.2)
    }

    /// The base rule's rank of action `a` in `s` (smaller first); see [`base_rule`].
    /// `targets` holds [`Evaluator::targets`] once a robot's work is asked about.
    #[inline]
    fn base_key(&self, s: &State, a: Action, n: usize, targets: &mut Option<u64>) -> (u8, u64) {
        match a {
            Action::Recover { .. } => (0, 0),
            Action::Home { robot } if !self.has_work(s, robot as usize, targets) => (1, 0),
            Action::Assign { robot, task } => {
                let r = robot as usize;
                let l = self.local.get(r * n + task as usize).copied().unwrap_or(HOME) as usize;
                let from = s.robots()[r].loc as usize;
                let locs = self.reach[r].len() + 1;
                (2, self.base_job[r][from * locs + l])
            }
            Action::Advance => (3, 0),
            Action::Home { .. } => (4, 0),
        }
    }

    /// [`Evaluator::best`] in the rollout mode with a [`RolloutMemo`]: the same choice.
    pub fn best_memo(&self, s: &State, allowed: &[Action], memo: &mut RolloutMemo) -> usize {
        self.best_budget(s, allowed, memo, u64::MAX)
    }

    /// The rollout values of the actions in `allowed` (ticks, `None`: deadlocked), at
    /// most `budget` rollout steps in all (see [`Evaluator::rank_budget`]); written into
    /// `out` as `(index, lower bound, value)`, in the order evaluated. An action left
    /// out was not evaluated.
    pub fn values_budget(
        &self,
        s: &State,
        allowed: &[Action],
        memo: &mut RolloutMemo,
        budget: u64,
        out: &mut Vec<(usize, u64, Option<u64>)>,
    ) {
        out.clear();
        let mut st = s.clone();
        // Lower bounds, and the order: the base rule's own choice first (its rollout is
        // the one from `s`, often known), then by lower bound.
        let mut order = std::mem::take(&mut memo.order);
        order.clear();
        for (i, &a) in allowed.iter().enumerate() {
            st.clone_from(s);
            let dt = self.det.step(&mut st, a, &mut NoRng) as u64;
            order.push((dt + self.lower_bound(&st), dt, i));
        }
        let first = base_rule(self, s, allowed);
        order.sort_unstable_by_key(|&(lb, _, i)| (i != first, lb, i));
        let mut spent = 0u64;
        for &(lb, dt, i) in &order {
            st.clone_from(s);
            self.det.step(&mut st, allowed[i], &mut NoRng);
            let before = memo.steps;
            // The first rollout always completes: a decision has at least one value.
            let left = if out.is_empty() {
                ROLLOUT_MAX_STEPS
            } else {
                budget.saturating_sub(spent).min(ROLLOUT_MAX_STEPS as u64) as usize
            };
            if left == 0 {
                break;
            }
            let r = self.rollout_memo_within(&mut st, memo, left);
            spent += memo.steps - before;
            match r {
                Some(v) => out.push((i, lb, v.map(|x| x + dt))),
                None if out.is_empty() => out.push((i, lb, None)),
                None => break,
            }
        }
        memo.order = order;
    }

    /// The allowed action with the best rollout among those evaluated within `budget`
    /// rollout steps (ties: the smaller lower bound, then the first). With a budget that
    /// does not bind this is [`Evaluator::best`]; one that binds evaluates the base
    /// rule's choice and then the actions of smallest lower bound, so a decision on a
    /// large cell costs a bounded number of steps (deterministically: steps, not time).
    pub fn best_budget(
        &self,
        s: &State,
        allowed: &[Action],
        memo: &mut RolloutMemo,
        budget: u64,
    ) -> usize {
        if self.mode != EvalMode::Rollout {
            return self.best(s, allowed);
        }
        let mut vals = std::mem::take(&mut memo.values);
        self.values_budget(s, allowed, memo, budget, &mut vals);
        let mut best = (f64::INFINITY, u64::MAX, usize::MAX);
        for &(i, lb, v) in &vals {
            let e = v.map_or(1e12, |x| x as f64);
            if (e, lb, i) < best {
                best = (e, lb, i);
            }
        }
        memo.values = vals;
        if best.2 == usize::MAX { 0 } else { best.2 }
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
    ///
    /// Counted rather than searched: the undone tasks in `r`'s reach, less those another
    /// robot moves to or works on (the shield lets at most one robot target a task, and
    /// a targeted task is not done), so one pass over the reach and one over the robots.
    /// On a cell of at most 64 tasks the same test in words: the reach's undone tasks
    /// less those others target (the counting below relies on the same invariant),
    /// with `targets` the state's [`Evaluator::targets`], found at the first call and
    /// kept for the other robots of the same state.
    pub(crate) fn has_work(&self, s: &State, r: usize, targets: &mut Option<u64>) -> bool {
        if let Some(&reach) = self.reach_mask.get(r) {
            let all = *targets.get_or_insert_with(|| self.targets(s));
            let own = self.target_bit(s, r);
            return reach & !s.done_words().first().copied().unwrap_or(0) & !(all & !own) != 0;
        }
        let undone = self.reach[r].iter().filter(|&&t| !s.is_done(t)).count();
        if undone == 0 {
            return false;
        }
        let n = self.aut.n_tasks();
        let taken = (0..s.robots().len())
            .filter(|&o| o != r)
            .filter_map(|o| self.target(s, o))
            .filter(|&t| self.local[r * n + t] != HOME && !s.is_done(t))
            .count();
        undone > taken
    }

    /// The task robot `o` moves to or works on.
    #[inline]
    fn target(&self, s: &State, o: usize) -> Option<usize> {
        match s.robots()[o].phase {
            Phase::Moving | Phase::Working => self.aut.target_task(s, o),
            _ => None,
        }
    }

    /// [`Evaluator::target`] as a bit of a mask (0 if none), on a cell of at most 64
    /// tasks.
    #[inline]
    fn target_bit(&self, s: &State, o: usize) -> u64 {
        self.target(s, o).map_or(0, |t| 1 << t)
    }

    /// On a cell of at most 64 tasks: the tasks robots move to or work on, as a mask.
    fn targets(&self, s: &State) -> u64 {
        (0..s.robots().len()).fold(0, |m, o| m | self.target_bit(s, o))
    }
}

/// The fixed greedy rule of the rollouts: recover a broken robot; send a robot with
/// nothing left to do home; otherwise assign the job that ends soonest (move + work);
/// otherwise let time pass; otherwise send someone home to clear the way.
pub fn base_rule(ev: &Evaluator, s: &State, allowed: &[Action]) -> usize {
    let n = ev.aut.n_tasks();
    let mut best = (u8::MAX, u64::MAX, 0usize);
    let mut targets = None;
    for (i, &a) in allowed.iter().enumerate() {
        let key = ev.base_key(s, a, n, &mut targets);
        if (key.0, key.1) < (best.0, best.1) {
            best = (key.0, key.1, i);
            if key.0 == 0 {
                break; // nothing ranks before a recovery
            }
        }
    }
    best.2
}

/// What rollouts have found, for [`Evaluator::rollout_memo`]: remaining ticks per
/// state (`u64::MAX`: the rollout deadlocks), keyed by a 64-bit hash of the state.
///
/// A hash, not the packed state, keeps an entry at 16 bytes; two states of one cell
/// share a hash with probability about n² / 2⁶⁵ for n entries (below 10⁻⁶ at the
/// default capacity), and a shared hash would only misvalue one rollout, a heuristic.
/// Memory is bounded: two generations of at most `cap / 2` entries each; when the
/// newer is full, the older is dropped and the newer takes its place, so the states of
/// recent rollouts (the ones learning and search come back to) stay.
#[derive(Clone)]
pub struct RolloutMemo {
    new: HashTable,
    old: HashTable,
    trail: Vec<(u64, u64)>,
    order: Vec<(u64, u64, usize)>,
    values: Vec<(usize, u64, Option<u64>)>,
    cap: usize,
    /// Whether the memo reached its capacity (and dropped a generation).
    pub full: bool,
    /// Rollouts run, steps they simulated, and rollouts ended early by a stored state.
    pub rollouts: u64,
    pub steps: u64,
    pub hits: u64,
}

/// Entries a [`RolloutMemo`] holds by default (about 64 MB).
pub const MEMO_CAP: usize = 1 << 22;

impl RolloutMemo {
    pub fn new(cap: usize) -> RolloutMemo {
        RolloutMemo {
            new: HashTable::new(),
            old: HashTable::new(),
            trail: Vec::new(),
            order: Vec::new(),
            values: Vec::new(),
            cap: cap.max(2),
            full: false,
            rollouts: 0,
            steps: 0,
            hits: 0,
        }
    }

    fn get(&self, h: u64) -> Option<u64> {
        self.new.get(h).or_else(|| self.old.get(h))
    }

    /// Ask for the slots [`RolloutMemo::get`] of `h` will read (both generations').
    #[inline]
    fn prefetch(&self, h: u64) {
        self.new.prefetch(h);
        self.old.prefetch(h);
    }

    fn insert(&mut self, h: u64, v: u64) {
        if self.new.len() >= self.cap / 2 {
            self.full = true;
            // The older generation's table becomes the newer, emptied: it held as
            // many entries, so it needs no growing and its pages are in place.
            std::mem::swap(&mut self.new, &mut self.old);
            self.new.clear_for(self.cap / 2);
        }
        self.new.insert(h, v);
    }

    /// Stored states.
    pub fn len(&self) -> usize {
        self.new.len() + self.old.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A 64-bit hash of a state: each robot's part as one word, the done words, mixed
/// (multiply and rotate per word, a final avalanche). Cheaper than the derived `Hash`
/// through a hasher, which the rollouts call once per step.
fn state_hash(s: &State) -> u64 {
    const K: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut h = 0x243f_6a88_85a3_08d3u64;
    let mut mix = |w: u64| {
        h = (h ^ w).wrapping_mul(K).rotate_left(29);
    };
    for rs in s.robots() {
        mix(rs.loc as u64
            | (rs.tgt.map_or(0, |t| t as u64 + 1) << 16)
            | ((rs.phase as u64) << 32)
            | ((rs.rt as u64) << 35));
    }
    for &w in s.done_words() {
        mix(w);
    }
    // A final avalanche (the one of MurmurHash3's 64-bit finaliser).
    h ^= h >> 33;
    h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
    h ^= h >> 33;
    h = h.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
    h ^ (h >> 33)
}

impl Default for RolloutMemo {
    fn default() -> Self {
        RolloutMemo::new(MEMO_CAP)
    }
}

/// A generator that is never drawn from when interruptions are off (it answers zeros).
pub(crate) struct NoRng;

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
