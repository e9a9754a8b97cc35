//! `cellc plot`: the cell seen from above (x, y) and from the side (x, z), as SVG.
//!
//! Drawn: obstacles (filled) with their inflated outline (dashed, for the robot with
//! the largest arm), each robot's base (square), shoulder-to-home arm, home (circle)
//! and reach circle (top view), the tasks (labelled dots), the planned tool paths
//! (thin; detours bold), and the conflicts an engineer most needs to see: for every
//! pair of robots standing at two locations whose arms come too close, a red segment
//! joins the closest points of the two arms, so the eye goes straight to where and
//! why. Declared conflicts of standing arms are drawn in violet. A URDF robot is drawn
//! as its links (the outline of each collision shape's box, projected): solid at home,
//! faint at each of its tasks; its conflicts are in `cellc show`.

use plotters::coord::Shift;
use plotters::coord::cartesian::Cartesian2d;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::layout::Layout;
use super::plan;
use crate::model::{Cell, Loc, Vec3};

const W: u32 = 1200;
const TOP_H: u32 = 800;
const SIDE_H: u32 = 480;

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(188, 189, 34),
    RGBColor(127, 127, 127),
    RGBColor(227, 119, 194),
];
const CONFLICT: RGBColor = RGBColor(214, 39, 40);
const DECLARED: RGBColor = RGBColor(148, 103, 189);

fn color(r: usize) -> RGBColor {
    PALETTE[r % PALETTE.len()]
}

/// The SVG text of the plot.
pub fn svg(cell: &Cell, layout: &Layout) -> String {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (W, TOP_H + SIDE_H)).into_drawing_area();
        let _ = root.fill(&WHITE);
        let (top, side) = root.split_vertically(TOP_H);
        let _ = draw(cell, layout, &top, View::Top);
        let _ = draw(cell, layout, &side, View::Side);
        let _ = root.present();
    }
    out
}

/// The view from above alone, with where its locations are drawn: what a live view
/// puts the robots on.
pub struct TopView {
    /// The SVG text, `width` × `height` pixels.
    pub svg: String,
    pub width: u32,
    pub height: u32,
    /// Each robot's home, in the SVG's pixels (`None` without geometry).
    pub homes: Vec<Option<(i32, i32)>>,
    /// Each task's position, in the SVG's pixels.
    pub tasks: Vec<Option<(i32, i32)>>,
}

/// The top view of [`svg`] on its own.
pub fn top_view(cell: &Cell, layout: &Layout) -> TopView {
    let mut out = String::new();
    let mut at = Pixels::default();
    {
        let root = SVGBackend::with_string(&mut out, (W, TOP_H)).into_drawing_area();
        let _ = root.fill(&WHITE);
        if let Ok(p) = draw(cell, layout, &root, View::Top) {
            at = p;
        }
        let _ = root.present();
    }
    TopView {
        svg: out,
        width: W,
        height: TOP_H,
        homes: at.homes,
        tasks: at.tasks,
    }
}

/// Where a view drew the robots' homes and the tasks, in pixels of its backend.
#[derive(Default)]
struct Pixels {
    homes: Vec<Option<(i32, i32)>>,
    tasks: Vec<Option<(i32, i32)>>,
}

#[derive(Clone, Copy, PartialEq)]
enum View {
    Top,
    Side,
}

impl View {
    fn project(self, p: Vec3) -> (f64, f64) {
        match self {
            View::Top => (p[0], p[1]),
            View::Side => (p[0], p[2]),
        }
    }
}

/// Every point worth keeping in view (a URDF robot's links in every configuration
/// drawn, so that no link is cut at the edge).
fn extent(cell: &Cell, layout: &Layout, view: View) -> ((f64, f64), (f64, f64)) {
    let mut pts: Vec<(f64, f64)> = Vec::new();
    for (r, rl) in cell.robots.iter().zip(&layout.robots) {
        let (Some(u), Some(plan)) = (&r.urdf, &rl.joints) else {
            continue;
        };
        for q in &plan.configs {
            pts.extend(link_outlines(&u.placed, q, view).into_iter().flatten());
        }
    }
    for r in &cell.robots {
        if let Some(b) = r.base {
            // Reach circles are left out: they are large and would shrink the cell.
            pts.push(view.project(b));
        }
        if let Some(s) = r.shoulder_point() {
            pts.push(view.project(s));
        }
        if let Some(h) = r.home {
            pts.push(view.project(h));
        }
    }
    for t in &cell.tasks {
        if let Some(p) = t.pos {
            pts.push(view.project(p));
        }
    }
    for o in &cell.obstacles {
        for s in [-1.0, 1.0] {
            pts.push(view.project([
                o.center[0] + s * o.size[0] / 2.0,
                o.center[1] + s * o.size[1] / 2.0,
                o.center[2] + s * o.size[2] / 2.0,
            ]));
        }
    }
    if pts.is_empty() {
        pts.push((0.0, 0.0));
    }
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if view == View::Side {
        y0 = y0.min(0.0);
    }
    ((x0 - 0.4, x1 + 0.4), (y0 - 0.3, y1 + 0.3))
}

