//! Where the geometry stage spends its time, phase by phase, and what the cache did:
//! what `cellc check --timings` prints and the URDF bench reports. Wall-clock times,
//! so never part of the [`super::Layout`] (which is the same on every run).

use std::time::{Duration, Instant};

use super::cache::Outcome;

/// The geometry stage's phases, one derivation.
#[derive(Clone, Copy, Debug, Default)]
pub struct Timings {
    /// The capsule robots' tool paths (roadmaps and A*).
    pub capsule_paths: Duration,
    /// Inverse kinematics of the URDF robots' locations.
    pub ik: Duration,
    /// The URDF robots' joint moves: straight moves tested against the obstacles, the
    /// planner's detours, sampling.
    pub planning: Duration,
    /// Building the swept volumes (posed pieces and their BVHs, or the capsule sweeps).
    pub sweeping: Duration,
    /// The conflict search between the volumes of every robot pair.
    pub pair_tests: Duration,
    /// Reading (and checking) the cache entry, or writing it.
    pub cache_io: Duration,
    /// The whole stage.
    pub total: Duration,
    /// Motions whose straight joint move was blocked and the planner was run for.
    pub planned_motions: u64,
    /// Distance queries between pieces (parry), as [`super::Stats::exact_queries`].
    pub distance_queries: u64,
    pub cache: Outcome,
}

/// Time `f`, adding its duration to `slot`.
pub fn timed<R>(slot: &mut Duration, f: impl FnOnce() -> R) -> R {
    let start = Instant::now();
    let r = f();
    *slot += start.elapsed();
    r
}

impl Timings {
    /// The phases as `(name, duration)`, in order.
    pub fn phases(&self) -> [(&'static str, Duration); 6] {
        [
            ("capsule paths", self.capsule_paths),
            ("inverse kinematics", self.ik),
            ("joint planning", self.planning),
            ("swept volumes", self.sweeping),
            ("pair tests", self.pair_tests),
            ("cache", self.cache_io),
        ]
    }
}
