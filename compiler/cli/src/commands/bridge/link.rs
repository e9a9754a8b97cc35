//! What the bridge's threads tell its loop ([`Input`]), what the loop asks of the
//! controllers' side ([`Controllers`]), and the reconnection backoff both sides use.

use std::time::{Duration, Instant};

use cell_runtime::control::executor::protocol::Event;

/// A message to the bridge's loop.
#[derive(Debug)]
pub enum Input {
    /// A line from the executor's connection number `conn`.
    Serve { conn: u64, line: String },
    /// The executor's connection number `conn` closed; `refused`: why, when TLS
    /// refused it (a reconnection would not mend that).
    ServeClosed { conn: u64, refused: Option<String> },
    /// The controllers' side is connected (`detail`: where).
    Up { detail: String },
    /// The controllers' side is unreachable, and the bridge keeps trying.
    Down { detail: String },
    /// The controllers' side refused the bridge for good (credentials, a certificate
    /// not trusted): the bridge stops with this message.
    Refused { detail: String },
    /// Something a controller reported.
    Report(Report),
}

/// A report of a controller, as its side read it.
#[derive(Debug)]
pub struct Report {
    /// The robot whose topic or node it came from.
    pub robot: String,
    /// Where it came from (a topic, a node), for the log.
    pub source: String,
    /// The payload as received, for the log.
    pub raw: String,
    /// The event it says, or why it says none.
    pub event: Result<Event, String>,
    /// The side's handle to acknowledge it (once the executor has, or once it is
    /// dropped).
    pub ack: Option<u64>,
}

/// What the bridge's loop asks of the controllers' side.
pub trait Controllers {
    /// Start command `id` (a repeat of an id already started is a no-op on the
    /// controller, by contract).
    fn command(&mut self, id: u64, robot: &str, to: &str);
    /// The report with this handle is dealt with: acknowledge it to the controllers.
    fn ack(&mut self, handle: u64);
}

/// Exponential backoff between attempts to reconnect: 100 ms doubling up to 5 s.
#[derive(Clone, Debug)]
pub struct Backoff {
    wait: Duration,
}

pub const MAX_BACKOFF: Duration = Duration::from_secs(5);
const FIRST_BACKOFF: Duration = Duration::from_millis(100);

impl Default for Backoff {
    fn default() -> Self {
        Backoff {
            wait: FIRST_BACKOFF,
        }
    }
}

impl Backoff {
    /// When to try next after a failure now (and double the wait).
    pub fn next(&mut self, now: Instant) -> Instant {
        let at = now + self.wait;
        self.wait = (self.wait * 2).min(MAX_BACKOFF);
        at
    }

    /// The wait after a failure, doubling (for a side's own thread).
    pub fn sleep_time(&mut self) -> Duration {
        let w = self.wait;
        self.wait = (self.wait * 2).min(MAX_BACKOFF);
        w
    }

    /// Connected: the next failure waits the shortest time again.
    pub fn reset(&mut self) {
        self.wait = FIRST_BACKOFF;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_to_five_seconds() {
        let mut b = Backoff::default();
        let waits: Vec<_> = (0..10).map(|_| b.sleep_time()).collect();
        assert_eq!(waits[0], FIRST_BACKOFF);
        assert_eq!(waits[1], FIRST_BACKOFF * 2);
        assert_eq!(*waits.last().unwrap(), MAX_BACKOFF);
        b.reset();
        assert_eq!(b.sleep_time(), FIRST_BACKOFF);
    }
}
