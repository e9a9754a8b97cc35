//! The incumbent side of [`crate::search`]: schedules in a compact form, a decoder
//! that turns one into actions under the shield, and a local search over the compact
//! form (late-acceptance hill climbing over large neighbourhoods), run as a portfolio
//! of seeded streams on several threads.
//!
//! # The compact form
//! A [`Plan`] says which robot does each task and gives the tasks one priority order.
//! Each robot works through its own tasks in that order. Two flags per task let a
//! plan ask for waiting: a held task starts only once every task before it in the
//! order has started, and a task may be reached by way of home (out of the others'
//! way).
//!
//! # The decoder
//! [`Decoder::run`] simulates the cell from the start state, taking only actions that
//! [`Automaton::allowed`] returns, so every decoded schedule is valid by construction
//! (the search replays it through the shield and the monitor all the same). In every
//! state it takes, among the allowed zero-time actions:
//! 1. a `recover` of a broken robot;
//! 2. the assign of a robot's next task (the most urgent one first, by the order;
//!    a held task not before all tasks ranked above it have started; first the way
//!    home for a task reached by way of home);
//! 3. a robot's way home once its tasks are all done;
//!
//! and otherwise lets time pass. When nothing is allowed but sending robots home (no
//! robot busy, no next task startable: some robot standing at a task blocks the move
//! another one needs), it sends home the standing robot whose next task is the least
//! urgent, and goes on. A plan whose decoding deadlocks or runs past its bound of
//! actions decodes to nothing. Each action taken counts one step of the budget.
//!
//! # The local search
//! The start plans are the incumbent's (its assigns, in order, are a plan), a
//! constructed one and reroutes of both (their routes improved with the conflicts
//! relaxed away, [`Moves::reroute`]); stream `k` starts from the `k`-th best of those
//! not far behind the best. Each stream repeatedly changes the current plan by one
//! random move, decodes it, and keeps it if it is no worse than the plan of some
//! iterations ago (late acceptance) or than the current one. Cost: the cycle time first, then the sum of the squares
//! of the robots' end times (which gives the search a slope across schedules of
//! equal cycle time). Moves: shift one task to another place in the order; give a
//! task to another robot that reaches it (and shift it a little); swap two tasks in
//! the order; exchange the robots of two tasks; move a block of tasks; set or clear
//! a task's flag; ruin and recreate (take out a few related tasks and put them back
//! where an estimate from the current schedule's timing says they cost least,
//! [`Moves::ruin_recreate`]).
//!
//! # Determinism
//! The search runs in epochs. In an epoch each of `threads` streams climbs a fixed
//! number of steps on from where it stood (a stream whose best has not improved for
//! ten epochs starts again from the best plan of all, after a few random moves), with
//! the generator
//! [`crate::sim::path_rng`]`(seed, epoch * threads + stream)`; after the epoch the
//! best plan of the streams is taken, ties to the lower stream. So the result depends
//! on the seed, the step budget and the thread count, never on which thread finishes
//! first; only a time limit (which cuts an epoch short) makes it depend on the machine.

use crate::automaton::{Action, Automaton, Phase, State};
use crate::search::{Budget, take};
use crate::spec::{CellSpec, HOME, LocalLoc};
use rand::Rng;

/// Decoded actions per step of the search's budget: a decoded action computes no bound
/// and asks the guards of a few actions only, about an eighth of the work of a state
/// the exact search generates (measured at 10 x 40).
pub const ACTIONS_PER_STEP: u64 = 8;

/// The most actions a decoded schedule may take: a task's assign and its end, the
/// robots' ways home, and room for waiting and the ways home that clear the way.
pub fn max_decode_actions(aut: &Automaton) -> usize {
    16 * (aut.n_tasks() + aut.n_robots()) + 100
}

/// Not planned: the task is done or in progress in the start state.
pub const UNPLANNED: u32 = u32::MAX;

/// A schedule in compact form.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Plan {
    /// Per task: the robot that does it ([`UNPLANNED`]: done or in progress at the
    /// start).
    pub robot_of: Vec<u32>,
    /// The planned tasks, most urgent first.
    pub order: Vec<u32>,
    /// Per task: [`HOLD`] and [`VIA_HOME`] bits.
    pub flags: Vec<u8>,
}

/// A task flag: it starts only once every task before it in the order has started.
pub const HOLD: u8 = 1;
/// A task flag: its robot goes home before it (out of the others' way).
pub const VIA_HOME: u8 = 2;

