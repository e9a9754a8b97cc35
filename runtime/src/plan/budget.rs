//! The one account of work that every phase of the search spends (`Budget`: steps,
//! reproducible, and a deadline, not), what stopped it ([`Limit`]), and `take`, one
//! action of a schedule taken in a state. Shared by the exact search
//! ([`crate::plan::search`]) and its local search ([`crate::plan::lns`]), so that both
//! count in the same steps.

use crate::model::automaton::{Action, Automaton, State};
use std::time::{Duration, Instant};

/// The budget that stopped a search before it proved its result.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Limit {
    /// [`crate::plan::search::SearchOptions::max_steps`] (reproducible).
    Steps,
    /// [`crate::plan::search::SearchOptions::max_expansions`] (reproducible).
    Expansions,
    /// [`crate::plan::search::SearchOptions::time_limit`]: the result depends on the machine and its load.
    Time,
    /// [`crate::plan::search::SearchOptions::max_bytes`] (reproducible).
    Memory,
}

impl Limit {
    /// Its name in JSON reports: "steps", "expansions", "time" or "memory".
    pub fn name(self) -> &'static str {
        match self {
            Limit::Steps => "steps",
            Limit::Expansions => "expansions",
            Limit::Time => "time",
            Limit::Memory => "memory",
        }
    }

    /// How a report names it: "the step budget", ...
    pub fn describe(self) -> &'static str {
        match self {
            Limit::Steps => "its step budget",
            Limit::Expansions => "its budget of expanded states",
            Limit::Time => "its time budget (a result that depends on the machine and its load)",
            Limit::Memory => "its memory bound",
        }
    }
}

/// Take `a` in `s`; the ticks that passed. In a deterministic cell no random draw is
/// made; in the best-case search (interruptions possible) the seeds and dives draw from
/// one fixed stream, so what they find is one real run, still an upper bound there.
pub(crate) fn take(aut: &Automaton, s: &mut State, a: Action) -> u64 {
    match a {
        Action::Advance => {
            let mut rng = crate::sim::seeded_rng(0);
            aut.advance_sample(s, &mut rng) as u64
        }
        _ => {
            aut.apply(s, a);
            0
        }
    }
}

/// The search's account of its budget: steps (reproducible) and the deadline (not).
pub(crate) struct Budget {
    t0: Instant,
    deadline: Option<Duration>,
    max_steps: u64,
    steps: u64,
    /// Steps at which the clock is read next.
    next_clock: u64,
    /// What ran out, once something did.
    pub(crate) hit: Option<Limit>,
}

impl Budget {
    /// A budget starting now, with a wall-clock `deadline` and `max_steps` (`None`:
    /// unlimited).
    pub(crate) fn new(deadline: Option<Duration>, max_steps: Option<u64>) -> Budget {
        Budget {
            t0: Instant::now(),
            deadline,
            max_steps: max_steps.unwrap_or(u64::MAX),
            steps: 0,
            next_clock: 0,
            hit: None,
        }
    }

    /// A budget without limits.
    pub(crate) fn unlimited() -> Budget {
        Budget::new(None, None)
    }

    /// A budget of at most `max_steps` of the steps left here, on the same clock, with
    /// this deadline or the earlier `deadline` (from the same start). Its steps count
    /// here once [`Budget::absorb`]ed.
    pub(crate) fn child(&self, max_steps: u64, deadline: Option<Duration>) -> Budget {
        Budget {
            t0: self.t0,
            deadline: match (self.deadline, deadline) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            },
            max_steps: max_steps.min(self.left()),
            steps: 0,
            next_clock: 0,
            hit: None,
        }
    }

    /// Set the step budget (of a [`Budget::child`] that counts in other units).
    pub(crate) fn set_max_steps(&mut self, n: u64) {
        self.max_steps = n;
    }

    /// Count the steps of a [`Budget::child`] here.
    pub(crate) fn absorb(&mut self, child: &Budget) {
        self.absorb_scaled(child, 1);
    }

    /// Count the steps of a [`Budget::child`] here as `1/div` step each (rounded up).
    pub(crate) fn absorb_scaled(&mut self, child: &Budget, div: u64) {
        self.steps = self.steps.saturating_add(child.steps.div_ceil(div.max(1)));
    }

    /// Steps spent.
    pub(crate) fn steps(&self) -> u64 {
        self.steps
    }

    /// Count `n` steps without checking the limits (the successors of an expansion,
    /// which is never cut short).
    pub(crate) fn count(&mut self, n: u64) {
        self.steps += n;
    }

    /// Time since the budget started.
    pub(crate) fn elapsed(&self) -> Duration {
        self.t0.elapsed()
    }

    /// Steps left.
    pub(crate) fn left(&self) -> u64 {
        if self.hit.is_some() { 0 } else { self.max_steps.saturating_sub(self.steps) }
    }

    /// Spend `n` steps; `false` once the budget is gone (and [`Budget::hit`] says which).
    pub(crate) fn spend(&mut self, n: u64) -> bool {
        if self.hit.is_some() {
            return false;
        }
        self.steps = self.steps.saturating_add(n);
        if self.steps > self.max_steps {
            self.hit = Some(Limit::Steps);
            return false;
        }
        if self.steps >= self.next_clock {
            self.next_clock = self.steps + 256;
            if self.deadline.is_some_and(|d| self.t0.elapsed() >= d) {
                self.hit = Some(Limit::Time);
                return false;
            }
        }
        true
    }
}
