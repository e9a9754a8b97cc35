//! The chain of one scheduler, solved exactly: what `cellc explore --scheduler S`,
//! `cellc prism --scheduler S --format drn` and `cellc compare --exact` report.
//!
//! The scheduler is built (and trained) by [`super::schedulers::build`]; its chain is
//! explored on the fly from the initial state, asking it once in each state it reaches.
//! With interruptions the chain is explored by level, up to the number of interruptions
//! beyond which what is left changes the expected cycle time by less than the error
//! asked for ([`cell_runtime::analysis::levels`]); the rest is bounded for every
//! scheduler ([`cell_runtime::analysis::tail`]), so each number comes with a proved
//! error that includes the part left out. `random` is the uniform scheduler: its chain
//! is the whole MDP read with every choice weighted alike (the PRISM dtmc).

use super::explore::{ChainJson, ExploreJson, report};
use cell_runtime::analysis::explore::{ExploreError, ExploreOptions, StateSpace};
use cell_runtime::analysis::levels::{self, Levelled};
use cell_runtime::analysis::tail::Facts;
use cell_runtime::model::automaton::{Action, Automaton, State};

/// The relative error the level of a chain is chosen for (the proved error is
/// reported, whatever it is).
pub const CHAIN_ERROR: f64 = 1e-6;

/// States a chain may have for its deeper levels to be explored too, past the level the
/// error asks for: a chain this small is explored whole (and so exactly) when it can be.
pub const CHAIN_WHOLE: usize = 200_000;

/// Placements of the robots [`deadlock_free`] may check (a few seconds at most).
pub(super) const DEADLOCK_CONFIGS: u64 = 20_000_000;

/// Which scheduler `cellc explore --scheduler` builds, as `cellc run` builds it.
#[derive(Clone, Debug)]
pub struct SchedulerChoice {
    pub name: String,
    /// Training episodes of ql and ql-paper (`None`: as `cellc run`).
    pub episodes: Option<u64>,
    pub seed: u64,
}

/// A scheduler's chain: the explored states, and how deep when only in part.
pub struct Chain {
    pub space: StateSpace,
    pub levels: Option<ChainJson>,
    /// What is proved for the whole cell (default, nothing, for `random`'s whole MDP).
    pub facts: Facts,
}

/// The expected cycle time of a scheduler's chain, proved to lie in `[lower, upper]`
/// (ticks).
#[derive(Clone, Copy, Debug)]
pub struct CycleInterval {
    pub lower: f64,
    pub upper: f64,
    pub converged: bool,
}

impl CycleInterval {
    /// Seconds and the relative error, as `scheduler_cycle_s` and its error.
    pub fn seconds_and_error(&self, tick_s: f64) -> (Option<f64>, Option<f64>) {
        let (v, e) = bracket(self.lower, self.upper, true);
        (v.map(|v| v * tick_s), e)
    }
}

impl Chain {
    /// Whether states were left unexplored (the values are then bracketed).
    pub fn partial(&self) -> bool {
        self.levels.as_ref().is_some_and(|l| l.frontier > 0)
    }

    /// The scheduler's expected cycle time (for `random`, read uniformly): the chain
    /// solved once, or twice with its frontier at 0 and at its bound when explored in
    /// part.
    pub fn cycle_interval(&self, aut: &Automaton, random: bool) -> CycleInterval {
        let space = &self.space;
        if !self.partial() {
            let v = if random {
                space.random_expected_time()
            } else {
                space.min_expected_time()
            };
            let lower = v.initial();
            return CycleInterval {
                lower,
                upper: lower * (1.0 + v.error()),
                converged: v.converged,
            };
        }
        let free = self.levels.as_ref().is_some_and(|l| l.deadlock_free);
        let (low, high) = levels::expected_time_bounds(aut, space, free);
        let upper = match high.upper.first() {
            Some(&u) if high.converged => u,
            _ => f64::INFINITY,
        };
        CycleInterval {
            lower: low.values.first().copied().unwrap_or(f64::INFINITY),
            upper,
            converged: low.converged && high.converged,
        }
    }
}

