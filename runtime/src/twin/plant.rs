//! The twin's plant: every arm's phase over continuous time on a discrete-event clock
//! in seconds, started by the executor's commands and ended by the model's times
//! (times a random factor within the noise, and the [`Truth`]'s factors), with
//! interruptions and repairs drawn as the cell declares them.
//!
//! It keeps its own ground truth, independently of the executor's shield: every arm's
//! current motion (moving from one location to another, or standing where it stopped),
//! checked with the compiled conflict relation (the cell's bit matrices per robot pair,
//! not the automaton's tables) so that no two conflicting motions are ever current at
//! once. Every motion is checked when it becomes current against those current then;
//! two intervals overlap exactly when one begins while the other is current, so this
//! sees every overlap. It also checks that each task is done once per cycle, that every
//! command is for a robot that can take it, and that the executor's cycle times agree
//! with its own.
//!
//! Reloads, on the plant's side: a change of geometry or timings is physical from the
//! executor's `reloaded` on (two motions current then and in conflict under the new
//! relation are excused while they last: they were not the executor's doing); other
//! robots or tasks are installed at the executor's `switched`, which must come between
//! two cycles.

use super::truth::{Faults, Injector, Truth};
use crate::control::executor::protocol::{Event, Outgoing};
use crate::model::spec::{CellSpec, HOME, LocalLoc, Motion};
use crate::sim::{PathRng, seeded_rng};
use rand::Rng;
use std::collections::{HashMap, HashSet};

/// What an arm is doing.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Body {
    Idle,
    Moving { to: LocalLoc, recover: bool, end: f64 },
    Working { end: f64 },
    Broken,
    Repairing { end: f64 },
}

#[derive(Clone, Copy, Debug)]
struct Arm {
    loc: LocalLoc,
    body: Body,
    /// Arrivals at tasks so far (for the truth's interrupt change).
    arrivals: u64,
    /// Commands started so far (a job lasts from one command to the next).
    job: u64,
}

impl Arm {
    fn at_home() -> Arm {
        Arm { loc: HOME, body: Body::Idle, arrivals: 0, job: 0 }
    }

    fn motion(&self, r: usize) -> Motion {
        let to = match self.body {
            Body::Moving { to, .. } => to,
            _ => self.loc,
        };
        Motion { robot: r, from: self.loc, to }
    }

    fn end(&self) -> Option<f64> {
        match self.body {
            Body::Moving { end, .. } | Body::Working { end } | Body::Repairing { end } => Some(end),
            Body::Idle | Body::Broken => None,
        }
    }
}

/// How the plant behaves.
#[derive(Clone, Debug, PartialEq)]
pub struct PlantOptions {
    /// Every time is the model's times a factor drawn within `1 ± noise`.
    pub noise: f64,
    /// Seed of the physics' draws and of the fault injector's.
    pub seed: u64,
    pub truth: Truth,
    pub faults: Faults,
}

/// What the plant counted, and the violations it (or its transport) found.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Tally {
    pub violations: u64,
    /// The first 20 violations, in order.
    pub first_violations: Vec<String>,
    pub commands: u64,
    pub interruptions: u64,
    pub rejected: u64,
    /// Reloads of the cell file that the executor accepted and the plant followed.
    pub reloads: u64,
    /// Of those, the ones in effect (`switched`).
    pub switches: u64,
    /// Conflicts under a new relation between motions that were already current when
    /// the geometry changed (not counted as violations).
    pub excused: u64,
}

/// The executor's cycle times against the plant's own ([`Plant::check_executor_cycles`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ExecutorCycles {
    /// Cycle times the executor reported (those received).
    pub seen: u64,
    /// Their mean, in seconds.
    pub mean_s: f64,
}

/// The simulated cell. See the module documentation.
pub struct Plant {
    /// The physical cell as it is now (it changes when the executor reloads the file).
    spec: CellSpec,
    noise: f64,
    truth: Truth,
    robot_ix: HashMap<String, usize>,
    task_ix: HashMap<String, usize>,
    arms: Vec<Arm>,
    /// A reload of other robots or tasks, accepted by the executor and waiting for its
    /// `switched` at a cycle boundary: the digest and the new cell.
    pending: Option<(String, CellSpec)>,
    /// The digest of the last reload followed.
    reloaded: Option<String>,
    /// Pairs of robots whose motions, current at a change of geometry, conflict under
    /// the new relation, with the jobs they were on: not the executor's doing, so not
    /// a violation while both are on those jobs.
    excused: Vec<(usize, u64, usize, u64)>,
    now: f64,
    rng: PathRng,
    faults: Injector,
    seen_cmds: HashSet<u64>,
    /// The commands refused, with the reason (a repeat of one is answered the same way
    /// by a controller whose calls are idempotent, as OPC UA's `Start`).
    refused_cmds: HashMap<u64, String>,
    done_count: Vec<u32>,
    cycle_start: f64,
    cycle_times: Vec<f64>,
    /// The executor's cycle number when the plant began.
    cycle_base: u64,
    exec_cycles: Vec<(u64, f64)>,
    tally: Tally,
}

