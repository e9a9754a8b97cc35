//! The executor behind its transports: every batch through the core, the journal,
//! the learner and reloads, on standard input and output or over TCP (a thread per
//! connection feeding the one thread that owns the executor and writes every reply).

use std::collections::BTreeMap;
use std::io::{BufReader, Write};
use std::net::TcpListener;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use cell_runtime::control::executor::journal::Record;
use cell_runtime::control::executor::protocol::{Outgoing, Role};
use cell_runtime::control::executor::{Executor, Out, Session};
use codespan_reporting::term::termcolor::WriteColor;
use crossbeam_channel::{Receiver, Sender, unbounded};

use super::auth::{Admit, Tokens, admit};
use super::conn::{HELLO_TIMEOUT, Inbox, Msg, Outbox, Places, accept};
use super::hub::Hub;
use super::journal_file::JournalFile;
use super::lines::{log, read_batch};
use super::reload::{Compiled, ReloadCtx, compile_reload, is_reload};

pub(crate) struct Server {
    exec: Executor,
    journal: Option<JournalFile>,
    live: Option<crate::commands::learning::Live>,
    reload: ReloadCtx,
    /// `--auth`: the tokens that admit a hello (none: the role claimed is granted).
    tokens: Option<Tokens>,
    /// Over TCP: reloads are compiled on a thread of their own, and the result comes
    /// back on this channel (the executor answers the cell meanwhile).
    compile_tx: Option<Sender<Msg>>,
    /// The number of the last reload started off the thread: only its result applies.
    reloads_started: u64,
    inbox: Inbox,
    cell_rx: Receiver<Msg>,
    main_rx: Receiver<Msg>,
}

struct Conn {
    outbox: Outbox,
    session: Session,
}

