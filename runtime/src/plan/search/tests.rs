//! The search against exhaustive exploration on a small cell.

use super::*;
use crate::analysis::explore::{ExploreOptions, explore};
use crate::model::automaton::Automaton;
use crate::model::automaton::tests::{robot, tasks};
use crate::model::spec::CellSpec;

fn cell() -> CellSpec {
    let mut t = tasks(4);
    t[3].after = vec![0, 1];
    CellSpec {
        name: "s".into(),
        tick_s: 0.1,
        robots: vec![
            robot("A", vec![0, 1, 3], &[3, 4, 2], vec![2, 5, 3], 0.0, 5),
            robot("B", vec![1, 2, 3], &[2, 6, 3], vec![1, 3, 4], 0.0, 5),
        ],
        tasks: t,
        conflicts: Default::default(),
    }
}

#[test]
fn matches_exploration() {
    let aut = Automaton::new(&cell()).unwrap();
    let space = explore(&aut, &ExploreOptions::default()).unwrap();
    let exact = space.min_expected_time().initial();
    let r = optimal(&aut, &SearchOptions { time_limit: None, ..Default::default() }).unwrap();
    assert!(r.proven);
    assert_eq!(r.cycle_ticks.unwrap() as f64, exact);
    assert!(r.root_bound_ticks as f64 <= exact);
    let rp = replay(&aut, &r.actions).unwrap();
    assert!(rp.completed);
    assert_eq!(rp.ticks, r.cycle_ticks.unwrap());
}