impl Plant {
    /// Every arm idle at home, no task done, time 0.
    pub fn new(spec: CellSpec, o: PlantOptions) -> Plant {
        let mut p = Plant {
            robot_ix: HashMap::new(),
            task_ix: HashMap::new(),
            arms: vec![Arm::at_home(); spec.robots.len()],
            pending: None,
            reloaded: None,
            excused: Vec::new(),
            noise: o.noise,
            truth: o.truth,
            now: 0.0,
            rng: seeded_rng(o.seed),
            faults: Injector::new(o.faults, o.seed),
            seen_cmds: HashSet::new(),
            refused_cmds: HashMap::new(),
            done_count: vec![0; spec.tasks.len()],
            spec: spec.clone(),
            cycle_start: 0.0,
            cycle_times: Vec::new(),
            cycle_base: 0,
            exec_cycles: Vec::new(),
            tally: Tally::default(),
        };
        p.adopt(spec);
        p
    }

    /// Start at cell time `time`, the executor at cycle `cycle` (its first welcome).
    pub fn begin(&mut self, time: f64, cycle: u64) {
        self.now = time;
        self.cycle_start = time;
        self.cycle_base = cycle;
    }

    /// The physical cell now.
    pub fn spec(&self) -> &CellSpec {
        &self.spec
    }

    /// The plant's clock, in seconds.
    pub fn now(&self) -> f64 {
        self.now
    }

    /// Set the clock (forward) to when a command asked for by someone else arrived.
    pub fn set_now(&mut self, t: f64) {
        self.now = t;
    }

    /// The cycle times so far, in seconds.
    pub fn cycle_times(&self) -> &[f64] {
        &self.cycle_times
    }

    pub fn tally(&self) -> &Tally {
        &self.tally
    }

    /// The faults' draws (the transport's faults draw from the same stream as the
    /// plant's rejects, in the order they are met).
    pub fn faults(&mut self) -> &mut Injector {
        &mut self.faults
    }

    /// The next end of some arm's phase (infinite when no arm is busy).
    pub fn next_end(&self) -> f64 {
        self.arms.iter().filter_map(Arm::end).fold(f64::INFINITY, f64::min)
    }

    /// Record a violation (of the plant, or found by its transport).
    pub fn violation(&mut self, msg: String) {
        self.tally.violations += 1;
        if self.tally.first_violations.len() < 20 {
            self.tally.first_violations.push(msg);
        }
    }

    fn rname(&self, r: usize) -> &str {
        &self.spec.robots[r].name
    }

    fn lname(&self, r: usize, l: LocalLoc) -> String {
        match self.spec.robots[r].task_at(l) {
            Some(t) => self.spec.tasks[t].name.clone(),
            None => "home".into(),
        }
    }

    fn factor(&mut self) -> f64 {
        if self.noise > 0.0 { 1.0 + self.rng.random_range(-self.noise..=self.noise) } else { 1.0 }
    }

    fn ticks(&mut self, t: u32) -> f64 {
        t as f64 * self.spec.tick_s * self.factor()
    }

    /// Check robot `r`'s motion, which has just become current, against every other
    /// robot's current motion.
    fn check(&mut self, r: usize) {
        let m = self.arms[r].motion(r);
        for o in 0..self.arms.len() {
            if o == r {
                continue;
            }
            let n = self.arms[o].motion(o);
            if self.spec.conflicts.contains(m, n) {
                let (jr, jo) = (self.arms[r].job, self.arms[o].job);
                if self.excused.iter().any(|&(a, ja, b, jb)| {
                    (a, ja, b, jb) == (r, jr, o, jo) || (a, ja, b, jb) == (o, jo, r, jr)
                }) {
                    self.tally.excused += 1;
                    continue;
                }
                let msg = format!(
                    "at {:.3} s: {} {}->{} overlaps {} {}->{} (conflicting motions)",
                    self.now,
                    self.rname(r),
                    self.lname(r, m.from),
                    self.lname(r, m.to),
                    self.rname(o),
                    self.lname(o, n.from),
                    self.lname(o, n.to)
                );
                self.violation(msg);
            }
        }
    }

    /// A message from the executor that is not a reply: a command starts (its reject,
    /// if any, is returned), a cycle is noted, a switch takes effect. `reloaded` is
    /// for [`Plant::reloaded`], once the transport has read the new cell.
    pub fn message(&mut self, msg: &Outgoing) -> Option<Event> {
        match msg {
            Outgoing::Command { id, robot, to } => return self.command(*id, robot, to),
            Outgoing::Cycle { cycle, time_s } => self.exec_cycles.push((*cycle, *time_s)),
            Outgoing::Switched { digest, .. } => self.switched(digest),
            _ => {}
        }
        None
    }

