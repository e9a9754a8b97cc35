//! The cell as a reinforcement-learning environment (the core of the Python package's
//! `gymnasium.Env`): the seed paper's Fig. 1, a controller that hands the agent the
//! safe actions.
//!
//! - Actions: the fixed, dense ids of [`Automaton::action_id`] (`advance`, every
//!   `home(r)`, every `recover(r)`, every `assign(r, t)` of robot `r`'s reach set).
//! - The mask is the shield: id `i` is allowed exactly when the action is in
//!   [`Automaton::allowed`]. An id outside the mask is refused ([`StepError::Unsafe`]);
//!   nothing unsafe is ever applied.
//! - Observation: per robot its phase, location, target + 1 (0: none) and ticks left in
//!   the phase; then one done bit per task ([`Env::obs_len`] integers).
//! - Reward: minus the seconds the step let pass; an episode ends (`terminated`) when the
//!   cycle completes, or in a deadlock; it is cut off (`truncated`) after `max_steps`.
//! - Episode `e` after [`Env::seed`]`(s)` draws its interruptions from
//!   [`path_rng`]`(s, e)`, so a seeded reset replays exactly.
//! - An independent [`Monitor`] can watch every step.
//!
//! [`VecEnv`] steps N environments in one call (auto-resetting finished ones).

use std::sync::Arc;

use crate::model::automaton::{Action, Automaton, State};
use crate::sim::monitor::Monitor;
use crate::sim::{PathRng, path_rng};

/// Why a step was refused.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum StepError {
    /// The id names no action of this cell.
    NoSuchAction(u32),
    /// The shield does not allow the action in the current state.
    Unsafe(u32),
    /// The episode has ended: reset first.
    Ended,
}

impl std::fmt::Display for StepError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StepError::NoSuchAction(a) => write!(f, "action {a} is not an action of this cell"),
            StepError::Unsafe(a) => write!(f, "action {a} is not allowed by the shield here"),
            StepError::Ended => write!(f, "the episode has ended: call reset() first"),
        }
    }
}

impl std::error::Error for StepError {}

/// What a step did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    /// Minus the seconds the step let pass.
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
    /// The episode ended without completing the cycle (no action allowed).
    pub deadlock: bool,
}

/// One environment.
pub struct Env {
    aut: Arc<Automaton>,
    state: State,
    allowed: Vec<Action>,
    mask: Vec<bool>,
    rng: PathRng,
    seed: u64,
    episode: u64,
    steps: u64,
    ticks: u64,
    max_steps: u64,
    ended: bool,
    monitor: Option<Monitor>,
}

impl Env {
    /// An environment of `aut`; episodes are cut off after `max_steps` actions; with
    /// `monitor`, the invariant monitor watches every step.
    pub fn new(aut: Arc<Automaton>, max_steps: u64, monitor: bool) -> Env {
        let state = aut.initial();
        let monitor = monitor.then(|| Monitor::new(aut.spec(), max_steps));
        let n = aut.n_action_ids() as usize;
        let mut e = Env {
            aut,
            state,
            allowed: Vec::new(),
            mask: vec![false; n],
            rng: path_rng(0, 0),
            seed: 0,
            episode: 0,
            steps: 0,
            ticks: 0,
            max_steps,
            ended: false,
            monitor,
        };
        e.start(0);
        e
    }

    pub fn automaton(&self) -> &Arc<Automaton> {
        &self.aut
    }

    /// Number of action ids (the size of the `Discrete` action space).
    pub fn n_actions(&self) -> usize {
        self.mask.len()
    }

    /// Length of an observation.
    pub fn obs_len(&self) -> usize {
        4 * self.aut.n_robots() + self.aut.n_tasks()
    }

