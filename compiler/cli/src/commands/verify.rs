//! `cellc verify`: every property of a cell by statistical model checking
//! ([`cellc::api::verify`] says how each kind of property is answered), under the
//! random scheduler or the one you deploy, as a table or JSON; with `--paths A..B`
//! one shard of it for `cellc merge`.

use std::io::Write;
use std::path::PathBuf;

use cellc::api::schedulers::{Deployed, build};
use cellc::api::verify::{Method, PropertyReport, VerifyOptions, verify_cell};
use codespan_reporting::term::termcolor::WriteColor;
use serde::Serialize;

use crate::common::{compile_spec, runnable_automaton, usage_error};
use crate::progress::Terminal;

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum VerifyScheduler {
    Random,
    Greedy,
    Mcts,
    QlPaper,
    Ql,
    Optimal,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum VerifyMethod {
    Sprt,
    Ci,
    Apmc,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The cell file
    pub file: PathBuf,
    /// The scheduler whose paths are sampled: random (the PRISM dtmc), or the one you
    /// deploy, built (and trained) as `cellc run` builds it
    #[arg(long, value_enum, default_value_t = VerifyScheduler::Random)]
    pub scheduler: VerifyScheduler,
    /// Training episodes of ql and ql-paper (default: as `cellc run`)
    #[arg(long)]
    pub episodes: Option<u64>,
    /// For `P >= p`: sprt (default), or an estimate compared to the bound (ci:
    /// Student-t, apmc: Chernoff-Hoeffding); for `P =?`: apmc (default) or ci
    #[arg(long, value_enum)]
    pub method: Option<VerifyMethod>,
    /// SPRT: probability of rejecting a bound that holds
    #[arg(long, default_value_t = 0.01)]
    pub alpha: f64,
    /// SPRT: probability of accepting a bound that does not hold
    #[arg(long, default_value_t = 0.01)]
    pub beta: f64,
    /// SPRT: half-width of the indifference region around the bound
    #[arg(long, default_value_t = 0.01)]
    pub delta: f64,
    /// Confidence of the estimates' intervals
    #[arg(long, default_value_t = 0.99)]
    pub confidence: f64,
    /// Half-width of a probability estimate's interval (sets the number of paths,
    /// also for `R =?`)
    #[arg(long, default_value_t = 0.01)]
    pub width: f64,
    /// Cut a path off after this many actions (reported, never counted)
    #[arg(long, default_value_t = 10_000)]
    pub max_path: u64,
    /// Seed of every random choice
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Override every robot's interruption probability, in [0, 1]
    #[arg(long)]
    pub interrupt: Option<f64>,
    /// Run the independent invariant monitor on every sampled path
    #[arg(long)]
    pub check: bool,
    /// Print the results as JSON on stdout
    #[arg(long)]
    pub json: bool,
    /// Simulate only paths A..B and print their partial statistics as JSON, for
    /// `cellc merge` (sharded runs: Slurm or Kubernetes array jobs)
    #[arg(long, value_name = "A..B", value_parser = parse_range, requires = "json")]
    pub paths: Option<(u64, u64)>,
}

#[derive(Serialize)]
struct VerifyJson<'a> {
    cell: &'a str,
    scheduler: &'a str,
    /// Seconds spent building (training) the scheduler before sampling.
    train_s: f64,
    seed: u64,
    properties: &'a [PropertyReport],
}

impl Args {
    /// The verification's options, as the library takes them.
    pub fn options(&self) -> VerifyOptions {
        VerifyOptions {
            method: self.method.map(|m| match m {
                VerifyMethod::Sprt => Method::Sprt,
                VerifyMethod::Ci => Method::Ci,
                VerifyMethod::Apmc => Method::Apmc,
            }),
            alpha: self.alpha,
            beta: self.beta,
            delta: self.delta,
            confidence: self.confidence,
            width: self.width,
            max_path: self.max_path,
            seed: self.seed,
            interrupt: self.interrupt,
            check: self.check,
            scheduler: clap::ValueEnum::to_possible_value(&self.scheduler)
                .map_or("random".into(), |v| v.get_name().to_string()),
            episodes: self.episodes,
        }
    }
}

/// `cellc verify FILE`.
pub fn run(a: &Args, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    let o = a.options();
    if let Err(e) = o.validate() {
        let flag = e.option.replace('_', "-");
        return usage_error(stderr, &format!("--{flag} {}", e.problem));
    }
    let (_sources, cell, spec) = match compile_spec(&a.file, o.interrupt, stderr) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let aut = match runnable_automaton(&spec, o.interrupt, stderr) {
        Ok(a) => std::sync::Arc::new(a),
        Err(code) => return code,
    };
    // The scheduler is built (trained) once, as `cellc run` builds it.
    let ev = std::sync::Arc::new(cell_runtime::sched::Evaluator::new(&aut));
    let built = match build(&o.scheduler, &aut, &ev, o.episodes, o.seed, &Terminal) {
        Ok(b) => b,
        Err(e) => return usage_error(stderr, &e),
    };
    let sched = Deployed(built.sched);
    if let Some((from, to)) = a.paths {
        let part = cellc::api::shard::part(&aut, &sched, &cell, &o, from..to, None);
        return write_part(&part, stdout);
    }
    let reports = verify_cell(&aut, &sched, &cell, &o);
    let code = report(
        &cell.name,
        &reports,
        &o,
        (built.train_s, a.json),
        stdout,
        stderr,
    );
    if cell.properties.is_empty() {
        let _ = writeln!(stderr, "warning: cell `{}` has no properties", cell.name);
    }
    code
}