    /// Why command `id` was refused, if it was: a controller asked again for a command
    /// it refused answers with the same refusal (the plant itself ignores a repeat).
    pub fn refusal(&self, id: u64) -> Option<&str> {
        self.refused_cmds.get(&id).map(String::as_str)
    }

    /// Start command `id` at the plant's time (or reject it: the event returned).
    pub fn command(&mut self, id: u64, robot: &str, to: &str) -> Option<Event> {
        if !self.seen_cmds.insert(id) {
            return None; // re-sent after a reconnection: already running or done
        }
        self.tally.commands += 1;
        let Some(&r) = self.robot_ix.get(robot) else {
            self.violation(format!("command {id} names an unknown robot `{robot}`"));
            return None;
        };
        let l = if to == "home" {
            Some(HOME)
        } else {
            self.task_ix.get(to).and_then(|&t| self.spec.robots[r].local(t))
        };
        let Some(l) = l else {
            self.violation(format!("command {id}: `{to}` is no location of robot `{robot}`"));
            return None;
        };
        let time = Some(self.now);
        if self.faults.reject() {
            self.tally.rejected += 1;
            let reason = "fault injected by the twin".to_string();
            self.refused_cmds.insert(id, reason.clone());
            return Some(Event::Reject { id, reason, time });
        }
        let arm = self.arms[r];
        let recover = match arm.body {
            Body::Idle => false,
            Body::Broken if l == HOME => true,
            _ => {
                let msg = format!(
                    "at {:.3} s: command {id} sends {robot} to {to} while it is {:?}",
                    self.now, arm.body
                );
                self.violation(msg);
                self.refused_cmds.insert(id, "the robot is busy".into());
                return Some(Event::Reject { id, reason: "the robot is busy".into(), time });
            }
        };
        let ticks = self.spec.robots[r].move_time(arm.loc, l);
        let end = self.now + self.ticks(ticks) * self.truth.move_factor;
        self.arms[r].job += 1;
        self.arms[r].body = Body::Moving { to: l, recover, end };
        self.check(r);
        None
    }

    /// Move the clock to `t` (at most [`Plant::next_end`]) and finish every phase that
    /// ends then: the events, in order.
    pub fn advance_to(&mut self, t: f64) -> Vec<Event> {
        self.now = t;
        let mut out = Vec::new();
        self.finish_due(&mut out);
        out
    }

    /// Finish every phase that ends at `self.now`, queueing the events.
    fn finish_due(&mut self, out: &mut Vec<Event>) {
        let now = self.now;
        for r in 0..self.arms.len() {
            if self.arms[r].end() == Some(now) {
                self.finish(r, out);
            }
        }
        // Zero-length phases that began just now end now too.
        if self.arms.iter().any(|a| a.end() == Some(now)) {
            self.finish_due(out);
            return;
        }
        let complete = self.done_count.iter().all(|&c| c >= 1)
            && self.arms.iter().all(|a| a.body == Body::Idle && a.loc == HOME);
        if complete {
            let c = self.cycle_times.len() as u64 + 1;
            for t in 0..self.done_count.len() {
                if self.done_count[t] != 1 {
                    let msg = format!(
                        "cycle {c}: task {} was done {} times",
                        self.spec.tasks[t].name, self.done_count[t]
                    );
                    self.violation(msg);
                }
            }
            self.done_count.iter_mut().for_each(|c| *c = 0);
            self.cycle_times.push(now - self.cycle_start);
            self.cycle_start = now;
        }
    }

