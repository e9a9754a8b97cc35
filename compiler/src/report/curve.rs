//! The learning curve of a trained scheduler as SVG (plotters): cycle time of every
//! training episode, with a moving average over 50 episodes.

use plotters::prelude::*;

/// The SVG text of the learning curve `cycle_s` (seconds per episode).
pub fn curve_svg(title: &str, cycle_s: &[f64]) -> String {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (900, 500)).into_drawing_area();
        let _ = root.fill(&WHITE);
        let _ = draw(&root, title, cycle_s);
        let _ = root.present();
    }
    out
}

fn draw(
    root: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    title: &str,
    ys: &[f64],
) -> Option<()> {
    let finite: Vec<f64> = ys.iter().copied().filter(|y| y.is_finite()).collect();
    let lo = finite.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if lo.is_finite() && hi > lo {
        (lo, hi)
    } else {
        (0.0, 1.0)
    };
    let pad = (hi - lo) * 0.05;
    let n = ys.len().max(2);
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0usize..n, (lo - pad)..(hi + pad))
        .ok()?;
    chart
        .configure_mesh()
        .x_desc("training episode")
        .y_desc("cycle time (s)")
        .draw()
        .ok()?;
    chart
        .draw_series(
            ys.iter()
                .enumerate()
                .filter(|(_, y)| y.is_finite())
                .map(|(i, &y)| Circle::new((i, y), 1, BLUE.mix(0.4).filled())),
        )
        .ok()?;
    let w = 50usize;
    let avg: Vec<(usize, f64)> = (0..ys.len())
        .map(|i| {
            let a = i.saturating_sub(w - 1);
            let s = &ys[a..=i];
            (i, s.iter().sum::<f64>() / s.len() as f64)
        })
        .collect();
    chart
        .draw_series(LineSeries::new(avg, RED.stroke_width(2)))
        .ok()?
        .label(format!("mean of {w}"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
    chart
        .configure_series_labels()
        .background_style(WHITE)
        .border_style(BLACK)
        .draw()
        .ok()?;
    Some(())
}