fn result_text(r: &PropertyReport) -> String {
    match (&r.result, &r.error) {
        (_, Some(_)) => "undecided".into(),
        (serde_json::Value::Bool(b), _) => b.to_string(),
        (serde_json::Value::Number(x), _) => {
            let x = x.as_f64().unwrap_or(f64::NAN);
            match r.interval {
                Some([lo, hi]) => format!("{x:.6} [{lo:.6}, {hi:.6}]"),
                None => format!("{x:.6}"),
            }
        }
        _ => "infinite".into(),
    }
}

/// Print the reports (a table, or JSON, as `o.json` says) and the errors and warnings;
/// the exit code. `train_s`: the seconds spent building the scheduler.
pub fn report(
    cell: &str,
    reports: &[PropertyReport],
    o: &VerifyOptions,
    (train_s, json): (f64, bool),
    stdout: &mut dyn Write,
    stderr: &mut dyn WriteColor,
) -> i32 {
    if json {
        let out = VerifyJson {
            cell,
            scheduler: &o.scheduler,
            train_s,
            seed: o.seed,
            properties: reports,
        };
        let _ = serde_json::to_writer_pretty(&mut *stdout, &out);
        let _ = writeln!(stdout);
    } else {
        print_table(cell, reports, o, train_s, stdout);
    }
    let mut code = 0;
    for r in reports {
        if let Some(e) = &r.error {
            let _ = writeln!(stderr, "error: property `{}`: {e}", r.name);
            code = 1;
        }
        if r.cut_off > 0 && r.error.is_none() {
            let _ = writeln!(
                stderr,
                "warning: property `{}`: {} paths were cut off at {} actions",
                r.name, r.cut_off, o.max_path
            );
        }
        if r.failed {
            code = 1;
        }
        if let Some(v) = r.violations.filter(|&v| v > 0) {
            let _ = writeln!(
                stderr,
                "error: property `{}`: the invariant monitor saw {v} violation{} on the sampled paths; first: {}",
                r.name,
                if v == 1 { "" } else { "s" },
                r.first_violation.as_deref().unwrap_or("?")
            );
            code = 1;
        }
    }
    code
}

fn print_table(
    cell: &str,
    reports: &[PropertyReport],
    o: &VerifyOptions,
    train_s: f64,
    out: &mut dyn Write,
) {
    let trained = if train_s >= 0.0005 {
        format!(" (built in {train_s:.2} s)")
    } else {
        String::new()
    };
    let _ = writeln!(
        out,
        "cell `{cell}`: statistical model checking, {} scheduler{trained}, seed {}{}",
        o.scheduler,
        o.seed,
        if o.check {
            ", invariant monitor on"
        } else {
            ""
        }
    );
    let rows: Vec<[String; 9]> = reports
        .iter()
        .map(|r| {
            [
                format!("{} = {}", r.name, r.query),
                r.method.to_string(),
                result_text(r),
                format!("{}", r.confidence),
                r.iterations.to_string(),
                format!("{:.1}", r.path_length.avg),
                r.path_length.min.to_string(),
                r.path_length.max.to_string(),
                format!("{:.2} ms", r.seconds * 1e3),
            ]
        })
        .collect();
    let head = [
        "property",
        "method",
        "result",
        "confidence",
        "paths",
        "avg len",
        "min",
        "max",
        "time",
    ];
    let mut w: Vec<usize> = head.iter().map(|h| h.chars().count()).collect();
    for row in &rows {
        for (i, c) in row.iter().enumerate() {
            w[i] = w[i].max(c.chars().count());
        }
    }
    let line = |cells: Vec<&str>, out: &mut dyn Write| {
        let mut s = String::new();
        for (i, c) in cells.iter().enumerate() {
            let pad = w[i] - c.chars().count();
            if i == 0 || i == 2 || i == 1 {
                s.push_str(c);
                s.push_str(&" ".repeat(pad));
            } else {
                s.push_str(&" ".repeat(pad));
                s.push_str(c);
            }
            s.push_str("  ");
        }
        let _ = writeln!(out, "{}", s.trim_end());
    };
    line(head.to_vec(), out);
    for row in &rows {
        line(row.iter().map(String::as_str).collect(), out);
    }
}

/// Parse `A..B` (`A < B`) for `--paths`.
pub fn parse_range(s: &str) -> Result<(u64, u64), String> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| format!("`{s}` is not a range `A..B`"))?;
    let a: u64 = a
        .trim()
        .parse()
        .map_err(|_| format!("`{a}` is not a path number"))?;
    let b: u64 = b
        .trim()
        .parse()
        .map_err(|_| format!("`{b}` is not a path number"))?;
    if a >= b {
        return Err(format!("the range {a}..{b} is empty"));
    }
    Ok((a, b))
}

/// `cellc verify --paths A..B`: write the part as JSON.
pub fn write_part(p: &cellc::api::shard::Part, stdout: &mut dyn Write) -> i32 {
    let _ = serde_json::to_writer(&mut *stdout, p);
    let _ = writeln!(stdout);
    0
}
