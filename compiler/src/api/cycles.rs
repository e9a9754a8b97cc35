//! Cycles run one after another under one scheduler, as `cellc run` and `compare` run
//! them: the seed's Table 4 figures (overall, average, min, max) with the best cycle's
//! trace, and a schedule as rows of robot, task, start and end.

use std::time::Instant;

use cell_runtime::model::automaton::Automaton;
use cell_runtime::plan::search;
use cell_runtime::sim::monitor::Monitor;
use cell_runtime::sim::{PathEnd, Scheduler, Simulator, TraceEvent, TraceRecorder, path_rng};
use serde::Serialize;

use super::progress::Progress;

/// Statistics of a run of cycles (seconds).
#[derive(Clone, Debug, Default, Serialize)]
pub struct RunStats {
    pub cycles: u64,
    pub completed: u64,
    pub overall_s: f64,
    pub avg_s: f64,
    pub min_s: f64,
    pub max_s: f64,
    /// Half width of the 95 % confidence interval of `avg_s` (normal approximation;
    /// NaN below two completed cycles).
    pub ci95_s: f64,
    pub violations: u64,
    pub decisions: u64,
    pub run_s: f64,
    #[serde(skip)]
    pub best_events: Vec<TraceEvent>,
    #[serde(skip)]
    pub first_violation: Option<String>,
}

/// Run cycles `0..n` (cycle i draws from `path_rng(seed, i)`), sequentially so that a
/// learned or caching scheduler is one policy across the run.
pub fn run_cycles(
    aut: &Automaton,
    sched: &mut dyn Scheduler,
    n: u64,
    seed: u64,
    check: bool,
    progress: &dyn Progress,
) -> RunStats {
    let t0 = Instant::now();
    let mut sim = Simulator::new(aut);
    let mut monitor = Monitor::new(aut.spec(), cell_runtime::sim::DEFAULT_MAX_STEPS);
    let mut st = RunStats {
        cycles: n,
        min_s: f64::INFINITY,
        ..Default::default()
    };
    let mut best = u64::MAX;
    let mut total = 0u64;
    let mut sum_sq = 0.0f64;
    let phase = progress.begin("running", Some(n));
    for i in 0..n {
        let mut rng = path_rng(seed, i);
        let mut rec = TraceRecorder::new(aut);
        let res = if check {
            monitor.clear();
            let r = sim.run(&mut *sched, &mut rng, &mut (&mut monitor, &mut rec));
            if monitor.count() > 0 {
                st.violations += monitor.count();
                if st.first_violation.is_none() {
                    st.first_violation = monitor
                        .violations()
                        .first()
                        .map(|v| format!("cycle {i}: {v}"));
                }
            }
            r
        } else {
            sim.run(&mut *sched, &mut rng, &mut rec)
        };
        st.decisions += res.steps;
        if res.end == PathEnd::Completed {
            st.completed += 1;
            total += res.ticks;
            sum_sq += res.seconds(aut).powi(2);
            st.min_s = st.min_s.min(res.seconds(aut));
            st.max_s = st.max_s.max(res.seconds(aut));
            if res.ticks < best {
                best = res.ticks;
                st.best_events = rec.finish();
            }
        }
        if i % 64 == 0 {
            phase.position(i);
        }
    }
    drop(phase);
    st.overall_s = total as f64 * aut.tick_s();
    st.avg_s = if st.completed > 0 {
        st.overall_s / st.completed as f64
    } else {
        f64::NAN
    };
    st.ci95_s = if st.completed >= 2 {
        let k = st.completed as f64;
        let var = ((sum_sq - k * st.avg_s * st.avg_s) / (k - 1.0)).max(0.0);
        1.96 * (var / k).sqrt()
    } else {
        f64::NAN
    };
    if st.completed == 0 {
        st.min_s = f64::NAN;
        st.max_s = f64::NAN;
    }
    st.run_s = t0.elapsed().as_secs_f64();
    st
}

/// One row of a schedule as `run` and `optimal` print it (and as their JSON has it).
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub robot: String,
    pub task: String,
    pub start_s: f64,
    pub end_s: f64,
}

/// The working phases of `events` as rows, by name and in seconds.
pub fn schedule_table(aut: &Automaton, events: &[TraceEvent]) -> Vec<Row> {
    let spec = aut.spec();
    search::schedule_rows(events)
        .iter()
        .map(|r| Row {
            robot: spec
                .robots
                .get(r.robot)
                .map_or("?".into(), |x| x.name.clone()),
            task: spec
                .tasks
                .get(r.task)
                .map_or("?".into(), |x| x.name.clone()),
            start_s: r.start as f64 * aut.tick_s(),
            end_s: r.end as f64 * aut.tick_s(),
        })
        .collect()
}
