//! Where the twin's plant behaves otherwise than the cell file says ([`Truth`]: what
//! `cellc learn` and `serve --learn` must find), and the faults it injects into its
//! dialogue with the executor ([`Faults`]), each decided by a seeded draw of the
//! [`Injector`], so that a run repeats from its seed.

use crate::sim::{PathRng, seeded_rng};
use rand::Rng;

/// The faults to inject.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Faults {
    /// Drop the connection after every this many events, and reconnect.
    pub drop_every: Option<u64>,
    /// Probability of sending an event twice.
    pub dup: f64,
    /// Probability of holding a batch of events back (for up to 20 ms of wall time).
    pub delay: f64,
    /// Probability of rejecting a command.
    pub reject: f64,
    /// Probability of sending a malformed line before a batch.
    pub malformed: f64,
}

/// Where the twin's robots behave otherwise than the cell file says: the truth that
/// `cellc learn` and `serve --learn` must find. The default is the cell file's.
#[derive(Clone, Debug, PartialEq)]
pub struct Truth {
    /// Every work duration is the model's times this (`--work-factor`).
    pub work_factor: f64,
    /// Every move time is the model's times this (`--move-factor`).
    pub move_factor: f64,
    /// Every repair takes this many seconds instead of the model's (`--repair`).
    pub repair_s: Option<f64>,
    /// A change of behaviour while running (`--interrupt-change`).
    pub interrupt_change: Option<InterruptChange>,
}

/// From its `after`-th arrival at a task on, a robot (`robot`, or every robot) is
/// interrupted with probability `p`: the change that `serve --learn` must detect.
#[derive(Clone, Debug, PartialEq)]
pub struct InterruptChange {
    pub after: u64,
    pub p: f64,
    pub robot: Option<String>,
}

impl Default for Truth {
    fn default() -> Self {
        Truth { work_factor: 1.0, move_factor: 1.0, repair_s: None, interrupt_change: None }
    }
}

impl Truth {
    /// Refuse factors and times that are not positive and finite.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("--work-factor", self.work_factor),
            ("--move-factor", self.move_factor),
            ("--repair", self.repair_s.unwrap_or(1.0)),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be a positive number, not {v}"));
            }
        }
        Ok(())
    }
}

/// The draws that decide each fault, from one stream of their own (seeded apart from
/// the plant's physics, so that faults do not change what the robots do).
pub struct Injector {
    faults: Faults,
    rng: PathRng,
}

impl Injector {
    /// The injector of the twin seeded with `seed`.
    pub fn new(faults: Faults, seed: u64) -> Injector {
        Injector { faults, rng: seeded_rng(seed ^ 0x6661_756c_7473) }
    }

    pub fn faults(&self) -> &Faults {
        &self.faults
    }

    /// A draw with probability `p` (none at all when `p` is 0).
    fn draw(&mut self, p: f64) -> bool {
        p > 0.0 && self.rng.random::<f64>() < p
    }

    /// Reject the command now received.
    pub fn reject(&mut self) -> bool {
        self.draw(self.faults.reject)
    }

    /// Send a malformed line before the batch now sent.
    pub fn malformed(&mut self) -> bool {
        self.draw(self.faults.malformed)
    }

    /// Send the event now sent twice.
    pub fn dup(&mut self) -> bool {
        self.draw(self.faults.dup)
    }

    /// Hold the batch now sent back for this many milliseconds of wall time.
    pub fn delay_ms(&mut self) -> Option<u64> {
        if self.draw(self.faults.delay) { Some(self.rng.random_range(1..=20)) } else { None }
    }
}
