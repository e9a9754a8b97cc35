//! Front-end speed: lex, parse and check generated cells of growing size.
//! Run with `cargo bench -p cellc --bench frontend`; criterion prints the median of
//! each size, and a summary table follows.

use std::time::Instant;

use cellc::check;
use cellc::generate::{GenOptions, generate};
use cellc::source::Sources;
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group};

const SIZES: &[(usize, usize)] = &[(2, 8), (4, 12), (10, 40), (10, 60), (20, 200)];

fn cell_text(robots: usize, tasks: usize) -> String {
    generate(&GenOptions {
        robots,
        tasks,
        seed: 1,
        interrupt: 0.0125,
    })
    .expect("valid generator options")
}

fn check_once(text: &str) -> usize {
    let mut sources = Sources::new();
    let checked = check::check_text(&mut sources, "gen.cell", text);
    assert!(checked.cell.is_some(), "generated cell must check clean");
    checked.diagnostics.len()
}

fn frontend(c: &mut Criterion) {
    let mut group = c.benchmark_group("lex+parse+check");
    for &(r, t) in SIZES {
        let text = cell_text(r, t);
        group.throughput(Throughput::Bytes(text.len() as u64));
        group.bench_with_input(
            BenchmarkId::from_parameter(format!("{r}x{t}")),
            &text,
            |b, text| b.iter(|| check_once(text)),
        );
    }
    group.finish();
}

/// A plain table of medians over repeated runs, side by side in one process.
fn summary() {
    println!(
        "\n{:>10} {:>10} {:>12} {:>14}",
        "cell", "bytes", "median ms", "MB/s"
    );
    for &(r, t) in SIZES {
        let text = cell_text(r, t);
        let mut times: Vec<f64> = (0..31)
            .map(|_| {
                let start = Instant::now();
                std::hint::black_box(check_once(&text));
                start.elapsed().as_secs_f64()
            })
            .collect();
        times.sort_by(f64::total_cmp);
        let median = times[times.len() / 2];
        println!(
            "{:>10} {:>10} {:>12.3} {:>14.1}",
            format!("{r}x{t}"),
            text.len(),
            median * 1e3,
            text.len() as f64 / median / 1e6
        );
    }
}

criterion_group!(benches, frontend);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    summary();
}
