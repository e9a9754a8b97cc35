//! Learning the cell from its operation: what the running cell's events say of its
//! interruption probabilities, repair times, work durations and move times.
//!
//! A [`Learner`] follows each robot through the events of the cell protocol (the
//! commands sent to it and the events it reported) and turns every completed phase into
//! an observation:
//! - a move: from the command (which starts the motion at the time of the latest event
//!   before it) to `arrived` or `interrupted` at its target;
//! - an arrival at a task: interrupted or not. An interruption while the robot works
//!   counts as an interrupted arrival too: the model has one interruption per arrival
//!   and no other, and either way the arrival ended with the task open and the robot
//!   broken. Its work time is then not observed;
//! - a work duration: from `arrived` at the task to `done`;
//! - a repair: from `arrived` home after a recovery to `repaired`.
//!
//! Probabilities are Beta posteriors with the cell's value as the prior
//! ([`estimate::BetaEstimate`]); times are robust means with Student-t intervals
//! ([`estimate::TimeEstimate`]). Each robot's arrivals also feed a change detector
//! ([`change::ChangeDetector`]): on a change its interruption estimate restarts from the
//! estimated change point, without the cell's value as a prior (it described the robot
//! before the change).
//!
//! The learner never touches the shield: what it learns changes timings and
//! probabilities ([`Learner::learned_spec`]), never conflicts or reach sets.

pub mod change;
pub mod estimate;

use std::fmt;

use crate::model::spec::{CellSpec, HOME, LocalLoc};
use change::{ChangeDetector, Direction};
use estimate::{BetaEstimate, Estimate, TimeEstimate};

/// One input of the learner: a command sent to the cell or an event it reported, with
/// robots and locations as indices of the spec (locations local to the robot).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Event {
    /// The executor started a motion of `robot` to `to` (at the latest event's time).
    Command {
        id: u64,
        robot: usize,
        to: LocalLoc,
    },
    Arrived {
        robot: usize,
        at: LocalLoc,
        time: f64,
    },
    Interrupted {
        robot: usize,
        at: LocalLoc,
        time: f64,
    },
    Done {
        robot: usize,
        at: LocalLoc,
        time: f64,
    },
    Repaired {
        robot: usize,
        time: f64,
    },
    /// The cell did not start command `id`.
    Reject {
        id: u64,
    },
}

/// An event that makes no sense in the state the learner follows.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EventError(pub String);

impl fmt::Display for EventError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for EventError {}

/// A detected change of a robot's interruption probability.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Change {
    pub robot: usize,
    /// The cell's time of the arrival that raised the alarm.
    pub time: f64,
    /// The robot's arrivals so far, the alarming one included.
    pub arrival: u64,
    pub direction: Direction,
    /// The posterior mean before the change.
    pub before: f64,
    /// The posterior mean of the arrivals since the estimated change point.
    pub after: f64,
    /// How many arrivals lie after the estimated change point.
    pub since: u64,
}

/// What a parameter is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum ParamKind {
    /// The interruption probability per arrival.
    Interrupt,
    /// The repair time.
    Repair,
    /// The work duration of a (global) task.
    Duration { task: usize },
    /// The move time between two local locations.
    Move { from: LocalLoc, to: LocalLoc },
}

impl ParamKind {
    pub fn name(self) -> &'static str {
        match self {
            ParamKind::Interrupt => "interrupt",
            ParamKind::Repair => "repair",
            ParamKind::Duration { .. } => "duration",
            ParamKind::Move { .. } => "move",
        }
    }
}

/// One learned parameter against the cell's value.
#[derive(Clone, Debug, PartialEq)]
pub struct Parameter {
    pub robot: usize,
    pub kind: ParamKind,
    /// The cell's value: a probability, or seconds (ticks times the tick).
    pub declared: f64,
    pub estimate: Estimate,
    /// Observed times left out as outliers (none for a probability).
    pub outliers: Vec<f64>,
    /// Every observation, outliers included.
    pub observed: u64,
    /// The interval excludes the cell's value.
    pub flagged: bool,
    /// How well the observations agree with the cell's value (the two-sided p-value
    /// of its test: Student's t for a time, the posterior's tail for a probability);
    /// `None` without enough data. `cellc learn --write` corrects these for the number
    /// of parameters tested ([`estimate::holm`]).
    pub p_value: Option<f64>,
}

