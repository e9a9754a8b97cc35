//! `cellc serve`: the model at run time. It compiles the cell, builds (and trains)
//! the scheduler, restores the state from `--journal` if the file holds one, and then
//! runs the executor core ([`cell_runtime::control::executor`]) behind a transport: standard
//! input and output, or TCP with `--listen` (one cell connection at a time, any number
//! of observers). The protocol is `docs/PROTOCOL.md`.
//!
//! Every batch of lines read is handled by the core; its journal records are written
//! and synced to disk before any message it produced is sent and before the next line
//! is read, so that a crash at any moment loses nothing the cell has seen.
//!
//! Threads: one per TCP connection reads lines and passes them, a batch at a time
//! (the lines that arrived together), to the one thread that owns the executor and
//! writes every reply. A reload's compile (and its scheduler's training) runs on a
//! thread of its own and sends its result to that thread, which goes on answering the
//! cell meanwhile. std threads and channels are enough for a handful of
//! connections; an async runtime would add a dependency and nothing the cell needs.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};

use cell_runtime::control::executor::journal::{self, Record};
use cell_runtime::control::executor::protocol::Role;
use cell_runtime::control::executor::{Config, Executor, Mode, Out, Session};
use cell_runtime::sched::mcts::{Mcts, MctsConfig};
use codespan_reporting::term::termcolor::WriteColor;

use crate::common::usage_error;

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ServeMode {
    Control,
    Advise,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The cell file
    pub file: PathBuf,
    /// Accept TCP connections on HOST:PORT (one cell, any number of observers)
    #[arg(long)]
    pub listen: Option<String>,
    /// random, greedy, mcts, ql-paper, ql or optimal (learned ones are trained first)
    #[arg(long, default_value = "greedy")]
    pub scheduler: String,
    /// Training episodes of the learned schedulers
    #[arg(long)]
    pub episodes: Option<u64>,
    /// Seed of every random choice
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// control: the scheduler commands; advise: push the allowed actions and wait
    /// for `choose`
    #[arg(long, value_enum, default_value_t = ServeMode::Control)]
    pub mode: ServeMode,
    /// Journal every applied event and command here (synced before the next
    /// message is read), and resume from it if it holds one
    #[arg(long)]
    pub journal: Option<PathBuf>,
    /// Override every robot's interruption probability, in [0, 1]
    #[arg(long)]
    pub interrupt: Option<f64>,
    /// mcts only: stop each decision's search after this many milliseconds (or its
    /// usual iterations, if sooner); decisions then depend on the machine's speed
    #[arg(long)]
    pub decision_ms: Option<f64>,
    /// Learn durations, moves, repairs and interruption rates from the events, report
    /// changes of behaviour, and re-plan the scheduler on what was learned
    #[arg(long)]
    pub learn: bool,
    /// With --learn: re-plan every N applied events (default: at each cycle boundary)
    #[arg(long, value_name = "N", requires = "learn", value_parser = crate::common::at_least_one)]
    pub learn_every: Option<u64>,
    /// With --learn: a re-plan that takes longer is dropped (the old scheduler stays)
    #[arg(long, value_name = "DURATION", default_value = "1s", value_parser = cellc::pipeline::parse_duration)]
    pub replan_budget: std::time::Duration,
}

/// `cellc serve FILE`.
pub fn run(a: &Args, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    serve(
        &a.file,
        &ServeOptions {
            listen: a.listen.as_deref(),
            scheduler: &a.scheduler,
            episodes: a.episodes,
            seed: a.seed,
            mode: match a.mode {
                ServeMode::Control => Mode::Control,
                ServeMode::Advise => Mode::Advise,
            },
            journal: a.journal.as_deref(),
            interrupt: a.interrupt,
            decision_ms: a.decision_ms,
            learn: a.learn.then_some(super::learning::LearnOptions {
                every: a.learn_every,
                budget: a.replan_budget,
            }),
        },
        stdout,
        stderr,
    )
}

pub struct ServeOptions<'a> {
    pub listen: Option<&'a str>,
    pub scheduler: &'a str,
    pub episodes: Option<u64>,
    pub seed: u64,
    pub mode: Mode,
    pub journal: Option<&'a Path>,
    pub interrupt: Option<f64>,
    /// mcts: a wall-clock budget per decision (ms); the search stops at the budget or
    /// after its usual iterations, whichever comes first.
    pub decision_ms: Option<f64>,
    /// `--learn`: learn from the events and re-plan on what was learned.
    pub learn: Option<super::learning::LearnOptions>,
}