/// Widen one of the ranges so that one metre is as long on both axes.
fn equal_aspect(
    (mut x, mut y): ((f64, f64), (f64, f64)),
    px_w: f64,
    px_h: f64,
) -> ((f64, f64), (f64, f64)) {
    let (sx, sy) = ((x.1 - x.0) / px_w, (y.1 - y.0) / px_h);
    if sx > sy {
        let grow = (sx * px_h - (y.1 - y.0)) / 2.0;
        y = (y.0 - grow, y.1 + grow);
    } else {
        let grow = (sy * px_w - (x.1 - x.0)) / 2.0;
        x = (x.0 - grow, x.1 + grow);
    }
    (x, y)
}

type DrawResult<'a, T = ()> =
    Result<T, DrawingAreaErrorKind<<SVGBackend<'a> as DrawingBackend>::ErrorType>>;

/// A view's chart, in metres on both axes.
type Chart<'a, 'b> = ChartContext<'b, SVGBackend<'a>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// One view: the chart and its mesh, then the layers from the bottom up; where the
/// homes and tasks were drawn.
fn draw<'a>(
    cell: &Cell,
    layout: &Layout,
    area: &DrawingArea<SVGBackend<'a>, Shift>,
    view: View,
) -> DrawResult<'a, Pixels> {
    let (w, h) = area.dim_in_pixel();
    let (xs, ys) = equal_aspect(
        extent(cell, layout, view),
        f64::from(w) - 90.0,
        f64::from(h) - 90.0,
    );
    let title = match view {
        View::Top => format!("cell {} seen from above (x, y in m)", cell.name),
        View::Side => "seen from the side (x, z in m; looking along +y)".to_string(),
    };
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(30)
        .y_label_area_size(45)
        .build_cartesian_2d(xs.0..xs.1, ys.0..ys.1)?;
    chart
        .configure_mesh()
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(215, 215, 215))
        .x_labels(16)
        .y_labels(12)
        .label_style(("sans-serif", 12))
        .draw()?;
    draw_obstacles(&mut chart, cell, view)?;
    draw_paths(&mut chart, layout, view)?;
    draw_conflicts(&mut chart, cell, layout, view)?;
    draw_links(&mut chart, cell, layout, view)?;
    draw_robots(&mut chart, cell, layout, view, xs, w)?;
    draw_tasks(&mut chart, cell, view)?;
    if view == View::Top {
        draw_legend(&mut chart, cell, xs, ys)?;
    }
    let px = |p: Option<Vec3>| p.map(|p| chart.backend_coord(&view.project(p)));
    Ok(Pixels {
        homes: cell.robots.iter().map(|r| px(r.home)).collect(),
        tasks: cell.tasks.iter().map(|t| px(t.pos)).collect(),
    })
}

/// Obstacles: the box, and its outline grown by the largest inflation.
fn draw_obstacles<'a>(chart: &mut Chart<'a, '_>, cell: &Cell, view: View) -> DrawResult<'a> {
    let inflation = cell
        .robots
        .iter()
        .filter(|r| r.uses_geometry)
        .map(|r| r.arm_radius_m + cell.clearance_m)
        .fold(0.0, f64::max);
    for (o, grown) in cell
        .obstacles
        .iter()
        .zip(plan::inflate(&cell.obstacles, inflation))
    {
        let lo = view.project([
            o.center[0] - o.size[0] / 2.0,
            o.center[1] - o.size[1] / 2.0,
            o.center[2] - o.size[2] / 2.0,
        ]);
        let hi = view.project([
            o.center[0] + o.size[0] / 2.0,
            o.center[1] + o.size[1] / 2.0,
            o.center[2] + o.size[2] / 2.0,
        ]);
        chart.draw_series(std::iter::once(Rectangle::new(
            [lo, hi],
            RGBColor(200, 200, 200).mix(0.6).filled(),
        )))?;
        let (glo, ghi) = (view.project(grown.min), view.project(grown.max));
        chart.draw_series(DashedLineSeries::new(
            [
                (glo.0, glo.1),
                (ghi.0, glo.1),
                (ghi.0, ghi.1),
                (glo.0, ghi.1),
                (glo.0, glo.1),
            ],
            6,
            4,
            RGBColor(120, 120, 120).stroke_width(1),
        ))?;
        chart.draw_series(std::iter::once(Text::new(
            o.name.clone(),
            (lo.0 + 0.03, hi.1 - 0.03),
            ("sans-serif", 13).into_font().color(&RGBColor(90, 90, 90)),
        )))?;
    }
    Ok(())
}

