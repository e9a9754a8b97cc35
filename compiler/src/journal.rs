//! Feeding the journals that `cellc serve --journal` writes to the runtime's learner.
//! The runtime's journal reader ([`cell_runtime::control::executor::journal::read`]) reads the
//! lines; this module maps each record onto the cell (robot and location names to
//! indices) and applies it to a [`Learner`], so that a journal of another cell, a line
//! that is not a record, or an event that makes no sense for the cell is an error
//! naming the file and the line. A cut-off last line (a crash in the middle of a write)
//! is ignored, and said.

use std::collections::HashMap;
use std::fmt;

use cell_runtime::control::executor::journal::{self, Logged};
use cell_runtime::control::executor::protocol::{Event as Msg, Outgoing};
use cell_runtime::control::learn::{Change, Event, Learner};
use cell_runtime::model::spec::{CellSpec, HOME, LocalLoc};

/// A journal that cannot be used: the file, the line (from 1, when known) and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct JournalError {
    pub file: String,
    pub line: Option<usize>,
    pub message: String,
}

impl fmt::Display for JournalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(n) => write!(f, "{}:{}: {}", self.file, n, self.message),
            None => write!(f, "{}: {}", self.file, self.message),
        }
    }
}

impl std::error::Error for JournalError {}

/// What one journal held.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JournalSummary {
    pub file: String,
    /// The run's seed, from the header.
    pub seed: u64,
    /// Records read (the header not counted).
    pub records: u64,
    /// Events of the cell applied to the learner (reject included).
    pub events: u64,
    pub commands: u64,
    /// `cycle` messages: completed cycles.
    pub cycles: u64,
    /// Records of other message types, ignored.
    pub ignored: u64,
    /// The line of a cut-off last line that was ignored.
    pub cut_off: Option<usize>,
    /// Changes of an interruption probability found while reading, with their line.
    pub changes: Vec<(usize, Change)>,
}

/// The cell's names, for mapping a journal's records onto the spec.
pub struct Names {
    spec: CellSpec,
    robots: HashMap<String, usize>,
    tasks: HashMap<String, usize>,
}

impl Names {
    pub fn new(spec: &CellSpec) -> Names {
        Names {
            spec: spec.clone(),
            robots: spec
                .robots
                .iter()
                .enumerate()
                .map(|(i, r)| (r.name.clone(), i))
                .collect(),
            tasks: spec
                .tasks
                .iter()
                .enumerate()
                .map(|(i, t)| (t.name.clone(), i))
                .collect(),
        }
    }

    /// Apply one journal record to `learner`: `Ok(None)` for a record the learner has
    /// no use for, else what [`Learner::apply`] found.
    pub fn apply(&self, learner: &mut Learner, msg: &Logged) -> Result<Option<Change>, String> {
        let event = match msg {
            Logged::In(e) => self.event(e)?,
            Logged::Out(Outgoing::Command { id, robot, to }) => self.command(*id, robot, to)?,
            Logged::Out(_) | Logged::Op(_) | Logged::Other(_) => return Ok(None),
        };
        learner.apply(&event).map_err(|e| e.0)
    }

    fn robot(&self, name: &str) -> Result<usize, String> {
        self.robots.get(name).copied().ok_or_else(|| {
            format!(
                "unknown robot `{name}` (the cell `{}` has no such robot)",
                self.spec.name
            )
        })
    }

    /// A location of robot `r` by name: `home` or a task in its reach.
    fn loc(&self, r: usize, name: &str) -> Result<LocalLoc, String> {
        if name == "home" {
            return Ok(HOME);
        }
        let robot = &self.spec.robots[r];
        let Some(&t) = self.tasks.get(name) else {
            return Err(format!("unknown task `{name}`"));
        };
        robot.local(t).ok_or_else(|| {
            format!(
                "task `{name}` is not in the reach of robot `{}`",
                robot.name
            )
        })
    }

