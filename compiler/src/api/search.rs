//! The schedule search and the best-case search with their live figures reported to a
//! [`Progress`]: expanded states, steps, the best schedule and the bound so far.
//!
//! A search within a step budget and without a time limit gives the same result every
//! time it runs ([`SearchOptions::max_steps`]), so a process runs each such search once:
//! `cellc compare` builds `ql`'s and `mcts`'s warm starts and the `optimal` scheduler
//! from one search of the cell, where it ran three. The last few results are kept,
//! each with the whole spec it was searched on (compared exactly, not by a hash).

use std::collections::VecDeque;
use std::sync::Mutex;

use cell_runtime::model::automaton::Automaton;
use cell_runtime::model::spec::CellSpec;
use cell_runtime::plan::search::{self, SearchOptions, SearchResult};

use super::progress::Progress;

/// The schedule search of `aut` (with `best_case`, the best-case search, which branches
/// on the interruptions' outcomes too), its figures reported to `progress`.
pub fn search_with_progress(
    aut: &Automaton,
    opts: &SearchOptions,
    best_case: bool,
    progress: &dyn Progress,
) -> Result<SearchResult, search::SearchError> {
    let tick = aut.tick_s();
    let what = if best_case {
        "best-case search"
    } else {
        "search"
    };
    let phase = progress.begin(&format!("{what}: seed schedules"), None);
    let mut show = |p: &search::Progress| {
        phase.message(format!(
            "{what}: {} expanded, {} of {} steps, best {}, bound {:.3} s",
            p.expanded,
            p.steps,
            opts.max_steps
                .map_or("unlimited".to_string(), |m| m.to_string()),
            p.incumbent_ticks
                .map_or("none".to_string(), |t| format!("{:.3} s", t as f64 * tick)),
            p.bound_ticks as f64 * tick
        ));
    };
    let repeatable = opts.max_steps.is_some() && opts.time_limit.is_none();
    if repeatable && let Some(r) = recall(aut.spec(), opts, best_case) {
        phase.message(format!(
            "{what}: the same search as before in this process, {} steps",
            r.steps
        ));
        return Ok(r);
    }
    let r = if best_case {
        search::best_case_with_progress(aut, opts, &mut show)
    } else {
        search::optimal_with_progress(aut, opts, &mut show)?
    };
    if repeatable {
        keep(aut.spec(), opts, best_case, &r);
    }
    Ok(r)
}

/// A search's inputs and its result.
type Done = (CellSpec, SearchOptions, bool, SearchResult);

/// The repeatable searches of this process, newest last.
static DONE: Mutex<VecDeque<Done>> = Mutex::new(VecDeque::new());

/// How many results are kept: few, as each holds a copy of its spec (its conflict
/// relation is megabytes on a large cell) and a long-running process (`serve
/// --reload`) may search cell after cell.
const KEPT: usize = 2;

fn recall(spec: &CellSpec, opts: &SearchOptions, best_case: bool) -> Option<SearchResult> {
    let done = DONE.lock().ok()?;
    let (.., r) = done
        .iter()
        .find(|(s, o, b, _)| *b == best_case && o == opts && s == spec)?;
    // No search ran: it took no time.
    Some(SearchResult {
        seconds: 0.0,
        ..r.clone()
    })
}

fn keep(spec: &CellSpec, opts: &SearchOptions, best_case: bool, r: &SearchResult) {
    if let Ok(mut done) = DONE.lock() {
        if done.len() >= KEPT {
            done.pop_front();
        }
        done.push_back((spec.clone(), *opts, best_case, r.clone()));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::api::compile::{automaton, compile_file};
    use crate::api::progress::Silent;

    #[test]
    fn a_repeatable_search_runs_once_and_a_timed_one_every_time() {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/small_glue.cell");
        let Ok(program) = compile_file(&path, Some(0.0)) else {
            panic!("small_glue does not compile");
        };
        let aut = automaton(&program.spec).expect("runs");
        let opts = SearchOptions {
            max_steps: Some(20_000),
            ..Default::default()
        };
        let first = search_with_progress(&aut, &opts, false, &Silent).unwrap();
        let again = search_with_progress(&aut, &opts, false, &Silent).unwrap();
        // The same answer, from the kept result (no time spent).
        assert_eq!(again.seconds, 0.0);
        assert_eq!(
            SearchResult {
                seconds: first.seconds,
                ..again.clone()
            },
            first
        );
        // Another budget, another cell (the interruptions on) or a time limit: searched.
        let other = SearchOptions {
            max_steps: Some(20_001),
            ..opts
        };
        assert!(recall(aut.spec(), &other, false).is_none());
        let stochastic = aut.with_interrupt(0.05);
        assert!(recall(stochastic.spec(), &opts, false).is_none());
        assert!(recall(aut.spec(), &opts, true).is_none());
        let timed = SearchOptions {
            time_limit: Some(std::time::Duration::from_secs(60)),
            ..opts
        };
        search_with_progress(&aut, &timed, false, &Silent).unwrap();
        assert!(recall(aut.spec(), &timed, false).is_none());
    }
}
