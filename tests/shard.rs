//! Sharded verification: `cellc verify --paths A..B --json` parts merged by `cellc
//! merge` give exactly the report of the unsharded `cellc verify --json` (all but the
//! measured seconds), for every method; and the merge refuses what does not fit.

use std::path::{Path, PathBuf};

use codespan_reporting::term::termcolor::NoColor;
use serde_json::Value;

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .join("examples")
        .join(format!("{name}.cell"))
}

fn cellc(args: &[&str]) -> (i32, String, String) {
    let mut out = Vec::new();
    let mut err = NoColor::new(Vec::new());
    let argv = std::iter::once("cellc").chain(args.iter().copied());
    let code = cellc_cli::run(argv, &mut out, &mut err);
    (
        code,
        String::from_utf8(out).unwrap(),
        String::from_utf8(err.into_inner()).unwrap(),
    )
}

/// The report without its measured times.
fn strip_seconds(mut v: Value) -> Value {
    for p in v["properties"].as_array_mut().unwrap() {
        let secs = p.as_object_mut().unwrap().remove("seconds");
        assert!(secs.is_some_and(|s| s.is_number()));
    }
    v
}

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cellc-shard-{}-{tag}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Write the parts of `ranges` and merge them; (exit code, stdout, stderr).
fn sharded(file: &Path, opts: &[&str], ranges: &[&str], tag: &str) -> (i32, String, String) {
    let dir = temp_dir(tag);
    let mut files = Vec::new();
    for (i, r) in ranges.iter().enumerate() {
        let mut args = vec!["verify", file.to_str().unwrap(), "--json", "--paths", r];
        args.extend_from_slice(opts);
        let (code, out, err) = cellc(&args);
        assert_eq!(code, 0, "{err}");
        let part: Value = serde_json::from_str(&out).unwrap();
        assert_eq!(part["format"], "cellc-verify-part/1");
        let f = dir.join(format!("part{i}.json"));
        std::fs::write(&f, out).unwrap();
        files.push(f.display().to_string());
    }
    let mut args = vec!["merge", "--json"];
    args.extend(files.iter().map(String::as_str));
    let r = cellc(&args);
    let _ = std::fs::remove_dir_all(&dir);
    r
}

#[test]
fn merged_shards_equal_the_unsharded_run_for_every_method() {
    let cases: &[(&str, &[&str])] = &[
        ("small_glue", &["--seed", "3", "--width", "0.05"]),
        (
            "small_glue",
            &[
                "--seed", "5", "--width", "0.05", "--method", "ci", "--check",
            ],
        ),
        (
            "fixture_station",
            &["--seed", "1", "--width", "0.05", "--method", "apmc"],
        ),
        ("underbody", &["--seed", "2", "--width", "0.05", "--check"]),
    ];
    for (k, (name, opts)) in cases.iter().enumerate() {
        let file = example(name);
        let mut args = vec!["verify", file.to_str().unwrap(), "--json"];
        args.extend_from_slice(opts);
        let (code, out, err) = cellc(&args);
        let whole = strip_seconds(serde_json::from_str(&out).unwrap());
        // Uneven shards, given out of order; the last reaches past every stop (the
        // SPRTs stop before path 500, the estimates need 1060 paths at width 0.05).
        let (mcode, mout, merr) = sharded(
            &file,
            opts,
            &["700..1500", "0..313", "313..700"],
            &format!("m{k}"),
        );
        assert_eq!(mcode, code, "{name} {opts:?}: {merr} / {err}");
        let merged = strip_seconds(serde_json::from_str(&mout).unwrap());
        assert_eq!(merged, whole, "{name} {opts:?}");
        assert!(
            whole["properties"]
                .as_array()
                .unwrap()
                .iter()
                .all(|p| p["iterations"].as_u64().unwrap() > 0)
        );
    }
}

