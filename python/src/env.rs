//! The shielded cell as a reinforcement-learning environment (the Rust cores of
//! `cellc.CellEnv` and `cellc.CellVectorEnv`): observations, masks and rewards as raw
//! bytes that become numpy arrays without a copy per element.

use std::sync::Arc;

use cell_runtime::control::gym::{self, StepError};
use cell_runtime::sched::eval::Evaluator;
use pyo3::prelude::*;
use pyo3::types::{PyByteArray, PyBytes};

use crate::errors::{UnsafeActionError, value_error};

fn step_error(e: StepError) -> PyErr {
    match e {
        StepError::Unsafe(_) => UnsafeActionError::new_err(e.to_string()),
        _ => value_error(e.to_string()),
    }
}

fn obs_bytes<'py>(py: Python<'py>, obs: &[i32]) -> PyResult<Bound<'py, PyByteArray>> {
    PyByteArray::new_with(py, obs.len() * 4, |b| {
        for (i, x) in obs.iter().enumerate() {
            b[4 * i..4 * i + 4].copy_from_slice(&x.to_ne_bytes());
        }
        Ok(())
    })
}

fn bool_bytes<'py>(py: Python<'py>, m: &[bool]) -> PyResult<Bound<'py, PyByteArray>> {
    PyByteArray::new_with(py, m.len(), |b| {
        for (o, &x) in b.iter_mut().zip(m) {
            *o = u8::from(x);
        }
        Ok(())
    })
}

/// One environment: the Rust core of `cellc.CellEnv`.
#[pyclass(module = "cellc._native")]
pub(crate) struct Env {
    core: gym::Env,
    ev: Option<Arc<Evaluator>>,
    obs: Vec<i32>,
}

impl Env {
    /// A Python environment around `core`.
    pub(crate) fn new(core: gym::Env) -> Env {
        Env {
            core,
            ev: None,
            obs: Vec::new(),
        }
    }

    fn evaluator(&mut self) -> Arc<Evaluator> {
        self.ev
            .get_or_insert_with(|| Arc::new(Evaluator::new(self.core.automaton())))
            .clone()
    }

    fn obs<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyByteArray>> {
        self.obs.resize(self.core.obs_len(), 0);
        self.core.write_obs(&mut self.obs);
        obs_bytes(py, &self.obs)
    }
}

#[pymethods]
impl Env {
    #[getter]
    fn n_actions(&self) -> usize {
        self.core.n_actions()
    }

    #[getter]
    fn obs_len(&self) -> usize {
        self.core.obs_len()
    }

    /// Seed the episodes: the next reset starts episode 0 of `seed`.
    fn seed(&mut self, seed: u64) {
        self.core.seed(seed);
    }

    /// Start the next episode: `(obs bytes, mask bytes)`.
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyByteArray>, Bound<'py, PyByteArray>)> {
        self.core.reset();
        Ok((self.obs(py)?, bool_bytes(py, self.core.mask())?))
    }

    /// Take action `id`: `(obs, reward, terminated, truncated, deadlock, mask)`.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        id: u32,
    ) -> PyResult<(
        Bound<'py, PyByteArray>,
        f64,
        bool,
        bool,
        bool,
        Bound<'py, PyByteArray>,
    )> {
        let s = self.core.step(id).map_err(step_error)?;
        Ok((
            self.obs(py)?,
            s.reward,
            s.terminated,
            s.truncated,
            s.deadlock,
            bool_bytes(py, self.core.mask())?,
        ))
    }

    /// The action id the controller rates best among the allowed ones (its greedy
    /// rollout evaluation).
    fn best_allowed(&mut self) -> PyResult<u32> {
        let allowed = self.core.allowed().to_vec();
        if allowed.is_empty() {
            return Err(value_error("no action is allowed (the episode has ended)"));
        }
        let ev = self.evaluator();
        let i = ev.best(self.core.state(), &allowed);
        Ok(self.core.automaton().action_id(allowed[i]).unwrap_or(0))
    }

    /// The controller's evaluation of each allowed action: `(id, lower_bound_s,
    /// rollout_s or None)`, the estimated remaining cycle time after it.
    fn evaluations(&mut self) -> Vec<(u32, f64, Option<f64>)> {
        let ev = self.evaluator();
        let aut = self.core.automaton().clone();
        let tick = aut.tick_s();
        ev.evaluate(self.core.state(), self.core.allowed())
            .into_iter()
            .map(|e| {
                (
                    aut.action_id(e.action).unwrap_or(0),
                    e.lower_bound as f64 * tick,
                    e.rollout.map(|r| r as f64 * tick),
                )
            })
            .collect()
    }

    /// Seconds since the episode began.
    #[getter]
    fn elapsed_s(&self) -> f64 {
        self.core.ticks() as f64 * self.core.automaton().tick_s()
    }

    #[getter]
    fn steps(&self) -> u64 {
        self.core.steps()
    }

    /// Invariant violations the monitor has seen (0 without a monitor).
    #[getter]
    fn violations(&self) -> u64 {
        self.core.violations()
    }

    #[getter]
    fn first_violation(&self) -> Option<String> {
        self.core.first_violation()
    }

    /// Rust-only timing: `n` steps of a uniformly random allowed action (resetting
    /// finished episodes, writing each observation) on a new environment of the same
    /// cell without a monitor; seconds per step.
    fn bench_steps(&self, py: Python<'_>, n: u64, seed: u64) -> f64 {
        use rand::Rng;
        let mut e = gym::Env::new(self.core.automaton().clone(), 10_000, false);
        py.detach(move || {
            let mut rng = cell_runtime::sim::seeded_rng(seed);
            let mut ids: Vec<u32> = Vec::new();
            let mut obs = vec![0; e.obs_len()];
            e.seed(seed);
            e.reset();
            let t0 = std::time::Instant::now();
            for _ in 0..n {
                ids.clear();
                ids.extend(
                    e.mask()
                        .iter()
                        .enumerate()
                        .filter(|(_, m)| **m)
                        .map(|(i, _)| i as u32),
                );
                let id = ids[rng.random_range(0..ids.len())];
                let s = e.step(id).unwrap_or(gym::Step {
                    reward: 0.0,
                    terminated: true,
                    truncated: false,
                    deadlock: false,
                });
                e.write_obs(&mut obs);
                if s.terminated || s.truncated {
                    e.reset();
                }
            }
            t0.elapsed().as_secs_f64() / n.max(1) as f64
        })
    }
}