/// A line longer than this is refused (and the rest of it skipped).
pub const MAX_LINE: usize = 1 << 20;

/// Read the lines that are available together: one line (blocking), then every whole
/// line already buffered. `None` at the end of the input. Lines are returned without
/// their newline; bytes that are not UTF-8 are replaced (and then fail to parse or
/// name nothing known). A line over [`MAX_LINE`] bytes becomes a short placeholder
/// that the core refuses as not JSON.
pub fn read_batch<R: Read>(rd: &mut BufReader<R>) -> std::io::Result<Option<Vec<String>>> {
    let mut batch = Vec::new();
    loop {
        let mut buf = Vec::new();
        let n = rd
            .by_ref()
            .take(MAX_LINE as u64 + 1)
            .read_until(b'\n', &mut buf)?;
        if n == 0 {
            return Ok(if batch.is_empty() { None } else { Some(batch) });
        }
        if buf.len() > MAX_LINE && buf.last() != Some(&b'\n') {
            // Skip the rest of the over-long line.
            let mut rest = Vec::new();
            rd.read_until(b'\n', &mut rest)?;
            batch.push(format!("<a line of more than {MAX_LINE} bytes>"));
        } else {
            while matches!(buf.last(), Some(b'\n' | b'\r')) {
                buf.pop();
            }
            if !buf.is_empty() {
                batch.push(String::from_utf8_lossy(&buf).into_owned());
            }
        }
        if !rd.buffer().contains(&b'\n') {
            if batch.is_empty() {
                continue;
            }
            return Ok(Some(batch));
        }
    }
}

/// The journal file, appended to and synced after every batch.
struct JournalFile {
    file: File,
}

impl JournalFile {
    fn append(&mut self, records: &[Record]) -> std::io::Result<()> {
        if records.is_empty() {
            return Ok(());
        }
        let mut text = String::new();
        for r in records {
            text.push_str(&r.to_line());
            text.push('\n');
        }
        self.file.write_all(text.as_bytes())?;
        self.file.sync_data()
    }
}

fn log(stderr: &mut dyn WriteColor, msg: &str) {
    let _ = writeln!(stderr, "serve: {msg}");
    let _ = stderr.flush();
}

