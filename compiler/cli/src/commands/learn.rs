//! `cellc learn CELL JOURNAL... [--json] [--write OUT.cell]`: what the journals of the
//! running cell say of its parameters, against the cell file's values.

use std::io::Write;
use std::path::{Path, PathBuf};

use cell_runtime::control::learn::estimate::{Estimate, LEVEL};
use cell_runtime::control::learn::{Change, Learner, ParamKind, Parameter};
use cell_runtime::model::spec::CellSpec;
use codespan_reporting::term::termcolor::WriteColor;
use serde::Serialize;

use cellc::journal::{self, JournalSummary};
use cellc::model::Cell;
use cellc::source::Sources;

use crate::common::{compile_spec, report_diagnostics, usage_error};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The cell file
    pub file: PathBuf,
    /// Journals written by `cellc serve --journal`, read in order
    #[arg(required = true)]
    pub journals: Vec<PathBuf>,
    /// Print the parameters as JSON on stdout
    #[arg(long)]
    pub json: bool,
    /// Write the cell with the learned values in place of the flagged ones here
    #[arg(long, value_name = "OUT.cell")]
    pub write: Option<PathBuf>,
}

pub fn run(a: &Args, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    let (sources, cell, spec) = match compile_spec(&a.file, None, stderr) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let mut learner = Learner::new(&spec);
    let mut summaries = Vec::new();
    for path in &a.journals {
        let name = path.display().to_string();
        let bytes = match std::fs::read(path) {
            Ok(b) => b,
            Err(e) => return usage_error(stderr, &format!("cannot read `{name}`: {e}")),
        };
        match journal::read(&name, &bytes, &spec, &mut learner) {
            Ok(s) => {
                if let Some(line) = s.cut_off {
                    let _ = writeln!(
                        stderr,
                        "note: {name}:{line}: the last line is cut off (a crash while writing?); ignored"
                    );
                }
                summaries.push(s);
            }
            Err(e) => {
                let _ = writeln!(stderr, "error: {e}");
                return 1;
            }
        }
    }
    let params = learner.parameters();
    let significant = significant(&params);
    if a.json {
        let out = LearnJson {
            journals: summaries.iter().map(JournalJson::of).collect(),
            parameters: params
                .iter()
                .zip(&significant)
                .map(|(p, &sig)| ParamJson::of(&spec, p, sig))
                .collect(),
            changes: learner
                .changes()
                .iter()
                .map(|c| ChangeJson::of(&spec, c))
                .collect(),
        };
        let _ = serde_json::to_writer_pretty(&mut *stdout, &out);
        let _ = writeln!(stdout);
    } else {
        let _ = write!(
            stdout,
            "{}",
            report(&spec, &summaries, &params, &significant, learner.changes())
        );
    }
    if let Some(out) = a.write.as_deref() {
        // Only what stands the correction is written; the rest is said.
        let left: Vec<String> = params
            .iter()
            .zip(&significant)
            .filter(|(p, sig)| p.flagged && !**sig)
            .map(|(p, _)| param_name(&spec, p))
            .collect();
        if !left.is_empty() {
            let _ = writeln!(
                stderr,
                "note: left as they are, flagged but not significant after the Holm–Bonferroni correction over {} (family-wise {:.0} %): {}",
                cellc::text::count(tested(&params) as u64, "tested parameter"),
                100.0 * (1.0 - LEVEL),
                left.join(", ")
            );
        }
        let written: Vec<Parameter> = params
            .iter()
            .zip(&significant)
            .map(|(p, &sig)| Parameter {
                flagged: p.flagged && sig,
                ..p.clone()
            })
            .collect();
        return write_learned(&sources, &cell, &spec, &written, &a.file, out, stderr);
    }
    0
}

