//! `cellc explore`: exact analysis by explicit state-space exploration.

use std::io::Write;
use std::path::Path;

use codespan_reporting::term::termcolor::WriteColor;
use serde::Serialize;

use crate::pipeline::{automaton_of, compile_spec};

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
    /// Whether value iteration converged everywhere (not in the JSON).
    #[serde(skip)]
    pub converged: bool,
}

/// Explore `aut` and solve it: the report of `cellc explore`.
pub fn analyse(
    aut: &cell_runtime::automaton::Automaton,
    max_states: usize,
) -> Result<ExploreJson, cell_runtime::explore::ExploreError> {
    use cell_runtime::explore::{ExploreOptions, explore};
    let space = explore(aut, &ExploreOptions { max_states })?;
    let t0 = std::time::Instant::now();
    let optimal = space.min_expected_time();
    let random = space.random_expected_time();
    let collision = space.max_collision_probability();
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
        converged: optimal.converged && random.converged,
    })
}

/// A finite number, or `None` for an infinite expectation (JSON has no infinity).
fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

pub fn run(
    path: &Path,
    max_states: usize,
    interrupt: Option<f64>,
    json: bool,
    stdout: &mut dyn Write,
    stderr: &mut dyn WriteColor,
) -> i32 {
    let (_sources, _cell, spec) = match compile_spec(path, interrupt, stderr) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let aut = match automaton_of(&spec, stderr) {
        Ok(a) => a,
        Err(code) => return code,
    };
    // The fixed cost (the compiled cell, its conflict tables and the automaton) comes
    // before any state; on big cells it dwarfs `--max-states`' 100 bytes a state.
    if let Some(b) = crate::pipeline::resident_bytes().filter(|&b| b >= 100_000_000) {
        let _ = writeln!(
            stderr,
            "note: the compiled cell already takes {:.0} MB ({} conflicting motion pairs); the states come on top, about 100 bytes each",
            b as f64 / 1e6,
            spec.conflicts.len()
        );
    }
    let out = match analyse(&aut, max_states) {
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
        if !out.converged {
            let _ = writeln!(
                stdout,
                "  warning: value iteration did not converge everywhere"
            );
        }
    }
    i32::from(out.deadlocks > 0)
}
