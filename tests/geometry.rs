//! Tests of the geometry stage: hand-made cells with known answers, a soundness
//! property of the conflict relation, snapshots of `cellc show` for every example,
//! and the geometry fixtures of tests/fixtures/err.

use cellc::diagnostics::{Code, Diagnostic};
use cellc::geometry::{Layout, Motion, MoveSource, Source};
use cellc::model::{Cell, Loc};
use cellc::pipeline::{Compiled, compile_text};
use cellc::source::Sources;
use proptest::prelude::*;
use proptest::test_runner::RngSeed;

fn compile(text: &str) -> Compiled {
    let mut sources = Sources::new();
    compile_text(&mut sources, "test.cell", text)
}

fn ok(text: &str) -> (Cell, Layout, Vec<Diagnostic>) {
    let c = compile(text);
    let codes: Vec<Code> = c.diagnostics.iter().map(|d| d.code).collect();
    match (c.cell, c.layout) {
        (Some(cell), Some(layout)) => (cell, layout, c.diagnostics),
        _ => panic!("expected a clean compile, got {codes:?}"),
    }
}

fn codes(text: &str) -> Vec<Code> {
    compile(text).diagnostics.iter().map(|d| d.code).collect()
}

fn standing(cell: &Cell, robot: &str, task: &str) -> Motion {
    let l = Loc::Task(cell.task_index(task).expect("task"));
    Motion {
        robot: cell.robot_index(robot).expect("robot"),
        from: l,
        to: l,
    }
}

/// Two robots facing each other across x = 0, with tasks `a` (robot A) and `b`
/// (robot B) at the given positions; arm radius 100 mm, clearance 20 mm.
fn two_robots(a: [f64; 3], b: [f64; 3]) -> String {
    format!(
        "cell two {{
  clearance = 20 mm;
  robot A {{ base = (-2, 0, 0) m; home = (-1.6, -0.5, 1.2) m; speed = 1 m/s;
             arm_radius = 100 mm; shoulder = 0.8 m; reach = {{a}}; duration = 1 s; }}
  robot B {{ base = (2, 0, 0) m; home = (1.6, 0.5, 1.2) m; speed = 1 m/s;
             arm_radius = 100 mm; shoulder = 0.8 m; reach = {{b}}; duration = 1 s; }}
  task a at ({}, {}, {}) m;
  task b at ({}, {}, {}) m;
}}",
        a[0], a[1], a[2], b[0], b[1], b[2]
    )
}

#[test]
fn far_apart_robots_have_no_derived_conflict() {
    let text = "cell apart {
  robot A { base = (-10, 0, 0) m; home = (-9.6, 0, 1.2) m; speed = 1 m/s; reach = {a1, a2}; duration = 1 s; }
  robot B { base = (10, 0, 0) m; home = (9.6, 0, 1.2) m; speed = 1 m/s; reach = {b1, b2}; duration = 1 s; }
  task a1 at (-9, 0.5, 1) m;
  task a2 at (-9, -0.5, 1) m;
  task b1 at (9, 0.5, 1) m;
  task b2 at (9, -0.5, 1) m;
}";
    let (_, layout, diags) = ok(text);
    assert!(diags.is_empty(), "{diags:?}");
    assert_eq!(layout.stats.conflicts, 0);
    assert_eq!(layout.conflicts().count(), 0);
    assert_eq!(layout.stats.motion_pairs, 81);
    assert_eq!(
        layout.stats.broad_phase_pairs, 0,
        "the broad phase prunes all"
    );
}

#[test]
fn tool_points_closer_than_two_arm_radii_conflict_when_standing() {
    // Tool points 150 mm apart: the arms (radius 100 mm) overlap.
    let (cell, layout, _) = ok(&two_robots([-0.075, 0.0, 1.0], [0.075, 0.0, 1.0]));
    let (a, b) = (standing(&cell, "A", "a"), standing(&cell, "B", "b"));
    assert_eq!(layout.conflict(a, b), Some(Source::Derived));
    assert_eq!(layout.conflict(b, a), Some(Source::Derived), "symmetric");
    // Tool points 0.5 m apart across y, arms parallel: apart.
    let (cell, layout, _) = ok(&two_robots([-0.2, -0.25, 1.0], [0.2, 0.25, 1.0]));
    let (a, b) = (standing(&cell, "A", "a"), standing(&cell, "B", "b"));
    assert_eq!(layout.conflict(a, b), None);
}

