//! `cellc explore`: the exact analysis of [`cellc::api::explore`] (the explored state
//! space, and every property's exact value over one cycle) as a table or JSON.

use std::io::Write;
use std::path::PathBuf;

use crate::progress::Terminal;
use cellc::api::explore::{PropertyJson, analyse_with_properties};
use codespan_reporting::term::termcolor::WriteColor;

use crate::common::{automaton_of, compile_spec};
use cell_runtime::analysis::explore::ExploreError;
use cellc::api::chain::{SchedulerChoice, analyse_scheduler};
use cellc::api::explore::ExploreJson;
use cellc::api::partial::analyse_partial;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The cell file
    pub file: PathBuf,
    /// Stop with a clear message beyond this many states (bounds the memory of the
    /// state space: roughly 100 bytes a state, on top of the compiled cell's fixed
    /// cost, which is printed when it exceeds 100 MB)
    #[arg(long, default_value_t = 20_000_000)]
    pub max_states: usize,
    /// When the MDP has more than --max-states states: the states the partial
    /// exploration that bounds the optimum may use (more gives a tighter upper end, in
    /// proportion more time and memory: 2 M take about 20 s and 400 MB on the underbody
    /// cell, 20 M five minutes and 2.7 GB)
    #[arg(long, default_value_t = 2_000_000)]
    pub bound_states: usize,
    /// Override every robot's interruption probability, in [0, 1]
    #[arg(long)]
    pub interrupt: Option<f64>,
    /// Print the results as JSON on stdout
    #[arg(long)]
    pub json: bool,
    /// The chain of one scheduler, built (and trained) as `cellc run` builds it:
    /// its exact expected cycle time, properties and cycle-time distribution (random:
    /// the uniform scheduler over the whole MDP)
    #[arg(long, value_enum)]
    pub scheduler: Option<crate::commands::verify::VerifyScheduler>,
    /// Training episodes of ql and ql-paper (default: as `cellc run`)
    #[arg(long, requires = "scheduler")]
    pub episodes: Option<u64>,
    /// Seed of the scheduler's training and decisions
    #[arg(long, default_value_t = 0, requires = "scheduler")]
    pub seed: u64,
    /// With --scheduler: write the cycle time's CDF beside the cycle bound as SVG here
    #[arg(long, requires = "scheduler")]
    pub plot: Option<PathBuf>,
}

/// The value-enum name of a scheduler (`ql-paper`, ...).
pub fn scheduler_name(s: crate::commands::verify::VerifyScheduler) -> String {
    clap::ValueEnum::to_possible_value(&s)
        .map(|v| v.get_name().to_string())
        .unwrap_or_default()
}