#[test]
fn the_merge_refuses_gaps_overlaps_and_mixed_options_and_asks_for_more_sprt_paths() {
    let file = example("small_glue");
    let opts: &[&str] = &["--width", "0.05"];
    let (code, _, err) = sharded(&file, opts, &["0..300", "400..1500"], "gap");
    assert_eq!(code, 1);
    assert!(err.contains("paths 300..400 are in no part"), "{err}");
    let (code, _, err) = sharded(&file, opts, &["0..300", "200..1500"], "overlap");
    assert_eq!(code, 1);
    assert!(err.contains("in two parts"), "{err}");
    // The SPRT of `safe` (P >= 1) needs 458 paths: 100 are not enough, and the merge
    // says which to run next (exit code 3: incomplete, not wrong).
    let (code, out, err) = sharded(&file, &["--width", "0.5"], &["0..50", "50..100"], "short");
    assert_eq!(code, 3, "{err}");
    assert!(
        err.contains("the SPRT has not decided on paths 0..100"),
        "{err}"
    );
    assert!(err.contains("--paths 100.."), "{err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["complete"], false);
    assert_eq!(v["next_paths"][0], 100);
    // Parts with different seeds.
    let dir = temp_dir("seeds");
    let mut files = Vec::new();
    for (i, (r, seed)) in [("0..300", "1"), ("300..1500", "2")].iter().enumerate() {
        let (_, out, _) = cellc(&[
            "verify",
            file.to_str().unwrap(),
            "--json",
            "--paths",
            r,
            "--seed",
            seed,
        ]);
        let f = dir.join(format!("p{i}.json"));
        std::fs::write(&f, out).unwrap();
        files.push(f.display().to_string());
    }
    let (code, _, err) = cellc(&["merge", &files[0], &files[1]]);
    assert_eq!(code, 1);
    assert!(err.contains("different options"), "{err}");
    std::fs::write(dir.join("bad.json"), "{}").unwrap();
    let bad = dir.join("bad.json").display().to_string();
    let (code, _, err) = cellc(&["merge", &bad]);
    assert_eq!(code, 2);
    assert!(err.contains("is not a part"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
    // `--paths` wants a non-empty range and `--json`.
    let f = file.to_str().unwrap();
    assert_eq!(cellc(&["verify", f, "--json", "--paths", "5..5"]).0, 2);
    assert_eq!(cellc(&["verify", f, "--paths", "0..5"]).0, 2);
}

/// The workflow of docs/SHARDING.md and of the README's tour, as written: a first part
/// of 5000 paths, a merge that says which paths to run next (here the estimate of
/// `cycle` needs 26,492), that part, and a merge that gives the unsharded report.
#[test]
fn a_merge_says_which_paths_to_run_next_and_then_gives_the_unsharded_report() {
    let file = example("underbody");
    let f = file.to_str().unwrap();
    let dir = temp_dir("next");
    let part = |range: &str, name: &str| {
        let (code, out, err) = cellc(&["verify", f, "--json", "--paths", range, "-q"]);
        assert_eq!(code, 0, "{err}");
        let p = dir.join(name);
        std::fs::write(&p, out).unwrap();
        p.display().to_string()
    };
    let p0 = part("0..5000", "part0.json");
    let (code, out, err) = cellc(&["merge", "--json", &p0]);
    assert_eq!(code, 3, "incomplete: {err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    let (from, to) = (
        v["next_paths"][0].as_u64().unwrap(),
        v["next_paths"][1].as_u64().unwrap(),
    );
    assert_eq!(from, 5000);
    assert!(err.contains(&format!("--paths {from}..{to}")), "{err}");
    assert!(err.contains("paths 5000..26492 are in no part"), "{err}");
    let p1 = part(&format!("{from}..{to}"), "part1.json");
    let (code, out, err) = cellc(&["merge", "--json", &p0, &p1]);
    let (wcode, wout, werr) = cellc(&["verify", f, "--json", "-q"]);
    assert_eq!(code, wcode, "{err} / {werr}");
    let merged = strip_seconds(serde_json::from_str(&out).unwrap());
    let whole = strip_seconds(serde_json::from_str(&wout).unwrap());
    assert_eq!(merged, whole);
    let _ = std::fs::remove_dir_all(&dir);
}
