//! The web view's model of the running cell, built from what an observer receives:
//! the answers to `query state` (each robot's phase and place), the commands and
//! cycles copied to observers, `serve --learn`'s `learned` and `change` messages, the
//! bridge's `bridge` messages and whatever else observers are told (reloads, operator
//! actions). No I/O: lines in, JSON out.

use std::collections::VecDeque;

use serde_json::{Value, json};

/// How many finished cycles are kept (the page shows the last ones).
pub(crate) const KEEP_CYCLES: usize = 10_000;
/// How many `change` alarms and other notices are kept.
const KEEP_NOTICES: usize = 50;

/// One robot as last seen.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Robot {
    pub name: String,
    /// `idle`, `moving`, `working`, `broken`, `returning` or `repairing`.
    pub phase: String,
    /// The last location reached (a task or `home`).
    pub at: String,
    /// The target of the current job.
    pub target: Option<String>,
}

/// A bar of the Gantt chart: one robot in one phase from `start` to `end` (cell clock,
/// seconds; `end` is `None` while the phase lasts).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Segment {
    pub robot: usize,
    pub phase: String,
    /// Where: the task worked at, the target moved to.
    pub place: String,
    pub start: f64,
    pub end: Option<f64>,
}

/// A completed cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Cycle {
    pub cycle: u64,
    pub time_s: f64,
    /// When it ended, on the cell's clock.
    pub end: f64,
}

/// Everything the page shows that changes while the cell runs.
#[derive(Debug)]
pub(crate) struct Model {
    pub robots: Vec<Robot>,
    pub tasks: Vec<String>,
    pub done: Vec<String>,
    pub mode: String,
    /// Cycles completed (the executor's count).
    pub cycles_done: u64,
    /// The executor's clock: the latest event's time.
    pub time: f64,
    pub cycles: VecDeque<Cycle>,
    /// Where the current cycle started on the cell's clock (`None` until known).
    pub cycle_start: Option<f64>,
    pub gantt: Vec<Segment>,
    /// The previous cycle's chart, kept so that the page has one to show at a boundary.
    pub last_gantt: Vec<Segment>,
    pub last_gantt_start: Option<f64>,
    /// The latest `learned` message's parameters.
    pub learned: Option<Value>,
    pub changes: VecDeque<Value>,
    /// The latest `bridge` message.
    pub bridge: Option<Value>,
    /// Reloads, switches, operator actions and other messages to observers.
    pub notices: VecDeque<Value>,
    /// `running`, `paused`, `stopping` or `stopped` (the `run` of `welcome`, `state`
    /// and the operators' `run` messages).
    pub status: String,
    pub commands: u64,
    /// Whether the web view's own feed is connected to the executor.
    pub connected: bool,
    /// Lines received on the feed.
    pub lines: u64,
    /// Answers to `query state` received.
    pub states: u64,
}

impl Model {
    pub(crate) fn new(robots: &[String], tasks: &[String], mode: &str) -> Model {
        Model {
            robots: robots
                .iter()
                .map(|r| Robot {
                    name: r.clone(),
                    phase: "idle".into(),
                    at: "home".into(),
                    target: None,
                })
                .collect(),
            tasks: tasks.to_vec(),
            done: Vec::new(),
            mode: mode.to_string(),
            cycles_done: 0,
            time: 0.0,
            cycles: VecDeque::new(),
            cycle_start: None,
            gantt: Vec::new(),
            last_gantt: Vec::new(),
            last_gantt_start: None,
            learned: None,
            changes: VecDeque::new(),
            bridge: None,
            notices: VecDeque::new(),
            status: "running".into(),
            commands: 0,
            connected: false,
            lines: 0,
            states: 0,
        }
    }