#[test]
fn conflict_threshold_is_clearance_plus_both_radii() {
    // Both arms on the line y = 0, z = 0.8 (level with the shoulders), tool points
    // `d` apart: the arms' distance is d.
    let at = |d: f64| {
        let (cell, layout, _) = ok(&two_robots([-d / 2.0, 0.0, 0.8], [d / 2.0, 0.0, 0.8]));
        let (a, b) = (standing(&cell, "A", "a"), standing(&cell, "B", "b"));
        layout.conflict(a, b)
    };
    // threshold = 20 mm + 2 * 100 mm = 220 mm
    assert_eq!(at(0.215), Some(Source::Derived));
    assert_eq!(at(0.225), None);
}

#[test]
fn box_across_the_path_forces_a_near_shortest_detour() {
    // A wall across x = 0 between home and the task; inflated by 100 + 20 mm it spans
    // x in [-0.17, 0.17], y in [-1.12, 1.12], z in [-0.12, 1.62]. Home and task at
    // z = 1 either side: the shortest way is over the top edge.
    let text = "cell wall {
  clearance = 20 mm;
  robot A { base = (-1.5, 0, 0) m; home = (-1.0, 0, 1.0) m; speed = 0.5 m/s;
            arm_radius = 100 mm; reach = {t}; duration = 1 s; }
  task t at (1.0, 0, 1.0) m;
  obstacle wall { center = (0, 0, 0.75) m; size = (0.1, 2.0, 1.5) m; }
}";
    let (cell, layout, _) = ok(text);
    let rl = &layout.robots[0];
    let t = Loc::Task(cell.task_index("t").unwrap());
    let p = rl.path(Loc::Home, t).expect("a path");
    assert!(p.detour);
    let (dx, dz): (f64, f64) = (1.0 - 0.17, 1.62 - 1.0);
    let analytic = 2.0 * (dx * dx + dz * dz).sqrt() + 2.0 * 0.17;
    assert!(
        p.length_m >= analytic - 1e-6 && p.length_m <= analytic * 1.05,
        "path {} m vs shortest {analytic} m",
        p.length_m
    );
    assert!(p.length_m <= analytic * 1.01, "in fact within 1 %");
    // The move time follows the path, not the straight 2 m.
    let ticks = rl.ticks(Loc::Home, t).unwrap();
    assert_eq!(ticks, (p.length_m / 0.5 / 0.1).ceil() as u32);
    assert_eq!(rl.move_source[1], MoveSource::Geometry);
    // The way back is the same path reversed.
    let back = rl.path(t, Loc::Home).unwrap();
    let mut rev = back.points.clone();
    rev.reverse();
    assert_eq!(rev, p.points);
    // No point of the path is inside the inflated wall.
    for w in p.points.windows(2) {
        for k in 0..=20 {
            let s = k as f64 / 20.0;
            let q: Vec<f64> = (0..3).map(|i| w[0][i] + s * (w[1][i] - w[0][i])).collect();
            let inside = q[0].abs() < 0.17 - 1e-6 && q[1].abs() < 1.12 - 1e-6 && q[2] < 1.62 - 1e-6;
            assert!(!inside, "{q:?} inside the wall");
        }
    }
}

