//! The scheduler registry: every scheduler by name (random, greedy, mcts, ql-paper,
//! ql, optimal), built and trained for an automaton exactly as `cellc run`, `compare`,
//! `verify --scheduler`, `serve` and Python build them, and a built scheduler as a
//! value that each batch of parallel paths can copy.

use std::sync::Arc;
use std::time::Instant;

use cell_runtime::analysis::explore::{ExploreOptions, StateSpace, explore};
use cell_runtime::model::automaton::{Action, Automaton, State};
use cell_runtime::plan::replan::Replanner;
use cell_runtime::plan::search::{self, SearchOptions};
use cell_runtime::sched::greedy::Greedy;
use cell_runtime::sched::mcts::{Mcts, MctsConfig};
use cell_runtime::sched::ql::{QLearning, QlConfig};
use cell_runtime::sched::{Evaluator, Random};
use cell_runtime::sim::{PathRng, Scheduler, path_rng};

use super::progress::Progress;
use super::scale::{exact_states, replan_budget};
use super::search::search_with_progress;

/// The scheduler names, in the order `compare` shows them.
pub const SCHEDULERS: [&str; 6] = ["random", "greedy", "mcts", "ql-paper", "ql", "optimal"];

/// A scheduler that can be copied for each batch of paths sampled in parallel
/// (`cellc verify --scheduler`): every scheduler `build` makes is one.
pub trait Deployable: Scheduler + Send + Sync {
    fn clone_box(&self) -> Box<dyn Deployable>;
}

impl<T: Scheduler + Clone + Send + Sync + 'static> Deployable for T {
    fn clone_box(&self) -> Box<dyn Deployable> {
        Box::new(self.clone())
    }
}

/// A built scheduler as a `Clone` value (each clone an independent copy).
pub struct Deployed(pub Box<dyn Deployable>);

impl Clone for Deployed {
    fn clone(&self) -> Self {
        Deployed(self.0.clone_box())
    }
}

impl Scheduler for Deployed {
    fn choose(&mut self, s: &State, allowed: &[Action], rng: &mut PathRng) -> usize {
        self.0.choose(s, allowed, rng)
    }

    fn asks_each_state_once(&mut self) {
        self.0.asks_each_state_once()
    }
}

/// A trained Q-table shared by every copy (the policy only reads it); in a state
/// training never met, the greedy controller decides (with its own rollout memo and
/// decision budget).
#[derive(Clone)]
struct SharedQl(Arc<QLearning>, Greedy);

impl Scheduler for SharedQl {
    fn choose(&mut self, s: &State, allowed: &[Action], rng: &mut PathRng) -> usize {
        match self.0.decide_known(s, allowed) {
            Some(i) => i,
            None => self.1.choose(s, allowed, rng),
        }
    }

    fn asks_each_state_once(&mut self) {
        self.1.asks_each_state_once()
    }
}

/// The exact optimal policy of an explored MDP, owning what it reads.
#[derive(Clone)]
struct ExactPolicy {
    aut: Arc<Automaton>,
    space: Arc<StateSpace>,
    policy: Arc<Vec<Option<u32>>>,
}

impl Scheduler for ExactPolicy {
    fn choose(&mut self, s: &State, allowed: &[Action], _: &mut PathRng) -> usize {
        let id = self
            .space
            .index_of(&self.aut, s)
            .and_then(|i| self.policy[i]);
        id.and_then(|id| {
            allowed
                .iter()
                .position(|&a| self.aut.action_id(a) == Some(id))
        })
        .unwrap_or(0)
    }
}

/// A fixed schedule (the proven optimum of a deterministic cell) as a policy: the
/// action planned in each state on its path; off the path, re-planning.
#[derive(Clone)]
struct PlanFollower {
    aut: Arc<Automaton>,
    plan: std::collections::HashMap<Vec<u8>, Action>,
    fallback: Replanner,
}