    /// The upper bound of each observation entry (all lower bounds are 0).
    pub fn obs_high(&self) -> Vec<i32> {
        let spec = self.aut.spec();
        let mut high = Vec::with_capacity(self.obs_len());
        for r in &spec.robots {
            let longest = r
                .move_ticks
                .iter()
                .chain(&r.work_ticks)
                .chain(std::iter::once(&r.repair_ticks))
                .copied()
                .max()
                .unwrap_or(0);
            let l = r.locations() as i32;
            high.extend([5, l - 1, l, longest.min(i32::MAX as u32) as i32]);
        }
        high.extend(std::iter::repeat_n(1, spec.tasks.len()));
        high
    }

    /// Seed the episodes: the next reset starts episode 0 of `seed`.
    pub fn seed(&mut self, seed: u64) {
        self.seed = seed;
        self.episode = 0;
    }

    /// Start the next episode (episode `e` of the seed draws from stream `e`).
    pub fn reset(&mut self) {
        let e = self.episode;
        self.start(e);
        self.episode += 1;
    }

    fn start(&mut self, episode: u64) {
        self.aut.reset(&mut self.state);
        self.rng = path_rng(self.seed, episode);
        self.steps = 0;
        self.ticks = 0;
        self.ended = false;
        if let Some(m) = self.monitor.as_mut() {
            m.begin(&self.state);
        }
        self.refresh();
    }

    fn refresh(&mut self) {
        for &a in &self.allowed {
            if let Some(id) = self.aut.action_id(a) {
                self.mask[id as usize] = false;
            }
        }
        self.aut.allowed(&self.state, &mut self.allowed);
        for &a in &self.allowed {
            if let Some(id) = self.aut.action_id(a) {
                self.mask[id as usize] = true;
            }
        }
    }

    /// The shield's mask over action ids in the current state.
    pub fn mask(&self) -> &[bool] {
        &self.mask
    }

    /// The allowed actions in the current state.
    pub fn allowed(&self) -> &[Action] {
        &self.allowed
    }

    pub fn state(&self) -> &State {
        &self.state
    }

    /// Time since the episode began, in ticks.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Actions taken in this episode.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    pub fn ended(&self) -> bool {
        self.ended
    }

    /// Violations the monitor has seen since it was made (0 without a monitor).
    pub fn violations(&self) -> u64 {
        self.monitor.as_ref().map_or(0, Monitor::count)
    }

    /// The first violation the monitor saw, if any.
    pub fn first_violation(&self) -> Option<String> {
        self.monitor.as_ref().and_then(|m| m.violations().first().map(|v| v.to_string()))
    }

    /// Write the observation into `out` (of [`Env::obs_len`] entries).
    pub fn write_obs(&self, out: &mut [i32]) {
        let nr = self.aut.n_robots();
        for (r, rs) in self.state.robots().iter().enumerate() {
            let o = &mut out[4 * r..4 * r + 4];
            o[0] = rs.phase as i32;
            o[1] = rs.loc as i32;
            o[2] = rs.tgt.map_or(0, |t| t as i32 + 1);
            o[3] = rs.rt.min(i32::MAX as u32) as i32;
        }
        for (t, o) in out[4 * nr..].iter_mut().enumerate() {
            *o = i32::from(self.state.is_done(t));
        }
    }

    /// Take action `id`.
    pub fn step(&mut self, id: u32) -> Result<Step, StepError> {
        if self.ended {
            return Err(StepError::Ended);
        }
        let a = self.aut.action_of(id).ok_or(StepError::NoSuchAction(id))?;
        if !self.mask.get(id as usize).copied().unwrap_or(false) {
            return Err(StepError::Unsafe(id));
        }
        let dt = self.aut.step(&mut self.state, a, &mut self.rng) as u64;
        self.ticks += dt;
        self.steps += 1;
        if let Some(m) = self.monitor.as_mut() {
            m.observe(&self.state);
        }
        self.refresh();
        let completed = self.aut.cycle_completed(&self.state);
        let deadlock = !completed && self.allowed.is_empty();
        let terminated = completed || deadlock;
        let truncated = !terminated && self.steps >= self.max_steps;
        self.ended = terminated || truncated;
        Ok(Step { reward: -(dt as f64) * self.aut.tick_s(), terminated, truncated, deadlock })
    }
}