/// Where a robot is in the learner's view.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Track {
    Idle { at: LocalLoc },
    Moving { from: LocalLoc, to: LocalLoc, start: f64, id: u64, recover: bool },
    Working { at: LocalLoc, start: f64 },
    Broken { at: LocalLoc },
    Repairing { start: f64 },
}

#[derive(Clone, Debug)]
struct RobotLearner {
    interrupt: BetaEstimate,
    detector: ChangeDetector,
    arrivals: u64,
    repair: TimeEstimate,
    /// Per reach index.
    work: Vec<TimeEstimate>,
    /// Row-major `L × L` over local locations.
    moves: Vec<TimeEstimate>,
    track: Track,
}

/// The estimates of a cell's parameters from its events.
#[derive(Clone, Debug)]
pub struct Learner {
    spec: CellSpec,
    robots: Vec<RobotLearner>,
    /// The time of the latest event.
    now: f64,
    changes: Vec<Change>,
}

impl Learner {
    /// A learner whose priors are the cell's values and whose detectors state
    /// [`change::FALSE_ALARM_RATE`].
    pub fn new(spec: &CellSpec) -> Learner {
        Learner::with_false_alarm_rate(spec, change::FALSE_ALARM_RATE)
    }

    pub fn with_false_alarm_rate(spec: &CellSpec, rate: f64) -> Learner {
        let robots = spec
            .robots
            .iter()
            .map(|r| {
                let l = r.locations();
                RobotLearner {
                    interrupt: BetaEstimate::with_prior(r.interrupt),
                    detector: ChangeDetector::new(rate),
                    arrivals: 0,
                    repair: TimeEstimate::default(),
                    work: vec![TimeEstimate::default(); r.reach.len()],
                    moves: vec![TimeEstimate::default(); l * l],
                    track: Track::Idle { at: HOME },
                }
            })
            .collect();
        Learner { spec: spec.clone(), robots, now: 0.0, changes: Vec::new() }
    }

    /// The cell the learner started from.
    pub fn spec(&self) -> &CellSpec {
        &self.spec
    }

    /// The time of the latest event learned from (the cell's clock).
    pub fn now(&self) -> f64 {
        self.now
    }

    /// Every change detected so far, in order.
    pub fn changes(&self) -> &[Change] {
        &self.changes
    }

    /// Start a new run of the cell (a new journal): every robot idle at home, time 0.
    /// The estimates are kept.
    pub fn new_run(&mut self) {
        self.now = 0.0;
        for r in &mut self.robots {
            r.track = Track::Idle { at: HOME };
        }
    }

    /// The name of robot `r`'s local location `l`.
    pub fn loc_name(&self, r: usize, l: LocalLoc) -> &str {
        match self.spec.robots.get(r).and_then(|rs| rs.task_at(l)) {
            Some(t) => &self.spec.tasks[t].name,
            None => "home",
        }
    }

    fn err<T>(&self, msg: String) -> Result<T, EventError> {
        Err(EventError(msg))
    }

    fn check(&self, robot: usize, loc: Option<LocalLoc>) -> Result<(), EventError> {
        let Some(r) = self.spec.robots.get(robot) else {
            return self.err(format!("no robot {robot}"));
        };
        if let Some(l) = loc {
            if l as usize >= r.locations() {
                return self.err(format!("robot `{}` has no location {l}", r.name));
            }
        }
        Ok(())
    }

    fn clock(&mut self, time: f64) -> Result<(), EventError> {
        if !time.is_finite() || time < 0.0 {
            return self.err(format!("time {time} is not a time of the cell's clock"));
        }
        if time < self.now {
            return self.err(format!("time goes backwards: {time} s after {} s", self.now));
        }
        self.now = time;
        Ok(())
    }

