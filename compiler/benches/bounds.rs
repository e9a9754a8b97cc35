//! The lower bound at the start state on generated cells (`cellc gen`, no
//! interruptions): per size and seed, each part of the bound (the per-task terms, the
//! route bound, the assignment bound, the tour relaxation, the partition bound), the
//! old root bound (the first two) and the new one (all), and the time of one
//! evaluation of each. With `-- search SECS`, also the
//! best schedule a search of SECS seconds finds and the gap of both bounds to it.
//!
//! `cargo bench -p cellc --bench bounds` (`-- quick`: seed 0 only; `-- size 10x40`: one
//! size only; `-- search 10`).

use cell_runtime::model::automaton::Automaton;
use cell_runtime::plan::bounds::routes::RouteScratch;
use cell_runtime::plan::search::{Bound, SearchOptions, optimal};
use cellc::generate::{GenOptions, generated_spec};
use std::time::{Duration, Instant};

/// Median seconds of `f` over enough runs to take about 0.2 s (at least 3).
fn time(mut f: impl FnMut() -> u64) -> f64 {
    let mut v = Vec::new();
    let t0 = Instant::now();
    while v.len() < 3 || (t0.elapsed().as_secs_f64() < 0.2 && v.len() < 1000) {
        let t = Instant::now();
        std::hint::black_box(f());
        v.push(t.elapsed().as_secs_f64());
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "quick");
    let search: Option<u64> = args
        .iter()
        .position(|a| a == "search")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok());
    let only: Option<String> = args
        .iter()
        .position(|a| a == "size")
        .and_then(|i| args.get(i + 1))
        .cloned();
    let sizes = [(3, 16), (4, 20), (5, 24), (6, 30), (10, 40), (20, 200)];
    let sizes = sizes
        .iter()
        .copied()
        .filter(|(r, t)| only.as_ref().is_none_or(|o| *o == format!("{r}x{t}")));
    let seeds: &[u64] = if quick { &[0] } else { &[0, 1, 2] };
    println!(
        "{:>5} {:>4} {:>9} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7} {:>7}",
        "RxT",
        "seed",
        "zones",
        "cheap_s",
        "route_s",
        "assign_s",
        "tours_s",
        "part_s",
        "old_s",
        "new_s",
        "old_ms",
        "assign_ms",
        "tours_ms",
        "part_ms",
        "cycle_s",
        "gap_old",
        "gap_new"
    );
    for (robots, tasks) in sizes {
        for &seed in seeds {
            let spec = match generated_spec(&GenOptions {
                robots,
                tasks,
                seed,
                interrupt: 0.0,
            }) {
                Ok(s) => s,
                Err(e) => {
                    println!("{robots} x {tasks} seed {seed}: {e}");
                    continue;
                }
            };
            let aut = Automaton::new(&spec).expect("a valid spec");
            let b = Bound::new(&aut);
            let s = aut.initial();
            let (mut buf, mut sc) = (Vec::new(), RouteScratch::default());
            let p = b.parts(&aut, &s, &mut buf, &mut sc);
            let t = spec.tick_s;
            let old = p.cheap.max(p.route);
            let new = p.max();
            let old_ms = 1e3 * time(|| b.eval_strong(&aut, &s, &mut buf, &mut sc));
            let assign_ms = 1e3 * time(|| b.assign_bound(&aut, &s, &mut sc));
            let tours_ms = 1e3 * time(|| b.tour_bound(&aut, &s, &mut sc));
            let part_ms = match p.partition {
                0 => None,
                _ => Some(1e3 * time(|| b.partition_bound(&aut, &s, &mut sc).unwrap_or(0))),
            };
            let cycle = search.and_then(|secs| {
                let opts = SearchOptions {
                    time_limit: Some(Duration::from_secs(secs)),
                    max_steps: None,
                    ..Default::default()
                };
                optimal(&aut, &opts).ok()?.cycle_ticks
            });
            let gap = |lb: u64| match cycle {
                Some(c) if lb > 0 => format!("{:.1}", 100.0 * (c as f64 - lb as f64) / lb as f64),
                _ => "-".into(),
            };
            println!(
                "{:>5} {:>4} {:>9} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>8} {:>8.1} {:>8.1} {:>9.3} {:>9.3} {:>9.3} {:>9} {:>9} {:>7} {:>7}",
                format!("{robots}x{tasks}"),
                seed,
                {
                    let (z, p) = b.zone_stats();
                    format!("{z}/{p}")
                },
                p.cheap as f64 * t,
                p.route as f64 * t,
                p.assign as f64 * t,
                p.tours as f64 * t,
                match p.partition {
                    0 => "-".into(),
                    v => format!("{:.1}", v as f64 * t),
                },
                old as f64 * t,
                new as f64 * t,
                old_ms,
                assign_ms,
                tours_ms,
                part_ms.map_or("-".into(), |v| format!("{v:.3}")),
                cycle.map_or("-".into(), |c| format!("{:.1}", c as f64 * t)),
                gap(old),
                gap(new)
            );
        }
    }
}
