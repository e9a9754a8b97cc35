//! The model at run time: the executor's core, with no I/O.
//!
//! A running cell reports what its robots did (events); the executor keeps the
//! automaton's state from those reports and answers with commands that the shield
//! allows, chosen by a scheduler (`control` mode) or by someone watching (`advise`
//! mode, the `choose` message). Transports (standard input and output, TCP) and the
//! journal file live in the compiler's `cellc serve`; they feed lines to
//! [`Executor::handle_batch`], write [`Executor::take_journal`] to disk, and then send
//! what it returned. The contract is `docs/PROTOCOL.md`.
//!
//! # Time
//! The executor's state is *observed*: each robot's phase, location and target, and
//! the tasks done, as the events say. A motion is current from its command until the
//! cell reports its end (`arrived` or `interrupted`), however long that takes; work
//! lasts until `done`, a repair until `repaired`. The shield ([`Automaton::allowed`])
//! reads phases, locations and targets only, so safety never depends on timing, and
//! several robots may move at once with their events in any order.
//!
//! The schedulers were built for the model, whose states also hold each busy robot's
//! ticks left (`rt`). The executor fills `rt` in with the model's estimate: the model's
//! duration of the phase minus the time since the phase began on the cell's clock
//! (the events' `time`), at least one tick while the phase has not ended, at most the
//! model's duration. When reality runs as the model says, the scheduler sees exactly
//! the states of a simulation; when a robot is slower, it is seen as about to finish;
//! when faster, its event arrives early and the scheduler decides then. The estimate
//! only ranks the shield's actions: it is never a reason to command anything.
//!
//! # Decisions
//! After the events of one batch (the lines that arrived together) are applied, the
//! executor asks the shield for the allowed actions and the scheduler for one of
//! them, applies it (a `command`), and repeats until the scheduler chooses `advance`
//! (wait) or nothing else is allowed: the simulator's loop, with the environment step
//! replaced by the cell. Events of one batch are applied together so that robots that
//! finish at the same instant are decided on together, as in the model.

mod decide;
pub mod journal;
pub mod operator;
mod pending;
pub mod protocol;
mod reload;

pub use pending::ReloadWhen;

use crate::model::automaton::{Action, Automaton, Phase, RobotState, State};
use crate::model::spec::{HOME, LocalLoc};
use crate::sched::Evaluator;
use crate::sim::{PathRng, Scheduler, path_rng};
use journal::{Header, Journal, Logged, Record};
use protocol::{Event, Incoming, Outgoing, Role, Run};
use std::collections::HashMap;
use std::sync::Arc;

/// Who decides.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// The scheduler decides and the executor commands.
    Control,
    /// The executor pushes the allowed actions (`actions`) and waits for `choose`.
    Advise,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Control => "control",
            Mode::Advise => "advise",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Config {
    pub mode: Mode,
    /// Seed of the scheduler's random choices (cycle `c` draws from `path_rng(seed, c)`).
    pub seed: u64,
}

/// Where a message goes.
#[derive(Clone, Debug, PartialEq)]
pub enum Out {
    /// To the connection the input came from.
    Reply(Outgoing),
    /// To the cell (and a copy to every observer): commands and cycles.
    Cell(Outgoing),
    /// To the observers only (advise mode's `actions`).
    Observers(Outgoing),
}

impl Out {
    pub fn msg(&self) -> &Outgoing {
        match self {
            Out::Reply(m) | Out::Cell(m) | Out::Observers(m) => m,
        }
    }
}

/// What the executor knows of one connection (kept by the transport).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Session {
    /// Set by an accepted `hello`.
    pub role: Option<Role>,
    /// Another connection is the cell (set by the transport): a `hello` as cell is
    /// refused.
    pub other_cell: bool,
    /// The executor asks the transport to close this connection (after sending).
    pub close: bool,
    /// Who is on the other end, in the journal's words (set by the transport: the
    /// peer address and the connection's number).
    pub peer: String,
}

