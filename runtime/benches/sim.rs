//! Simulation speed (steps per second of the random scheduler on a seed-like 4 × 12
//! cell) and exploration time and memory (a 2 × 8 cell with interruptions).

#[path = "../tests/common/mod.rs"]
mod common;

use cell_runtime::analysis::explore::{ExploreOptions, explore};
use cell_runtime::model::automaton::Automaton;
use cell_runtime::sim::{Random, Simulator, path_rng};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::time::Instant;

/// A field of /proc/self/status in MiB (`VmHWM`: peak RSS, `VmRSS`: RSS); NaN off Linux.
fn status_mib(field: &str) -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with(field))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kib| kib / 1024.0)
}

fn peak_rss_mib() -> f64 {
    status_mib("VmHWM:")
}

/// Reset the peak RSS of this process to its current RSS (Linux: `5` to
/// /proc/self/clear_refs), so that a later `peak_rss_mib` is the peak of what ran in
/// between, on top of what was resident before. False if that is not possible.
fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

fn simulation(c: &mut Criterion) {
    let aut = Automaton::new(&common::seed_like(0.0125)).unwrap();
    let mut sim = Simulator::new(&aut);
    // Steps per path, to express throughput in steps.
    let (mut steps, n) = (0u64, 2000u64);
    let t = Instant::now();
    for i in 0..n {
        steps += sim.run(&mut Random, &mut path_rng(1, i), &mut ()).steps;
    }
    let secs = t.elapsed().as_secs_f64();
    eprintln!(
        "seed-like 4x12: {:.1} steps/path, {:.2} M steps/s, {:.2} us/path (one core)",
        steps as f64 / n as f64,
        steps as f64 / secs / 1e6,
        secs / n as f64 * 1e6
    );
    let mut g = c.benchmark_group("simulate");
    g.throughput(Throughput::Elements(steps / n));
    let mut i = 0u64;
    g.bench_function("seed_like_4x12_random_path", |b| {
        b.iter(|| {
            i += 1;
            sim.run(&mut Random, &mut path_rng(2, i), &mut ())
        })
    });
    g.finish();
}

fn exploration(c: &mut Criterion) {
    let aut = Automaton::new(&common::two_by_eight(0.0125)).unwrap();
    // Peak RSS of one build and the three analyses of `cellc explore` (all three value
    // vectors held at the end, as there), measured from a reset just before the build.
    let before = status_mib("VmRSS:");
    let reset = reset_peak_rss();
    let t = Instant::now();
    let sp = explore(&aut, &ExploreOptions::default()).unwrap();
    let built = t.elapsed().as_secs_f64();
    let peak_build = peak_rss_mib();
    let t = Instant::now();
    let min = sp.min_expected_time();
    let rnd = sp.random_expected_time();
    let col = sp.max_collision_probability();
    let solved = t.elapsed().as_secs_f64();
    let peak = peak_rss_mib();
    let st = sp.stats();
    let mib = |b: f64| b / (1 << 20) as f64;
    eprintln!(
        "two-by-eight: {} states, {} choices, {} transitions ({} dtmc), {} deadlocks; build {:.3} s \
         ({:.2} M states/s), values {:.3} s: Rmin {:.6} s, random {:.6} s, Pmax collision {}",
        st.states,
        st.choices,
        st.transitions,
        st.dtmc_transitions,
        st.deadlocks,
        built,
        st.states as f64 / built / 1e6,
        solved,
        min.initial_seconds(),
        rnd.initial_seconds(),
        col.initial()
    );
    eprintln!(
        "two-by-eight memory: model arrays {:.1} MiB after the build, {:.1} MiB with the SCC \
         order; value vectors 3 x {:.1} MiB; peak RSS {:.1} MiB over the build and the values \
         (the build alone {:.1} MiB), {}",
        mib(st.bytes as f64),
        mib(sp.bytes() as f64),
        mib((min.values.len() * 8) as f64),
        peak,
        peak_build,
        if reset {
            format!(
                "counted from a reset of VmHWM just before the build ({before:.1} MiB resident then)"
            )
        } else {
            "VmHWM not reset: the peak of the whole process so far".to_string()
        }
    );
    drop((sp, min, rnd, col));
    let mut g = c.benchmark_group("explore");
    g.sample_size(10);
    g.bench_function("two_by_eight_interrupt", |b| {
        b.iter(|| explore(&aut, &ExploreOptions::default()).unwrap())
    });
    g.finish();
}

criterion_group!(benches, simulation, exploration);
criterion_main!(benches);
