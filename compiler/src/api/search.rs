//! The schedule search and the best-case search with their live figures reported to a
//! [`Progress`]: expanded states, steps, the best schedule and the bound so far.

use cell_runtime::model::automaton::Automaton;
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
    if best_case {
        Ok(search::best_case_with_progress(aut, opts, &mut show))
    } else {
        search::optimal_with_progress(aut, opts, &mut show)
    }
}
