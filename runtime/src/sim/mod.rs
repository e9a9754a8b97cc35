//! Simulation of cycles under a scheduler.
//!
//! Every random choice comes from a [`PathRng`] made by [`path_rng`] from a seed and a
//! path index, so path `i` is the same path whichever thread runs it and however many
//! threads there are.
//!
//! What watches a run lives beside the simulator and depends on it, never the other
//! way round: [`props`] (state and path formulas checked on one cycle), [`monitor`]
//! (the invariants, checked independently of the shield) and [`smc`] (statistical
//! model checking over many paths).

pub mod monitor;
pub mod props;
pub mod smc;

use crate::model::automaton::{Action, Automaton, Phase, State};
use rand::{Rng, SeedableRng};
use rayon::prelude::*;

/// The generator of one path: PCG-64 (portable, fast, with independent streams).
pub type PathRng = rand_pcg::Pcg64;

/// Default cut-off of a path, in actions (as PRISM's simulator).
pub const DEFAULT_MAX_STEPS: u64 = 10_000;

/// The generator of path `path` of a run seeded with `seed`.
pub fn path_rng(seed: u64, path: u64) -> PathRng {
    // Mix seed and path index into the 128-bit state (SplitMix64 finaliser) and use the
    // path index as the stream, so that streams of one seed do not share a state.
    fn mix(mut z: u64) -> u64 {
        z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    let hi = mix(seed ^ mix(path));
    let lo = mix(hi ^ path.rotate_left(17) ^ 0x5851_f42d_4c95_7f2d);
    PathRng::new((hi as u128) << 64 | lo as u128, path as u128)
}

/// A seeded generator for anything that is not a path (e.g. a learner's own choices).
pub fn seeded_rng(seed: u64) -> PathRng {
    PathRng::seed_from_u64(seed)
}

/// Chooses among the actions the shield allows.
pub trait Scheduler {
    /// Index into `allowed` (never empty) of the action to take in `state`.
    fn choose(&mut self, state: &State, allowed: &[Action], rng: &mut PathRng) -> usize;

    /// Told by an exploration that asks about each state once (the chain of the
    /// scheduler): a scheduler that caches its decisions per state only to repeat them
    /// may stop caching, since the cache would hold the whole chain for nothing. It
    /// must not change any decision.
    fn asks_each_state_once(&mut self) {}
}

/// Uniform over the allowed actions: the random policy, which is the PRISM `dtmc`.
#[derive(Clone, Copy, Debug, Default)]
pub struct Random;

impl Scheduler for Random {
    #[inline]
    fn choose(&mut self, _: &State, allowed: &[Action], rng: &mut PathRng) -> usize {
        rng.random_range(0..allowed.len())
    }
}

impl<S: Scheduler + ?Sized> Scheduler for &mut S {
    fn choose(&mut self, state: &State, allowed: &[Action], rng: &mut PathRng) -> usize {
        (**self).choose(state, allowed, rng)
    }

    fn asks_each_state_once(&mut self) {
        (**self).asks_each_state_once()
    }
}

/// Watches a path as it is simulated.
pub trait Observer {
    /// The first state, at tick 0. Return false to stop the path.
    fn start(&mut self, _state: &State) -> bool {
        true
    }
    /// `action` was taken and led to `state`; `ticks` is the time so far. Return false
    /// to stop the path.
    fn step(&mut self, _action: Action, _state: &State, _ticks: u64) -> bool {
        true
    }
}

/// Observes nothing.
impl Observer for () {}

impl<A: Observer, B: Observer> Observer for (A, B) {
    fn start(&mut self, s: &State) -> bool {
        let a = self.0.start(s);
        self.1.start(s) && a
    }
    fn step(&mut self, action: Action, s: &State, ticks: u64) -> bool {
        let a = self.0.step(action, s, ticks);
        self.1.step(action, s, ticks) && a
    }
}

impl<O: Observer + ?Sized> Observer for &mut O {
    fn start(&mut self, s: &State) -> bool {
        (**self).start(s)
    }
    fn step(&mut self, action: Action, s: &State, ticks: u64) -> bool {
        (**self).step(action, s, ticks)
    }
}

/// How a simulated path ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PathEnd {
    /// Reached `cycle_completed`.
    Completed,
    /// No action allowed and the cycle not complete.
    Deadlock,
    /// Cut off after the maximal number of steps.
    CutOff,
    /// The observer stopped the path.
    Stopped,
    /// The scheduler chose an index outside the allowed actions.
    BadChoice,
}

/// The result of one simulated cycle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PathResult {
    pub end: PathEnd,
    /// Time from the initial state to the end of the path, in ticks.
    pub ticks: u64,
    /// Number of actions taken (the path length).
    pub steps: u64,
}

impl PathResult {
    pub fn completed(&self) -> bool {
        self.end == PathEnd::Completed
    }

    /// The cycle time in seconds (of the path so far, if it did not complete).
    pub fn seconds(&self, aut: &Automaton) -> f64 {
        self.ticks as f64 * aut.tick_s()
    }
}

/// A simulator with its buffers: simulating allocates nothing per step.
pub struct Simulator<'a> {
    aut: &'a Automaton,
    state: State,
    allowed: Vec<Action>,
    max_steps: u64,
}

impl<'a> Simulator<'a> {
    pub fn new(aut: &'a Automaton) -> Simulator<'a> {
        Simulator { aut, state: aut.initial(), allowed: Vec::new(), max_steps: DEFAULT_MAX_STEPS }
    }

    pub fn with_max_steps(mut self, max_steps: u64) -> Self {
        self.max_steps = max_steps;
        self
    }

    pub fn automaton(&self) -> &'a Automaton {
        self.aut
    }

