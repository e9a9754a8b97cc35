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
}

pub fn run(a: &Args, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    let (path, output, props, interrupt) = (
        &a.file,
        a.output.as_deref(),
        a.props.as_deref(),
        a.interrupt,
    );
    let model = match a.model {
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
    let out = match emitted {
        Ok(out) => out,
        Err(diags) => {
            let _ = diagnostics::emit(stderr, &sources, &diags);
            return 1;
        }
    };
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
