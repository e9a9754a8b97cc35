//! `cellc show`: the checked and derived model as text or JSON.

use std::io::Write;
use std::path::PathBuf;

use codespan_reporting::term::termcolor::WriteColor;

use crate::common::{report_diagnostics, usage_error};
use cellc::geometry::show::ConflictForm;
use cellc::pipeline::load;
use cellc::source::Sources;

/// `form`: how the JSON gives the conflict relation besides the counts per robot pair
/// (`--conflicts pairs`, the default, `grouped` or `counts`).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShowConflicts {
    Pairs,
    Grouped,
    Counts,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The cell file
    pub file: PathBuf,
    /// Print the model as JSON on stdout
    #[arg(long)]
    pub json: bool,
    /// In the JSON: `pairs` lists every conflicting pair, `grouped` the same grouped
    /// by motion (a tenth of the size), `counts` only the counts per robot pair
    #[arg(long, value_enum, default_value_t = ShowConflicts::Pairs)]
    pub conflicts: ShowConflicts,
}

pub fn run(a: &Args, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    let (path, json) = (&a.file, a.json);
    let form = match a.conflicts {
        ShowConflicts::Pairs => ConflictForm::Pairs,
        ShowConflicts::Grouped => ConflictForm::Grouped,
        ShowConflicts::Counts => ConflictForm::Counts,
    };

    let mut sources = Sources::new();
    let id = match load(&mut sources, path) {
        Ok(id) => id,
        Err(msg) => return usage_error(stderr, &msg),
    };
    let phase = crate::progress::Terminal.spinner("compiling: check, tool paths, conflicts");
    let compiled = cellc::pipeline::compile(&mut sources, id);
    drop(phase);
    if report_diagnostics(stderr, &sources, path, &compiled.diagnostics) > 0 {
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
        let shown = cellc::geometry::show::to_json(cell, layout, form);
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
        let _ = write!(stdout, "{}", cellc::geometry::show::report(cell, layout));
    }
    0
}
