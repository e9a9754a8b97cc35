//! `cellc evaluate`: the controller's action evaluation in the initial state (or after
//! a prefix of actions): per allowed action, the admissible lower bound and the greedy
//! rollout estimate of the remaining cycle time. Cheap: no search.

use std::io::Write;
use std::path::PathBuf;

use cell_runtime::model::automaton::Action;
use codespan_reporting::term::termcolor::WriteColor;
use serde::Serialize;

#[derive(Serialize)]
struct Row {
    action: String,
    lower_bound_s: f64,
    rollout_s: Option<f64>,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The cell file
    pub file: PathBuf,
    /// Evaluate the state after these actions, e.g. `assign(R00, t3),advance`
    #[arg(long)]
    pub after: Vec<String>,
    /// Override every robot's interruption probability, in [0, 1]
    #[arg(long)]
    pub interrupt: Option<f64>,
    /// Print the results as JSON on stdout
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: &Args, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    let (path, after, interrupt, json) = (&a.file, &a.after, a.interrupt, a.json);

    let (aut, ev) = match crate::common::prepare(path, interrupt, stderr) {
        Ok(x) => x,
        Err(c) => return c,
    };
    let mut s = aut.initial();
    let mut allowed: Vec<Action> = Vec::new();
    // Split at the commas outside parentheses: `assign(R00, t3),advance`.
    let joined = after.join(",");
    let mut names = Vec::new();
    let (mut depth, mut cur) = (0i32, String::new());
    for ch in joined.chars() {
        match ch {
            '(' => depth += 1,
            ')' => depth -= 1,
            ',' if depth <= 0 => {
                names.push(std::mem::take(&mut cur));
                continue;
            }
            _ => {}
        }
        cur.push(ch);
    }
    names.push(cur);
    for name in names.iter().map(|x| x.trim()).filter(|x| !x.is_empty()) {
        aut.allowed(&s, &mut allowed);
        let want = name.replace(' ', "");
        let Some(&a) = allowed
            .iter()
            .find(|&&a| aut.action_name(a).replace(' ', "") == want)
        else {
            let names: Vec<String> = allowed.iter().map(|&a| aut.action_name(a)).collect();
            let _ = writeln!(
                stderr,
                "error: `{name}` is not allowed here; allowed: {}",
                names.join(", ")
            );
            return 2;
        };
        // Interruptions off: the prefix is followed as planned.
        let (next, _) = ev.after(&s, a);
        s = next;
    }
    aut.allowed(&s, &mut allowed);
    let tick = aut.tick_s();
    let rows: Vec<Row> = ev
        .evaluate(&s, &allowed)
        .iter()
        .map(|e| Row {
            action: aut.action_name(e.action),
            lower_bound_s: e.lower_bound as f64 * tick,
            rollout_s: e.rollout.map(|x| x as f64 * tick),
        })
        .collect();
    if json {
        let _ = serde_json::to_writer_pretty(&mut *stdout, &rows);
        let _ = writeln!(stdout);
        return 0;
    }
    let _ = writeln!(
        stdout,
        "cell `{}`: remaining cycle time per allowed action (default ranking: rollout)",
        aut.spec().name
    );
    let _ = writeln!(
        stdout,
        "  {:<28} {:>12} {:>12}",
        "action", "lower bound", "rollout"
    );
    for r in &rows {
        let ro = r.rollout_s.map_or("-".to_string(), |x| format!("{x:.1} s"));
        let _ = writeln!(
            stdout,
            "  {:<28} {:>10.1} s {:>12}",
            r.action, r.lower_bound_s, ro
        );
    }
    if rows.is_empty() {
        let _ = writeln!(
            stdout,
            "  (no action allowed: the cycle is complete or deadlocked)"
        );
    }
    0
}