/// Per robot, what the automaton's state does not hold.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Watch {
    /// Cell time at which the current phase began.
    since: f64,
    /// The unanswered command of a moving or returning robot.
    cmd: Option<u64>,
}

/// The executor's core. See the module documentation.
pub struct Executor {
    aut: Arc<Automaton>,
    ev: Arc<Evaluator>,
    sched: Box<dyn Scheduler>,
    cfg: Config,
    state: State,
    watch: Vec<Watch>,
    robot_ix: HashMap<String, usize>,
    task_ix: HashMap<String, usize>,
    /// The latest event's time (the executor's clock).
    now: f64,
    /// Cycles completed.
    cycle: u64,
    cycle_start: f64,
    next_id: u64,
    seq: u64,
    events: u64,
    last_event: Option<Event>,
    rng: PathRng,
    journal: Vec<Record>,
    resumed: bool,
    /// An applied event still waits for the decision (deferred within a batch).
    undecided: bool,
    allowed: Vec<Action>,
    /// Advise mode: the action set last pushed.
    pushed: Option<Vec<Action>>,
    deadlock_reported: bool,
    cycle_times: Vec<f64>,
    log: Vec<String>,
    /// A reload accepted and waiting for its moment (`reload.rs`).
    pending_reload: Option<pending::PendingReload>,
    /// `reloaded` and `switched` messages made outside a decision (journaled already),
    /// for the transport to send to the cell and the observers.
    announced: Vec<Outgoing>,
    /// Operators' hold on the run (`operator.rs`).
    run: Run,
}

fn phase_word(p: Phase) -> &'static str {
    p.name()
}

impl Executor {
    /// A fresh executor: every robot idle at home, no task done, cycle 0, time 0.
    pub fn new(
        aut: Arc<Automaton>,
        ev: Arc<Evaluator>,
        sched: Box<dyn Scheduler>,
        cfg: Config,
    ) -> Executor {
        let spec = aut.spec();
        let robot_ix = spec.robots.iter().enumerate().map(|(i, r)| (r.name.clone(), i)).collect();
        let task_ix = spec.tasks.iter().enumerate().map(|(i, t)| (t.name.clone(), i)).collect();
        Executor {
            state: aut.initial(),
            watch: vec![Watch::default(); aut.n_robots()],
            robot_ix,
            task_ix,
            now: 0.0,
            cycle: 0,
            cycle_start: 0.0,
            next_id: 0,
            seq: 0,
            events: 0,
            last_event: None,
            rng: path_rng(cfg.seed, 0),
            journal: Vec::new(),
            resumed: false,
            undecided: false,
            allowed: Vec::new(),
            pushed: None,
            deadlock_reported: false,
            cycle_times: Vec::new(),
            log: Vec::new(),
            pending_reload: None,
            announced: Vec::new(),
            run: Run::default(),
            aut,
            ev,
            sched,
            cfg,
        }
    }

