//! `cellc optimal`: the search's proven optimum against exact exploration, replay of
//! the schedule through the shield and the invariant monitor, admissibility of the
//! lower bound on examples and on generated small cells.

use cell_runtime::analysis::explore::{ExploreOptions, explore};
use cell_runtime::model::automaton::{Action, Automaton};
use cell_runtime::model::spec::{CellSpec, Conflicts, Motion, RobotSpec, TaskSpec};
use cell_runtime::plan::bounds::routes::RouteScratch;
use cell_runtime::plan::search::{Bound, SearchOptions, best_case, expected_lower_bound, optimal};
use cell_runtime::sim::monitor::Monitor;
use cellc_tests::root;
use codespan_reporting::term::termcolor::NoColor;
use proptest::prelude::*;
use proptest::test_runner::RngSeed;

fn spec_of(rel: &str) -> Option<CellSpec> {
    cellc::api::compile::compile_file(&root().join(rel), Some(0.0))
        .ok()
        .map(|p| p.spec)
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

/// Search, explore, compare; returns (optimum, root bound) in ticks.
fn check_cell(spec: &CellSpec) -> Option<(u64, u64)> {
    let aut = Automaton::new(spec).unwrap();
    let space = explore(
        &aut,
        &ExploreOptions {
            max_states: 3_000_000,
        },
    )
    .ok()?;
    let exact = space.min_expected_time().initial();
    let r = optimal(
        &aut,
        &SearchOptions {
            time_limit: None,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(r.proven, "{}: not proven", spec.name);
    if !exact.is_finite() {
        assert_eq!(r.cycle_ticks, None, "{}", spec.name);
        return None;
    }
    let c = r.cycle_ticks.expect("a schedule");
    assert!(
        (c as f64 - exact).abs() < 1e-9,
        "{}: search {c} vs explore {exact}",
        spec.name
    );
    assert!(
        r.root_bound_ticks <= c,
        "{}: bound {} > optimum {c}",
        spec.name,
        r.root_bound_ticks
    );
    assert_eq!(replay_checked(&aut, spec, &r.actions), c);
    Some((c, r.root_bound_ticks))
}

#[test]
fn examples_and_fixtures_match_exploration() {
    let mut files = vec![
        "examples/small_glue.cell".to_string(),
        "examples/fixture_station.cell".to_string(),
        "tests/fixtures/storm/underbody_reduced.cell".to_string(),
    ];
    let mut ok: Vec<_> = std::fs::read_dir(root().join("tests/fixtures/ok"))
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "cell"))
        .map(|p| {
            format!(
                "tests/fixtures/ok/{}",
                p.file_name().unwrap().to_string_lossy()
            )
        })
        .collect();
    ok.sort();
    files.extend(ok);
    let mut checked = 0;
    for f in &files {
        let Some(spec) = spec_of(f) else { continue };
        if let Some((c, lb)) = check_cell(&spec) {
            checked += 1;
            eprintln!(
                "{f}: optimum {c} ticks, root bound {lb} ({:.1} %)",
                100.0 * lb as f64 / c.max(1) as f64
            );
        }
    }
    assert!(checked >= 3, "only {checked} cells checked");
}

#[test]
fn the_search_stops_cleanly_at_its_memory_bound() {
    // fixture_station: the bound at the start (112 ticks) is below the optimum (123),
    // so the search must expand states, and 1 byte is reached at once.
    let spec = spec_of("examples/fixture_station.cell").unwrap();
    let aut = Automaton::new(&spec).unwrap();
    let full = optimal(
        &aut,
        &SearchOptions {
            time_limit: None,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(full.proven && !full.stopped_by_memory && full.bytes > 0);
    let opts = SearchOptions {
        time_limit: None,
        dive_every: 0,
        max_bytes: Some(1),
        ..Default::default()
    };
    let r = optimal(&aut, &opts).unwrap();
    assert!(r.stopped_by_memory && !r.proven, "{r:?}");
    assert!(r.lower_bound_ticks <= full.cycle_ticks.unwrap());
    assert!(r.cycle_ticks.unwrap() >= full.cycle_ticks.unwrap());
}

#[test]
fn the_cli_reports_json() {
    let mut out = Vec::new();
    let mut err = NoColor::new(Vec::new());
    let file = root().join("examples/small_glue.cell");
    let code = cellc_cli::run(
        [
            "cellc",
            "optimal",
            file.to_str().unwrap(),
            "--interrupt",
            "0",
            "--json",
        ],
        &mut out,
        &mut err,
    );
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(v["proven"], true);
    assert!((v["cycle_s"].as_f64().unwrap() - 11.0).abs() < 1e-9);
    assert!(v["schedule"].as_array().is_some_and(|s| !s.is_empty()));
}

/// Two robots whose work at their own tasks conflicts: the work is serialised, which
/// only the conflict zones of the tour relaxation see; its bound must rise above the
/// route bound's and stay at most the optimum.
#[test]
fn conflict_zones_serialise_work() {
    let robot = |name: &str, reach: Vec<usize>| {
        let l = reach.len() + 1;
        let mut mv = vec![2u32; l * l];
        for a in 0..l {
            mv[a * l + a] = 0;
        }
        RobotSpec {
            name: name.into(),
            work_ticks: reach.iter().map(|_| 20).collect(),
            reach,
            move_ticks: mv,
            interrupt: 0.0,
            repair_ticks: 3,
        }
    };
    let robots = vec![robot("A", vec![0, 1]), robot("B", vec![2, 3])];
    // Every motion of A ending at a task conflicts with every motion of B ending at one.
    let mut pairs = Vec::new();
    for fa in 0..3u16 {
        for ta in 1..3u16 {
            for fb in 0..3u16 {
                for tb in 1..3u16 {
                    pairs.push((
                        Motion {
                            robot: 0,
                            from: fa,
                            to: ta,
                        },
                        Motion {
                            robot: 1,
                            from: fb,
                            to: tb,
                        },
                    ));
                }
            }
        }
    }
    let spec = CellSpec {
        name: "zones".into(),
        tick_s: 0.1,
        conflicts: Conflicts::from_pairs(&robots, pairs).unwrap(),
        robots,
        tasks: (0..4)
            .map(|t| TaskSpec {
                name: format!("t{t}"),
                after: vec![],
            })
            .collect(),
    };
    let aut = Automaton::new(&spec).unwrap();
    let b = Bound::new(&aut);
    assert!(b.zone_stats().0 >= 1);
    let p = b.parts(
        &aut,
        &aut.initial(),
        &mut Vec::new(),
        &mut RouteScratch::default(),
    );
    let r = optimal(
        &aut,
        &SearchOptions {
            time_limit: None,
            ..Default::default()
        },
    )
    .unwrap();
    let c = r.cycle_ticks.unwrap();
    // Each robot alone: 2 + 20 + 2 + 20 + 2 = 46; serialised, the four works take 80.
    assert_eq!(p.route, 46, "{p:?}");
    assert!(p.tours >= 80, "{p:?}");
    assert!(p.max() <= c, "{p:?} > optimum {c}");
}

/// A generated 4 x 20 line that the partition bound proves: its root bound is the
/// optimum of the relaxation over all 20 tasks, above the tour relaxation and the
/// route bound (14 tasks), and the search, finding a schedule that meets it, stops
/// with a proof (though open states' own bounds are lower).
#[test]
fn the_partition_bound_proves_a_generated_line() {
    let spec = cellc::generate::generated_spec(&cellc::generate::GenOptions {
        robots: 4,
        tasks: 20,
        seed: 1,
        interrupt: 0.0,
    })
    .unwrap();
    let aut = Automaton::new(&spec).unwrap();
    let b = Bound::new(&aut);
    let p = b.parts(
        &aut,
        &aut.initial(),
        &mut Vec::new(),
        &mut RouteScratch::default(),
    );
    assert!(p.partition > p.tours && p.partition > p.route, "{p:?}");
    let r = optimal(
        &aut,
        &SearchOptions {
            time_limit: None,
            max_steps: Some(cell_runtime::plan::search::default_steps(&aut)),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(r.root_bound_ticks, p.partition);
    assert!(r.proven, "{r:?}");
    assert_eq!(r.cycle_ticks, Some(p.partition));
    assert_eq!(replay_checked(&aut, &spec, &r.actions), p.partition);
}

fn small_cell() -> impl Strategy<Value = CellSpec> {
    (4usize..=6, 2usize..=3, any::<u64>()).prop_map(|(n, nr, seed)| {
        let mut x = seed | 1;
        let mut next = move |m: u64| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x % m
        };
        let tasks: Vec<TaskSpec> = (0..n)
            .map(|t| TaskSpec {
                name: format!("t{t}"),
                after: (0..t).filter(|_| next(5) == 0).collect(),
            })
            .collect();
        // Each task reached by one robot or by all of them.
        let mut reach = vec![Vec::new(); nr];
        for t in 0..n {
            let k = next(nr as u64 + 1) as usize;
            if k < nr {
                reach[k].push(t);
            } else {
                for r in reach.iter_mut() {
                    r.push(t);
                }
            }
        }
        let robots: Vec<RobotSpec> = reach
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let l = r.len() + 1;
                let mut mv = vec![0; l * l];
                for a in 0..l {
                    for b in 0..l {
                        if a != b {
                            mv[a * l + b] = 1 + next(6) as u32;
                        }
                    }
                }
                RobotSpec {
                    name: format!("R{i}"),
                    reach: r.clone(),
                    move_ticks: mv,
                    work_ticks: r.iter().map(|_| next(8) as u32).collect(),
                    interrupt: 0.0,
                    repair_ticks: 3,
                }
            })
            .collect();
        // A few declared conflicts between tasks (never at home).
        let mut conflicts = Vec::new();
        for _ in 0..next(3) {
            let (l0, l1) = (robots[0].locations() as u64, robots[1].locations() as u64);
            if l0 > 1 && l1 > 1 {
                let a = 1 + next(l0 - 1) as u16;
                let b = 1 + next(l1 - 1) as u16;
                // As a declared conflict: every motion ending there, either way.
                for fa in 0..l0 as u16 {
                    for fb in 0..l1 as u16 {
                        let pair = (
                            Motion {
                                robot: 0,
                                from: fa,
                                to: a,
                            },
                            Motion {
                                robot: 1,
                                from: fb,
                                to: b,
                            },
                        );
                        if !conflicts.contains(&pair) {
                            conflicts.push(pair);
                        }
                    }
                }
            }
        }
        let conflicts = Conflicts::from_pairs(&robots, conflicts).unwrap();
        CellSpec {
            name: format!("gen{seed}"),
            tick_s: 0.1,
            robots,
            tasks,
            conflicts,
        }
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, rng_seed: RngSeed::Fixed(5), ..ProptestConfig::default() })]
    #[test]
    fn bound_is_admissible_and_search_is_exact(spec in small_cell()) {
        prop_assume!(spec.validate().is_ok());
        let aut = Automaton::new(&spec).unwrap();
        // A generated cell whose space is too large for a quick exact check is not a
        // case of this property (rare: six tasks that every robot reaches).
        let space = explore(&aut, &ExploreOptions { max_states: 300_000 });
        prop_assume!(space.is_ok(), "state space above the test's limit");
        let space = space.unwrap();
        let v = space.min_expected_time();
        // Both bounds are below the exact value in every reachable state.
        let b = Bound::new(&aut);
        let mut buf = Vec::new();
        let mut sc = RouteScratch::default();
        for i in 0..space.n_states() {
            let s = space.state(&aut, i).unwrap();
            let h = b.eval(&aut, &s, &mut buf) as f64;
            let hs = b.eval_strong(&aut, &s, &mut buf, &mut sc) as f64;
            prop_assert!(hs >= h);
            prop_assert!(hs <= v.values[i] + 1e-9, "state {i}: bound {hs} > {}", v.values[i]);
            // Every part with its one-off budget (the assignment and tour relaxations
            // included), on at most about 300 states of the cell.
            if i % space.n_states().div_ceil(300) != 0 {
                continue;
            }
            let p = b.parts(&aut, &s, &mut buf, &mut sc);
            prop_assert!(p.max() as f64 <= v.values[i] + 1e-9, "state {i}: {p:?} > {}", v.values[i]);
            prop_assert_eq!(p.cheap as f64, h);
        }
        // With interruptions too: a broken robot's way home and repair, and its task
        // open again, are in the bound, on every path.
        let mut noisy = spec.clone();
        for r in &mut noisy.robots {
            r.interrupt = 0.25;
            // A long repair, so that an interruption costs more than the best case and
            // the expected bound below rises above it.
            r.repair_ticks = 25;
        }
        let naut = Automaton::new(&noisy).unwrap();
        // (Skipped where the noisy state space is too large for a quick test.)
        if let Ok(nspace) = explore(&naut, &ExploreOptions { max_states: 200_000 }) {
            let nv = nspace.min_expected_time();
            let nb = Bound::new(&naut);
            for i in 0..nspace.n_states() {
                let s = nspace.state(&naut, i).unwrap();
                let hs = nb.eval_strong(&naut, &s, &mut buf, &mut sc) as f64;
                prop_assert!(hs <= nv.values[i] + 1e-9, "noisy state {i}: bound {hs} > {}", nv.values[i]);
                if i % nspace.n_states().div_ceil(300) != 0 {
                    continue;
                }
                let p = nb.parts(&naut, &s, &mut buf, &mut sc);
                prop_assert!(p.max() as f64 <= nv.values[i] + 1e-9, "noisy state {i}: {p:?} > {}", nv.values[i]);
                // The bound on every policy's mean, interruptions priced in, holds for
                // the optimal policy from this state.
                let te = nb.tour_expected(&naut, &s, &mut sc);
                prop_assert!(te <= nv.values[i] + 1e-9, "noisy state {i}: expected tour bound {te} > {}", nv.values[i]);
            }
            // The best case of any run bounds the optimal policy's expected time.
            let bc = best_case(&naut, &SearchOptions { time_limit: None, ..Default::default() });
            prop_assert!(bc.proven);
            if let Some(c) = bc.cycle_ticks {
                prop_assert!(c as f64 <= nv.initial() + 1e-9, "best case {c} > {}", nv.initial());
                // And the bound on every policy's mean that interruptions raise.
                let e = expected_lower_bound(&naut, bc.lower_bound_ticks);
                prop_assert!(e >= c as f64);
                prop_assert!(e <= nv.initial() + 1e-9, "expected bound {e} > {}", nv.initial());
            }
        }
        let r = optimal(&aut, &SearchOptions { time_limit: None, ..Default::default() }).unwrap();
        prop_assert!(r.proven);
        // Without interruptions the best case is the optimum.
        let bc = best_case(&aut, &SearchOptions { time_limit: None, ..Default::default() });
        prop_assert_eq!(bc.cycle_ticks, r.cycle_ticks);
        match r.cycle_ticks {
            Some(c) => {
                prop_assert!((c as f64 - v.initial()).abs() < 1e-9, "search {c} vs {}", v.initial());
                prop_assert_eq!(replay_checked(&aut, &spec, &r.actions), c);
            }
            None => prop_assert!(!v.initial().is_finite()),
        }
    }
}

/// `cellc explore` on a cell too large for its budget: the interval from the guided
/// partial exploration (unexplored states valued by the admissible bound from below and
/// by the fallback schedule's exact time from above) must contain the exact optimum at
/// every budget, from a handful of states (where the fallback's value carries the upper
/// end) to all of them (where the interval closes on the optimum, to 1e-6); and every
/// property's intervals (least, greatest, random) must hold its exact values.
#[test]
fn the_partial_exploration_bounds_the_optimum_at_every_budget() {
    for rel in [
        "examples/small_glue.cell",
        "examples/fixture_station.cell",
        "tests/fixtures/storm/underbody_reduced.cell",
    ] {
        let program = cellc::api::compile::compile_file(&root().join(rel), None)
            .unwrap_or_else(|_| panic!("{rel} compiles"));
        let (cell, spec) = (&program.cell, &program.spec);
        let aut = std::sync::Arc::new(Automaton::new(spec).expect("valid spec"));
        let full = explore(
            &aut,
            &ExploreOptions {
                max_states: 2_000_000,
            },
        )
        .expect("explores");
        let n = full.n_states();
        let exact = full.min_expected_time();
        assert!(exact.error() <= 1e-6, "{rel}: exact optimum to 1e-6");
        let v = exact.initial_seconds();
        // The properties (the slow part: fixture_station's time-bounded ones take seconds
        // in a test build) on the two other cells, at two budgets.
        let with_props = !rel.contains("fixture_station");
        let props = if with_props {
            cellc::api::explore::exact_properties(&aut, &full, cell, spec)
        } else {
            Vec::new()
        };
        let mut widths = Vec::new();
        for budget in [20, n / 50, n / 10, n / 2, n * 9 / 10, n + 1] {
            let r = cellc::api::partial::analyse_partial(
                &aut,
                budget.max(2),
                "test",
                (with_props && [n / 10, n * 9 / 10].contains(&budget)).then_some(cell),
                &cellc::api::progress::Silent,
            )
            .unwrap_or_else(|e| panic!("{rel} at {budget}: {e}"));
            let [Some(lo), hi] = r.optimal_cycle_interval.expect("an interval") else {
                panic!("{rel} at {budget}: no lower end");
            };
            let hi = hi.unwrap_or(f64::INFINITY);
            assert!(
                lo <= v * (1.0 + 1e-9),
                "{rel} at {budget}: lower {lo} above the optimum {v}"
            );
            assert!(
                hi >= v * (1.0 - 1e-9),
                "{rel} at {budget}: upper {hi} below the optimum {v}"
            );
            let frontier = r.partial.as_ref().map_or(0, |p| p.frontier);
            if budget > n {
                assert_eq!(frontier, 0, "{rel}: the whole MDP fits, nothing unexplored");
                assert!(
                    (hi - lo) <= 1e-6 * v,
                    "{rel}: closed on the optimum: [{lo}, {hi}] vs {v}"
                );
            } else {
                assert!(
                    frontier > 0,
                    "{rel} at {budget}: some states left unexplored"
                );
            }
            eprintln!("{rel}: {budget} of {n} states: [{lo:.6}, {hi:.6}] s, optimum {v:.6} s");
            for (bounded, exact) in r.properties.iter().zip(&props) {
                let sides = [
                    ("min", exact.min, bounded.min_interval),
                    ("max", exact.max, bounded.max_interval),
                    ("random", exact.random, bounded.random_interval),
                ];
                for (side, x, iv) in sides {
                    let [lo, hi] = iv.expect("an interval");
                    let x = x.unwrap_or(f64::INFINITY);
                    let (lo, hi) = (lo.unwrap_or(0.0), hi.unwrap_or(f64::INFINITY));
                    let slack = 1e-9 * x.abs().max(1.0);
                    assert!(
                        lo <= x + slack && x <= hi + slack,
                        "{rel} at {budget}: {} {side} {x} outside [{lo}, {hi}]",
                        exact.name
                    );
                }
                if let Some(h) = bounded.holds {
                    assert_eq!(
                        Some(h),
                        exact.holds,
                        "{rel} at {budget}: {} decided",
                        exact.name
                    );
                }
            }
            widths.push(hi - lo);
        }
        // The smallest budget leaves the fallback to carry the upper end: still finite.
        assert!(
            widths[0].is_finite(),
            "{rel}: the fallback schedule bounds the optimum"
        );
    }
}

/// The cells of the chain tests, with their interruptions.
const CHAIN_CELLS: [&str; 3] = [
    "examples/small_glue.cell",
    "examples/fixture_station.cell",
    "tests/fixtures/storm/underbody_reduced.cell",
];

/// `TailBound::ticks_left` bounds the expected time left from every state of the MDP
/// under the optimum, the uniform random scheduler and greedy (it claims every
/// scheduler); the cells are proved deadlock-free and have no deadlock; and the
/// interruption tail equals an independent computation of the same law.
#[test]
fn the_tail_bound_holds_for_every_scheduler_in_every_state() {
    use cell_runtime::analysis::tail::{DeadlockProof, TailBound, deadlock_free};
    for rel in CHAIN_CELLS {
        let program = cellc::api::compile::compile_file(&root().join(rel), None)
            .unwrap_or_else(|_| panic!("{rel} compiles"));
        let aut = std::sync::Arc::new(Automaton::new(&program.spec).unwrap());
        assert_eq!(
            deadlock_free(&aut, 1_000_000),
            DeadlockProof::Proved,
            "{rel}"
        );
        let space = explore(
            &aut,
            &ExploreOptions {
                max_states: 2_000_000,
            },
        )
        .unwrap();
        assert_eq!(
            space.stats().deadlocks,
            0,
            "{rel}: proved, so none reachable"
        );
        let tail = TailBound::new(&aut);
        let (min, random) = (space.min_expected_time(), space.random_expected_time());
        let ev = std::sync::Arc::new(cell_runtime::sched::Evaluator::new(&aut));
        let mut greedy = cell_runtime::sched::greedy::Greedy::new(ev);
        let mut rng = cell_runtime::sim::path_rng(0, 0);
        let mut policy = |s: &cell_runtime::model::automaton::State, a: &[Action]| {
            cell_runtime::sim::Scheduler::choose(&mut greedy, s, a, &mut rng)
        };
        let chain = cell_runtime::analysis::explore::explore_policy(
            &aut,
            &ExploreOptions {
                max_states: 2_000_000,
            },
            &mut policy,
        )
        .unwrap();
        let greedy_values = chain.min_expected_time();
        let mut tightest = f64::INFINITY;
        for i in 0..space.n_states() {
            let s = space.state(&aut, i).unwrap();
            let bound = tail.ticks_left(&s);
            for (who, v) in [("optimum", min.upper[i]), ("random", random.upper[i])] {
                assert!(v <= bound, "{rel}: state {i} {who} {v} above {bound}");
            }
            if random.values[i] > 0.0 {
                tightest = tightest.min(bound / random.values[i]);
            }
        }
        for i in 0..chain.n_states() {
            let s = chain.state(&aut, i).unwrap();
            let (v, bound) = (greedy_values.upper[i], tail.ticks_left(&s));
            assert!(v <= bound, "{rel}: greedy state {i} {v} above {bound}");
        }
        eprintln!("{rel}: the bound is at least {tightest:.2} times random's time left");
        // The facts proved for the whole cell agree with its exact values.
        let facts = cell_runtime::analysis::tail::Facts::of(&aut, 1_000_000);
        assert!(facts.completes, "{rel}");
        if facts.collision_free {
            assert_eq!(space.stats().collision_states, 0, "{rel}");
        }
        let exact =
            cellc::api::explore::exact_properties(&aut, &space, &program.cell, &program.spec);
        let mut decided = 0;
        for (p, x) in program.cell.properties.iter().zip(&exact) {
            let f = match cellc::lower::props::query(&program.spec, &p.query) {
                cellc::lower::props::RtQuery::Bound(_, _, f)
                | cellc::lower::props::RtQuery::Prob(f) => f,
                cellc::lower::props::RtQuery::Reward(_) => continue,
            };
            if let Some(v) = facts.decide(&f) {
                decided += 1;
                for got in [x.min, x.max, x.random] {
                    let got = got.expect("a value");
                    assert!(
                        (got - v).abs() <= 1e-9,
                        "{rel}: {} is {got}, decided {v}",
                        x.name
                    );
                }
            }
        }
        eprintln!("{rel}: {decided} properties decided by the facts {facts:?}");
        // P(at least k failures before n successes), by the recurrence over (successes,
        // failures) rather than the closed form.
        let q = tail.q();
        let n = aut.n_tasks();
        for k in 0..8u32 {
            let mut p = vec![vec![0.0f64; k as usize + 1]; n + 1];
            p[0][0] = 1.0;
            let mut hit = 0.0;
            for succ in 0..n {
                for fail in 0..k as usize {
                    let m = p[succ][fail];
                    p[succ + 1][fail] += m * (1.0 - q);
                    if fail + 1 == k as usize {
                        hit += m * q;
                    } else {
                        p[succ][fail + 1] += m * q;
                    }
                }
            }
            let want = if k == 0 { 1.0 } else { hit };
            let got = tail.interruptions_at_least(n, k);
            assert!(
                got >= want * (1.0 - 1e-9) && got <= want * (1.0 + 1e-6) + 1e-300,
                "{rel}: P(N >= {k}) {got} vs {want}"
            );
        }
    }
}

/// A chain cut after 0, 1 or 2 interruptions brackets the whole chain's exact value,
/// its frontier is reached no more often than the bound says, and explored by level
/// without a cut it is the chain `explore_policy` builds.
#[test]
fn a_chain_cut_at_any_level_brackets_the_exact_value() {
    use cell_runtime::analysis::distribution::{DistOptions, cycle_distribution};
    use cell_runtime::analysis::levels::{expected_time_bounds, explore_levels};
    for rel in CHAIN_CELLS {
        let program = cellc::api::compile::compile_file(&root().join(rel), None)
            .unwrap_or_else(|_| panic!("{rel} compiles"));
        let aut = std::sync::Arc::new(Automaton::new(&program.spec).unwrap());
        let ev = std::sync::Arc::new(cell_runtime::sched::Evaluator::new(&aut));
        let opts = ExploreOptions {
            max_states: 2_000_000,
        };
        let chain_at = |cut: Option<u32>| {
            let mut greedy = cell_runtime::sched::greedy::Greedy::new(ev.clone());
            let mut rng = cell_runtime::sim::path_rng(0, 0);
            let mut policy = |s: &cell_runtime::model::automaton::State, a: &[Action]| {
                cell_runtime::sim::Scheduler::choose(&mut greedy, s, a, &mut rng)
            };
            explore_levels(&aut, &opts, cut, 0, &mut policy).unwrap()
        };
        let (whole, lv) = chain_at(None);
        assert_eq!(lv.frontier, 0, "{rel}");
        let mut greedy = cell_runtime::sched::greedy::Greedy::new(ev.clone());
        let mut rng = cell_runtime::sim::path_rng(0, 0);
        let mut policy = |s: &cell_runtime::model::automaton::State, a: &[Action]| {
            cell_runtime::sim::Scheduler::choose(&mut greedy, s, a, &mut rng)
        };
        let plain =
            cell_runtime::analysis::explore::explore_policy(&aut, &opts, &mut policy).unwrap();
        assert_eq!(whole.n_states(), plain.n_states(), "{rel}: the same chain");
        let exact = whole.min_expected_time();
        let v = exact.initial();
        assert!(
            (plain.min_expected_time().initial() - v).abs() <= 1e-9 * v,
            "{rel}: the same value"
        );
        // Cuts that leave something out: below the chain's deepest level.
        for k in (0..3u32).filter(|&k| (k as usize + 1) < lv.per_level.len()) {
            let (cut, lv) = chain_at(Some(k));
            assert!(
                lv.frontier > 0,
                "{rel}: cut after {k} leaves some states out"
            );
            assert!(cut.n_states() < whole.n_states(), "{rel}");
            let (low, high) = expected_time_bounds(&aut, &cut, true);
            let (lo, hi) = (low.values[0], high.upper[0]);
            assert!(
                lo <= v * (1.0 + 1e-9) && v * (1.0 - 1e-9) <= hi,
                "{rel}: cut after {k}: [{lo}, {hi}] misses {v}"
            );
            let d = cycle_distribution(&cut, &DistOptions::default());
            assert!(
                d.left <= lv.frontier_probability + 1e-9 && d.left > 0.0,
                "{rel}: cut after {k}: frontier weight {} vs bound {}",
                d.left,
                lv.frontier_probability
            );
            eprintln!(
                "{rel}: cut after {k}: {} of {} states, [{lo:.4}, {hi:.4}] around {v:.4}, frontier {:.2e} <= {:.2e}",
                cut.n_states(),
                whole.n_states(),
                d.left,
                lv.frontier_probability
            );
        }
    }
}

/// Two robots that each stand in the other's way home, and may both stand there: the
/// proof finds the placement, and the MDP does reach a deadlock there.
#[test]
fn the_deadlock_proof_finds_a_real_deadlock() {
    use cell_runtime::analysis::tail::{DeadlockProof, deadlock_free};
    use cell_runtime::model::spec::HOME;
    let robot = |name: &str, task: usize| RobotSpec {
        name: name.into(),
        reach: vec![task],
        move_ticks: vec![0, 2, 2, 0],
        work_ticks: vec![3],
        interrupt: 0.1,
        repair_ticks: 5,
    };
    let robots = vec![robot("A", 0), robot("B", 1)];
    let mut conflicts = Conflicts::new();
    // A's way home against B standing at its task, and B's against A standing at its.
    let m = |robot, from, to| Motion { robot, from, to };
    conflicts
        .insert(&robots, m(0, 1, HOME), m(1, 1, 1))
        .unwrap();
    conflicts
        .insert(&robots, m(1, 1, HOME), m(0, 1, 1))
        .unwrap();
    let task = |name: &str| TaskSpec {
        name: name.into(),
        after: vec![],
    };
    let spec = CellSpec {
        name: "stuck".into(),
        tick_s: 0.1,
        robots,
        tasks: vec![task("a"), task("b")],
        conflicts,
    };
    let aut = Automaton::new(&spec).unwrap();
    let DeadlockProof::Stuck(s) = deadlock_free(&aut, 1000) else {
        panic!("a deadlock placement exists");
    };
    assert!(s.robots().iter().all(|r| r.loc != HOME), "{s:?}");
    let space = explore(&aut, &ExploreOptions { max_states: 10_000 }).unwrap();
    assert!(space.stats().deadlocks > 0, "and the MDP reaches one");
}