    fn doing(&self, robot: usize) -> String {
        let name = |l| self.loc_name(robot, l).to_string();
        match self.robots[robot].track {
            Track::Idle { at } => format!("idle at `{}`", name(at)),
            Track::Moving { to, recover: true, .. } => format!("returning to `{}`", name(to)),
            Track::Moving { to, .. } => format!("moving to `{}`", name(to)),
            Track::Working { at, .. } => format!("working at `{}`", name(at)),
            Track::Broken { at } => format!("broken at `{}`", name(at)),
            Track::Repairing { .. } => "under repair".to_string(),
        }
    }

    /// Apply one command or event; a change of an interruption probability that it
    /// revealed is returned (and kept in [`Learner::changes`]). An event that makes no
    /// sense changes nothing and is an error naming why.
    pub fn apply(&mut self, ev: &Event) -> Result<Option<Change>, EventError> {
        match *ev {
            Event::Command { id, robot, to } => {
                self.check(robot, Some(to))?;
                let rname = &self.spec.robots[robot].name;
                let (from, recover) = match self.robots[robot].track {
                    Track::Idle { at } if at == to => {
                        return self.err(format!(
                            "command {id}: robot `{rname}` is already at `{}`",
                            self.loc_name(robot, to)
                        ));
                    }
                    Track::Idle { at } => (at, false),
                    Track::Broken { at } if to == HOME => (at, true),
                    _ => {
                        return self.err(format!(
                            "command {id}: robot `{rname}` is {}",
                            self.doing(robot)
                        ));
                    }
                };
                self.robots[robot].track = Track::Moving { from, to, start: self.now, id, recover };
                Ok(None)
            }
            Event::Reject { id } => {
                let Some(r) = self
                    .robots
                    .iter()
                    .position(|r| matches!(r.track, Track::Moving { id: i, .. } if i == id))
                else {
                    return self
                        .err(format!("reject of command {id}, which no robot is carrying out"));
                };
                if let Track::Moving { from, recover, .. } = self.robots[r].track {
                    self.robots[r].track =
                        if recover { Track::Broken { at: from } } else { Track::Idle { at: from } };
                }
                Ok(None)
            }
            Event::Arrived { robot, at, time } => {
                self.check(robot, Some(at))?;
                let Track::Moving { from, to, start, recover, .. } = self.robots[robot].track
                else {
                    return self.arrival_error(robot, at);
                };
                if to != at {
                    return self.arrival_error(robot, at);
                }
                self.clock(time)?;
                self.observe_move(robot, from, to, time - start);
                self.robots[robot].track = if at == HOME {
                    if recover {
                        Track::Repairing { start: time }
                    } else {
                        Track::Idle { at: HOME }
                    }
                } else {
                    Track::Working { at, start: time }
                };
                Ok(None)
            }
            Event::Interrupted { robot, at, time } => {
                self.check(robot, Some(at))?;
                match self.robots[robot].track {
                    Track::Moving { from, to, start, recover: false, .. }
                        if to == at && at != HOME =>
                    {
                        self.clock(time)?;
                        self.observe_move(robot, from, to, time - start);
                    }
                    Track::Working { at: w, .. } if w == at => self.clock(time)?,
                    _ => {
                        return self.err(format!(
                            "robot `{}` interrupted at `{}`, but it is {}",
                            self.spec.robots[robot].name,
                            self.loc_name(robot, at),
                            self.doing(robot)
                        ));
                    }
                }
                self.robots[robot].track = Track::Broken { at };
                Ok(self.observe_arrival(robot, true, time))
            }
            Event::Done { robot, at, time } => {
                self.check(robot, Some(at))?;
                let Track::Working { at: w, start } = self.robots[robot].track else {
                    return self.done_error(robot, at);
                };
                if w != at {
                    return self.done_error(robot, at);
                }
                self.clock(time)?;
                self.observe_work(robot, at, time - start);
                self.robots[robot].track = Track::Idle { at };
                Ok(self.observe_arrival(robot, false, time))
            }
            Event::Repaired { robot, time } => {
                self.check(robot, None)?;
                let Track::Repairing { start } = self.robots[robot].track else {
                    return self.err(format!(
                        "robot `{}` repaired, but it is {}",
                        self.spec.robots[robot].name,
                        self.doing(robot)
                    ));
                };
                self.clock(time)?;
                self.observe_repair(robot, time - start);
                self.robots[robot].track = Track::Idle { at: HOME };
                Ok(None)
            }
        }
    }

