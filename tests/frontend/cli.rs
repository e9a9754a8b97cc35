//! The command line, run in-process: exit codes, `--json`, `explain` and `gen`.

use std::path::Path;

use cellc::diagnostics::{Code, Severity};
use cellc::source::Sources;
use codespan_reporting::term::termcolor::NoColor;
use serde_json::Value;

/// Run `cellc ARGS…`: (exit code, stdout, stderr).
pub(crate) fn run(args: &[&str]) -> (i32, String, String) {
    let mut out = Vec::new();
    let mut err = NoColor::new(Vec::new());
    let argv = std::iter::once("cellc").chain(args.iter().copied());
    let code = cellc_cli::run(argv, &mut out, &mut err);
    (
        code,
        String::from_utf8(out).expect("stdout is UTF-8"),
        String::from_utf8(err.into_inner()).expect("stderr is UTF-8"),
    )
}

#[test]
fn exit_codes() {
    let (c, _, err) = run(&["check", "fixtures/ok/moves.cell"]);
    assert_eq!(c, 0, "{err}");
    assert!(err.contains("ok: fixtures/ok/moves.cell"), "{err}");
    // Warnings only: still 0.
    let (c, _, err) = run(&["check", "fixtures/err/W0302_empty_reach.cell"]);
    assert_eq!(c, 0, "{err}");
    assert!(err.contains("warning[W0302]"), "{err}");
    let (c, _, err) = run(&["check", "fixtures/err/E0102_unknown_task.cell"]);
    assert_eq!(c, 1);
    assert!(err.contains("error[E0102]"), "{err}");
    // One bad file among good ones fails the run, and every file is reported.
    let (c, _, err) = run(&[
        "check",
        "fixtures/ok/moves.cell",
        "fixtures/err/E0303_dependency_cycle.cell",
        "fixtures/ok/units.cell",
    ]);
    assert_eq!(c, 1);
    assert!(err.contains("ok: fixtures/ok/units.cell"), "{err}");
    // A missing file is an I/O problem, not a diagnostic.
    let (c, _, err) = run(&["check", "fixtures/does/not/exist.cell"]);
    assert_eq!(c, 2);
    assert!(err.contains("exist.cell"), "{err}");
    // Bad usage.
    for args in [
        &[][..],
        &["check"][..],
        &["frobnicate"][..],
        &["check", "--jsn", "x"][..],
    ] {
        let (c, _, _) = run(args);
        assert_eq!(c, 2, "cellc {args:?}");
    }
    let (c, out, _) = run(&["--help"]);
    assert_eq!(c, 0);
    assert!(out.contains("check"));
}

/// 1-based line and column of the first occurrence of `needle` on a line holding
/// `context`.
fn locate(text: &str, context: &str, needle: &str) -> (u64, u64) {
    for (i, line) in text.lines().enumerate() {
        if line.contains(context) {
            let col = line.find(needle).expect("needle on the line");
            return (i as u64 + 1, line[..col].chars().count() as u64 + 1);
        }
    }
    panic!("no line with {context:?}");
}

fn keys(v: &Value) -> Vec<&str> {
    let mut k: Vec<&str> = v
        .as_object()
        .expect("an object")
        .keys()
        .map(String::as_str)
        .collect();
    k.sort_unstable();
    k
}

