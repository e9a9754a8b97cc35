//! The fixture files: valid cells check clean, each error fixture reports what its
//! marks say, and its rendering is kept as a snapshot.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use cellc::diagnostics::{Code, Severity, render_plain};
use cellc_tests::{
    actual_sites, cell_files, code_of_fixture, compile_file, description, fixtures,
    loaded_disk_files, marks,
};

/// Exit code of `cellc check` on one file, run in-process.
fn exit_code(path: &Path) -> i32 {
    let mut out = Vec::new();
    let mut err = codespan_reporting::term::termcolor::NoColor::new(Vec::new());
    cellc_cli::run(
        ["cellc".into(), "check".into(), path.as_os_str().to_owned()],
        &mut out,
        &mut err,
    )
}

/// Compare a file's diagnostics with its `<- CODE` marks (and those of its imports).
fn compare_marks(path: &Path) -> Result<(), String> {
    let (sources, checked) = compile_file(path);
    let actual = actual_sites(&sources, &checked.diagnostics);
    let expected = marks(&loaded_disk_files(&sources));
    if actual == expected {
        return Ok(());
    }
    let fmt = |m: &BTreeMap<(String, usize, String), usize>| {
        m.iter()
            .map(|((f, l, c), n)| format!("  {c} at {f}:{l} x{n}"))
            .collect::<Vec<_>>()
            .join("\n")
    };
    Err(format!(
        "{}: the diagnostics differ from the marks\nexpected:\n{}\nfound:\n{}\nrendered:\n{}",
        path.display(),
        fmt(&expected),
        fmt(&actual),
        render_plain(&sources, &checked.diagnostics)
    ))
}

fn ok_files() -> Vec<PathBuf> {
    cell_files(&fixtures().join("ok"))
}

fn err_files() -> Vec<PathBuf> {
    cell_files(&fixtures().join("err"))
}

#[test]
fn there_are_enough_fixtures() {
    assert!(ok_files().len() >= 12, "at least a dozen valid fixtures");
    assert!(err_files().len() >= 40, "error fixtures are missing");
}

