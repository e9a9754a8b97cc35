mod common;

use cell_runtime::analysis::explore::{ExploreError, ExploreOptions, explore};
use cell_runtime::analysis::values::Optimal;
use cell_runtime::model::automaton::Automaton;
use cell_runtime::sim::{Simulator, path_rng};
use common::*;

#[test]
fn one_task_without_interruption() {
    let aut = Automaton::new(&one_task(4, 6, 0.0, 0)).unwrap();
    let sp = explore(&aut, &ExploreOptions::default()).unwrap();
    // init -assign-> moving(4) -advance-> working(6) -advance-> idle at t
    // -home-> moving home(4) -advance-> completed.
    assert_eq!(sp.stats().states, 6);
    assert_eq!(sp.stats().transitions, 6);
    assert_eq!(sp.stats().deadlocks, 0);
    let min = sp.min_expected_time();
    assert_eq!(min.initial(), 14.0);
    assert!((min.initial_seconds() - 1.4).abs() < 1e-12);
    assert_eq!(sp.random_expected_time().initial(), 14.0);
    assert_eq!(sp.max_collision_probability().initial(), 0.0);
}

#[test]
fn interruptions_give_a_geometric_series() {
    for &(m, w, p, rep) in &[(4, 6, 0.1, 9), (1, 1, 0.5, 0), (7, 2, 0.9, 30), (3, 0, 0.0125, 5)] {
        let aut = Automaton::new(&one_task(m, w, p, rep)).unwrap();
        let sp = explore(&aut, &ExploreOptions::default()).unwrap();
        let exact = one_task_expected(m, w, p, rep);
        for sol in [sp.min_expected_time(), sp.random_expected_time()] {
            assert!(sol.converged);
            assert!((sol.initial() - exact).abs() <= 1e-9 * exact, "{} vs {exact}", sol.initial());
            // The proved interval holds the closed form, within the promised error.
            let upper = sol.upper[0];
            assert!(sol.initial() <= exact * (1.0 + 1e-12) && exact <= upper * (1.0 + 1e-12));
            assert!(sol.error() <= 1e-6, "{}", sol.error());
        }
    }
}

#[test]
fn scheduler_choice_matters() {
    // By hand (see common::two_tasks): best is near task, home, far task, home = 8
    // ticks; the random scheduler averages 11.5.
    let aut = Automaton::new(&two_tasks()).unwrap();
    let sp = explore(&aut, &ExploreOptions::default()).unwrap();
    assert_eq!(sp.min_expected_time().initial(), 8.0);
    assert!((sp.random_expected_time().initial() - 11.5).abs() < 1e-12);
    let opt = Optimal::new(&aut, &sp);
    let mut o = opt.clone();
    let r = Simulator::new(&aut).run(&mut o, &mut path_rng(0, 0), &mut ());
    assert_eq!(r.ticks, 8);
}

#[test]
fn turns_has_no_collision_and_known_minimum() {
    let aut = Automaton::new(&turns(0.0)).unwrap();
    let sp = explore(&aut, &ExploreOptions::default()).unwrap();
    assert_eq!(sp.stats().deadlocks, 0);
    assert_eq!(sp.stats().collision_states, 0);
    assert_eq!(sp.max_collision_probability().initial(), 0.0);
    // A first (3 + 5), B may go once A is moving home: A home 3 runs alongside
    // B's 2 + 7 + 2 = 8 + 11 = 19. B first: 2 + 7, then A 3 + 5 + 3 alongside B's
    // 2 home = 9 + 11 = 20. Best 19.
    assert_eq!(sp.min_expected_time().initial(), 19.0);
}

#[test]
fn interrupting_turns_converge() {
    let aut = Automaton::new(&turns(0.2)).unwrap();
    let sp = explore(&aut, &ExploreOptions::default()).unwrap();
    let min = sp.min_expected_time();
    let rnd = sp.random_expected_time();
    assert!(min.converged && rnd.converged);
    assert!(min.error() <= 1e-6 && rnd.error() <= 1e-6, "{} {}", min.error(), rnd.error());
    assert!(min.initial() > 19.0 && min.initial() <= rnd.initial());
    assert_eq!(sp.max_collision_probability().initial(), 0.0);
}

