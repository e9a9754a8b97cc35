//! Snapshots of the emitted PRISM: small examples whole, the underbody cell as a
//! summary plus one robot module and one task module. The text must be deterministic.

use cellc::lower::prism::{self, ModelType, PrismOptions, PrismOutput};
use cellc::pipeline;
use cellc::source::Sources;
use cellc_tests::root;

fn emit_file(rel: &str, model: ModelType) -> PrismOutput {
    let text = std::fs::read_to_string(root().join(rel)).unwrap();
    let mut sources = Sources::new();
    let compiled = pipeline::compile_text(&mut sources, rel, &text);
    let (Some(cell), Some(layout)) = (&compiled.cell, &compiled.layout) else {
        panic!("{rel} does not compile");
    };
    let spec = cellc::lower::automaton::spec(cell, layout);
    let opts = PrismOptions {
        model,
        shield: true,
        source_name: rel.to_string(),
        ..PrismOptions::default()
    };
    prism::emit(&spec, cell, &sources, &opts).expect("emits")
}

/// The text between a line starting with `start` and the next line equal to `end`.
fn section<'a>(text: &'a str, start: &str, end: &str) -> &'a str {
    let i = text.find(start).unwrap_or_else(|| panic!("no {start}"));
    let j = text[i..].find(end).map(|j| i + j + end.len()).unwrap();
    &text[i..j]
}

#[test]
fn small_glue_whole() {
    let out = emit_file("examples/small_glue.cell", ModelType::Mdp);
    insta::assert_snapshot!("small_glue_mdp.prism", out.model);
    insta::assert_snapshot!("small_glue_mdp.props", out.props);
    let dtmc = emit_file("examples/small_glue.cell", ModelType::Dtmc);
    insta::assert_snapshot!("small_glue_dtmc.props", dtmc.props);
    // Only the model type line differs between mdp and dtmc.
    let diff: Vec<(&str, &str)> = out
        .model
        .lines()
        .zip(dtmc.model.lines())
        .filter(|(a, b)| a != b)
        .collect();
    assert_eq!(diff, vec![("mdp", "dtmc")]);
}

#[test]
fn fixture_station_whole() {
    let out = emit_file("examples/fixture_station.cell", ModelType::Mdp);
    insta::assert_snapshot!("fixture_station_mdp.prism", out.model);
    insta::assert_snapshot!("fixture_station_mdp.props", out.props);
}

#[test]
fn underbody_summary() {
    let out = emit_file("examples/underbody.cell", ModelType::Mdp);
    let m = &out.model;
    let count = |prefix: &str| {
        m.lines()
            .filter(|l| l.trim_start().starts_with(prefix))
            .count()
    };
    let summary = format!(
        "bytes: {}\nlines: {}\nmodules: {}\nconstants: {}\nformulas: {}\nlabels: {}\nassign/home/recover commands: {}\nadvance commands: {}\n",
        m.len(),
        m.lines().count(),
        count("module "),
        count("const "),
        count("formula "),
        count("label "),
        m.lines()
            .filter(|l| l.trim_start().starts_with("[R"))
            .count(),
        count("[advance]"),
    );
    insta::assert_snapshot!("underbody_summary", summary);
    insta::assert_snapshot!(
        "underbody_robot_R00",
        section(m, "// Robot R00 : spot_welder", "endmodule")
    );
    insta::assert_snapshot!("underbody_task_t1", section(m, "// Task t1 ", "endmodule"));
    insta::assert_snapshot!("underbody_mdp.props", out.props);
}

#[test]
fn output_is_deterministic() {
    for rel in [
        "examples/underbody.cell",
        "examples/small_glue.cell",
        "examples/fixture_station.cell",
    ] {
        let a = emit_file(rel, ModelType::Mdp);
        let b = emit_file(rel, ModelType::Mdp);
        assert_eq!(a, b, "{rel}: two runs differ");
    }
}