#[test]
fn json_output() {
    let dup = "fixtures/err/E0108_duplicate_name.cell";
    let warn = "fixtures/err/W0302_empty_reach.cell";
    let (c, out, err) = run(&["check", "--json", dup, warn]);
    assert_eq!(c, 1);
    assert!(err.is_empty(), "--json writes nothing on stderr: {err}");
    let v: Value = serde_json::from_str(&out).expect("valid JSON");
    assert_eq!(keys(&v), ["diagnostics"]);
    let diags = v["diagnostics"].as_array().expect("an array");
    assert_eq!(diags.len(), 5 + 2);
    for d in diags {
        assert_eq!(
            keys(d),
            [
                "code", "column", "file", "labels", "line", "message", "severity"
            ]
        );
        let code = Code::parse(d["code"].as_str().unwrap()).expect("a known code");
        let sev = match code.severity() {
            Severity::Error => "error",
            Severity::Warning => "warning",
        };
        assert_eq!(d["severity"], sev);
        assert!(!d["message"].as_str().unwrap().is_empty());
        for l in d["labels"].as_array().unwrap() {
            assert_eq!(keys(l), ["column", "line", "message"]);
            assert!(l["line"].as_u64().unwrap() >= 1 && l["column"].as_u64().unwrap() >= 1);
        }
    }
    // The duplicate task: primary at the second `t`, secondary at the first.
    let text = std::fs::read_to_string(dup).unwrap();
    let task = diags
        .iter()
        .find(|d| d["message"].as_str().unwrap().contains("task `t`"))
        .expect("the duplicate task");
    assert_eq!(task["code"], "E0108");
    assert_eq!(task["file"], dup);
    let (line, col) = locate(&text, "task t; // <- E0108", "t;");
    assert_eq!(
        (
            task["line"].as_u64().unwrap(),
            task["column"].as_u64().unwrap()
        ),
        (line, col)
    );
    let labels = task["labels"].as_array().unwrap();
    assert_eq!(labels.len(), 2);
    assert_eq!(
        (
            labels[0]["line"].as_u64().unwrap(),
            labels[0]["column"].as_u64().unwrap()
        ),
        (line, col)
    );
    let first = text.lines().position(|l| l == "  task t;").unwrap() as u64 + 1;
    assert_eq!(labels[1]["line"].as_u64().unwrap(), first);
    assert_eq!(labels[1]["column"].as_u64().unwrap(), 8);
    assert!(labels[1]["message"].as_str().unwrap().contains("first"));
    // The warnings of the second file.
    let w: Vec<&Value> = diags.iter().filter(|d| d["file"] == warn).collect();
    assert_eq!(w.len(), 2);
    assert!(
        w.iter()
            .all(|d| d["severity"] == "warning" && d["code"] == "W0302")
    );
    let wtext = std::fs::read_to_string(warn).unwrap();
    assert_eq!(
        (
            w[0]["line"].as_u64().unwrap(),
            w[0]["column"].as_u64().unwrap()
        ),
        locate(&wtext, "robot Spare", "Spare")
    );
    // Columns count characters, not bytes.
    let (_, out, _) = run(&[
        "check",
        "--json",
        "fixtures/err/E0001_typographic_quote.cell",
    ]);
    let v: Value = serde_json::from_str(&out).unwrap();
    let last = v["diagnostics"].as_array().unwrap().last().unwrap().clone();
    let qtext = std::fs::read_to_string("fixtures/err/E0001_typographic_quote.cell").unwrap();
    assert_eq!(
        (
            last["line"].as_u64().unwrap(),
            last["column"].as_u64().unwrap()
        ),
        locate(&qtext, "robot Rb", "−")
    );
    // A clean file gives an empty list.
    let (c, out, _) = run(&["check", "--json", "fixtures/ok/units.cell"]);
    assert_eq!(c, 0);
    let v: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["diagnostics"].as_array().unwrap().len(), 0);
}

