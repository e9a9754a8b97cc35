//! `cellc plot`: the cell from above and from the side, as SVG.

use std::io::Write;
use std::path::Path;

use codespan_reporting::term::termcolor::WriteColor;

use crate::pipeline::{load, report_compiled, usage_error};
use crate::source::Sources;

pub fn run(path: &Path, output: &Path, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    let mut sources = Sources::new();
    let id = match load(&mut sources, path) {
        Ok(id) => id,
        Err(msg) => return usage_error(stderr, &msg),
    };
    let compiled = crate::pipeline::compile_for_plot(&mut sources, id);
    let errors = report_compiled(stderr, &sources, path, &compiled);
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
    let svg = crate::geometry::plot::svg(cell, layout);
    if let Err(e) = std::fs::write(output, svg) {
        return usage_error(stderr, &format!("cannot write `{}`: {e}", output.display()));
    }
    let _ = writeln!(stdout, "wrote {}", output.display());
    i32::from(errors > 0)
}