    /// Apply one line the executor sent the feed. Returns whether observers in general
    /// receive it (the answers to the feed's own queries are not passed on).
    pub(crate) fn apply(&mut self, line: &str) -> bool {
        self.lines += 1;
        let Ok(v) = serde_json::from_str::<Value>(line) else {
            return false;
        };
        let kind = v["type"].as_str().unwrap_or("").to_string();
        match kind.as_str() {
            "state" => {
                self.states += 1;
                self.state(&v);
                false
            }
            "ack" | "error" | "welcome" | "actions" => {
                if kind == "welcome" {
                    self.welcome(&v);
                }
                kind == "actions"
            }
            "command" => {
                self.command(&v);
                true
            }
            "cycle" => {
                self.cycle(&v);
                true
            }
            "learned" => {
                self.learned = Some(v["parameters"].clone());
                true
            }
            "change" => {
                push(&mut self.changes, v);
                true
            }
            // A bridge's bad input is a notice; its state stays the last one reported.
            "bridge" if v["state"] == "error" => {
                push(&mut self.notices, v);
                true
            }
            "bridge" => {
                self.bridge = Some(v);
                true
            }
            _ => {
                self.notice(&kind, &v);
                push(&mut self.notices, v);
                true
            }
        }
    }

    fn welcome(&mut self, v: &Value) {
        if let Some(rs) = strings(&v["robots"]) {
            self.set_robots(&rs);
        }
        if let Some(ts) = strings(&v["tasks"]) {
            self.tasks = ts;
        }
        if let Some(c) = v["cycle"].as_u64() {
            self.cycles_done = c;
        }
        if let Some(t) = v["time"].as_f64() {
            self.time = t;
        }
        if let Some(m) = v["mode"].as_str() {
            self.mode = m.to_string();
        }
        if let Some(r) = v["run"].as_str() {
            self.status = r.to_string();
        }
    }

    /// Robots named anew (a reload switched to other robots): the ones kept keep
    /// their state.
    fn set_robots(&mut self, names: &[String]) {
        if names.iter().eq(self.robots.iter().map(|r| &r.name)) {
            return;
        }
        let old = std::mem::take(&mut self.robots);
        self.robots = names
            .iter()
            .map(|n| {
                old.iter().find(|r| &r.name == n).cloned().unwrap_or(Robot {
                    name: n.clone(),
                    phase: "idle".into(),
                    at: "home".into(),
                    target: None,
                })
            })
            .collect();
        self.gantt.clear();
    }

    /// An operator's action (`run`) changes what the header says.
    fn notice(&mut self, kind: &str, v: &Value) {
        if kind == "run"
            && let Some(s) = v["state"].as_str()
        {
            self.status = s.to_string();
        }
    }

    /// The answer to `query state`: every robot's phase; a phase that changed closes
    /// its bar of the chart and opens the next, at the executor's clock.
    fn state(&mut self, v: &Value) {
        if let Some(t) = v["time"].as_f64() {
            self.time = t;
        }
        if let Some(c) = v["cycle"].as_u64() {
            self.cycles_done = self.cycles_done.max(c);
        }
        if let Some(m) = v["mode"].as_str() {
            self.mode = m.to_string();
        }
        if let Some(d) = strings(&v["done"]) {
            self.done = d;
        }
        if let Some(s) = v["run"].as_str() {
            self.status = s.to_string();
        }
        if self.cycle_start.is_none() {
            self.cycle_start = Some(self.time);
        }
        let Some(list) = v["robots"].as_array() else {
            return;
        };
        let names: Vec<String> = list
            .iter()
            .filter_map(|r| r["robot"].as_str().map(str::to_string))
            .collect();
        self.set_robots(&names);
        for r in list {
            let Some(i) = self
                .robots
                .iter()
                .position(|x| Some(x.name.as_str()) == r["robot"].as_str())
            else {
                continue;
            };
            let phase = r["phase"].as_str().unwrap_or("idle").to_string();
            let at = r["at"].as_str().unwrap_or("home").to_string();
            let target = r["target"].as_str().map(str::to_string);
            self.set_phase(i, phase, at, target);
        }
    }

    /// A command: the robot is on its way from now (a `recover` sends a broken robot
    /// home: it is returning).
    fn command(&mut self, v: &Value) {
        self.commands += 1;
        let (Some(robot), Some(to)) = (v["robot"].as_str(), v["to"].as_str()) else {
            return;
        };
        let Some(i) = self.robots.iter().position(|r| r.name == robot) else {
            return;
        };
        let r = &self.robots[i];
        let phase = if r.phase == "broken" {
            "returning"
        } else {
            "moving"
        };
        let at = r.at.clone();
        self.set_phase(i, phase.into(), at, Some(to.to_string()));
    }

