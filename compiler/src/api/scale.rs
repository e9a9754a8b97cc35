//! How the stochastic fall-backs (the exact MDP, the re-planning policy and its
//! simulation) scale their sizes to the cell: full sizes up to [`FULL_SIZE`] robots x
//! tasks, less past it, so that each phase takes seconds at 10 x 40 and stays bounded
//! at 20 x 200. Sizes depend on the cell alone, never on the machine.

use cell_runtime::model::automaton::Automaton;

/// Stochastic cells up to this many states get the exact MDP policy as `optimal`.
pub const EXACT_STATES: usize = 2_000_000;
/// Expanded states per re-plan of the re-planning policy, on cells up to [`FULL_SIZE`].
pub const REPLAN_BUDGET: u64 = 2000;
/// Cycles simulated for the re-planning policy's mean, on cells up to [`FULL_SIZE`]
/// robots x tasks (scaled down past it, never below 50).
pub const REPLAN_CYCLES: u64 = 2000;

/// Robots x tasks up to which the stochastic fall-backs keep their full sizes; the
/// underbody cell is 4 x 12 = 48.
pub const FULL_SIZE: u64 = 100;

/// `full` on cells up to [`FULL_SIZE`] robots x tasks; past it, `full` over the cell's
/// size in units of [`FULL_SIZE`] to the power `power`, never below `least`. What one
/// state, cycle or re-plan costs grows with robots and tasks, and so does how many of
/// them a cycle needs.
pub fn scaled_to_cell(aut: &Automaton, full: u64, least: u64, power: i32) -> u64 {
    let spec = aut.spec();
    scaled(
        (spec.robots.len() * spec.tasks.len()) as u64,
        full,
        least,
        power,
    )
}

/// [`scaled_to_cell`] for a cell of `size` robots x tasks.
fn scaled(size: u64, full: u64, least: u64, power: i32) -> u64 {
    if size <= FULL_SIZE {
        return full;
    }
    let f = full as f64 * (FULL_SIZE as f64 / size as f64).powi(power);
    (f as u64).clamp(least.min(full), full)
}

/// The most states the exact MDP may have on `aut`'s cell before the best-case bound
/// and the re-planning policy take over: [`EXACT_STATES`], scaled to the cell.
pub fn exact_states(aut: &Automaton) -> usize {
    scaled_to_cell(aut, EXACT_STATES as u64, 10_000, 2) as usize
}

/// The re-planning policy's budget per plan on `aut`'s cell: [`REPLAN_BUDGET`], scaled
/// to the cell.
pub fn replan_budget(aut: &Automaton) -> u64 {
    scaled_to_cell(aut, REPLAN_BUDGET, 50, 1)
}

/// The cycles simulated for the re-planning policy's mean on `aut`'s cell.
pub fn replan_cycles(aut: &Automaton) -> u64 {
    scaled_to_cell(aut, REPLAN_CYCLES, 50, 2)
}
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stochastic_fallbacks_scale_with_the_cell_past_full_size() {
        // Up to FULL_SIZE (the underbody cell is 48) nothing changes.
        for size in [1, 48, FULL_SIZE] {
            assert_eq!(
                scaled(size, EXACT_STATES as u64, 10_000, 2),
                EXACT_STATES as u64
            );
            assert_eq!(scaled(size, REPLAN_BUDGET, 50, 1), REPLAN_BUDGET);
        }
        // 10 x 40: a sixteenth of the states, a quarter of the re-plan budget.
        assert_eq!(scaled(400, EXACT_STATES as u64, 10_000, 2), 125_000);
        assert_eq!(scaled(400, REPLAN_BUDGET, 50, 1), 500);
        assert_eq!(scaled(400, 2000, 50, 2), 125);
        // 20 x 200: the floors.
        assert_eq!(scaled(4000, EXACT_STATES as u64, 10_000, 2), 10_000);
        assert_eq!(scaled(4000, REPLAN_BUDGET, 50, 1), 50);
        assert_eq!(scaled(4000, 2000, 50, 2), 50);
        // Never above full, even with a floor above it.
        assert_eq!(scaled(4000, 30, 50, 2), 30);
    }
}
