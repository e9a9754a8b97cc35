//! `cellc._native`: the Rust half of the Python package `cellc` (PyO3).
//!
//! It is a thin layer: every answer comes from the compiler's and the runtime's own
//! functions (the same as the command line's), handed to Python as JSON text (which
//! the Python half turns into dicts) or, for the environment's hot path, as raw bytes
//! that become numpy arrays without a copy per element. Long calls (compile, verify,
//! explore, optimal, simulate, parts of a sharded verification) release the GIL; a
//! single environment step (about a microsecond) does not, since releasing and
//! re-taking the GIL would cost as much as the step.

use std::path::PathBuf;
use std::sync::Arc;

use cell_runtime::control::gym::{self, StepError};
use cell_runtime::model::automaton::Automaton;
use cell_runtime::model::spec::CellSpec;
use cell_runtime::sched::eval::Evaluator;
use cellc::api::progress::Silent;
use cellc::api::schedulers::{Deployed, build};
use cellc::api::shard::{self, Merged, Part};
use cellc::api::verify::{Method, VerifyOptions, verify_cell};
use cellc::source::Sources;
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyByteArray, PyBytes};

pyo3::create_exception!(
    _native,
    CompileError,
    PyException,
    "A cell that does not compile."
);
pyo3::create_exception!(
    _native,
    UnsafeActionError,
    PyValueError,
    "An action the shield does not allow in the current state."
);

fn value_error(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

fn json<T: serde::Serialize>(x: &T) -> PyResult<String> {
    serde_json::to_string(x).map_err(|e| value_error(format!("internal error: {e}")))
}

/// Parameter overrides of a cell (for sweeps): applied to the lowered spec.
#[derive(Clone, Debug, Default, PartialEq)]
struct Overrides {
    interrupt: Option<f64>,
    repair_s: Option<f64>,
    speed: Option<f64>,
}

impl Overrides {
    fn apply(&self, spec: &mut CellSpec) -> Result<(), String> {
        if let Some(p) = self.interrupt {
            if !(0.0..=1.0).contains(&p) {
                return Err(format!(
                    "interrupt must be a probability in [0, 1], not {p}"
                ));
            }
            spec.set_interrupt(p);
        }
        if let Some(s) = self.repair_s {
            if !(s.is_finite() && s >= 0.0) {
                return Err(format!(
                    "repair_s must be a number of seconds >= 0, not {s}"
                ));
            }
            let ticks = (s / spec.tick_s - 1e-9).ceil().max(0.0);
            if ticks > u32::MAX as f64 {
                return Err(format!("repair_s = {s} is too long"));
            }
            for r in &mut spec.robots {
                r.repair_ticks = ticks as u32;
            }
        }
        if let Some(v) = self.speed {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("speed must be a factor > 0, not {v}"));
            }
            // Move times divided by the factor, rounded up, never below one tick.
            for r in &mut spec.robots {
                for m in &mut r.move_ticks {
                    if *m > 0 {
                        *m = ((*m as f64 / v - 1e-9).ceil().clamp(1.0, u32::MAX as f64)) as u32;
                    }
                }
            }
        }
        Ok(())
    }
}

/// A compiled cell.
#[pyclass(frozen, module = "cellc._native")]
struct Cell {
    path: Option<PathBuf>,
    text: String,
    overrides: Overrides,
    sources: Sources,
    model: cellc::model::Cell,
    spec: CellSpec,
    aut: Arc<Automaton>,
    warnings: String,
}