#[test]
fn valid_fixtures_check_clean() {
    let mut problems = Vec::new();
    let mut files = ok_files();
    files.extend(cell_files(&fixtures().join("ok/lib")));
    for path in &files {
        // Warnings are allowed only where the file marks them.
        if let Err(e) = compare_marks(path) {
            problems.push(e);
        }
        let (_, checked) = compile_file(path);
        let is_library = std::fs::read_to_string(path)
            .unwrap()
            .lines()
            .all(|l| !l.trim_start().starts_with("cell "));
        if checked.cell.is_none() && !is_library {
            problems.push(format!("{}: no checked cell", path.display()));
        }
        if exit_code(path) != 0 {
            problems.push(format!("{}: `cellc check` does not exit 0", path.display()));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n\n"));
}

#[test]
fn examples_check_clean() {
    let dir = Path::new("../examples");
    let files = cell_files(dir);
    assert!(!files.is_empty(), "no examples found");
    for path in &files {
        // The front end (`cellc check`) reports nothing at all...
        let (sources, checked) = cellc_tests::check_file(path);
        assert!(
            checked.diagnostics.is_empty(),
            "{}:\n{}",
            path.display(),
            render_plain(&sources, &checked.diagnostics)
        );
        assert!(checked.cell.is_some(), "{}", path.display());
        assert_eq!(exit_code(path), 0, "{}", path.display());
        // ...and the geometry stage finds no error (its warnings are the examples').
        let (sources, compiled) = compile_file(path);
        assert!(
            !cellc::diagnostics::has_errors(&compiled.diagnostics),
            "{}:\n{}",
            path.display(),
            render_plain(&sources, &compiled.diagnostics)
        );
    }
}

/// The lines of LANGUAGE.md's abridged example (its own heading comment aside): the
/// completed fixture must contain all of them, in this order.
const LANGUAGE_EXAMPLE: &str = r#"import std.robots;
cell underbody {
  tick = 100 ms;          // time resolution of both back ends (default 100 ms)
  clearance = 50 mm;      // minimum distance between two arms (default 20 mm)
  robot R00 : spot_welder {
    base  = (-2.0, -1.0, 0.0) m;
    home  = (-1.4, -0.7, 1.2) m;
    reach = {t0, t1, t2, t3, t4, t9, t10, t11};
    interrupt = 1.25 %;
    repair = 8 s;
  }
  robot R01 : spot_welder {
    base = (2.0, -1.0, 0.0) m;
    home = (1.4, -0.7, 1.2) m;
    // no reach set: derived from reach_radius (from the kind) and task positions
  }
  task t0 at (0.3, -0.6, 0.9) m { duration = 1.5 s; }
  task t1 at (0.1, -0.2, 0.9) m { duration = 1.2 s; after = {t2, t7}; }
  task t2 at (-0.2, 0.1, 0.9) m;              // duration from the robot kind's default
  obstacle positioner { center = (0.0, 0.0, 0.3) m; size = (3.0, 1.2, 0.6) m; }
  conflict R00.t11 <-> R02.t0;                // declared, beside those derived from geometry
  move R00 home <-> t0 = 1.8 s;               // overrides the derived move time
  property completes = P >= 0.98 [ F cycle_completed ];
  property safe      = P >= 1 [ G !collision ];
  property repaired  = P >= 1 [ G F !interrupted(R00) ];
  property cycle     = R =? [ F cycle_completed ];
}"#;

#[test]
fn language_example_completed() {
    let path = fixtures().join("ok/language_example.cell");
    let text = std::fs::read_to_string(&path).unwrap();
    // Every line of the abridged example, in order (the fixture is in `cellc fmt`'s
    // layout, so the spaces between tokens may differ).
    let words = |l: &str| l.split_whitespace().collect::<Vec<_>>().join(" ");
    let mut lines = text.lines();
    for want in LANGUAGE_EXAMPLE.lines() {
        assert!(
            lines.any(|l| words(l) == words(want)),
            "the fixture lacks (or reorders) the example's line {want:?}"
        );
    }
    // Clean but for the warnings its marks name.
    compare_marks(&path).unwrap();
    let (_, checked) = compile_file(&path);
    assert!(checked.layout.is_some(), "the geometry is derived");
    let cell = checked.cell.expect("a checked cell");
    assert_eq!(cell.name, "underbody");
    let robots: Vec<&str> = cell.robots.iter().map(|r| r.name.as_str()).collect();
    assert_eq!(robots, ["R00", "R01", "R02", "R03"]);
    let tasks: Vec<String> = cell.tasks.iter().map(|t| t.name.clone()).collect();
    let want: Vec<String> = (0..12).map(|i| format!("t{i}")).collect();
    assert_eq!(tasks, want);
    assert_eq!(cell.properties.len(), 4);
    assert_eq!(cell.conflicts.len(), 1);
    // `<->` gives both directions.
    assert_eq!(cell.moves.len(), 2);
    assert!((cell.clearance_m - 0.05).abs() < 1e-12);
    // R01's reach is derived from the spot welder's reach radius: only tasks within it.
    let r01 = &cell.robots[1];
    assert_eq!(r01.reach_source, cellc::model::ReachSource::Radius);
    assert!(!r01.reach.is_empty());
    let radius = r01.reach_radius_m.expect("the kind's reach radius");
    let base = r01.base.unwrap();
    for (t, task) in cell.tasks.iter().enumerate() {
        let p = task.pos.unwrap();
        let d =
            ((p[0] - base[0]).powi(2) + (p[1] - base[1]).powi(2) + (p[2] - base[2]).powi(2)).sqrt();
        assert_eq!(r01.reaches(t), d <= radius, "R01 and {}", task.name);
    }
    // t2 takes the kind's default duration (1.5 s = 15 ticks) for every robot reaching it.
    let t2 = &cell.tasks[2];
    for (r, d) in t2.duration_ticks.iter().enumerate() {
        assert_eq!(d.is_some(), cell.robots[r].reaches(2));
        if let Some(d) = d {
            assert_eq!(*d, 15);
        }
    }
}

#[test]
fn error_fixtures() {
    let mut problems = Vec::new();
    for path in err_files() {
        let name = path.file_stem().unwrap().to_str().unwrap().to_string();
        let Some(code) = code_of_fixture(&path) else {
            problems.push(format!("{name}: the file name does not start with a code"));
            continue;
        };
        let (sources, checked) = compile_file(&path);
        let diags = &checked.diagnostics;
        if !diags.iter().any(|d| d.code == code) {
            problems.push(format!(
                "{name}: no {} among the diagnostics",
                code.as_str()
            ));
        }
        let text = std::fs::read_to_string(&path).unwrap();
        // The geometry engineer's fixtures carry no marks; every other one must (in
        // itself or in a file it imports).
        if !marks(&loaded_disk_files(&sources)).is_empty() {
            if let Err(e) = compare_marks(&path) {
                problems.push(e);
            }
        } else if !GEOMETRY.contains(&code) {
            problems.push(format!("{name}: no `<- CODE` marks"));
        }
        let want_exit = match code.severity() {
            Severity::Error => 1,
            Severity::Warning => 0,
        };
        if code.severity() == Severity::Warning && diags.iter().any(|d| d.is_error()) {
            problems.push(format!("{name}: a warning fixture has errors"));
        }
        // `cellc check` runs the language checks and geometry (pipeline::compile).
        let got_exit = exit_code(&path);
        if got_exit != want_exit {
            problems.push(format!("{name}: exit code {got_exit}, not {want_exit}"));
        }
        let rendered = render_plain(&sources, diags);
        insta::with_settings!({ description => description(&text), omit_expression => true }, {
            insta::assert_snapshot!(name.as_str(), rendered);
        });
    }
    assert!(problems.is_empty(), "{}", problems.join("\n\n"));
}

/// Codes whose fixtures the geometry stage adds; until it does, their absence is allowed.
const GEOMETRY: &[Code] = &[
    Code::E0501,
    Code::E0502,
    Code::E0503,
    Code::W0504,
    Code::W0505,
];

/// Codes that no source file can raise: the back ends' (E07… and W07…: lowering to PRISM), which
/// `cellc check` never reports, and E0006, a file that cannot be read (tested in
/// `edges.rs`). Named by text so that this test does not depend on when they were added.
const LATER_STAGES: &[&str] = &["E0701", "W0702", "W0703", "E0006"];

#[test]
fn every_code_has_a_fixture() {
    let have: Vec<Code> = err_files()
        .iter()
        .filter_map(|p| code_of_fixture(p))
        .collect();
    let mut missing = Vec::new();
    for &code in Code::ALL {
        if code.is_reserved() || have.contains(&code) {
            continue;
        }
        // The geometry codes are skipped only while no fixture of theirs exists at all;
        // once the geometry engineer adds one, the check above covers them.
        if GEOMETRY.contains(&code) || LATER_STAGES.contains(&code.as_str().as_str()) {
            continue;
        }
        missing.push(code.as_str());
    }
    assert!(missing.is_empty(), "no fixture for {missing:?}");
    // A reserved code is never emitted, so it must not have a fixture either.
    assert!(!have.iter().any(|c| c.is_reserved()));
}
