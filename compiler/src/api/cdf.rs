//! The cycle time's distribution under one scheduler drawn as SVG (`cellc explore
//! --scheduler S --plot FILE.svg`): the exact CDF as a step line, beside the cycle's
//! lower bound (no schedule of any run is faster) and the chain's mean and p99.

use plotters::prelude::*;

use super::explore::ExploreJson;
use cell_runtime::model::automaton::Automaton;

/// The lower bound on any cycle's time, seconds ([`cell_runtime::plan::search::lower_bound`]
/// from the initial state).
pub fn cycle_bound_s(aut: &Automaton) -> f64 {
    cell_runtime::plan::search::lower_bound(aut, &aut.initial()) as f64 * aut.tick_s()
}

/// The SVG of the CDF `cdf` (`[x seconds, P(cycle ≤ x)]`) of cell `name`, with the
/// bound `bound_s` and the figures of `report`.
pub fn cdf_svg(name: &str, report: &ExploreJson, cdf: &[[f64; 2]], bound_s: f64) -> String {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (900, 540)).into_drawing_area();
        let _ = root.fill(&WHITE);
        let _ = draw(name, report, cdf, bound_s, &root);
        let _ = root.present();
    }
    out
}

type DrawResult<'a> =
    Result<(), DrawingAreaErrorKind<<SVGBackend<'a> as DrawingBackend>::ErrorType>>;

fn draw<'a>(
    name: &str,
    report: &ExploreJson,
    cdf: &[[f64; 2]],
    bound_s: f64,
    root: &DrawingArea<SVGBackend<'a>, plotters::coord::Shift>,
) -> DrawResult<'a> {
    let d = report.cycle_distribution.as_ref();
    let p999 = d
        .and_then(|d| d.p999)
        .or_else(|| cdf.last().map(|p| p[0]))
        .unwrap_or(1.0);
    let x_lo = bound_s.min(cdf.first().map_or(bound_s, |p| p[0])) * 0.95;
    let x_hi = (p999 * 1.05).max(x_lo + 1e-3);
    let sched = report.scheduler.as_deref().unwrap_or("scheduler");
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!("cell `{name}`: cycle time under {sched} (exact)"),
            ("sans-serif", 20),
        )
        .margin(16)
        .x_label_area_size(44)
        .y_label_area_size(56)
        .build_cartesian_2d(x_lo..x_hi, 0.0..1.02)?;
    chart
        .configure_mesh()
        .x_desc("cycle time x (s)")
        .y_desc("P(cycle ≤ x)")
        .draw()?;
    // A step line: the CDF jumps at each cycle time and is flat between them.
    let mut steps = vec![(x_lo, 0.0)];
    let mut last = 0.0;
    for p in cdf {
        if p[0] > x_hi {
            break;
        }
        steps.push((p[0], last));
        steps.push((p[0], p[1]));
        last = p[1];
    }
    steps.push((x_hi, last));
    chart
        .draw_series(LineSeries::new(steps, BLUE.stroke_width(2)))?
        .label(format!("{sched}: P(cycle ≤ x)"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLUE.stroke_width(2)));
    let vline = |x: f64| vec![(x, 0.0), (x, 1.02)];
    let red = RGBColor(214, 39, 40);
    chart
        .draw_series(LineSeries::new(vline(bound_s), red.stroke_width(2)))?
        .label(format!("lower bound on any cycle: {bound_s:.3} s"))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], red.stroke_width(2)));
    if let Some(mean) = report.scheduler_cycle_s {
        let green = RGBColor(44, 160, 44);
        chart
            .draw_series(LineSeries::new(vline(mean), green.stroke_width(1)))?
            .label(format!("expected cycle time: {mean:.3} s"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], green));
    }
    if let Some(p99) = d.and_then(|d| d.p99) {
        let grey = RGBColor(127, 127, 127);
        chart
            .draw_series(LineSeries::new(vline(p99), grey.stroke_width(1)))?
            .label(format!("p99: {p99:.3} s"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], grey));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}