fn build_cell(
    path: Option<PathBuf>,
    text: Option<String>,
    overrides: Overrides,
) -> Result<Cell, (String, String)> {
    use cellc::api::compile::{self, CompileError};
    let compiled = match (&path, text) {
        (_, Some(t)) => {
            let name = path
                .as_ref()
                .map_or("<text>".to_string(), |p| p.display().to_string());
            compile::compile_text(&name, &t, None)
        }
        (Some(p), None) => compile::compile_file(p, None),
        (None, None) => return Err(("give a path or text=".into(), "[]".into())),
    };
    let listed = |sources: &Sources, diags: &[cellc::diagnostics::Diagnostic]| {
        let list: Vec<_> = diags
            .iter()
            .map(|d| cellc::diagnostics::to_json(sources, d))
            .collect();
        serde_json::to_string(&list).unwrap_or_else(|_| "[]".into())
    };
    let program = match compiled {
        Ok(p) => p,
        Err(CompileError::Usage(msg)) => return Err((msg, "[]".into())),
        Err(CompileError::Invalid {
            sources,
            diagnostics,
        }) => {
            let rendered = cellc::diagnostics::render_plain(&sources, &diagnostics);
            return Err((rendered, listed(&sources, &diagnostics)));
        }
        Err(CompileError::NoCell {
            sources,
            diagnostics,
            ..
        }) => {
            return Err((
                "the file holds no cell (a library?)".to_string(),
                listed(&sources, &diagnostics),
            ));
        }
    };
    let rendered = cellc::diagnostics::render_plain(&program.sources, &program.diagnostics);
    let text = program.sources.text(program.cell.file).to_string();
    let mut spec = program.spec;
    overrides.apply(&mut spec).map_err(|e| (e, "[]".into()))?;
    let aut = compile::automaton(&spec).map_err(|e| (e.message, "[]".into()))?;
    Ok(Cell {
        path,
        text,
        overrides,
        sources: program.sources,
        model: program.cell,
        spec,
        aut: Arc::new(aut),
        warnings: rendered,
    })
}

fn compile_error(e: (String, String)) -> PyErr {
    CompileError::new_err(e)
}

/// Compile a cell from a file or from text (`path` then names it, for imports and
/// messages). Raises `CompileError(rendered, diagnostics_json)`.
#[pyfunction]
#[pyo3(signature = (path=None, text=None, interrupt=None, repair_s=None, speed=None))]
fn compile(
    py: Python<'_>,
    path: Option<PathBuf>,
    text: Option<String>,
    interrupt: Option<f64>,
    repair_s: Option<f64>,
    speed: Option<f64>,
) -> PyResult<Cell> {
    let o = Overrides {
        interrupt,
        repair_s,
        speed,
    };
    py.detach(|| build_cell(path, text, o))
        .map_err(compile_error)
}

#[allow(clippy::too_many_arguments)]
fn verify_options(
    method: Option<&str>,
    alpha: f64,
    beta: f64,
    delta: f64,
    confidence: f64,
    width: f64,
    max_path: u64,
    seed: u64,
    check: bool,
    interrupt: Option<f64>,
    scheduler: &str,
    episodes: Option<u64>,
) -> PyResult<VerifyOptions> {
    let method = match method {
        None => None,
        Some(m) => Some(
            Method::from_name(m)
                .ok_or_else(|| value_error(format!("unknown method `{m}` (sprt, ci or apmc)")))?,
        ),
    };
    let o = VerifyOptions {
        method,
        alpha,
        beta,
        delta,
        confidence,
        width,
        max_path,
        seed,
        interrupt,
        check,
        scheduler: scheduler.to_string(),
        episodes,
    };
    o.validate()
        .map_err(|e| value_error(format!("{} {}", e.option, e.problem)))?;
    Ok(o)
}

#[pymethods]
impl Cell {
    #[getter]
    fn name(&self) -> String {
        self.spec.name.clone()
    }

    #[getter]
    fn path(&self) -> Option<PathBuf> {
        self.path.clone()
    }

    #[getter]
    fn text(&self) -> String {
        self.text.clone()
    }

    /// The overrides as `(interrupt, repair_s, speed)`.
    #[getter]
    fn overrides(&self) -> (Option<f64>, Option<f64>, Option<f64>) {
        (
            self.overrides.interrupt,
            self.overrides.repair_s,
            self.overrides.speed,
        )
    }

    #[getter]
    fn robots(&self) -> Vec<String> {
        self.spec.robots.iter().map(|r| r.name.clone()).collect()
    }

    #[getter]
    fn tasks(&self) -> Vec<String> {
        self.spec.tasks.iter().map(|t| t.name.clone()).collect()
    }

    #[getter]
    fn tick_s(&self) -> f64 {
        self.spec.tick_s
    }

    #[getter]
    fn warnings(&self) -> String {
        self.warnings.clone()
    }

    /// `(name, query)` of each property.
    #[getter]
    fn properties(&self) -> Vec<(String, String)> {
        self.model
            .properties
            .iter()
            .map(|p| (p.name.clone(), p.text.clone()))
            .collect()
    }

