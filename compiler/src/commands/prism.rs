//! `cellc prism`: the PRISM model and properties file of a cell.

use std::io::Write;
use std::path::Path;

use codespan_reporting::term::termcolor::WriteColor;

use crate::diagnostics;
use crate::lower::prism::{self, Cycles, ModelType, PrismOptions};
use crate::pipeline::{compile_spec, usage_error};

pub fn run(
    path: &Path,
    output: Option<&Path>,
    props: Option<&Path>,
    (model, cycles): (ModelType, Cycles),
    interrupt: Option<f64>,
    stdout: &mut dyn Write,
    stderr: &mut dyn WriteColor,
) -> i32 {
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
    let phase = crate::progress::Phase::start(&format!(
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
    if !out.warnings.is_empty() && !crate::pipeline::quiet() {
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
            written.push(crate::pipeline::wrote(p, out.model.len()));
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
        written.push(crate::pipeline::wrote(p, out.props.len()));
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