/// Every parameter `learner` estimates, as `--json` writes them (`serve --learn`'s
/// `learned` message to observers).
pub fn parameters_json(learner: &Learner) -> serde_json::Value {
    let spec = learner.spec();
    let params = learner.parameters();
    let significant = significant(&params);
    let list: Vec<ParamJson> = params
        .iter()
        .zip(&significant)
        .map(|(p, &sig)| ParamJson::of(spec, p, sig))
        .collect();
    serde_json::to_value(list).unwrap_or_default()
}

/// How many parameters have a test (enough data for a p-value).
fn tested(params: &[Parameter]) -> usize {
    params.iter().filter(|p| p.p_value.is_some()).count()
}

/// Per parameter, whether its cell value is rejected by Holm's correction over every
/// parameter tested, at the family-wise rate of the intervals (5 %): what `--write`
/// changes. Reading a hundred intervals at 95 % flags about five by chance alone; the
/// correction keeps the chance of writing any true value at most 5 %.
fn significant(params: &[Parameter]) -> Vec<bool> {
    let tested: Vec<(usize, f64)> = params
        .iter()
        .enumerate()
        .filter_map(|(i, p)| p.p_value.map(|v| (i, v)))
        .collect();
    let p_values: Vec<f64> = tested.iter().map(|&(_, v)| v).collect();
    let rejected = cell_runtime::control::learn::estimate::holm(&p_values, 1.0 - LEVEL);
    let mut out = vec![false; params.len()];
    for (&(i, _), r) in tested.iter().zip(rejected) {
        out[i] = r && params[i].flagged;
    }
    out
}

/// A parameter's name: `interrupt R00`, `duration R00 t3`, `move R00 home -> t3`.
pub fn param_name(spec: &CellSpec, p: &Parameter) -> String {
    let r = &spec.robots[p.robot];
    let loc = |l| r.task_at(l).map_or("home", |t| spec.tasks[t].name.as_str());
    match p.kind {
        ParamKind::Interrupt | ParamKind::Repair => format!("{} {}", p.kind.name(), r.name),
        ParamKind::Duration { task } => format!("duration {} {}", r.name, spec.tasks[task].name),
        ParamKind::Move { from, to } => format!("move {} {} -> {}", r.name, loc(from), loc(to)),
    }
}

fn value(kind: ParamKind, x: f64) -> String {
    match kind {
        ParamKind::Interrupt => format!("{:.2} %", 100.0 * x),
        _ => format!("{x:.2} s"),
    }
}