    /// The name of each action id (`advance`, `home(r)`, `recover(r)`, `assign(r, t)`).
    #[getter]
    fn action_names(&self) -> Vec<String> {
        (0..self.aut.n_action_ids())
            .map(|i| {
                self.aut
                    .action_of(i)
                    .map_or("?".into(), |a| self.aut.action_name(a))
            })
            .collect()
    }

    /// The same cell with other parameters.
    #[pyo3(signature = (interrupt=None, repair_s=None, speed=None))]
    fn with_overrides(
        &self,
        py: Python<'_>,
        interrupt: Option<f64>,
        repair_s: Option<f64>,
        speed: Option<f64>,
    ) -> PyResult<Cell> {
        let o = Overrides {
            interrupt: interrupt.or(self.overrides.interrupt),
            repair_s: repair_s.or(self.overrides.repair_s),
            speed: speed.or(self.overrides.speed),
        };
        let (path, text) = (self.path.clone(), Some(self.text.clone()));
        py.detach(|| build_cell(path, text, o))
            .map_err(compile_error)
    }

    /// The PRISM model (`mdp` or `dtmc`) and properties file.
    #[pyo3(signature = (model="mdp"))]
    fn prism(&self, model: &str) -> PyResult<(String, String)> {
        use cellc::lower::prism::{ModelType, PrismOptions, emit};
        let model = match model {
            "mdp" => ModelType::Mdp,
            "dtmc" => ModelType::Dtmc,
            m => return Err(value_error(format!("unknown model `{m}` (mdp or dtmc)"))),
        };
        let opts = PrismOptions {
            model,
            shield: true,
            source_name: self
                .path
                .as_ref()
                .map_or("<text>".into(), |p| p.display().to_string()),
            ..PrismOptions::default()
        };
        match emit(&self.spec, &self.model, &self.sources, &opts) {
            Ok(out) => Ok((out.model, out.props)),
            Err(d) => Err(value_error(cellc::diagnostics::render_plain(
                &self.sources,
                &d,
            ))),
        }
    }

