//! `cellc twin`: the digital twin. It plays the cell against an executor (`cellc
//! serve`, or anything that speaks `docs/PROTOCOL.md`): it starts the commanded
//! motions, lets them take the model's time times a random factor within `--noise`,
//! draws interruptions and repairs as the cell declares them, and reports the events.
//!
//! Its clock is the cell's: a discrete-event clock in seconds that moves from one
//! robot's end of phase to the next, paced against the wall clock by `--speed` (events
//! are sent when they are due, `speed` times faster than real time). Commands start at
//! the time of the events they answer, so a run is reproducible from its `--seed`; a
//! command that arrives unasked (advise mode) starts at the wall clock's cell time.
//!
//! It keeps its own ground truth, independently of the executor's shield: every arm's
//! current motion (moving from one location to another, or standing where it stopped)
//! over continuous time, and it checks with the compiled conflict relation (the cell's
//! bit matrices per robot pair, not the automaton's tables) that no two
//! conflicting motions are ever current at once. Every motion is checked when it
//! becomes current against those current then; two intervals overlap exactly when one
//! begins while the other is current, so this sees every overlap. It also checks that
//! each task is done once per cycle, that every command is for a robot that can take
//! it, and that the executor's cycle times agree with its own. It exits 1 on any
//! violation.
//!
//! Reloads: the twin is the physical cell, and a reload is what follows a change of
//! it. On the executor's `reloaded` the twin reads its own cell file again (the same
//! text: the digests must agree) and, for a change of geometry or timings, plays and
//! checks the new cell from that moment (two motions current at the change and in
//! conflict under the new relation are excused while they last: they were not the
//! executor's doing); other robots or tasks are installed at the executor's
//! `switched`, which must come between two cycles.
//!
//! Faults (`--faults drop=N,dup=P,delay=P,reject=P,malformed=P`, or `all`): drop the
//! connection every N events and reconnect; send an event twice; hold a batch of
//! events back for a while; reject a command; send a malformed line first.

use std::collections::{HashMap, HashSet, VecDeque};
use std::io::{BufReader, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use cell_runtime::control::executor::protocol::{Event, Outgoing, PROTOCOL};
use cell_runtime::model::spec::{CellSpec, HOME, LocalLoc, Motion};
use cell_runtime::sim::{PathRng, seeded_rng};
use codespan_reporting::term::termcolor::WriteColor;
use rand::Rng;
use serde::Serialize;

use crate::common::usage_error;

/// The faults to inject.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Faults {
    /// Drop the connection after every this many events, and reconnect.
    pub drop_every: Option<u64>,
    /// Probability of sending an event twice.
    pub dup: f64,
    /// Probability of holding a batch of events back (for up to 20 ms of wall time).
    pub delay: f64,
    /// Probability of rejecting a command.
    pub reject: f64,
    /// Probability of sending a malformed line before a batch.
    pub malformed: f64,
}