#[test]
fn certain_interruption_never_completes() {
    let aut = Automaton::new(&one_task(2, 2, 1.0, 3)).unwrap();
    let sp = explore(&aut, &ExploreOptions::default()).unwrap();
    assert_eq!(sp.min_expected_time().initial(), f64::INFINITY);
    assert_eq!(sp.random_expected_time().initial(), f64::INFINITY);
}

#[test]
fn max_states_stops_cleanly() {
    let aut = Automaton::new(&seed_like(0.0125)).unwrap();
    let r = explore(&aut, &ExploreOptions { max_states: 1000 });
    assert_eq!(r.err(), Some(ExploreError::TooManyStates { limit: 1000 }));
}

#[test]
fn deadlock_is_found_and_avoided() {
    // A conflicts with B standing at its task and B with A standing at its task: if
    // both go out at once... they may not (the assign is guarded), but a robot home
    // that conflicts with another standing at a task can block the way home.
    use cell_runtime::model::spec::Motion;
    let mut spec = turns(0.0);
    spec.conflicts.clear();
    // A's way home from its task conflicts with B standing at its task, and B's way
    // home with A standing at its task.
    spec.add_conflicts([
        (Motion { robot: 0, from: 1, to: 0 }, Motion { robot: 1, from: 1, to: 1 }),
        (Motion { robot: 0, from: 1, to: 1 }, Motion { robot: 1, from: 1, to: 0 }),
    ])
    .unwrap();
    let aut = Automaton::new(&spec).unwrap();
    let sp = explore(&aut, &ExploreOptions::default()).unwrap();
    assert!(sp.stats().deadlocks > 0);
    // A scheduler can avoid it (send one home before the other finishes), so Rmin is
    // finite, but the random scheduler deadlocks with positive probability.
    assert!(sp.min_expected_time().initial().is_finite());
    assert_eq!(sp.random_expected_time().initial(), f64::INFINITY);
}

/// The proved floor never exceeds the states exploration finds, on every hand-made
/// cell (with interruptions too), and a limit below it is refused before exploring.
#[test]
fn the_states_floor_is_a_lower_bound_and_refuses_at_once() {
    use cell_runtime::analysis::explore::states_floor;
    use cell_runtime::model::spec::Motion;
    let mut blocked = two_by_eight(0.0);
    // Each robot standing at home conflicts with the other moving to its third
    // location: that task no longer counts (the compiler would reject this cell, E0503;
    // the floor must not rely on that).
    let home = |robot| Motion { robot, from: 0, to: 0 };
    let to_third = |robot| Motion { robot, from: 0, to: 3 };
    blocked.add_conflicts([(to_third(0), home(1)), (to_third(1), home(0))]).unwrap();
    let cells = [
        one_task(4, 6, 0.0, 0),
        two_tasks(),
        turns(0.1),
        two_by_eight(0.0),
        two_by_eight(0.2),
        blocked.clone(),
    ];
    let mut floors = Vec::new();
    for spec in &cells {
        let f = states_floor(spec).unwrap();
        let aut = Automaton::new(spec).unwrap();
        let sp = explore(&aut, &ExploreOptions::default()).unwrap();
        assert!(
            f.states() <= sp.stats().states as u128,
            "{}: {f:?} {}",
            spec.name,
            sp.stats().states
        );
        floors.push(f.tasks);
    }
    // two_by_eight: six tasks without dependencies, all clear of the other robot at home;
    // one of them blocked by it in the variant.
    assert_eq!(floors[3], 6);
    assert_eq!(floors[5], 5);
    let aut = Automaton::new(&two_by_eight(0.0)).unwrap();
    let r = explore(&aut, &ExploreOptions { max_states: 63 }).err();
    assert!(matches!(r, Some(ExploreError::ProvablyTooMany { limit: 63, tasks: 6, .. })), "{r:?}");
    // Interrupted on every arrival: the robot never works, nothing is counted for it.
    let mut broken = one_task(4, 6, 1.0, 3);
    broken.robots[0].interrupt = 1.0;
    assert_eq!(states_floor(&broken).unwrap().tasks, 0);
}