    /// `cellc verify --json` as JSON text: paths sampled under `scheduler` (built,
    /// and trained for `episodes` if it learns, as `cellc verify --scheduler` does).
    #[pyo3(signature = (method=None, alpha=0.01, beta=0.01, delta=0.01, confidence=0.99,
        width=0.01, max_path=10_000, seed=0, check=false, scheduler="random", episodes=None))]
    #[allow(clippy::too_many_arguments)]
    fn verify(
        &self,
        py: Python<'_>,
        method: Option<&str>,
        alpha: f64,
        beta: f64,
        delta: f64,
        confidence: f64,
        width: f64,
        max_path: u64,
        seed: u64,
        check: bool,
        scheduler: &str,
        episodes: Option<u64>,
    ) -> PyResult<String> {
        let o = verify_options(
            method,
            alpha,
            beta,
            delta,
            confidence,
            width,
            max_path,
            seed,
            check,
            self.overrides.interrupt,
            scheduler,
            episodes,
        )?;
        let (reports, train_s) = py
            .detach(|| {
                let (sched, train_s) = self.scheduler(&o)?;
                let reports = verify_cell(&self.aut, &sched, &self.model, &o);
                Ok::<_, String>((reports, train_s))
            })
            .map_err(value_error)?;
        json(&serde_json::json!({
            "cell": self.spec.name,
            "seed": seed,
            "scheduler": scheduler,
            "train_s": train_s,
            "properties": reports,
        }))
    }

    /// The part of paths `start..end` (JSON text, as `cellc verify --paths`), of the
    /// properties `only` (indices; all when `None`).
    #[pyo3(signature = (start, end, only=None, method=None, alpha=0.01, beta=0.01,
        delta=0.01, confidence=0.99, width=0.01, max_path=10_000, seed=0, check=false,
        scheduler="random", episodes=None))]
    #[allow(clippy::too_many_arguments)]
    fn part(
        &self,
        py: Python<'_>,
        start: u64,
        end: u64,
        only: Option<Vec<usize>>,
        method: Option<&str>,
        alpha: f64,
        beta: f64,
        delta: f64,
        confidence: f64,
        width: f64,
        max_path: u64,
        seed: u64,
        check: bool,
        scheduler: &str,
        episodes: Option<u64>,
    ) -> PyResult<String> {
        let o = verify_options(
            method,
            alpha,
            beta,
            delta,
            confidence,
            width,
            max_path,
            seed,
            check,
            self.overrides.interrupt,
            scheduler,
            episodes,
        )?;
        if start > end {
            return Err(value_error(format!("the range {start}..{end} is reversed")));
        }
        let p = py
            .detach(|| {
                let (sched, _) = self.scheduler(&o)?;
                Ok::<_, String>(shard::part(
                    &self.aut,
                    &sched,
                    &self.model,
                    &o,
                    start..end,
                    only.as_deref(),
                ))
            })
            .map_err(value_error)?;
        json(&p)
    }

    /// `cellc explore --json` as JSON text.
    #[pyo3(signature = (max_states=10_000_000))]
    fn explore(&self, py: Python<'_>, max_states: usize) -> PyResult<String> {
        let r = py.detach(|| cellc::api::explore::analyse(&self.aut, max_states));
        match r {
            Ok(out) => json(&out),
            Err(e) => Err(value_error(format!("exact analysis stopped: {e}"))),
        }
    }

    /// `cellc run --json` as JSON text: `cycles` cycles under `scheduler`.
    #[pyo3(signature = (scheduler="greedy", cycles=100, seed=0, train_episodes=None, check=false))]
    fn simulate(
        &self,
        py: Python<'_>,
        scheduler: &str,
        cycles: u64,
        seed: u64,
        train_episodes: Option<u64>,
        check: bool,
    ) -> PyResult<String> {
        use cellc::api::cycles::{run_cycles, schedule_table};
        let r = py.detach(|| {
            let aut = self.runnable()?;
            let ev = Arc::new(Evaluator::new(&aut));
            let mut built = build(scheduler, &aut, &ev, train_episodes, seed, &Silent)?;
            let st = run_cycles(&aut, &mut *built.sched, cycles, seed, check, &Silent);
            let rows = schedule_table(&self.aut, &st.best_events);
            let mut v = serde_json::to_value(&st).map_err(|e| e.to_string())?;
            if let Some(m) = v.as_object_mut() {
                m.insert("scheduler".into(), scheduler.into());
                m.insert(
                    "interrupt".into(),
                    serde_json::json!(self.overrides.interrupt),
                );
                m.insert("train_s".into(), serde_json::json!(built.train_s));
                m.insert(
                    "schedule".into(),
                    serde_json::to_value(rows).unwrap_or_default(),
                );
            }
            Ok::<_, String>(v)
        });
        r.map_err(value_error).and_then(|v| json(&v))
    }

    /// `cellc optimal --json` as JSON text (the same `api::optimal` the command runs).
    #[pyo3(signature = (budget_s=10.0, seed=0))]
    fn optimal(&self, py: Python<'_>, budget_s: f64, seed: u64) -> PyResult<String> {
        if self.overrides.repair_s.is_some() || self.overrides.speed.is_some() {
            return Err(value_error(
                "optimal() takes the interrupt override only (not repair_s or speed)",
            ));
        }
        if !(budget_s.is_finite() && budget_s > 0.0) {
            return Err(value_error(format!("budget_s must be > 0, not {budget_s}")));
        }
        let opts = cellc::api::optimal::OptimalOptions {
            budget: Some(std::time::Duration::from_secs_f64(budget_s)),
            steps: None,
            seed,
            ..Default::default()
        };
        let out = py.detach(|| {
            let aut = self.runnable()?;
            cellc::api::optimal::optimal(&aut, &opts, &Silent)
        });
        json(&out.map_err(value_error)?)
    }

    /// A new environment core (see `cellc.CellEnv`).
    #[pyo3(signature = (max_steps=10_000, monitor=true))]
    fn env_core(&self, max_steps: u64, monitor: bool) -> Env {
        Env {
            core: gym::Env::new(self.aut.clone(), max_steps, monitor),
            ev: None,
            obs: Vec::new(),
        }
    }

    /// A new vectorized environment core of `n` environments.
    #[pyo3(signature = (n, max_steps=10_000, monitor=false))]
    fn vec_env_core(&self, n: usize, max_steps: u64, monitor: bool) -> PyResult<VecEnv> {
        if n == 0 {
            return Err(value_error("a vectorized environment needs n >= 1"));
        }
        Ok(VecEnv {
            core: gym::VecEnv::new(self.aut.clone(), n, max_steps, monitor),
        })
    }

    /// The upper bounds of the observation entries (lower bounds are 0).
    fn obs_high(&self) -> Vec<i32> {
        gym::Env::new(self.aut.clone(), 1, false).obs_high()
    }

    fn __reduce__(&self, py: Python<'_>) -> PyResult<(Py<PyAny>, Py<PyAny>)> {
        let m = py.import("cellc._native")?;
        let f = m.getattr("_rebuild")?.unbind();
        let args = (
            self.path.clone(),
            self.text.clone(),
            self.overrides.interrupt,
            self.overrides.repair_s,
            self.overrides.speed,
        )
            .into_pyobject(py)?
            .into_any()
            .unbind();
        Ok((f, args))
    }

    fn __repr__(&self) -> String {
        format!(
            "<cellc.Cell `{}`: {} robots, {} tasks, {} properties>",
            self.spec.name,
            self.spec.robots.len(),
            self.spec.tasks.len(),
            self.model.properties.len()
        )
    }
}