/// Explore the chain `aut` induces under one scheduler and solve it: its expected
/// cycle time, every property of `cell`, and the cycle time's distribution, each with
/// its proved error. A scheduler whose choice in a state is a function of the state
/// (greedy, ql's greedy policy, the exact optimal policy, the searched plan with its
/// re-planning) gives exactly the chain it runs; mcts caches its first decision in each
/// state, and that decision depends on the decisions made before it, here in the order
/// of the exploration, so the chain is that of an mcts whose cache was filled in this
/// order.
pub fn analyse_scheduler(
    aut: &std::sync::Arc<Automaton>,
    max_states: usize,
    choice: &SchedulerChoice,
    cell: Option<(&crate::model::Cell, &cell_runtime::model::spec::CellSpec)>,
    progress: &dyn super::progress::Progress,
) -> Result<ExploreJson, String> {
    use cell_runtime::analysis::distribution::DistOptions;
    let (chain, train_s) = scheduler_space(aut, max_states, choice, progress)?;
    let mut out = if chain.partial() {
        report_partial(aut, &chain, cell.map(|c| c.0))
    } else {
        report(aut, &chain.space, cell)
    };
    out.scheduler = Some(choice.name.clone());
    if choice.name == "random" {
        out.scheduler_cycle_s = out.random_cycle_s;
        out.scheduler_cycle_error = out.random_cycle_error;
    } else if !chain.partial() {
        // One choice a state: the least expected time is the scheduler's.
        out.scheduler_cycle_s = out.optimal_cycle_s.take();
        out.scheduler_cycle_error = out.optimal_cycle_error.take();
        out.random_cycle_s = None;
        out.random_cycle_error = None;
    }
    out.scheduler_train_s = Some(train_s);
    out.chain = chain.levels.clone();
    with_distribution(&mut out, &chain.space, &DistOptions::default());
    Ok(out)
}

/// The report of a chain explored in part: the expected cycle time as the lower end
/// of its bracket with the relative width as its error, every property likewise.
fn report_partial(
    aut: &Automaton,
    chain: &Chain,
    cell: Option<&crate::model::Cell>,
) -> ExploreJson {
    let t0 = std::time::Instant::now();
    let space = &chain.space;
    let beyond = chain
        .levels
        .as_ref()
        .map_or(1.0, |l| l.frontier_probability);
    let facts = chain.facts;
    let cycle = chain.cycle_interval(aut, false);
    let tick = space.tick_s();
    let (value, error) = bracket(cycle.lower, cycle.upper, true);
    let converged = cycle.converged;
    let cycle = [
        cycle.lower.is_finite().then_some(cycle.lower * tick),
        cycle.upper.is_finite().then_some(cycle.upper * tick),
    ];
    let properties = cell.map_or_else(Vec::new, |cell| {
        let mut ps = super::explore::bounded_properties(aut, space, cell, cycle, &facts);
        for (p, q) in ps.iter_mut().zip(&cell.properties) {
            one_value(p, matches!(q.query, crate::model::Query::Reward(_)));
        }
        ps
    });
    let collision = space.max_collision_probability();
    let (collision, collision_error) = if facts.collision_free {
        (0.0, Some(0.0))
    } else {
        let e = collision.error() + beyond;
        (collision.initial(), e.is_finite().then_some(e))
    };
    let st = *space.stats();
    ExploreJson {
        states: st.states,
        transitions: st.transitions,
        choices: st.choices,
        deadlocks: st.deadlocks,
        max_collision_probability: collision,
        max_collision_probability_error: collision_error,
        explore_seconds: st.seconds,
        solve_seconds: t0.elapsed().as_secs_f64(),
        model_bytes: st.bytes,
        properties,
        converged,
        scheduler_cycle_s: value.map(|v| v * tick),
        scheduler_cycle_error: error,
        ..Default::default()
    }
}

/// A bracket `[lower, upper]` as a value and its error: the lower end, and the width
/// relative to it (`time`) or absolute; no error when the upper end is unbounded.
fn bracket(lower: f64, upper: f64, time: bool) -> (Option<f64>, Option<f64>) {
    if !lower.is_finite() {
        return (None, None);
    }
    let e = if time {
        if lower > 0.0 {
            upper / lower - 1.0
        } else {
            f64::INFINITY
        }
    } else {
        upper - lower
    };
    (Some(lower), (e.is_finite()).then_some(e.max(0.0)))
}