fn serve(
    path: &Path,
    o: &ServeOptions,
    stdout: &mut dyn Write,
    stderr: &mut dyn WriteColor,
) -> i32 {
    let (aut, ev) = match crate::common::prepare(path, o.interrupt, stderr) {
        Ok(x) => x,
        Err(c) => return c,
    };
    // The journal first: a journal of another cell is refused before any training.
    let mut old = None;
    if let Some(p) = o.journal {
        match std::fs::read(p) {
            Ok(bytes) if !bytes.is_empty() => match journal::read(&bytes) {
                Ok(j) => {
                    if let Err(e) = j.check_cell(aut.spec()) {
                        let _ = writeln!(stderr, "error: journal `{}`: {e}", p.display());
                        return 1;
                    }
                    old = Some(j);
                }
                Err(e) => {
                    let _ = writeln!(stderr, "error: journal `{}`: {e}", p.display());
                    return 1;
                }
            },
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return usage_error(stderr, &format!("cannot read `{}`: {e}", p.display())),
        }
    }
    if let Some(ms) = o.decision_ms {
        if o.scheduler != "mcts" {
            return usage_error(stderr, "--decision-ms is for --scheduler mcts");
        }
        if !(ms > 0.0 && ms.is_finite()) {
            return usage_error(stderr, &format!("--decision-ms must be positive, not {ms}"));
        }
    }
    // The port before the training: a port in use is said at once, not after it.
    let listener = match o.listen {
        None => None,
        Some(addr) => match TcpListener::bind(addr) {
            Ok(l) => Some((addr, l)),
            Err(e) => return usage_error(stderr, &format!("cannot listen on {addr}: {e}")),
        },
    };
    let t0 = Instant::now();
    let mut built = match cellc::api::schedulers::build(
        o.scheduler,
        &aut,
        &ev,
        o.episodes,
        o.seed,
        &crate::progress::Terminal,
    ) {
        Ok(b) => b,
        Err(e) => return usage_error(stderr, &e),
    };
    if let Some(ms) = o.decision_ms {
        built.sched = Box::new(Mcts::new(
            ev.clone(),
            MctsConfig {
                seed: o.seed,
                time: Some(Duration::from_secs_f64(ms / 1000.0)),
                ..Default::default()
            },
        ));
    }
    log(
        stderr,
        &format!(
            "cell `{}`: scheduler {} ready in {:.3} s (training {:.3} s), {} mode",
            aut.spec().name,
            o.scheduler,
            t0.elapsed().as_secs_f64(),
            built.train_s,
            o.mode.name()
        ),
    );
    let cfg = Config {
        mode: o.mode,
        seed: o.seed,
    };
    let exec = match &old {
        Some(j) => match Executor::resume(aut.clone(), ev.clone(), built.sched, cfg, j) {
            Ok(x) => {
                log(
                    stderr,
                    &format!(
                        "resumed from the journal: {} records, {} cycles done, time {}{}",
                        j.records.len(),
                        x.cycles(),
                        x.now(),
                        match j.cut_off {
                            Some(n) => format!(" (a cut-off last line of {n} bytes ignored)"),
                            None => String::new(),
                        }
                    ),
                );
                x
            }
            Err(e) => {
                let _ = writeln!(
                    stderr,
                    "error: journal `{}`: {e}",
                    o.journal
                        .map(|p| p.display().to_string())
                        .unwrap_or_default()
                );
                return 1;
            }
        },
        None => Executor::new(aut.clone(), ev.clone(), built.sched, cfg),
    };
    let journal = match o.journal {
        None => None,
        Some(p) => match open_journal(p, &exec, old.as_ref()) {
            Ok(f) => Some(f),
            Err(e) => {
                return usage_error(stderr, &format!("cannot write `{}`: {e}", p.display()));
            }
        },
    };
    let live = o.learn.clone().map(|l| {
        log(
            stderr,
            &format!(
                "learning from the events; re-planning {} within {:.3} s",
                match l.every {
                    Some(n) => format!("every {n} events"),
                    None => "at each cycle boundary".into(),
                },
                l.budget.as_secs_f64()
            ),
        );
        let mut live = super::learning::Live::new(aut.spec(), l, o.scheduler, o.episodes, o.seed);
        live.decision_ms = o.decision_ms;
        if let Some(j) = &old {
            // A resumed executor learns from what its journal already holds.
            // Of the cell in effect: after the last change of robots or tasks.
            let skipped = live.prime(&j.records[j.current_start()..]);
            log(
                stderr,
                &format!(
                    "learned from the {} records of the journal{}",
                    j.records.len(),
                    if skipped > 0 {
                        format!(" ({skipped} not followed)")
                    } else {
                        String::new()
                    }
                ),
            );
        }
        live
    });
    let reload = ReloadCtx {
        path: path.to_path_buf(),
        scheduler: o.scheduler.to_string(),
        episodes: o.episodes,
        seed: o.seed,
        interrupt: o.interrupt,
        learn: o.learn.clone(),
    };
    let mut server = Server {
        exec,
        journal,
        live,
        reload,
        compile_tx: None,
        reloads_started: 0,
    };
    match listener {
        None => server.stdio(stdout, stderr),
        Some((addr, listener)) => server.tcp(addr, listener, stderr),
    }
}

/// Open the journal for appending: a new file gets the header; a resumed one is cut
/// back to its last whole line.
fn open_journal(
    p: &Path,
    exec: &Executor,
    old: Option<&journal::Journal>,
) -> std::io::Result<JournalFile> {
    match old {
        Some(j) => {
            let file = std::fs::OpenOptions::new().append(true).open(p)?;
            if j.cut_off.is_some() {
                file.set_len(j.valid_len as u64)?;
                file.sync_data()?;
            }
            Ok(JournalFile { file })
        }
        None => {
            let mut file = File::create(p)?;
            file.write_all((exec.header().to_line() + "\n").as_bytes())?;
            file.sync_all()?;
            Ok(JournalFile { file })
        }
    }
}

struct Server {
    exec: Executor,
    journal: Option<JournalFile>,
    live: Option<super::learning::Live>,
    reload: ReloadCtx,
    /// Over TCP: reloads are compiled on a thread of their own, and the result comes
    /// back on this channel (the executor answers the cell meanwhile).
    compile_tx: Option<mpsc::Sender<Msg>>,
    /// The number of the last reload started off the thread: only its result applies.
    reloads_started: u64,
}