impl Cell {
    /// The scheduler of `o` (built and trained as `cellc verify` does) and the seconds
    /// that took.
    fn scheduler(&self, o: &VerifyOptions) -> Result<(Deployed, f64), String> {
        let aut = self.runnable()?;
        let ev = Arc::new(Evaluator::new(&aut));
        let built = build(&o.scheduler, &aut, &ev, o.episodes, o.seed, &Silent)?;
        Ok((Deployed(built.sched), built.train_s))
    }

    /// The automaton, refused as the command line refuses it for work that runs
    /// cycles: when no cycle can ever complete.
    fn runnable(&self) -> Result<Arc<Automaton>, String> {
        cellc::api::compile::runnable(&self.spec, self.overrides.interrupt.is_some()).map_err(
            |e| match e.help {
                Some(h) => format!("{} ({h})", e.message),
                None => e.message,
            },
        )?;
        Ok(self.aut.clone())
    }
}

/// Unpickling a `Cell` (Ray ships cells to its workers this way): compile again.
#[pyfunction]
#[pyo3(signature = (path, text, interrupt=None, repair_s=None, speed=None))]
fn _rebuild(
    py: Python<'_>,
    path: Option<PathBuf>,
    text: String,
    interrupt: Option<f64>,
    repair_s: Option<f64>,
    speed: Option<f64>,
) -> PyResult<Cell> {
    compile(py, path, Some(text), interrupt, repair_s, speed)
}

/// Merge parts (JSON texts): JSON `{"cell", "seed", "properties": [report | null],
/// "more": [{"index", "from", "suggested"}]}`; `more` lists the SPRT properties that
/// need paths from `from` on.
#[pyfunction]
fn merge_parts(py: Python<'_>, parts: Vec<String>) -> PyResult<String> {
    let parsed: Vec<Part> = parts
        .iter()
        .map(|t| serde_json::from_str(t).map_err(|e| value_error(format!("not a part: {e}"))))
        .collect::<PyResult<_>>()?;
    let m = py.detach(|| shard::merge(&parsed)).map_err(value_error)?;
    let mut reports = Vec::new();
    let mut more = Vec::new();
    for (i, p) in m.properties.into_iter().enumerate() {
        match p {
            Merged::Done(r) => reports.push(serde_json::to_value(*r).unwrap_or_default()),
            Merged::More { from, suggested } => {
                reports.push(serde_json::Value::Null);
                more.push(serde_json::json!({ "index": i, "from": from, "suggested": suggested }));
            }
        }
    }
    json(&serde_json::json!({
        "cell": m.cell,
        "seed": m.options.seed,
        "properties": reports,
        "more": more,
    }))
}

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
struct Env {
    core: gym::Env,
    ev: Option<Arc<Evaluator>>,
    obs: Vec<i32>,
}

impl Env {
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
struct VecEnv {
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
    fn dims(&self) -> (usize, usize, usize) {
        let e = &self.core.envs()[0];
        (self.core.len(), e.obs_len(), e.n_actions())
    }
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(compile, m)?)?;
    m.add_function(wrap_pyfunction!(_rebuild, m)?)?;
    m.add_function(wrap_pyfunction!(merge_parts, m)?)?;
    m.add_class::<Cell>()?;
    m.add_class::<Env>()?;
    m.add_class::<VecEnv>()?;
    m.add("CompileError", m.py().get_type::<CompileError>())?;
    m.add("UnsafeActionError", m.py().get_type::<UnsafeActionError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