/// N environments stepped in one call: the Rust core of `cellc.CellVectorEnv`.
#[pyclass(module = "cellc._native")]
pub(crate) struct VecEnv {
    core: gym::VecEnv,
}

type Bytes<'py> = Bound<'py, PyByteArray>;

#[pymethods]
impl VecEnv {
    #[getter]
    fn num_envs(&self) -> usize {
        self.core.len()
    }

    /// Seed environment `k` with `seed + k`.
    fn seed(&mut self, seed: u64) {
        self.core.seed(seed);
    }

    /// Reset every environment: `(obs, masks)` bytes.
    fn reset<'py>(&mut self, py: Python<'py>) -> PyResult<(Bytes<'py>, Bytes<'py>)> {
        let (n, d, a) = self.dims();
        let (mut obs, mut masks) = (vec![0; n * d], vec![false; n * a]);
        self.core.reset(&mut obs, &mut masks);
        Ok((obs_bytes(py, &obs)?, bool_bytes(py, &masks)?))
    }

    /// Step every environment with `actions` (bytes of N native uint32): `(obs,
    /// masks, rewards (float64), terminated, truncated, final_obs)` bytes; a finished
    /// environment is reset at once and its last observation is in `final_obs`.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &[u8],
    ) -> PyResult<(
        Bytes<'py>,
        Bytes<'py>,
        Bound<'py, PyBytes>,
        Bytes<'py>,
        Bytes<'py>,
        Bytes<'py>,
    )> {
        let (n, d, a) = self.dims();
        if actions.len() != 4 * n {
            return Err(value_error(format!("expected {n} uint32 actions")));
        }
        let acts: Vec<u32> = actions
            .chunks_exact(4)
            .map(|c| u32::from_ne_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let (mut obs, mut masks) = (vec![0; n * d], vec![false; n * a]);
        let (mut rew, mut term, mut trunc) = (vec![0.0; n], vec![false; n], vec![false; n]);
        let mut fin = vec![0; n * d];
        let core = &mut self.core;
        let r = if n >= 64 {
            py.detach(|| {
                core.step(
                    &acts, &mut obs, &mut masks, &mut rew, &mut term, &mut trunc, &mut fin,
                )
            })
        } else {
            core.step(
                &acts, &mut obs, &mut masks, &mut rew, &mut term, &mut trunc, &mut fin,
            )
        };
        r.map_err(|(k, e)| match e {
            StepError::Unsafe(_) => UnsafeActionError::new_err(format!("environment {k}: {e}")),
            _ => value_error(format!("environment {k}: {e}")),
        })?;
        let rb: Vec<u8> = rew.iter().flat_map(|x| x.to_ne_bytes()).collect();
        Ok((
            obs_bytes(py, &obs)?,
            bool_bytes(py, &masks)?,
            PyBytes::new(py, &rb),
            bool_bytes(py, &term)?,
            bool_bytes(py, &trunc)?,
            obs_bytes(py, &fin)?,
        ))
    }

    /// Invariant violations seen by the monitors of all environments.
    #[getter]
    fn violations(&self) -> u64 {
        self.core.envs().iter().map(|e| e.violations()).sum()
    }
}

impl VecEnv {
    /// A Python vectorized environment around `core`.
    pub(crate) fn new(core: gym::VecEnv) -> VecEnv {
        VecEnv { core }
    }

    fn dims(&self) -> (usize, usize, usize) {
        let e = &self.core.envs()[0];
        (self.core.len(), e.obs_len(), e.n_actions())
    }
}
