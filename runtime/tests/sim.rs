mod common;

use cell_runtime::model::automaton::{Action, Automaton, Phase};
use cell_runtime::sim::monitor::Monitor;
use cell_runtime::sim::{PathEnd, Random, Simulator, TraceRecorder, path_rng, simulate_many};
use common::*;

#[test]
fn one_robot_one_task_cycle_time_is_move_work_move() {
    let aut = Automaton::new(&one_task(4, 6, 0.0, 0)).unwrap();
    let mut sim = Simulator::new(&aut);
    let r = sim.run(&mut Random, &mut path_rng(1, 0), &mut ());
    assert_eq!(r.end, PathEnd::Completed);
    assert_eq!(r.ticks, 4 + 6 + 4);
    // assign, advance (arrive + work), advance (work done), home, advance.
    assert_eq!(r.steps, 5);
    assert!((r.seconds(&aut) - 1.4).abs() < 1e-12);
}

#[test]
fn trace_has_the_phases_in_order() {
    let aut = Automaton::new(&one_task(4, 6, 0.0, 0)).unwrap();
    let mut trace = TraceRecorder::new(&aut);
    Simulator::new(&aut).run(&mut Random, &mut path_rng(1, 0), &mut trace);
    let ev: Vec<_> = trace.finish().iter().map(|e| (e.phase, e.start, e.end, e.task)).collect();
    assert_eq!(
        ev,
        vec![
            (Phase::Moving, 0, 4, Some(0)),
            (Phase::Working, 4, 10, Some(0)),
            (Phase::Moving, 10, 14, None)
        ]
    );
}

#[test]
fn turns_never_both_at_their_tasks() {
    let aut = Automaton::new(&turns(0.0)).unwrap();
    let mut sim = Simulator::new(&aut);
    let mut allowed = Vec::new();
    for i in 0..200 {
        let mut rng = path_rng(2, i);
        let r = sim.run(&mut Random, &mut rng, &mut ());
        assert!(r.completed());
        // A: 3 + 5, B: 2 + 7; in turns, the second waits for the first to finish its
        // work, so a cycle takes at least 8 + 9 ticks and at most 8 + 9 + homes.
        assert!(r.ticks >= 17, "{}", r.ticks);
    }
    // From the initial state both may start, but after one assign the other may not.
    let mut s = aut.initial();
    aut.allowed(&s, &mut allowed);
    assert_eq!(
        allowed,
        vec![Action::Assign { robot: 0, task: 0 }, Action::Assign { robot: 1, task: 1 }]
    );
    aut.apply(&mut s, Action::Assign { robot: 0, task: 0 });
    aut.allowed(&s, &mut allowed);
    assert_eq!(allowed, vec![Action::Advance]);
}

#[test]
fn hundred_thousand_interrupted_cycles_without_violations() {
    let spec = turns(0.3);
    let aut = Automaton::new(&spec).unwrap();
    let mut mon = Monitor::new(&spec, 10_000);
    let mut sim = Simulator::new(&aut);
    let mut interrupted = 0;
    for i in 0..100_000 {
        let r = sim.run(&mut Random, &mut path_rng(3, i), &mut mon);
        assert!(r.completed(), "{r:?}");
        interrupted += (r.ticks > 30) as u32;
    }
    assert_eq!(mon.count(), 0, "{:?}", &mon.violations()[..mon.violations().len().min(5)]);
    assert!(interrupted > 10_000);
}

#[test]
fn seed_like_cell_completes_without_violations() {
    let spec = seed_like(0.0125);
    let aut = Automaton::new(&spec).unwrap();
    let mut mon = Monitor::new(&spec, 10_000);
    let mut sim = Simulator::new(&aut);
    for i in 0..5_000 {
        let r = sim.run(&mut Random, &mut path_rng(4, i), &mut mon);
        assert!(r.completed(), "{r:?}");
    }
    assert_eq!(mon.count(), 0, "{:?}", &mon.violations()[..mon.violations().len().min(5)]);
}

#[test]
fn results_do_not_depend_on_threads() {
    let aut = Automaton::new(&seed_like(0.05)).unwrap();
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let a = one.install(|| simulate_many(&aut, &Random, 9, 1000, 10_000));
    let b = simulate_many(&aut, &Random, 9, 1000, 10_000);
    assert_eq!(a, b);
    let c = simulate_many(&aut, &Random, 10, 1000, 10_000);
    assert_ne!(a, c);
}

#[test]
fn short_cut_off_is_reported() {
    let aut = Automaton::new(&seed_like(0.0)).unwrap();
    let r = Simulator::new(&aut).with_max_steps(5).run(&mut Random, &mut path_rng(0, 0), &mut ());
    assert_eq!(r.end, PathEnd::CutOff);
    assert_eq!(r.steps, 5);
}