fn report(
    spec: &CellSpec,
    journals: &[JournalSummary],
    params: &[Parameter],
    significant: &[bool],
    changes: &[Change],
) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let (events, commands, cycles) = journals.iter().fold((0, 0, 0), |a, j| {
        (a.0 + j.events, a.1 + j.commands, a.2 + j.cycles)
    });
    let _ = writeln!(
        s,
        "cell {}: {} journal{}, {events} events, {commands} commands, {cycles} cycles",
        spec.name,
        journals.len(),
        if journals.len() == 1 { "" } else { "s" },
    );
    let ignored: u64 = journals.iter().map(|j| j.ignored).sum();
    if ignored > 0 {
        let _ = writeln!(s, "({ignored} records of other message types ignored)");
    }
    if params.is_empty() {
        let _ = writeln!(s, "nothing observed");
        return s;
    }
    let level = format!("{:.0} % interval", 100.0 * LEVEL);
    let names: Vec<String> = params.iter().map(|p| param_name(spec, p)).collect();
    let w = names
        .iter()
        .map(String::len)
        .max()
        .unwrap_or(0)
        .max("parameter".len());
    let _ = writeln!(
        s,
        "\n{:<w$}  {:>9}  {:>9}  {:<22}  {:>6}",
        "parameter", "declared", "estimate", level, "count"
    );
    for (i, (p, name)) in params.iter().zip(&names).enumerate() {
        let declared = value(p.kind, p.declared);
        match p.estimate {
            Estimate::Value {
                mean,
                low,
                high,
                count,
            } => {
                let interval = format!("[{}, {}]", value(p.kind, low), value(p.kind, high));
                let _ = writeln!(
                    s,
                    "{name:<w$}  {declared:>9}  {:>9}  {interval:<22}  {count:>6}{}",
                    value(p.kind, mean),
                    match (p.flagged, significant.get(i).copied().unwrap_or(false)) {
                        (true, true) => "  !!",
                        (true, false) => "  !",
                        _ => "",
                    }
                );
            }
            Estimate::NotEnough { count, needed } => {
                let _ = writeln!(
                    s,
                    "{name:<w$}  {declared:>9}  not enough data: {count} of the {needed} observations needed"
                );
            }
        }
    }
    let flagged = params.iter().filter(|p| p.flagged).count();
    let _ = writeln!(
        s,
        "\n! = the interval excludes the cell's value ({flagged} of {} parameters; at {:.0} %, about {:.0} in 100 are flagged by chance alone)",
        params.len(),
        100.0 * LEVEL,
        100.0 * (1.0 - LEVEL)
    );
    let _ = writeln!(
        s,
        "!! = also significant after the Holm–Bonferroni correction over the {} tested ({} of them; family-wise {:.0} %): what --write changes",
        tested(params),
        significant.iter().filter(|&&x| x).count(),
        100.0 * (1.0 - LEVEL)
    );
    let with_outliers: Vec<_> = params
        .iter()
        .zip(&names)
        .filter(|(p, _)| !p.outliers.is_empty())
        .collect();
    if !with_outliers.is_empty() {
        let _ = writeln!(
            s,
            "\noutliers (more than 3 times the median, not averaged):"
        );
        for (p, name) in with_outliers {
            let shown: Vec<String> = p
                .outliers
                .iter()
                .take(5)
                .map(|x| format!("{x:.2} s"))
                .collect();
            let _ = writeln!(
                s,
                "  {name}: {} of {} ({}{})",
                p.outliers.len(),
                p.observed,
                shown.join(", "),
                if p.outliers.len() > 5 { ", …" } else { "" }
            );
        }
    }
    if !changes.is_empty() {
        let _ = writeln!(s, "\nchanges of an interruption probability:");
        for c in changes {
            let _ = writeln!(
                s,
                "  {} at {:.1} s (its arrival {}): {} from {:.2} % to {:.2} % (estimate restarted from its last {} arrivals)",
                spec.robots[c.robot].name,
                c.time,
                c.arrival,
                c.direction.name(),
                100.0 * c.before,
                100.0 * c.after,
                c.since
            );
        }
    }
    s
}

#[derive(Serialize)]
struct LearnJson {
    journals: Vec<JournalJson>,
    parameters: Vec<ParamJson>,
    changes: Vec<ChangeJson>,
}

#[derive(Serialize)]
struct JournalJson {
    file: String,
    seed: u64,
    records: u64,
    events: u64,
    commands: u64,
    cycles: u64,
    ignored: u64,
    cut_off_line: Option<usize>,
}

impl JournalJson {
    fn of(j: &JournalSummary) -> JournalJson {
        JournalJson {
            file: j.file.clone(),
            seed: j.seed,
            records: j.records,
            events: j.events,
            commands: j.commands,
            cycles: j.cycles,
            ignored: j.ignored,
            cut_off_line: j.cut_off,
        }
    }
}

/// One parameter: the shape, plus `observed`, `outliers` and `needed`.
#[derive(Serialize)]
struct ParamJson {
    kind: &'static str,
    robot: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    task: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    from: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    to: Option<String>,
    declared: f64,
    /// `null` when there is not enough data.
    estimate: Option<f64>,
    low: Option<f64>,
    high: Option<f64>,
    /// Observations used (outliers left out).
    count: u64,
    flagged: bool,
    /// The two-sided p-value of the test that the cell's value is the true one
    /// (`null` without enough data).
    p_value: Option<f64>,
    /// Flagged, and the cell's value rejected by the Holm–Bonferroni correction over
    /// every tested parameter: what `--write` changes.
    significant: bool,
    /// Every observation, outliers included.
    observed: u64,
    outliers: Vec<f64>,
    /// Set when there is not enough data: how many observations are needed.
    #[serde(skip_serializing_if = "Option::is_none")]
    needed: Option<u64>,
}

