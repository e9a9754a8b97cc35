//! Progress of long work on the terminal, as the library reports it
//! ([`cellc::api::progress`]): a phase of unknown length is a spinner with a message
//! that appears only once the phase has taken a second, a phase of known length (200
//! units or more) a bar; both only when stderr is a terminal (tests, pipes and CI see
//! nothing). indicatif draws them; the one-second delay is a helper thread that waits
//! on a channel, since indicatif has no delayed start of its own.

use std::io::IsTerminal;
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::Duration;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use cellc::api::progress::{self, Progress};

/// The library's progress drawn on standard error.
#[derive(Clone, Copy, Debug, Default)]
pub struct Terminal;

impl Terminal {
    /// A spinner for a phase of the command line's own.
    pub fn spinner(self, msg: &str) -> Phase {
        Phase::start(msg)
    }
}

impl Progress for Terminal {
    fn begin(&self, msg: &str, len: Option<u64>) -> Box<dyn progress::Phase + '_> {
        match len {
            None => Box::new(Phase::start(msg)),
            Some(len) => Box::new(Bar::new(len, msg)),
        }
    }
}

/// A bar of a phase of known length; dropping it clears the bar.
pub struct Bar(Option<ProgressBar>);

impl Bar {
    fn new(len: u64, msg: &str) -> Bar {
        if !std::io::stderr().is_terminal() || len < 200 {
            return Bar(None);
        }
        let pb = ProgressBar::new(len);
        pb.set_message(msg.to_string());
        if let Ok(st) = ProgressStyle::with_template("{msg} {bar:40} {pos}/{len} {eta}") {
            pb.set_style(st);
        }
        Bar(Some(pb))
    }
}

impl progress::Phase for Bar {
    fn message(&self, msg: String) {
        if let Some(pb) = &self.0 {
            pb.set_message(msg);
        }
    }
    fn position(&self, done: u64) {
        if let Some(pb) = &self.0 {
            pb.set_position(done);
        }
    }
}

impl Drop for Bar {
    fn drop(&mut self) {
        if let Some(pb) = self.0.take() {
            pb.finish_and_clear();
        }
    }
}

/// How long a phase runs before its spinner appears.
pub const SHOW_AFTER: Duration = Duration::from_secs(1);

/// A phase in progress; dropping it clears the spinner.
pub struct Phase {
    pb: Option<ProgressBar>,
    stop: Option<mpsc::Sender<()>>,
    thread: Option<JoinHandle<()>>,
}

impl Phase {
    /// Start a phase named `msg` (shown after [`SHOW_AFTER`], on a terminal only).
    pub fn start(msg: &str) -> Phase {
        if !std::io::stderr().is_terminal() {
            return Phase {
                pb: None,
                stop: None,
                thread: None,
            };
        }
        let pb = ProgressBar::with_draw_target(None, ProgressDrawTarget::hidden());
        if let Ok(st) = ProgressStyle::with_template("{spinner} {msg} [{elapsed}]") {
            pb.set_style(st);
        }
        pb.set_message(msg.to_string());
        let (tx, rx) = mpsc::channel::<()>();
        let shown = pb.clone();
        let thread = std::thread::spawn(move || {
            if rx.recv_timeout(SHOW_AFTER) == Err(mpsc::RecvTimeoutError::Timeout) {
                shown.set_draw_target(ProgressDrawTarget::stderr());
                shown.enable_steady_tick(Duration::from_millis(150));
                let _ = rx.recv();
            }
        });
        Phase {
            pb: Some(pb),
            stop: Some(tx),
            thread: Some(thread),
        }
    }

    /// Replace the message (cheap; nothing is drawn before the spinner appears).
    pub fn set_message(&self, msg: String) {
        if let Some(pb) = &self.pb {
            pb.set_message(msg);
        }
    }
}

impl progress::Phase for Phase {
    fn message(&self, msg: String) {
        self.set_message(msg);
    }
    fn position(&self, _: u64) {}
}

impl Drop for Phase {
    fn drop(&mut self) {
        drop(self.stop.take());
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        if let Some(pb) = self.pb.take() {
            pb.finish_and_clear();
        }
    }
}