/// A property bounded on a chain (its least, greatest and random value are one) as
/// one value with its error instead of intervals.
fn one_value(p: &mut super::explore::PropertyJson, time: bool) {
    let Some([Some(lo), hi]) = p.min_interval else {
        return;
    };
    let (v, e) = bracket(lo, hi.unwrap_or(f64::INFINITY), time);
    (p.min, p.max, p.random) = (v, v, v);
    (p.min_error, p.max_error, p.random_error) = (e, e, e);
    (p.min_interval, p.max_interval, p.random_interval) = (None, None, None);
}

/// The chain of one scheduler (see [`analyse_scheduler`]) and the seconds spent
/// building (training) the scheduler; for `random`, the whole MDP (its chain is the
/// uniform reading of it).
pub fn scheduler_space(
    aut: &std::sync::Arc<Automaton>,
    max_states: usize,
    choice: &SchedulerChoice,
    progress: &dyn super::progress::Progress,
) -> Result<(Chain, f64), String> {
    if choice.name == "random" {
        let space = cell_runtime::analysis::explore::explore(aut, &ExploreOptions { max_states });
        let space = space.map_err(|e| e.to_string())?;
        return Ok((
            Chain {
                space,
                levels: None,
                facts: Facts::default(),
            },
            0.0,
        ));
    }
    let ev = std::sync::Arc::new(cell_runtime::sched::Evaluator::new(aut));
    let built = super::schedulers::build(
        &choice.name,
        aut,
        &ev,
        choice.episodes,
        choice.seed,
        progress,
    )?;
    let mut sched = built.sched;
    let phase = progress.begin(&format!("exploring the chain of {}", choice.name), None);
    let chain = chain_of(aut, &choice.name, &mut *sched, max_states, choice.seed);
    drop(phase);
    Ok((chain.map_err(|e| e.to_string())?, built.train_s))
}

/// The chain `sched` (named `name`) induces on `aut`, at most `max_states` states:
/// each state's choice asked once of `sched`, its random draws from `seed`'s first
/// stream; explored by level when interruptions make it large (see the module
/// documentation). For `random`, the whole MDP (its chain is the uniform reading of it).
pub fn chain_of(
    aut: &Automaton,
    name: &str,
    sched: &mut dyn cell_runtime::sim::Scheduler,
    max_states: usize,
    seed: u64,
) -> Result<Chain, ExploreError> {
    let opts = ExploreOptions { max_states };
    if name == "random" {
        let space = cell_runtime::analysis::explore::explore(aut, &opts)?;
        return Ok(Chain {
            space,
            levels: None,
            facts: Facts::default(),
        });
    }
    sched.asks_each_state_once();
    let mut rng = cell_runtime::sim::path_rng(seed, 0);
    let mut policy = |s: &State, allowed: &[Action]| sched.choose(s, allowed, &mut rng);
    let tail = cell_runtime::analysis::tail::TailBound::new(aut);
    let facts = Facts::of(aut, DEADLOCK_CONFIGS);
    let free = facts.deadlock_free;
    // Without a proof that nothing deadlocks, only the whole chain has a finite upper
    // bound; a chain interrupted on every arrival never thins out.
    let level = (free && tail.q() < 1.0)
        .then(|| levels::choose_level(aut, &tail, levels::cycle_floor(aut), CHAIN_ERROR));
    let (space, lv): (StateSpace, Levelled) =
        levels::explore_levels(aut, &opts, level, CHAIN_WHOLE.min(max_states), &mut policy)?;
    let levels = Some(ChainJson {
        max_interruptions: (lv.frontier > 0).then_some(lv.max_level),
        states_per_level: lv.per_level.clone(),
        frontier: lv.frontier,
        frontier_probability: lv.frontier_probability,
        deadlock_free: free,
        decide_seconds: lv.decide_seconds,
        build_seconds: lv.build_seconds,
    });
    Ok(Chain {
        space,
        levels,
        facts,
    })
}

fn with_distribution(
    out: &mut ExploreJson,
    space: &StateSpace,
    opts: &cell_runtime::analysis::distribution::DistOptions,
) {
    let t0 = std::time::Instant::now();
    let d = cell_runtime::analysis::distribution::cycle_distribution(space, opts);
    out.solve_seconds += t0.elapsed().as_secs_f64();
    out.cycle_distribution = Some(super::explore::DistributionJson::of(&d));
    out.cycle_cdf = Some(d.cdf_points().into_iter().map(|(x, p)| [x, p]).collect());
}