/// What a reload needs: the cell file, read again, and how its scheduler is built.
#[derive(Clone)]
struct ReloadCtx {
    path: std::path::PathBuf,
    scheduler: String,
    episodes: Option<u64>,
    seed: u64,
    interrupt: Option<f64>,
    learn: Option<super::learning::LearnOptions>,
}

/// A reload's file compiled and checked, and its scheduler built.
struct Compiled {
    aut: Arc<cell_runtime::model::automaton::Automaton>,
    ev: Arc<cell_runtime::sched::Evaluator>,
    sched: Box<dyn cellc::api::schedulers::Deployable>,
    /// The digest of the file's text ([`cellc::pipeline::source_digest`]).
    digest: String,
}

/// Read and compile the cell file of `c` and build its scheduler: the part of a reload
/// that may take seconds (geometry, training), done off the executor's thread over
/// TCP. `Err`: why the file cannot replace the running cell.
fn compile_reload(c: &ReloadCtx) -> Result<Compiled, String> {
    let mut diag = codespan_reporting::term::termcolor::NoColor::new(Vec::new());
    let mut digest = String::new();
    let compiled = crate::common::compile_spec(&c.path, c.interrupt, &mut diag)
        .map_err(|_| ())
        .and_then(|(sources, _, spec)| {
            digest = cellc::pipeline::source_digest(&sources);
            crate::common::runnable_automaton(&spec, c.interrupt, &mut diag).map_err(|_| ())
        });
    let text = String::from_utf8_lossy(diag.get_ref()).trim().to_string();
    let aut = match compiled {
        Ok(a) => Arc::new(a),
        Err(()) => {
            return Err(format!(
                "`{}` does not check clean:\n{text}",
                c.path.display()
            ));
        }
    };
    let ev = Arc::new(cell_runtime::sched::Evaluator::new(&aut));
    let built = cellc::api::schedulers::build(
        &c.scheduler,
        &aut,
        &ev,
        c.episodes,
        c.seed,
        &crate::progress::Terminal,
    )?;
    Ok(Compiled {
        aut,
        ev,
        sched: built.sched,
        digest,
    })
}

/// A `{"type":"reload"}` line (the cell file is read again).
fn is_reload(line: &str) -> bool {
    serde_json::from_str::<serde_json::Value>(line)
        .ok()
        .is_some_and(|v| v.get("type").and_then(serde_json::Value::as_str) == Some("reload"))
}

/// What the reader threads tell the executor's thread.
enum Msg {
    Open(u64, TcpStream),
    Lines(u64, Vec<String>),
    Closed(u64),
    /// SIGHUP: read the cell file again.
    Reload,
    /// A reload compiled off this thread: its number, the connection that asked for it
    /// and its line (none for SIGHUP), and the result.
    Compiled(u64, Option<(u64, String)>, Box<Result<Compiled, String>>),
}

struct Conn {
    stream: TcpStream,
    session: Session,
}

impl Server {
    /// Handle one batch: the core, then the journal on disk, then the log. The
    /// messages are returned for sending. `Err`: the journal cannot be written.
    fn batch(
        &mut self,
        session: &mut Session,
        conn: Option<u64>,
        lines: &[String],
        stderr: &mut dyn WriteColor,
    ) -> Result<Vec<Out>, i32> {
        let mut replies = Vec::new();
        let mut refs: Vec<&str> = Vec::new();
        for l in lines {
            if is_reload(l) && session.role.is_some() && self.compile_tx.is_some() {
                self.start_reload(conn.map(|c| (c, l.clone())));
            } else if is_reload(l) && session.role.is_some() {
                match self.reload_file(stderr) {
                    Ok(announced) => {
                        replies.extend(announced);
                        replies.push(Out::Reply(
                            cell_runtime::control::executor::protocol::Outgoing::Ack {
                                of: "reload".into(),
                                robot: None,
                                duplicate: false,
                            },
                        ));
                    }
                    Err(message) => replies.push(Out::Reply(
                        cell_runtime::control::executor::protocol::Outgoing::Error {
                            message,
                            input: l.clone(),
                        },
                    )),
                }
            } else {
                refs.push(l);
            }
        }
        let mut out = if refs.is_empty() {
            Vec::new()
        } else {
            self.exec.handle_batch(session, &refs)
        };
        out.splice(0..0, replies);
        let recs = self.exec.take_journal();
        if let Some(j) = &mut self.journal {
            if let Err(e) = j.append(&recs) {
                let _ = writeln!(stderr, "error: cannot write the journal: {e}");
                return Err(2);
            }
        }
        if let Some(live) = &mut self.live {
            let (lines, msgs) = live.observe(&mut self.exec, &recs);
            for l in lines {
                log(stderr, &l);
            }
            out.extend(msgs);
        }
        for l in self.exec.take_log() {
            log(stderr, &l);
        }
        for o in &out {
            if let Out::Cell(cell_runtime::control::executor::protocol::Outgoing::Cycle {
                cycle,
                time_s,
            }) = o
            {
                log(stderr, &format!("cycle {cycle}: {time_s:.3} s"));
            }
        }
        Ok(out)
    }