/// Parse `--faults`: comma-separated `drop=N`, `dup=P`, `delay=P`, `reject=P`,
/// `malformed=P`, or `all` (drop=25, each probability 0.05).
pub fn parse_faults(s: &str) -> Result<Faults, String> {
    let mut f = Faults::default();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        if part == "all" {
            f = Faults {
                drop_every: Some(25),
                dup: 0.05,
                delay: 0.05,
                reject: 0.05,
                malformed: 0.05,
            };
            continue;
        }
        let Some((k, v)) = part.split_once('=') else {
            return Err(format!("fault `{part}` is not NAME=VALUE (or `all`)"));
        };
        let p = || -> Result<f64, String> {
            match v.parse::<f64>() {
                Ok(p) if (0.0..=1.0).contains(&p) => Ok(p),
                _ => Err(format!(
                    "fault `{k}` needs a probability in [0, 1], not `{v}`"
                )),
            }
        };
        match k {
            "drop" => match v.parse::<u64>() {
                Ok(n) if n > 0 => f.drop_every = Some(n),
                _ => {
                    return Err(format!(
                        "fault `drop` needs a positive number of events, not `{v}`"
                    ));
                }
            },
            "dup" => f.dup = p()?,
            "delay" => f.delay = p()?,
            "reject" => f.reject = p()?,
            "malformed" => f.malformed = p()?,
            other => {
                return Err(format!(
                    "unknown fault `{other}` (drop, dup, delay, reject, malformed, all)"
                ));
            }
        }
    }
    Ok(f)
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The cell file
    pub file: PathBuf,
    /// Connect to the executor at HOST:PORT
    #[arg(long, conflicts_with = "stdio", required_unless_present = "stdio")]
    pub connect: Option<String>,
    /// Speak the protocol on standard input and output (the summary goes to stderr)
    #[arg(long)]
    pub stdio: bool,
    /// How many times faster than real time the cell runs
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Every duration is the model's times a random factor within 1 ± NOISE
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// Seed of every random choice
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Override every robot's interruption probability, in [0, 1]
    #[arg(long)]
    pub interrupt: Option<f64>,
    /// Faults to inject: drop=N,dup=P,delay=P,reject=P,malformed=P or all
    #[arg(long, value_parser = parse_faults)]
    pub faults: Option<Faults>,
    /// Stop after this many completed cycles
    #[arg(long, default_value_t = 10)]
    pub cycles: u64,
    /// Wall seconds without an answer or progress before giving up (a violation)
    #[arg(long, default_value_t = 10.0)]
    pub timeout: f64,
    /// The true work durations: the model's times this factor
    #[arg(long, default_value_t = 1.0)]
    pub work_factor: f64,
    /// The true move times: the model's times this factor
    #[arg(long, default_value_t = 1.0)]
    pub move_factor: f64,
    /// The true repair time in seconds, for every robot (default: the model's)
    #[arg(long, value_name = "SECONDS")]
    pub repair: Option<f64>,
    /// From each robot's N-th arrival on (or ROBOT's only), interrupt with
    /// probability P: a change of behaviour for `serve --learn` to detect
    #[arg(long, value_name = "N:P[:ROBOT]", value_parser = parse_interrupt_change)]
    pub interrupt_change: Option<InterruptChange>,
    /// Print the summary as JSON
    #[arg(long)]
    pub json: bool,
}

/// `cellc twin FILE`.
pub fn run(a: &Args, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    play(
        &a.file,
        &TwinOptions {
            connect: a.connect.as_deref(),
            speed: a.speed,
            noise: a.noise,
            seed: a.seed,
            interrupt: a.interrupt,
            faults: a.faults.unwrap_or_default(),
            cycles: a.cycles,
            json: a.json,
            timeout_s: a.timeout,
            truth: Truth {
                work_factor: a.work_factor,
                move_factor: a.move_factor,
                repair_s: a.repair,
                interrupt_change: a.interrupt_change.clone(),
            },
        },
        stdout,
        stderr,
    )
}

pub struct TwinOptions<'a> {
    pub connect: Option<&'a str>,
    pub speed: f64,
    pub noise: f64,
    pub seed: u64,
    pub interrupt: Option<f64>,
    pub faults: Faults,
    pub cycles: u64,
    pub json: bool,
    /// Wall seconds without progress before the twin gives up (a stall is a violation).
    pub timeout_s: f64,
    /// The true behaviour where it differs from the cell file's (for `cellc learn`).
    pub truth: Truth,
}

/// Where the twin's robots behave otherwise than the cell file says: the truth that
/// `cellc learn` and `serve --learn` must find. The default is the cell file's.
#[derive(Clone, Debug, PartialEq)]
pub struct Truth {
    /// Every work duration is the model's times this (`--work-factor`).
    pub work_factor: f64,
    /// Every move time is the model's times this (`--move-factor`).
    pub move_factor: f64,
    /// Every repair takes this many seconds instead of the model's (`--repair`).
    pub repair_s: Option<f64>,
    /// A change of behaviour while running (`--interrupt-change`).
    pub interrupt_change: Option<InterruptChange>,
}

/// From its `after`-th arrival at a task on, a robot (`robot`, or every robot) is
/// interrupted with probability `p`: the change that `serve --learn` must detect.
#[derive(Clone, Debug, PartialEq)]
pub struct InterruptChange {
    pub after: u64,
    pub p: f64,
    pub robot: Option<String>,
}

/// Parse `--interrupt-change N:P[:ROBOT]`.
pub fn parse_interrupt_change(s: &str) -> Result<InterruptChange, String> {
    let parts: Vec<&str> = s.split(':').map(str::trim).collect();
    let (n, p, robot) = match parts.as_slice() {
        [n, p] => (n, p, None),
        [n, p, r] if !r.is_empty() => (n, p, Some(r.to_string())),
        _ => return Err(format!("`{s}` is not ARRIVALS:PROBABILITY[:ROBOT]")),
    };
    let after = n
        .parse::<u64>()
        .map_err(|_| format!("`{n}` is not a whole number of arrivals"))?;
    let p = match p.parse::<f64>() {
        Ok(p) if (0.0..1.0).contains(&p) => p,
        _ => return Err(format!("`{p}` is not a probability in [0, 1)")),
    };
    Ok(InterruptChange { after, p, robot })
}

