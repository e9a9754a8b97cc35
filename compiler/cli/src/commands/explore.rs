//! `cellc explore`: exact analysis by explicit state-space exploration, and the exact
//! value of every property of the cell over one cycle (the in-house twin of Storm:
//! `P =?` as the minimum and maximum over schedulers and under the random scheduler,
//! `P >= p` decided for every scheduler, `R =?` likewise; see
//! [`cell_runtime::analysis::exact`]).

use std::io::Write;
use std::path::PathBuf;

use codespan_reporting::term::termcolor::WriteColor;
use serde::Serialize;

use crate::common::{automaton_of, compile_spec};
use cellc::lower::props::{RtQuery, query};
use cellc::model::{Cmp, Query};

/// The exact answer to one property.
#[derive(Serialize, Clone, Debug, PartialEq)]
pub struct PropertyJson {
    pub name: String,
    pub query: String,
    /// Over all schedulers (probabilities; expected times in seconds, `null` when
    /// infinite or when there is no exact value, see `error`).
    pub min: Option<f64>,
    pub max: Option<f64>,
    /// Under the uniform random scheduler (the PRISM dtmc).
    pub random: Option<f64>,
    /// For `P ⋈ p`: whether the bound holds for every scheduler; `null` otherwise.
    pub holds: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// Whether `P ⋈ p` holds for every scheduler, given the least and greatest value.
fn holds_for_all(c: Cmp, p: f64, min: f64, max: f64) -> bool {
    match c {
        Cmp::Ge | Cmp::Gt => c.holds(min, p),
        Cmp::Le | Cmp::Lt => c.holds(max, p),
    }
}

/// The exact values of every property of `cell` on the explored `space`.
pub fn exact_properties(
    aut: &cell_runtime::Automaton,
    space: &cell_runtime::analysis::explore::StateSpace,
    cell: &cellc::model::Cell,
    spec: &cell_runtime::model::spec::CellSpec,
) -> Vec<PropertyJson> {
    let ex = cell_runtime::analysis::exact::Exact::new(aut, space);
    cell.properties
        .iter()
        .map(|p| {
            let mut out = PropertyJson {
                name: p.name.clone(),
                query: p.text.split_whitespace().collect::<Vec<_>>().join(" "),
                min: None,
                max: None,
                random: None,
                holds: None,
                error: None,
            };
            let values = match query(spec, &p.query) {
                RtQuery::Bound(_, _, f) | RtQuery::Prob(f) => ex.probability(&f),
                RtQuery::Reward(t) => Ok(ex.expected_time(&t)),
            };
            match values {
                Ok(v) => {
                    out.min = finite(v.min);
                    out.max = finite(v.max);
                    out.random = finite(v.random);
                    if let Query::ProbBound(c, b, _) = &p.query {
                        out.holds = Some(holds_for_all(*c, *b, v.min, v.max));
                    }
                }
                Err(e) => out.error = Some(e.to_string()),
            }
            out
        })
        .collect()
}

/// The report of `cellc explore --json` (also the Python package's `Cell.explore()`).
#[derive(Serialize)]
pub struct ExploreJson {
    states: u64,
    transitions: u64,
    choices: u64,
    deadlocks: u64,
    optimal_cycle_s: Option<f64>,
    random_cycle_s: Option<f64>,
    max_collision_probability: f64,
    explore_seconds: f64,
    solve_seconds: f64,
    model_bytes: u64,
    /// The exact value of every property of the cell (one cycle).
    properties: Vec<PropertyJson>,
    /// Whether value iteration converged everywhere (not in the JSON).
    #[serde(skip)]
    pub converged: bool,
}

/// Explore `aut` and solve it: the report of `cellc explore`, without properties.
pub fn analyse(
    aut: &cell_runtime::model::automaton::Automaton,
    max_states: usize,
) -> Result<ExploreJson, cell_runtime::analysis::explore::ExploreError> {
    analyse_with_properties(aut, max_states, None)
}

/// Explore `aut` and solve it, with the exact value of every property of `cell` (whose
/// runtime spec is `spec`) when given: the report of `cellc explore`.
pub fn analyse_with_properties(
    aut: &cell_runtime::model::automaton::Automaton,
    max_states: usize,
    cell: Option<(&cellc::model::Cell, &cell_runtime::model::spec::CellSpec)>,
) -> Result<ExploreJson, cell_runtime::analysis::explore::ExploreError> {
    use cell_runtime::analysis::explore::{ExploreOptions, explore};
    let space = explore(aut, &ExploreOptions { max_states })?;
    let t0 = std::time::Instant::now();
    let optimal = space.min_expected_time();
    let random = space.random_expected_time();
    let collision = space.max_collision_probability();
    let properties = cell.map_or_else(Vec::new, |(cell, spec)| {
        exact_properties(aut, &space, cell, spec)
    });
    let solve_seconds = t0.elapsed().as_secs_f64();
    let st = *space.stats();
    Ok(ExploreJson {
        states: st.states,
        transitions: st.transitions,
        choices: st.choices,
        deadlocks: st.deadlocks,
        optimal_cycle_s: finite(optimal.initial_seconds()),
        random_cycle_s: finite(random.initial_seconds()),
        max_collision_probability: collision.initial(),
        explore_seconds: st.seconds,
        solve_seconds,
        model_bytes: st.bytes,
        properties,
        converged: optimal.converged && random.converged,
    })
}

/// A finite number, or `None` for an infinite expectation (JSON has no infinity).
fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The cell file
    pub file: PathBuf,
    /// Stop with a clear message beyond this many states (bounds the memory of the
    /// state space: roughly 100 bytes a state, on top of the compiled cell's fixed
    /// cost, which is printed when it exceeds 100 MB)
    #[arg(long, default_value_t = 20_000_000)]
    pub max_states: usize,
    /// Override every robot's interruption probability, in [0, 1]
    #[arg(long)]
    pub interrupt: Option<f64>,
    /// Print the results as JSON on stdout
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: &Args, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    let (path, max_states, interrupt, json) = (&a.file, a.max_states, a.interrupt, a.json);