    fn arrival_error<T>(&self, robot: usize, at: LocalLoc) -> Result<T, EventError> {
        self.err(format!(
            "robot `{}` arrived at `{}`, but it is {}",
            self.spec.robots[robot].name,
            self.loc_name(robot, at),
            self.doing(robot)
        ))
    }

    fn done_error<T>(&self, robot: usize, at: LocalLoc) -> Result<T, EventError> {
        self.err(format!(
            "robot `{}` done with `{}`, but it is {}",
            self.spec.robots[robot].name,
            self.loc_name(robot, at),
            self.doing(robot)
        ))
    }

    /// One arrival of `robot` at a task, interrupted or not (for a caller that follows
    /// the robots itself; [`Learner::apply`] calls it). Out-of-range robots are ignored.
    pub fn observe_arrival(
        &mut self,
        robot: usize,
        interrupted: bool,
        time: f64,
    ) -> Option<Change> {
        let r = self.robots.get_mut(robot)?;
        let before = r.interrupt.posterior_mean();
        r.interrupt.observe(interrupted);
        r.arrivals += 1;
        let alarm = r.detector.observe(before, interrupted)?;
        r.interrupt.restart_uninformed();
        for i in 0..alarm.arrivals {
            r.interrupt.observe(i < alarm.interrupted);
        }
        let change = Change {
            robot,
            time,
            arrival: r.arrivals,
            direction: alarm.direction,
            before,
            after: r.interrupt.posterior_mean(),
            since: alarm.arrivals,
        };
        self.changes.push(change);
        Some(change)
    }

    /// A move of `robot` from `from` to `to` took `seconds`.
    pub fn observe_move(&mut self, robot: usize, from: LocalLoc, to: LocalLoc, seconds: f64) {
        let Some(r) = self.robots.get_mut(robot) else { return };
        let l = self.spec.robots[robot].locations();
        if from != to && (from as usize) < l && (to as usize) < l {
            r.moves[from as usize * l + to as usize].observe(seconds);
        }
    }

    /// Work of `robot` at its local location `at` took `seconds`.
    pub fn observe_work(&mut self, robot: usize, at: LocalLoc, seconds: f64) {
        if let Some(w) =
            self.robots.get_mut(robot).and_then(|r| r.work.get_mut((at as usize).wrapping_sub(1)))
        {
            w.observe(seconds);
        }
    }

    /// A repair of `robot` took `seconds`.
    pub fn observe_repair(&mut self, robot: usize, seconds: f64) {
        if let Some(r) = self.robots.get_mut(robot) {
            r.repair.observe(seconds);
        }
    }

    /// Every parameter with at least one observation: per robot its interruption
    /// probability, repair time, work durations (in reach order) and move times
    /// (row-major over local locations).
    pub fn parameters(&self) -> Vec<Parameter> {
        let tick = self.spec.tick_s;
        let mut out = Vec::new();
        for (ri, (r, rs)) in self.robots.iter().zip(&self.spec.robots).enumerate() {
            if r.interrupt.arrivals() > 0 {
                let e = r.interrupt.estimate();
                out.push(Parameter {
                    robot: ri,
                    kind: ParamKind::Interrupt,
                    declared: rs.interrupt,
                    flagged: e.excludes(rs.interrupt),
                    p_value: r.interrupt.p_value(rs.interrupt),
                    estimate: e,
                    outliers: Vec::new(),
                    observed: r.interrupt.arrivals(),
                });
            }
            let mut time_param = |kind, declared_ticks: u32, t: &TimeEstimate| {
                if t.count() == 0 {
                    return;
                }
                let s = t.summary(tick);
                let declared = declared_ticks as f64 * tick;
                out.push(Parameter {
                    robot: ri,
                    kind,
                    declared,
                    flagged: s.estimate.excludes(declared),
                    p_value: s.p_value(declared),
                    estimate: s.estimate,
                    outliers: s.outliers,
                    observed: s.observed,
                });
            };
            time_param(ParamKind::Repair, rs.repair_ticks, &r.repair);
            for (i, (&task, w)) in rs.reach.iter().zip(&r.work).enumerate() {
                time_param(ParamKind::Duration { task }, rs.work_ticks[i], w);
            }
            let l = rs.locations();
            for a in 0..l {
                for b in (0..l).filter(|&b| b != a) {
                    let kind = ParamKind::Move { from: a as LocalLoc, to: b as LocalLoc };
                    time_param(kind, rs.move_ticks[a * l + b], &r.moves[a * l + b]);
                }
            }
        }
        out
    }

