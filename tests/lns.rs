//! The search's local search ([`cell_runtime::plan::lns`]) on generated cells: the schedule it
//! finds is valid (replayed through the shield and the invariant monitor), never worse
//! than the greedy seed, the same for a seed, a step budget and a thread count; and a
//! cell the exact search proves at once is searched exactly as without it.

use cell_runtime::model::automaton::{Action, Automaton};
use cell_runtime::model::spec::CellSpec;
use cell_runtime::plan::search::{SearchOptions, SearchResult, optimal};
use cell_runtime::sim::monitor::Monitor;
use cellc::generate::{GenOptions, generate};
use cellc_tests::root;
use std::path::Path;

fn compile(path: &Path) -> CellSpec {
    cellc::api::compile::compile_file(path, Some(0.0))
        .map(|p| p.spec)
        .unwrap_or_else(|_| panic!("{} does not compile", path.display()))
}

fn generated(robots: usize, tasks: usize, seed: u64) -> CellSpec {
    let text = generate(&GenOptions {
        robots,
        tasks,
        seed,
        interrupt: 0.0,
    })
    .unwrap();
    let dir = std::env::temp_dir().join(format!("cellc-test-lns-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("gen_{robots}x{tasks}_{seed}.cell"));
    std::fs::write(&path, text).unwrap();
    let spec = compile(&path);
    let _ = std::fs::remove_file(&path);
    spec
}

/// Replays `actions` through the shield and the monitor; the ticks taken.
fn replay_checked(aut: &Automaton, spec: &CellSpec, actions: &[Action]) -> u64 {
    let mut mon = Monitor::new(spec, 1_000_000);
    let mut s = aut.initial();
    mon.begin(&s);
    let mut acts = Vec::new();
    let mut rng = cell_runtime::sim::seeded_rng(0);
    let mut ticks = 0u64;
    for &a in actions {
        aut.allowed(&s, &mut acts);
        assert!(acts.contains(&a), "{} not allowed", aut.action_name(a));
        ticks += aut.step(&mut s, a, &mut rng) as u64;
        mon.observe(&s);
    }
    assert!(aut.cycle_completed(&s));
    assert_eq!(mon.count(), 0, "{:?}", mon.violations());
    ticks
}

fn search(aut: &Automaton, steps: u64, improve: bool, threads: usize) -> SearchResult {
    optimal(
        aut,
        &SearchOptions {
            time_limit: None,
            max_steps: Some(steps),
            improve,
            threads,
            ..Default::default()
        },
    )
    .unwrap()
}

#[test]
fn the_local_search_beats_the_seed_with_a_valid_schedule() {
    let spec = generated(10, 40, 0);
    let aut = Automaton::new(&spec).unwrap();
    let r = search(&aut, 500_000, true, 2);
    let c = r.cycle_ticks.expect("a schedule");
    let greedy = r.greedy_ticks.expect("a greedy seed");
    assert!(c < greedy, "cycle {c} not below the greedy seed's {greedy}");
    assert!(r.lower_bound_ticks <= c);
    assert_eq!(replay_checked(&aut, &spec, &r.actions), c);
    // The same budget without the local search finds no better schedule here.
    let plain = search(&aut, 500_000, false, 2);
    assert!(
        c <= plain.cycle_ticks.unwrap(),
        "{c} vs {:?}",
        plain.cycle_ticks
    );
}

#[test]
fn the_result_is_the_same_for_a_seed_budget_and_thread_count() {
    let spec = generated(4, 20, 1);
    let aut = Automaton::new(&spec).unwrap();
    let a = search(&aut, 150_000, true, 2);
    let b = search(&aut, 150_000, true, 2);
    assert_eq!(a.actions, b.actions);
    assert_eq!(
        (a.cycle_ticks, a.lower_bound_ticks, a.steps),
        (b.cycle_ticks, b.lower_bound_ticks, b.steps)
    );
    // One stream: another result, as valid and no worse than the seed.
    let one = search(&aut, 150_000, true, 1);
    let c = one.cycle_ticks.unwrap();
    assert!(c <= one.greedy_ticks.unwrap());
    assert_eq!(replay_checked(&aut, &spec, &one.actions), c);
}

#[test]
fn a_cell_proven_within_the_probe_is_searched_as_without_the_local_search() {
    // The underbody cell is proven in a few thousand steps, within the exact search's
    // probe, so the local search never runs and costs nothing.
    let spec = compile(&root().join("examples/underbody.cell"));
    let aut = Automaton::new(&spec).unwrap();
    let on = search(&aut, 1_000_000, true, 2);
    let off = search(&aut, 1_000_000, false, 2);
    assert!(on.proven);
    assert_eq!(
        (on.cycle_ticks, on.steps, on.expanded),
        (off.cycle_ticks, off.steps, off.expanded)
    );
    assert_eq!(
        replay_checked(&aut, &spec, &on.actions),
        on.cycle_ticks.unwrap()
    );
}