    /// The state the last path ended in.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// Simulate one cycle from the initial state.
    pub fn run<S: Scheduler + ?Sized, O: Observer + ?Sized>(
        &mut self,
        sched: &mut S,
        rng: &mut PathRng,
        obs: &mut O,
    ) -> PathResult {
        let aut = self.aut;
        aut.reset(&mut self.state);
        let mut ticks = 0u64;
        let mut steps = 0u64;
        let end = |end, ticks, steps| PathResult { end, ticks, steps };
        if !obs.start(&self.state) {
            return end(PathEnd::Stopped, 0, 0);
        }
        loop {
            if aut.cycle_completed(&self.state) {
                return end(PathEnd::Completed, ticks, steps);
            }
            aut.allowed(&self.state, &mut self.allowed);
            if self.allowed.is_empty() {
                return end(PathEnd::Deadlock, ticks, steps);
            }
            if steps >= self.max_steps {
                return end(PathEnd::CutOff, ticks, steps);
            }
            let i = if self.allowed.len() == 1 {
                0
            } else {
                sched.choose(&self.state, &self.allowed, rng)
            };
            let Some(&a) = self.allowed.get(i) else {
                return end(PathEnd::BadChoice, ticks, steps);
            };
            ticks += aut.step(&mut self.state, a, rng) as u64;
            steps += 1;
            if !obs.step(a, &self.state, ticks) {
                return end(PathEnd::Stopped, ticks, steps);
            }
        }
    }
}

/// Simulate path `path` of the run seeded with `seed`.
pub fn simulate<S: Scheduler + ?Sized, O: Observer + ?Sized>(
    aut: &Automaton,
    sched: &mut S,
    seed: u64,
    path: u64,
    max_steps: u64,
    obs: &mut O,
) -> PathResult {
    let mut rng = path_rng(seed, path);
    Simulator::new(aut).with_max_steps(max_steps).run(sched, &mut rng, obs)
}

/// Simulate paths `0..n` of the run seeded with `seed` in parallel, each with its own
/// clone of `sched`; the result is the same for any number of threads.
pub fn simulate_many<S: Scheduler + Clone + Send + Sync>(
    aut: &Automaton,
    sched: &S,
    seed: u64,
    n: u64,
    max_steps: u64,
) -> Vec<PathResult> {
    const CHUNK: u64 = 256;
    let chunks: Vec<Vec<PathResult>> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            let mut sim = Simulator::new(aut).with_max_steps(max_steps);
            let mut s = sched.clone();
            (c * CHUNK..((c + 1) * CHUNK).min(n))
                .map(|i| sim.run(&mut s, &mut path_rng(seed, i), &mut ()))
                .collect()
        })
        .collect();
    chunks.into_iter().flatten().collect()
}

/// One segment of a Gantt chart: robot `robot` was in `phase` from tick `start` to
/// tick `end`, at or towards `task` (`None`: home).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TraceEvent {
    pub robot: usize,
    pub phase: Phase,
    pub start: u64,
    pub end: u64,
    pub task: Option<usize>,
}

/// Records the phases of every robot (all but idle) as [`TraceEvent`]s.
pub struct TraceRecorder<'a> {
    aut: &'a Automaton,
    open: Vec<Option<TraceEvent>>,
    pub events: Vec<TraceEvent>,
    ticks: u64,
}

impl<'a> TraceRecorder<'a> {
    pub fn new(aut: &'a Automaton) -> TraceRecorder<'a> {
        TraceRecorder { aut, open: Vec::new(), events: Vec::new(), ticks: 0 }
    }

    fn segment(&self, s: &State, r: usize) -> Option<(Phase, Option<usize>)> {
        let rs = s.robot(r)?;
        let task = match rs.phase {
            Phase::Idle => return None,
            Phase::Moving => self.aut.target_task(s, r),
            Phase::Working | Phase::Broken => self.aut.task_at(s, r),
            Phase::Returning | Phase::Repairing => None,
        };
        Some((rs.phase, task))
    }

    fn observe(&mut self, s: &State, ticks: u64) {
        self.ticks = ticks;
        for r in 0..s.robots().len() {
            let now = self.segment(s, r);
            let open = self.open[r];
            if open.map(|e| (e.phase, e.task)) == now {
                continue;
            }
            if let Some(mut e) = open {
                e.end = ticks;
                self.events.push(e);
            }
            self.open[r] = now.map(|(phase, task)| TraceEvent {
                robot: r,
                phase,
                start: ticks,
                end: ticks,
                task,
            });
        }
    }

    /// Close the open segments (at the last tick seen) and return all events, sorted by
    /// start tick and robot.
    pub fn finish(mut self) -> Vec<TraceEvent> {
        for e in self.open.iter().flatten() {
            self.events.push(TraceEvent { end: self.ticks, ..*e });
        }
        self.events.sort_by_key(|e| (e.start, e.robot));
        self.events
    }
}

impl Observer for TraceRecorder<'_> {
    fn start(&mut self, s: &State) -> bool {
        self.open = vec![None; s.robots().len()];
        self.events.clear();
        self.observe(s, 0);
        true
    }
    fn step(&mut self, _: Action, s: &State, ticks: u64) -> bool {
        self.observe(s, ticks);
        true
    }
}