#[test]
fn zero_duration_task_is_a_diagnostic() {
    let text =
        "cell z {\n  robot A { reach = {t}; move_time = 1 s; }\n  task t { duration = 0 s; }\n}\n";
    let mut sources = Sources::new();
    let compiled = pipeline::compile_text(&mut sources, "z.cell", text);
    let (Some(cell), Some(layout)) = (&compiled.cell, &compiled.layout) else {
        panic!("compiles")
    };
    let spec = cellc::lower::automaton::spec(cell, layout);
    let err = prism::emit(&spec, cell, &sources, &PrismOptions::default()).unwrap_err();
    assert_eq!(err.len(), 1);
    assert_eq!(err[0].code, cellc::diagnostics::Code::E0701);
    let rendered = cellc::diagnostics::render_plain(&sources, &err);
    assert!(rendered.contains("z.cell:3:8"), "{rendered}");
}

/// `--cycles repeat`: the model keeps a `reset` after each completed cycle, and the
/// properties file translates every path formula to the first cycle; an expected time
/// until another state than `cycle_completed` has no such form and is left out with
/// W0703, never given a different meaning. The one-cycle model (the default) has no
/// `reset`, and only the time bound gets a warning (W0702).
#[test]
fn cyclic_model_translates_or_refuses_each_property() {
    use cellc::lower::prism::Cycles;
    let rel = "tests/fixtures/ok/properties.cell";
    let text = std::fs::read_to_string(root().join(rel)).unwrap();
    let mut sources = Sources::new();
    let compiled = pipeline::compile_text(&mut sources, rel, &text);
    let (Some(cell), Some(layout)) = (&compiled.cell, &compiled.layout) else {
        panic!("{rel} does not compile");
    };
    let spec = cellc::lower::automaton::spec(cell, layout);
    let emit = |cycles: Cycles| {
        let opts = PrismOptions {
            model: ModelType::Mdp,
            cycles,
            shield: true,
            source_name: rel.to_string(),
        };
        prism::emit(&spec, cell, &sources, &opts).expect("emits")
    };
    let one = emit(Cycles::One);
    assert!(!one.model.contains("[reset]"));
    assert!(one.model.contains("[cycle_end] cycle_completed -> true;"));
    let codes = |o: &PrismOutput| {
        let mut c: Vec<String> = o.warnings.iter().map(|d| d.code.as_str()).collect();
        c.sort();
        c
    };
    assert_eq!(codes(&one), ["W0702"], "f_bounded only");
    let repeat = emit(Cycles::Repeat);
    assert!(repeat.model.contains("[reset] cycle_completed -> true;"));
    assert!(!repeat.model.contains("[cycle_end]"));
    assert_eq!(codes(&repeat), ["W0702", "W0703"], "f_bounded, r_done");
    assert!(!repeat.props.contains("\"r_done_min\""), "left out");
    insta::assert_snapshot!("properties_repeat.props", repeat.props);
}

/// On the command line the time bound's W0702 is reported (and explained), and
/// `--quiet` leaves it out like every other warning.
#[test]
fn prism_command_reports_what_prism_cannot_check() {
    use codespan_reporting::term::termcolor::NoColor;
    let file = root().join("examples/small_glue.cell");
    let dir = std::env::temp_dir().join(format!("cellc-prism-w0702-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let model = dir.join("m.prism");
    let props = dir.join("m.props");
    let run = |quiet: bool| {
        let mut argv = vec!["cellc".to_string()];
        if quiet {
            argv.push("--quiet".into());
        }
        for a in [
            "prism",
            file.to_str().unwrap(),
            "-o",
            model.to_str().unwrap(),
            "--props",
            props.to_str().unwrap(),
        ] {
            argv.push(a.to_string());
        }
        let mut out = Vec::new();
        let mut err = NoColor::new(Vec::new());
        let code = cellc_cli::run(argv, &mut out, &mut err);
        (code, String::from_utf8_lossy(err.get_ref()).to_string())
    };
    let (code, err) = run(false);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("warning[W0702]"), "{err}");
    assert!(err.contains("`quick`"), "{err}");
    let (code, err) = run(true);
    assert_eq!(code, 0, "{err}");
    assert!(!err.contains("W0702"), "{err}");
    let text = std::fs::read_to_string(&props).unwrap();
    assert!(text.contains("// \"quick_min\": Pmin=? [ F{\"ticks\"}<=30 \"cycle_completed\" ];"));
    let _ = std::fs::remove_dir_all(&dir);
}
