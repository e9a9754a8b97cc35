//! `cellc merge`: the parts written by `cellc verify --paths A..B --json` merged into
//! the report of the unsharded `cellc verify` ([`cellc::api::shard`] says how).

use std::io::Write;
use std::path::PathBuf;

use cellc::api::shard::{Merged, Part, merge};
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
    let mut reports = Vec::new();
    for (p, r) in m.properties.into_iter().zip(&parts[0].properties) {
        match p {
            Merged::Done(rep) => reports.push(*rep),
            Merged::More { from, .. } => {
                let _ = writeln!(
                    stderr,
                    "error: property `{}`: the SPRT has not decided on paths 0..{from}; add parts from path {from} on",
                    r.name
                );
                return 1;
            }
        }
    }
    super::verify::report(&m.cell, &reports, &m.options, (0.0, json), stdout, stderr)
}
