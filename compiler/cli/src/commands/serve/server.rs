//! The executor behind its transports: every batch through the core, the journal,
//! the learner and reloads, on standard input and output or over TCP (a thread per
//! connection feeding the one thread that owns the executor and writes every reply).

use std::collections::BTreeMap;
use std::io::{BufReader, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::sync::{Arc, mpsc};
use std::time::Duration;

use cell_runtime::control::executor::journal::Record;
use cell_runtime::control::executor::protocol::Role;
use cell_runtime::control::executor::{Executor, Out, Session};
use codespan_reporting::term::termcolor::WriteColor;

use super::journal_file::JournalFile;
use super::lines::{log, read_batch};
use super::reload::{Compiled, ReloadCtx, compile_reload, is_reload};

pub(crate) struct Server {
    exec: Executor,
    journal: Option<JournalFile>,
    live: Option<crate::commands::learning::Live>,
    reload: ReloadCtx,
    /// Over TCP: reloads are compiled on a thread of their own, and the result comes
    /// back on this channel (the executor answers the cell meanwhile).
    compile_tx: Option<mpsc::Sender<Msg>>,
    /// The number of the last reload started off the thread: only its result applies.
    reloads_started: u64,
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
    /// The executor with its journal, learner and what its reloads need.
    pub(crate) fn new(
        exec: Executor,
        journal: Option<JournalFile>,
        live: Option<crate::commands::learning::Live>,
        reload: ReloadCtx,
    ) -> Server {
        Server {
            exec,
            journal,
            live,
            reload,
            compile_tx: None,
            reloads_started: 0,
        }
    }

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
        let recs = self.write_journal(stderr)?;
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
        self.write_journal(stderr)?;
        Ok(out)
    }

    /// The executor's new journal records, appended and synced to the journal file
    /// before any message they go with is sent; exit code 2 when it cannot be written.
    fn write_journal(&mut self, stderr: &mut dyn WriteColor) -> Result<Vec<Record>, i32> {
        let recs = self.exec.take_journal();
        if let Some(j) = &mut self.journal
            && let Err(e) = j.append(&recs)
        {
            let _ = writeln!(stderr, "error: cannot write the journal: {e}");
            return Err(2);
        }
        Ok(recs)
    }

    /// SIGHUP: [`Server::reload_file`], then the journal written as after a batch.
    /// The messages to send to the cell and the observers are returned.
    fn reload_signal(&mut self, stderr: &mut dyn WriteColor) -> Result<Vec<Out>, i32> {
        log(stderr, "SIGHUP: reading the cell file again");
        let out = self.reload_file(stderr).unwrap_or_default();
        self.write_journal(stderr)?;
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
                    self.live = Some(crate::commands::learning::Live::new(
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

    pub(crate) fn stdio(&mut self, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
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

    pub(crate) fn tcp(
        &mut self,
        addr: &str,
        listener: TcpListener,
        stderr: &mut dyn WriteColor,
    ) -> i32 {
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