    /// An executor restored from a journal: the records are applied again (events and
    /// commands as they were; the scheduler is not asked), so the state, the clock,
    /// the cycle count and the next command id are those at the crash. Refuses a
    /// journal of another cell or one whose records do not apply.
    ///
    /// A journal that records reloads: the records before the last switch to other
    /// robots or tasks are of the cell before it, and are counted, not applied (the
    /// switch came between two cycles, where the state is the initial one); a command
    /// before the last switch of geometry was allowed by the shield of its time, and
    /// is applied without asking the current one.
    pub fn resume(
        aut: Arc<Automaton>,
        ev: Arc<Evaluator>,
        sched: Box<dyn Scheduler>,
        cfg: Config,
        journal: &Journal,
    ) -> Result<Executor, journal::JournalError> {
        journal.check_cell(aut.spec())?;
        let mut x = Executor::new(aut, ev, sched, cfg);
        let bad = |seq: u64, m: String| journal::JournalError(format!("record {seq}: {m}"));
        let start = journal.current_start();
        for rec in &journal.records[..start] {
            match &rec.msg {
                Logged::In(e) if x.last_event.as_ref() != Some(e) => {
                    x.events += 1;
                    x.last_event = Some(e.clone());
                }
                Logged::Out(Outgoing::Command { id, .. }) => x.next_id = x.next_id.max(id + 1),
                Logged::Op(op) => x.replay_op(op),
                Logged::Out(Outgoing::Switched { cycle, time, .. }) => {
                    x.cycle = *cycle;
                    x.now = *time;
                    x.cycle_start = *time;
                    x.rng = path_rng(cfg.seed, *cycle);
                }
                _ => {}
            }
        }
        let last_switch = journal
            .records
            .iter()
            .rposition(|r| matches!(r.msg, Logged::Out(Outgoing::Switched { .. })))
            .map_or(0, |i| i + 1);
        for (i, rec) in journal.records.iter().enumerate().skip(start) {
            match &rec.msg {
                Logged::In(e) => {
                    if x.last_event.as_ref() == Some(e) {
                        continue;
                    }
                    let cycle = x.apply_event(e).map_err(|m| bad(rec.seq, m))?;
                    if cycle.is_some() && x.run == Run::Stopping {
                        x.run = Run::Stopped;
                    }
                    x.events += 1;
                    x.last_event = Some(e.clone());
                }
                Logged::Out(Outgoing::Command { id, robot, to }) => {
                    let a = x.command_action(robot, to).map_err(|m| bad(rec.seq, m))?;
                    if i >= last_switch && !x.aut.is_allowed(&x.state, a) {
                        return Err(bad(
                            rec.seq,
                            format!("command {id} ({}) is not allowed here", x.aut.action_name(a)),
                        ));
                    }
                    x.start(a, *id);
                    x.next_id = x.next_id.max(id + 1);
                }
                Logged::Op(op) => x.replay_op(op),
                Logged::Out(_) | Logged::Other(_) => {}
            }
        }
        x.seq = journal.next_seq();
        x.resumed = true;
        // The decisions after the last journaled event may not have been made.
        x.undecided = true;
        x.log.clear();
        Ok(x)
    }

    /// Let `sched` decide from the next decision on (re-planning on learned values:
    /// the shield stays the compiled automaton's, whatever the scheduler was built on).
    pub fn replace_scheduler(&mut self, sched: Box<dyn Scheduler>) {
        self.sched = sched;
    }

    /// The journal header for this executor's cell and seed.
    pub fn header(&self) -> Header {
        Header::new(self.aut.spec(), self.cfg.seed)
    }

    pub fn automaton(&self) -> &Automaton {
        &self.aut
    }

    /// The observed state (with the schedulers' estimate of the ticks left).
    pub fn state(&self) -> &State {
        &self.state
    }

    /// Cycles completed.
    pub fn cycles(&self) -> u64 {
        self.cycle
    }

    /// The time of every cycle completed by this process (seconds, the cell's clock).
    pub fn cycle_times(&self) -> &[f64] {
        &self.cycle_times
    }

    /// The executor's clock: the latest applied event's time.
    pub fn now(&self) -> f64 {
        self.now
    }

    /// The unanswered command of robot `r` (index in the cell), if it is moving or
    /// returning on one.
    pub fn pending_command(&self, r: usize) -> Option<u64> {
        self.watch.get(r).and_then(|w| w.cmd)
    }

    /// Whether the state was restored from a journal.
    pub fn resumed(&self) -> bool {
        self.resumed
    }

    /// The journal records made since the last call; write them (and sync) before
    /// sending the messages that came with them.
    pub fn take_journal(&mut self) -> Vec<Record> {
        std::mem::take(&mut self.journal)
    }

    /// The `reloaded` and `switched` messages made since the last call outside a
    /// decision (by [`Executor::reload`]): send them to the cell and the observers.
    /// Those made while deciding come with the decision's messages.
    pub fn take_announced(&mut self) -> Vec<Outgoing> {
        std::mem::take(&mut self.announced)
    }

