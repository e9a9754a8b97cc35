//! The bridge's loop, the same for every controllers' interface: it holds the
//! executor's connection (reconnecting with backoff), forwards the executor's commands
//! to the controllers' side, checks each report of the controllers (malformed, unknown
//! robot or task, an exact repeat, a change that does not fit the executor's view),
//! puts the good ones in order of their times and forwards them, and acknowledges a
//! report to its side only once the executor has answered it, so that a report is
//! never lost across a restart of the executor, of the controllers' side or of the
//! bridge. After every hello it asks the executor for its `state` and reconciles.

use std::collections::{HashMap, HashSet, VecDeque};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use cell_runtime::control::executor::protocol::{Event, Outgoing};
use codespan_reporting::term::termcolor::WriteColor;

use super::executor::ExecutorLink;
use super::link::{Backoff, Controllers, Input, Report};
use super::mirror::Mirror;
use super::order::{Order, Pending};

/// The counts of what the bridge refused or repaired, each logged with its input.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Tally {
    /// Payloads that are no event.
    pub malformed: u64,
    /// Reports for a robot the cell does not have (or naming another than their
    /// topic's or node's).
    pub unknown_robot: u64,
    /// Reports naming a task the cell does not have.
    pub unknown_task: u64,
    /// Exact repeats of the last report of the same robot, dropped.
    pub repeats: u64,
    /// Reports that do not fit the executor's view (already applied, or wrong).
    pub misfits: u64,
    /// Events the executor refused.
    pub refused: u64,
    /// Events whose time was raised to the last time sent.
    pub late: u64,
    /// Events forwarded and acknowledged by the executor.
    pub forwarded: u64,
}

/// A line sent to the executor, waiting for its answer.
enum Await {
    Hello,
    Query,
    Bridge,
    Event(Pending),
}

/// The bridge. See the module documentation.
pub struct Bridge<'a> {
    exec: ExecutorLink,
    ctl: &'a mut dyn Controllers,
    rx: Receiver<Input>,
    stderr: &'a mut dyn WriteColor,
    order: Order,
    mirror: Mirror,
    awaiting: VecDeque<Await>,
    robots: HashSet<String>,
    tasks: HashSet<String>,
    /// A `state` reply came after the last hello, and no other query is out.
    reconciled: bool,
    exec_ever: bool,
    exec_down_said: bool,
    next_try: Option<Instant>,
    backoff: Backoff,
    /// The controllers' side: up or down (`None`: not yet known), and ever up.
    ctl_up: Option<bool>,
    ctl_ever: bool,
    ctl_detail: String,
    last_by_robot: HashMap<String, Event>,
    pub tally: Tally,
}

