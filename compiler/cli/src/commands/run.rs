//! `cellc run`: train a scheduler where needed, run N cycles under it, report the
//! seed's Table 4 columns (overall, average, min, max cycle time) and the best cycle's
//! schedule.

use std::io::Write;
use std::path::PathBuf;

use cellc::api::cycles::{Row, RunStats, run_cycles, schedule_table};
use cellc::api::schedulers::{SCHEDULERS, build};
use codespan_reporting::term::termcolor::WriteColor;
use serde::Serialize;

use crate::common::{prepare, usage_error as error, write_gantt};
use crate::progress::Terminal;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The cell file
    pub file: PathBuf,
    /// random, greedy, mcts, ql-paper, ql or optimal
    #[arg(long, default_value = "ql")]
    pub scheduler: String,
    /// Number of cycles (at least 1)
    #[arg(long, default_value_t = 2000, value_parser = crate::common::at_least_one)]
    pub cycles: u64,
    /// Override every robot's interruption probability, in [0, 1]
    #[arg(long)]
    pub interrupt: Option<f64>,
    /// Training episodes of the learned schedulers
    #[arg(long)]
    pub train_episodes: Option<u64>,
    /// Seed of every random choice
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write a Gantt chart of the best cycle here (SVG)
    #[arg(long)]
    pub gantt: Option<PathBuf>,
    /// Write the learning curve here (SVG)
    #[arg(long)]
    pub curve: Option<PathBuf>,
    /// Run the invariant monitor on every cycle and fail on any violation
    #[arg(long)]
    pub check: bool,
    /// Print the results as JSON on stdout
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct RunJson<'a> {
    scheduler: &'a str,
    interrupt: Option<f64>,
    #[serde(flatten)]
    stats: &'a RunStats,
    train_s: f64,
    schedule: Vec<Row>,
}

pub fn run(o: &Args, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    if o.curve.is_some()
        && !matches!(o.scheduler.as_str(), "ql" | "ql-paper")
        && SCHEDULERS.contains(&o.scheduler.as_str())
    {
        return error(
            stderr,
            &format!(
                "--curve: scheduler {} does not learn, so it has no learning curve (ql and ql-paper do)",
                o.scheduler.as_str()
            ),
        );
    }
    let (aut, ev) = match prepare(&o.file, o.interrupt, stderr) {
        Ok(x) => x,
        Err(c) => return c,
    };
    let mut written = Vec::new();
    let mut built = match build(&o.scheduler, &aut, &ev, o.train_episodes, o.seed, &Terminal) {
        Ok(b) => b,
        Err(e) => return error(stderr, &e),
    };
    if let Some(n) = &built.note {
        let _ = writeln!(stderr, "note: {n}");
    }
    let st = run_cycles(
        &aut,
        &mut *built.sched,
        o.cycles,
        o.seed,
        o.check,
        &Terminal,
    );
    let rows = schedule_table(&aut, &st.best_events);
    if let Some(g) = &o.gantt {
        let title = format!(
            "{}: best cycle under {} ({:.1} s)",
            aut.spec().name,
            o.scheduler.as_str(),
            st.min_s
        );
        match write_gantt(&aut, &title, &st.best_events, g) {
            Ok(n) => written.push(crate::common::wrote(g, n)),
            Err(e) => return error(stderr, &e),
        }
    }
    if let Some(c) = &o.curve {
        let svg = cellc::report::curve::curve_svg(
            &format!("{}: {} training", aut.spec().name, o.scheduler.as_str()),
            &built.curve,
        );
        if let Err(e) = std::fs::write(c, &svg) {
            return error(stderr, &format!("cannot write `{}`: {e}", c.display()));
        }
        written.push(crate::common::wrote(c, svg.len()));
    }
    if o.json {
        let out = RunJson {
            scheduler: o.scheduler.as_str(),
            interrupt: o.interrupt,
            stats: &st,
            train_s: built.train_s,
            schedule: rows,
        };
        let _ = serde_json::to_writer_pretty(&mut *stdout, &out);
        let _ = writeln!(stdout);
    } else {
        let _ = writeln!(
            stdout,
            "cell `{}`, scheduler {}, {} cycles",
            aut.spec().name,
            o.scheduler.as_str(),
            o.cycles
        );
        let _ = writeln!(stdout, "  completed   {}", st.completed);
        let _ = writeln!(stdout, "  overall     {:.1} s", st.overall_s);
        if st.completed == 0 {
            let _ = writeln!(stdout, "  average     - (no cycle completed)");
        } else {
            let _ = writeln!(stdout, "  average     {:.3} s", st.avg_s);
            let _ = writeln!(
                stdout,
                "  min / max   {:.1} s / {:.1} s",
                st.min_s, st.max_s
            );
        }
        let _ = writeln!(
            stdout,
            "  training    {:.3} s, run {:.3} s",
            built.train_s, st.run_s
        );
        if o.check {
            let _ = writeln!(
                stdout,
                "  monitor     {}",
                cellc::text::count(st.violations, "violation")
            );
        }
        if st.completed > 0 {
            let _ = writeln!(stdout, "best cycle ({:.1} s):", st.min_s);
            let _ = writeln!(
                stdout,
                "  {:<8} {:<12} {:>8} {:>8}",
                "robot", "task", "start", "end"
            );
            for r in &rows {
                let _ = writeln!(
                    stdout,
                    "  {:<8} {:<12} {:>8.1} {:>8.1}",
                    r.robot, r.task, r.start_s, r.end_s
                );
            }
        }
    }
    for w in &written {
        if o.json {
            let _ = writeln!(stderr, "{w}");
        } else {
            let _ = writeln!(stdout, "{w}");
        }
    }
    if o.check && st.violations > 0 {
        let _ = writeln!(
            stderr,
            "error: the monitor saw {} violations ({})",
            st.violations,
            st.first_violation.as_deref().unwrap_or("")
        );
        return 1;
    }
    if st.completed < st.cycles {
        let _ = writeln!(
            stderr,
            "warning: {} of {} cycles did not complete",
            st.cycles - st.completed,
            st.cycles
        );
    }
    0
}
