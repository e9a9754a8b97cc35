//! PRISM emission speed on generated cells: lowering to the runtime spec plus printing
//! the model and properties, after check and geometry (measured separately).
//! Run with `cargo bench -p cellc --bench prism`; prints a table of medians.

use std::time::Instant;

use cellc::generate::{GenOptions, generate};
use cellc::lower::{automaton, prism};
use cellc::pipeline;
use cellc::source::Sources;

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

fn main() {
    println!(
        "{:>8} {:>12} {:>12} {:>14} {:>14} {:>12}",
        "cell", "conflicts", "model KB", "emit ms", "compile ms", "total ms"
    );
    for &(r, t) in &[(4, 12), (10, 40), (10, 60)] {
        let text = generate(&GenOptions {
            robots: r,
            tasks: t,
            seed: 1,
            interrupt: 0.0125,
        })
        .expect("valid options");
        let runs = 11;
        let mut compile_ms = Vec::new();
        let mut emit_ms = Vec::new();
        let mut size = 0;
        let mut conflicts = 0;
        for _ in 0..runs {
            let start = Instant::now();
            let mut sources = Sources::new();
            let compiled = pipeline::compile_text(&mut sources, "gen.cell", &text);
            let (Some(cell), Some(layout)) = (&compiled.cell, &compiled.layout) else {
                panic!("generated cell must compile");
            };
            compile_ms.push(start.elapsed().as_secs_f64() * 1e3);
            let start = Instant::now();
            let spec = automaton::spec(cell, layout);
            let out =
                prism::emit(&spec, cell, &sources, &prism::PrismOptions::default()).expect("emits");
            emit_ms.push(start.elapsed().as_secs_f64() * 1e3);
            size = out.model.len() + out.props.len();
            conflicts = spec.conflicts.len();
            std::hint::black_box(out);
        }
        let (e, c) = (median(emit_ms), median(compile_ms));
        println!(
            "{:>8} {:>12} {:>12.0} {:>14.1} {:>14.1} {:>12.1}",
            format!("{r}x{t}"),
            conflicts,
            size as f64 / 1e3,
            e,
            c,
            e + c
        );
    }
}
