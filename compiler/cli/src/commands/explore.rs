//! `cellc explore`: the exact analysis of [`cellc::api::explore`] (the explored state
//! space, and every property's exact value over one cycle) as a table or JSON.

use std::io::Write;
use std::path::PathBuf;

use cellc::api::explore::{PropertyJson, analyse_with_properties};
use codespan_reporting::term::termcolor::WriteColor;

use crate::common::{automaton_of, compile_spec};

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
        // A time and its relative error, printed as an absolute `± bound` in seconds.
        let show = |x: Option<f64>, e: Option<f64>| match (x, e) {
            (None, _) => "infinite".to_string(),
            (Some(v), Some(e)) => format!("{v:.6} s ± {:.1e} s", v * e),
            (Some(v), None) => format!("{v:.6} s ± unbounded"),
        };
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
            show(out.optimal_cycle_s, out.optimal_cycle_error)
        );
        let _ = writeln!(
            stdout,
            "  random cycle time      {} (uniform scheduler, the PRISM dtmc)",
            show(out.random_cycle_s, out.random_cycle_error)
        );
        let _ = writeln!(
            stdout,
            "  max P(collision)       {} ± {}",
            out.max_collision_probability,
            out.max_collision_probability_error
                .map_or("unbounded".into(), |e| format!("{e:.1e}"))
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
    // A value and its error (relative for an expected time, printed absolute).
    let num = |x: Option<f64>, e: Option<f64>, time: bool, err: bool| match (x, err) {
        (_, true) => "-".to_string(),
        (Some(v), _) => match e {
            Some(e) => format!("{v:.6} ± {:.1e}", if time { v * e } else { e }),
            None => format!("{v:.6} ± unbounded"),
        },
        (None, _) => "infinite".to_string(),
    };
    let rows: Vec<[String; 5]> = props
        .iter()
        .map(|p| {
            let err = p.error.is_some();
            let time = p.query.starts_with('R');
            [
                format!("{} = {}", p.name, p.query),
                num(p.min, p.min_error, time, err),
                num(p.max, p.max_error, time, err),
                num(p.random, p.random_error, time, err),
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
