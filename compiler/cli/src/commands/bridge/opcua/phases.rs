//! The table from a robot's `Phase` changes on its OPC UA server to the protocol's
//! events (`docs/BRIDGES.md`). A change that skips phases (a notification lost at a
//! reconnection, two changes between samples) yields the events of the phases in
//! between, in order; a change the table has no way to is refused with both phases.

use cell_runtime::control::executor::protocol::Event;

/// A value of a robot's `Phase` variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Phase {
    Idle,
    Moving,
    Working,
    Broken,
    Repairing,
}

impl Phase {
    pub fn parse(s: &str) -> Option<Phase> {
        Some(match s {
            "Idle" => Phase::Idle,
            "Moving" => Phase::Moving,
            "Working" => Phase::Working,
            "Broken" => Phase::Broken,
            "Repairing" => Phase::Repairing,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            Phase::Idle => "Idle",
            Phase::Moving => "Moving",
            Phase::Working => "Working",
            Phase::Broken => "Broken",
            Phase::Repairing => "Repairing",
        }
    }
}

/// What the bridge last knew of a robot on its server.
#[derive(Clone, Debug, PartialEq)]
pub struct Known {
    pub phase: Phase,
    /// The last location reached (`At`).
    pub at: String,
    /// The current motion is a recover (it started from `Broken`).
    pub recover: bool,
}

/// The changes of the table: from, to, and whether the step starts a motion (it
/// needs a command the bridge has called `Start` for).
const STEPS: [(Phase, Phase, bool); 9] = [
    (Phase::Idle, Phase::Moving, true),
    (Phase::Broken, Phase::Moving, true),
    (Phase::Moving, Phase::Working, false),
    (Phase::Moving, Phase::Idle, false),
    (Phase::Moving, Phase::Repairing, false),
    (Phase::Moving, Phase::Broken, false),
    (Phase::Working, Phase::Idle, false),
    (Phase::Working, Phase::Broken, false),
    (Phase::Repairing, Phase::Idle, false),
];

/// The shortest way through the table from `from` to `to` (at least one step when
/// `nonempty`), using a step that starts a motion only if `commanded`.
fn path(from: Phase, to: Phase, nonempty: bool, commanded: bool) -> Option<Vec<(Phase, Phase)>> {
    if from == to && !nonempty {
        return Some(Vec::new());
    }
    // Breadth first over at most five phases.
    let mut queue: std::collections::VecDeque<(Phase, Vec<(Phase, Phase)>)> =
        std::collections::VecDeque::from([(from, Vec::new())]);
    let mut seen = std::collections::HashSet::new();
    while let Some((p, way)) = queue.pop_front() {
        for &(a, b, starts) in &STEPS {
            if a != p || (starts && !commanded) {
                continue;
            }
            let mut w = way.clone();
            w.push((a, b));
            if b == to {
                return Some(w);
            }
            if seen.insert(b) {
                queue.push_back((b, w));
            }
        }
    }
    None
}

/// What a change yields.
#[derive(Debug)]
pub struct Change {
    pub events: Vec<Event>,
    /// What the bridge knows of the robot afterwards.
    pub known: Known,
    /// The change went through the start of a motion (it consumed a command).
    pub started: bool,
}

/// The events of `robot`'s change to `to` with `At` = `at`, at `time`, and what the
/// bridge knows of it afterwards. `commanded`: the bridge has started a command on it
/// that no change has consumed yet. `Err`: a change the table does not have.
pub fn change(
    robot: &str,
    known: &Known,
    to: Phase,
    at: &str,
    time: f64,
    commanded: bool,
) -> Result<Change, String> {
    let moved = at != known.at;
    let Some(way) = path(known.phase, to, moved, commanded) else {
        return Err(format!(
            "{robot}: a change of Phase from {} to {} (At `{}`, before `{}`) the table does not have",
            known.phase.name(),
            to.name(),
            at,
            known.at
        ));
    };
    let mut k = known.clone();
    let mut out = Vec::new();
    let mut started = false;
    // Steps before the last start of a motion happened where the robot was; the
    // others where it is now.
    let last_start = way
        .iter()
        .rposition(|(a, b)| *b == Phase::Moving && matches!(a, Phase::Idle | Phase::Broken));
    for (i, &(a, b)) in way.iter().enumerate() {
        let here = if last_start.is_some_and(|s| i < s) {
            known.at.clone()
        } else {
            at.to_string()
        };
        let r = robot.to_string();
        match (a, b) {
            (Phase::Idle, Phase::Moving) => {
                k.recover = false;
                started = true;
            }
            (Phase::Broken, Phase::Moving) => {
                k.recover = true;
                started = true;
            }
            (Phase::Moving, Phase::Working) => out.push(Event::Arrived {
                robot: r,
                at: here.clone(),
                time,
            }),
            (Phase::Moving, Phase::Idle) => {
                out.push(Event::Arrived {
                    robot: r.clone(),
                    at: here.clone(),
                    time,
                });
                if k.recover {
                    out.push(Event::Repaired { robot: r, time });
                } else if here != "home" {
                    out.push(Event::Done {
                        robot: r,
                        task: here.clone(),
                        time,
                    });
                }
            }
            (Phase::Moving, Phase::Repairing) => out.push(Event::Arrived {
                robot: r,
                at: "home".into(),
                time,
            }),
            (Phase::Moving | Phase::Working, Phase::Broken) => out.push(Event::Interrupted {
                robot: r,
                at: here.clone(),
                time,
            }),
            (Phase::Working, Phase::Idle) => out.push(Event::Done {
                robot: r,
                task: here.clone(),
                time,
            }),
            (Phase::Repairing, Phase::Idle) => out.push(Event::Repaired { robot: r, time }),
            _ => {}
        }
        if a == Phase::Moving {
            k.recover = false;
        }
        k.phase = b;
        k.at = here;
    }
    k.at = at.to_string();
    Ok(Change {
        events: out,
        known: k,
        started,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn known(phase: Phase, at: &str) -> Known {
        Known {
            phase,
            at: at.into(),
            recover: false,
        }
    }

    fn kinds(v: &[Event]) -> Vec<String> {
        v.iter()
            .map(|e| match e {
                Event::Arrived { at, .. } => format!("arrived {at}"),
                Event::Interrupted { at, .. } => format!("interrupted {at}"),
                Event::Done { task, .. } => format!("done {task}"),
                Event::Repaired { .. } => "repaired".into(),
                Event::Reject { id, .. } => format!("reject {id}"),
            })
            .collect()
    }

    #[test]
    fn the_table() {
        let cases: [(Phase, &str, Phase, &str, &[&str]); 8] = [
            (Phase::Moving, "home", Phase::Working, "t1", &["arrived t1"]),
            (
                Phase::Moving,
                "home",
                Phase::Idle,
                "t1",
                &["arrived t1", "done t1"],
            ),
            (Phase::Moving, "t1", Phase::Idle, "home", &["arrived home"]),
            (
                Phase::Moving,
                "t1",
                Phase::Broken,
                "t2",
                &["interrupted t2"],
            ),
            (Phase::Working, "t1", Phase::Idle, "t1", &["done t1"]),
            (
                Phase::Working,
                "t1",
                Phase::Broken,
                "t1",
                &["interrupted t1"],
            ),
            (Phase::Repairing, "home", Phase::Idle, "home", &["repaired"]),
            (Phase::Idle, "t1", Phase::Moving, "t1", &[]),
        ];
        for (from, at0, to, at, want) in cases {
            let c = change("R", &known(from, at0), to, at, 1.0, true).unwrap();
            assert_eq!(kinds(&c.events), want, "{from:?} -> {to:?}");
            assert_eq!((c.known.phase, c.known.at.as_str()), (to, at));
        }
    }

    #[test]
    fn a_recover_ends_in_a_repair() {
        let c = change(
            "R",
            &known(Phase::Broken, "t1"),
            Phase::Moving,
            "t1",
            1.0,
            true,
        )
        .unwrap();
        assert!(c.events.is_empty() && c.known.recover && c.started);
        let k = c.known;
        let c2 = change("R", &k, Phase::Idle, "home", 2.0, false).unwrap();
        assert_eq!(kinds(&c2.events), ["arrived home", "repaired"]);
        assert!(!c2.known.recover && !c2.started);
        let c3 = change("R", &k, Phase::Repairing, "home", 2.0, false).unwrap();
        assert_eq!(kinds(&c3.events), ["arrived home"]);
    }

    #[test]
    fn skipped_phases_yield_the_events_between() {
        // Working at t1, then done, commanded and arrived at t2 unseen.
        let c = change(
            "R",
            &known(Phase::Working, "t1"),
            Phase::Working,
            "t2",
            1.0,
            true,
        )
        .unwrap();
        assert_eq!(kinds(&c.events), ["done t1", "arrived t2"]);
        assert!(c.started);
        // Moving to t3 and done there, unseen.
        let c = change(
            "R",
            &known(Phase::Moving, "t1"),
            Phase::Idle,
            "t3",
            1.0,
            false,
        )
        .unwrap();
        assert_eq!(kinds(&c.events), ["arrived t3", "done t3"]);
        // Without a command a robot cannot start a motion.
        let e = change(
            "R",
            &known(Phase::Idle, "home"),
            Phase::Working,
            "t1",
            1.0,
            false,
        )
        .unwrap_err();
        assert!(e.contains("from Idle to Working"), "{e}");
        let e = change(
            "R",
            &known(Phase::Repairing, "home"),
            Phase::Broken,
            "t1",
            1.0,
            false,
        )
        .unwrap_err();
        assert!(e.contains("the table does not have"), "{e}");
    }
}
