mod common;

use cell_runtime::analysis::explore::{ExploreOptions, explore};
use cell_runtime::model::automaton::Automaton;
use cell_runtime::sim::Random;
use cell_runtime::sim::props::{PathFormula, StateExpr};
use cell_runtime::sim::smc::*;
use common::*;

fn completed() -> PathFormula {
    PathFormula::eventually(StateExpr::CycleCompleted)
}

#[test]
fn random_cycle_time_ci_contains_the_exact_value() {
    let aut = Automaton::new(&turns(0.2)).unwrap();
    let exact =
        explore(&aut, &ExploreOptions::default()).unwrap().random_expected_time().initial_seconds();
    let opts = SmcOptions { seed: 11, ..SmcOptions::default() };
    let e =
        estimate_reward(&aut, &Random, &StateExpr::CycleCompleted, 20_000, 0.999, &opts).unwrap();
    assert!(e.lo <= exact && exact <= e.hi, "{exact} not in [{}, {}]", e.lo, e.hi);
    assert!(e.half_width < 0.05 * exact);
    assert_eq!(e.samples, 20_000);
}

#[test]
fn probability_ci_and_apmc_contain_the_exact_value() {
    // F<=T completed with T = 2m + w holds exactly when there is no interruption.
    let (m, w, p) = (3, 4, 0.3);
    let aut = Automaton::new(&one_task(m, w, p, 5)).unwrap();
    let f = PathFormula::eventually_within(StateExpr::CycleCompleted, (2 * m + w) as u64);
    let opts = SmcOptions { seed: 5, ..SmcOptions::default() };
    let e = estimate_probability(&aut, &Random, &f, 10_000, 0.999, &opts).unwrap();
    assert!(e.lo <= 0.7 && 0.7 <= e.hi, "{e:?}");
    let a = estimate_probability_apmc(&aut, &Random, &f, 0.02, 0.99, &opts).unwrap();
    assert!(a.lo <= 0.7 && 0.7 <= a.hi, "{a:?}");
    assert_eq!(a.samples, apmc_samples(0.02, 0.99).unwrap());
}

#[test]
fn sprt_reproduces_the_seed_iteration_count() {
    // Always completes: P >= 0.98 with delta 0.02 (p0 clamped to 1, p1 = 0.96) needs
    // ceil(ln(0.01 / 0.99) / ln(0.96)) = 113 successes, as the seed's Table 3.
    let aut = Automaton::new(&seed_like(0.0125)).unwrap();
    let params = SprtParams { delta: 0.02, alpha: 0.01, beta: 0.01 };
    let r =
        sprt(&aut, &Random, &completed(), Comparison::Ge, 0.98, &params, &SmcOptions::default())
            .unwrap();
    assert_eq!(r, SprtResult { holds: true, samples: 113, successes: 113 });
}

#[test]
fn sprt_decides_true_and_false_bounds() {
    let aut = Automaton::new(&one_task(3, 4, 0.5, 5)).unwrap();
    let f = PathFormula::eventually_within(StateExpr::CycleCompleted, 10);
    let params = SprtParams::default();
    let opts = SmcOptions { seed: 3, ..SmcOptions::default() };
    let check = |cmp, p| sprt(&aut, &Random, &f, cmp, p, &params, &opts).unwrap().holds;
    assert!(!check(Comparison::Ge, 0.6));
    assert!(check(Comparison::Lt, 0.6));
    assert!(check(Comparison::Gt, 0.4));
    assert!(!check(Comparison::Le, 0.4));
}

#[test]
fn sprt_is_independent_of_threads() {
    let aut = Automaton::new(&turns(0.3)).unwrap();
    let f = PathFormula::eventually_within(StateExpr::CycleCompleted, 40);
    let params = SprtParams { delta: 0.005, alpha: 0.001, beta: 0.001 };
    let opts = SmcOptions { seed: 8, ..SmcOptions::default() };
    let run = || sprt(&aut, &Random, &f, Comparison::Ge, 0.5, &params, &opts).unwrap();
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap().install(run);
    let many = rayon::ThreadPoolBuilder::new().num_threads(4).build().unwrap().install(run);
    assert_eq!(one, many);
    assert!(one.samples > 64);
}

#[test]
fn path_operators_on_one_cycle() {
    let aut = Automaton::new(&one_task(3, 4, 0.0, 5)).unwrap();
    let opts = SmcOptions::default();
    let prob =
        |f: PathFormula| estimate_probability(&aut, &Random, &f, 10, 0.95, &opts).unwrap().mean;
    let done = StateExpr::Done(0);
    let home = StateExpr::At(0, 0);
    assert_eq!(prob(PathFormula::globally(!StateExpr::Collision)), 1.0);
    assert_eq!(prob(PathFormula::GloballyEventually(StateExpr::CycleCompleted)), 1.0);
    assert_eq!(prob(PathFormula::GloballyEventually(done.clone())), 1.0);
    // One cycle: G F and F G read the state the cycle ends in, which repeats for ever.
    assert_eq!(prob(PathFormula::EventuallyGlobally(done.clone())), 1.0);
    assert_eq!(prob(PathFormula::EventuallyGlobally(!StateExpr::Interrupted(0))), 1.0);
    assert_eq!(prob(PathFormula::GloballyEventually(StateExpr::Busy(0))), 0.0);
    assert_eq!(prob(PathFormula::EventuallyGlobally(!home.clone())), 0.0);
    // After the first action the robot is moving (busy), not yet done.
    assert_eq!(prob(PathFormula::Next(StateExpr::Busy(0))), 1.0);
    assert_eq!(prob(PathFormula::Next(done.clone())), 0.0);
    // Home until done is false: the robot leaves home first.
    let until = |l: StateExpr, r: StateExpr| PathFormula::Until { left: l, right: r, bound: None };
    assert_eq!(prob(until(home.clone(), done.clone())), 0.0);
    assert_eq!(prob(until(!done.clone(), done.clone())), 1.0);
    // Done at tick 3 + 4 = 7.
    assert_eq!(prob(PathFormula::eventually_within(done.clone(), 6)), 0.0);
    assert_eq!(prob(PathFormula::eventually_within(done.clone(), 7)), 1.0);
    assert_eq!(prob(PathFormula::Globally { expr: !done.clone(), bound: Some(6) }), 1.0);
    let e = estimate_reward(&aut, &Random, &done, 10, 0.95, &opts).unwrap();
    assert!((e.mean - 0.7).abs() < 1e-12 && e.std_dev == 0.0);
}

#[test]
fn cut_off_paths_are_undecided() {
    let aut = Automaton::new(&seed_like(0.0)).unwrap();
    let opts = SmcOptions { max_steps: 3, ..SmcOptions::default() };
    let r = estimate_probability(&aut, &Random, &completed(), 10, 0.95, &opts);
    assert_eq!(r.err(), Some(SmcError::Undecided { paths: 10, of: 10 }));
}