#[test]
fn move_time_precedence() {
    let text = "cell moves {
  tick = 100 ms;
  robot A { base = (0, 0, 0) m; home = (0, 0.5, 1) m; speed = 1 m/s; reach = {a, b}; duration = 1 s; }
  robot N { move_time = 0.7 s; reach = {c}; duration = 1 s; }
  task a at (1.0, 0.5, 1) m;
  task b at (1.0, 0.5, 1) m;
  task c;
  move A home -> a = 0.3 s;
}";
    let (cell, layout, _) = ok(text);
    let (a, b) = (
        Loc::Task(cell.task_index("a").unwrap()),
        Loc::Task(cell.task_index("b").unwrap()),
    );
    let ra = &layout.robots[0];
    assert_eq!(ra.ticks(Loc::Home, a), Some(3), "declared");
    assert_eq!(ra.ticks(a, Loc::Home), Some(10), "geometry: 1 m at 1 m/s");
    assert_eq!(
        ra.ticks(a, b),
        Some(1),
        "same place, different locations: 1 tick"
    );
    assert_eq!(ra.ticks(a, a), Some(0));
    let rn = &layout.robots[1];
    let c = Loc::Task(cell.task_index("c").unwrap());
    assert_eq!(rn.ticks(Loc::Home, c), Some(7), "move_time");
    assert!(rn.paths.is_empty());
}

#[test]
fn reach_radius_boundaries() {
    let cell = |x: f64| {
        format!(
            "cell radius {{
  robot A {{ base = (0, 0, 0) m; home = (0, 0.5, 1) m; speed = 1 m/s; reach_radius = 2 m; duration = 1 s; }}
  robot B {{ base = (5, 0, 0) m; home = (5, 0.5, 1) m; speed = 1 m/s; reach = {{edge}}; duration = 1 s; }}
  task near at (1, 0, 0) m;
  task edge at ({x}, 0, 0) m;
}}"
        )
    };
    let (c, _, _) = ok(&cell(1.999));
    assert_eq!(c.robots[0].reach.len(), 2, "just inside");
    let (c, _, _) = ok(&cell(2.0));
    assert_eq!(c.robots[0].reach.len(), 2, "on the radius counts as within");
    let (c, _, _) = ok(&cell(2.001));
    assert_eq!(c.robots[0].reach.len(), 1, "just outside");
}

#[test]
fn explicit_reach_beyond_radius_warns() {
    let cell = |x: f64| {
        format!(
            "cell radius {{
  robot A {{ base = (0, 0, 0) m; home = (0, 0.5, 1) m; speed = 1 m/s; reach_radius = 2 m;
            reach = {{near, edge}}; duration = 1 s; }}
  task near at (1, 0, 0) m;
  task edge at ({x}, 0, 0) m;
}}"
        )
    };
    assert_eq!(codes(&cell(1.999)), vec![]);
    assert_eq!(codes(&cell(2.001)), vec![Code::W0505]);
}

#[test]
fn declared_conflicts_expand_to_every_motion_ending_there() {
    let text = "cell declared {
  robot A { move_time = 1 s; reach = {a1, a2}; duration = 1 s; }
  robot B { move_time = 1 s; reach = {b1}; duration = 1 s; }
  task a1; task a2; task b1;
  conflict A.a1 <-> B.b1;
}";
    let (cell, layout, _) = ok(text);
    // A has 3 locations, so 3 motions end at a1; B has 2, so 2 end at b1.
    assert_eq!(layout.stats.declared, 6);
    assert_eq!(layout.stats.derived, 0);
    let (a1, b1) = (
        Loc::Task(cell.task_index("a1").unwrap()),
        Loc::Task(cell.task_index("b1").unwrap()),
    );
    for from in [Loc::Home, a1, Loc::Task(cell.task_index("a2").unwrap())] {
        for bfrom in [Loc::Home, b1] {
            let x = Motion {
                robot: 0,
                from,
                to: a1,
            };
            let y = Motion {
                robot: 1,
                from: bfrom,
                to: b1,
            };
            assert_eq!(layout.conflict(x, y), Some(Source::Declared));
        }
    }
    let x = Motion {
        robot: 0,
        from: a1,
        to: Loc::Home,
    };
    let y = Motion {
        robot: 1,
        from: b1,
        to: b1,
    };
    assert_eq!(
        layout.conflict(x, y),
        None,
        "leaving a1 is not ending there"
    );
}