    /// Finish robot `r`'s phase, which ends now.
    fn finish(&mut self, r: usize, out: &mut Vec<Event>) {
        let now = self.now;
        let name = self.rname(r).to_string();
        let arm = self.arms[r];
        match arm.body {
            Body::Moving { to, recover, .. } => {
                self.arms[r].loc = to;
                let at = self.lname(r, to);
                if to == HOME {
                    self.arms[r].body = if recover {
                        let end = now
                            + match self.truth.repair_s {
                                Some(s) => s * self.factor(),
                                None => self.ticks(self.spec.robots[r].repair_ticks),
                            };
                        Body::Repairing { end }
                    } else {
                        Body::Idle
                    };
                    out.push(Event::Arrived { robot: name, at, time: now });
                } else {
                    self.arms[r].arrivals += 1;
                    let p = match &self.truth.interrupt_change {
                        Some(c)
                            if self.arms[r].arrivals > c.after
                                && c.robot.as_ref().is_none_or(|n| *n == name) =>
                        {
                            c.p
                        }
                        _ => self.spec.robots[r].interrupt,
                    };
                    let hit = p > 0.0 && self.rng.random::<f64>() < p;
                    if hit {
                        self.tally.interruptions += 1;
                        self.arms[r].body = Body::Broken;
                        out.push(Event::Interrupted { robot: name, at, time: now });
                    } else {
                        let work = self.spec.robots[r].work_ticks[to as usize - 1];
                        let end = now + self.ticks(work) * self.truth.work_factor;
                        self.arms[r].body = Body::Working { end };
                        out.push(Event::Arrived { robot: name, at, time: now });
                    }
                }
                self.check(r);
            }
            Body::Working { .. } => {
                self.arms[r].body = Body::Idle;
                if let Some(t) = self.spec.robots[r].task_at(arm.loc) {
                    self.done_count[t] += 1;
                    let task = self.spec.tasks[t].name.clone();
                    out.push(Event::Done { robot: name, task, time: now });
                }
            }
            Body::Repairing { .. } => {
                self.arms[r].body = Body::Idle;
                out.push(Event::Repaired { robot: name, time: now });
            }
            Body::Idle | Body::Broken => {}
        }
    }

    /// The executor accepted a reload and the transport read the same cell file again:
    /// `new`, which the executor names by `digest` and `structure` (its structure
    /// digest). Geometry and timings are physical at once; other robots or tasks wait
    /// for the executor's `switched`.
    pub fn reloaded(&mut self, digest: &str, structure: &str, new: CellSpec) {
        if new.structure_digest() != structure {
            let msg = format!(
                "reload {digest}: structure digest {structure} from the executor, {} here",
                new.structure_digest()
            );
            self.violation(msg);
            return;
        }
        self.tally.reloads += 1;
        self.reloaded = Some(digest.to_string());
        if new.structure_digest() == self.spec.structure_digest() {
            // Geometry or timings only: the new cell is physical from now on.
            self.pending = None;
            self.adopt(new);
            // Current motions in conflict under the new relation were not the
            // executor's doing; what starts from now on is.
            let n = self.arms.len();
            for r in 0..n {
                for o in r + 1..n {
                    let (m, k) = (self.arms[r].motion(r), self.arms[o].motion(o));
                    if self.spec.conflicts.contains(m, k) {
                        self.excused.push((r, self.arms[r].job, o, self.arms[o].job));
                    }
                }
            }
        } else {
            // Other robots or tasks: installed between two cycles, when the executor
            // says it switches.
            self.pending = Some((digest.to_string(), new));
        }
    }

    /// The executor's new cell decides from here on.
    fn switched(&mut self, digest: &str) {
        if self.reloaded.as_deref() != Some(digest) {
            self.violation(format!(
                "the executor switched to reload {digest}, which it never announced"
            ));
            return;
        }
        self.tally.switches += 1;
        let Some((d, new)) = self.pending.take() else {
            return; // geometry only: physical since `reloaded`
        };
        if d != digest {
            self.violation(format!("switched to {digest} while {d} was pending"));
            return;
        }
        let at_rest = self.arms.iter().all(|a| a.body == Body::Idle && a.loc == HOME)
            && self.done_count.iter().all(|&c| c == 0);
        if !at_rest {
            let msg = format!(
                "at {:.3} s: the executor switched to other robots or tasks in the middle of a                  cycle",
                self.now
            );
            self.violation(msg);
        }
        self.arms.resize(new.robots.len(), Arm::at_home());
        self.done_count = vec![0; new.tasks.len()];
        self.adopt(new);
    }

    /// Make `spec` the physical cell.
    fn adopt(&mut self, spec: CellSpec) {
        self.robot_ix = spec.robots.iter().enumerate().map(|(i, r)| (r.name.clone(), i)).collect();
        self.task_ix = spec.tasks.iter().enumerate().map(|(i, t)| (t.name.clone(), i)).collect();
        self.excused.clear();
        self.spec = spec;
    }

    /// Check the cycle times the executor reported against the plant's own (a
    /// violation for each that differs or that the plant never saw).
    pub fn check_executor_cycles(&mut self) -> ExecutorCycles {
        let mut exec_sum = 0.0;
        for &(c, t) in &self.exec_cycles.clone() {
            exec_sum += t;
            let k = c.saturating_sub(self.cycle_base + 1) as usize;
            match self.cycle_times.get(k) {
                Some(&mine) if (mine - t).abs() <= 1e-5 * mine.max(1.0) => {}
                Some(&mine) => {
                    self.violation(format!("cycle {c}: the executor says {t} s, the twin {mine} s"))
                }
                None => {
                    self.violation(format!("cycle {c}: reported by the executor, not seen here"))
                }
            }
        }
        let seen = self.exec_cycles.len() as u64;
        ExecutorCycles { seen, mean_s: exec_sum / seen.max(1) as f64 }
    }
}
