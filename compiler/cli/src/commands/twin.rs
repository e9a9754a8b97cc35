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
//! current motion over continuous time, checked with the compiled conflict relation,
//! each task done once per cycle, every command for a robot that can take it, and the
//! executor's cycle times against its own. It exits 1 on any violation, 2 on a usage
//! error or when the executor cannot be reached, and 3 when the cell stops short of its
//! cycles without a violation (a stall, or the executor gone).
//!
//! The plant (the physics, the truth and the faults' draws, the ground-truth check,
//! the plant's side of reloads) is the runtime's [`cell_runtime::twin::plant::Plant`];
//! this module is its transport: the connection to the executor, the pacing by the
//! wall clock, the faults of the dialogue, reading the cell file again on a reload,
//! and the summary.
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

use std::collections::VecDeque;
use std::io::{BufReader, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use cell_runtime::control::executor::protocol::{Event, Outgoing, PROTOCOL};
use cell_runtime::twin::plant::{Plant, PlantOptions};
pub use cell_runtime::twin::truth::{Faults, InterruptChange, Truth};
use codespan_reporting::term::termcolor::WriteColor;
use serde::Serialize;

use crate::common::usage_error;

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
    /// Wall seconds without an answer or progress before giving up (a stall, exit 3),
    /// and to wait for the executor when connecting (then exit 2)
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
    /// Why the twin stopped before its cycles (a stall, the executor gone), if it did:
    /// not a violation.
    pub stopped: Option<String>,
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

/// The transport around the plant.
struct Twin<'a> {
    plant: Plant,
    /// The cell file, read again when the executor reloads it.
    path: &'a Path,
    o: &'a TwinOptions<'a>,
    /// Cell time at the wall-clock instant `wall0`.
    t0: f64,
    wall0: Instant,
    outbox: VecDeque<Event>,
    /// The executor's applied-event count as far as this twin knows.
    applied: u64,
    connected_once: bool,
    events_since_drop: u64,
    /// The dialogue's counts (the plant keeps its own, [`Plant::tally`]).
    events: u64,
    duplicates: u64,
    malformed: u64,
    delayed: u64,
    reconnects: u64,
}

impl<'a> Twin<'a> {
    fn violation(&mut self, msg: String) {
        self.plant.violation(msg);
    }

    /// The cell time of the wall clock now.
    fn wall_time(&self) -> f64 {
        self.t0 + self.wall0.elapsed().as_secs_f64() * self.o.speed
    }

    fn wall_at(&self, t: f64) -> Instant {
        self.wall0 + Duration::from_secs_f64(((t - self.t0) / self.o.speed).max(0.0))
    }

    fn connect(&mut self) -> Result<Link, Stop> {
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
                            let r = s
                                .try_clone()
                                .map_err(|e| Stop::Unreachable(e.to_string()))?;
                            let tcp = s.try_clone().ok();
                            return Ok(Link {
                                writer: Box::new(s),
                                rx: spawn_reader(r),
                                tcp,
                            });
                        }
                        Err(e) if start.elapsed().as_secs_f64() > self.o.timeout_s => {
                            return Err(Stop::Unreachable(format!(
                                "cannot connect to {addr} within {} s: {e}; start the executor first (`cellc serve CELL --listen {addr}`), or give its address with --connect",
                                self.o.timeout_s
                            )));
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
        if let Outgoing::Reloaded {
            digest, structure, ..
        } = msg
        {
            self.reloaded(digest, structure);
        } else if let Some(e) = self.plant.message(msg) {
            self.outbox.push_back(e);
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
        self.plant.reloaded(digest, structure, new);
    }

    /// Say hello and read up to its ack. `Err(fatal message)` when refused.
    fn hello(&mut self, link: &mut Link) -> Result<bool, Stop> {
        let hello = format!(
            "{{\"type\":\"hello\",\"protocol\":{PROTOCOL},\"role\":\"cell\",\"cell\":{}}}\n",
            serde_json::to_string(&self.plant.spec().name).unwrap_or_default()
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
                return Err(Stop::Stalled("no answer to hello".into()));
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
                        self.plant.begin(time, cycle);
                        self.applied = events;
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
                Outgoing::Error { message, .. } => {
                    return Err(Stop::Refused(format!("hello refused: {message}")));
                }
                Outgoing::Ack { of, .. } if of == "hello" => return Ok(true),
                other => self.unsolicited(&other),
            }
        }
    }