/// N environments of one cell stepped together.
pub struct VecEnv {
    envs: Vec<Env>,
}

impl VecEnv {
    /// `n` environments; environment `k` is seeded with `seed + k` by [`VecEnv::seed`].
    pub fn new(aut: Arc<Automaton>, n: usize, max_steps: u64, monitor: bool) -> VecEnv {
        VecEnv { envs: (0..n).map(|_| Env::new(aut.clone(), max_steps, monitor)).collect() }
    }

    pub fn envs(&self) -> &[Env] {
        &self.envs
    }

    pub fn len(&self) -> usize {
        self.envs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Seed environment `k` with `seed + k`.
    pub fn seed(&mut self, seed: u64) {
        for (k, e) in self.envs.iter_mut().enumerate() {
            e.seed(seed.wrapping_add(k as u64));
        }
    }

    /// Reset every environment; write observations (`N × obs_len`) and masks
    /// (`N × n_actions`).
    pub fn reset(&mut self, obs: &mut [i32], masks: &mut [bool]) {
        for e in &mut self.envs {
            e.reset();
        }
        self.write(obs, masks);
    }

    fn write(&self, obs: &mut [i32], masks: &mut [bool]) {
        let Some(first) = self.envs.first() else { return };
        let (d, a) = (first.obs_len(), first.n_actions());
        for (k, e) in self.envs.iter().enumerate() {
            e.write_obs(&mut obs[k * d..(k + 1) * d]);
            masks[k * a..(k + 1) * a].copy_from_slice(e.mask());
        }
    }

    /// Step environment `k` with `actions[k]`. A finished environment writes its final
    /// observation into `final_obs` (row `k`) and is reset at once, so `obs` and
    /// `masks` are those of the next episode's first state. `Err((k, e))`: environment
    /// `k` refused its action (the environments before it have stepped).
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        actions: &[u32],
        obs: &mut [i32],
        masks: &mut [bool],
        rewards: &mut [f64],
        terminated: &mut [bool],
        truncated: &mut [bool],
        final_obs: &mut [i32],
    ) -> Result<(), (usize, StepError)> {
        let Some(first) = self.envs.first() else { return Ok(()) };
        let d = first.obs_len();
        for (k, e) in self.envs.iter_mut().enumerate() {
            let s = e.step(actions[k]).map_err(|err| (k, err))?;
            rewards[k] = s.reward;
            terminated[k] = s.terminated;
            truncated[k] = s.truncated;
            if s.terminated || s.truncated {
                e.write_obs(&mut final_obs[k * d..(k + 1) * d]);
                e.reset();
            }
        }
        self.write(obs, masks);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::automaton::tests::{robot, tasks};
    use crate::model::spec::CellSpec;

    fn cell(p: f64) -> Arc<Automaton> {
        let spec = CellSpec {
            name: "t".into(),
            tick_s: 0.5,
            robots: vec![
                robot("a", vec![0, 1], &[2, 3], vec![2, 1], p, 4),
                robot("b", vec![1, 2], &[1, 2], vec![1, 3], p, 4),
            ],
            tasks: {
                let mut t = tasks(3);
                t[2].after = vec![0];
                t
            },
            conflicts: Default::default(),
        };
        Arc::new(Automaton::new(&spec).unwrap())
    }

    /// Play the first allowed action until the episode ends; (steps, -return).
    fn play(e: &mut Env) -> (u64, f64) {
        let mut ret = 0.0;
        loop {
            let id = e.mask().iter().position(|&m| m).unwrap() as u32;
            let s = e.step(id).unwrap();
            ret += s.reward;
            if s.terminated || s.truncated {
                return (e.steps(), -ret);
            }
        }
    }

    #[test]
    fn the_mask_is_the_shield_and_unsafe_actions_are_refused() {
        let aut = cell(0.3);
        let mut e = Env::new(aut.clone(), 1000, true);
        e.reset();
        for _ in 0..200 {
            if e.ended() {
                e.reset();
            }
            let allowed: Vec<u32> =
                e.allowed().iter().map(|&a| aut.action_id(a).unwrap()).collect();
            for id in 0..e.n_actions() as u32 {
                assert_eq!(e.mask()[id as usize], allowed.contains(&id));
            }
            if let Some(bad) = (0..e.n_actions() as u32).find(|&i| !e.mask()[i as usize]) {
                let before = e.state().clone();
                assert_eq!(e.step(bad), Err(StepError::Unsafe(bad)));
                assert_eq!(e.state(), &before);
            }
            let id = *allowed.last().unwrap();
            e.step(id).unwrap();
        }
        if !e.ended() {
            e.reset();
        }
        while !e.ended() {
            e.step(
                *e.allowed()
                    .iter()
                    .map(|&a| aut.action_id(a).unwrap())
                    .collect::<Vec<_>>()
                    .first()
                    .unwrap(),
            )
            .unwrap();
        }
        assert_eq!(e.step(0), Err(StepError::Ended));
        e.reset();
        assert_eq!(e.step(9999), Err(StepError::NoSuchAction(9999)));
        assert_eq!(e.violations(), 0);
    }

    #[test]
    fn seeded_resets_replay_and_the_return_is_the_cycle_time() {
        let aut = cell(0.4);
        let mut e = Env::new(aut.clone(), 1000, false);
        e.seed(5);
        e.reset();
        let first = play(&mut e);
        let mut obs = vec![0; e.obs_len()];
        e.write_obs(&mut obs);
        assert!(obs[8..].iter().all(|&d| d == 1), "all tasks done at the end");
        assert!((first.1 - e.ticks() as f64 * 0.5).abs() < 1e-9);
        let others: Vec<_> = (0..20)
            .map(|_| {
                e.reset();
                play(&mut e)
            })
            .collect();
        e.seed(5);
        e.reset();
        assert_eq!(play(&mut e), first);
        assert!(others.iter().any(|o| *o != first), "episodes differ by their stream");
    }

    #[test]
    fn the_vectorized_env_equals_single_envs() {
        let aut = cell(0.3);
        let n = 3;
        let mut v = VecEnv::new(aut.clone(), n, 50, false);
        let mut singles: Vec<Env> = (0..n).map(|_| Env::new(aut.clone(), 50, false)).collect();
        v.seed(10);
        for (k, s) in singles.iter_mut().enumerate() {
            s.seed(10 + k as u64);
            s.reset();
        }
        let (d, a) = (singles[0].obs_len(), singles[0].n_actions());
        let (mut obs, mut masks) = (vec![0; n * d], vec![false; n * a]);
        let (mut fin, mut rew) = (vec![0; n * d], vec![0.0; n]);
        let (mut term, mut trunc) = (vec![false; n], vec![false; n]);
        v.reset(&mut obs, &mut masks);
        for _ in 0..300 {
            let acts: Vec<u32> = (0..n)
                .map(|k| masks[k * a..(k + 1) * a].iter().position(|&m| m).unwrap() as u32)
                .collect();
            v.step(&acts, &mut obs, &mut masks, &mut rew, &mut term, &mut trunc, &mut fin).unwrap();
            for (k, s) in singles.iter_mut().enumerate() {
                let st = s.step(acts[k]).unwrap();
                assert_eq!((st.reward, st.terminated, st.truncated), (rew[k], term[k], trunc[k]));
                if s.ended() {
                    s.reset();
                }
                let mut o = vec![0; d];
                s.write_obs(&mut o);
                assert_eq!(&obs[k * d..(k + 1) * d], &o[..]);
                assert_eq!(&masks[k * a..(k + 1) * a], s.mask());
            }
        }
    }
}