impl Default for Truth {
    fn default() -> Self {
        Truth {
            work_factor: 1.0,
            move_factor: 1.0,
            repair_s: None,
            interrupt_change: None,
        }
    }
}

impl Truth {
    /// Refuse factors and times that are not positive and finite.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("--work-factor", self.work_factor),
            ("--move-factor", self.move_factor),
            ("--repair", self.repair_s.unwrap_or(1.0)),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be a positive number, not {v}"));
            }
        }
        Ok(())
    }
}

/// What an arm is doing.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Body {
    Idle,
    Moving {
        to: LocalLoc,
        recover: bool,
        end: f64,
    },
    Working {
        end: f64,
    },
    Broken,
    Repairing {
        end: f64,
    },
}

#[derive(Clone, Copy, Debug)]
struct Arm {
    loc: LocalLoc,
    body: Body,
    /// Arrivals at tasks so far (for `--interrupt-change`).
    arrivals: u64,
    /// Commands started so far (a job lasts from one command to the next).
    job: u64,
}

impl Arm {
    fn at_home() -> Arm {
        Arm {
            loc: HOME,
            body: Body::Idle,
            arrivals: 0,
            job: 0,
        }
    }
}

impl Arm {
    fn motion(&self, r: usize) -> Motion {
        let to = match self.body {
            Body::Moving { to, .. } => to,
            _ => self.loc,
        };
        Motion {
            robot: r,
            from: self.loc,
            to,
        }
    }

    fn end(&self) -> Option<f64> {
        match self.body {
            Body::Moving { end, .. } | Body::Working { end } | Body::Repairing { end } => Some(end),
            Body::Idle | Body::Broken => None,
        }
    }
}

/// The summary the twin prints.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Summary {
    pub cell: String,
    pub cycles: u64,
    pub mean_cycle_s: f64,
    /// The mean of the cycle times the executor reported (those received).
    pub executor_mean_cycle_s: f64,
    pub executor_cycles_seen: u64,
    pub violations: u64,
    pub first_violations: Vec<String>,
    pub events: u64,
    pub commands: u64,
    pub interruptions: u64,
    pub rejected: u64,
    pub duplicates: u64,
    pub malformed: u64,
    pub delayed: u64,
    pub reconnects: u64,
    /// Reloads of the cell file that the executor accepted and the twin followed.
    pub reloads: u64,
    /// Of those, the ones in effect (`switched`).
    pub switches: u64,
    /// Conflicts under a new relation between motions that were already current when
    /// the geometry changed (not counted as violations).
    pub excused: u64,
    pub wall_s: f64,
}

enum Line {
    Text(String),
    Eof,
}

/// A connection to the executor.
struct Link {
    writer: Box<dyn Write>,
    rx: Receiver<Line>,
    /// The socket of a TCP link, shut down when the link is dropped (the reader thread
    /// holds a clone of it, which would keep the connection open).
    tcp: Option<TcpStream>,
}

impl Drop for Link {
    fn drop(&mut self) {
        if let Some(s) = &self.tcp {
            let _ = s.shutdown(std::net::Shutdown::Both);
        }
    }
}

fn spawn_reader<R: std::io::Read + Send + 'static>(r: R) -> Receiver<Line> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut rd = BufReader::new(r);
        while let Ok(Some(lines)) = super::serve::lines::read_batch(&mut rd) {
            for l in lines {
                if tx.send(Line::Text(l)).is_err() {
                    return;
                }
            }
        }
        let _ = tx.send(Line::Eof);
    });
    rx
}

/// What a reply line was expected for.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Expect {
    Malformed,
    /// Event `i` of the batch (first send).
    Event(usize),
    /// The duplicate of event `i`.
    Dup(usize),
}

struct Twin<'a> {
    /// The physical cell as it is now (it changes when the executor reloads the file).
    spec: CellSpec,
    /// The cell file, read again when the executor reloads it.
    path: &'a Path,
    o: &'a TwinOptions<'a>,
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
    /// Cell time at the wall-clock instant `wall0`.
    t0: f64,
    wall0: Instant,
    rng: PathRng,
    fault_rng: PathRng,
    outbox: VecDeque<Event>,
    seen_cmds: HashSet<u64>,
    /// The executor's applied-event count as far as this twin knows.
    applied: u64,
    connected_once: bool,
    done_count: Vec<u32>,
    cycle_start: f64,
    cycle_times: Vec<f64>,
    /// The executor's cycle number at the twin's first welcome.
    cycle_base: u64,
    exec_cycles: Vec<(u64, f64)>,
    events_since_drop: u64,
    sum: Summary,
}