impl Scheduler for PlanFollower {
    fn choose(&mut self, s: &State, allowed: &[Action], rng: &mut PathRng) -> usize {
        if let Some(a) = self.plan.get(&self.aut.key(s)) {
            if let Some(i) = allowed.iter().position(|b| b == a) {
                return i;
            }
        }
        self.fallback.choose(s, allowed, rng)
    }
}

/// What the optimum is known to be.
#[derive(Clone, Copy, Debug, Default)]
pub struct OptimumInfo {
    /// Proven optimum (deterministic search) or exact MDP optimum, seconds.
    pub optimal_s: Option<f64>,
    /// The best proven lower bound: the search's on a deterministic cell, the best case
    /// ([`search::best_case`]) for re-planning.
    pub lower_bound_s: Option<f64>,
    /// How `optimal` decides: "search", "exact-mdp" or "replanning".
    pub method: &'static str,
}

/// A trained (or ready) scheduler with its training time and learning curve.
pub struct Built {
    pub sched: Box<dyn Deployable>,
    pub train_s: f64,
    pub curve: Vec<f64>,
    pub optimum: OptimumInfo,
    /// What the user should know about how it was built (training cut short by its
    /// step budget), for stderr.
    pub note: Option<String>,
}

/// Build scheduler `name` for `aut` (training the learned ones), reporting training
/// and searches to `progress`. `Err`: unknown name.
pub fn build(
    name: &str,
    aut: &Arc<Automaton>,
    ev: &Arc<Evaluator>,
    episodes: Option<u64>,
    seed: u64,
    progress: &dyn Progress,
) -> Result<Built, String> {
    let t0 = Instant::now();
    let plain = |sched: Box<dyn Deployable>| Built {
        sched,
        train_s: 0.0,
        curve: Vec::new(),
        note: None,
        optimum: OptimumInfo::default(),
    };
    let train_seed = seed ^ 0x7261_696e;
    let built = match name {
        "random" => plain(Box::new(Random)),
        "greedy" => plain(Box::new(Greedy::new(ev.clone()))),
        "mcts" => {
            let mut m = Mcts::new(
                ev.clone(),
                MctsConfig {
                    seed,
                    ..Default::default()
                },
            );
            if let Some(plan) = search_plan(ev, progress) {
                m = m.with_plan(&plan);
            }
            Built {
                train_s: t0.elapsed().as_secs_f64(),
                ..plain(Box::new(m))
            }
        }
        "ql" | "ql-paper" => {
            let cfg = if name == "ql" {
                QlConfig::default_with(episodes.unwrap_or(QlConfig::default().episodes))
            } else {
                QlConfig::paper(episodes.unwrap_or(2000))
            };
            let mut q = QLearning::new(ev.clone(), cfg);
            if name == "ql" {
                warm_start(&mut q, ev, progress);
            }
            let phase = progress.begin(&format!("training {name}"), Some(cfg.episodes));
            q.train(train_seed, |n| {
                if n % 64 == 0 {
                    phase.position(n);
                }
            });
            drop(phase);
            let curve = q.curve().to_vec();
            let note = q.cut_short().then(|| {
                format!(
                    "{name} trained {} of {} episodes: training stops at {} simulated steps \
                     (episodes and rollouts), so that it is bounded on a cell this large; \
                     states it never met are decided by the greedy controller",
                    q.episodes_trained(),
                    cfg.episodes,
                    q.train_limit()
                )
            });
            Built {
                sched: Box::new(SharedQl(Arc::new(q), Greedy::new(ev.clone()))),
                train_s: t0.elapsed().as_secs_f64(),
                curve,
                note,
                optimum: OptimumInfo::default(),
            }
        }
        "optimal" => build_optimal(aut, t0, progress)?,
        other => {
            return Err(format!(
                "unknown scheduler `{other}` (one of: {})",
                SCHEDULERS.join(", ")
            ));
        }
    };
    Ok(built)
}

