//! In-process connections to the executor (the web view's): served exactly like TCP
//! connections — the same hello, tokens, roles, permissions, bounded queue and count
//! of places — without a socket. A [`Link`] is one such connection.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::Duration;

use super::conn::{CELL_QUEUE, Inbox, Msg, Outbox, Peer, Places, Slot};

/// Opens in-process connections to the executor.
#[derive(Clone)]
pub(crate) struct Hub {
    pub(crate) inbox: Inbox,
    pub(crate) places: Places,
}

/// One in-process connection. Dropping it closes it.
pub(crate) struct Link {
    id: u64,
    rx: Receiver<Arc<str>>,
    inbox: Inbox,
    flags: Arc<super::conn::Flags>,
    _slot: Slot,
}

impl Hub {
    fn open(&self, peer: &str, observe: bool) -> Option<Link> {
        let (slot, id) = self.places.take()?;
        let (outbox, rx) = Outbox::new(CELL_QUEUE);
        let flags = outbox.flags.clone();
        let label = format!("{peer} (connection {id})");
        self.inbox
            .main
            .send(Msg::Open(
                id,
                Peer {
                    outbox,
                    label,
                    observe,
                },
            ))
            .ok()?;
        Some(Link {
            id,
            rx,
            inbox: self.inbox.clone(),
            flags,
            _slot: slot,
        })
    }

    /// Open a connection as a TCP client would (the first line sent must be a hello,
    /// which may carry `"token"`); `None` when every place is taken or the executor is
    /// gone. `peer` names the client in the log and the journal.
    pub(crate) fn connect(&self, peer: &str) -> Option<Link> {
        self.open(peer, false)
    }

    /// A connection already welcomed as an observer, without a token: everything the
    /// observers receive, from now on.
    pub(crate) fn observe(&self, peer: &str) -> Option<Link> {
        self.open(peer, true)
    }
}

impl Link {
    /// Send lines (JSON messages without their newline) as one batch.
    pub(crate) fn send(&self, lines: Vec<String>) {
        let to = if self.flags.cell.load(std::sync::atomic::Ordering::SeqCst) {
            &self.inbox.cell
        } else {
            &self.inbox.main
        };
        let _ = to.send(Msg::Lines(self.id, lines));
    }

    /// The executor's next line to this connection (without its newline);
    /// `Err(Disconnected)` once the executor closed it (or cut it off for falling
    /// behind) and every line before was read.
    pub(crate) fn recv_timeout(&self, t: Duration) -> Result<String, RecvTimeoutError> {
        let line = self.rx.recv_timeout(t)?;
        self.flags.taken();
        Ok(line.to_string())
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        let _ = self.inbox.main.send(Msg::Closed(self.id));
    }
}
