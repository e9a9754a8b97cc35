//! The compiled cell as Python sees it (`cellc.Cell`): `compile`, and every analysis
//! of the cell from `cellc::api` (verify, parts of a sharded verification and their
//! merge, explore, simulate, optimal), answered as JSON text.

use std::path::PathBuf;
use std::sync::Arc;

use cell_runtime::control::gym;
use cell_runtime::model::automaton::Automaton;
use cell_runtime::model::spec::CellSpec;
use cell_runtime::sched::eval::Evaluator;
use cellc::api::progress::Silent;
use cellc::api::schedulers::{Deployed, build};
use cellc::api::shard::{self, Merged, Part};
use cellc::api::verify::{Method, VerifyOptions, verify_cell};
use cellc::source::Sources;
use pyo3::prelude::*;

use crate::env::{Env, VecEnv};
use crate::errors::{CompileError, json, value_error};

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
pub(crate) struct Cell {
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
pub(crate) fn compile(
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
        Env::new(gym::Env::new(self.aut.clone(), max_steps, monitor))
    }

    /// A new vectorized environment core of `n` environments.
    #[pyo3(signature = (n, max_steps=10_000, monitor=false))]
    fn vec_env_core(&self, n: usize, max_steps: u64, monitor: bool) -> PyResult<VecEnv> {
        if n == 0 {
            return Err(value_error("a vectorized environment needs n >= 1"));
        }
        Ok(VecEnv::new(gym::VecEnv::new(
            self.aut.clone(),
            n,
            max_steps,
            monitor,
        )))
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
pub(crate) fn _rebuild(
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
/// "more": [{"index", "from", "suggested"}]}`; `more` lists the properties that need
/// paths from `from` on (an estimate's missing paths, or an SPRT not yet decided).
#[pyfunction]
pub(crate) fn merge_parts(py: Python<'_>, parts: Vec<String>) -> PyResult<String> {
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
            Merged::More {
                from, suggested, ..
            } => {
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