/// Tool paths (every unordered location pair once).
fn draw_paths<'a>(chart: &mut Chart<'a, '_>, layout: &Layout, view: View) -> DrawResult<'a> {
    for (ri, rl) in layout.robots.iter().enumerate() {
        let n = rl.len();
        if rl.paths.is_empty() {
            continue;
        }
        for i in 0..n {
            for j in i + 1..n {
                let p = &rl.paths[i * n + j];
                let style = if p.detour {
                    color(ri).mix(0.9).stroke_width(3)
                } else {
                    color(ri).mix(0.25).stroke_width(1)
                };
                chart.draw_series(LineSeries::new(
                    p.points.iter().map(|&q| view.project(q)),
                    style,
                ))?;
            }
        }
    }
    Ok(())
}

/// Conflicts of standing arms: the closest points of the two arms.
fn draw_conflicts<'a>(
    chart: &mut Chart<'a, '_>,
    cell: &Cell,
    layout: &Layout,
    view: View,
) -> DrawResult<'a> {
    for blk in &layout.blocks {
        let (ra, rb) = (&cell.robots[blk.a], &cell.robots[blk.b]);
        let (la, lb) = (&layout.robots[blk.a], &layout.robots[blk.b]);
        let (Some(sa), Some(sb)) = (ra.shoulder_point(), rb.shoulder_point()) else {
            continue;
        };
        if ra.urdf.is_some() || rb.urdf.is_some() {
            continue;
        }
        for i in 0..la.len() {
            for j in 0..lb.len() {
                let (ma, mb) = (i * la.len() + i, j * lb.len() + j);
                let declared = blk.declared.get(ma, mb);
                if !(blk.derived.get(ma, mb) || declared) {
                    continue;
                }
                let (Some(pa), Some(pb)) = (
                    pos_of(cell, blk.a, la.locations[i]),
                    pos_of(cell, blk.b, lb.locations[j]),
                ) else {
                    continue;
                };
                let (ca, cb) = closest(sa, pa, sb, pb);
                let c = if declared { DECLARED } else { CONFLICT };
                chart.draw_series(LineSeries::new(
                    [view.project(ca), view.project(cb)],
                    c.mix(0.8).stroke_width(2),
                ))?;
                chart.draw_series(
                    [ca, cb]
                        .into_iter()
                        .map(|q| Circle::new(view.project(q), 2, c.filled())),
                )?;
            }
        }
    }
    Ok(())
}