pub fn run(a: &Args, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    let (path, max_states, interrupt, json) = (&a.file, a.max_states, a.interrupt, a.json);

    let (_sources, cell, spec) = match compile_spec(path, interrupt, stderr) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let aut = match automaton_of(&spec, stderr) {
        Ok(a) => std::sync::Arc::new(a),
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
    let analysed = match a.scheduler {
        None => match analyse_with_properties(&aut, max_states, Some((&cell, &spec))) {
            // Too large to explore whole: a proved interval on the optimum instead.
            Err(
                e @ (ExploreError::TooManyStates { .. } | ExploreError::ProvablyTooMany { .. }),
            ) => {
                drop(phase);
                let _ = writeln!(
                    stderr,
                    "note: {e}: bounding the optimum from the part of the MDP the greedy scheduler makes most likely (at most {} states, --bound-states)",
                    a.bound_states
                );
                let phase = Terminal.spinner("bounding the optimum over all schedulers");
                let r =
                    analyse_partial(&aut, a.bound_states, &e.to_string(), Some(&cell), &Terminal);
                drop(phase);
                return finish_partial(&spec.name, r, json, stdout, stderr);
            }
            r => r.map_err(|e| e.to_string()),
        },
        Some(s) => {
            let choice = SchedulerChoice {
                name: scheduler_name(s),
                episodes: a.episodes,
                seed: a.seed,
            };
            analyse_scheduler(&aut, max_states, &choice, Some((&cell, &spec)), &Terminal)
        }
    };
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
    if let (Some(plot), Some(cdf)) = (&a.plot, &out.cycle_cdf) {
        let bound = cellc::api::cdf::cycle_bound_s(&aut);
        let svg = cellc::api::cdf::cdf_svg(&spec.name, &out, cdf, bound);
        if let Err(e) = std::fs::write(plot, &svg) {
            let _ = writeln!(stderr, "error: cannot write {}: {e}", plot.display());
            return 1;
        }
        let _ = writeln!(stderr, "{}", crate::common::wrote(plot, svg.len()));
    }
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
        if let Some(name) = &out.scheduler {
            let _ = writeln!(
                stdout,
                "  {name} cycle time{}{} (the chain of {name}, exact)",
                " ".repeat(11usize.saturating_sub(name.len())),
                show(out.scheduler_cycle_s, out.scheduler_cycle_error)
            );
            if let Some(c) = out.chain.as_ref().filter(|c| c.frontier > 0) {
                print_chain(c, stdout);
            }
            if let Some(d) = &out.cycle_distribution {
                print_distribution(d, stdout);
            }
        }
        if out.scheduler.is_none() || out.optimal_cycle_s.is_some() {
            let _ = writeln!(
                stdout,
                "  optimal cycle time     {} (Rmin, best scheduler)",
                show(out.optimal_cycle_s, out.optimal_cycle_error)
            );
        }
        if out.scheduler.is_none() || out.random_cycle_s.is_some() {
            let _ = writeln!(
                stdout,
                "  random cycle time      {} (uniform scheduler, the PRISM dtmc)",
                show(out.random_cycle_s, out.random_cycle_error)
            );
        }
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
            let chain = out.scheduler.as_deref().filter(|&s| s != "random");
            print_properties(&out.properties, chain, stdout);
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

/// The report of a cell too large to explore whole: the interval on the optimum.
fn finish_partial(
    name: &str,
    r: Result<ExploreJson, String>,
    json: bool,
    stdout: &mut dyn Write,
    stderr: &mut dyn WriteColor,
) -> i32 {
    let out = match r {
        Ok(out) => out,
        Err(e) => {
            let _ = writeln!(stderr, "error: bounding the optimum stopped: {e}");
            return 1;
        }
    };
    if json {
        let _ = serde_json::to_writer_pretty(&mut *stdout, &out);
        let _ = writeln!(stdout);
        return 0;
    }
    let (Some([lo, hi]), Some(p)) = (out.optimal_cycle_interval, &out.partial) else {
        return 1;
    };
    let show = |x: Option<f64>| x.map_or("unbounded".to_string(), |v| format!("{v:.6} s"));
    let _ = writeln!(
        stdout,
        "cell `{name}`: bounds on the optimum ({})",
        p.reason
    );
    let _ = writeln!(
        stdout,
        "  optimal cycle time     in [{}, {}] (proved, best scheduler)",
        show(lo),
        show(hi)
    );
    let _ = writeln!(
        stdout,
        "  explored               {} states, {} of them unexpanded, the most likely under {} first",
        out.states, p.frontier, p.guide
    );
    let _ = writeln!(stdout, "  lower end              {}", p.lower_from);
    let _ = writeln!(stdout, "  upper end              {}", p.upper_from);
    if p.fallback_stuck > 0 {
        let _ = writeln!(
            stdout,
            "  fallback stuck         in {} unexpanded states (valued infinite there)",
            p.fallback_stuck
        );
    }
    let _ = writeln!(
        stdout,
        "  time                   {:.3} s; {:.1} MB of model",
        out.explore_seconds,
        out.model_bytes as f64 / 1e6
    );
    let ends = |iv: Option<[Option<f64>; 2]>| match iv {
        Some([lo, hi]) => format!(
            "[{}, {}]",
            lo.map_or("infinite".into(), |v| format!("{v:.6}")),
            hi.map_or("unbounded".into(), |v| format!("{v:.6}"))
        ),
        None => "-".into(),
    };
    if !out.properties.is_empty() {
        let _ = writeln!(
            stdout,
            "  properties (proved intervals over all schedulers; seconds for R)"
        );
    }
    for p in &out.properties {
        let verdict = match (p.holds, &p.error) {
            (_, Some(e)) => format!("error: {e}"),
            (Some(true), _) => "; holds for every scheduler".into(),
            (Some(false), _) => "; fails for some scheduler".into(),
            (None, _) if !p.query.starts_with("P =?") && p.query.starts_with('P') => {
                "; undecided by these bounds".into()
            }
            (None, _) => "".into(),
        };
        let _ = writeln!(
            stdout,
            "    {} = {}: min in {}, max in {}{verdict}",
            p.name,
            p.query,
            ends(p.min_interval),
            ends(p.max_interval)
        );
    }
    0
}

/// The properties as a table: min and max over schedulers, random, and the verdict.
/// `chain`: the scheduler whose chain was explored (one choice a state, so min, max and
/// random are all its value, and one column shows it).
fn print_properties(props: &[PropertyJson], chain: Option<&str>, out: &mut dyn Write) {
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
    // Over all schedulers every column; under one scheduler's chain (min = max =
    // random) its value and the verdict.
    let (title, keep, head): (String, &[usize], Vec<&str>) = match chain {
        None => (
            "  properties (exact; min and max over all schedulers, random = the PRISM dtmc):"
                .into(),
            &[0, 1, 2, 3, 4],
            head.to_vec(),
        ),
        Some(name) => (
            format!("  properties (exact, under {name}):"),
            &[0, 1, 4],
            vec![head[0], name, head[4]],
        ),
    };
    let mut w: Vec<usize> = head.iter().map(|h| h.chars().count()).collect();
    for row in &rows {
        for (k, &i) in keep.iter().enumerate() {
            w[k] = w[k].max(row[i].chars().count());
        }
    }
    // The numbers (columns 1 to 3 of the full table) are right-aligned.
    let line = |cells: &[&str], out: &mut dyn Write| {
        let mut s = String::from("  ");
        for (k, c) in cells.iter().enumerate() {
            let pad = " ".repeat(w[k] - c.chars().count());
            if (1..4).contains(&keep[k]) {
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
    let _ = writeln!(out, "{title}");
    line(&head, out);
    for r in &rows {
        line(
            &keep.iter().map(|&i| r[i].as_str()).collect::<Vec<_>>(),
            out,
        );
    }
}

/// The cycle time's distribution, one line of quantiles and one of its bounds.
/// How deep a chain explored in part goes, and what bounds the rest.
fn print_chain(c: &cellc::api::explore::ChainJson, stdout: &mut dyn Write) {
    let _ = writeln!(
        stdout,
        "  explored               every state reached with at most {} interruptions; {} states beyond (probability <= {:.1e}) bounded for every scheduler{}",
        c.max_interruptions.unwrap_or(0),
        c.frontier,
        c.frontier_probability,
        if c.deadlock_free {
            " (no state deadlocks: proved)"
        } else {
            ""
        }
    );
}

fn print_distribution(d: &cellc::api::explore::DistributionJson, out: &mut dyn Write) {
    let f = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.3}"));
    let _ = writeln!(
        out,
        "  cycle time (s)         min {}  p50 {}  p90 {}  p99 {}  p99.9 {}  max {}",
        f(d.min),
        f(d.p50),
        f(d.p90),
        f(d.p99),
        f(d.p999),
        d.max.map_or("unbounded".to_string(), |v| format!("{v:.3}"))
    );
    let _ = writeln!(
        out,
        "                         mean {}  std {}; P(never completes) {:.3e}; probability unaccounted {:.1e}{}",
        f(d.mean),
        f(d.std),
        d.stuck,
        d.left,
        if d.quantiles_exact {
            ""
        } else {
            " (moves some quantile)"
        }
    );
}
