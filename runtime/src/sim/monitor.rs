//! An invariant monitor, independent of the shield.
//!
//! It is written from the semantics and the [`CellSpec`] alone: it tests conflicts on
//! its own copy of the spec's relation ([`Conflicts`], one bit per motion pair of two
//! robots) and keeps its own copy of the dependencies, and it reads states only through
//! their public fields. It uses none of the automaton's
//! tables or guard helpers, so a bug in the shield is not repeated here. It checks,
//! after every step of a path:
//! - no two robots' current motions conflict (arms at rest included);
//! - no task is the target of two robots;
//! - no robot starts working on a task before the task's `after` tasks are done;
//! - an interrupted robot goes home and is repaired before it moves to or works on a
//!   task again;
//! - each cycle completes within a bound on its number of steps.
//!
//! Violations are returned as values; the monitor never panics.

use crate::model::automaton::{Action, Phase, RobotState, State};
use crate::model::spec::{CellSpec, Conflicts, HOME, LocalLoc, Motion};
use crate::sim::Observer;
use std::fmt;

/// A broken invariant, with the step (number of actions since the cycle started) at
/// which it was seen.
#[derive(Clone, Debug, PartialEq)]
pub enum Violation {
    Collision {
        step: u64,
        a: Motion,
        b: Motion,
    },
    DoubleTarget {
        step: u64,
        task: usize,
        robots: (usize, usize),
    },
    EarlyStart {
        step: u64,
        robot: usize,
        task: usize,
        missing: usize,
    },
    WorkBeforeRepair {
        step: u64,
        robot: usize,
    },
    /// An interrupted robot did something other than wait, return home or be repaired.
    BadRecovery {
        step: u64,
        robot: usize,
    },
    CycleTooLong {
        step: u64,
        bound: u64,
    },
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Violation::Collision { step, a, b } => write!(
                f,
                "step {step}: robot {} motion {}->{} conflicts with robot {} motion {}->{}",
                a.robot, a.from, a.to, b.robot, b.from, b.to
            ),
            Violation::DoubleTarget { step, task, robots } => {
                write!(
                    f,
                    "step {step}: task {task} is the target of robots {} and {}",
                    robots.0, robots.1
                )
            }
            Violation::EarlyStart { step, robot, task, missing } => write!(
                f,
                "step {step}: robot {robot} started task {task} before its dependency {missing} was done"
            ),
            Violation::WorkBeforeRepair { step, robot } => {
                write!(f, "step {step}: robot {robot} went to work before it was repaired")
            }
            Violation::BadRecovery { step, robot } => {
                write!(f, "step {step}: interrupted robot {robot} did not go home for repair")
            }
            Violation::CycleTooLong { step, bound } => {
                write!(f, "step {step}: the cycle did not complete within {bound} steps")
            }
        }
    }
}

/// At most this many violations are kept (all are counted).
const KEEP: usize = 1000;

pub struct Monitor {
    /// Per robot, global task at each local location (home: `None`).
    task_at: Vec<Vec<Option<usize>>>,
    repair_ticks: Vec<u32>,
    after: Vec<Vec<usize>>,
    n_tasks: usize,
    /// The spec's relation, copied (bits, a few megabytes at 20 robots x 200 tasks).
    conflicts: Conflicts,
    step_bound: u64,
    // Per path.
    prev: Option<State>,
    needs_repair: Vec<bool>,
    step: u64,
    reported_long: bool,
    violations: Vec<Violation>,
    count: u64,
}

impl Monitor {
    /// A monitor for cells of `spec`; a cycle must complete within `step_bound` actions.
    pub fn new(spec: &CellSpec, step_bound: u64) -> Monitor {
        Monitor {
            task_at: spec
                .robots
                .iter()
                .map(|r| std::iter::once(None).chain(r.reach.iter().map(|&t| Some(t))).collect())
                .collect(),
            repair_ticks: spec.robots.iter().map(|r| r.repair_ticks).collect(),
            after: spec.tasks.iter().map(|t| t.after.clone()).collect(),
            n_tasks: spec.tasks.len(),
            conflicts: spec.conflicts.clone(),
            step_bound,
            prev: None,
            needs_repair: vec![false; spec.robots.len()],
            step: 0,
            reported_long: false,
            violations: Vec::new(),
            count: 0,
        }
    }