#[test]
fn underbody_keeps_its_declared_conflict_beside_the_derived_ones() {
    let text = std::fs::read_to_string("../examples/underbody.cell").unwrap();
    let (cell, layout, diags) = ok(&text);
    assert!(diags.iter().all(|d| !d.is_error()));
    let (x, y) = (standing(&cell, "R00", "t11"), standing(&cell, "R02", "t0"));
    assert_eq!(layout.conflict(x, y), Some(Source::Declared));
    let declared: Vec<_> = layout.conflicts().filter(|p| p.declared).collect();
    assert_eq!(declared.len(), 9 * 8, "R00 has 9 locations, R02 has 8");
    assert!(layout.stats.derived > 0);
    assert!(layout.conflicts().all(|p| p.a.robot < p.b.robot));
}

#[test]
fn show_json_has_the_documented_shape() {
    let mut out = Vec::new();
    let mut err = codespan_reporting::term::termcolor::NoColor::new(Vec::new());
    let code = cellc_cli::run(
        ["cellc", "show", "--json", "../examples/small_glue.cell"],
        &mut out,
        &mut err,
    );
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(v["tick_s"], 0.5);
    assert_eq!(v["robots"][0]["name"], "G1");
    assert_eq!(v["robots"][0]["reach"][0], "seam_a");
    assert_eq!(v["tasks"][2]["duration_ticks"]["G2"], 5);
    // G1: 4 locations, G2: 4 locations: 12 ordered pairs each.
    assert_eq!(v["moves"].as_array().unwrap().len(), 24);
    let c = &v["conflicts"][0];
    assert_eq!(c["source"], "declared");
    assert_eq!(c["a"]["robot"], "G1");
    assert_eq!(c["a"]["to"], "seam_c");
    assert_eq!(v["conflicts"].as_array().unwrap().len(), 16);
}

#[test]
fn show_exit_codes() {
    let run = |args: &[&str]| {
        let mut out = Vec::new();
        let mut err = codespan_reporting::term::termcolor::NoColor::new(Vec::new());
        let mut argv = vec!["cellc"];
        argv.extend_from_slice(args);
        cellc_cli::run(argv, &mut out, &mut err)
    };
    assert_eq!(run(&["show", "fixtures/err/E0503_home_unsafe.cell"]), 1);
    assert_eq!(run(&["show", "no/such/file.cell"]), 2);
    assert_eq!(run(&["show", "../examples/underbody.cell"]), 0);
}

