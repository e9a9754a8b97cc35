//! `cellc serve --learn`: the executor's journal records, as they are written, feed the
//! runtime's [`Learner`]; at each cycle boundary (or every `--learn-every` events) the
//! scheduler is re-built on the learned cell in a background thread, and replaces the
//! running one when it is ready, if that took no longer than `--replan-budget`. Until
//! then the old scheduler keeps deciding: the cell never waits for a re-plan.
//!
//! What is learned changes the scheduler's model only (durations, move times, repairs,
//! interruption probabilities). The shield is the executor's compiled automaton, built
//! from the cell file's geometry and never replaced here.
//!
//! A change of a robot's interruption probability found by the learner's detector is
//! logged and sent to observers as a `change` message (docs/PROTOCOL.md).

use std::sync::Arc;
use std::sync::mpsc::{self, Receiver, TryRecvError};
use std::time::{Duration, Instant};

use cell_runtime::control::executor::journal::Record;
use cell_runtime::control::executor::protocol::Outgoing;
use cell_runtime::control::executor::{Executor, Out};
use cell_runtime::control::learn::{Change, Learner};
use cell_runtime::model::automaton::Automaton;
use cell_runtime::model::spec::CellSpec;
use cell_runtime::sched::Evaluator;
use cell_runtime::sched::mcts::{Mcts, MctsConfig};

use cellc::api::schedulers::Deployable;
use cellc::journal::Names;

/// How `serve --learn` learns and re-plans.
#[derive(Clone, Debug, PartialEq)]
pub struct LearnOptions {
    /// Re-plan every this many applied events; `None`: at each cycle boundary.
    pub every: Option<u64>,
    /// A re-plan that takes longer than this is dropped (the old scheduler stays).
    pub budget: Duration,
}

/// The shortest time between two `learned` messages.
const FEED_EVERY: Duration = Duration::from_secs(1);

/// What a re-plan thread sends back: the scheduler, and how long building it took.
type Replanned = (Result<Box<dyn Deployable>, String>, Duration);

/// A re-plan under way.
struct Pending {
    rx: Receiver<Replanned>,
}

/// The learning side of a running executor.
pub struct Live {
    opts: LearnOptions,
    scheduler: String,
    episodes: Option<u64>,
    seed: u64,
    names: Names,
    learner: Learner,
    events: u64,
    since_replan: u64,
    cycles: u64,
    pending: Option<Pending>,
    /// `serve --decision-ms`: the re-built mcts keeps the wall-clock budget per decision.
    pub decision_ms: Option<f64>,
    /// Send observers a `learned` message at a cycle's end, at most once a second
    /// (over TCP; on standard input and output there are no observers).
    pub feed: bool,
    last_feed: Option<Instant>,
    /// Re-plans put in place, and dropped for taking longer than the budget.
    pub replans: u64,
    pub dropped: u64,
}

impl Live {
    pub fn new(
        spec: &CellSpec,
        opts: LearnOptions,
        scheduler: &str,
        episodes: Option<u64>,
        seed: u64,
    ) -> Live {
        Live {
            opts,
            scheduler: scheduler.to_string(),
            episodes,
            seed,
            names: Names::new(spec),
            learner: Learner::new(spec),
            events: 0,
            since_replan: 0,
            cycles: 0,
            pending: None,
            decision_ms: None,
            feed: false,
            last_feed: None,
            replans: 0,
            dropped: 0,
        }
    }

    /// Learn from records written before (a resumed journal), without re-planning;
    /// the number of records the learner could not follow.
    pub fn prime(&mut self, recs: &[Record]) -> usize {
        let mut skipped = 0;
        for rec in recs {
            if let cell_runtime::control::executor::journal::Logged::In(_) = &rec.msg {
                self.events += 1;
            }
            if let cell_runtime::control::executor::journal::Logged::Out(Outgoing::Cycle {
                ..
            }) = &rec.msg
            {
                self.cycles += 1;
            }
            if self.names.apply(&mut self.learner, &rec.msg).is_err() {
                skipped += 1;
            }
        }
        skipped
    }

    pub fn learner(&self) -> &Learner {
        &self.learner
    }