    /// Compile the cell file on a thread of its own; the result comes back as
    /// [`Msg::Compiled`] (TCP only).
    fn start_reload(&mut self, from: Option<(u64, String)>) {
        let Some(tx) = self.compile_tx.clone() else {
            return;
        };
        self.reloads_started += 1;
        let n = self.reloads_started;
        let ctx = self.reload.clone();
        std::thread::spawn(move || {
            let r = compile_reload(&ctx);
            let _ = tx.send(Msg::Compiled(n, from, Box::new(r)));
        });
    }

    /// A reload compiled off the thread: applied (unless a later one was started
    /// meanwhile), the journal written, and the messages for the cell and the
    /// observers returned, with the answer to the connection that asked.
    fn finish_reload(
        &mut self,
        n: u64,
        from: &Option<(u64, String)>,
        compiled: Result<Compiled, String>,
        stderr: &mut dyn WriteColor,
    ) -> Result<Vec<Out>, i32> {
        use cell_runtime::control::executor::protocol::Outgoing;
        let r = if n == self.reloads_started {
            self.apply_reload(compiled, stderr)
        } else {
            log(
                stderr,
                "reload superseded by a later one before it was compiled",
            );
            Err("reload superseded by a later one before it was compiled".into())
        };
        let mut out = match &r {
            Ok(o) => o.clone(),
            Err(_) => Vec::new(),
        };
        if let Some((_, input)) = from {
            out.push(Out::Reply(match r {
                Ok(_) => Outgoing::Ack {
                    of: "reload".into(),
                    robot: None,
                    duplicate: false,
                },
                Err(message) => Outgoing::Error {
                    message,
                    input: input.clone(),
                },
            }));
        }
        let recs = self.exec.take_journal();
        if let Some(j) = &mut self.journal {
            if let Err(e) = j.append(&recs) {
                let _ = writeln!(stderr, "error: cannot write the journal: {e}");
                return Err(2);
            }
        }
        Ok(out)
    }

    /// SIGHUP: [`Server::reload_file`], then the journal written as after a batch.
    /// The messages to send to the cell and the observers are returned.
    fn reload_signal(&mut self, stderr: &mut dyn WriteColor) -> Result<Vec<Out>, i32> {
        log(stderr, "SIGHUP: reading the cell file again");
        let out = self.reload_file(stderr).unwrap_or_default();
        let recs = self.exec.take_journal();
        if let Some(j) = &mut self.journal {
            if let Err(e) = j.append(&recs) {
                let _ = writeln!(stderr, "error: cannot write the journal: {e}");
                return Err(2);
            }
        }
        Ok(out)
    }

    /// Read the cell file again and hand it to the executor (`reload` message,
    /// SIGHUP). Refused with the diagnostics when it does not check clean, does not
    /// run, or does not map onto the running cell; the running cell is then unchanged.
    /// Accepted, the `reloaded` (and `switched`) messages for the cell and the
    /// observers are returned; their journal records wait in the executor.
    fn reload_file(&mut self, stderr: &mut dyn WriteColor) -> Result<Vec<Out>, String> {
        let compiled = compile_reload(&self.reload);
        self.apply_reload(compiled, stderr)
    }