/// Robots: reach circle, base, the arm at home, home.
fn draw_robots<'a>(
    chart: &mut Chart<'a, '_>,
    cell: &Cell,
    layout: &Layout,
    view: View,
    xs: (f64, f64),
    w: u32,
) -> DrawResult<'a> {
    // Labels of robots whose bases project to the same spot (one behind the other in
    // the side view) are stacked below each other rather than written over each other.
    let mut labelled: Vec<(f64, f64)> = Vec::new();
    for (ri, r) in cell.robots.iter().enumerate() {
        let c = color(ri);
        let (Some(b), Some(s)) = (r.base, r.shoulder_point()) else {
            continue;
        };
        if let (View::Top, Some(rad)) = (view, r.reach_radius_m) {
            chart.draw_series(DashedLineSeries::new(
                (0..=120).map(|k| {
                    let a = k as f64 / 120.0 * std::f64::consts::TAU;
                    (b[0] + rad * a.cos(), b[1] + rad * a.sin())
                }),
                3,
                5,
                c.mix(0.45).stroke_width(1),
            ))?;
        }
        let bp = view.project(b);
        let sp = view.project(s);
        if r.urdf.is_none() {
            chart.draw_series(LineSeries::new([bp, sp], c.stroke_width(2)))?;
        }
        if let Some(hm) = r.home.filter(|_| r.urdf.is_none()) {
            let hp = view.project(hm);
            chart.draw_series(LineSeries::new(
                [sp, hp],
                c.mix(0.35).stroke_width(arm_px(r.arm_radius_m, xs, w)),
            ))?;
            chart.draw_series(std::iter::once(Circle::new(hp, 6, c.filled())))?;
            chart.draw_series(std::iter::once(Text::new(
                format!("{} home", r.name),
                (hp.0, hp.1),
                ("sans-serif", 12).into_font().color(&c),
            )))?;
        }
        chart.draw_series(std::iter::once(Rectangle::new(
            [(bp.0 - 0.06, bp.1 - 0.06), (bp.0 + 0.06, bp.1 + 0.06)],
            c.filled(),
        )))?;
        let below = labelled
            .iter()
            .filter(|l| (l.0 - bp.0).abs() < 0.3 && (l.1 - bp.1).abs() < 0.3)
            .count();
        labelled.push(bp);
        // From above, a URDF robot's name goes beside its links at home, not under them.
        let beside = match (view, &r.urdf, &layout.robots[ri].joints) {
            (View::Top, Some(u), Some(plan)) => link_outlines(&u.placed, &plan.configs[0], view)
                .iter()
                .flatten()
                .filter(|p| (p.1 - bp.1).abs() < 0.3)
                .map(|p| p.0 - bp.0 + 0.03)
                .fold(0.09, f64::max),
            _ => 0.09,
        };
        let at = (bp.0 + beside, bp.1 - 0.13 * below as f64);
        if r.urdf.is_some() {
            // On a white ground: the links drawn at the tasks may pass under it.
            let px_per_m = f64::from(w) / (xs.1 - xs.0);
            let (tw, th) = (
                (8.5 * r.name.len() as f64 + 4.0) / px_per_m,
                17.0 / px_per_m,
            );
            chart.draw_series(std::iter::once(Rectangle::new(
                [(at.0 - 0.02, at.1 + 0.02), (at.0 + tw, at.1 - th)],
                WHITE.mix(0.85).filled(),
            )))?;
        }
        chart.draw_series(std::iter::once(Text::new(
            r.name.clone(),
            at,
            ("sans-serif", 15).into_font().color(&c),
        )))?;
    }
    Ok(())
}

/// URDF robots: every collision shape's oriented box, projected (the hull of its eight
/// corners), at home and, fainter, at each task.
fn draw_links<'a>(
    chart: &mut Chart<'a, '_>,
    cell: &Cell,
    layout: &Layout,
    view: View,
) -> DrawResult<'a> {
    for (ri, (r, rl)) in cell.robots.iter().zip(&layout.robots).enumerate() {
        let (Some(u), Some(plan)) = (&r.urdf, &rl.joints) else {
            continue;
        };
        for (k, q) in plan.configs.iter().enumerate().rev() {
            let style = if k == 0 {
                color(ri).mix(0.55).filled()
            } else {
                color(ri).mix(0.08).filled()
            };
            let outline = color(ri).mix(if k == 0 { 0.9 } else { 0.25 });
            for hull in link_outlines(&u.placed, q, view) {
                chart.draw_series(std::iter::once(Polygon::new(hull.clone(), style)))?;
                let mut ring = hull;
                ring.push(ring[0]);
                chart.draw_series(LineSeries::new(ring, outline.stroke_width(1)))?;
            }
        }
    }
    Ok(())
}

/// The outline of each collision shape's box at `q`, projected: the hull of its corners.
fn link_outlines(p: &crate::kinematics::Placed, q: &[f64], view: View) -> Vec<Vec<(f64, f64)>> {
    super::links::link_pieces(p, q, 0.0)
        .into_iter()
        .map(|piece| {
            let corners: Vec<(f64, f64)> = piece
                .shape
                .compute_local_aabb()
                .vertices()
                .iter()
                .map(|v| {
                    let w = piece.pose * v;
                    view.project([w.x.into(), w.y.into(), w.z.into()])
                })
                .collect();
            hull_2d(corners)
        })
        .collect()
}