impl Plan {
    /// Robot `r`'s tasks, in the plan's order.
    pub fn tasks_of(&self, r: usize) -> impl Iterator<Item = u32> + '_ {
        self.order.iter().copied().filter(move |&t| self.robot_of[t as usize] == r as u32)
    }

    /// The plan of a schedule: each assign's robot, in the order of the assigns (a
    /// task assigned twice, after an interruption, counts at its last assign).
    pub fn from_actions(n_tasks: usize, actions: &[Action]) -> Plan {
        let mut robot_of = vec![UNPLANNED; n_tasks];
        let mut last = vec![usize::MAX; n_tasks];
        for (i, a) in actions.iter().enumerate() {
            if let Action::Assign { robot, task } = *a {
                if let Some(r) = robot_of.get_mut(task as usize) {
                    *r = robot;
                    last[task as usize] = i;
                }
            }
        }
        let mut order: Vec<u32> =
            (0..n_tasks as u32).filter(|&t| robot_of[t as usize] != UNPLANNED).collect();
        order.sort_by_key(|&t| last[t as usize]);
        Plan { robot_of, order, flags: vec![0; n_tasks] }
    }
}

/// The cost of a decoded plan: cycle ticks, then the sum of the squares of the ticks
/// at which the robots are back home for good (smaller when the work is spread
/// evenly).
pub type Cost = (u64, u64);

/// Decodes plans into schedules from one start state; holds its scratch space.
pub struct Decoder<'a> {
    aut: &'a Automaton,
    start: &'a State,
    max_actions: usize,
    s: State,
    seq: Vec<Vec<u32>>,
    ptr: Vec<usize>,
    rank: Vec<u32>,
    /// Per robot: when it is back home for good in the last decoded schedule.
    ends: Vec<u64>,
    /// Per rank: whether that task has started.
    started: Vec<bool>,
    /// When the tasks started and finished in the last decoded schedule.
    timing: Timing,
}

/// When things happened in a decoded schedule: what the guided moves (see
/// [`Moves::ruin_recreate`]) read to choose where a task goes. Advisory only: a move
/// may read the timing of a plan it has changed since, and then merely chooses worse.
#[derive(Clone, Debug, Default)]
pub(crate) struct Timing {
    /// Per task: the tick of its assign (`u64::MAX` if not assigned).
    assigned: Vec<u64>,
    /// Per task: the tick its work ends (the move and the work follow the assign
    /// without waiting).
    done: Vec<u64>,
    /// Per robot: when it is back home for good.
    end: Vec<u64>,
}

impl<'a> Decoder<'a> {
    pub fn new(aut: &'a Automaton, start: &'a State, max_actions: usize) -> Decoder<'a> {
        Decoder {
            aut,
            start,
            max_actions,
            s: start.clone(),
            seq: vec![Vec::new(); aut.n_robots()],
            ptr: vec![0; aut.n_robots()],
            rank: vec![u32::MAX; aut.n_tasks()],
            ends: vec![0; aut.n_robots()],
            started: Vec::new(),
            timing: Timing::default(),
        }
    }

    /// The timing of the last decode (of its schedule when it returned a cost).
    pub(crate) fn timing(&self) -> &Timing {
        &self.timing
    }

    /// Decode `plan` (see the module documentation): its cost, or `None` when it
    /// deadlocks, runs past the bound of actions or the budget. With `record`, the
    /// actions taken are written there (cleared first).
    pub(crate) fn run(
        &mut self,
        plan: &Plan,
        budget: &mut Budget,
        mut record: Option<&mut Vec<Action>>,
    ) -> Option<Cost> {
        let aut = self.aut;
        for q in &mut self.seq {
            q.clear();
        }
        for (i, &t) in plan.order.iter().enumerate() {
            let r = plan.robot_of[t as usize];
            self.seq[r as usize].push(t);
            self.rank[t as usize] = i as u32;
        }
        self.ptr.iter_mut().for_each(|p| *p = 0);
        if let Some(rec) = record.as_deref_mut() {
            rec.clear();
        }
        self.s.clone_from(self.start);
        let n = plan.order.len() as u64;
        self.ends.iter_mut().for_each(|e| *e = 0);
        self.started.clear();
        self.started.resize(plan.order.len(), false);
        let tm = &mut self.timing;
        tm.assigned.clear();
        tm.assigned.resize(aut.n_tasks(), u64::MAX);
        tm.done.clear();
        tm.done.resize(aut.n_tasks(), u64::MAX);
        // Tasks started: all those ranked below `prefix`.
        let mut prefix = 0usize;
        let mut g = 0u64;
        for _ in 0..self.max_actions {
            if aut.cycle_completed(&self.s) {
                let spread = self.ends.iter().map(|&e| e * e).sum();
                self.timing.end.clone_from(&self.ends);
                return Some((g, spread));
            }
            if !budget.spend(1) {
                return None;
            }
            // The guards of the few actions the plan wants, not the whole shield.
            let mut pick: Option<(u64, Action)> = None;
            let mut busy = false;
            for (r, rs) in self.s.robots().iter().enumerate() {
                let robot = r as u32;
                let (key, a) = match rs.phase {
                    Phase::Broken => (0, Action::Recover { robot }),
                    Phase::Idle => match self.seq[r].get(self.ptr[r]) {
                        Some(&task) => {
                            let (k, f) = (self.rank[task as usize], plan.flags[task as usize]);
                            if f & HOLD != 0 && prefix < k as usize {
                                continue;
                            }
                            let a = if f & VIA_HOME != 0 && rs.loc != HOME {
                                Action::Home { robot }
                            } else {
                                Action::Assign { robot, task }
                            };
                            (1 + k as u64, a)
                        }
                        None if rs.loc != HOME => (2 + n + r as u64, Action::Home { robot }),
                        None => continue,
                    },
                    _ => {
                        busy = true;
                        continue;
                    }
                };
                if pick.is_none_or(|(k, _)| key < k) && aut.allows(&self.s, a) {
                    pick = Some((key, a));
                }
            }
            let a = match pick {
                Some((_, a)) => a,
                None if busy => Action::Advance,
                None => {
                    // Stuck: send home the standing robot whose next task is the least
                    // urgent.
                    let mut best: Option<(u32, Action)> = None;
                    for (r, rs) in self.s.robots().iter().enumerate() {
                        let Some(&t) = self.seq[r].get(self.ptr[r]) else { continue };
                        let a = Action::Home { robot: r as u32 };
                        if rs.phase == Phase::Idle
                            && best.is_none_or(|(bk, _)| self.rank[t as usize] > bk)
                            && aut.allows(&self.s, a)
                        {
                            best = Some((self.rank[t as usize], a));
                        }
                    }
                    best?.1
                }
            };
            if let Action::Assign { robot, task } = a {
                let rs = &aut.spec().robots[robot as usize];
                let l = rs.local(task as usize).expect("an allowed assign's task is in reach");
                let t = task as usize;
                self.timing.assigned[t] = g;
                let from = self.s.robots()[robot as usize].loc;
                self.timing.done[t] =
                    g + rs.move_time(from, l) as u64 + rs.work_ticks[l as usize - 1] as u64;
            }
            let dt = take(aut, &mut self.s, a);
            match a {
                Action::Assign { robot, task } => {
                    self.ptr[robot as usize] += 1;
                    self.started[self.rank[task as usize] as usize] = true;
                    while prefix < self.started.len() && self.started[prefix] {
                        prefix += 1;
                    }
                }
                Action::Home { robot } | Action::Recover { robot } => {
                    let r = robot as usize;
                    self.ends[r] = g + self.s.robots()[r].rt as u64;
                }
                Action::Advance => {}
            }
            g += dt;
            if let Some(rec) = record.as_deref_mut() {
                rec.push(a);
            }
        }
        None
    }
}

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

