//! The compact form of a schedule ([`Plan`]: per task its robot, one priority order,
//! two flags) and the [`Decoder`] that turns a plan into actions taken from the shield
//! only, with the timing the guided moves read.

use crate::model::automaton::{Action, Automaton, Phase, State};
use crate::model::spec::HOME;
use crate::plan::budget::{Budget, take};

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
/// [`super::moves::Moves::ruin_recreate`]) read to choose where a task goes. Advisory only: a move
/// may read the timing of a plan it has changed since, and then merely chooses worse.
#[derive(Clone, Debug, Default)]
pub(crate) struct Timing {
    /// Per task: the tick of its assign (`u64::MAX` if not assigned).
    pub(super) assigned: Vec<u64>,
    /// Per task: the tick its work ends (the move and the work follow the assign
    /// without waiting).
    pub(super) done: Vec<u64>,
    /// Per robot: when it is back home for good.
    pub(super) end: Vec<u64>,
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
