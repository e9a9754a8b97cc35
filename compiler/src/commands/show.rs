//! `cellc show`: the checked and derived model as text or JSON.

use std::io::Write;
use std::path::Path;

use codespan_reporting::term::termcolor::WriteColor;

use crate::geometry::show::ConflictForm;
use crate::pipeline::{load, report_compiled, usage_error};
use crate::source::Sources;

/// `form`: how the JSON gives the conflict relation besides the counts per robot pair
/// (`--conflicts pairs`, the default, `grouped` or `counts`).
pub fn run(
    path: &Path,
    json: bool,
    form: ConflictForm,
    stdout: &mut dyn Write,
    stderr: &mut dyn WriteColor,
) -> i32 {
    let mut sources = Sources::new();
    let id = match load(&mut sources, path) {
        Ok(id) => id,
        Err(msg) => return usage_error(stderr, &msg),
    };
    let phase = crate::progress::Phase::start("compiling: check, tool paths, conflicts");
    let compiled = crate::pipeline::compile(&mut sources, id);
    drop(phase);
    if report_compiled(stderr, &sources, path, &compiled) > 0 {
        return 1;
    }
    let (Some(cell), Some(layout)) = (&compiled.cell, &compiled.layout) else {
        return usage_error(
            stderr,
            &format!(
                "`{}` holds no cell to run (it is a library, or declares nothing)",
                path.display()
            ),
        );
    };
    if json {
        let shown = crate::geometry::show::to_json(cell, layout, form);
        let _ = serde_json::to_writer_pretty(&mut *stdout, &shown);
        let _ = writeln!(stdout);
        let n = layout.stats.conflicts;
        if form == ConflictForm::Pairs && n >= 100_000 {
            let _ = writeln!(
                stderr,
                "note: {n} conflicting pairs listed; `--conflicts grouped` gives them grouped by motion (a tenth of the size), `--conflicts counts` only the counts per robot pair"
            );
        }
    } else {
        let _ = write!(stdout, "{}", crate::geometry::show::report(cell, layout));
    }
    0
}
