//! The bridge's mirror of the executor's view of each robot: set from a `state` reply,
//! moved on by the commands the executor sends and the events the bridge forwards. An
//! event that does not fit it (an arrival where the robot was not sent, a `done` of a
//! task it is not working on, a repeat the controllers sent again after a restart) is
//! not forwarded: it would be refused, or it was applied already before a break.

use std::collections::HashMap;

use cell_runtime::control::executor::protocol::{Event, RobotReport};

/// What the executor believes a robot is doing.
#[derive(Clone, Debug, PartialEq)]
pub enum Phase {
    Idle,
    /// Commanded to `to`; `recover` for a broken robot sent home.
    Moving {
        to: String,
        recover: bool,
    },
    Working,
    Broken,
    Repairing,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Robot {
    pub phase: Phase,
    /// The last location reached.
    pub at: String,
    /// The unanswered command: its id and target.
    pub command: Option<(u64, String)>,
}

/// Every robot of the cell, by name.
#[derive(Clone, Debug, Default)]
pub struct Mirror {
    robots: HashMap<String, Robot>,
}

impl Mirror {
    /// The executor's view from its `state` reply.
    pub fn reset(&mut self, reports: &[RobotReport]) {
        self.robots.clear();
        for r in reports {
            let target = r.target.clone().unwrap_or_else(|| "home".into());
            let phase = match r.phase.as_str() {
                "moving" => Phase::Moving {
                    to: target.clone(),
                    recover: false,
                },
                "returning" => Phase::Moving {
                    to: "home".into(),
                    recover: true,
                },
                "working" => Phase::Working,
                "broken" => Phase::Broken,
                "repairing" => Phase::Repairing,
                _ => Phase::Idle,
            };
            let command = r.command.map(|id| match &phase {
                Phase::Moving { to, .. } => (id, to.clone()),
                _ => (id, target.clone()),
            });
            self.robots.insert(
                r.robot.clone(),
                Robot {
                    phase,
                    at: r.at.clone(),
                    command,
                },
            );
        }
    }

    pub fn robot(&self, name: &str) -> Option<&Robot> {
        self.robots.get(name)
    }

    /// The unanswered commands: robot, id and target, by robot name.
    pub fn unanswered(&self) -> Vec<(String, u64, String)> {
        let mut v: Vec<_> = self
            .robots
            .iter()
            .filter_map(|(n, r)| {
                r.command
                    .as_ref()
                    .map(|(id, to)| (n.clone(), *id, to.clone()))
            })
            .collect();
        v.sort();
        v
    }

    /// The executor commanded `robot` to `to`.
    pub fn command(&mut self, id: u64, robot: &str, to: &str) {
        if let Some(r) = self.robots.get_mut(robot) {
            if r.command.as_ref().is_some_and(|(c, _)| *c == id) {
                return; // sent again at a reconnection
            }
            let recover = r.phase == Phase::Broken;
            r.phase = Phase::Moving {
                to: to.into(),
                recover,
            };
            r.command = Some((id, to.into()));
        }
    }

    /// The robot a `reject` of command `id` is about.
    pub fn robot_of_command(&self, id: u64) -> Option<&str> {
        self.robots
            .iter()
            .find(|(_, r)| r.command.as_ref().is_some_and(|(c, _)| *c == id))
            .map(|(n, _)| n.as_str())
    }

    /// Why `e` (reported on `robot`'s topic or node) does not fit the executor's view,
    /// or `None` when it fits.
    pub fn misfit(&self, robot: &str, e: &Event) -> Option<String> {
        let Some(r) = self.robots.get(robot) else {
            return Some(format!("unknown robot `{robot}`"));
        };
        let ok = match e {
            Event::Arrived { at, .. } => matches!(&r.phase, Phase::Moving { to, .. } if to == at),
            Event::Interrupted { at, .. } => match &r.phase {
                Phase::Moving { to, recover: false } => to == at && at != "home",
                Phase::Working => r.at == *at,
                _ => false,
            },
            Event::Done { task, .. } => r.phase == Phase::Working && r.at == *task,
            Event::Repaired { .. } => r.phase == Phase::Repairing,
            Event::Reject { id, .. } => r.command.as_ref().is_some_and(|(c, _)| c == id),
        };
        if ok {
            None
        } else {
            Some(format!(
                "does not fit the executor's view of {robot} ({}; already applied, or wrong)",
                self.describe(r)
            ))
        }
    }

