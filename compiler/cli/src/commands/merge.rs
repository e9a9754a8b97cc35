//! `cellc merge`: the parts written by `cellc verify --paths A..B --json` merged into
//! the report of the unsharded `cellc verify` ([`cellc::api::shard`] says how).

use std::io::Write;
use std::path::PathBuf;

use cellc::api::shard::{Merge, Merged, Part, merge};
use codespan_reporting::term::termcolor::WriteColor;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The parts (JSON files), in any order
    #[arg(required = true)]
    pub parts: Vec<PathBuf>,
    /// Print the results as JSON on stdout
    #[arg(long)]
    pub json: bool,
}

/// `cellc merge PARTS...`.
pub fn run(a: &Args, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    let (files, json) = (&a.parts, a.json);
    let mut parts = Vec::new();
    for f in files {
        let text = match std::fs::read_to_string(f) {
            Ok(t) => t,
            Err(e) => {
                let _ = writeln!(stderr, "error: cannot read `{}`: {e}", f.display());
                return 2;
            }
        };
        match serde_json::from_str::<Part>(&text) {
            Ok(p) => parts.push(p),
            Err(e) => {
                let _ = writeln!(
                    stderr,
                    "error: `{}` is not a part written by `cellc verify --paths A..B --json`: {e}",
                    f.display()
                );
                return 2;
            }
        }
    }
    let m = match merge(&parts) {
        Ok(m) => m,
        Err(e) => {
            let _ = writeln!(stderr, "error: {e}");
            return 1;
        }
    };
    if let Some((from, to)) = m.next_paths() {
        return incomplete(&m, &parts[0], (from, to), json, stdout, stderr);
    }
    let reports: Vec<_> = m
        .properties
        .into_iter()
        .filter_map(|p| match p {
            Merged::Done(rep) => Some(*rep),
            Merged::More { .. } => None,
        })
        .collect();
    super::verify::report(&m.cell, &reports, &m.options, (0.0, json), stdout, stderr)
}

/// The parts fit but do not cover what the properties need: say what each lacks and
/// the one range to run next (as JSON with `--json`); exit code 3.
fn incomplete(
    m: &Merge,
    first: &Part,
    (from, to): (u64, u64),
    json: bool,
    stdout: &mut dyn Write,
    stderr: &mut dyn WriteColor,
) -> i32 {
    let mut more = Vec::new();
    for (p, r) in m.properties.iter().zip(&first.properties) {
        let Merged::More {
            from,
            suggested,
            needed,
        } = p
        else {
            continue;
        };
        let why = match needed {
            Some(n) => format!("the estimate needs paths 0..{n}; paths {from}..{n} are in no part"),
            None => format!(
                "the SPRT has not decided on paths 0..{from}; about {suggested} more may decide it"
            ),
        };
        let _ = writeln!(stderr, "note: property `{}`: {why}", r.name);
        more.push(serde_json::json!({
            "property": r.name,
            "from": from,
            "suggested": suggested,
            "needed": needed,
        }));
    }
    let _ = writeln!(
        stderr,
        "incomplete: run `cellc verify CELL --json --paths {from}..{to}` with the parts' options (seed {}, scheduler {}) and merge every part again",
        m.options.seed, m.options.scheduler
    );
    if json {
        let out = serde_json::json!({
            "cell": m.cell,
            "complete": false,
            "next_paths": [from, to],
            "more": more,
        });
        let _ = serde_json::to_writer_pretty(&mut *stdout, &out);
        let _ = writeln!(stdout);
    }
    3
}
