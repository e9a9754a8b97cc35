//! Progress of a long phase on the terminal: a spinner with a message that appears only
//! once the phase has taken a second, and only when stderr is a terminal (tests, pipes
//! and CI see nothing). indicatif draws it; the one-second delay is a helper thread
//! that waits on a channel, since indicatif has no delayed start of its own.

use std::io::IsTerminal;
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::Duration;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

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