#[test]
fn explain_every_code() {
    for &code in Code::ALL {
        let (c, out, _) = run(&["explain", &code.as_str()]);
        assert_eq!(c, 0, "{code:?}");
        let (title, text) = code.explain();
        assert!(
            out.starts_with(&format!("{}: {title}", code.as_str())),
            "{out}"
        );
        // A paragraph: several sentences of prose, wrapped.
        assert!(
            text.len() > 60 && (text.ends_with('.') || text.ends_with(".)")),
            "{code:?}"
        );
        let body: String = out.lines().skip(2).collect::<Vec<_>>().join(" ");
        assert_eq!(
            body.split_whitespace().collect::<Vec<_>>(),
            text.split_whitespace().collect::<Vec<_>>()
        );
        assert!(
            out.lines()
                .all(|l| l.chars().count() <= 80 || !l.contains(' '))
        );
        // Lower case works too.
        let (c, out2, _) = run(&["explain", &code.as_str().to_lowercase()]);
        assert_eq!((c, &out2), (0, &out));
    }
    let (c, _, err) = run(&["explain", "E9999"]);
    assert_eq!(c, 2);
    assert!(err.contains("E9999"), "{err}");
    let (c, _, err) = run(&["explain", "E0330"]);
    assert_eq!(c, 2);
    assert!(err.contains("did you mean"), "{err}");
    let (c, out, _) = run(&["explain", "all"]);
    assert_eq!(c, 0);
    assert_eq!(out.lines().count(), Code::ALL.len());
}

fn generate(robots: usize, tasks: usize, seed: u64) -> String {
    let (c, out, err) = run(&[
        "gen",
        "--robots",
        &robots.to_string(),
        "--tasks",
        &tasks.to_string(),
        "--seed",
        &seed.to_string(),
    ]);
    assert_eq!(c, 0, "{err}");
    out
}

#[test]
fn generated_cells_check_clean_and_are_deterministic() {
    for (robots, tasks) in [(2, 8), (4, 12), (10, 40), (20, 200)] {
        let seeds: &[u64] = if tasks >= 200 { &[1, 2] } else { &[1, 2, 7] };
        let mut texts = Vec::new();
        for &seed in seeds {
            let text = generate(robots, tasks, seed);
            assert_eq!(
                text,
                generate(robots, tasks, seed),
                "seed {seed} is not deterministic"
            );
            let mut sources = Sources::new();
            // What `cellc check` checks: the front end.
            let checked = cellc::check::check_text(&mut sources, "gen.cell", &text);
            assert!(
                checked.diagnostics.is_empty(),
                "gen {robots} {tasks} {seed}:\n{}",
                cellc::diagnostics::render_plain(&sources, &checked.diagnostics)
            );
            // The geometry stage too, where it is quick enough for a debug build.
            if tasks <= 12 {
                let mut sources = Sources::new();
                let compiled = cellc::pipeline::compile_text(&mut sources, "gen.cell", &text);
                assert!(
                    !cellc::diagnostics::has_errors(&compiled.diagnostics),
                    "gen {robots} {tasks} {seed}:\n{}",
                    cellc::diagnostics::render_plain(&sources, &compiled.diagnostics)
                );
            }
            let cell = checked.cell.expect("a cell");
            assert_eq!((cell.robots.len(), cell.tasks.len()), (robots, tasks));
            assert!(
                !texts.contains(&text),
                "seed {seed} repeats another seed's cell"
            );
            texts.push(text);
        }
    }
    // Out of range options are usage errors.
    for args in [["--robots", "0"], ["--tasks", "0"], ["--interrupt", "2"]] {
        let (c, _, _) = run(&["gen", args[0], args[1]]);
        assert_eq!(c, 2, "{args:?}");
    }
    assert!(Path::new("fixtures").is_dir());
}

/// The README's first command runs on the flagship example, which prints warnings:
/// each of their codes is explained before the reader meets the table, with the way
/// to read more (`cellc explain CODE`).
#[test]
fn the_readme_explains_the_warnings_of_its_first_command() {
    let readme = std::fs::read_to_string("../README.md").expect("the README");
    let first = &readme[..readme.find("## A short tour").expect("the tour's heading")];
    let (code, out, err) = run(&["check", "--json", "../examples/underbody.cell"]);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    let mut codes: Vec<String> = v["diagnostics"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|d| d["code"].as_str().map(str::to_string))
        .collect();
    codes.dedup();
    for c in &codes {
        assert!(
            first.contains(&format!("warning[{c}]"))
                && first.contains(&format!("cellc explain {c}")),
            "the README's first section does not explain {c}, which its first command prints"
        );
    }
}