/// The convex hull of points in the plane (monotone chain), counter-clockwise.
fn hull_2d(mut pts: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut out: Vec<(f64, f64)> = Vec::new();
    for pass in 0..2 {
        let start = out.len();
        let iter: Box<dyn Iterator<Item = &(f64, f64)>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &p in iter {
            while out.len() >= start + 2 && cross(out[out.len() - 2], out[out.len() - 1], p) <= 0.0
            {
                out.pop();
            }
            out.push(p);
        }
        out.pop();
    }
    out
}

/// Tasks: a dot each, labelled (in the side view only when there are few).
fn draw_tasks<'a>(chart: &mut Chart<'a, '_>, cell: &Cell, view: View) -> DrawResult<'a> {
    for t in &cell.tasks {
        let Some(p) = t.pos else { continue };
        let q = view.project(p);
        chart.draw_series(std::iter::once(Circle::new(q, 4, BLACK.filled())))?;
        if view == View::Top || cell.tasks.len() <= 30 {
            chart.draw_series(std::iter::once(Text::new(
                t.name.clone(),
                (q.0 + 0.03, q.1),
                ("sans-serif", 12).into_font().color(&BLACK),
            )))?;
        }
    }
    Ok(())
}

/// The legend (top view only).
fn draw_legend<'a>(
    chart: &mut Chart<'a, '_>,
    cell: &Cell,
    xs: (f64, f64),
    ys: (f64, f64),
) -> DrawResult<'a> {
    let capsules = cell.robots.iter().any(|r| r.urdf.is_none());
    let urdf = cell.robots.iter().any(|r| r.urdf.is_some());
    let mut items: Vec<(&str, RGBColor)> =
        vec![("tool paths (bold: detour around an obstacle)", PALETTE[0])];
    if capsules {
        items.push(("arm at home (width = arm diameter)", PALETTE[1]));
    }
    if urdf {
        items.push((
            "URDF robot: its links at home (solid) and at each task (faint)",
            PALETTE[1],
        ));
    }
    items.extend([
        (
            "obstacle; dashed: grown by arm_radius + clearance",
            RGBColor(120, 120, 120),
        ),
        ("arms standing too close: closest points joined", CONFLICT),
        ("declared conflict of standing arms", DECLARED),
    ]);
    let x = xs.0 + (xs.1 - xs.0) * 0.01;
    for (k, (label, c)) in items.iter().enumerate() {
        let y = ys.1 - (ys.1 - ys.0) * (0.03 + 0.035 * k as f64);
        chart.draw_series(std::iter::once(Text::new(
            format!("■ {label}"),
            (x, y),
            ("sans-serif", 13).into_font().color(c),
        )))?;
    }
    Ok(())
}

/// The arm's width in pixels at this scale.
fn arm_px(radius: f64, xs: (f64, f64), w: u32) -> u32 {
    let px_per_m = f64::from(w) / (xs.1 - xs.0);
    ((2.0 * radius * px_per_m).round() as u32).clamp(1, 60)
}

fn pos_of(cell: &Cell, r: usize, l: Loc) -> Option<Vec3> {
    match l {
        Loc::Home => cell.robots[r].home,
        Loc::Task(t) => cell.tasks[t].pos,
    }
}

/// The closest points of the segments p0–p1 and q0–q1 (for drawing only).
fn closest(p0: Vec3, p1: Vec3, q0: Vec3, q1: Vec3) -> (Vec3, Vec3) {
    let sub = |a: Vec3, b: Vec3| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let dot = |a: Vec3, b: Vec3| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let at = |a: Vec3, d: Vec3, t: f64| [a[0] + t * d[0], a[1] + t * d[1], a[2] + t * d[2]];
    let (d1, d2, r) = (sub(p1, p0), sub(q1, q0), sub(p0, q0));
    let (a, e, f) = (dot(d1, d1), dot(d2, d2), dot(d2, r));
    let (c, b) = (dot(d1, r), dot(d1, d2));
    let denom = a * e - b * b;
    let mut s = if denom > 1e-12 {
        ((b * f - c * e) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = if e > 1e-12 { (b * s + f) / e } else { 0.0 };
    if t < 0.0 {
        t = 0.0;
        s = if a > 1e-12 {
            (-c / a).clamp(0.0, 1.0)
        } else {
            0.0
        };
    } else if t > 1.0 {
        t = 1.0;
        s = if a > 1e-12 {
            ((b - c) / a).clamp(0.0, 1.0)
        } else {
            0.0
        };
    }
    (at(p0, d1, s), at(q0, d2, t))
}