#[test]
fn plot_writes_an_svg() {
    let dir = std::env::temp_dir().join(format!("cellc-plot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out_path = dir.join("underbody.svg");
    let mut out = Vec::new();
    let mut err = codespan_reporting::term::termcolor::NoColor::new(Vec::new());
    let code = cellc_cli::run(
        [
            "cellc",
            "plot",
            "../examples/underbody.cell",
            "-o",
            out_path.to_str().unwrap(),
        ],
        &mut out,
        &mut err,
    );
    assert_eq!(code, 0);
    let svg = std::fs::read_to_string(&out_path).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("R00") && svg.contains("t11"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Compile a file from disk, as `cellc check` does (so that the model files a URDF
/// robot or a mesh obstacle names are found next to it).
fn compile_path(path: &std::path::Path) -> Compiled {
    let mut sources = Sources::new();
    let id = cellc::pipeline::load(&mut sources, path).unwrap();
    cellc::pipeline::compile(&mut sources, id)
}

#[test]
fn geometry_fixtures_trigger_their_code() {
    let mut seen = 0;
    for entry in std::fs::read_dir("fixtures/err").unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        if !(name.starts_with("E05") || name.starts_with("W05")) {
            continue;
        }
        let code = Code::parse(&name[..5]).unwrap();
        let c = compile_path(&path);
        assert!(
            c.diagnostics.iter().any(|d| d.code == code),
            "{name}: {:?}",
            c.diagnostics.iter().map(|d| d.code).collect::<Vec<_>>()
        );
        for d in &c.diagnostics {
            assert!(d.primary.is_some(), "{name}: {} has no span", d.message);
        }
        seen += 1;
    }
    assert_eq!(seen, 9);
}

#[test]
fn every_example_compiles_without_errors() {
    // The `.cell` files only: `examples/` also holds the URDF example's robot models
    // (`robots/`) and meshes (`parts/`).
    let files = cellc_tests::cell_files(std::path::Path::new("../examples"));
    assert!(files.len() >= 4, "{files:?}");
    for path in files {
        let c = compile_path(&path);
        assert!(
            c.layout.is_some(),
            "{}: {:?}",
            path.display(),
            c.diagnostics.iter().map(|d| d.code).collect::<Vec<_>>()
        );
    }
}

/// The runtime's spec holds the layout's conflict relation exactly (the same pairs in
/// the same order, and the same answer for every pair of motions on the small cell), in
/// bit blocks: the 10 x 60 cell's 1.1 M pairs take well under 2 MB, where a list of
/// motion pairs took 18 MB (and 16.5 M pairs at 20 x 200 a quarter of a gigabyte per copy).
#[test]
fn generated_cells_compile_without_errors() {
    for (robots, tasks) in [(4, 12), (10, 60)] {
        let text = cellc::generate::generate(&cellc::generate::GenOptions {
            robots,
            tasks,
            seed: 1,
            interrupt: 0.0,
        })
        .unwrap();
        let c = compile(&text);
        assert!(c.layout.is_some(), "{robots}x{tasks}");
        let (cell, layout) = (c.cell.unwrap(), c.layout.unwrap());
        let spec = cellc::lower::automaton::spec(&cell, &layout);
        assert_eq!(spec.validate(), Ok(()));
        let local = |m: Motion| cell_runtime::model::spec::Motion {
            robot: m.robot,
            from: layout.robots[m.robot].index(m.from).unwrap() as u16,
            to: layout.robots[m.robot].index(m.to).unwrap() as u16,
        };
        assert_eq!(spec.conflicts.len(), layout.stats.conflicts);
        assert!(
            spec.conflicts
                .pairs()
                .eq(layout.conflicts().map(|p| (local(p.a), local(p.b))))
        );
        if robots == 4 {
            let motions: Vec<Motion> = (0..cell.robots.len())
                .flat_map(|r| {
                    let rl = &layout.robots[r];
                    (0..rl.len() * rl.len()).map(move |i| rl.motion(r, i))
                })
                .collect();
            let mut n = 0;
            for &x in &motions {
                for &y in &motions {
                    let c = spec.conflicts.contains(local(x), local(y));
                    assert_eq!(c, layout.conflict(x, y).is_some(), "{x:?} {y:?}");
                    n += u64::from(c);
                }
            }
            assert!(n > 1000, "{n}");
        } else {
            assert!(spec.conflicts.len() > 1_000_000, "{}", spec.conflicts.len());
            let bytes = spec.conflicts.heap_bytes();
            assert!(bytes < 2_000_000, "{bytes} bytes");
        }
    }
}

#[test]
fn snapshots_of_show_for_every_example() {
    let mut names: Vec<String> = std::fs::read_dir("../examples")
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.ends_with(".cell"))
        .collect();
    names.sort();
    for name in names {
        let mut out = Vec::new();
        let mut err = codespan_reporting::term::termcolor::NoColor::new(Vec::new());
        let path = format!("../examples/{name}");
        let code = cellc_cli::run(["cellc", "show", path.as_str()], &mut out, &mut err);
        let text = format!(
            "exit code: {code}\n--- stdout\n{}--- stderr\n{}",
            String::from_utf8_lossy(&out),
            String::from_utf8_lossy(err.get_ref())
        );
        insta::assert_snapshot!(format!("show_{}", name.trim_end_matches(".cell")), text);
    }
}

// ---- Soundness: random arm poses along two motions ----

type V = [f64; 3];

fn lerp(a: V, b: V, t: f64) -> V {
    [
        a[0] + t * (b[0] - a[0]),
        a[1] + t * (b[1] - a[1]),
        a[2] + t * (b[2] - a[2]),
    ]
}

fn norm(a: V, b: V) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn point_segment(p: V, a: V, b: V) -> f64 {
    let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let len2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    let t = if len2 < 1e-18 {
        0.0
    } else {
        (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1] + (p[2] - a[2]) * d[2]) / len2)
            .clamp(0.0, 1.0)
    };
    norm(p, lerp(a, b, t))
}

/// Segment–segment distance, computed independently of the compiler: the distance
/// from a point of the first segment to the second is convex along the first, so a
/// golden-section search finds its minimum.
fn segment_segment(a0: V, a1: V, b0: V, b1: V) -> f64 {
    let f = |s: f64| point_segment(lerp(a0, a1, s), b0, b1);
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..80 {
        let (x1, x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
        if f(x1) <= f(x2) {
            hi = x2;
        } else {
            lo = x1;
        }
    }
    f((lo + hi) / 2.0).min(f(0.0)).min(f(1.0))
}

/// The tool point at fraction `u` of a polyline's length.
fn along(points: &[V], u: f64) -> V {
    let total: f64 = points.windows(2).map(|w| norm(w[0], w[1])).sum();
    if points.len() < 2 || total == 0.0 {
        return points[0];
    }
    let mut left = u * total;
    for w in points.windows(2) {
        let l = norm(w[0], w[1]);
        if left <= l {
            return lerp(w[0], w[1], if l > 0.0 { left / l } else { 0.0 });
        }
        left -= l;
    }
    *points.last().unwrap()
}

fn random_cell(p: &[f64]) -> String {
    // Two robots with two tasks each in a 1.2 m square between them; an obstacle
    // low in the middle in half the cases, so that some paths detour.
    let t = |k: usize| {
        format!(
            "({:.3}, {:.3}, {:.3}) m",
            p[k] * 1.2 - 0.6,
            p[k + 1] * 1.2 - 0.6,
            0.8 + p[k + 2] * 0.6
        )
    };
    let obstacle = if p[12] > 0.5 {
        "obstacle o { center = (0, 0, 0.2) m; size = (0.4, 0.4, 0.4) m; }"
    } else {
        ""
    };
    format!(
        "cell random {{
  clearance = {:.0} mm;
  robot A {{ base = (-1.5, {:.3}, 0) m; home = (-1.2, -0.9, 1.3) m; speed = 1 m/s;
            arm_radius = {:.0} mm; shoulder = 0.8 m; reach = {{a1, a2}}; duration = 1 s; }}
  robot B {{ base = (1.5, {:.3}, 0) m; home = (1.2, 0.9, 1.3) m; speed = 1 m/s;
            arm_radius = {:.0} mm; shoulder = 0.6 m; reach = {{b1, b2}}; duration = 1 s; }}
  task a1 at {};
  task a2 at {};
  task b1 at {};
  task b2 at {};
  {obstacle}
}}",
        p[13] * 60.0,
        p[14] - 0.5,
        20.0 + p[15] * 130.0,
        p[16] - 0.5,
        20.0 + p[17] * 130.0,
        t(0),
        t(3),
        t(6),
        t(9),
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, rng_seed: RngSeed::Fixed(11), ..ProptestConfig::default() })]

    #[test]
    fn close_arm_poses_are_always_in_the_conflict_relation(
        p in proptest::collection::vec(0.0f64..1.0, 18),
        poses in proptest::collection::vec((0usize..9, 0usize..9, 0.0f64..1.0, 0.0f64..1.0), 64),
    ) {
        let c = compile(&random_cell(&p));
        let (Some(cell), Some(layout)) = (c.cell, c.layout) else {
            // Positions inside the obstacle and unsafe homes are rejected: fine.
            return Ok(());
        };
        let (ra, rb) = (&cell.robots[0], &cell.robots[1]);
        let (la, lb) = (&layout.robots[0], &layout.robots[1]);
        let (sa, sb) = (ra.shoulder_point().unwrap(), rb.shoulder_point().unwrap());
        let limit = cell.clearance_m + ra.arm_radius_m + rb.arm_radius_m;
        for (ma, mb, u, v) in poses {
            let (ma, mb) = (ma % (la.len() * la.len()), mb % (lb.len() * lb.len()));
            let ta = along(&la.paths[ma].points, u);
            let tb = along(&lb.paths[mb].points, v);
            let d = segment_segment(sa, ta, sb, tb);
            if d < limit {
                let x = la.motion(0, ma);
                let y = lb.motion(1, mb);
                prop_assert!(
                    layout.conflict(x, y).is_some(),
                    "arms {d} m apart (< {limit}) but {x:?} and {y:?} do not conflict"
                );
            }
        }
    }
}
