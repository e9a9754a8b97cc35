//! The learner on a one-robot cell: false alarms within the stated rate, changes of
//! the interruption rate found and the estimate restarted, events turned into
//! observations, nonsense refused.

use super::change::{Direction, FALSE_ALARM_RATE};
use super::*;
use crate::model::spec::{RobotSpec, TaskSpec};
use crate::sim::seeded_rng;
use rand::Rng;

/// One robot reaching two tasks; interrupt `p`, repair 8 s, tick 0.1 s.
fn cell(p: f64) -> CellSpec {
    CellSpec {
        name: "c".into(),
        tick_s: 0.1,
        robots: vec![RobotSpec {
            name: "R0".into(),
            reach: vec![0, 1],
            move_ticks: vec![0, 10, 12, 10, 0, 5, 12, 5, 0],
            work_ticks: vec![15, 20],
            interrupt: p,
            repair_ticks: 80,
        }],
        tasks: vec![
            TaskSpec { name: "t0".into(), after: vec![] },
            TaskSpec { name: "t1".into(), after: vec![0] },
        ],
        conflicts: Default::default(),
    }
}

/// `n` arrivals of robot 0, interrupted with probability `p(i)` at arrival `i`; the
/// changes detected.
fn arrivals(l: &mut Learner, seed: u64, n: u64, p: impl Fn(u64) -> f64) -> Vec<Change> {
    let mut rng = seeded_rng(seed);
    (0..n)
        .filter_map(|i| {
            let x = rng.random::<f64>() < p(i);
            l.observe_arrival(0, x, i as f64)
        })
        .collect()
}

const SEEDS: u64 = 20;
const N: u64 = 10_000;

#[test]
fn false_alarms_stay_under_the_stated_rate() {
    // No change: 1 % throughout, the cell says 1 %; and a cell that is wrong from the
    // start (it says 1.25 %, the robot does 5 %), which is no change either.
    for (declared, truth) in [(0.01, 0.01), (0.0125, 0.05), (0.0, 0.0)] {
        let mut alarms = 0;
        for seed in 0..SEEDS {
            let mut l = Learner::new(&cell(declared));
            alarms += arrivals(&mut l, seed, N, |_| truth).len();
        }
        let rate = alarms as f64 / (SEEDS * N) as f64;
        eprintln!(
            "false alarms, cell {declared}, robot {truth}: {alarms} in {} arrivals ({rate:.1e} per arrival, stated {FALSE_ALARM_RATE:.0e})",
            SEEDS * N
        );
        assert!(rate <= FALSE_ALARM_RATE, "{rate}");
    }
}

#[test]
fn a_rise_from_1_to_10_percent_is_found_and_the_estimate_restarts() {
    let at = 5_000;
    let mut delays = Vec::new();
    let mut covered = 0;
    let mut point_errors = Vec::new();
    for seed in 0..SEEDS {
        let mut l = Learner::new(&cell(0.01));
        let changes = arrivals(&mut l, seed, N, |i| if i < at { 0.01 } else { 0.10 });
        let first = changes
            .iter()
            .find(|c| c.arrival > at)
            .unwrap_or_else(|| panic!("seed {seed}: no change found"));
        assert_eq!(first.direction, Direction::Up);
        assert!(first.before < 0.02 && first.after > first.before, "{first:?}");
        point_errors.push((first.arrival - first.since).abs_diff(at));
        delays.push(first.arrival - at);
        // After the change the estimate is the new rate's (about 4900 arrivals: a
        // standard deviation of 0.43 %), and its interval covers 10 % about 95 % of
        // the time.
        let p = &l.parameters()[0];
        assert_eq!(p.kind, ParamKind::Interrupt);
        let Estimate::Value { mean, low, high, .. } = p.estimate else { panic!() };
        assert!((mean - 0.10).abs() < 0.02, "seed {seed}: {mean}");
        covered += usize::from(low < 0.10 && 0.10 < high);
    }
    // At least 16 of 20 (the binomial 1.6 % quantile of 95 % coverage).
    assert!(covered >= 16, "{covered} of {SEEDS}");
    // The estimated change point is mostly close to the truth.
    point_errors.sort();
    let median_error = point_errors[point_errors.len() / 2];
    eprintln!(
        "change point error: median {median_error}, max {} arrivals",
        point_errors[point_errors.len() - 1]
    );
    assert!(median_error < 100, "{point_errors:?}");
    delays.sort();
    let mean = delays.iter().sum::<u64>() as f64 / delays.len() as f64;
    eprintln!(
        "detection delay 1 % -> 10 %: mean {mean:.0}, median {}, max {} arrivals over {SEEDS} seeds; interval after it covers 10 % in {covered} of {SEEDS}",
        delays[delays.len() / 2],
        delays[delays.len() - 1]
    );
    // The CUSUM's expected delay is about h / E[llr] = 9.9 / 0.092 = 108 arrivals.
    assert!(mean < 250.0, "{mean}");
    assert!(delays[delays.len() - 1] < 600);
}

#[test]
fn a_fall_is_found_too() {
    let mut l = Learner::new(&cell(0.10));
    let changes = arrivals(&mut l, 3, N, |i| if i < 3000 { 0.10 } else { 0.01 });
    let c = changes.iter().find(|c| c.arrival > 3000).expect("a change");
    assert_eq!(c.direction, Direction::Down);
    assert!(c.arrival < 3000 + 600, "{c:?}");
}

fn ev(l: &mut Learner, e: Event) -> Result<Option<Change>, EventError> {
    l.apply(&e)
}