impl<'a> Bridge<'a> {
    pub fn new(
        exec: ExecutorLink,
        ctl: &'a mut dyn Controllers,
        rx: Receiver<Input>,
        window: Duration,
        stderr: &'a mut dyn WriteColor,
    ) -> Bridge<'a> {
        Bridge {
            exec,
            ctl,
            rx,
            stderr,
            order: Order::new(window),
            mirror: Mirror::default(),
            awaiting: VecDeque::new(),
            robots: HashSet::new(),
            tasks: HashSet::new(),
            reconciled: false,
            exec_ever: false,
            exec_down_said: false,
            next_try: None,
            backoff: Backoff::default(),
            ctl_up: None,
            ctl_ever: false,
            ctl_detail: String::new(),
            last_by_robot: HashMap::new(),
            tally: Tally::default(),
        }
    }

    fn log(&mut self, msg: &str) {
        let _ = writeln!(self.stderr, "bridge: {msg}");
        let _ = self.stderr.flush();
    }

    /// Run until the controllers' side is gone for good, or the executor refuses the
    /// bridge (`Err`: why; a wrong token, another cell).
    pub fn run(&mut self) -> Result<(), String> {
        loop {
            let now = Instant::now();
            if !self.exec.is_up() && self.next_try.is_none_or(|t| now >= t) {
                self.connect(now);
            }
            let mut until = now + Duration::from_secs(1);
            if let (Some(d), true) = (self.order.due(), self.reconciled) {
                until = until.min(d);
            }
            if let (Some(t), false) = (self.next_try, self.exec.is_up()) {
                until = until.min(t);
            }
            match self.rx.recv_timeout(until.saturating_duration_since(now)) {
                Ok(m) => self.input(m)?,
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return Ok(()),
            }
            while let Ok(m) = self.rx.try_recv() {
                self.input(m)?;
            }
            if self.exec.is_up() && self.reconciled {
                self.flush(Instant::now());
            }
        }
    }

    fn connect(&mut self, now: Instant) {
        match self.exec.connect() {
            Ok(()) => {
                self.awaiting.clear();
                self.awaiting.push_back(Await::Hello);
                self.reconciled = false;
                self.next_try = None;
            }
            Err(e) => {
                if !self.exec_down_said {
                    self.exec_down_said = true;
                    let addr = self.exec.addr.clone();
                    self.log(&format!(
                        "executor unreachable at {addr} ({e}); retrying (start `cellc serve CELL --listen {addr}`)"
                    ));
                }
                self.next_try = Some(self.backoff.next(now));
            }
        }
    }

    /// The executor's connection broke: what was sent and not answered goes again.
    fn lost_executor(&mut self) {
        self.exec.close();
        let sent: Vec<Pending> = self
            .awaiting
            .drain(..)
            .filter_map(|a| match a {
                Await::Event(p) => Some(p),
                _ => None,
            })
            .collect();
        self.order.requeue(sent, Instant::now());
        self.reconciled = false;
        self.next_try = Some(Instant::now());
        if !self.exec_down_said {
            self.exec_down_said = true;
            let addr = self.exec.addr.clone();
            self.log(&format!(
                "executor at {addr} unreachable (connection lost); reconnecting"
            ));
        }
    }

    fn send_line(&mut self, line: &str, a: Await) {
        if self.exec.send(line) {
            self.awaiting.push_back(a);
        } else {
            if let Await::Event(p) = a {
                self.order.requeue(vec![p], Instant::now());
            }
            self.lost_executor();
        }
    }

    /// Tell the observers (through the executor) that a side changed state.
    fn say(&mut self, side: &str, state: &str, detail: &str) {
        if !self.exec.is_up() || matches!(self.awaiting.front(), Some(Await::Hello)) {
            return;
        }
        let line =
            serde_json::json!({"type": "bridge", "side": side, "state": state, "detail": detail});
        self.send_line(&line.to_string(), Await::Bridge);
    }

    fn input(&mut self, m: Input) -> Result<(), String> {
        match m {
            Input::Serve { conn, line } if conn == self.exec.conn && self.exec.is_up() => {
                self.executor_line(&line)
            }
            Input::ServeClosed { conn, refused } if conn == self.exec.conn && self.exec.is_up() => {
                if let (Some(why), Some(Await::Hello)) = (refused, self.awaiting.front()) {
                    return Err(format!("the executor at {}: {why}", self.exec.addr));
                }
                self.lost_executor();
                Ok(())
            }
            Input::Serve { .. } | Input::ServeClosed { .. } => Ok(()),
            Input::Up { detail } => {
                if self.ctl_up != Some(true) {
                    let state = if self.ctl_ever {
                        "reconnected"
                    } else {
                        "connected"
                    };
                    self.log(&format!("controllers {state}: {detail}"));
                    self.ctl_up = Some(true);
                    self.ctl_ever = true;
                    self.ctl_detail = detail.clone();
                    self.say("controllers", state, &detail);
                }
                // Every command still unanswered goes again (a repeat is a no-op).
                if self.reconciled {
                    for (robot, id, to) in self.mirror.unanswered() {
                        self.ctl.command(id, &robot, &to);
                    }
                }
                Ok(())
            }
            Input::Down { detail } => {
                if self.ctl_up != Some(false) {
                    self.log(&format!("controllers unreachable: {detail}; retrying"));
                    self.ctl_up = Some(false);
                    self.ctl_detail = detail.clone();
                    self.say("controllers", "unreachable", &detail);
                }
                Ok(())
            }
            Input::Refused { detail } => Err(detail),
            Input::Report(r) => {
                self.report(r);
                Ok(())
            }
        }
    }

    fn bad(
        &mut self,
        what: &str,
        count: u64,
        source: &str,
        raw: &str,
        why: &str,
        ack: Option<u64>,
    ) {
        let line = format!("bad input #{count} ({what}) from {source}: {raw}: {why}");
        self.log(&line);
        // Observers hear of it too (the contract's `error`); the bridge goes on.
        self.say("controllers", "error", &line);
        if let Some(h) = ack {
            self.ctl.ack(h);
        }
    }

    fn report(&mut self, r: Report) {
        let ev = match r.event {
            Ok(e) => e,
            Err(why) => {
                self.tally.malformed += 1;
                let n = self.tally.malformed;
                self.bad("malformed", n, &r.source, &r.raw, &why, r.ack);
                return;
            }
        };
        if self.last_by_robot.get(&r.robot) == Some(&ev) {
            self.tally.repeats += 1;
            if let Some(h) = r.ack {
                self.ctl.ack(h);
            }
            return;
        }
        self.last_by_robot.insert(r.robot.clone(), ev.clone());
        let p = Pending {
            robot: r.robot,
            event: ev,
            source: r.source,
            raw: r.raw,
            ack: r.ack,
        };
        self.order.push(p, Instant::now());
    }

    /// Why a report names something the cell does not have (robot, task), if it does.
    fn unknown(&self, p: &Pending) -> Option<(&'static str, String)> {
        if !self.robots.contains(&p.robot) {
            return Some((
                "unknown robot",
                format!("the cell has no robot `{}`", p.robot),
            ));
        }
        if let Some(r) = p.event.robot().filter(|r| *r != p.robot) {
            return Some((
                "unknown robot",
                format!("it names robot `{r}` on the place of `{}`", p.robot),
            ));
        }
        let place = match &p.event {
            Event::Arrived { at, .. } | Event::Interrupted { at, .. } => Some((at, true)),
            Event::Done { task, .. } => Some((task, false)),
            _ => None,
        };
        match place {
            Some((t, home_ok)) if !(self.tasks.contains(t) || (home_ok && t == "home")) => {
                Some(("unknown task", format!("the cell has no task `{t}`")))
            }
            _ => None,
        }
    }

    /// Forward the events that are due, in order, each checked first.
    fn flush(&mut self, now: Instant) {
        for mut p in self.order.take(now) {
            if let Some((what, why)) = self.unknown(&p) {
                let n = if what == "unknown robot" {
                    self.tally.unknown_robot += 1;
                    self.tally.unknown_robot
                } else {
                    self.tally.unknown_task += 1;
                    self.tally.unknown_task
                };
                self.bad(what, n, &p.source, &p.raw, &why, p.ack);
                continue;
            }
            if let Some(why) = self.mirror.misfit(&p.robot, &p.event) {
                self.tally.misfits += 1;
                let n = self.tally.misfits;
                self.bad("not applicable", n, &p.source, &p.raw, &why, p.ack);
                continue;
            }
            if self.order.clamp(&mut p.event) {
                self.tally.late += 1;
                let t = p.event.time().unwrap_or_default();
                self.log(&format!(
                    "late event from {}: {}: sent with time {t}",
                    p.source, p.raw
                ));
            }
            self.mirror.apply(&p.robot, &p.event);
            let line = p.event.to_line();
            self.send_line(&line, Await::Event(p));
            if !self.exec.is_up() {
                // The rest waits for the reconnection (requeued by `lost_executor`).
                return;
            }
        }
    }

    fn executor_line(&mut self, line: &str) -> Result<(), String> {
        let Ok(msg) = serde_json::from_str::<Outgoing>(line) else {
            return Ok(()); // a message this bridge does not know
        };
        match msg {
            Outgoing::Welcome {
                robots,
                tasks,
                cycle,
                resumed,
                ..
            } => {
                self.robots = robots.into_iter().collect();
                self.tasks = tasks.into_iter().collect();
                self.ctl.welcome(&self.robots)?;
                let r = if resumed {
                    ", resumed from its journal"
                } else {
                    ""
                };
                self.log(&format!("executor at cycle {cycle}{r}"));
            }
            Outgoing::Command { id, robot, to } => {
                self.mirror.command(id, &robot, &to);
                self.ctl.command(id, &robot, &to);
            }
            Outgoing::Cycle { cycle, time_s } => {
                let t = &self.tally;
                let msg = format!(
                    "cycle {cycle}: {time_s:.3} s (forwarded {}, malformed {}, unknown robot {}, unknown task {}, repeats {}, not applicable {}, refused {}, late {})",
                    t.forwarded,
                    t.malformed,
                    t.unknown_robot,
                    t.unknown_task,
                    t.repeats,
                    t.misfits,
                    t.refused,
                    t.late
                );
                self.log(&msg);
            }
            Outgoing::Ack { .. } => self.answered(None),
            Outgoing::Error { message, input } => {
                if matches!(self.awaiting.front(), Some(Await::Hello)) {
                    self.awaiting.pop_front();
                    if message.contains("another cell is connected") {
                        self.log(&format!("executor: {message}; trying again"));
                        self.lost_executor();
                        self.next_try = Some(self.backoff.next(Instant::now()));
                        return Ok(());
                    }
                    return Err(format!(
                        "the executor at {} refused the bridge: {message}",
                        self.exec.addr
                    ));
                }
                self.answered(Some((message, input)));
            }
            Outgoing::State {
                robots,
                time,
                cycle,
                ..
            } => {
                if matches!(self.awaiting.front(), Some(Await::Query)) {
                    self.awaiting.pop_front();
                }
                self.mirror.reset(&robots);
                self.order.floor(time);
                self.ctl.reconciled(time, &self.mirror);
                self.reconciled = !self.awaiting.iter().any(|a| matches!(a, Await::Query));
                let pending = self.mirror.unanswered().len();
                self.log(&format!(
                    "reconciled with the executor's state: cycle {cycle}, time {time}, {pending} commands unanswered"
                ));
            }
            _ => {}
        }
        Ok(())
    }

    /// The answer (an ack, or an error) to the oldest line waiting for one.
    fn answered(&mut self, error: Option<(String, String)>) {
        match (self.awaiting.pop_front(), error) {
            (Some(Await::Hello), None) => self.welcomed(),
            (Some(Await::Event(p)), None) => {
                self.tally.forwarded += 1;
                if let Some(h) = p.ack {
                    self.ctl.ack(h);
                }
            }
            (Some(Await::Event(p)), Some((message, input))) => {
                self.tally.refused += 1;
                let n = self.tally.refused;
                self.bad(
                    "refused by the executor",
                    n,
                    &p.source,
                    &input,
                    &message,
                    p.ack,
                );
                // The view may be wrong: ask again before forwarding more.
                self.query_state();
            }
            (_, Some((message, input))) => self.log(&format!("executor: {message}: {input}")),
            (_, None) => {}
        }
    }

    fn query_state(&mut self) {
        self.reconciled = false;
        self.send_line("{\"type\":\"query\",\"what\":\"state\"}", Await::Query);
    }

    /// The hello was acknowledged: say so, and learn the executor's state.
    fn welcomed(&mut self) {
        let state = if self.exec_ever {
            "reconnected"
        } else {
            "connected"
        };
        let addr = self.exec.addr.clone();
        self.log(&format!("executor {state} at {addr}"));
        self.exec_ever = true;
        self.exec_down_said = false;
        self.backoff.reset();
        self.query_state();
        self.say("executor", state, &addr);
        if let Some(up) = self.ctl_up {
            let detail = self.ctl_detail.clone();
            self.say(
                "controllers",
                if up { "connected" } else { "unreachable" },
                &detail,
            );
        }
    }
}