    /// Log lines (for standard error) made since the last call.
    pub fn take_log(&mut self) -> Vec<String> {
        std::mem::take(&mut self.log)
    }

    /// Handle the lines that arrived together on one connection, in order. Events
    /// followed by another event of the batch are applied without deciding; the
    /// decision follows the last one (see the module documentation). Every refused
    /// line gets an `error` reply naming the reason, and changes nothing.
    pub fn handle_batch(&mut self, session: &mut Session, lines: &[&str]) -> Vec<Out> {
        let parsed: Vec<Result<Incoming, String>> =
            lines.iter().map(|l| protocol::parse(l)).collect();
        let last_event = parsed.iter().rposition(|p| matches!(p, Ok(Incoming::Event(_))));
        let mut out = Vec::new();
        for (i, (p, line)) in parsed.into_iter().zip(lines).enumerate() {
            if session.close {
                break;
            }
            let defer = last_event.is_some_and(|l| i < l);
            let r = p.and_then(|msg| self.handle(session, msg, defer, &mut out));
            if let Err(message) = r {
                self.log.push(format!("refused: {message}: {}", line.trim_end()));
                out.push(Out::Reply(Outgoing::Error {
                    message,
                    input: line.trim_end_matches(['\n', '\r']).to_string(),
                }));
            }
        }
        if self.undecided && session.role == Some(Role::Cell) && !session.close {
            let mut more = Vec::new();
            self.decide(&mut more);
            // Commands before the last reply (the ack of the last line).
            let at = out.len().saturating_sub(1);
            out.splice(at..at, more);
        }
        out
    }

    /// Handle one line (a batch of one).
    pub fn handle_line(&mut self, session: &mut Session, line: &str) -> Vec<Out> {
        self.handle_batch(session, &[line])
    }

    fn handle(
        &mut self,
        session: &mut Session,
        msg: Incoming,
        defer: bool,
        out: &mut Vec<Out>,
    ) -> Result<(), String> {
        match msg {
            Incoming::Hello { protocol, role, cell } => {
                self.hello(session, protocol, role, cell, out)
            }
            _ if session.role.is_none() => {
                Err("say hello first ({\"type\":\"hello\",\"protocol\":1,\"role\":\"cell\"})"
                    .into())
            }
            Incoming::Event(e) => {
                self.permit(session, e.kind())?;
                let robot = e.robot().map(str::to_string);
                let of = e.kind().to_string();
                if self.last_event.as_ref() == Some(&e) {
                    out.push(Out::Reply(Outgoing::Ack { of, robot, duplicate: true }));
                    return Ok(());
                }
                let cycle = self.apply_event(&e)?;
                self.events += 1;
                self.log_record(Logged::In(e.clone()));
                self.last_event = Some(e);
                if let Some(c) = cycle {
                    self.log_record(Logged::Out(c.clone()));
                    out.push(Out::Cell(c));
                    if let Some(m) = self.cycle_ended() {
                        out.push(Out::Cell(m));
                    }
                }
                self.undecided = true;
                if !defer {
                    self.decide(out);
                }
                out.push(Out::Reply(Outgoing::Ack { of, robot, duplicate: false }));
                Ok(())
            }
            Incoming::Query { what } => {
                let msg = if what == "state" { self.state_report() } else { self.actions_report() };
                out.push(Out::Reply(msg));
                Ok(())
            }
            Incoming::Choose { action } => {
                self.permit(session, "choose")?;
                if self.run.holds() {
                    return Err(format!(
                        "the run is {}: nothing is commanded until an operator's `resume`",
                        self.run.name()
                    ));
                }
                self.choose(&action, out)
            }
            Incoming::Operator(a) => self.operator(session, a, out),
            Incoming::Reload => {
                self.permit(session, "reload")?;
                Err("`reload` needs a transport that can read the cell file again".into())
            }
            Incoming::Bye => {
                session.close = true;
                Ok(())
            }
            Incoming::Bridge(b) => {
                self.permit(session, "bridge")?;
                out.push(Out::Observers(Outgoing::Bridge(b)));
                out.push(Out::Reply(Outgoing::Ack {
                    of: "bridge".into(),
                    robot: None,
                    duplicate: false,
                }));
                Ok(())
            }
        }
    }