    /// Feed the records the executor journaled (they were applied, so they make sense;
    /// one the learner cannot follow is logged and skipped). Returns the log lines and
    /// the `change` messages for observers; puts a ready re-plan in place and starts
    /// the next one when it is due.
    pub fn observe(&mut self, exec: &mut Executor, recs: &[Record]) -> (Vec<String>, Vec<Out>) {
        let mut log = Vec::new();
        let mut out = Vec::new();
        let mut boundary = false;
        for rec in recs {
            if let cell_runtime::control::executor::journal::Logged::Out(Outgoing::Cycle {
                ..
            }) = &rec.msg
            {
                self.cycles += 1;
                boundary = true;
            }
            if let cell_runtime::control::executor::journal::Logged::In(_) = &rec.msg {
                self.events += 1;
                self.since_replan += 1;
            }
            match self.names.apply(&mut self.learner, &rec.msg) {
                Ok(Some(c)) => {
                    log.push(self.describe(&c));
                    out.push(Out::Observers(self.message(&c)));
                }
                Ok(None) => {}
                Err(e) => log.push(format!("learn: record {} not learned from: {e}", rec.seq)),
            }
        }
        if boundary && self.feed && self.last_feed.is_none_or(|t| t.elapsed() >= FEED_EVERY) {
            self.last_feed = Some(Instant::now());
            out.push(Out::Observers(self.learned()));
        }
        self.poll(exec, &mut log);
        let due = match self.opts.every {
            Some(n) => self.since_replan >= n,
            None => boundary,
        };
        if due && self.pending.is_none() {
            self.since_replan = 0;
            self.start_replan();
        }
        (log, out)
    }

    /// What is learned so far, for observers.
    fn learned(&self) -> Outgoing {
        Outgoing::Learned {
            cycle: self.cycles,
            time: self.learner.now(),
            parameters: crate::commands::learn::parameters_json(&self.learner),
        }
    }

    fn describe(&self, c: &Change) -> String {
        let spec = self.learner.spec();
        format!(
            "learn: change: robot {} interruption probability {} from {:.2} % to {:.2} % at {:.1} s (its arrival {}; estimate restarted from its last {} arrivals)",
            spec.robots[c.robot].name,
            c.direction.name(),
            100.0 * c.before,
            100.0 * c.after,
            c.time,
            c.arrival,
            c.since
        )
    }

    fn message(&self, c: &Change) -> Outgoing {
        Outgoing::Change {
            robot: self.learner.spec().robots[c.robot].name.clone(),
            parameter: "interrupt".into(),
            direction: c.direction.name().into(),
            before: c.before,
            after: c.after,
            arrival: c.arrival,
            since: c.since,
            time: c.time,
        }
    }

    /// Start building the scheduler on the learned cell, in the background.
    fn start_replan(&mut self) {
        let spec = self.learner.learned_spec();
        let (tx, rx) = mpsc::channel();
        let (name, episodes, seed) = (self.scheduler.clone(), self.episodes, self.seed);
        let decision = self
            .decision_ms
            .map(|ms| Duration::from_secs_f64(ms / 1000.0));
        std::thread::spawn(move || {
            let t0 = Instant::now();
            let built = Automaton::new(&spec)
                .map_err(|e| format!("the learned cell does not run: {e}"))
                .and_then(|aut| {
                    let aut = Arc::new(aut);
                    let ev = Arc::new(Evaluator::new(&aut));
                    match decision {
                        Some(time) if name == "mcts" => Ok(Box::new(Mcts::new(
                            ev,
                            MctsConfig {
                                seed,
                                time: Some(time),
                                ..Default::default()
                            },
                        ))
                            as Box<dyn Deployable>),
                        _ => cellc::api::schedulers::build(
                            &name,
                            &aut,
                            &ev,
                            episodes,
                            seed,
                            &cellc::api::progress::Silent,
                        )
                        .map(|b| b.sched),
                    }
                });
            let _ = tx.send((built, t0.elapsed()));
        });
        self.pending = Some(Pending { rx });
    }

    /// Put a finished re-plan in place (or drop it when it came too late).
    fn poll(&mut self, exec: &mut Executor, log: &mut Vec<String>) {
        let Some(p) = &self.pending else { return };
        let (result, took) = match p.rx.try_recv() {
            Ok(r) => r,
            Err(TryRecvError::Empty) => return,
            Err(TryRecvError::Disconnected) => (Err("the re-plan stopped".into()), Duration::ZERO),
        };
        self.pending = None;
        match result {
            Ok(sched) if took <= self.opts.budget => {
                exec.replace_scheduler(sched);
                self.replans += 1;
                log.push(format!(
                    "learn: re-planned on the learned cell in {:.3} s ({} events, {} cycles learned from)",
                    took.as_secs_f64(),
                    self.events,
                    self.cycles
                ));
            }
            Ok(_) => {
                self.dropped += 1;
                log.push(format!(
                    "learn: re-plan took {:.3} s, over the budget of {:.3} s: dropped, the scheduler stays",
                    took.as_secs_f64(),
                    self.opts.budget.as_secs_f64()
                ));
            }
            Err(e) => log.push(format!("learn: re-plan failed: {e}; the scheduler stays")),
        }
    }
}
