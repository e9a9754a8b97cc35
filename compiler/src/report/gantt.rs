//! A Gantt chart of one cycle as SVG (plotters): one lane per robot, a bar per phase
//! (moving, working, returning, repairing in distinct colours; broken as a red mark),
//! task names on the bars, a time axis in seconds.

use cell_runtime::model::automaton::Phase;
use cell_runtime::sim::TraceEvent;
use plotters::prelude::*;

const W: u32 = 1200;
const LANE_PX: u32 = 46;

fn colour(p: Phase) -> RGBColor {
    match p {
        Phase::Moving => RGBColor(120, 170, 225),
        Phase::Working => RGBColor(70, 160, 90),
        Phase::Returning => RGBColor(240, 170, 60),
        Phase::Repairing => RGBColor(150, 110, 190),
        Phase::Broken => RGBColor(210, 40, 40),
        Phase::Idle => RGBColor(230, 230, 230),
    }
}

/// The SVG text of a Gantt chart of `events` (ticks; `tick_s` seconds each) for the
/// named robots and tasks. Events naming a robot outside `robots` are ignored.
pub fn gantt_svg(
    title: &str,
    robots: &[String],
    tasks: &[String],
    events: &[TraceEvent],
    tick_s: f64,
) -> String {
    let n = robots.len().max(1);
    let h = 110 + LANE_PX * n as u32 + 40;
    let end = events.iter().map(|e| e.end).max().unwrap_or(0).max(1) as f64 * tick_s;
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (W, h)).into_drawing_area();
        let _ = root.fill(&WHITE);
        let _ = draw(&root, title, robots, tasks, events, tick_s, end);
        let _ = root.present();
    }
    out
}

type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;
type DrawResult<'a> =
    Result<(), DrawingAreaErrorKind<<SVGBackend<'a> as DrawingBackend>::ErrorType>>;

fn draw<'a>(
    root: &Area<'a>,
    title: &str,
    robots: &[String],
    tasks: &[String],
    events: &[TraceEvent],
    tick_s: f64,
    end: f64,
) -> DrawResult<'a> {
    let n = robots.len().max(1);
    let (chart_area, legend) = root.split_vertically(root.dim_in_pixel().1 - 40);
    let mut chart = ChartBuilder::on(&chart_area)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(32)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..end * 1.02, 0.0..n as f64)?;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .light_line_style(RGBColor(240, 240, 240))
        .bold_line_style(RGBColor(215, 215, 215))
        .x_desc("time [s]")
        .x_labels(20)
        .y_labels(0)
        .label_style(("sans-serif", 13))
        .draw()?;
    let lane = |r: usize| (n - 1 - r) as f64;
    // Robot names at the lane centres, left of the axis.
    for (r, name) in robots.iter().enumerate() {
        let (px, py) = chart.backend_coord(&(0.0, lane(r) + 0.5));
        root.draw(&Text::new(
            name.clone(),
            (px - 62, py - 7),
            ("sans-serif", 14).into_font(),
        ))?;
    }
    for e in events {
        if e.robot >= robots.len() {
            continue;
        }
        let (x0, x1) = (e.start as f64 * tick_s, e.end as f64 * tick_s);
        let y0 = lane(e.robot) + 0.15;
        let y1 = lane(e.robot) + 0.85;
        if e.phase == Phase::Broken || x1 <= x0 {
            // An interruption: a red mark across the lane.
            chart.draw_series(std::iter::once(Rectangle::new(
                [
                    (x0 - end * 0.002, lane(e.robot) + 0.05),
                    (x0 + end * 0.002, lane(e.robot) + 0.95),
                ],
                colour(Phase::Broken).filled(),
            )))?;
            chart.draw_series(std::iter::once(Text::new(
                "✕ interrupted".to_string(),
                (x0 + end * 0.004, lane(e.robot) + 0.98),
                ("sans-serif", 11).into_font().color(&colour(Phase::Broken)),
            )))?;
            if x1 <= x0 {
                continue;
            }
        }
        let (y0, y1) = match e.phase {
            Phase::Working => (y0, y1),
            _ => (y0 + 0.12, y1 - 0.12),
        };
        chart.draw_series(std::iter::once(Rectangle::new(
            [(x0, y0), (x1, y1)],
            colour(e.phase).filled(),
        )))?;
        chart.draw_series(std::iter::once(Rectangle::new(
            [(x0, y0), (x1, y1)],
            WHITE.stroke_width(1),
        )))?;
        if e.phase == Phase::Working {
            if let Some(name) = e.task.and_then(|t| tasks.get(t)) {
                // Only if it fits: about 7 px a character at 12 px.
                let px = (x1 - x0) / (end * 1.02) * f64::from(W - 100);
                let label = if px >= 7.0 * name.len() as f64 + 4.0 {
                    name.clone()
                } else {
                    String::new()
                };
                if !label.is_empty() {
                    chart.draw_series(std::iter::once(Text::new(
                        label,
                        (x0 + end * 0.003, lane(e.robot) + 0.62),
                        ("sans-serif", 12).into_font().color(&WHITE),
                    )))?;
                }
            }
        } else if e.phase == Phase::Moving {
            if let Some(name) = e.task.and_then(|t| tasks.get(t)) {
                let px = (x1 - x0) / (end * 1.02) * f64::from(W - 100);
                if px >= 7.0 * (name.len() + 1) as f64 + 4.0 {
                    chart.draw_series(std::iter::once(Text::new(
                        format!("→{name}"),
                        (x0 + end * 0.003, lane(e.robot) + 0.6),
                        ("sans-serif", 11).into_font().color(&RGBColor(30, 50, 90)),
                    )))?;
                }
            }
        }
    }
    // Legend.
    let items = [
        (Phase::Moving, "moving"),
        (Phase::Working, "working (task)"),
        (Phase::Returning, "returning (after an interruption)"),
        (Phase::Repairing, "repairing"),
        (Phase::Broken, "interrupted"),
    ];
    let mut x = 90;
    for (p, label) in items {
        legend.draw(&Rectangle::new([(x, 8), (x + 22, 24)], colour(p).filled()))?;
        legend.draw(&Text::new(label, (x + 28, 10), ("sans-serif", 13)))?;
        x += 40 + 8 * label.len() as i32;
    }
    Ok(())
}