    fn log_record(&mut self, msg: Logged) {
        self.journal.push(Record { seq: self.seq, msg });
        self.seq += 1;
    }

    fn robot_of(&self, name: &str) -> Result<usize, String> {
        self.robot_ix.get(name).copied().ok_or_else(|| {
            let names: Vec<&str> = self.aut.spec().robots.iter().map(|r| r.name.as_str()).collect();
            format!("unknown robot `{name}` (robots: {})", names.join(", "))
        })
    }

    /// Robot `r`'s local location named `name` (a task in its reach or `home`).
    fn loc_of(&self, r: usize, name: &str) -> Result<LocalLoc, String> {
        if name == "home" {
            return Ok(HOME);
        }
        let spec = &self.aut.spec().robots[r];
        let Some(&t) = self.task_ix.get(name) else {
            return Err(format!("unknown location `{name}` (a task or \"home\")"));
        };
        spec.local(t)
            .ok_or_else(|| format!("task `{name}` is not in the reach of robot `{}`", spec.name))
    }

    fn loc_name(&self, r: usize, l: LocalLoc) -> String {
        match self.aut.spec().robots[r].task_at(l) {
            Some(t) => self.aut.spec().tasks[t].name.clone(),
            None => "home".into(),
        }
    }

    /// What robot `r` is doing, in words.
    fn describe(&self, r: usize) -> String {
        let rs = self.state.robots()[r];
        let at = self.loc_name(r, rs.loc);
        let to = rs.tgt.map(|l| self.loc_name(r, l)).unwrap_or_default();
        let name = &self.aut.spec().robots[r].name;
        match rs.phase {
            Phase::Idle => format!("robot `{name}` is idle at `{at}`"),
            Phase::Moving => format!("robot `{name}` is moving to `{to}`"),
            Phase::Working => format!("robot `{name}` is working on `{at}`"),
            Phase::Broken => format!("robot `{name}` is broken at `{at}`"),
            Phase::Returning => format!("robot `{name}` is returning home for repair"),
            Phase::Repairing => format!("robot `{name}` is being repaired at home"),
        }
    }

    /// The model's ticks of robot `r`'s current phase.
    fn nominal(&self, r: usize, rs: &RobotState) -> u32 {
        let spec = &self.aut.spec().robots[r];
        match rs.phase {
            Phase::Moving | Phase::Returning => spec.move_time(rs.loc, rs.tgt.unwrap_or(HOME)),
            Phase::Working => match rs.loc {
                HOME => 0,
                l => spec.work_ticks[l as usize - 1],
            },
            Phase::Repairing => spec.repair_ticks,
            Phase::Idle | Phase::Broken => 0,
        }
    }

    /// Fill in the ticks left of every busy robot (see the module documentation).
    fn estimate_ticks(&mut self) {
        let tick = self.aut.tick_s();
        for r in 0..self.watch.len() {
            let mut rs = self.state.robots()[r];
            rs.rt = if rs.phase.is_busy() {
                let n = self.nominal(r, &rs).max(1);
                let elapsed = ((self.now - self.watch[r].since) / tick).round();
                let left = (n as f64 - elapsed).clamp(1.0, n as f64);
                left as u32
            } else {
                0
            };
            self.state.set_robot(r, rs);
        }
    }