    fn describe(&self, r: &Robot) -> String {
        match &r.phase {
            Phase::Idle => format!("idle at {}", r.at),
            Phase::Moving { to, recover: false } => format!("moving from {} to {to}", r.at),
            Phase::Moving { .. } => format!("returning home from {}", r.at),
            Phase::Working => format!("working at {}", r.at),
            Phase::Broken => format!("broken at {}", r.at),
            Phase::Repairing => "repairing at home".into(),
        }
    }

    /// Move the view on by `e`, which fits it ([`Mirror::misfit`] is `None`).
    pub fn apply(&mut self, robot: &str, e: &Event) {
        let Some(r) = self.robots.get_mut(robot) else {
            return;
        };
        match e {
            Event::Arrived { at, .. } => {
                let recover = matches!(r.phase, Phase::Moving { recover: true, .. });
                r.at = at.clone();
                r.command = None;
                r.phase = if recover {
                    Phase::Repairing
                } else if at == "home" {
                    Phase::Idle
                } else {
                    Phase::Working
                };
            }
            Event::Interrupted { at, .. } => {
                r.at = at.clone();
                r.command = None;
                r.phase = Phase::Broken;
            }
            Event::Done { .. } | Event::Repaired { .. } => r.phase = Phase::Idle,
            Event::Reject { .. } => {
                r.phase = match r.phase {
                    Phase::Moving { recover: true, .. } => Phase::Broken,
                    _ => Phase::Idle,
                };
                r.command = None;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(
        robot: &str,
        phase: &str,
        at: &str,
        target: Option<&str>,
        command: Option<u64>,
    ) -> RobotReport {
        RobotReport {
            robot: robot.into(),
            phase: phase.into(),
            at: at.into(),
            target: target.map(Into::into),
            command,
        }
    }

    #[test]
    fn a_redelivered_arrival_is_stale_and_the_next_event_fits() {
        let mut m = Mirror::default();
        m.reset(&[report("R00", "working", "t3", Some("t3"), None)]);
        let arrived = Event::Arrived {
            robot: "R00".into(),
            at: "t3".into(),
            time: 1.0,
        };
        let done = Event::Done {
            robot: "R00".into(),
            task: "t3".into(),
            time: 2.0,
        };
        assert!(m.misfit("R00", &arrived).is_some());
        assert!(m.misfit("R00", &done).is_none());
        m.apply("R00", &done);
        assert!(m.misfit("R00", &done).is_some());
    }

    #[test]
    fn commands_recover_and_rejects() {
        let mut m = Mirror::default();
        m.reset(&[report("R00", "broken", "t3", None, None)]);
        m.command(7, "R00", "home");
        assert_eq!(m.unanswered(), vec![("R00".into(), 7, "home".into())]);
        let home = Event::Arrived {
            robot: "R00".into(),
            at: "home".into(),
            time: 1.0,
        };
        assert!(m.misfit("R00", &home).is_none());
        m.apply("R00", &home);
        assert_eq!(m.robot("R00").unwrap().phase, Phase::Repairing);
        m.apply(
            "R00",
            &Event::Repaired {
                robot: "R00".into(),
                time: 2.0,
            },
        );
        m.command(8, "R00", "t1");
        assert_eq!(m.robot_of_command(8), Some("R00"));
        let rej = Event::Reject {
            id: 8,
            reason: String::new(),
            time: None,
        };
        assert!(m.misfit("R00", &rej).is_none());
        m.apply("R00", &rej);
        assert_eq!(m.robot("R00").unwrap().phase, Phase::Idle);
        assert!(m.unanswered().is_empty());
    }
}