    /// The violations kept so far (the first 1000).
    pub fn violations(&self) -> &[Violation] {
        &self.violations
    }

    /// Number of violations seen, including those not kept.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Forget the violations (the per-path state is reset by [`Monitor::begin`]).
    pub fn clear(&mut self) {
        self.violations.clear();
        self.count = 0;
    }

    fn report(&mut self, v: Violation) {
        self.count += 1;
        if self.violations.len() < KEEP {
            self.violations.push(v);
        }
    }

    fn task(&self, r: usize, l: LocalLoc) -> Option<usize> {
        self.task_at.get(r).and_then(|v| v.get(l as usize).copied().flatten())
    }

    fn current_motion(r: usize, rs: &RobotState) -> Motion {
        let to = match rs.phase {
            Phase::Moving | Phase::Returning => rs.tgt.unwrap_or(rs.loc),
            _ => rs.loc,
        };
        Motion { robot: r, from: rs.loc, to }
    }

    fn all_done(&self, s: &State) -> bool {
        (0..self.n_tasks).all(|t| s.is_done(t))
    }

    /// Start watching a new cycle in state `s` (normally the initial state).
    pub fn begin(&mut self, s: &State) {
        self.prev = None;
        self.needs_repair.clear();
        self.needs_repair.resize(s.robots().len(), false);
        self.step = 0;
        self.reported_long = false;
        self.check_state(s);
        self.prev = Some(s.clone());
    }

    /// Check the state `s` reached by the next step.
    pub fn observe(&mut self, s: &State) {
        self.step += 1;
        self.check_state(s);
        if let Some(prev) = self.prev.take() {
            self.check_transition(&prev, s);
            let mut prev = prev;
            prev.clone_from(s);
            self.prev = Some(prev);
        } else {
            self.prev = Some(s.clone());
        }
        let completed =
            self.all_done(s) && s.robots().iter().all(|r| r.phase == Phase::Idle && r.loc == HOME);
        if completed {
            self.step = 0;
            self.reported_long = false;
        } else if self.step > self.step_bound && !self.reported_long {
            self.reported_long = true;
            self.report(Violation::CycleTooLong { step: self.step, bound: self.step_bound });
        }
    }

    fn check_state(&mut self, s: &State) {
        let rs = s.robots();
        for a in 0..rs.len() {
            for b in a + 1..rs.len() {
                let (ma, mb) = (Self::current_motion(a, &rs[a]), Self::current_motion(b, &rs[b]));
                if self.conflicts.contains(ma, mb) {
                    self.report(Violation::Collision { step: self.step, a: ma, b: mb });
                }
                let target = |r: usize, x: &RobotState| match (x.phase, x.tgt) {
                    (Phase::Moving | Phase::Working, Some(l)) => self.task(r, l),
                    _ => None,
                };
                if let (Some(ta), Some(tb)) = (target(a, &rs[a]), target(b, &rs[b]))
                    && ta == tb
                {
                    self.report(Violation::DoubleTarget {
                        step: self.step,
                        task: ta,
                        robots: (a, b),
                    });
                }
            }
        }
    }