    /// Check event `e` against the state and apply it; a completed cycle resets the
    /// state and is returned as its `cycle` message. Changes nothing on error.
    fn apply_event(&mut self, e: &Event) -> Result<Option<Outgoing>, String> {
        let time = match e.time() {
            Some(t) if !t.is_finite() || t < 0.0 => {
                return Err(format!("time {t} is not a finite, non-negative number of seconds"));
            }
            Some(t) if t < self.now => {
                return Err(format!(
                    "time {t} is before the latest event's time {} (time must not go backwards)",
                    self.now
                ));
            }
            Some(t) => t,
            None => self.now,
        };
        let (r, mut rs) = match e {
            Event::Reject { id, .. } => {
                let Some(r) = self.watch.iter().position(|w| w.cmd == Some(*id)) else {
                    return Err(format!("there is no unanswered command {id}"));
                };
                let mut rs = self.state.robots()[r];
                rs.phase = if rs.phase == Phase::Returning { Phase::Broken } else { Phase::Idle };
                rs.tgt = None;
                (r, rs)
            }
            _ => {
                let r = self.robot_of(e.robot().unwrap_or_default())?;
                (r, self.state.robots()[r])
            }
        };
        let mut done = None;
        match e {
            Event::Reject { .. } => {}
            Event::Arrived { at, .. } => {
                let l = self.loc_of(r, at)?;
                match (rs.phase, rs.tgt) {
                    (Phase::Moving, Some(t)) if t == l => {
                        rs.loc = l;
                        if l == HOME {
                            rs.phase = Phase::Idle;
                            rs.tgt = None;
                        } else {
                            rs.phase = Phase::Working;
                        }
                    }
                    (Phase::Returning, _) if l == HOME => {
                        rs.loc = HOME;
                        rs.phase = Phase::Repairing;
                    }
                    (Phase::Moving | Phase::Returning, _) => {
                        return Err(format!("{}, not `{at}`", self.describe(r)));
                    }
                    _ => return Err(format!("{}: it has no motion to end", self.describe(r))),
                }
            }
            Event::Interrupted { at, .. } => {
                let l = self.loc_of(r, at)?;
                if l == HOME {
                    return Err("an interruption happens at a task, not at home".into());
                }
                match (rs.phase, rs.tgt) {
                    (Phase::Moving, Some(t)) if t == l => {}
                    (Phase::Working, _) if rs.loc == l => {}
                    (Phase::Moving | Phase::Working, _) => {
                        return Err(format!("{}, not at `{at}`", self.describe(r)));
                    }
                    _ => {
                        return Err(format!(
                            "{}: only a robot moving to a task or working on it can be interrupted",
                            self.describe(r)
                        ));
                    }
                }
                rs.loc = l;
                rs.phase = Phase::Broken;
                rs.tgt = None;
            }
            Event::Done { task, .. } => {
                let l = self.loc_of(r, task)?;
                if rs.phase != Phase::Working || rs.loc != l {
                    return Err(format!("{}, not working on `{task}`", self.describe(r)));
                }
                rs.phase = Phase::Idle;
                rs.tgt = None;
                done = self.aut.spec().robots[r].task_at(l);
            }
            Event::Repaired { .. } => {
                if rs.phase != Phase::Repairing {
                    return Err(format!("{}, not being repaired", self.describe(r)));
                }
                rs.phase = Phase::Idle;
                rs.tgt = None;
            }
        }
        // Applied: from here on nothing fails.
        rs.rt = 0;
        self.now = time;
        self.state.set_robot(r, rs);
        if let Some(t) = done {
            self.state.set_done(t, true);
        }
        self.watch[r] = Watch { since: time, cmd: None };
        if self.aut.cycle_completed(&self.state) {
            self.cycle += 1;
            let time_s = ((time - self.cycle_start) * 1e6).round() / 1e6;
            self.cycle_times.push(time_s);
            self.cycle_start = time;
            self.aut.reset(&mut self.state);
            self.rng = path_rng(self.cfg.seed, self.cycle);
            return Ok(Some(Outgoing::Cycle { cycle: self.cycle, time_s }));
        }
        Ok(None)
    }

