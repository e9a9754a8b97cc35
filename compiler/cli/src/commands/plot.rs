//! `cellc plot`: the cell from above and from the side, as SVG.

use std::io::Write;
use std::path::PathBuf;

use codespan_reporting::term::termcolor::WriteColor;

use crate::common::{report_diagnostics, usage_error};
use cellc::pipeline::load;
use cellc::source::Sources;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The cell file
    pub file: PathBuf,
    /// Where to write the SVG
    #[arg(short, long, default_value = "cell.svg")]
    pub output: PathBuf,
}

pub fn run(a: &Args, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    let (path, output) = (&a.file, &a.output);

    let mut sources = Sources::new();
    let id = match load(&mut sources, path) {
        Ok(id) => id,
        Err(msg) => return usage_error(stderr, &msg),
    };
    let compiled = cellc::pipeline::compile_for_plot(&mut sources, id);
    let errors = report_diagnostics(stderr, &sources, path, &compiled.diagnostics);
    let (Some(cell), Some(layout)) = (&compiled.cell, &compiled.layout) else {
        return if errors > 0 {
            1
        } else {
            usage_error(
                stderr,
                &format!(
                    "`{}` holds no cell to run (it is a library, or declares nothing)",
                    path.display()
                ),
            )
        };
    };
    let svg = cellc::geometry::plot::svg(cell, layout);
    if let Err(e) = std::fs::write(output, svg) {
        return usage_error(stderr, &format!("cannot write `{}`: {e}", output.display()));
    }
    let _ = writeln!(stdout, "wrote {}", output.display());
    i32::from(errors > 0)
}
