//! The local search on dense generated cells: decoded plans are valid schedules, the
//! search is deterministic, and the moves do what they promise.

use super::decode::Timing;
use super::moves::Moves;
use super::*;
use crate::model::automaton::tests::dense_cell;
use crate::model::automaton::{Automaton, State};
use crate::model::spec::HOME;
use crate::plan::budget::Budget;
use crate::plan::search::{SearchOptions, optimal, replay};

/// Plans of schedules found by the search, and random plans around them, decode to
/// schedules that the shield allows step by step and that complete the cycle in the
/// ticks the decoder reports; none beats the proven optimum.
#[test]
fn decoded_plans_are_valid_schedules() {
    for (seed, robots, tasks, density) in [(2, 4, 12, 0.05), (5, 3, 10, 0.2), (3, 3, 70, 0.02)] {
        let mut spec = dense_cell(seed, robots, tasks, density);
        spec.set_interrupt(0.0);
        let aut = Automaton::new(&spec).unwrap();
        let start = aut.initial();
        let opts = SearchOptions { max_steps: Some(200_000), improve: false, ..Default::default() };
        let r = optimal(&aut, &opts).unwrap();
        let Some(best) = r.cycle_ticks else { continue };
        let floor = if r.proven { best } else { r.lower_bound_ticks };
        let mut dec = Decoder::new(&aut, &start, max_decode_actions(&aut));
        let moves = Moves::new(&aut, &start);
        let mut rng = crate::sim::path_rng(seed, 0);
        let mut plan = Plan::from_actions(aut.n_tasks(), &r.actions);
        let mut acts = Vec::new();
        let mut tm = Timing::default();
        let (mut complete, mut tried) = (0, 0);
        for i in 0..300 {
            if i > 0 {
                moves.perturb(&mut plan, &tm, &mut rng);
            }
            tried += 1;
            let Some(c) = dec.run(&plan, &mut Budget::unlimited(), Some(&mut acts)) else {
                continue;
            };
            tm.clone_from(dec.timing());
            complete += 1;
            let rp = replay(&aut, &acts).unwrap_or_else(|e| panic!("{}: {e}", spec.name));
            assert!(rp.completed);
            assert_eq!(rp.ticks, c.0);
            assert!(c.0 >= floor, "decoded {} below the bound {floor}", c.0);
        }
        // Dense conflicts (and tasks put before their own dependencies) make many
        // random plans deadlock; some must decode.
        assert!(complete >= 5, "{seed}: only {complete} of {tried} plans decoded");
    }
}

/// The local search never returns a schedule worse than its start, and the same
/// options give the same schedule.
#[test]
fn improve_is_deterministic_and_no_worse_than_its_start() {
    let mut spec = dense_cell(2, 4, 12, 0.05);
    spec.set_interrupt(0.0);
    let aut = Automaton::new(&spec).unwrap();
    let start = aut.initial();
    let plan = construct(&aut, &start);
    let mut dec = Decoder::new(&aut, &start, max_decode_actions(&aut));
    let mut init = Vec::new();
    let c0 = dec.run(&plan, &mut Budget::unlimited(), Some(&mut init)).expect("decodes").0;
    let opts = LnsOptions { seed: 3, threads: 2, max_steps: 200_000, floor: 0, deadline: None };
    let a = improve(&aut, &start, Some(&init), &opts, &mut Budget::unlimited()).unwrap();
    let b = improve(&aut, &start, Some(&init), &opts, &mut Budget::unlimited()).unwrap();
    assert_eq!(a, b);
    assert!(a.1 <= c0);
    let rp = replay(&aut, &a.0).unwrap();
    assert!(rp.completed && rp.ticks == a.1);
}

