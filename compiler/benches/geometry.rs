//! Geometry speed: plan the tool paths, derive the conflict relation and run the
//! deadlock checks for `cellc gen` cells of growing size (checking is done once,
//! outside the measurement). Run with `cargo bench -p cellc --bench geometry`;
//! criterion prints each size's timing, then a table gives the median and the counts
//! of the conflict search.

use std::time::Instant;

use cellc::check;
use cellc::generate::{GenOptions, generate};
use cellc::geometry;
use cellc::model::Cell;
use cellc::source::Sources;
use criterion::{BenchmarkId, Criterion, criterion_group};

const SIZES: &[(usize, usize)] = &[(4, 12), (10, 60), (20, 200)];

fn checked_cell(robots: usize, tasks: usize) -> Cell {
    let text = generate(&GenOptions {
        robots,
        tasks,
        seed: 1,
        interrupt: 0.0,
    })
    .expect("valid generator options");
    let mut sources = Sources::new();
    let checked = check::check_text(&mut sources, "gen.cell", &text);
    checked.cell.expect("generated cell must check clean")
}

fn derive_once(cell: &Cell) -> geometry::Layout {
    let (layout, diags) = geometry::derive(cell);
    assert!(
        !cellc::diagnostics::has_errors(&diags),
        "generated cell must derive without errors"
    );
    layout.expect("a layout")
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("geometry");
    group.sample_size(10);
    for &(r, t) in SIZES {
        let cell = checked_cell(r, t);
        group.bench_with_input(
            BenchmarkId::from_parameter(format!("{r}x{t}")),
            &cell,
            |b, cell| b.iter(|| derive_once(cell)),
        );
    }
    group.finish();
}

/// Medians over repeated runs, with the counts of the conflict search.
fn summary() {
    println!(
        "\n{:>8} {:>12} {:>14} {:>12} {:>12} {:>11} {:>10}",
        "cell", "motion pairs", "broad phase", "exact tests", "conflicts", "median ms", "warnings"
    );
    for &(r, t) in SIZES {
        let cell = checked_cell(r, t);
        let runs = if r * t > 1000 { 7 } else { 21 };
        let mut times: Vec<f64> = (0..runs)
            .map(|_| {
                let start = Instant::now();
                std::hint::black_box(derive_once(&cell));
                start.elapsed().as_secs_f64()
            })
            .collect();
        times.sort_by(f64::total_cmp);
        let (layout, diags) = geometry::derive(&cell);
        let st = layout.expect("a layout").stats;
        println!(
            "{:>8} {:>12} {:>14} {:>12} {:>12} {:>11.1} {:>10}",
            format!("{r}x{t}"),
            st.motion_pairs,
            st.broad_phase_pairs,
            st.exact_queries,
            st.conflicts,
            times[times.len() / 2] * 1e3,
            diags.len()
        );
    }
}

criterion_group!(benches, bench);

fn main() {
    if std::env::args().any(|a| a == "--summary-only") {
        summary();
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
    summary();
}
