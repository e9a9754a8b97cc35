//! `cellc prism`: the PRISM model and properties file of a cell.

use std::io::Write;
use std::path::{Path, PathBuf};

use codespan_reporting::term::termcolor::WriteColor;

use crate::common::{compile_spec, usage_error};
use cellc::diagnostics;
use cellc::lower::prism::{self, Cycles, ModelType, PrismOptions};

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PrismModel {
    Mdp,
    Dtmc,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PrismCycles {
    One,
    Repeat,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PrismFormat {
    Prism,
    Drn,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The cell file
    pub file: PathBuf,
    /// Write the model here instead of stdout
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Write the properties file here
    #[arg(long)]
    pub props: Option<PathBuf>,
    /// mdp: the scheduler's choices stay open; dtmc: resolved uniformly (the random policy)
    #[arg(long, value_enum, default_value_t = PrismModel::Mdp)]
    pub model: PrismModel,
    /// one: the model ends with the cycle (cycle_completed absorbing), as every
    /// property reads it; repeat: a reset starts the next cycle, and the properties
    /// are translated to speak of the first
    #[arg(long, value_enum, default_value_t = PrismCycles::One)]
    pub cycles: PrismCycles,
    /// Override every robot's interruption probability, in [0, 1]
    #[arg(long)]
    pub interrupt: Option<f64>,
    /// prism: the PRISM language; drn: the explored chain of one scheduler in Storm's
    /// explicit format (with the labels and the reward model "time"; the properties
    /// file is then the dtmc's)
    #[arg(long, value_enum, default_value_t = PrismFormat::Prism)]
    pub format: PrismFormat,
    /// With --format drn: the scheduler whose chain is written, built (and trained) as
    /// `cellc run` builds it (default random: the uniform chain, the PRISM dtmc)
    #[arg(long, value_enum)]
    pub scheduler: Option<crate::commands::verify::VerifyScheduler>,
    /// Training episodes of ql and ql-paper (default: as `cellc run`)
    #[arg(long)]
    pub episodes: Option<u64>,
    /// Seed of the scheduler's training and decisions
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// With --format drn: stop with a clear message beyond this many states
    #[arg(long, default_value_t = 20_000_000)]
    pub max_states: usize,
}

pub fn run(a: &Args, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    let (path, output, props, interrupt) = (
        &a.file,
        a.output.as_deref(),
        a.props.as_deref(),
        a.interrupt,
    );
    let drn = a.format == PrismFormat::Drn;
    if !drn && (a.scheduler.is_some() || a.episodes.is_some()) {
        return usage_error(
            stderr,
            "--scheduler and --episodes choose the chain of --format drn (the PRISM language keeps the choices open)",
        );
    }
    if drn && a.cycles == PrismCycles::Repeat {
        return usage_error(stderr, "--format drn writes one cycle (--cycles one)");
    }
    let model = match a.model {
        _ if drn => ModelType::Dtmc,
        PrismModel::Mdp => ModelType::Mdp,
        PrismModel::Dtmc => ModelType::Dtmc,
    };
    let cycles = match a.cycles {
        PrismCycles::One => Cycles::One,
        PrismCycles::Repeat => Cycles::Repeat,
    };

    let (sources, cell, spec) = match compile_spec(path, interrupt, stderr) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let opts = PrismOptions {
        model,
        cycles,
        shield: true,
        source_name: path.display().to_string(),
    };
    let phase = crate::progress::Terminal.spinner(&format!(
        "writing the PRISM model ({} conflicting motion pairs)",
        spec.conflicts.len()
    ));
    let emitted = prism::emit(&spec, &cell, &sources, &opts);
    drop(phase);
    let mut out = match emitted {
        Ok(out) => out,
        Err(diags) => {
            let _ = diagnostics::emit(stderr, &sources, &diags);
            return 1;
        }
    };
    if drn {
        match drn_text(a, &spec, stderr) {
            Ok(text) => out.model = text,
            Err(code) => return code,
        }
    }
    // W0702, W0703: what the properties file cannot give PRISM as written.
    if !out.warnings.is_empty() && !crate::common::quiet() {
        let _ = diagnostics::emit(stderr, &sources, &out.warnings);
    }
    let write_file = |p: &Path, text: &str, stderr: &mut dyn WriteColor| -> bool {
        match std::fs::write(p, text) {
            Ok(()) => true,
            Err(e) => {
                usage_error(stderr, &format!("cannot write `{}`: {e}", p.display()));
                false
            }
        }
    };
    // What was written goes to stdout when the model does not (as `plot` does), to
    // stderr otherwise; a large model on stdout gets its size said on stderr.
    let mut written = Vec::new();
    match output {
        Some(p) => {
            if !write_file(p, &out.model, stderr) {
                return 2;
            }
            written.push(crate::common::wrote(p, out.model.len()));
        }
        None => {
            let _ = write!(stdout, "{}", out.model);
            if out.model.len() >= 1_000_000 {
                let _ = writeln!(
                    stderr,
                    "note: the model is {:.1} MB",
                    out.model.len() as f64 / 1e6
                );
            }
        }
    }
    if let Some(p) = props {
        if !write_file(p, &out.props, stderr) {
            return 2;
        }
        written.push(crate::common::wrote(p, out.props.len()));
    }
    for w in &written {
        if output.is_some() {
            let _ = writeln!(stdout, "{w}");
        } else {
            let _ = writeln!(stderr, "{w}");
        }
    }
    0
}

/// The DRN text of the chain of `--scheduler` (random by default).
fn drn_text(
    a: &Args,
    spec: &cell_runtime::model::spec::CellSpec,
    stderr: &mut dyn WriteColor,
) -> Result<String, i32> {
    let aut = std::sync::Arc::new(crate::common::runnable_automaton(
        spec,
        a.interrupt,
        stderr,
    )?);
    let name = a.scheduler.map_or_else(
        || "random".to_string(),
        crate::commands::explore::scheduler_name,
    );
    let choice = cellc::api::chain::SchedulerChoice {
        name,
        episodes: a.episodes,
        seed: a.seed,
    };
    let space =
        cellc::api::chain::scheduler_space(&aut, a.max_states, &choice, &crate::progress::Terminal);
    let (space, _) = space.map_err(|e| {
        let _ = writeln!(
            stderr,
            "error: the chain of {} cannot be built: {e}",
            choice.name
        );
        1
    })?;
    let mut text = Vec::new();
    cell_runtime::analysis::drn::write_drn(&aut, &space.space, &mut text).map_err(|e| {
        let _ = writeln!(stderr, "error: {e}");
        1
    })?;
    Ok(String::from_utf8_lossy(&text).into_owned())
}