/// Whether `p` is a plan of the same tasks as `q`: each planned task once in the
/// order, with a robot that reaches it.
fn well_formed(moves: &Moves, p: &Plan, q: &Plan) -> bool {
    let mut a = p.order.clone();
    let mut b = q.order.clone();
    a.sort_unstable();
    b.sort_unstable();
    a == b && p.order.iter().all(|&t| moves.capable[t as usize].contains(&p.robot_of[t as usize]))
}

/// Ruin and recreate hands work from a robot that does everything it reaches to
/// robots that have time: from such a lopsided plan, keeping each recreated plan
/// that decodes no worse, the cycle gets much shorter; every plan it makes is well
/// formed.
#[test]
fn ruin_and_recreate_spreads_a_lopsided_plan() {
    let mut spec = dense_cell(4, 4, 24, 0.0);
    spec.set_interrupt(0.0);
    let aut = Automaton::new(&spec).unwrap();
    let start = aut.initial();
    let moves = Moves::new(&aut, &start);
    let mut plan = construct(&aut, &start);
    for &t in &plan.order {
        if moves.capable[t as usize].contains(&0) {
            plan.robot_of[t as usize] = 0;
        }
    }
    let mut dec = Decoder::new(&aut, &start, max_decode_actions(&aut));
    let c0 = dec.run(&plan, &mut Budget::unlimited(), None).expect("decodes");
    let (mut cur, mut cost, mut tm) = (plan.clone(), c0, dec.timing().clone());
    let mut rng = crate::sim::path_rng(1, 0);
    for _ in 0..200 {
        let mut p = cur.clone();
        moves.ruin_recreate(&mut p, &tm, &mut rng);
        assert!(well_formed(&moves, &p, &plan));
        if let Some(c) = dec.run(&p, &mut Budget::unlimited(), None) {
            if c <= cost {
                (cur, cost, tm) = (p, c, dec.timing().clone());
            }
        }
    }
    assert!(cost.0 * 3 < c0.0 * 2, "cycle {} from {}", cost.0, c0.0);
    // Without the timing it still makes plans of the same tasks.
    let mut p = cur.clone();
    moves.ruin_recreate(&mut p, &Timing::default(), &mut rng);
    assert!(well_formed(&moves, &p, &plan));
}

/// A reroute makes a plan of the same tasks whose longest route is no longer than
/// the start's, whose order puts every task after its dependencies (so it
/// decodes), and that differs from the start.
#[test]
fn reroute_shortens_routes_and_keeps_dependencies() {
    for seed in [1, 2, 3] {
        let mut spec = dense_cell(seed, 4, 24, 0.0);
        spec.set_interrupt(0.0);
        let aut = Automaton::new(&spec).unwrap();
        let start = aut.initial();
        let moves = Moves::new(&aut, &start);
        let plan = construct(&aut, &start);
        let longest = |p: &Plan| {
            (0..aut.n_robots())
                .map(|r| {
                    let seq: Vec<u32> = p.tasks_of(r).collect();
                    moves.route(r, HOME, &seq)
                })
                .max()
                .unwrap()
        };
        let mut p = plan.clone();
        moves.reroute(&mut p, 5_000, &mut crate::sim::path_rng(seed, 0));
        assert!(well_formed(&moves, &p, &plan));
        assert_ne!(p, plan);
        assert!(longest(&p) <= longest(&plan), "{} > {}", longest(&p), longest(&plan));
        let rank: Vec<usize> = {
            let mut r = vec![0; aut.n_tasks()];
            for (i, &t) in p.order.iter().enumerate() {
                r[t as usize] = i;
            }
            r
        };
        for &t in &p.order {
            for &d in &spec.tasks[t as usize].after {
                assert!(rank[d] < rank[t as usize], "{d} not before {t}");
            }
        }
        assert!(dec_ok(&aut, &start, &p));
    }
}

fn dec_ok(aut: &Automaton, start: &State, p: &Plan) -> bool {
    let mut dec = Decoder::new(aut, start, max_decode_actions(aut));
    dec.run(p, &mut Budget::unlimited(), None).is_some()
}