    fn check_transition(&mut self, prev: &State, s: &State) {
        for (r, (p, n)) in prev.robots().iter().zip(s.robots()).enumerate() {
            // A task starts when its robot begins working on it, or (zero work ticks)
            // when it becomes done without having been worked on before.
            let started =
                if n.phase == Phase::Working && (p.phase != Phase::Working || p.loc != n.loc) {
                    self.task(r, n.loc)
                } else if n.phase == Phase::Idle && p.phase == Phase::Moving && n.loc != HOME {
                    self.task(r, n.loc).filter(|&t| s.is_done(t) && !prev.is_done(t))
                } else {
                    None
                };
            if let Some(t) = started {
                if let Some(&d) =
                    self.after.get(t).and_then(|a| a.iter().find(|&&d| !prev.is_done(d)))
                {
                    self.report(Violation::EarlyStart {
                        step: self.step,
                        robot: r,
                        task: t,
                        missing: d,
                    });
                }
                if self.needs_repair.get(r) == Some(&true) {
                    self.report(Violation::WorkBeforeRepair { step: self.step, robot: r });
                }
            }
            if n.phase == Phase::Broken && p.phase != Phase::Broken {
                self.needs_repair[r] = true;
            }
            if self.needs_repair[r] {
                let repaired =
                    p.phase == Phase::Repairing && n.phase == Phase::Idle && n.loc == HOME
                        || p.phase == Phase::Returning
                            && n.phase == Phase::Idle
                            && n.loc == HOME
                            && self.repair_ticks.get(r) == Some(&0);
                let ok = match n.phase {
                    Phase::Broken => {
                        p.phase == Phase::Broken && n.loc == p.loc || p.phase == Phase::Moving
                    }
                    Phase::Returning => n.tgt == Some(HOME),
                    Phase::Repairing => n.loc == HOME,
                    Phase::Idle => repaired,
                    Phase::Moving | Phase::Working => false,
                };
                if repaired {
                    self.needs_repair[r] = false;
                } else if !ok {
                    if matches!(n.phase, Phase::Moving | Phase::Working) {
                        self.report(Violation::WorkBeforeRepair { step: self.step, robot: r });
                    } else {
                        self.report(Violation::BadRecovery { step: self.step, robot: r });
                    }
                    // Report once per interruption.
                    self.needs_repair[r] = false;
                }
            }
        }
    }
}

impl Observer for Monitor {
    fn start(&mut self, s: &State) -> bool {
        self.begin(s);
        true
    }
    fn step(&mut self, _: Action, s: &State, _: u64) -> bool {
        self.observe(s);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::automaton::Automaton;
    use crate::model::automaton::tests::conflicting;
    use crate::sim::{Random, Simulator, path_rng};

    #[test]
    fn shield_keeps_the_monitor_quiet() {
        let spec = conflicting();
        let aut = Automaton::new(&spec).unwrap();
        let mut mon = Monitor::new(&spec, 10_000);
        let mut sim = Simulator::new(&aut);
        for i in 0..2000 {
            let r = sim.run(&mut Random, &mut path_rng(7, i), &mut mon);
            assert!(r.completed());
        }
        assert_eq!(mon.count(), 0, "{:?}", mon.violations());
    }

    #[test]
    fn monitor_catches_a_broken_shield() {
        let spec = conflicting();
        let mut aut = Automaton::new(&spec).unwrap();
        aut.fault_ignore_conflicts = true;
        let mut mon = Monitor::new(&spec, 10_000);
        let mut sim = Simulator::new(&aut);
        for i in 0..200 {
            sim.run(&mut Random, &mut path_rng(7, i), &mut mon);
        }
        assert!(mon.violations().iter().any(|v| matches!(v, Violation::Collision { .. })));
    }

    #[test]
    fn monitor_catches_work_before_repair_and_early_start() {
        let mut spec = conflicting();
        spec.tasks[1].after = vec![0];
        let aut = Automaton::new(&spec).unwrap();
        let mut mon = Monitor::new(&spec, 3);
        let mut s = aut.initial();
        mon.begin(&s);
        // Hand-made bad path: robot 0 broken at task 1, then working there at once.
        let mut rs = *s.robot(0).unwrap();
        rs.phase = Phase::Moving;
        rs.tgt = Some(2);
        rs.rt = 2;
        s.set_robot_for_test(0, rs);
        mon.observe(&s);
        rs.loc = 2;
        rs.tgt = None;
        rs.rt = 0;
        rs.phase = Phase::Broken;
        s.set_robot_for_test(0, rs);
        mon.observe(&s);
        rs.phase = Phase::Working;
        rs.tgt = Some(2);
        rs.rt = 1;
        s.set_robot_for_test(0, rs);
        mon.observe(&s);
        mon.observe(&s);
        let v = mon.violations();
        assert!(
            v.iter().any(|v| matches!(v, Violation::WorkBeforeRepair { robot: 0, .. })),
            "{v:?}"
        );
        assert!(
            v.iter().any(|v| matches!(v, Violation::EarlyStart { task: 1, missing: 0, .. })),
            "{v:?}"
        );
        assert!(v.iter().any(|v| matches!(v, Violation::CycleTooLong { .. })), "{v:?}");
    }
}