impl Server {
    /// The executor with its journal, learner and what its reloads need.
    pub(crate) fn new(
        exec: Executor,
        journal: Option<JournalFile>,
        live: Option<crate::commands::learning::Live>,
        reload: ReloadCtx,
        tokens: Option<Tokens>,
    ) -> Server {
        let (cell_tx, cell_rx) = unbounded();
        let (main_tx, main_rx) = unbounded();
        Server {
            exec,
            journal,
            live,
            reload,
            tokens,
            compile_tx: None,
            reloads_started: 0,
            inbox: Inbox {
                cell: cell_tx,
                main: main_tx,
            },
            cell_rx,
            main_rx,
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
            if is_reload(l) && session.role.is_some() {
                if let Err(message) = self.exec.permit(session, "reload") {
                    replies.push(Out::Reply(Outgoing::Error {
                        message,
                        input: l.clone(),
                    }));
                    continue;
                }
                self.exec.journal_op(session, "reload");
            }
            if is_reload(l) && session.role.is_some() && self.compile_tx.is_some() {
                self.start_reload(conn.map(|c| (c, l.clone())));
            } else if is_reload(l) && session.role.is_some() {
                match self.reload_file(stderr) {
                    Ok(announced) => {
                        replies.extend(announced);
                        replies.push(Out::Reply(Outgoing::Ack {
                            of: "reload".into(),
                            robot: None,
                            duplicate: false,
                        }));
                    }
                    Err(message) => replies.push(Out::Reply(Outgoing::Error {
                        message,
                        input: l.clone(),
                    })),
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
            if let Out::Cell(Outgoing::Cycle { cycle, time_s }) = o {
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
        let mut session = Session {
            peer: "standard input".into(),
            ..Session::default()
        };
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
            // A token in a hello is never passed on (the core logs what it refuses).
            let lines: Vec<String> = lines
                .into_iter()
                .map(|l| match admit(&l, None) {
                    Admit::Hello(h) if l.contains("\"token\"") => h,
                    _ => l,
                })
                .collect();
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

    /// A handle for in-process connections (the web view's).
    pub(crate) fn hub(&self, places: &Places) -> Hub {
        Hub {
            inbox: self.inbox.clone(),
            places: places.clone(),
        }
    }

    /// Serve TCP connections (and in-process ones from [`Server::hub`]) until the
    /// process ends. The cell's lines are always handled before anyone else's.
    pub(crate) fn tcp(&mut self, addr: &str, listen: Listen, stderr: &mut dyn WriteColor) -> i32 {
        match listen.listener.local_addr() {
            Ok(a) => log(
                stderr,
                &format!(
                    "listening on {a}{}",
                    if listen.tls.is_some() { " (TLS)" } else { "" }
                ),
            ),
            Err(_) => log(stderr, &format!("listening on {addr}")),
        }
        self.compile_tx = Some(self.inbox.main.clone());
        if let Some(live) = &mut self.live {
            // Over TCP there are observers to tell what is learned.
            live.feed = true;
        }
        #[cfg(unix)]
        {
            let tx = self.inbox.main.clone();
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
        {
            let (inbox, places) = (self.inbox.clone(), listen.places.clone());
            let (listener, tls) = (listen.listener, listen.tls);
            std::thread::spawn(move || accept(listener, tls, inbox, places));
        }
        let (cell_rx, main_rx) = (self.cell_rx.clone(), self.main_rx.clone());
        let mut net = Net {
            conns: BTreeMap::new(),
            cell: None,
            max: listen.places.max,
            places: listen.places.clone(),
        };
        loop {
            let msg = match cell_rx.try_recv() {
                Ok(m) => Ok(m),
                Err(_) => crossbeam_channel::select_biased! {
                    recv(cell_rx) -> m => m,
                    recv(main_rx) -> m => m,
                },
            };
            let Ok(msg) = msg else { return 0 };
            if let Err(code) = self.on_msg(msg, &mut net, stderr) {
                return code;
            }
        }
    }

    /// One message from a connection's thread, a reload's or SIGHUP.
    fn on_msg(&mut self, msg: Msg, net: &mut Net, stderr: &mut dyn WriteColor) -> Result<(), i32> {
        match msg {
            Msg::Open(id, peer) => {
                let mut session = Session {
                    peer: peer.label,
                    ..Session::default()
                };
                if peer.observe {
                    session.role = Some(Role::Observer);
                    peer.outbox.flags.welcomed.store(true, Ordering::SeqCst);
                }
                net.conns.insert(
                    id,
                    Conn {
                        outbox: peer.outbox,
                        session,
                    },
                );
            }
            Msg::Reload => {
                log(stderr, "SIGHUP: reading the cell file again");
                self.start_reload(None);
            }
            Msg::Compiled(n, from, compiled) => {
                let out = self.finish_reload(n, &from, *compiled, stderr)?;
                net.send(from.map(|(c, _)| c), &out, stderr);
            }
            Msg::Closed(id) => {
                if net.conns.remove(&id).is_some() && net.cell == Some(id) {
                    net.set_cell(None);
                    log(
                        stderr,
                        "the cell disconnected; state kept for a reconnection",
                    );
                }
            }
            Msg::Expired(id) => {
                if let Some(c) = net.conns.get_mut(&id)
                    && c.session.role.is_none()
                {
                    let why = format!("no hello within {} s", HELLO_TIMEOUT.as_secs());
                    self.exec.journal_refusal(&c.session, "hello", &why);
                    c.outbox.kick(why);
                    net.conns.remove(&id);
                    self.write_journal(stderr)?;
                }
            }
            Msg::Lines(id, lines) => self.on_lines(id, lines, net, stderr)?,
        }
        Ok(())
    }

    /// A batch of lines from connection `id`: its hello admitted (tokens, roles, the
    /// places of observers), then the batch through the core, and the messages sent.
    fn on_lines(
        &mut self,
        id: u64,
        mut lines: Vec<String>,
        net: &mut Net,
        stderr: &mut dyn WriteColor,
    ) -> Result<(), i32> {
        let observers = net.observers();
        let Some(conn) = net.conns.get_mut(&id) else {
            return Ok(());
        };
        let mut session = std::mem::take(&mut conn.session);
        session.other_cell = net.cell.is_some_and(|c| c != id);
        let was = session.role;
        let mut refused = None;
        for l in lines.iter_mut() {
            if !l.contains("hello") {
                continue;
            }
            match admit(
                l,
                if was.is_none() {
                    self.tokens.as_ref()
                } else {
                    None
                },
            ) {
                Admit::NotHello(_) => {}
                Admit::Hello(h) => {
                    let cell = !h.contains("\"role\":\"operator\"")
                        && !h.contains("\"role\":\"observer\"");
                    if was.is_none() && !cell && observers + 1 >= net.max {
                        refused = Some(format!(
                            "too many observers and operators (at most {}: one place is kept \
                             for the cell)",
                            net.max.saturating_sub(1)
                        ));
                    }
                    *l = h;
                }
                Admit::Refused(why) if was.is_none() => refused = Some(why),
                Admit::Refused(_) => {}
            }
            break;
        }
        let out = match refused {
            Some(why) => {
                log(stderr, &format!("hello refused ({}): {why}", session.peer));
                self.exec.journal_refusal(&session, "hello", &why);
                self.write_journal(stderr)?;
                session.close = true;
                vec![Out::Reply(Outgoing::Error {
                    message: format!("hello refused: {why}"),
                    input: String::new(),
                })]
            }
            None => self.batch(&mut session, Some(id), &lines, stderr)?,
        };
        if session.role.is_some() && was.is_none() {
            conn_flags(net, id).welcomed.store(true, Ordering::SeqCst);
            if session.role == Some(Role::Cell) {
                net.set_cell(Some(id));
                conn_flags(net, id).cell.store(true, Ordering::SeqCst);
                log(stderr, &format!("cell connected ({})", session.peer));
            }
        }
        let close = session.close;
        if let Some(c) = net.conns.get_mut(&id) {
            c.session = session;
        }
        net.send(Some(id), &out, stderr);
        if close && let Some(mut c) = net.conns.remove(&id) {
            c.outbox.close();
            if net.cell == Some(id) {
                net.set_cell(None);
                log(stderr, "the cell left; state kept for a reconnection");
            }
        }
        Ok(())
    }
}

fn conn_flags(net: &Net, id: u64) -> Arc<super::conn::Flags> {
    net.conns
        .get(&id)
        .map(|c| c.outbox.flags.clone())
        .unwrap_or_default()
}

/// The listening socket and its limits.
pub(crate) struct Listen {
    pub(crate) listener: TcpListener,
    pub(crate) tls: Option<Arc<rustls::ServerConfig>>,
    pub(crate) places: Places,
}

/// The open connections, as the executor's thread keeps them.
struct Net {
    conns: BTreeMap<u64, Conn>,
    /// The cell connection; change it with [`Net::set_cell`] only.
    cell: Option<u64>,
    max: usize,
    places: Places,
}

impl Net {
    /// The cell connection is `id` from now on (`None`: it left), as the web view's
    /// indicator also says.
    fn set_cell(&mut self, id: Option<u64>) {
        self.cell = id;
        self.places.set_cell_connected(id.is_some());
    }

    /// Observers and operators welcomed.
    fn observers(&self) -> usize {
        self.conns
            .values()
            .filter(|c| matches!(c.session.role, Some(Role::Observer | Role::Operator)))
            .count()
    }

    /// Queue `out`: replies to `from`, cell messages to the cell and every observer
    /// and operator, observer messages to the observers and operators. A connection
    /// that is gone or falls behind is dropped (the cell's state is kept).
    fn send(&mut self, from: Option<u64>, out: &[Out], stderr: &mut dyn WriteColor) {
        let mut dead = Vec::new();
        for o in out {
            let line: Arc<str> = o.msg().to_line().into();
            for (k, c) in self.conns.iter_mut() {
                let to = match o {
                    Out::Reply(_) => from == Some(*k),
                    Out::Cell(_) => Some(*k) == self.cell || watches(c),
                    Out::Observers(_) => watches(c),
                };
                if to && !c.outbox.push(&line) {
                    dead.push(*k);
                }
            }
        }
        dead.sort_unstable();
        dead.dedup();
        for k in dead {
            if let Some(mut c) = self.conns.remove(&k) {
                c.outbox.close();
                log(
                    stderr,
                    &format!("{} dropped: it is gone or fell behind", c.session.peer),
                );
                if self.cell == Some(k) {
                    self.set_cell(None);
                    log(stderr, "the cell left; state kept for a reconnection");
                }
            }
        }
    }
}

fn watches(c: &Conn) -> bool {
    matches!(c.session.role, Some(Role::Observer | Role::Operator))
}