    /// The cell with every parameter that has enough data replaced by its estimate:
    /// probabilities by the posterior mean, times by the mean rounded to the nearest
    /// tick (a move at least one tick). Reach sets, dependencies and conflicts are the
    /// cell's: the shield never depends on what was learned.
    ///
    /// A move time is a path's length over the robot's speed, so a robot found slower
    /// (or faster) than declared on the moves it made is taken to be so on the others:
    /// each move without enough data gets the declared time times the robot's
    /// [`move_ratio`], when it has one.
    pub fn learned_spec(&self) -> CellSpec {
        let mut spec = self.spec.clone();
        let params = self.parameters();
        for (r, rs) in spec.robots.iter_mut().enumerate() {
            let Some(ratio) = move_ratio(r, &params) else { continue };
            let l = rs.locations();
            for (i, m) in rs.move_ticks.iter_mut().enumerate() {
                if i / l != i % l {
                    *m = to_ticks(*m as f64 * self.spec.tick_s * ratio, self.spec.tick_s, 1);
                }
            }
        }
        for p in params {
            let Some(mean) = p.estimate.mean() else { continue };
            let r = &mut spec.robots[p.robot];
            match p.kind {
                ParamKind::Interrupt => r.interrupt = mean,
                ParamKind::Repair => r.repair_ticks = to_ticks(mean, spec.tick_s, 0),
                ParamKind::Duration { task } => {
                    if let Ok(i) = r.reach.binary_search(&task) {
                        r.work_ticks[i] = to_ticks(mean, spec.tick_s, 0);
                    }
                }
                ParamKind::Move { from, to } => {
                    let l = r.locations();
                    r.move_ticks[from as usize * l + to as usize] = to_ticks(mean, spec.tick_s, 1);
                }
            }
        }
        spec
    }
}

/// Robot `r`'s learned move times over its declared ones, over the moves with enough
/// data ([`MIN_MOVES_FOR_RATIO`] at least), each weighted by its count: the ratio of
/// the sums of observed and of declared seconds.
pub fn move_ratio(r: usize, params: &[Parameter]) -> Option<f64> {
    let (mut seen, mut declared, mut moves) = (0.0, 0.0, 0);
    for p in params.iter().filter(|p| p.robot == r && matches!(p.kind, ParamKind::Move { .. })) {
        if let Some(mean) = p.estimate.mean() {
            let n = p.estimate.count() as f64;
            seen += mean * n;
            declared += p.declared * n;
            moves += 1;
        }
    }
    (moves >= MIN_MOVES_FOR_RATIO && declared > 0.0).then(|| seen / declared)
}

/// The moves with enough data a robot needs before its other moves are scaled by its
/// [`move_ratio`]: two, so that one odd path does not set the speed of all.
pub const MIN_MOVES_FOR_RATIO: usize = 2;

/// Seconds to the nearest whole number of ticks, at least `min`.
pub fn to_ticks(seconds: f64, tick_s: f64, min: u32) -> u32 {
    let t = (seconds / tick_s).round();
    if t.is_finite() && t >= 0.0 { (t.min(u32::MAX as f64) as u32).max(min) } else { min }
}

#[cfg(test)]
mod tests;
