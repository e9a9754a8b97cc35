//! The twin's side of the protocol: the connection to the executor (TCP, or standard
//! input and output), hello and reconnection, the dialogue's faults, the pacing of the
//! plant's events by the wall clock, and a reload's cell file read again.

use std::collections::VecDeque;
use std::io::{BufReader, Write};
use std::net::TcpStream;
use std::path::Path;
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use cell_runtime::control::executor::protocol::{Event, Outgoing, PROTOCOL};
use cell_runtime::twin::plant::Plant;
use cell_runtime::twin::truth::{Faults, Truth};

enum Line {
    Text(String),
    Eof,
}

/// A connection to the executor.
struct Link {
    writer: Box<dyn Write + Send>,
    rx: Receiver<Line>,
    /// The socket of a TCP link, shut down when the link is dropped (the reader thread
    /// holds a clone of it, which would keep the connection open).
    tcp: Option<TcpStream>,
    /// Why reading failed, if it did (a TLS certificate the twin does not trust, …).
    failure: Arc<Mutex<Option<String>>>,
}

impl Drop for Link {
    fn drop(&mut self) {
        if let Some(s) = &self.tcp {
            let _ = s.shutdown(std::net::Shutdown::Both);
        }
    }
}

fn spawn_reader<R: std::io::Read + Send + 'static>(
    r: R,
) -> (Receiver<Line>, Arc<Mutex<Option<String>>>) {
    let (tx, rx) = mpsc::channel();
    let failure = Arc::new(Mutex::new(None));
    let failed = failure.clone();
    std::thread::spawn(move || {
        let mut rd = BufReader::new(r);
        loop {
            match crate::commands::serve::lines::read_batch(&mut rd) {
                Ok(Some(lines)) => {
                    for l in lines {
                        if tx.send(Line::Text(l)).is_err() {
                            return;
                        }
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    // A refused TLS session (InvalidData) is no break a reconnection
                    // mends; a reset one is.
                    if e.kind() == std::io::ErrorKind::InvalidData {
                        *failed.lock().unwrap_or_else(|e| e.into_inner()) = Some(e.to_string());
                    }
                    break;
                }
            }
        }
        let _ = tx.send(Line::Eof);
    });
    (rx, failure)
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
pub(crate) struct Twin<'a> {
    pub(crate) plant: Plant,
    /// The cell file, read again when the executor reloads it.
    pub(crate) path: &'a Path,
    pub(crate) o: &'a TwinOptions<'a>,
    /// Cell time at the wall-clock instant `wall0`.
    pub(crate) t0: f64,
    pub(crate) wall0: Instant,
    pub(crate) outbox: VecDeque<Event>,
    /// The executor's applied-event count as far as this twin knows.
    pub(crate) applied: u64,
    pub(crate) connected_once: bool,
    pub(crate) events_since_drop: u64,
    /// The dialogue's counts (the plant keeps its own, [`Plant::tally`]).
    pub(crate) events: u64,
    pub(crate) duplicates: u64,
    pub(crate) malformed: u64,
    pub(crate) delayed: u64,
    pub(crate) reconnects: u64,
    /// The executor's run is paused or stopped by an operator (`run` messages).
    pub(crate) held: bool,
}

impl<'a> Twin<'a> {
    pub(crate) fn violation(&mut self, msg: String) {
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
            None => {
                let (rx, failure) = spawn_reader(std::io::stdin());
                Ok(Link {
                    writer: Box::new(std::io::stdout()),
                    rx,
                    tcp: None,
                    failure,
                })
            }
            Some(addr) => {
                let start = Instant::now();
                loop {
                    match TcpStream::connect(addr) {
                        Ok(s) => {
                            let d = crate::net::client(s, addr, &self.o.auth)
                                .map_err(|e| Stop::Unreachable(e.to_string()))?;
                            let (rx, failure) = spawn_reader(d.reader);
                            return Ok(Link {
                                writer: d.writer,
                                rx,
                                tcp: Some(d.sock),
                                failure,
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
        if let Outgoing::Run { state, .. } = msg {
            // An operator holds the run: no command comes, and that is no stall.
            self.held = state == "paused" || state == "stopped";
        } else if let Outgoing::Reloaded {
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
            "{{\"type\":\"hello\",\"protocol\":{PROTOCOL},\"role\":\"cell\",\"cell\":{}{}}}\n",
            serde_json::to_string(&self.plant.spec().name).unwrap_or_default(),
            self.o.auth.hello_field()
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
                let failure = link
                    .failure
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .take();
                if let Some(why) = failure {
                    // Not a break a reconnection mends (TLS refused, …): say why.
                    return Err(Stop::Unreachable(format!(
                        "{}: {why}",
                        self.o.connect.unwrap_or("the executor")
                    )));
                }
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
                    run,
                    ..
                } => {
                    self.held = run == "paused" || run == "stopped";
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

    pub(crate) fn run(&mut self) -> Result<(), Stop> {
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
            } else if self.held {
                last_progress = Instant::now();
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
pub(crate) enum Stop {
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
    pub(crate) fn message(&self) -> &str {
        match self {
            Stop::Unreachable(m) | Stop::Stalled(m) | Stop::Refused(m) => m,
        }
    }
}

pub struct TwinOptions<'a> {
    pub connect: Option<&'a str>,
    /// TLS and the token of the hello.
    pub auth: crate::net::ClientAuth,
    /// Play the controllers over MQTT instead (`--mqtt`, `--prefix`).
    pub mqtt: Option<crate::commands::bridge::mqtt::MqttTarget>,
    /// Play the controllers as an OPC UA server on this address instead
    /// (`--opcua-server`).
    pub opcua_server: Option<String>,
    /// An outage of that server (`--outage`).
    pub outage: Option<super::parse::Outage>,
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