    /// Hand a compiled reload (or why it failed) to the executor; see
    /// [`Server::reload_file`].
    fn apply_reload(
        &mut self,
        compiled: Result<Compiled, String>,
        stderr: &mut dyn WriteColor,
    ) -> Result<Vec<Out>, String> {
        let refuse = |why: String, stderr: &mut dyn WriteColor| {
            log(
                stderr,
                &format!("reload refused, the old cell keeps running: {why}"),
            );
            Err(format!("reload refused: {why}"))
        };
        let Compiled {
            aut,
            ev,
            sched,
            digest,
        } = match compiled {
            Ok(c) => c,
            Err(why) => return refuse(why, stderr),
        };
        let c = &self.reload;
        let same = aut.spec().structure_digest() == self.exec.automaton().spec().structure_digest();
        let spec = aut.spec().clone();
        match self.exec.reload(aut, ev, sched, &digest) {
            Ok(when) => {
                let what = match when {
                    cell_runtime::control::executor::ReloadWhen::Now => {
                        "in effect from the next command"
                    }
                    cell_runtime::control::executor::ReloadWhen::AfterConflicts => {
                        "waiting for current motions that conflict under the new relation"
                    }
                    cell_runtime::control::executor::ReloadWhen::NextCycle => {
                        "in effect from the next cycle"
                    }
                };
                log(
                    stderr,
                    &format!("reload of `{}` accepted: {what}", c.path.display()),
                );
                if let (Some(l), false) = (&c.learn, same) {
                    self.live = Some(super::learning::Live::new(
                        &spec,
                        l.clone(),
                        &c.scheduler,
                        c.episodes,
                        c.seed,
                    ));
                }
                for l in self.exec.take_log() {
                    log(stderr, &l);
                }
                Ok(self
                    .exec
                    .take_announced()
                    .into_iter()
                    .map(Out::Cell)
                    .collect())
            }
            Err(e) => refuse(e, stderr),
        }
    }

    fn stdio(&mut self, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
        log(
            stderr,
            "speaking the cell protocol on standard input and output",
        );
        let stdin = std::io::stdin();
        let mut rd = BufReader::new(stdin.lock());
        let mut session = Session::default();
        #[cfg(unix)]
        let hup = {
            let flag = Arc::new(std::sync::atomic::AtomicBool::new(false));
            if let Err(e) = signal_hook::flag::register(signal_hook::consts::SIGHUP, flag.clone()) {
                log(stderr, &format!("SIGHUP will not reload: {e}"));
            }
            flag
        };
        loop {
            #[cfg(unix)]
            if hup.swap(false, std::sync::atomic::Ordering::SeqCst) {
                match self.reload_signal(stderr) {
                    Ok(out) => {
                        for o in &out {
                            let _ = writeln!(stdout, "{}", o.msg().to_line());
                        }
                        let _ = stdout.flush();
                    }
                    Err(c) => return c,
                }
            }
            let lines = match read_batch(&mut rd) {
                Ok(Some(l)) => l,
                Ok(None) => break,
                Err(e) => {
                    log(stderr, &format!("standard input: {e}"));
                    break;
                }
            };
            let out = match self.batch(&mut session, None, &lines, stderr) {
                Ok(o) => o,
                Err(c) => return c,
            };
            for o in &out {
                let _ = writeln!(stdout, "{}", o.msg().to_line());
            }
            let _ = stdout.flush();
            if session.close {
                // `bye`, or a refused hello: this connection is over.
                return if session.role.is_some() { 0 } else { 1 };
            }
        }
        0
    }