#[test]
fn events_become_observations() {
    let mut l = Learner::new(&cell(0.5));
    use Event::*;
    for k in 0..6 {
        // Each command starts at the latest event: the previous repair's end.
        let t = 16.6 * k as f64;
        ev(&mut l, Command { id: 3 * k, robot: 0, to: 1 }).unwrap();
        ev(&mut l, Arrived { robot: 0, at: 1, time: t + 1.0 }).unwrap();
        ev(&mut l, Done { robot: 0, at: 1, time: t + 2.8 }).unwrap();
        ev(&mut l, Command { id: 3 * k + 1, robot: 0, to: 2 }).unwrap();
        ev(&mut l, Interrupted { robot: 0, at: 2, time: t + 3.4 }).unwrap();
        ev(&mut l, Command { id: 3 * k + 2, robot: 0, to: 0 }).unwrap();
        ev(&mut l, Arrived { robot: 0, at: 0, time: t + 4.6 }).unwrap();
        ev(&mut l, Repaired { robot: 0, time: t + 16.6 }).unwrap();
    }
    let ps = l.parameters();
    let find = |k: ParamKind| ps.iter().find(|p| p.kind == k).unwrap();
    let interrupt = find(ParamKind::Interrupt);
    assert_eq!(interrupt.observed, 12);
    assert!(matches!(interrupt.estimate, Estimate::NotEnough { count: 12, .. }));
    let repair = find(ParamKind::Repair);
    assert!((repair.estimate.mean().unwrap() - 12.0).abs() < 1e-9);
    assert!(repair.flagged && (repair.declared - 8.0).abs() < 1e-9);
    let work = find(ParamKind::Duration { task: 0 });
    assert!((work.estimate.mean().unwrap() - 1.8).abs() < 1e-9);
    assert!(work.flagged);
    let m = find(ParamKind::Move { from: 0, to: 1 });
    assert!((m.estimate.mean().unwrap() - 1.0).abs() < 1e-9);
    assert!(!m.flagged, "1 s declared, 1 s measured");
    assert_eq!(find(ParamKind::Move { from: 1, to: 2 }).observed, 6);
    assert!(!ps.iter().any(|p| p.kind == ParamKind::Duration { task: 1 }));
    // The learned cell takes the estimates with enough data, rounded to ticks.
    let learned = l.learned_spec();
    assert_eq!(learned.robots[0].repair_ticks, 120);
    assert_eq!(learned.robots[0].work_ticks, vec![18, 20]);
    assert_eq!(learned.robots[0].interrupt, 0.5, "not enough arrivals");
    assert!(learned.validate().is_ok());
}

#[test]
fn events_that_make_no_sense_are_refused_and_change_nothing() {
    use Event::*;
    let mut l = Learner::new(&cell(0.0));
    let bad = |l: &mut Learner, e: Event, what: &str| {
        let err = l.apply(&e).unwrap_err();
        assert!(err.0.contains(what), "{e:?}: {err}");
    };
    bad(&mut l, Arrived { robot: 0, at: 1, time: 1.0 }, "it is idle at `home`");
    bad(&mut l, Command { id: 0, robot: 0, to: 0 }, "already at `home`");
    bad(&mut l, Command { id: 0, robot: 7, to: 1 }, "no robot 7");
    bad(&mut l, Command { id: 0, robot: 0, to: 9 }, "no location 9");
    bad(&mut l, Repaired { robot: 0, time: 1.0 }, "repaired, but it is idle");
    bad(&mut l, Reject { id: 4 }, "no robot is carrying out");
    l.apply(&Command { id: 0, robot: 0, to: 1 }).unwrap();
    bad(&mut l, Arrived { robot: 0, at: 2, time: 1.0 }, "it is moving to `t0`");
    bad(&mut l, Done { robot: 0, at: 1, time: 1.0 }, "it is moving to `t0`");
    l.apply(&Arrived { robot: 0, at: 1, time: 5.0 }).unwrap();
    bad(&mut l, Done { robot: 0, at: 1, time: 4.0 }, "time goes backwards");
    bad(&mut l, Done { robot: 0, at: 1, time: f64::NAN }, "not a time");
    bad(&mut l, Command { id: 1, robot: 0, to: 2 }, "working at `t0`");
    l.apply(&Done { robot: 0, at: 1, time: 6.5 }).unwrap();
    // A rejected command leaves the robot where it was.
    l.apply(&Command { id: 2, robot: 0, to: 2 }).unwrap();
    l.apply(&Reject { id: 2 }).unwrap();
    bad(&mut l, Arrived { robot: 0, at: 2, time: 7.0 }, "idle at `t0`");
    let ps = l.parameters();
    assert_eq!(ps.len(), 3, "{ps:?}"); // interrupt, duration t0, move home -> t0
}

#[test]
fn a_robot_slow_on_the_moves_it_made_is_taken_slow_on_the_others() {
    let mut l = Learner::new(&cell(0.0));
    // Declared: home -> t0 1 s, t0 -> t1 0.5 s, home -> t1 1.2 s. Observed three times
    // slower, on one move first: one path does not set the robot's speed.
    for _ in 0..6 {
        l.observe_move(0, 0, 1, 3.0);
    }
    let learned = l.learned_spec();
    assert_eq!(learned.robots[0].move_ticks, vec![0, 30, 12, 10, 0, 5, 12, 5, 0]);
    assert_eq!(move_ratio(0, &l.parameters()), None);
    for _ in 0..6 {
        l.observe_move(0, 1, 2, 1.5);
    }
    // Two moves with enough data: every other move is three times its declared time.
    assert!((move_ratio(0, &l.parameters()).unwrap() - 3.0).abs() < 1e-9);
    let learned = l.learned_spec();
    assert_eq!(learned.robots[0].move_ticks, vec![0, 30, 36, 30, 0, 15, 36, 15, 0]);
    assert!(learned.validate().is_ok());
}