    /// A cell event of the protocol as the learner's event.
    pub fn event(&self, e: &Msg) -> Result<Event, String> {
        Ok(match e {
            Msg::Arrived { robot, at, time } => {
                let robot = self.robot(robot)?;
                Event::Arrived {
                    robot,
                    at: self.loc(robot, at)?,
                    time: *time,
                }
            }
            Msg::Interrupted { robot, at, time } => {
                let robot = self.robot(robot)?;
                Event::Interrupted {
                    robot,
                    at: self.loc(robot, at)?,
                    time: *time,
                }
            }
            Msg::Done { robot, task, time } => {
                let robot = self.robot(robot)?;
                let at = self.loc(robot, task)?;
                if at == HOME {
                    return Err("`done` names `home`, not a task".into());
                }
                Event::Done {
                    robot,
                    at,
                    time: *time,
                }
            }
            Msg::Repaired { robot, time } => Event::Repaired {
                robot: self.robot(robot)?,
                time: *time,
            },
            Msg::Reject { id, .. } => Event::Reject { id: *id },
        })
    }

    /// A command the executor sent, as the learner's event.
    pub fn command(&self, id: u64, robot: &str, to: &str) -> Result<Event, String> {
        let robot = self.robot(robot)?;
        Ok(Event::Command {
            id,
            robot,
            to: self.loc(robot, to)?,
        })
    }
}

/// The line number (from 1) of every record of a journal read by the runtime's
/// reader: it reads the whole lines after the header and skips blank ones.
fn record_lines(bytes: &[u8], valid_len: usize) -> Vec<usize> {
    bytes[..valid_len]
        .split(|&b| b == b'\n')
        .enumerate()
        .skip(1)
        .filter(|(_, l)| !l.iter().all(u8::is_ascii_whitespace))
        .map(|(i, _)| i + 1)
        .collect()
}

/// Read journal `bytes` (from `file`) of cell `spec` into `learner`, as a new run of
/// the cell. On an error the learner keeps what the lines before it brought.
pub fn read(
    file: &str,
    bytes: &[u8],
    spec: &CellSpec,
    learner: &mut Learner,
) -> Result<JournalSummary, JournalError> {
    let err = |line: Option<usize>, message: String| JournalError {
        file: file.to_string(),
        line,
        message,
    };
    let j = journal::read(bytes).map_err(|e| err(None, e.0))?;
    j.check_cell(spec).map_err(|e| err(Some(1), e.0))?;
    let lines = record_lines(bytes, j.valid_len);
    let names = Names::new(spec);
    let mut sum = JournalSummary {
        file: file.to_string(),
        seed: j.header.seed,
        cut_off: j.cut_off.map(|_| lines.last().copied().unwrap_or(1) + 1),
        ..JournalSummary::default()
    };
    learner.new_run();
    let mut last_seq: Option<u64> = None;
    // Records before a reload that changed robots or tasks are of the cell before.
    let start = j.current_start();
    for (k, record) in j.records.iter().enumerate() {
        let n = lines.get(k).copied();
        if let Some(s) = last_seq.filter(|&s| record.seq <= s) {
            return Err(err(
                n,
                format!(
                    "record seq {} after seq {s}: records out of order",
                    record.seq
                ),
            ));
        }
        last_seq = Some(record.seq);
        sum.records += 1;
        if k < start {
            sum.ignored += 1;
            continue;
        }
        let event = match &record.msg {
            Logged::In(e) => names.event(e),
            Logged::Out(Outgoing::Command { id, robot, to }) => names.command(*id, robot, to),
            Logged::Out(Outgoing::Cycle { .. }) => {
                sum.cycles += 1;
                continue;
            }
            Logged::Out(_) | Logged::Op(_) | Logged::Other(_) => {
                sum.ignored += 1;
                continue;
            }
        }
        .map_err(|m| err(n, m))?;
        match learner.apply(&event) {
            Ok(change) => {
                if matches!(event, Event::Command { .. }) {
                    sum.commands += 1;
                } else {
                    sum.events += 1;
                }
                if let Some(c) = change {
                    sum.changes.push((n.unwrap_or(0), c));
                }
            }
            Err(e) => return Err(err(n, format!("the event makes no sense here: {e}"))),
        }
    }
    Ok(sum)
}