    /// The action of a command to robot `robot` towards `to`.
    fn command_action(&self, robot: &str, to: &str) -> Result<Action, String> {
        let r = self.robot_of(robot)?;
        let l = self.loc_of(r, to)?;
        let robot = r as u32;
        Ok(match (l, self.state.robots()[r].phase) {
            (HOME, Phase::Broken) => Action::Recover { robot },
            (HOME, _) => Action::Home { robot },
            (l, _) => Action::Assign {
                robot,
                task: self.aut.spec().robots[r].task_at(l).unwrap_or(0) as u32,
            },
        })
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The cell of the executor's tests (and its journal's and reloads'): two robots
    /// in conflict at their tasks.
    pub(crate) use crate::model::automaton::tests::conflicting as cell;

    fn executor(mode: Mode) -> Executor {
        let aut = Arc::new(Automaton::new(&cell()).unwrap());
        let ev = Arc::new(Evaluator::new(&aut));
        let sched = Box::new(crate::sched::greedy::Greedy::new(ev.clone()));
        Executor::new(aut, ev, sched, Config { mode, seed: 0 })
    }

    fn lines(out: &[Out]) -> Vec<String> {
        out.iter().map(|o| o.msg().to_line()).collect()
    }

    #[test]
    fn hello_commands_ack_and_bad_input() {
        let mut x = executor(Mode::Control);
        let mut s = Session::default();
        let out = x.handle_line(&mut s, r#"{"type":"arrived","robot":"A","at":"t0","time":1}"#);
        assert!(lines(&out)[0].contains("say hello first"), "{:?}", lines(&out));
        let out = x.handle_line(&mut s, r#"{"type":"hello","protocol":1,"role":"cell"}"#);
        let l = lines(&out);
        assert!(
            l[0].starts_with(r#"{"type":"welcome","protocol":1,"cell":"conflicting""#),
            "{l:?}"
        );
        assert!(l.last().unwrap().contains(r#""type":"ack","of":"hello""#), "{l:?}");
        let cmds: Vec<_> = out
            .iter()
            .filter_map(|o| match o.msg() {
                Outgoing::Command { id, robot, to } => Some((*id, robot.clone(), to.clone())),
                _ => None,
            })
            .collect();
        assert!(!cmds.is_empty());
        // The journal holds exactly the commands.
        assert_eq!(x.take_journal().len(), cmds.len());
        let (id, robot, to) = cmds[0].clone();
        let before = x.state().clone();
        for bad in [
            "not json".to_string(),
            r#"{"type":"warp"}"#.into(),
            format!(r#"{{"type":"arrived","robot":"Z","at":"{to}","time":1}}"#),
            format!(r#"{{"type":"arrived","robot":"{robot}","at":"nowhere","time":1}}"#),
            format!(r#"{{"type":"done","robot":"{robot}","task":"{to}","time":1}}"#),
            format!(r#"{{"type":"repaired","robot":"{robot}","time":1}}"#),
            format!(r#"{{"type":"reject","id":{}}}"#, id + 100),
            format!(r#"{{"type":"arrived","robot":"{robot}","at":"{to}","time":-1}}"#),
        ] {
            let out = x.handle_line(&mut s, &bad);
            assert_eq!(out.len(), 1, "{bad}: {:?}", lines(&out));
            assert!(matches!(out[0].msg(), Outgoing::Error { input, .. } if *input == bad));
            assert_eq!(x.state(), &before, "{bad}");
        }
        assert!(x.take_journal().is_empty());
        let ok = format!(r#"{{"type":"arrived","robot":"{robot}","at":"{to}","time":2}}"#);
        let out = x.handle_line(&mut s, &ok);
        assert!(lines(&out).last().unwrap().contains(r#""of":"arrived""#));
        let out = x.handle_line(&mut s, &ok);
        assert_eq!(
            lines(&out),
            vec![format!(r#"{{"type":"ack","of":"arrived","robot":"{robot}","duplicate":true}}"#)]
        );
        let back = format!(r#"{{"type":"done","robot":"{robot}","task":"{to}","time":1.5}}"#);
        let out = x.handle_line(&mut s, &back);
        assert!(lines(&out)[0].contains("backwards"), "{:?}", lines(&out));
    }
}
