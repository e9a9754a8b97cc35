//! The geometry of URDF cells, as `cellc check` runs it (read the file, check it,
//! derive the geometry): the underbody cell with its four IRB 6640 and generated
//! lines of ten (`cellc gen --urdf`) with 10, 20 and 40 tasks, each cold (an empty
//! geometry cache: everything derived, the entry written) and cached (the entry read).
//! Prints a table of medians over `RUNS` runs with the targets, then where the cold
//! time goes (inverse kinematics, joint planning, swept volumes, pair tests) and how it
//! grows with the tasks. Run with `cargo bench -p cellc --bench urdf` (release).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use cellc::generate::{GenOptions, generate_urdf};
use cellc::geometry::Cache;
use cellc::geometry::cache::Outcome;
use cellc::pipeline::{Compiled, compile_with, load};
use cellc::source::Sources;

const RUNS: usize = 3;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn scratch() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cellc-bench-urdf-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("a scratch folder");
    dir
}

fn check(path: &Path, cache: &Cache) -> (Duration, Compiled) {
    let start = Instant::now();
    let mut sources = Sources::new();
    let id = load(&mut sources, path).expect("the cell reads");
    let c = compile_with(&mut sources, id, cache);
    let took = start.elapsed();
    assert!(
        c.cell.is_some() && c.layout.is_some(),
        "{} must compile: {:?}",
        path.display(),
        c.diagnostics.iter().map(|d| d.code).collect::<Vec<_>>()
    );
    (took, c)
}

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

struct Row {
    name: String,
    motion_pairs: u64,
    cold: Duration,
    cached: Duration,
    /// The cold runs' phases (medians): IK, planning, sweeping, pair tests, cache.
    phases: [Duration; 5],
    queries: u64,
}

fn measure(name: &str, path: &Path, work: &Path) -> Row {
    let mut cold = Vec::new();
    let mut phases: [Vec<Duration>; 5] = Default::default();
    let mut queries = 0;
    let mut motion_pairs = 0;
    let mut fresh = None;
    for run in 0..RUNS {
        let dir = work.join(format!("cold-{name}-{run}"));
        let (t, c) = check(path, &Cache::at(&dir));
        assert_eq!(
            c.timings.cache,
            Outcome::Stored,
            "{name}: a cold run stores"
        );
        cold.push(t);
        let tm = c.timings;
        for (k, d) in [tm.ik, tm.planning, tm.sweeping, tm.pair_tests, tm.cache_io]
            .into_iter()
            .enumerate()
        {
            phases[k].push(d);
        }
        queries = tm.distance_queries;
        motion_pairs = c.layout.as_ref().map_or(0, |l| l.stats.motion_pairs);
        fresh = c.layout;
    }
    let warm = Cache::at(work.join(format!("cold-{name}-0")));
    let cached: Vec<Duration> = (0..RUNS)
        .map(|_| {
            let (t, c) = check(path, &warm);
            assert_eq!(c.timings.cache, Outcome::Hit, "{name}: a warm run reads");
            assert!(
                c.layout == fresh,
                "{name}: the cached layout is the derived one"
            );
            t
        })
        .collect();
    Row {
        name: name.to_string(),
        motion_pairs,
        cold: median(cold),
        cached: median(cached),
        phases: phases.map(median),
        queries,
    }
}

fn s(d: Duration) -> String {
    format!("{:.3}", d.as_secs_f64())
}

fn main() {
    // `cargo bench` passes `--bench`; a filter argument is not supported.
    let work = scratch();
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("URDF geometry, `cellc check` in process, medians of {RUNS} runs, {cpus} cores");
    let mut rows = vec![measure(
        "underbody_urdf 4x12",
        &root().join("examples/underbody_urdf.cell"),
        &work,
    )];
    let models = root().join("examples/robots");
    let models = std::fs::canonicalize(&models).unwrap_or(models);
    for tasks in [10, 20, 40] {
        let o = GenOptions {
            robots: 10,
            tasks,
            seed: 1,
            interrupt: 0.0,
        };
        let text = generate_urdf(&o, models.to_str().expect("a UTF-8 path")).expect("valid");
        let path = work.join(format!("gen_urdf_10x{tasks}.cell"));
        std::fs::write(&path, text).expect("written");
        rows.push(measure(&format!("gen --urdf 10x{tasks}"), &path, &work));
    }
    let target = |name: &str| match name {
        "underbody_urdf 4x12" => (Some(5.0), Some(0.2)),
        "gen --urdf 10x40" => (Some(60.0), None),
        _ => (None, None),
    };
    let verdict = |v: Duration, t: Option<f64>| match t {
        Some(t) if v.as_secs_f64() < t => format!("< {t} s ok"),
        Some(t) => format!("< {t} s MISSED"),
        None => "-".to_string(),
    };
    println!(
        "\n{:<20} {:>12} {:>9} {:>14} {:>9} {:>14}",
        "cell", "motion pairs", "cold s", "target", "cached s", "target"
    );
    for r in &rows {
        let (tc, tw) = target(&r.name);
        println!(
            "{:<20} {:>12} {:>9} {:>14} {:>9} {:>14}",
            r.name,
            r.motion_pairs,
            s(r.cold),
            verdict(r.cold, tc),
            s(r.cached),
            verdict(r.cached, tw)
        );
    }
    println!(
        "\nwhere the cold time goes (s; medians):\n{:<20} {:>8} {:>9} {:>9} {:>10} {:>8} {:>16}",
        "cell", "IK", "planning", "sweeping", "pair tests", "cache", "distance queries"
    );
    for r in &rows {
        let p = r.phases;
        println!(
            "{:<20} {:>8} {:>9} {:>9} {:>10} {:>8} {:>16}",
            r.name,
            s(p[0]),
            s(p[1]),
            s(p[2]),
            s(p[3]),
            s(p[4]),
            r.queries
        );
    }
    let _ = std::fs::remove_dir_all(&work);
}