    let (_sources, cell, spec) = match compile_spec(path, interrupt, stderr) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let aut = match automaton_of(&spec, stderr) {
        Ok(a) => a,
        Err(code) => return code,
    };
    // The fixed cost (the compiled cell, its conflict tables and the automaton) comes
    // before any state; on big cells it dwarfs `--max-states`' 100 bytes a state.
    if let Some(b) = crate::common::resident_bytes().filter(|&b| b >= 100_000_000) {
        let _ = writeln!(
            stderr,
            "note: the compiled cell already takes {:.0} MB ({} conflicting motion pairs); the states come on top, about 100 bytes each",
            b as f64 / 1e6,
            spec.conflicts.len()
        );
    }
    let phase = crate::progress::Terminal.spinner(&format!(
        "exploring the state space (at most {max_states} states)"
    ));
    let analysed = analyse_with_properties(&aut, max_states, Some((&cell, &spec)));
    drop(phase);
    let out = match analysed {
        Ok(s) => s,
        Err(e) => {
            let _ = writeln!(
                stderr,
                "error: exact analysis stopped: {e} (raise --max-states if memory allows, or use `cellc verify`, which samples)"
            );
            return 1;
        }
    };
    if json {
        let _ = serde_json::to_writer_pretty(&mut *stdout, &out);
        let _ = writeln!(stdout);
    } else {
        let show = |x: Option<f64>| x.map_or("infinite".to_string(), |v| format!("{v:.6} s"));
        let _ = writeln!(stdout, "cell `{}`: exact analysis", spec.name);
        let _ = writeln!(stdout, "  reachable states       {}", out.states);
        let _ = writeln!(
            stdout,
            "  transitions            {} ({} choices)",
            out.transitions, out.choices
        );
        let _ = writeln!(stdout, "  deadlocks              {}", out.deadlocks);
        let _ = writeln!(
            stdout,
            "  optimal cycle time     {} (Rmin, best scheduler)",
            show(out.optimal_cycle_s)
        );
        let _ = writeln!(
            stdout,
            "  random cycle time      {} (uniform scheduler, the PRISM dtmc)",
            show(out.random_cycle_s)
        );
        let _ = writeln!(
            stdout,
            "  max P(collision)       {}",
            out.max_collision_probability
        );
        let _ = writeln!(
            stdout,
            "  time                   {:.3} s exploring, {:.3} s solving; {:.1} MB of model",
            out.explore_seconds,
            out.solve_seconds,
            out.model_bytes as f64 / 1e6
        );
        if !out.properties.is_empty() {
            print_properties(&out.properties, stdout);
        }
        if !out.converged {
            let _ = writeln!(
                stdout,
                "  warning: value iteration did not converge everywhere"
            );
        }
    }
    i32::from(out.deadlocks > 0)
}

/// The properties as a table: min and max over schedulers, random, and the verdict.
fn print_properties(props: &[PropertyJson], out: &mut dyn Write) {
    let num = |x: Option<f64>, err: bool| match (x, err) {
        (_, true) => "-".to_string(),
        (Some(v), _) => format!("{v:.6}"),
        (None, _) => "infinite".to_string(),
    };
    let rows: Vec<[String; 5]> = props
        .iter()
        .map(|p| {
            let err = p.error.is_some();
            [
                format!("{} = {}", p.name, p.query),
                num(p.min, err),
                num(p.max, err),
                num(p.random, err),
                match (&p.error, p.holds) {
                    (Some(e), _) => format!("no exact value: {e}"),
                    (None, Some(h)) => h.to_string(),
                    (None, None) => String::new(),
                },
            ]
        })
        .collect();
    let head = ["property (one cycle)", "min", "max", "random", "holds"];
    let mut w: Vec<usize> = head.iter().map(|h| h.chars().count()).collect();
    for row in &rows {
        for (i, c) in row.iter().enumerate() {
            w[i] = w[i].max(c.chars().count());
        }
    }
    let line = |cells: &[&str], out: &mut dyn Write| {
        let mut s = String::from("  ");
        for (i, c) in cells.iter().enumerate() {
            let pad = " ".repeat(w[i] - c.chars().count());
            if (1..4).contains(&i) {
                s.push_str(&pad);
                s.push_str(c);
            } else {
                s.push_str(c);
                s.push_str(&pad);
            }
            s.push_str("  ");
        }
        let _ = writeln!(out, "{}", s.trim_end());
    };
    let _ = writeln!(
        out,
        "  properties (exact; min and max over all schedulers, random = the PRISM dtmc):"
    );
    line(&head, out);
    for r in rows {
        line(&r.iter().map(String::as_str).collect::<Vec<_>>(), out);
    }
}