/// What the moves know of the cell, shared by the streams.
struct Moves<'a> {
    spec: &'a CellSpec,
    /// Per task: the robots that reach it.
    capable: Vec<Vec<u32>>,
    /// Per task: the other tasks that some robot reaches along with it, nearest first
    /// (by the quickest move between the two of a robot that reaches both).
    near: Vec<Vec<u32>>,
    /// The mean work of a task, in ticks (the scale of the insertion's noise).
    mean_work: u64,
    /// Per robot: where it stands in the start state (where its route begins).
    from: Vec<LocalLoc>,
    /// The tasks in an order that puts each after its dependencies.
    topo: Vec<usize>,
}

impl<'a> Moves<'a> {
    fn new(aut: &'a Automaton, start: &State) -> Moves<'a> {
        let spec = aut.spec();
        let n = aut.n_tasks();
        let mut capable = vec![Vec::new(); n];
        let mut dist = vec![u32::MAX; n * n];
        let (mut work, mut works) = (0u64, 0u64);
        for (r, rs) in spec.robots.iter().enumerate() {
            for (i, &t) in rs.reach.iter().enumerate() {
                capable[t].push(r as u32);
                work += rs.work_ticks[i] as u64;
                works += 1;
                for (j, &u) in rs.reach.iter().enumerate() {
                    let m = rs.move_time(i as LocalLoc + 1, j as LocalLoc + 1);
                    let d = &mut dist[t * n + u];
                    *d = (*d).min(m);
                }
            }
        }
        let near = (0..n)
            .map(|t| {
                let mut v: Vec<u32> = (0..n as u32)
                    .filter(|&u| u as usize != t && dist[t * n + u as usize] != u32::MAX)
                    .collect();
                v.sort_by_key(|&u| (dist[t * n + u as usize], u));
                v
            })
            .collect();
        let from = start.robots().iter().map(|rs| rs.loc).collect();
        Moves { spec, capable, near, mean_work: work / works.max(1), from, topo: spec.topo_order() }
    }

    /// Change `p` by one random move (the module documentation lists them); `tm` is
    /// the timing of `p`'s schedule (or of one near it), for the guided moves.
    fn perturb(&self, p: &mut Plan, tm: &Timing, rng: &mut impl Rng) {
        let n = p.order.len();
        if n < 2 {
            if n == 1 {
                self.reassign(p, 0, rng);
            }
            return;
        }
        match rng.random_range(0..100u32) {
            0..8 => {
                let t = p.order[rng.random_range(0..n)] as usize;
                p.flags[t] ^= HOLD;
            }
            8..12 => {
                let t = p.order[rng.random_range(0..n)] as usize;
                p.flags[t] ^= VIA_HOME;
            }
            12..32 => {
                let i = rng.random_range(0..n);
                let j = near(i, n, rng);
                let t = p.order.remove(i);
                p.order.insert(j.min(n - 1), t);
            }
            32..50 => {
                let i = rng.random_range(0..n);
                self.reassign(p, i, rng);
            }
            50..60 => {
                let i = rng.random_range(0..n);
                let j = near(i, n, rng);
                p.order.swap(i, j);
            }
            60..70 => {
                // Exchange the robots of two tasks (each reachable by the other's robot).
                let i = rng.random_range(0..n);
                let ti = p.order[i] as usize;
                let ri = p.robot_of[ti];
                for _ in 0..8 {
                    let j = near(i, n, rng);
                    let tj = p.order[j] as usize;
                    let rj = p.robot_of[tj];
                    if rj != ri && self.capable[ti].contains(&rj) && self.capable[tj].contains(&ri)
                    {
                        p.robot_of[ti] = rj;
                        p.robot_of[tj] = ri;
                        if rng.random_bool(0.5) {
                            p.order.swap(i, j);
                        }
                        break;
                    }
                }
            }
            70..78 => {
                // Move a block of tasks.
                let len = rng.random_range(2..=(n / 2).clamp(2, 8));
                let i = rng.random_range(0..=n - len);
                let block: Vec<u32> = p.order.drain(i..i + len).collect();
                let j = rng.random_range(0..=p.order.len());
                for (k, t) in block.into_iter().enumerate() {
                    p.order.insert(j + k, t);
                }
            }
            _ => self.ruin_recreate(p, tm, rng),
        }
    }

    /// Reroute: improve the plan's routes with the conflicts, the dependencies and the
    /// order's priorities relaxed away, then order the tasks by when their robots
    /// would reach them. The decoded schedules of good plans wait little (their
    /// robots rarely block one another), so their cycle is about their longest
    /// route; and a route is evaluated in a few table reads where a decode simulates
    /// the whole cell, so this climbs many thousands of times further per
    /// millisecond. Moves: put one task where it lengthens a robot's route least
    /// (its own or another that reaches it); exchange two tasks of two robots, each
    /// put where it fits best. Accepted by late acceptance on the longest route, then
    /// the sum of the squares of the routes. Flags are cleared.
    fn reroute(&self, p: &mut Plan, iters: u32, rng: &mut impl Rng) {
        let spec = self.spec;
        let nr = spec.robots.len();
        let planned = p.order.len();
        if planned == 0 {
            return;
        }
        let from = &self.from;
        let mut seq: Vec<Vec<u32>> = vec![Vec::new(); nr];
        for &t in &p.order {
            seq[p.robot_of[t as usize] as usize].push(t);
        }
        let mut len: Vec<u64> = (0..nr).map(|r| self.route(r, from[r], &seq[r])).collect();
        let cost = |len: &[u64]| -> Cost {
            (len.iter().copied().max().unwrap_or(0), len.iter().map(|&l| l * l).sum())
        };
        let mut cur = cost(&len);
        let mut hist = [cur; 32];
        let (mut best, mut best_seq) = (cur, seq.clone());
        let (mut qa, mut qb) = (Vec::new(), Vec::new());
        for it in 0..iters as usize {
            let t = p.order[rng.random_range(0..planned)];
            let a = p.robot_of[t as usize] as usize;
            let caps = &self.capable[t as usize];
            let b = caps[rng.random_range(0..caps.len())] as usize;
            qa.clone_from(&seq[a]);
            qa.retain(|&u| u != t);
            let (la, lb);
            if b == a || rng.random_bool(0.5) {
                // Relocate `t` (maybe within its own route).
                if b == a {
                    la = self.insert_best(b, from[b], &mut qa, t);
                    lb = la;
                } else {
                    la = self.route(a, from[a], &qa);
                    qb.clone_from(&seq[b]);
                    lb = self.insert_best(b, from[b], &mut qb, t);
                }
            } else {
                // Exchange `t` with a task of `b` that `a` reaches.
                let fits: Vec<u32> = seq[b]
                    .iter()
                    .copied()
                    .filter(|&u| self.capable[u as usize].contains(&(a as u32)))
                    .collect();
                if fits.is_empty() {
                    continue;
                }
                let u = fits[rng.random_range(0..fits.len())];
                qb.clone_from(&seq[b]);
                qb.retain(|&x| x != u);
                la = self.insert_best(a, from[a], &mut qa, u);
                lb = self.insert_best(b, from[b], &mut qb, t);
            }
            let (oa, ob) = (len[a], len[b]);
            len[a] = la;
            len[b] = lb;
            let c = cost(&len);
            let v = it % hist.len();
            if c <= cur || c <= hist[v] {
                cur = c;
                std::mem::swap(&mut seq[a], &mut qa);
                if b != a {
                    std::mem::swap(&mut seq[b], &mut qb);
                }
                for &x in seq[a].iter().chain(&seq[b]) {
                    p.robot_of[x as usize] = if seq[a].contains(&x) { a as u32 } else { b as u32 };
                }
                if c < best {
                    best = c;
                    best_seq.clone_from(&seq);
                }
            } else {
                len[a] = oa;
                len[b] = ob;
            }
            hist[v] = cur;
        }
        // The order: by when each robot would reach its tasks along its route.
        let mut at = vec![0u64; p.robot_of.len()];
        for (r, q) in best_seq.iter().enumerate() {
            let rs = &spec.robots[r];
            let (mut l0, mut clock) = (from[r], 0u64);
            for &t in q {
                let l = rs.local(t as usize).expect("in reach");
                at[t as usize] = clock;
                clock += rs.move_time(l0, l) as u64 + rs.work_ticks[l as usize - 1] as u64;
                l0 = l;
                p.robot_of[t as usize] = r as u32;
                p.flags[t as usize] = 0;
            }
        }
        // A task comes after its dependencies (which the routes ignored): with every
        // robot working through its tasks in an order that respects them, no robot
        // waits for a task queued behind another robot's waiting one.
        for &t in &self.topo {
            let deps = &self.spec.tasks[t].after;
            at[t] = deps.iter().map(|&d| at[d] + 1).fold(at[t], u64::max);
        }
        p.order.sort_by_key(|&t| (at[t as usize], p.robot_of[t as usize], t));
    }

    /// The length of robot `r`'s route from `from` through `seq` and home.
    fn route(&self, r: usize, from: LocalLoc, seq: &[u32]) -> u64 {
        let rs = &self.spec.robots[r];
        let (mut at, mut len) = (from, 0u64);
        for &t in seq {
            let l = rs.local(t as usize).expect("a planned task is in its robot's reach");
            len += rs.move_time(at, l) as u64 + rs.work_ticks[l as usize - 1] as u64;
            at = l;
        }
        len + rs.move_time(at, HOME) as u64
    }

    /// Insert `t` into robot `r`'s route `seq` (from `from`) where it lengthens it
    /// least; the new length.
    fn insert_best(&self, r: usize, from: LocalLoc, seq: &mut Vec<u32>, t: u32) -> u64 {
        let rs = &self.spec.robots[r];
        let l = rs.local(t as usize).expect("a capable robot reaches the task");
        let w = rs.work_ticks[l as usize - 1] as u64;
        let base = self.route(r, from, seq);
        let mut prev = from;
        let mut best = (u64::MAX, 0usize);
        for j in 0..=seq.len() {
            let next = match seq.get(j) {
                Some(&u) => rs.local(u as usize).expect("in reach"),
                None => HOME,
            };
            let delta = (rs.move_time(prev, l) as u64 + w + rs.move_time(l, next) as u64)
                .saturating_sub(rs.move_time(prev, next) as u64);
            if delta < best.0 {
                best = (delta, j);
            }
            prev = next;
        }
        seq.insert(best.1, t);
        base + best.0
    }

    /// Give the task at position `i` to another robot that reaches it; now and then
    /// shift it too.
    fn reassign(&self, p: &mut Plan, i: usize, rng: &mut impl Rng) {
        let t = p.order[i] as usize;
        let c = &self.capable[t];
        if c.len() > 1 {
            let k = rng.random_range(0..c.len() - 1);
            let r = if c[k] == p.robot_of[t] { c[c.len() - 1] } else { c[k] };
            p.robot_of[t] = r;
        }
        if rng.random_bool(0.5) {
            let n = p.order.len();
            let j = near(i, n, rng);
            let x = p.order.remove(i);
            p.order.insert(j.min(n - 1), x);
        }
    }

    /// Ruin and recreate: take a few related tasks out of the plan and put them back
    /// one by one where they cost least by an estimate, which one decode then checks
    /// (the moves above change one or two tasks blindly; this one rebuilds a corner
    /// of the schedule with sense).
    ///
    /// The tasks taken out are one of: a task and its nearest neighbours (tasks that
    /// the same robots could trade); tasks of the robot that ends last and their
    /// neighbours (work to hand over to robots with time to spare); the tasks assigned
    /// nearest in time to one task (a slice of the schedule).
    ///
    /// The estimate of a robot's end is the length of its route (its moves and work,
    /// home to home, as the order sequences its tasks) plus the waiting it had in
    /// `tm`'s schedule; a task goes to the robot and the place in its sequence that
    /// end it soonest, with a little noise so that a repeated move may land
    /// differently, and into the order where its robot would be free for it.
    fn ruin_recreate(&self, p: &mut Plan, tm: &Timing, rng: &mut impl Rng) {
        let spec = self.spec;
        let (n, nr) = (p.robot_of.len(), spec.robots.len());
        let planned = p.order.len();
        let timed = tm.assigned.len() == n && tm.end.len() == nr;
        let k = rng.random_range(2..=(planned / 4).clamp(2, 8));
        let mut out: Vec<u32> = Vec::with_capacity(k);
        let nearest = |out: &mut Vec<u32>, t0: u32| {
            out.push(t0);
            for &u in &self.near[t0 as usize] {
                if out.len() >= k {
                    break;
                }
                if p.robot_of[u as usize] != UNPLANNED && !out.contains(&u) {
                    out.push(u);
                }
            }
        };
        match if timed { rng.random_range(0..3u32) } else { 0 } {
            0 => nearest(&mut out, p.order[rng.random_range(0..planned)]),
            1 => {
                let last = (0..nr).max_by_key(|&r| (tm.end[r], std::cmp::Reverse(r))).unwrap_or(0);
                let mine: Vec<u32> = p.tasks_of(last).collect();
                if mine.is_empty() {
                    return;
                }
                nearest(&mut out, mine[rng.random_range(0..mine.len())]);
            }
            _ => {
                let t0 = p.order[rng.random_range(0..planned)] as usize;
                let at = tm.assigned[t0];
                let mut by_time = p.order.clone();
                by_time.sort_by_key(|&u| (tm.assigned[u as usize].abs_diff(at), u));
                out.extend_from_slice(&by_time[..k.min(planned)]);
            }
        }
        // The robots' sequences, routes and waits before and after the ruin.
        let route = |r: usize, seq: &[u32]| self.route(r, self.from[r], seq);
        let mut seq: Vec<Vec<u32>> = vec![Vec::new(); nr];
        for &t in &p.order {
            seq[p.robot_of[t as usize] as usize].push(t);
        }
        let wait: Vec<u64> = (0..nr)
            .map(|r| if timed { tm.end[r].saturating_sub(route(r, &seq[r])) } else { 0 })
            .collect();
        for q in &mut seq {
            q.retain(|t| !out.contains(t));
        }
        p.order.retain(|t| !out.contains(t));
        let mut len: Vec<u64> = (0..nr).map(|r| route(r, &seq[r])).collect();
        // Per task, when it is assigned and done: as decoded for the tasks kept, as
        // estimated for those put back.
        let (mut key, mut done) = if timed {
            (tm.assigned.clone(), tm.done.clone())
        } else {
            // Untimed: the order's ranks stand in for the times.
            let mut key = vec![0u64; n];
            for (i, &t) in p.order.iter().enumerate() {
                key[t as usize] = i as u64;
            }
            (key.clone(), key)
        };
        let noise = if rng.random_bool(0.5) { 0 } else { self.mean_work / 2 + 1 };
        // Put back in a random order.
        for i in (1..out.len()).rev() {
            out.swap(i, rng.random_range(0..=i));
        }
        for &t in &out {
            let mut best: Option<(u64, u32, usize, u64)> = None;
            for &r in &self.capable[t as usize] {
                let ru = r as usize;
                let rs = &spec.robots[ru];
                let l = rs.local(t as usize).expect("a capable robot reaches the task");
                let w = rs.work_ticks[l as usize - 1] as u64;
                let mut prev = self.from[ru];
                for j in 0..=seq[ru].len() {
                    let next = match seq[ru].get(j) {
                        Some(&u) => rs.local(u as usize).expect("in reach"),
                        None => HOME,
                    };
                    let delta = (rs.move_time(prev, l) as u64 + w + rs.move_time(l, next) as u64)
                        .saturating_sub(rs.move_time(prev, next) as u64);
                    let score = len[ru] + wait[ru] + delta + rng.random_range(0..=noise);
                    if best.is_none_or(|b| score < b.0) {
                        best = Some((score, r, j, delta));
                    }
                    prev = next;
                }
            }
            let Some((_, r, j, delta)) = best else { continue };
            let ru = r as usize;
            let rs = &spec.robots[ru];
            let l = rs.local(t as usize).expect("in reach");
            // Free for it when the task before it is done (at the start if none).
            let (free, from) = match j.checked_sub(1).map(|i| seq[ru][i]) {
                Some(u) => (done[u as usize], rs.local(u as usize).expect("in reach")),
                None => (0, self.from[ru]),
            };
            key[t as usize] = free;
            done[t as usize] =
                free + rs.move_time(from, l) as u64 + rs.work_ticks[l as usize - 1] as u64;
            seq[ru].insert(j, t);
            len[ru] += delta;
            let at = p.order.iter().position(|&u| key[u as usize] > free).unwrap_or(p.order.len());
            p.order.insert(at, t);
            p.robot_of[t as usize] = r;
            p.flags[t as usize] = 0;
        }
    }
}

/// A position near `i` (within a few places) or, one time in four, anywhere.
fn near(i: usize, n: usize, rng: &mut impl Rng) -> usize {
    if rng.random_range(0..4u32) == 0 {
        return rng.random_range(0..n);
    }
    let w = 6usize.min(n - 1).max(1);
    let lo = i.saturating_sub(w);
    let hi = (i + w).min(n - 1);
    rng.random_range(lo..=hi)
}

/// Decodes per stream and epoch at most (the streams share their best plan this
/// often).
const EPOCH_DECODES: u64 = 400;

/// Late-acceptance history length.
const HISTORY: usize = 64;

/// The worst start plan a stream starts from, as a fraction of the best start's
/// cycle (see [`improve`]).
const START_SPREAD: (u64, u64) = (3, 2);

/// Reroutes of each of the first start plans (see [`improve`]).
const REROUTES: usize = 4;

/// Iterations of a start plan's reroute: enough to settle the routes of a few
/// hundred tasks (a few milliseconds at 10 x 40).
const REROUTE_ITERS: u32 = 20_000;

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
    // The start plans: the incumbent's, a constructed one, and reroutes of both
    // (see [`Moves::reroute`]: other corners of the space, which decode worse at
    // first, since their robots block one another, but climb to schedules of their
    // own).
    let mut cands = vec![construct(aut, start)];
    if let Some(a) = init {
        cands.insert(0, Plan::from_actions(aut.n_tasks(), a));
    }
    let mut rng = crate::sim::path_rng(opts.seed, u64::MAX);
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
        let c = dec.run(&p, &mut budget, None);
        unit = unit.max(before - budget.left());
        if let Some(c) = c {
            starts.push((p, c));
        }
    }
    // Best first, ties in the order above.
    starts.sort_by_key(|s| s.1);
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
            timed_out |= b.hit == Some(crate::search::Limit::Time);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::automaton::tests::dense_cell;
    use crate::search::{SearchOptions, optimal, replay};

    /// Plans of schedules found by the search, and random plans around them, decode to
    /// schedules that the shield allows step by step and that complete the cycle in the
    /// ticks the decoder reports; none beats the proven optimum.
    #[test]
    fn decoded_plans_are_valid_schedules() {
        for (seed, robots, tasks, density) in [(2, 4, 12, 0.05), (5, 3, 10, 0.2), (3, 3, 70, 0.02)]
        {
            let mut spec = dense_cell(seed, robots, tasks, density);
            spec.set_interrupt(0.0);
            let aut = Automaton::new(&spec).unwrap();
            let start = aut.initial();
            let opts =
                SearchOptions { max_steps: Some(200_000), improve: false, ..Default::default() };
            let r = optimal(&aut, &opts).unwrap();
            let Some(best) = r.cycle_ticks else { continue };
            let floor = if r.proven { best } else { r.lower_bound_ticks };
            let mut dec = Decoder::new(&aut, &start, max_decode_actions(&aut));
            let moves = Moves::new(&aut, &start);
            let mut rng = crate::sim::path_rng(seed, 0);
            let mut plan = Plan::from_actions(aut.n_tasks(), &r.actions);
            let mut acts = Vec::new();
            let mut tm = Timing::default();
            let (mut complete, mut tried) = (0, 0);
            for i in 0..300 {
                if i > 0 {
                    moves.perturb(&mut plan, &tm, &mut rng);
                }
                tried += 1;
                let Some(c) = dec.run(&plan, &mut Budget::unlimited(), Some(&mut acts)) else {
                    continue;
                };
                tm.clone_from(dec.timing());
                complete += 1;
                let rp = replay(&aut, &acts).unwrap_or_else(|e| panic!("{}: {e}", spec.name));
                assert!(rp.completed);
                assert_eq!(rp.ticks, c.0);
                assert!(c.0 >= floor, "decoded {} below the bound {floor}", c.0);
            }
            // Dense conflicts (and tasks put before their own dependencies) make many
            // random plans deadlock; some must decode.
            assert!(complete >= 5, "{seed}: only {complete} of {tried} plans decoded");
        }
    }

    /// The local search never returns a schedule worse than its start, and the same
    /// options give the same schedule.
    #[test]
    fn improve_is_deterministic_and_no_worse_than_its_start() {
        let mut spec = dense_cell(2, 4, 12, 0.05);
        spec.set_interrupt(0.0);
        let aut = Automaton::new(&spec).unwrap();
        let start = aut.initial();
        let plan = construct(&aut, &start);
        let mut dec = Decoder::new(&aut, &start, max_decode_actions(&aut));
        let mut init = Vec::new();
        let c0 = dec.run(&plan, &mut Budget::unlimited(), Some(&mut init)).expect("decodes").0;
        let opts = LnsOptions { seed: 3, threads: 2, max_steps: 200_000, floor: 0, deadline: None };
        let a = improve(&aut, &start, Some(&init), &opts, &mut Budget::unlimited()).unwrap();
        let b = improve(&aut, &start, Some(&init), &opts, &mut Budget::unlimited()).unwrap();
        assert_eq!(a, b);
        assert!(a.1 <= c0);
        let rp = replay(&aut, &a.0).unwrap();
        assert!(rp.completed && rp.ticks == a.1);
    }

    /// Whether `p` is a plan of the same tasks as `q`: each planned task once in the
    /// order, with a robot that reaches it.
    fn well_formed(moves: &Moves, p: &Plan, q: &Plan) -> bool {
        let mut a = p.order.clone();
        let mut b = q.order.clone();
        a.sort_unstable();
        b.sort_unstable();
        a == b
            && p.order.iter().all(|&t| moves.capable[t as usize].contains(&p.robot_of[t as usize]))
    }

    /// Ruin and recreate hands work from a robot that does everything it reaches to
    /// robots that have time: from such a lopsided plan, keeping each recreated plan
    /// that decodes no worse, the cycle gets much shorter; every plan it makes is well
    /// formed.
    #[test]
    fn ruin_and_recreate_spreads_a_lopsided_plan() {
        let mut spec = dense_cell(4, 4, 24, 0.0);
        spec.set_interrupt(0.0);
        let aut = Automaton::new(&spec).unwrap();
        let start = aut.initial();
        let moves = Moves::new(&aut, &start);
        let mut plan = construct(&aut, &start);
        for &t in &plan.order {
            if moves.capable[t as usize].contains(&0) {
                plan.robot_of[t as usize] = 0;
            }
        }
        let mut dec = Decoder::new(&aut, &start, max_decode_actions(&aut));
        let c0 = dec.run(&plan, &mut Budget::unlimited(), None).expect("decodes");
        let (mut cur, mut cost, mut tm) = (plan.clone(), c0, dec.timing().clone());
        let mut rng = crate::sim::path_rng(1, 0);
        for _ in 0..200 {
            let mut p = cur.clone();
            moves.ruin_recreate(&mut p, &tm, &mut rng);
            assert!(well_formed(&moves, &p, &plan));
            if let Some(c) = dec.run(&p, &mut Budget::unlimited(), None) {
                if c <= cost {
                    (cur, cost, tm) = (p, c, dec.timing().clone());
                }
            }
        }
        assert!(cost.0 * 3 < c0.0 * 2, "cycle {} from {}", cost.0, c0.0);
        // Without the timing it still makes plans of the same tasks.
        let mut p = cur.clone();
        moves.ruin_recreate(&mut p, &Timing::default(), &mut rng);
        assert!(well_formed(&moves, &p, &plan));
    }

    /// A reroute makes a plan of the same tasks whose longest route is no longer than
    /// the start's, whose order puts every task after its dependencies (so it
    /// decodes), and that differs from the start.
    #[test]
    fn reroute_shortens_routes_and_keeps_dependencies() {
        for seed in [1, 2, 3] {
            let mut spec = dense_cell(seed, 4, 24, 0.0);
            spec.set_interrupt(0.0);
            let aut = Automaton::new(&spec).unwrap();
            let start = aut.initial();
            let moves = Moves::new(&aut, &start);
            let plan = construct(&aut, &start);
            let longest = |p: &Plan| {
                (0..aut.n_robots())
                    .map(|r| {
                        let seq: Vec<u32> = p.tasks_of(r).collect();
                        moves.route(r, HOME, &seq)
                    })
                    .max()
                    .unwrap()
            };
            let mut p = plan.clone();
            moves.reroute(&mut p, 5_000, &mut crate::sim::path_rng(seed, 0));
            assert!(well_formed(&moves, &p, &plan));
            assert_ne!(p, plan);
            assert!(longest(&p) <= longest(&plan), "{} > {}", longest(&p), longest(&plan));
            let rank: Vec<usize> = {
                let mut r = vec![0; aut.n_tasks()];
                for (i, &t) in p.order.iter().enumerate() {
                    r[t as usize] = i;
                }
                r
            };
            for &t in &p.order {
                for &d in &spec.tasks[t as usize].after {
                    assert!(rank[d] < rank[t as usize], "{d} not before {t}");
                }
            }
            assert!(dec_ok(&aut, &start, &p));
        }
    }

    fn dec_ok(aut: &Automaton, start: &State, p: &Plan) -> bool {
        let mut dec = Decoder::new(aut, start, max_decode_actions(aut));
        dec.run(p, &mut Budget::unlimited(), None).is_some()
    }
}
