//! The connections of `cellc serve --listen`, bounded: how many may be open, how long
//! one may take to say hello, and how far an observer may fall behind. Each TCP
//! connection has a reading thread (lines to the executor's thread, the cell's on a
//! channel of their own that is always served first) and a writing thread fed by a
//! bounded queue, so that the executor's thread never waits for a client: an observer
//! whose queue is full, or whose socket has not taken a line for [`STALL`], is cut off
//! with an `error` line and the cell runs on.

use std::io::{BufReader, Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crossbeam_channel::Sender;

use super::lines::read_batch;
use super::reload::Compiled;

/// A connection that has not said hello within this is closed.
pub(crate) const HELLO_TIMEOUT: Duration = Duration::from_secs(5);
/// The lines that may wait for an observer or operator.
pub(crate) const OBSERVER_QUEUE: usize = 1024;
/// The lines that may wait for the cell.
pub(crate) const CELL_QUEUE: usize = 1 << 16;
/// An observer whose socket has not taken a line for this long is cut off.
pub(crate) const STALL: Duration = Duration::from_secs(10);
/// A write the client does not take within this fails (and the connection ends).
const WRITE_TIMEOUT: Duration = Duration::from_secs(60);

/// What the connections' threads (and the reloads, and SIGHUP) tell the executor's.
pub(crate) enum Msg {
    /// A connection opened.
    Open(u64, Peer),
    Lines(u64, Vec<String>),
    Closed(u64),
    /// No hello came within [`HELLO_TIMEOUT`].
    Expired(u64),
    /// SIGHUP: read the cell file again.
    Reload,
    /// A reload compiled off the executor's thread: its number, the connection that
    /// asked for it and its line (none for SIGHUP), and the result.
    Compiled(u64, Option<(u64, String)>, Box<Result<Compiled, String>>),
}

/// The executor's two inboxes: the cell's lines, and everything else.
#[derive(Clone)]
pub(crate) struct Inbox {
    pub(crate) cell: Sender<Msg>,
    pub(crate) main: Sender<Msg>,
}

/// Shared by a connection's threads and the executor's.
#[derive(Default)]
pub(crate) struct Flags {
    /// The hello was accepted as the cell's: lines go to the cell's inbox.
    pub(crate) cell: AtomicBool,
    /// A hello was accepted.
    pub(crate) welcomed: AtomicBool,
    /// Milliseconds since [`Flags::epoch`] at which the write under way began (0: no
    /// write under way).
    busy_since: AtomicU64,
    epoch: std::sync::OnceLock<Instant>,
    /// Lines queued and not yet taken by the writer.
    queued: AtomicUsize,
    /// Why the connection was cut off.
    kicked: Mutex<Option<String>>,
}

impl Flags {
    fn now_ms(&self) -> u64 {
        self.epoch.get_or_init(Instant::now).elapsed().as_millis() as u64 + 1
    }

    fn kicked(&self) -> Option<String> {
        self.kicked
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// The reader of the queue took a line.
    pub(crate) fn taken(&self) {
        self.queued.fetch_sub(1, Ordering::Relaxed);
    }

    fn kick(&self, why: String) {
        let mut k = self.kicked.lock().unwrap_or_else(|e| e.into_inner());
        if k.is_none() {
            *k = Some(why);
        }
    }
}

/// A connection as the executor's thread sees it when it opens.
pub(crate) struct Peer {
    pub(crate) outbox: Outbox,
    /// Its address and number, in the journal's and the log's words.
    pub(crate) label: String,
    /// Welcomed as an observer without a hello (the web view's own feed).
    pub(crate) observe: bool,
}

/// The executor's end of a connection's outgoing queue.
pub(crate) struct Outbox {
    tx: Option<SyncSender<Arc<str>>>,
    pub(crate) flags: Arc<Flags>,
}

impl Outbox {
    /// A queue of `cap` lines; the receiving end is the writer's (or a [`super::hub::Link`]'s).
    pub(crate) fn new(cap: usize) -> (Outbox, Receiver<Arc<str>>) {
        let (tx, rx) = sync_channel(cap);
        (
            Outbox {
                tx: Some(tx),
                flags: Arc::new(Flags::default()),
            },
            rx,
        )
    }

    /// Queue a line. `false`: the connection is gone or was cut off now (its queue
    /// is full, or its socket has not taken a line for [`STALL`]); the caller drops it.
    pub(crate) fn push(&mut self, line: &Arc<str>) -> bool {
        let Some(tx) = &self.tx else { return false };
        let cell = self.flags.cell.load(Ordering::Relaxed);
        let since = self.flags.busy_since.load(Ordering::Relaxed);
        if !cell
            && since != 0
            && self.flags.now_ms().saturating_sub(since) > STALL.as_millis() as u64
        {
            self.kick(format!(
                "this connection took no data for {} s: cut off (the cell does not wait for \
                 observers)",
                STALL.as_secs()
            ));
            return false;
        }
        let n = if cell { CELL_QUEUE } else { OBSERVER_QUEUE };
        let full = self.flags.queued.load(Ordering::Relaxed) >= n;
        match tx.try_send(line.clone()) {
            Ok(()) if !full => {
                self.flags.queued.fetch_add(1, Ordering::Relaxed);
                true
            }
            Ok(()) | Err(TrySendError::Full(_)) => {
                self.kick(format!(
                    "this connection fell behind by more than {n} messages: cut off (the cell \
                     does not wait for observers)"
                ));
                false
            }
            Err(TrySendError::Disconnected(_)) => {
                self.tx = None;
                false
            }
        }
    }

    /// Cut the connection off: the writer sends `why` as an `error` line and closes.
    pub(crate) fn kick(&mut self, why: String) {
        self.flags.kick(why);
        self.tx = None;
    }

    /// Close the connection once what is queued is written.
    pub(crate) fn close(&mut self) {
        self.tx = None;
    }
}

/// A place among the open connections, given back when dropped.
pub(crate) struct Slot(Arc<AtomicUsize>);

impl Drop for Slot {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

/// The count of open connections (TCP and in-process), and the connections' numbers.
#[derive(Clone, Default)]
pub(crate) struct Places {
    open: Arc<AtomicUsize>,
    ids: Arc<AtomicU64>,
    /// A cell connection is welcomed now (set by the executor's thread).
    cell: Arc<AtomicBool>,
    pub(crate) max: usize,
}

impl Places {
    pub(crate) fn new(max: usize) -> Places {
        Places {
            max,
            ..Default::default()
        }
    }

    /// A place and a number, or `None` when [`Places::max`] connections are open.
    pub(crate) fn take(&self) -> Option<(Slot, u64)> {
        let n = self.open.fetch_add(1, Ordering::SeqCst);
        let slot = Slot(self.open.clone());
        if n >= self.max {
            return None;
        }
        Some((slot, self.ids.fetch_add(1, Ordering::SeqCst) + 1))
    }

    /// Whether a cell connection is welcomed now.
    pub(crate) fn cell_connected(&self) -> bool {
        self.cell.load(Ordering::SeqCst)
    }

    pub(crate) fn set_cell_connected(&self, yes: bool) {
        self.cell.store(yes, Ordering::SeqCst);
    }

    /// The connections open now (TCP and in-process).
    pub(crate) fn open(&self) -> usize {
        self.open.load(Ordering::SeqCst).min(self.max)
    }
}

/// Accept connections until the executor is gone. Past the maximum, a connection gets
/// an `error` line at once and is closed (a TLS one is closed: no session yet).
pub(crate) fn accept(
    listener: TcpListener,
    tls: Option<Arc<rustls::ServerConfig>>,
    inbox: Inbox,
    places: Places,
) {
    for stream in listener.incoming() {
        let Ok(stream) = stream else { continue };
        let Some((slot, id)) = places.take() else {
            refuse(stream, tls.is_some(), places.max);
            continue;
        };
        let inbox = inbox.clone();
        let tls = tls.clone();
        std::thread::spawn(move || serve_stream(id, stream, tls, inbox, Arc::new(slot)));
    }
}

fn refuse(stream: TcpStream, tls: bool, max: usize) {
    if !tls {
        let _ = stream.set_write_timeout(Some(Duration::from_secs(1)));
        let line = cell_runtime::control::executor::protocol::Outgoing::Error {
            message: format!("too many connections (at most {max}); try again later"),
            input: String::new(),
        }
        .to_line();
        let _ = (&stream).write_all((line + "\n").as_bytes());
    }
    let _ = stream.shutdown(Shutdown::Both);
}

/// One TCP connection: its writer on a thread of its own, its reader here.
fn serve_stream(
    id: u64,
    stream: TcpStream,
    tls: Option<Arc<rustls::ServerConfig>>,
    inbox: Inbox,
    slot: Arc<Slot>,
) {
    let _ = stream.set_nodelay(true);
    let _ = stream.set_write_timeout(Some(WRITE_TIMEOUT));
    let label = match stream.peer_addr() {
        Ok(a) => format!("{a} (connection {id})"),
        Err(_) => format!("connection {id}"),
    };
    let Ok(sock) = stream.try_clone() else { return };
    type Halves = (Box<dyn Read + Send>, Box<dyn Write + Send>);
    let halves: std::io::Result<Halves> = match tls {
        None => stream.try_clone().map(|r| {
            (
                Box::new(r) as Box<dyn Read + Send>,
                Box::new(stream) as Box<dyn Write + Send>,
            )
        }),
        Some(cfg) => crate::net::tls::accept(stream, cfg).map(|(r, w)| {
            (
                Box::new(r) as Box<dyn Read + Send>,
                Box::new(w) as Box<dyn Write + Send>,
            )
        }),
    };
    let Ok((reader, writer)) = halves else { return };
    let (outbox, rx) = Outbox::new(OBSERVER_QUEUE.max(CELL_QUEUE));
    let flags = outbox.flags.clone();
    if inbox
        .main
        .send(Msg::Open(
            id,
            Peer {
                outbox,
                label,
                observe: false,
            },
        ))
        .is_err()
    {
        return;
    }
    {
        let flags = flags.clone();
        let sock = sock.try_clone();
        let slot = slot.clone();
        std::thread::spawn(move || {
            write_loop(writer, rx, &flags);
            if let Ok(s) = sock {
                let _ = s.shutdown(Shutdown::Both);
            }
            drop(slot);
        });
    }
    read_loop(id, reader, &sock, &flags, &inbox);
    let _ = inbox.main.send(Msg::Closed(id));
}

fn read_loop(
    id: u64,
    reader: Box<dyn Read + Send>,
    sock: &TcpStream,
    flags: &Flags,
    inbox: &Inbox,
) {
    let opened = Instant::now();
    let mut rd = BufReader::new(reader);
    let mut timed = true;
    loop {
        let welcomed = flags.welcomed.load(Ordering::SeqCst);
        if !welcomed {
            let left = HELLO_TIMEOUT.saturating_sub(opened.elapsed());
            if left.is_zero() {
                let _ = inbox.main.send(Msg::Expired(id));
                return;
            }
            let _ = sock.set_read_timeout(Some(left));
        } else if timed {
            let _ = sock.set_read_timeout(None);
            timed = false;
        }
        match read_batch(&mut rd) {
            Ok(Some(lines)) => {
                let to = if flags.cell.load(Ordering::SeqCst) {
                    &inbox.cell
                } else {
                    &inbox.main
                };
                if to.send(Msg::Lines(id, lines)).is_err() {
                    return;
                }
            }
            Ok(None) => return,
            Err(e)
                if !welcomed
                    && matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
            {
                // The hello's time ran out, or the hello came and was answered while
                // this thread waited: look again.
            }
            Err(_) => return,
        }
    }
}

/// Write the queued lines until the executor closes the queue; then, if the
/// connection was cut off, say why.
fn write_loop(mut w: Box<dyn Write + Send>, rx: Receiver<Arc<str>>, flags: &Flags) {
    let put = |w: &mut Box<dyn Write + Send>, line: &str| -> bool {
        flags.busy_since.store(flags.now_ms(), Ordering::Relaxed);
        let ok = w
            .write_all(line.as_bytes())
            .and_then(|_| w.write_all(b"\n"))
            .and_then(|_| w.flush());
        flags.busy_since.store(0, Ordering::Relaxed);
        ok.is_ok()
    };
    while let Ok(line) = rx.recv() {
        flags.taken();
        if flags.kicked().is_some() || !put(&mut w, &line) {
            break;
        }
    }
    if let Some(why) = flags.kicked() {
        let line = cell_runtime::control::executor::protocol::Outgoing::Error {
            message: why,
            input: String::new(),
        }
        .to_line();
        put(&mut w, &line);
    }
}