impl<'a> Twin<'a> {
    fn violation(&mut self, msg: String) {
        self.sum.violations += 1;
        if self.sum.first_violations.len() < 20 {
            self.sum.first_violations.push(msg);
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
        if self.o.noise > 0.0 {
            1.0 + self.rng.random_range(-self.o.noise..=self.o.noise)
        } else {
            1.0
        }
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
                    self.sum.excused += 1;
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

    /// The cell time of the wall clock now.
    fn wall_time(&self) -> f64 {
        self.t0 + self.wall0.elapsed().as_secs_f64() * self.o.speed
    }

    fn wall_at(&self, t: f64) -> Instant {
        self.wall0 + Duration::from_secs_f64(((t - self.t0) / self.o.speed).max(0.0))
    }

    /// Start command `id` at `self.now` (or reject it).
    fn command(&mut self, id: u64, robot: &str, to: &str) {
        if !self.seen_cmds.insert(id) {
            return; // re-sent after a reconnection: already running or done
        }
        self.sum.commands += 1;
        let Some(&r) = self.robot_ix.get(robot) else {
            self.violation(format!("command {id} names an unknown robot `{robot}`"));
            return;
        };
        let l = if to == "home" {
            Some(HOME)
        } else {
            self.task_ix
                .get(to)
                .and_then(|&t| self.spec.robots[r].local(t))
        };
        let Some(l) = l else {
            self.violation(format!(
                "command {id}: `{to}` is no location of robot `{robot}`"
            ));
            return;
        };
        let time = Some(self.now);
        if self.o.faults.reject > 0.0 && self.fault_rng.random::<f64>() < self.o.faults.reject {
            self.sum.rejected += 1;
            self.outbox.push_back(Event::Reject {
                id,
                reason: "fault injected by the twin".into(),
                time,
            });
            return;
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
                self.outbox.push_back(Event::Reject {
                    id,
                    reason: "the robot is busy".into(),
                    time,
                });
                return;
            }
        };
        let ticks = self.spec.robots[r].move_time(arm.loc, l);
        let end = self.now + self.ticks(ticks) * self.o.truth.move_factor;
        self.arms[r].job += 1;
        self.arms[r].body = Body::Moving {
            to: l,
            recover,
            end,
        };
        self.check(r);
    }

    /// Finish every phase that ends at `self.now`, queueing the events.
    fn finish_due(&mut self) {
        let now = self.now;
        for r in 0..self.arms.len() {
            if self.arms[r].end() != Some(now) {
                continue;
            }
            let name = self.rname(r).to_string();
            let arm = self.arms[r];
            match arm.body {
                Body::Moving { to, recover, .. } => {
                    self.arms[r].loc = to;
                    let at = self.lname(r, to);
                    if to == HOME {
                        self.arms[r].body = if recover {
                            let end = now
                                + match self.o.truth.repair_s {
                                    Some(s) => s * self.factor(),
                                    None => self.ticks(self.spec.robots[r].repair_ticks),
                                };
                            Body::Repairing { end }
                        } else {
                            Body::Idle
                        };
                        self.outbox.push_back(Event::Arrived {
                            robot: name,
                            at,
                            time: now,
                        });
                    } else {
                        self.arms[r].arrivals += 1;
                        let p = match &self.o.truth.interrupt_change {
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
                            self.sum.interruptions += 1;
                            self.arms[r].body = Body::Broken;
                            self.outbox.push_back(Event::Interrupted {
                                robot: name,
                                at,
                                time: now,
                            });
                        } else {
                            let work = self.spec.robots[r].work_ticks[to as usize - 1];
                            let end = now + self.ticks(work) * self.o.truth.work_factor;
                            self.arms[r].body = Body::Working { end };
                            self.outbox.push_back(Event::Arrived {
                                robot: name,
                                at,
                                time: now,
                            });
                        }
                    }
                    self.check(r);
                }
                Body::Working { .. } => {
                    self.arms[r].body = Body::Idle;
                    if let Some(t) = self.spec.robots[r].task_at(arm.loc) {
                        self.done_count[t] += 1;
                        let task = self.spec.tasks[t].name.clone();
                        self.outbox.push_back(Event::Done {
                            robot: name,
                            task,
                            time: now,
                        });
                    }
                }
                Body::Repairing { .. } => {
                    self.arms[r].body = Body::Idle;
                    self.outbox.push_back(Event::Repaired {
                        robot: name,
                        time: now,
                    });
                }
                Body::Idle | Body::Broken => {}
            }
        }
        // Zero-length phases that began just now end now too.
        if self.arms.iter().any(|a| a.end() == Some(now)) {
            self.finish_due();
            return;
        }
        let complete = self.done_count.iter().all(|&c| c >= 1)
            && self
                .arms
                .iter()
                .all(|a| a.body == Body::Idle && a.loc == HOME);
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

    fn connect(&mut self) -> Result<Link, String> {
        match self.o.connect {
            None => Ok(Link {
                writer: Box::new(std::io::stdout()),
                rx: spawn_reader(std::io::stdin()),
                tcp: None,
            }),
            Some(addr) => {
                let start = Instant::now();
                loop {
                    match TcpStream::connect(addr) {
                        Ok(s) => {
                            let _ = s.set_nodelay(true);
                            let r = s.try_clone().map_err(|e| e.to_string())?;
                            let tcp = s.try_clone().ok();
                            return Ok(Link {
                                writer: Box::new(s),
                                rx: spawn_reader(r),
                                tcp,
                            });
                        }
                        Err(e) if start.elapsed().as_secs_f64() > self.o.timeout_s => {
                            return Err(format!("cannot connect to {addr}: {e}"));
                        }
                        Err(_) => std::thread::sleep(Duration::from_millis(50)),
                    }
                }
            }
        }
    }

    /// Read one reply line (`None`: the connection ended or nothing came in time).
    fn recv(&mut self, link: &Link, until: Instant) -> Result<Option<String>, ()> {
        let wait = until.saturating_duration_since(Instant::now());
        match link.rx.recv_timeout(wait) {
            Ok(Line::Text(t)) => Ok(Some(t)),
            Ok(Line::Eof) | Err(RecvTimeoutError::Disconnected) => Err(()),
            Err(RecvTimeoutError::Timeout) => Ok(None),
        }
    }

    /// Handle a message that is not a reply to one of the twin's lines.
    fn unsolicited(&mut self, msg: &Outgoing) {
        match msg {
            Outgoing::Command { id, robot, to } => self.command(*id, robot, to),
            Outgoing::Cycle { cycle, time_s } => self.exec_cycles.push((*cycle, *time_s)),
            Outgoing::Reloaded {
                digest, structure, ..
            } => self.reloaded(digest, structure),
            Outgoing::Switched { digest, .. } => self.switched(digest),
            _ => {}
        }
    }

    /// The executor accepted a reload of the cell file: the physical cell has changed
    /// to what the file says (see the module documentation). The twin reads its own
    /// copy of the file and checks that it is the text the executor read.
    fn reloaded(&mut self, digest: &str, structure: &str) {
        let mut sink = codespan_reporting::term::termcolor::NoColor::new(Vec::new());
        let new = match crate::common::compile_spec(self.path, self.o.interrupt, &mut sink) {
            Ok((sources, _, spec)) => {
                let mine = cellc::pipeline::source_digest(&sources);
                if mine != digest {
                    let msg = format!(
                        "the executor reloaded a cell file with digest {digest}, and the twin's                          `{}` has digest {mine}: not the same text",
                        self.path.display()
                    );
                    self.violation(msg);
                    return;
                }
                spec
            }
            Err(_) => {
                let msg = format!(
                    "the executor reloaded the cell, and the twin's `{}` does not compile:\n{}",
                    self.path.display(),
                    String::from_utf8_lossy(sink.get_ref()).trim()
                );
                self.violation(msg);
                return;
            }
        };
        if new.structure_digest() != structure {
            let msg = format!(
                "reload {digest}: structure digest {structure} from the executor, {} here",
                new.structure_digest()
            );
            self.violation(msg);
            return;
        }
        self.sum.reloads += 1;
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
                        self.excused
                            .push((r, self.arms[r].job, o, self.arms[o].job));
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
        self.sum.switches += 1;
        let Some((d, new)) = self.pending.take() else {
            return; // geometry only: physical since `reloaded`
        };
        if d != digest {
            self.violation(format!("switched to {digest} while {d} was pending"));
            return;
        }
        let at_rest = self
            .arms
            .iter()
            .all(|a| a.body == Body::Idle && a.loc == HOME)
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
        self.robot_ix = spec
            .robots
            .iter()
            .enumerate()
            .map(|(i, r)| (r.name.clone(), i))
            .collect();
        self.task_ix = spec
            .tasks
            .iter()
            .enumerate()
            .map(|(i, t)| (t.name.clone(), i))
            .collect();
        self.excused.clear();
        self.spec = spec;
    }

    /// Say hello and read up to its ack. `Err(fatal message)` when refused.
    fn hello(&mut self, link: &mut Link) -> Result<bool, String> {
        let hello = format!(
            "{{\"type\":\"hello\",\"protocol\":{PROTOCOL},\"role\":\"cell\",\"cell\":{}}}\n",
            serde_json::to_string(&self.spec.name).unwrap_or_default()
        );
        if link
            .writer
            .write_all(hello.as_bytes())
            .and_then(|_| link.writer.flush())
            .is_err()
        {
            return Ok(false);
        }
        let until = Instant::now() + Duration::from_secs_f64(self.o.timeout_s);
        loop {
            let Ok(line) = self.recv(link, until) else {
                return Ok(false);
            };
            let Some(line) = line else {
                return Err("no answer to hello".into());
            };
            let Ok(msg) = serde_json::from_str::<Outgoing>(&line) else {
                continue;
            };
            match msg {
                Outgoing::Welcome {
                    time,
                    events,
                    cycle,
                    ..
                } => {
                    if !self.connected_once {
                        self.connected_once = true;
                        self.t0 = time;
                        self.now = time;
                        self.cycle_start = time;
                        self.applied = events;
                        self.cycle_base = cycle;
                        self.wall0 = Instant::now();
                    } else {
                        // Events of the outbox the executor applied before the break.
                        let skip = events.saturating_sub(self.applied) as usize;
                        for _ in 0..skip.min(self.outbox.len()) {
                            self.outbox.pop_front();
                        }
                        self.applied = events;
                    }
                }
                Outgoing::Error { message, .. } => return Err(format!("hello refused: {message}")),
                Outgoing::Ack { of, .. } if of == "hello" => return Ok(true),
                other => self.unsolicited(&other),
            }
        }
    }

    /// Connect again and say hello, until the executor takes the twin back. An executor
    /// that has not yet seen the old connection close refuses the hello as a second
    /// cell: the twin tries again for up to `--timeout` seconds.
    fn reconnect(&mut self) -> Result<Link, String> {
        let until = Instant::now() + Duration::from_secs_f64(self.o.timeout_s);
        loop {
            let mut link = self.connect()?;
            match self.hello(&mut link) {
                Ok(true) => return Ok(link),
                Ok(false) => {}
                Err(e) if e.contains("another cell is connected") && Instant::now() < until => {}
                Err(e) => return Err(e),
            }
            drop(link);
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Send the outbox as one batch (with faults) and read the replies. `Ok(false)`:
    /// the connection broke (the outbox keeps what was not acknowledged).
    fn send_outbox(&mut self, link: &mut Link) -> Result<bool, String> {
        let f = self.o.faults;
        let mut text = String::new();
        let mut expect = VecDeque::new();
        // The batch leaves the outbox: commands answered meanwhile may queue new events
        // (rejects) there, which go in the next batch.
        let batch: Vec<Event> = self.outbox.drain(..).collect();
        if f.malformed > 0.0 && self.fault_rng.random::<f64>() < f.malformed {
            self.sum.malformed += 1;
            text.push_str("{\"type\":\"arrived\",\"robot\":\n");
            expect.push_back(Expect::Malformed);
        }
        for (i, e) in batch.iter().enumerate() {
            let line = e.to_line() + "\n";
            text.push_str(&line);
            expect.push_back(Expect::Event(i));
            if f.dup > 0.0 && self.fault_rng.random::<f64>() < f.dup {
                self.sum.duplicates += 1;
                text.push_str(&line);
                expect.push_back(Expect::Dup(i));
            }
        }
        if f.delay > 0.0 && self.fault_rng.random::<f64>() < f.delay {
            self.sum.delayed += 1;
            let ms = self.fault_rng.random_range(1..=20);
            std::thread::sleep(Duration::from_millis(ms));
        }
        if link
            .writer
            .write_all(text.as_bytes())
            .and_then(|_| link.writer.flush())
            .is_err()
        {
            for e in batch.into_iter().rev() {
                self.outbox.push_front(e);
            }
            return Ok(false);
        }
        let n = batch.len();
        let mut acked = vec![false; n];
        let until = Instant::now() + Duration::from_secs_f64(self.o.timeout_s);
        let mut ok = true;
        while let Some(&next) = expect.front() {
            let line = match self.recv(link, until) {
                Err(()) => {
                    ok = false;
                    break;
                }
                Ok(None) => return Err("the executor did not answer in time".into()),
                Ok(Some(l)) => l,
            };
            let msg = match serde_json::from_str::<Outgoing>(&line) {
                Ok(m) => m,
                Err(_) => continue, // a message this twin does not know
            };
            match msg {
                Outgoing::Ack { duplicate, .. } => {
                    expect.pop_front();
                    match next {
                        Expect::Event(i) => {
                            acked[i] = true;
                            if !duplicate {
                                self.applied += 1;
                            }
                        }
                        Expect::Dup(_) => {
                            if !duplicate {
                                self.violation("a duplicate event was applied twice".into());
                            }
                        }
                        Expect::Malformed => {
                            self.violation("a malformed line was acknowledged".into());
                        }
                    }
                }
                Outgoing::Error { message, input } => {
                    expect.pop_front();
                    match next {
                        Expect::Malformed => {}
                        Expect::Event(i) | Expect::Dup(i) => {
                            acked[i] = true;
                            self.violation(format!("the executor refused {input}: {message}"));
                        }
                    }
                }
                other => self.unsolicited(&other),
            }
        }
        // What was not answered goes again, before anything queued since.
        for (e, _) in batch.into_iter().zip(&acked).rev().filter(|(_, a)| !**a) {
            self.outbox.push_front(e);
        }
        let sent = acked.iter().filter(|&&a| a).count() as u64;
        self.sum.events += sent;
        self.events_since_drop += sent;
        Ok(ok)
    }

    fn run(&mut self) -> Result<(), String> {
        let mut link = self.connect()?;
        if !self.hello(&mut link)? {
            return Err("the executor closed the connection at hello".into());
        }
        let mut last_progress = Instant::now();
        loop {
            if !self.outbox.is_empty() {
                let ok = self.send_outbox(&mut link)?;
                let drop_now = self
                    .o
                    .faults
                    .drop_every
                    .is_some_and(|n| self.events_since_drop >= n);
                if !ok || (drop_now && self.o.connect.is_some()) {
                    if drop_now {
                        self.events_since_drop = 0;
                    }
                    drop(link);
                    self.sum.reconnects += 1;
                    if self.o.connect.is_none() {
                        return Err("the executor closed standard input".into());
                    }
                    link = self.reconnect()?;
                }
                last_progress = Instant::now();
                continue;
            }
            if self.cycle_times.len() as u64 >= self.o.cycles {
                let _ = link.writer.write_all(b"{\"type\":\"bye\"}\n");
                let _ = link.writer.flush();
                return Ok(());
            }
            let next = self
                .arms
                .iter()
                .filter_map(Arm::end)
                .fold(f64::INFINITY, f64::min);
            let deadline = if next.is_finite() {
                self.wall_at(next)
            } else {
                last_progress + Duration::from_secs_f64(self.o.timeout_s)
            };
            // Wait until the next end of phase; take unasked commands meanwhile.
            let mut broke = false;
            let mut woke = false;
            while Instant::now() < deadline && self.outbox.is_empty() {
                match self.recv(&link, deadline) {
                    Err(()) => {
                        broke = true;
                        break;
                    }
                    Ok(None) => break,
                    Ok(Some(line)) => {
                        if let Ok(msg) = serde_json::from_str::<Outgoing>(&line) {
                            let command = matches!(msg, Outgoing::Command { .. });
                            if command {
                                // Asked for by someone else (advise mode): it starts now.
                                self.now = self.wall_time().max(self.now).min(next);
                                last_progress = Instant::now();
                            }
                            self.unsolicited(&msg);
                            if command {
                                // A new motion: the next end of phase may be sooner.
                                woke = true;
                                break;
                            }
                        }
                    }
                }
            }
            if broke {
                self.sum.reconnects += 1;
                if self.o.connect.is_none() {
                    return Err("the executor closed standard input".into());
                }
                link = self.reconnect()?;
                continue;
            }
            if woke || !self.outbox.is_empty() {
                continue;
            }
            if next.is_finite() {
                self.now = next;
                self.finish_due();
            } else if Instant::now() >= deadline {
                return Err(format!(
                    "stalled: no robot is busy and no command came for {} s (cycle {} of {})",
                    self.o.timeout_s,
                    self.cycle_times.len() + 1,
                    self.o.cycles
                ));
            }
        }
    }
}

fn play(path: &Path, o: &TwinOptions, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    if !(o.speed > 0.0 && o.speed.is_finite()) {
        return usage_error(
            stderr,
            &format!("--speed must be positive, not {}", o.speed),
        );
    }
    if !(0.0..1.0).contains(&o.noise) {
        return usage_error(
            stderr,
            &format!("--noise must be in [0, 1), not {}", o.noise),
        );
    }
    if let Err(m) = o.truth.validate() {
        return usage_error(stderr, &m);
    }
    let (_sources, _cell, spec) = match crate::common::compile_spec(path, o.interrupt, stderr) {
        Ok(x) => x,
        Err(c) => return c,
    };
    if let Err(c) = crate::common::automaton_of(&spec, stderr) {
        return c;
    }
    if let Some(InterruptChange { robot: Some(r), .. }) = &o.truth.interrupt_change {
        if !spec.robots.iter().any(|x| x.name == *r) {
            return usage_error(
                stderr,
                &format!("--interrupt-change: the cell has no robot `{r}`"),
            );
        }
    }
    let wall = Instant::now();
    let mut twin = Twin {
        robot_ix: HashMap::new(),
        task_ix: HashMap::new(),
        arms: vec![Arm::at_home(); spec.robots.len()],
        pending: None,
        reloaded: None,
        excused: Vec::new(),
        path,
        o,
        now: 0.0,
        t0: 0.0,
        wall0: Instant::now(),
        rng: seeded_rng(o.seed),
        fault_rng: seeded_rng(o.seed ^ 0x6661_756c_7473),
        outbox: VecDeque::new(),
        seen_cmds: HashSet::new(),
        applied: 0,
        connected_once: false,
        done_count: vec![0; spec.tasks.len()],
        spec: spec.clone(),
        cycle_start: 0.0,
        cycle_times: Vec::new(),
        cycle_base: 0,
        exec_cycles: Vec::new(),
        events_since_drop: 0,
        sum: Summary {
            cell: spec.name.clone(),
            ..Default::default()
        },
    };
    twin.adopt(spec);
    let result = twin.run();
    if let Err(e) = &result {
        twin.violation(e.clone());
    }
    // The executor's cycle times against the twin's own.
    let mut exec_sum = 0.0;
    for &(c, t) in &twin.exec_cycles.clone() {
        exec_sum += t;
        let k = c.saturating_sub(twin.cycle_base + 1) as usize;
        match twin.cycle_times.get(k) {
            Some(&mine) if (mine - t).abs() <= 1e-5 * mine.max(1.0) => {}
            Some(&mine) => twin.violation(format!(
                "cycle {c}: the executor says {t} s, the twin {mine} s"
            )),
            None => twin.violation(format!(
                "cycle {c}: reported by the executor, not seen here"
            )),
        }
    }
    let s = &mut twin.sum;
    s.cycles = twin.cycle_times.len() as u64;
    s.mean_cycle_s = twin.cycle_times.iter().fold(0.0, |a, b| a + b) / s.cycles.max(1) as f64;
    s.executor_cycles_seen = twin.exec_cycles.len() as u64;
    s.executor_mean_cycle_s = exec_sum / s.executor_cycles_seen.max(1) as f64;
    s.wall_s = wall.elapsed().as_secs_f64();
    let s = &twin.sum;
    // On --stdio the protocol owns standard output: the summary goes to stderr.
    let mut text = String::new();
    if o.json {
        text = serde_json::to_string_pretty(s).unwrap_or_default() + "\n";
    } else {
        text += &format!("twin of cell `{}`: {} cycles\n", s.cell, s.cycles);
        text += &format!(
            "  mean cycle   {:.3} s (executor: {:.3} s over {} cycles)\n",
            s.mean_cycle_s, s.executor_mean_cycle_s, s.executor_cycles_seen
        );
        text += &format!("  violations   {}\n", s.violations);
        for v in &s.first_violations {
            text += &format!("    {v}\n");
        }
        text += &format!(
            "  events {}, commands {}, interruptions {}, rejected {}, duplicates {}, \
             malformed {}, delayed {}, reconnects {}, wall {:.2} s\n",
            s.events,
            s.commands,
            s.interruptions,
            s.rejected,
            s.duplicates,
            s.malformed,
            s.delayed,
            s.reconnects,
            s.wall_s
        );
    }
    if o.connect.is_some() {
        let _ = write!(stdout, "{text}");
    } else {
        let _ = write!(stderr, "{text}");
    }
    if s.violations > 0 || s.cycles < o.cycles {
        1
    } else {
        0
    }
}