    fn set_phase(&mut self, i: usize, phase: String, at: String, target: Option<String>) {
        let r = &self.robots[i];
        let place = |phase: &str, at: &str, target: &Option<String>| match phase {
            "moving" | "returning" => target.clone().unwrap_or_else(|| at.to_string()),
            _ => at.to_string(),
        };
        let changed =
            r.phase != phase || place(&r.phase, &r.at, &r.target) != place(&phase, &at, &target);
        if changed {
            let now = self.time;
            if let Some(s) = self
                .gantt
                .iter_mut()
                .rev()
                .find(|s| s.robot == i && s.end.is_none())
            {
                s.end = Some(now.max(s.start));
            }
            if phase != "idle" {
                self.gantt.push(Segment {
                    robot: i,
                    place: place(&phase, &at, &target),
                    phase: phase.clone(),
                    start: now,
                    end: None,
                });
            }
        }
        let r = &mut self.robots[i];
        r.phase = phase;
        r.at = at;
        r.target = target;
    }

    /// A cycle completed: kept in the history, and the chart starts again.
    fn cycle(&mut self, v: &Value) {
        let (Some(c), Some(t)) = (v["cycle"].as_u64(), v["time_s"].as_f64()) else {
            return;
        };
        let end = match self.cycle_start {
            Some(s) if self.cycles.back().is_some() => s + t,
            _ => self.time.max(self.cycle_start.unwrap_or(0.0)),
        };
        self.cycles.push_back(Cycle {
            cycle: c,
            time_s: t,
            end,
        });
        while self.cycles.len() > KEEP_CYCLES {
            self.cycles.pop_front();
        }
        self.cycles_done = self.cycles_done.max(c);
        // Every robot is idle at home at a boundary: its bars end here.
        for s in self.gantt.iter_mut().filter(|s| s.end.is_none()) {
            s.end = Some(end.max(s.start));
        }
        for r in &mut self.robots {
            r.phase = "idle".into();
            r.at = "home".into();
            r.target = None;
        }
        self.last_gantt = std::mem::take(&mut self.gantt);
        self.last_gantt_start = self.cycle_start;
        self.cycle_start = Some(end);
        self.time = self.time.max(end);
        self.done.clear();
    }

    /// The mean of the cycles seen, seconds.
    pub(crate) fn mean_cycle_s(&self) -> Option<f64> {
        (!self.cycles.is_empty())
            .then(|| self.cycles.iter().map(|c| c.time_s).sum::<f64>() / self.cycles.len() as f64)
    }

    /// The last `n` cycles as JSON.
    pub(crate) fn cycles_json(&self, n: usize) -> Value {
        let skip = self.cycles.len().saturating_sub(n);
        Value::Array(
            self.cycles
                .iter()
                .skip(skip)
                .map(|c| json!({"cycle": c.cycle, "time_s": c.time_s, "end": c.end}))
                .collect(),
        )
    }

    /// The Gantt chart of the current cycle (and of the last one).
    pub(crate) fn gantt_json(&self) -> Value {
        let seg = |s: &Segment| {
            json!({
                "robot": self.robots.get(s.robot).map(|r| r.name.as_str()),
                "phase": s.phase, "place": s.place, "start": s.start, "end": s.end,
            })
        };
        json!({
            "start": self.cycle_start,
            "segments": self.gantt.iter().map(seg).collect::<Vec<_>>(),
            "last": {
                "start": self.last_gantt_start,
                "segments": self.last_gantt.iter().map(seg).collect::<Vec<_>>(),
            },
        })
    }

    pub(crate) fn robots_json(&self) -> Value {
        Value::Array(
            self.robots
                .iter()
                .map(|r| json!({"robot": r.name, "phase": r.phase, "at": r.at, "target": r.target}))
                .collect(),
        )
    }
}

fn push(q: &mut VecDeque<Value>, v: Value) {
    q.push_back(v);
    while q.len() > KEEP_NOTICES {
        q.pop_front();
    }
}

