//! The event-ordering stage: events from the controllers wait a short window, then go
//! to the executor sorted by their source timestamps, and never with a time earlier
//! than one already sent (a late event gets the last time sent, so time never goes
//! back, across reconnections too).

use std::time::{Duration, Instant};

use cell_runtime::control::executor::protocol::Event;

/// An event from the controllers on its way to the executor.
#[derive(Clone, Debug)]
pub struct Pending {
    /// The robot whose topic or node it came from.
    pub robot: String,
    pub event: Event,
    /// Where it came from and what it said, for the log.
    pub source: String,
    pub raw: String,
    /// The controllers' side's handle to acknowledge it once the executor has.
    pub ack: Option<u64>,
}

/// The stage: a buffer, its window, and the last time sent.
pub struct Order {
    buf: Vec<Pending>,
    window: Duration,
    due: Option<Instant>,
    last_time: f64,
}

fn time_mut(e: &mut Event) -> Option<&mut f64> {
    match e {
        Event::Arrived { time, .. }
        | Event::Interrupted { time, .. }
        | Event::Done { time, .. }
        | Event::Repaired { time, .. } => Some(time),
        Event::Reject { time, .. } => time.as_mut(),
    }
}

impl Order {
    pub fn new(window: Duration) -> Order {
        Order {
            buf: Vec::new(),
            window,
            due: None,
            last_time: f64::NEG_INFINITY,
        }
    }

    /// An event arrived now.
    pub fn push(&mut self, p: Pending, now: Instant) {
        self.buf.push(p);
        if self.due.is_none() {
            self.due = Some(now + self.window);
        }
    }

    /// Events sent but not answered when the executor's connection broke: they go
    /// first when it is back (they were sent before anything buffered since).
    pub fn requeue(&mut self, sent: Vec<Pending>, now: Instant) {
        if sent.is_empty() {
            return;
        }
        let mut v = sent;
        v.append(&mut self.buf);
        self.buf = v;
        self.due = Some(self.due.map_or(now, |d| d.min(now)));
    }

    /// When the buffer is due (`None`: empty).
    pub fn due(&self) -> Option<Instant> {
        self.due
    }

    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }

    /// The time never goes below `t` from now on (the executor's clock at a
    /// reconnection).
    pub fn floor(&mut self, t: f64) {
        self.last_time = self.last_time.max(t);
    }

    /// The buffered events, in order of their source times (stable: events of equal
    /// time keep the order they came in), if the window has passed.
    pub fn take(&mut self, now: Instant) -> Vec<Pending> {
        if self.due.is_none_or(|d| now < d) {
            return Vec::new();
        }
        self.due = None;
        let mut v = std::mem::take(&mut self.buf);
        let floor = self.last_time;
        v.sort_by(|a, b| {
            let ta = a.event.time().unwrap_or(floor);
            let tb = b.event.time().unwrap_or(floor);
            ta.total_cmp(&tb)
        });
        v
    }

    /// Set `e`'s time to at least the last time sent, and make it the last time sent.
    /// Returns whether it had to be moved.
    pub fn clamp(&mut self, e: &mut Event) -> bool {
        match time_mut(e) {
            Some(t) if *t < self.last_time => {
                *t = self.last_time;
                true
            }
            Some(t) => {
                self.last_time = *t;
                false
            }
            None => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn done(robot: &str, time: f64) -> Pending {
        Pending {
            robot: robot.into(),
            event: Event::Done {
                robot: robot.into(),
                task: "t".into(),
                time,
            },
            source: String::new(),
            raw: String::new(),
            ack: None,
        }
    }

    #[test]
    fn sorted_by_time_and_never_back() {
        let now = Instant::now();
        let mut o = Order::new(Duration::ZERO);
        o.push(done("B", 2.0), now);
        o.push(done("A", 1.0), now);
        let v = o.take(now);
        assert_eq!(
            v.iter().map(|p| p.robot.as_str()).collect::<Vec<_>>(),
            ["A", "B"]
        );
        for mut p in v {
            assert!(!o.clamp(&mut p.event));
        }
        let mut late = done("C", 1.5);
        assert!(o.clamp(&mut late.event));
        assert_eq!(late.event.time(), Some(2.0));
    }

    #[test]
    fn the_window_holds_events_back() {
        let now = Instant::now();
        let mut o = Order::new(Duration::from_millis(50));
        o.push(done("A", 1.0), now);
        assert!(o.take(now).is_empty());
        assert_eq!(o.take(now + Duration::from_millis(60)).len(), 1);
        assert!(o.is_empty());
    }
}