    /// Connect again and say hello, until the executor takes the twin back. An executor
    /// that has not yet seen the old connection close refuses the hello as a second
    /// cell: the twin tries again for up to `--timeout` seconds.
    fn reconnect(&mut self) -> Result<Link, Stop> {
        let until = Instant::now() + Duration::from_secs_f64(self.o.timeout_s);
        loop {
            let mut link = self.connect()?;
            match self.hello(&mut link) {
                Ok(true) => return Ok(link),
                Ok(false) => {}
                Err(Stop::Refused(e))
                    if e.contains("another cell is connected") && Instant::now() < until => {}
                Err(e) => return Err(e),
            }
            drop(link);
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Send the outbox as one batch (with faults) and read the replies. `Ok(false)`:
    /// the connection broke (the outbox keeps what was not acknowledged).
    fn send_outbox(&mut self, link: &mut Link) -> Result<bool, Stop> {
        let mut text = String::new();
        let mut expect = VecDeque::new();
        // The batch leaves the outbox: commands answered meanwhile may queue new events
        // (rejects) there, which go in the next batch.
        let batch: Vec<Event> = self.outbox.drain(..).collect();
        if self.plant.faults().malformed() {
            self.malformed += 1;
            text.push_str("{\"type\":\"arrived\",\"robot\":\n");
            expect.push_back(Expect::Malformed);
        }
        for (i, e) in batch.iter().enumerate() {
            let line = e.to_line() + "\n";
            text.push_str(&line);
            expect.push_back(Expect::Event(i));
            if self.plant.faults().dup() {
                self.duplicates += 1;
                text.push_str(&line);
                expect.push_back(Expect::Dup(i));
            }
        }
        if let Some(ms) = self.plant.faults().delay_ms() {
            self.delayed += 1;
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
                Ok(None) => {
                    return Err(Stop::Stalled("the executor did not answer in time".into()));
                }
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
        self.events += sent;
        self.events_since_drop += sent;
        Ok(ok)
    }

    fn run(&mut self) -> Result<(), Stop> {
        let mut link = self.connect()?;
        if !self.hello(&mut link)? {
            return Err(Stop::Stalled(
                "the executor closed the connection at hello".into(),
            ));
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
                    self.reconnects += 1;
                    if self.o.connect.is_none() {
                        return Err(Stop::Stalled("the executor closed standard input".into()));
                    }
                    link = self.reconnect()?;
                }
                last_progress = Instant::now();
                continue;
            }
            if self.plant.cycle_times().len() as u64 >= self.o.cycles {
                let _ = link.writer.write_all(b"{\"type\":\"bye\"}\n");
                let _ = link.writer.flush();
                return Ok(());
            }
            let next = self.plant.next_end();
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
                                let t = self.wall_time().max(self.plant.now()).min(next);
                                self.plant.set_now(t);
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
                self.reconnects += 1;
                if self.o.connect.is_none() {
                    return Err(Stop::Stalled("the executor closed standard input".into()));
                }
                link = self.reconnect()?;
                continue;
            }
            if woke || !self.outbox.is_empty() {
                continue;
            }
            if next.is_finite() {
                let events = self.plant.advance_to(next);
                self.outbox.extend(events);
            } else if Instant::now() >= deadline {
                return Err(Stop::Stalled(format!(
                    "stalled: no robot is busy and no command came for {} s (cycle {} of {})",
                    self.o.timeout_s,
                    self.plant.cycle_times().len() + 1,
                    self.o.cycles
                )));
            }
        }
    }
}

/// Why the twin stopped before it played its cycles.
#[derive(Clone, Debug)]
enum Stop {
    /// The executor could not be reached (or went away and could not be reached again).
    Unreachable(String),
    /// No progress: no answer, or no command, within `--timeout`; or the executor
    /// closed the connection.
    Stalled(String),
    /// The executor refused the twin's hello (another cell is connected, or it runs
    /// another cell): counted with the violations, as before.
    Refused(String),
}

impl Stop {
    fn message(&self) -> &str {
        match self {
            Stop::Unreachable(m) | Stop::Stalled(m) | Stop::Refused(m) => m,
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
    let cell = spec.name.clone();
    let plant = Plant::new(
        spec,
        PlantOptions {
            noise: o.noise,
            seed: o.seed,
            truth: o.truth.clone(),
            faults: o.faults,
        },
    );
    let mut twin = Twin {
        plant,
        path,
        o,
        t0: 0.0,
        wall0: Instant::now(),
        outbox: VecDeque::new(),
        applied: 0,
        connected_once: false,
        events_since_drop: 0,
        events: 0,
        duplicates: 0,
        malformed: 0,
        delayed: 0,
        reconnects: 0,
    };
    let stop = twin.run().err();
    match &stop {
        // Nobody to play against: say what to start, no summary of nothing.
        Some(Stop::Unreachable(m)) if !twin.connected_once => {
            let _ = writeln!(stderr, "error: {m}");
            return 2;
        }
        Some(Stop::Refused(m)) => twin.violation(m.clone()),
        _ => {}
    }
    // The executor's cycle times against the twin's own.
    let exec = twin.plant.check_executor_cycles();
    let times = twin.plant.cycle_times();
    let cycles = times.len() as u64;
    let tally = twin.plant.tally().clone();
    let summary = Summary {
        cell,
        cycles,
        mean_cycle_s: times.iter().fold(0.0, |a, b| a + b) / cycles.max(1) as f64,
        executor_mean_cycle_s: exec.mean_s,
        executor_cycles_seen: exec.seen,
        violations: tally.violations,
        first_violations: tally.first_violations,
        events: twin.events,
        commands: tally.commands,
        interruptions: tally.interruptions,
        rejected: tally.rejected,
        duplicates: twin.duplicates,
        malformed: twin.malformed,
        delayed: twin.delayed,
        reconnects: twin.reconnects,
        reloads: tally.reloads,
        switches: tally.switches,
        excused: tally.excused,
        stopped: match &stop {
            Some(Stop::Refused(_)) | None => None,
            Some(s) => Some(s.message().to_string()),
        },
        wall_s: wall.elapsed().as_secs_f64(),
    };
    let s = &summary;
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
        if let Some(m) = &s.stopped {
            text += &format!("  stopped      {m}\n");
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
    // 1: the twin's own check failed (a safety violation, or the executor disagrees
    // with the plant); 3: no violation, but the cell stopped short of its cycles.
    if s.violations > 0 {
        1
    } else if s.stopped.is_some() || s.cycles < o.cycles {
        3
    } else {
        0
    }
}
