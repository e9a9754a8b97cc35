//! Schedules replayed through the shield ([`replay`]), and their working phases as
//! table rows ([`schedule_rows`]).

use crate::model::automaton::{Action, Automaton, Phase};
use crate::plan::budget::take;
use crate::sim::{Observer, TraceEvent, TraceRecorder};

/// One row of a schedule table: `robot` worked on `task` from tick `start` to `end`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ScheduleRow {
    pub robot: usize,
    pub task: usize,
    pub start: u64,
    pub end: u64,
}

/// A schedule replayed through the shield.
#[derive(Clone, Debug, PartialEq)]
pub struct Replay {
    pub ticks: u64,
    pub events: Vec<TraceEvent>,
    pub completed: bool,
}

/// Replay `actions` from the initial state, checking each against the shield; the
/// trace of phases. `Err` names the first action the shield does not allow.
pub fn replay(aut: &Automaton, actions: &[Action]) -> Result<Replay, String> {
    let mut rec = TraceRecorder::new(aut);
    let mut s = aut.initial();
    rec.start(&s);
    let mut ticks = 0u64;
    let mut acts = Vec::new();
    for (i, &a) in actions.iter().enumerate() {
        aut.allowed(&s, &mut acts);
        if !acts.contains(&a) {
            return Err(format!("step {i}: {} is not allowed", aut.action_name(a)));
        }
        ticks += take(aut, &mut s, a);
        rec.step(a, &s, ticks);
    }
    let completed = aut.cycle_completed(&s);
    Ok(Replay { ticks, events: rec.finish(), completed })
}

/// The working phases of a trace as schedule rows, sorted by start, robot.
pub fn schedule_rows(events: &[TraceEvent]) -> Vec<ScheduleRow> {
    let mut rows: Vec<ScheduleRow> = events
        .iter()
        .filter(|e| e.phase == Phase::Working)
        .filter_map(|e| {
            Some(ScheduleRow { robot: e.robot, task: e.task?, start: e.start, end: e.end })
        })
        .collect();
    rows.sort_by_key(|r| (r.start, r.robot));
    rows
}