fn strings(v: &Value) -> Option<Vec<String>> {
    v.as_array().map(|a| {
        a.iter()
            .filter_map(|x| x.as_str().map(str::to_string))
            .collect()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> Model {
        Model::new(
            &["R00".into(), "R01".into()],
            &["t0".into(), "t1".into()],
            "control",
        )
    }

    fn state(time: f64, r0: (&str, &str, Option<&str>), r1: (&str, &str, Option<&str>)) -> String {
        let r = |name: &str, (p, at, t): (&str, &str, Option<&str>)| json!({"robot": name, "phase": p, "at": at, "target": t});
        json!({"type": "state", "cycle": 0, "time": time, "mode": "control",
               "robots": [r("R00", r0), r("R01", r1)], "done": []})
        .to_string()
    }

    #[test]
    fn phases_become_bars_and_cycles_restart_the_chart() {
        let mut m = model();
        assert!(!m.apply(&state(0.0, ("idle", "home", None), ("idle", "home", None))));
        assert!(m.apply(r#"{"type":"command","id":0,"robot":"R00","to":"t0"}"#));
        assert_eq!(m.robots[0].phase, "moving");
        m.apply(&state(
            1.5,
            ("working", "t0", Some("t0")),
            ("idle", "home", None),
        ));
        m.apply(&state(3.0, ("idle", "t0", None), ("idle", "home", None)));
        let bars: Vec<_> = m
            .gantt
            .iter()
            .map(|s| (s.phase.as_str(), s.place.as_str(), s.start, s.end))
            .collect();
        assert_eq!(
            bars,
            [
                ("moving", "t0", 0.0, Some(1.5)),
                ("working", "t0", 1.5, Some(3.0))
            ]
        );
        m.apply(r#"{"type":"command","id":1,"robot":"R00","to":"home"}"#);
        m.apply(r#"{"type":"cycle","cycle":1,"time_s":4.0}"#);
        assert_eq!(m.cycles_done, 1);
        assert!(m.gantt.is_empty());
        assert_eq!(m.last_gantt.len(), 3);
        assert_eq!(m.last_gantt[2].end, Some(3.0));
        m.apply(r#"{"type":"cycle","cycle":2,"time_s":5.0}"#);
        // The second cycle is known to start where the first ended.
        let ends: Vec<f64> = m.cycles.iter().map(|c| c.end).collect();
        assert_eq!(ends, [3.0, 8.0]);
        assert_eq!(m.mean_cycle_s(), Some(4.5));
        assert_eq!(m.cycles_json(1)[0]["cycle"], 2);
    }

    #[test]
    fn a_recover_is_a_return_and_notices_change_the_status() {
        let mut m = model();
        m.apply(&state(
            2.0,
            ("broken", "t1", Some("t1")),
            ("idle", "home", None),
        ));
        m.apply(r#"{"type":"command","id":4,"robot":"R00","to":"home"}"#);
        assert_eq!(m.robots[0].phase, "returning");
        assert!(m.apply(r#"{"type":"run","state":"paused","action":"pause","by":"operator"}"#));
        assert_eq!(m.status, "paused");
        m.apply(r#"{"type":"state","cycle":0,"time":2.5,"mode":"control","run":"stopping","robots":[],"done":[]}"#);
        assert_eq!(m.status, "stopping");
        assert!(m.apply(r#"{"type":"bridge","state":"up"}"#));
        assert_eq!(m.bridge.as_ref().unwrap()["state"], "up");
        assert!(m.apply(r#"{"type":"learned","parameters":[{"kind":"interrupt"}]}"#));
        assert_eq!(m.learned.as_ref().unwrap()[0]["kind"], "interrupt");
        assert!(!m.apply(r#"{"type":"ack","of":"query"}"#));
        assert!(!m.apply("not json"));
    }

    #[test]
    fn other_robots_after_a_switch_keep_the_ones_that_stay() {
        let mut m = model();
        m.apply(&state(
            1.0,
            ("working", "t0", Some("t0")),
            ("idle", "home", None),
        ));
        m.apply(
            &json!({"type":"state","cycle":3,"time":9.0,"mode":"control","done":[],
                    "robots":[{"robot":"R00","phase":"working","at":"t0"},
                              {"robot":"R09","phase":"idle","at":"home"}]})
            .to_string(),
        );
        let names: Vec<&str> = m.robots.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(names, ["R00", "R09"]);
        assert_eq!(m.cycles_done, 3);
    }
}