/// The search's schedule on the cell without interruptions (as `cellc optimal
/// --interrupt 0` finds it, within its default step budget: the same on every
/// machine), which `ql` and `mcts` start from; `None` when no cycle can complete.
fn search_plan(ev: &Arc<Evaluator>, progress: &dyn Progress) -> Option<Vec<Action>> {
    let det = ev.deterministic();
    let opts = SearchOptions {
        max_steps: Some(search::default_steps(det)),
        ..Default::default()
    };
    let res = search_with_progress(det, &opts, false, progress).ok()?;
    res.cycle_ticks.map(|_| res.actions)
}

/// `ql`'s table seeded with [`search_plan`].
fn warm_start(q: &mut QLearning, ev: &Arc<Evaluator>, progress: &dyn Progress) {
    if let Some(plan) = search_plan(ev, progress) {
        q.warm_start(&plan);
    }
}

/// The `optimal` scheduler: on a deterministic cell the searched schedule, followed
/// (off its path, re-planning); on a stochastic cell within [`exact_states`] the exact
/// MDP policy; past it, the re-planning policy, with the best case bounding every
/// policy's mean.
fn build_optimal(
    aut: &Arc<Automaton>,
    t0: Instant,
    progress: &dyn Progress,
) -> Result<Built, String> {
    let deterministic = aut
        .spec()
        .robots
        .iter()
        .all(|r| r.interrupt <= 0.0 || r.interrupt >= 1.0);
    Ok(if deterministic {
        // A step budget, not a time limit: the schedule followed (and so every
        // number `run` and `compare` report for it) is the same on every machine.
        let opts = SearchOptions {
            max_steps: Some(search::default_steps(aut)),
            ..Default::default()
        };
        let res = search_with_progress(aut, &opts, false, progress).map_err(|e| e.to_string())?;
        let mut plan = std::collections::HashMap::new();
        let mut s = aut.initial();
        let mut rng = path_rng(0, 0);
        for &a in &res.actions {
            plan.insert(aut.key(&s), a);
            aut.step(&mut s, a, &mut rng);
        }
        let optimal_s = res
            .proven
            .then(|| res.cycle_ticks.map(|t| t as f64 * aut.tick_s()))
            .flatten();
        Built {
            sched: Box::new(PlanFollower {
                aut: aut.clone(),
                plan,
                fallback: Replanner::new(aut, replan_budget(aut)),
            }),
            train_s: t0.elapsed().as_secs_f64(),
            curve: Vec::new(),
            note: None,
            optimum: OptimumInfo {
                optimal_s,
                lower_bound_s: Some(res.lower_bound_s(aut.tick_s())),
                method: "search",
            },
        }
    } else {
        match explore(
            aut,
            &ExploreOptions {
                max_states: exact_states(aut),
            },
        ) {
            Ok(space) => {
                let v = space.min_expected_time();
                let policy = space.min_policy(&v);
                let optimal_s = Some(v.initial_seconds()).filter(|x| x.is_finite());
                Built {
                    sched: Box::new(ExactPolicy {
                        aut: aut.clone(),
                        space: Arc::new(space),
                        policy: Arc::new(policy),
                    }),
                    train_s: t0.elapsed().as_secs_f64(),
                    curve: Vec::new(),
                    note: None,
                    optimum: OptimumInfo {
                        optimal_s,
                        lower_bound_s: None,
                        method: "exact-mdp",
                    },
                }
            }
            Err(_) => {
                // The best case of any run bounds every policy's mean.
                // Steps, not time, bound it: the bound is the same everywhere.
                let opts = SearchOptions {
                    max_steps: Some(search::default_steps(aut)),
                    ..Default::default()
                };
                let best =
                    search_with_progress(aut, &opts, true, progress).map_err(|e| e.to_string())?;
                Built {
                    sched: Box::new(Replanner::new(aut, replan_budget(aut))),
                    // The time of the best-case search that gives its bound.
                    train_s: t0.elapsed().as_secs_f64(),
                    curve: Vec::new(),
                    note: None,
                    optimum: OptimumInfo {
                        optimal_s: None,
                        lower_bound_s: Some(best.mean_lower_bound_s(aut)),
                        method: "replanning",
                    },
                }
            }
        }
    })
}