    fn tcp(&mut self, addr: &str, listener: TcpListener, stderr: &mut dyn WriteColor) -> i32 {
        match listener.local_addr() {
            Ok(a) => log(stderr, &format!("listening on {a}")),
            Err(_) => log(stderr, &format!("listening on {addr}")),
        }
        let (tx, rx) = mpsc::channel::<Msg>();
        self.compile_tx = Some(tx.clone());
        #[cfg(unix)]
        {
            let tx = tx.clone();
            match signal_hook::iterator::Signals::new([signal_hook::consts::SIGHUP]) {
                Ok(mut signals) => {
                    std::thread::spawn(move || {
                        for _ in signals.forever() {
                            if tx.send(Msg::Reload).is_err() {
                                break;
                            }
                        }
                    });
                }
                Err(e) => log(stderr, &format!("SIGHUP will not reload: {e}")),
            }
        }
        std::thread::spawn(move || accept(listener, tx));
        let mut conns: BTreeMap<u64, Conn> = BTreeMap::new();
        let mut cell: Option<u64> = None;
        for msg in rx {
            match msg {
                Msg::Open(id, stream) => {
                    let _ = stream.set_write_timeout(Some(Duration::from_secs(10)));
                    let _ = stream.set_nodelay(true);
                    conns.insert(
                        id,
                        Conn {
                            stream,
                            session: Session::default(),
                        },
                    );
                }
                Msg::Reload => {
                    log(stderr, "SIGHUP: reading the cell file again");
                    self.start_reload(None);
                }
                Msg::Compiled(n, from, compiled) => {
                    let out = match self.finish_reload(n, &from, *compiled, stderr) {
                        Ok(o) => o,
                        Err(c) => return c,
                    };
                    let from = from.map(|(c, _)| c);
                    for k in send(&mut conns, cell, from, &out) {
                        if let Some(c) = conns.remove(&k) {
                            let _ = c.stream.shutdown(Shutdown::Both);
                            if cell == Some(k) {
                                cell = None;
                                log(stderr, "the cell left; state kept for a reconnection");
                            }
                        }
                    }
                }
                Msg::Closed(id) => {
                    if conns.remove(&id).is_some() && cell == Some(id) {
                        cell = None;
                        log(
                            stderr,
                            "the cell disconnected; state kept for a reconnection",
                        );
                    }
                }
                Msg::Lines(id, lines) => {
                    let Some(conn) = conns.get_mut(&id) else {
                        continue;
                    };
                    let mut session = std::mem::take(&mut conn.session);
                    session.other_cell = cell.is_some_and(|c| c != id);
                    let was = session.role;
                    let out = match self.batch(&mut session, Some(id), &lines, stderr) {
                        Ok(o) => o,
                        Err(c) => return c,
                    };
                    if session.role == Some(Role::Cell) && was.is_none() {
                        cell = Some(id);
                        log(stderr, &format!("cell connected (connection {id})"));
                    }
                    let close = session.close;
                    if let Some(c) = conns.get_mut(&id) {
                        c.session = session;
                    }
                    let mut dead = send(&mut conns, cell, Some(id), &out);
                    if close {
                        dead.push(id);
                    }
                    for k in dead {
                        if let Some(c) = conns.remove(&k) {
                            let _ = c.stream.shutdown(Shutdown::Both);
                            if cell == Some(k) {
                                cell = None;
                                log(stderr, "the cell left; state kept for a reconnection");
                            }
                        }
                    }
                }
            }
        }
        0
    }
}

/// Write `out` to the connections: replies to `from`, cell messages to the cell and
/// every observer, observer messages to the observers. The connections that could not
/// be written to are returned.
fn send(
    conns: &mut BTreeMap<u64, Conn>,
    cell: Option<u64>,
    from: Option<u64>,
    out: &[Out],
) -> Vec<u64> {
    let mut dead = Vec::new();
    for o in out {
        let line = o.msg().to_line() + "\n";
        let targets: Vec<u64> = match o {
            Out::Reply(_) => from.into_iter().collect(),
            Out::Cell(_) => conns
                .iter()
                .filter(|(k, c)| Some(**k) == cell || c.session.role == Some(Role::Observer))
                .map(|(k, _)| *k)
                .collect(),
            Out::Observers(_) => conns
                .iter()
                .filter(|(_, c)| c.session.role == Some(Role::Observer))
                .map(|(k, _)| *k)
                .collect(),
        };
        for k in targets {
            if let Some(c) = conns.get_mut(&k) {
                if c.stream.write_all(line.as_bytes()).is_err() {
                    dead.push(k);
                }
            }
        }
    }
    dead
}

fn accept(listener: TcpListener, tx: mpsc::Sender<Msg>) {
    let mut next = 0u64;
    for stream in listener.incoming() {
        let Ok(stream) = stream else { continue };
        next += 1;
        let id = next;
        let Ok(writer) = stream.try_clone() else {
            continue;
        };
        if tx.send(Msg::Open(id, writer)).is_err() {
            return;
        }
        let tx = tx.clone();
        std::thread::spawn(move || {
            let mut rd = BufReader::new(stream);
            while let Ok(Some(lines)) = read_batch(&mut rd) {
                if tx.send(Msg::Lines(id, lines)).is_err() {
                    return;
                }
            }
            let _ = tx.send(Msg::Closed(id));
        });
    }
}