impl ParamJson {
    fn of(spec: &CellSpec, p: &Parameter, significant: bool) -> ParamJson {
        let r = &spec.robots[p.robot];
        let loc = |l| {
            r.task_at(l)
                .map_or("home".to_string(), |t| spec.tasks[t].name.clone())
        };
        let (task, from, to) = match p.kind {
            ParamKind::Duration { task } => (Some(spec.tasks[task].name.clone()), None, None),
            ParamKind::Move { from, to } => (None, Some(loc(from)), Some(loc(to))),
            _ => (None, None, None),
        };
        let (estimate, low, high, needed) = match p.estimate {
            Estimate::Value {
                mean, low, high, ..
            } => (Some(mean), Some(low), Some(high), None),
            Estimate::NotEnough { needed, .. } => (None, None, None, Some(needed)),
        };
        ParamJson {
            kind: p.kind.name(),
            robot: r.name.clone(),
            task,
            from,
            to,
            declared: p.declared,
            estimate,
            low,
            high,
            count: p.estimate.count(),
            flagged: p.flagged,
            p_value: p.p_value,
            significant,
            observed: p.observed,
            outliers: p.outliers.clone(),
            needed,
        }
    }
}

#[derive(Serialize)]
struct ChangeJson {
    robot: String,
    time: f64,
    arrival: u64,
    direction: &'static str,
    before: f64,
    after: f64,
    since: u64,
}

impl ChangeJson {
    fn of(spec: &CellSpec, c: &Change) -> ChangeJson {
        ChangeJson {
            robot: spec.robots[c.robot].name.clone(),
            time: c.time,
            arrival: c.arrival,
            direction: c.direction.name(),
            before: c.before,
            after: c.after,
            since: c.since,
        }
    }
}

/// Write the learned cell to `out` and check it; the exit code.
fn write_learned(
    sources: &Sources,
    cell: &Cell,
    spec: &CellSpec,
    params: &[Parameter],
    input: &Path,
    out: &Path,
    stderr: &mut dyn WriteColor,
) -> i32 {
    let rewritten = match cellc::rewrite::learned_text(
        sources.text(cell.file),
        cell.file,
        cell,
        spec,
        params,
    ) {
        Ok(r) => r,
        Err(msg) => {
            let _ = writeln!(stderr, "error: cannot rewrite `{}`: {msg}", input.display());
            return 1;
        }
    };
    if let Err(e) = std::fs::write(out, &rewritten.text) {
        return usage_error(stderr, &format!("cannot write `{}`: {e}", out.display()));
    }
    for s in &rewritten.skipped {
        let _ = writeln!(stderr, "note: left as it is: {s}");
    }
    let _ = writeln!(
        stderr,
        "wrote {}: {} changed{}",
        out.display(),
        cellc::text::count(rewritten.changed.len() as u64, "value"),
        if rewritten.changed.is_empty() {
            ""
        } else {
            ":"
        }
    );
    for c in &rewritten.changed {
        let _ = writeln!(stderr, "  {c}");
    }
    // The written cell must check clean (from its own folder: relative imports are
    // resolved from there).
    let mut check_sources = Sources::new();
    let id = match cellc::pipeline::load(&mut check_sources, out) {
        Ok(id) => id,
        Err(msg) => return usage_error(stderr, &msg),
    };
    let compiled = cellc::pipeline::compile(&mut check_sources, id);
    if report_diagnostics(stderr, &check_sources, out, &compiled.diagnostics) > 0 {
        let _ = writeln!(
            stderr,
            "error: the written cell `{}` does not check clean (a relative import is resolved from its folder)",
            out.display()
        );
        return 1;
    }
    0
}
