//! `cellc learn` on journals that `cellc serve --journal` writes while `cellc twin`
//! plays the cell with known true parameters (both real processes over TCP on
//! 127.0.0.1): the true values lie inside the learned intervals, `--write` gives a cell
//! that checks clean with the learned values and nothing else changed, and bad
//! journals get errors naming the file and the line.

use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use serde_json::Value;

const CELLC: &str = env!("CARGO_BIN_EXE_cellc-e2e");

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../examples")
        .join(name)
}

/// A scratch folder of this test binary.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cellc-learn-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `cellc ARGS` as a process: (exit code, stdout, stderr).
fn cellc(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(CELLC).args(args).output().expect("run cellc");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Run `cellc serve CELL --journal JOURNAL --seed SEED` against `cellc twin CELL
/// --seed SEED --cycles CYCLES TWIN_ARGS…` at high speed; the twin's summary (it must
/// report no violation). The journal then holds the whole run.
fn play(cell: &Path, journal: &Path, seed: u64, cycles: u64, twin_args: &[&str]) -> Value {
    play_with(cell, journal, seed, cycles, &[], twin_args).0
}

/// [`play`] with more arguments for `cellc serve`, and an observer connected before
/// the twin; also the executor's log and the lines the observer received.
fn play_with(
    cell: &Path,
    journal: &Path,
    seed: u64,
    cycles: u64,
    serve_args: &[&str],
    twin_args: &[&str],
) -> (Value, Vec<String>, Vec<String>) {
    let _ = std::fs::remove_file(journal);
    let seed = seed.to_string();
    let mut serve = Command::new(CELLC)
        .arg("serve")
        .arg(cell)
        .args(["--listen", "127.0.0.1:0", "--seed", &seed, "--journal"])
        .arg(journal)
        .args(serve_args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start cellc serve");
    let mut rd = BufReader::new(serve.stderr.take().unwrap());
    let serve = Killed(serve);
    let addr = loop {
        let mut line = String::new();
        assert!(
            rd.read_line(&mut line).unwrap_or(0) > 0,
            "cellc serve ended before listening"
        );
        if let Some(a) = line.trim().strip_prefix("serve: listening on ") {
            break a.to_string();
        }
    };
    let log = std::thread::spawn(move || rd.lines().map_while(Result::ok).collect::<Vec<_>>());
    let mut obs = TcpStream::connect(&addr).expect("connect an observer");
    obs.write_all(b"{\"type\":\"hello\",\"protocol\":1,\"role\":\"observer\"}\n")
        .unwrap();
    let obs_rd = BufReader::new(obs.try_clone().unwrap());
    let seen = std::thread::spawn(move || obs_rd.lines().map_while(Result::ok).collect::<Vec<_>>());
    let cycles = cycles.to_string();
    let out = Command::new(CELLC)
        .arg("twin")
        .arg(cell)
        .args([
            "--connect",
            &addr,
            "--json",
            "--speed",
            "50000",
            "--seed",
            &seed,
        ])
        .args(["--cycles", &cycles])
        .args(twin_args)
        .output()
        .expect("run cellc twin");
    drop(serve);
    let _ = obs.shutdown(std::net::Shutdown::Both);
    let log = log.join().unwrap();
    let seen = seen.join().unwrap();
    let s: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "twin summary is not JSON ({e}): {}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    assert_eq!(s["violations"], 0, "{s}");
    assert_eq!(out.status.code(), Some(0), "{s}");
    (s, log, seen)
}

/// The issue's mis-specified cell: the file says 1.25 % interruptions and 8 s repairs;
/// the twin interrupts 5 % of arrivals, repairs take 12 s, work takes 1.2 times the
/// model's time; ±20 % noise on every time.
const TRUTH: [&str; 10] = [
    "--interrupt",
    "0.05",
    "--repair",
    "12",
    "--work-factor",
    "1.2",
    "--move-factor",
    "1.0",
    "--noise",
    "0.2",
];
const TRUE_INTERRUPT: f64 = 0.05;
const TRUE_REPAIR: f64 = 12.0;
const TRUE_WORK: f64 = 1.2;

fn learn_json(cell: &Path, journals: &[&Path]) -> Value {
    let mut args = vec![
        "learn".to_string(),
        cell.display().to_string(),
        "--json".into(),
    ];
    args.extend(journals.iter().map(|j| j.display().to_string()));
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let (code, out, err) = cellc(&args);
    assert_eq!(code, 0, "{err}");
    serde_json::from_str(&out).unwrap()
}

fn show_json(cell: &Path) -> Value {
    let (code, out, err) = cellc(&["show", "--json", &cell.display().to_string()]);
    assert_eq!(code, 0, "{err}");
    serde_json::from_str(&out).unwrap()
}

/// The true value of a learned parameter: the declared one times the truth's factor
/// (moves and durations), or the truth's own value.
fn true_value(p: &Value) -> f64 {
    let declared = p["declared"].as_f64().unwrap();
    match p["kind"].as_str().unwrap() {
        "interrupt" => TRUE_INTERRUPT,
        "repair" => TRUE_REPAIR,
        "duration" => declared * TRUE_WORK,
        "move" => declared,
        k => panic!("kind {k}"),
    }
}

/// Per kind: (intervals holding the true value, intervals); and those that miss it.
fn coverage(learned: &Value) -> (Vec<(String, usize, usize)>, Vec<String>) {
    let mut per: Vec<(String, usize, usize)> = Vec::new();
    let mut outside = Vec::new();
    for p in learned["parameters"].as_array().unwrap() {
        let (Some(low), Some(high)) = (p["low"].as_f64(), p["high"].as_f64()) else {
            continue;
        };
        let kind = p["kind"].as_str().unwrap().to_string();
        let v = true_value(p);
        // A millionth of tolerance: times are sums of floating-point seconds.
        let inside = low - 1e-6 <= v && v <= high + 1e-6;
        if !inside {
            outside.push(format!("{p} (true {v})"));
        }
        match per.iter_mut().find(|k| k.0 == kind) {
            Some(k) => {
                k.1 += usize::from(inside);
                k.2 += 1;
            }
            None => per.push((kind, usize::from(inside), 1)),
        }
    }
    (per, outside)
}

fn arrivals(learned: &Value) -> u64 {
    learned["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["kind"] == "interrupt")
        .map(|p| p["count"].as_u64().unwrap())
        .sum()
}

#[test]
fn true_values_lie_inside_the_learned_intervals_over_5000_arrivals() {
    let cell = example("underbody.cell");
    let dir = scratch("coverage");
    let journal = dir.join("run.journal");
    play(&cell, &journal, 3, 420, &TRUTH);
    let learned = learn_json(&cell, &[&journal]);
    let n = arrivals(&learned);
    assert!(n >= 5000, "{n} arrivals");
    let (per, outside) = coverage(&learned);
    eprintln!("{n} arrivals; coverage per kind (inside, of): {per:?}");
    let params = learned["parameters"].as_array().unwrap();
    // Every robot's interruption probability and repair time: the true value is inside
    // its interval, and the cell's value is flagged as wrong.
    for kind in ["interrupt", "repair"] {
        let of_kind: Vec<&Value> = params.iter().filter(|p| p["kind"] == kind).collect();
        assert_eq!(of_kind.len(), 4, "{kind}: one per robot");
        for p in of_kind {
            let v = true_value(p);
            assert!(
                p["low"].as_f64().unwrap() <= v && v <= p["high"].as_f64().unwrap(),
                "{p}, true {v}"
            );
            assert_eq!(p["flagged"], true, "the cell's value is wrong: {p}");
        }
    }
    // Durations and moves: dozens of intervals at 95 % each, so one may miss by
    // chance; at least 90 % of each kind hold the true value, and every duration's
    // declared value (a fifth too short) is flagged where there is an estimate.
    for (kind, inside, of) in &per {
        assert!(
            *inside as f64 >= 0.9 * *of as f64,
            "{kind}: {inside} of {of}; outside: {outside:#?}"
        );
    }
    let durations: Vec<&Value> = params
        .iter()
        .filter(|p| p["kind"] == "duration" && p["estimate"].is_number())
        .collect();
    assert!(durations.len() >= 20, "{}", durations.len());
    for p in durations {
        assert_eq!(p["flagged"], true, "{p}");
    }
    // The text report says the same, with the 95 % interval header.
    let (code, text, err) = cellc(&[
        "learn",
        &cell.display().to_string(),
        &journal.display().to_string(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        text.contains("95 % interval") && text.contains("interrupt R00"),
        "{text}"
    );
}

/// The coverage rate over many seeds: each kind's intervals hold the true value about
/// 95 % of the time.
#[test]
#[ignore = "slow: 30 runs of the twin; run with --ignored"]
fn coverage_rate_over_many_seeds_is_95_percent() {
    let cell = example("small_glue.cell");
    let dir = scratch("rate");
    let mut total: Vec<(String, usize, usize)> = Vec::new();
    for seed in 0..30 {
        let journal = dir.join(format!("run{seed}.journal"));
        play(&cell, &journal, 100 + seed, 200, &TRUTH);
        let (per, _) = coverage(&learn_json(&cell, &[&journal]));
        for (kind, inside, of) in per {
            match total.iter_mut().find(|k| k.0 == kind) {
                Some(k) => {
                    k.1 += inside;
                    k.2 += of;
                }
                None => total.push((kind, inside, of)),
            }
        }
    }
    eprintln!("coverage over 30 seeds (inside, of): {total:?}");
    for (kind, inside, of) in total {
        let rate = inside as f64 / of as f64;
        // 95 % within 4 standard deviations of a binomial rate over `of` intervals.
        let sd = (0.95 * 0.05 / of as f64).sqrt();
        assert!(
            (rate - 0.95).abs() < 4.0 * sd + 0.01,
            "{kind}: {inside} of {of} = {rate}"
        );
    }
}

/// `cellc learn CELL JOURNAL --write OUT`, which must succeed; its standard error.
fn write_learned(cell: &Path, journal: &Path, out: &Path) -> String {
    let (code, _, err) = cellc(&[
        "learn",
        &cell.display().to_string(),
        &journal.display().to_string(),
        "--write",
        &out.display().to_string(),
    ]);
    assert_eq!(code, 0, "{err}");
    err
}

/// The twin plays the cell as the file says, with ±20 % noise on every time: reading
/// some hundred intervals at 95 % flags a few by chance, and `--write` must change
/// none of them (the Holm–Bonferroni correction keeps the chance of writing any true
/// value at 5 %), and say which it left alone.
#[test]
fn write_changes_nothing_where_the_twin_plays_the_file() {
    let cell = example("underbody.cell");
    let dir = scratch("write-true");
    let journal = dir.join("run.journal");
    // Seed 2: nine intervals of 82 exclude the file's value by chance (the journal is
    // the same on every run: the twin's noise and the executor's choices are seeded).
    play(&cell, &journal, 2, 300, &["--noise", "0.2"]);
    let learned = learn_json(&cell, &[&journal]);
    let params = learned["parameters"].as_array().unwrap();
    let tested = params.iter().filter(|p| p["p_value"].is_number()).count();
    assert!(tested >= 30, "{tested} parameters tested");
    assert!(
        params.iter().all(|p| p["significant"] == false),
        "no value of the file is wrong, none may stand the correction: {:#?}",
        params
            .iter()
            .filter(|p| p["significant"] == true)
            .collect::<Vec<_>>()
    );
    let out = dir.join("learned.cell");
    let err = write_learned(&cell, &journal, &out);
    assert!(err.contains(": 0 values changed"), "{err}");
    let flagged = params.iter().filter(|p| p["flagged"] == true).count();
    assert!(flagged > 0, "some intervals miss the true value by chance");
    assert!(
        err.contains("not significant after the Holm–Bonferroni correction"),
        "{flagged} flagged by chance, and the note says why they were left: {err}"
    );
    let text = std::fs::read_to_string(&out).unwrap();
    let original = std::fs::read_to_string(&cell).unwrap();
    assert_eq!(text, original, "nothing changed");
}

#[test]
fn write_gives_a_clean_cell_with_the_learned_values_and_nothing_else_changed() {
    let cell = example("underbody.cell");
    let dir = scratch("write");
    let journal = dir.join("run.journal");
    play(&cell, &journal, 2, 150, &TRUTH);
    let learned = learn_json(&cell, &[&journal]);
    // Written next to the examples' folder layout: the import of the standard library
    // resolves the same way from anywhere.
    let out = dir.join("learned.cell");
    let err = write_learned(&cell, &journal, &out);
    let (code, _, check_err) = cellc(&["check", &out.display().to_string()]);
    assert_eq!(code, 0, "the written cell checks clean: {check_err}");
    assert!(!check_err.contains("error"), "{check_err}");
    let shown = show_json(&out);
    let old = show_json(&cell);
    let tick = shown["tick_s"].as_f64().unwrap();
    let ticks = |s: f64| (s / tick).round() as u64;
    let params = learned["parameters"].as_array().unwrap();
    // Every repair and duration that stands the correction for the number of
    // parameters tested is now its estimate rounded to ticks; every such interruption
    // probability is its estimate to a hundredth of a percent.
    let mut changed = 0;
    for p in params.iter().filter(|p| p["significant"] == true) {
        let robot = p["robot"].as_str().unwrap();
        let est = p["estimate"].as_f64().unwrap();
        let r = shown["robots"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["name"] == robot)
            .unwrap();
        match p["kind"].as_str().unwrap() {
            "interrupt" => {
                let v = r["interrupt"].as_f64().unwrap();
                assert!((v - est).abs() <= 0.00005 + 1e-12, "{p}: written {v}");
                changed += 1;
            }
            "repair" => {
                assert_eq!(r["repair_ticks"].as_u64().unwrap(), ticks(est), "{p}");
                changed += 1;
            }
            "duration" => {
                let task = p["task"].as_str().unwrap();
                let t = shown["tasks"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .find(|t| t["name"] == task)
                    .unwrap();
                let written = t["duration_ticks"][robot].as_u64().unwrap();
                // A task has one duration for all its robots: the rewrite writes their
                // estimates pooled by count, when each robot's interval (give or take
                // half a tick) holds it, and says why not otherwise.
                let of_task = params
                    .iter()
                    .filter(|q| q["kind"] == "duration" && q["task"] == task);
                let (sum, n) = of_task.fold((0.0, 0.0), |(s, n), q| match q["estimate"].as_f64() {
                    Some(e) => {
                        let c = q["count"].as_f64().unwrap();
                        (s + e * c, n + c)
                    }
                    None => (s, n),
                });
                if written == ticks(sum / n) {
                    changed += 1;
                } else {
                    assert!(
                        err.contains(&format!("duration of {task}:")),
                        "{p}: written {written} ticks, not {}; {err}",
                        ticks(sum / n)
                    );
                }
            }
            _ => {}
        }
    }
    assert!(changed >= 8 + 6, "{changed} values written; {err}");
    // Reach sets, tasks and conflicts are the cell's.
    assert_eq!(shown["conflict_counts"], old["conflict_counts"]);
    assert_eq!(shown["tasks"].as_array().unwrap().len(), 12);
    // The written file, layout and comments as they were except at the learned values
    // (each with its comment): read every line of this snapshot. The figures come from
    // a run with fixed seeds.
    let text = std::fs::read_to_string(&out).unwrap();
    let original = std::fs::read_to_string(&cell).unwrap();
    let kept: Vec<&str> = original.lines().filter(|l| text.contains(l)).collect();
    let changed_lines = original.lines().count() - kept.len();
    assert!(
        changed_lines > 0 && changed_lines <= 12 + 8,
        "{changed_lines}"
    );
    insta::assert_snapshot!("learned_underbody", text);
}

fn error_of(cell: &Path, journal: &Path) -> String {
    let (code, out, err) = cellc(&[
        "learn",
        &cell.display().to_string(),
        &journal.display().to_string(),
    ]);
    assert_eq!(code, 1, "{out}{err}");
    assert!(!err.contains("panicked"), "{err}");
    err
}

#[test]
fn bad_journals_get_errors_naming_the_file_and_the_line() {
    let cell = example("underbody.cell");
    let dir = scratch("bad");
    let journal = dir.join("run.journal");
    play(&cell, &journal, 3, 3, &[]);
    let good = std::fs::read_to_string(&journal).unwrap();
    let lines: Vec<&str> = good.lines().collect();
    let file = |name: &str, lines: &[String]| {
        let p = dir.join(name);
        std::fs::write(&p, lines.join("\n") + "\n").unwrap();
        p
    };
    let owned: Vec<String> = lines.iter().map(|l| l.to_string()).collect();

    // A journal of another cell.
    let err = error_of(&example("small_glue.cell"), &journal);
    assert!(
        err.contains("run.journal:1:") && err.contains("not `"),
        "{err}"
    );

    // A corrupt line in the middle.
    let mut corrupt = owned.clone();
    corrupt[5] = "{\"seq\":4,\"dir\":\"in\",\"msg\":{\"type\":".into();
    let p = file("corrupt.journal", &corrupt);
    let err = error_of(&cell, &p);
    assert!(
        err.contains("corrupt.journal") && err.contains("line 6"),
        "{err}"
    );

    // An event that makes no sense: the first `done` becomes a `repaired` of a robot
    // that is working, not under repair.
    let done = owned
        .iter()
        .position(|l| l.contains("\"type\":\"done\""))
        .unwrap();
    let mut nonsense = owned.clone();
    let mut record: Value = serde_json::from_str(&nonsense[done]).unwrap();
    let robot = record["msg"]["robot"].clone();
    let time = record["msg"]["time"].clone();
    record["msg"] = serde_json::json!({"type": "repaired", "robot": robot, "time": time});
    nonsense[done] = record.to_string();
    let p = file("nonsense.journal", &nonsense);
    let err = error_of(&cell, &p);
    assert!(
        err.contains(&format!("nonsense.journal:{}:", done + 1))
            && err.contains("makes no sense")
            && err.contains("repaired, but it is working"),
        "{err}"
    );

    // An unknown robot.
    let mut unknown = owned.clone();
    unknown[2] = unknown[2].replace("\"R0", "\"X0");
    let p = file("unknown.journal", &unknown);
    let err = error_of(&cell, &p);
    assert!(
        err.contains("unknown.journal:3:") && err.contains("unknown robot"),
        "{err}"
    );

    // Not a journal at all, and an empty file.
    let p = file("notes.journal", &["hello".to_string()]);
    assert!(error_of(&cell, &p).contains("notes.journal"));
    let p = dir.join("empty.journal");
    std::fs::write(&p, "").unwrap();
    assert!(error_of(&cell, &p).contains("empty.journal"));

    // A cut-off last line is ignored and said; the rest is read.
    let p = dir.join("cut.journal");
    std::fs::write(
        &p,
        good.clone() + "{\"seq\":999,\"dir\":\"in\",\"msg\":{\"ty",
    )
    .unwrap();
    let (code, out, err) = cellc(&[
        "learn",
        &cell.display().to_string(),
        &p.display().to_string(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("cut off"), "{err}");
    assert!(out.contains("cell underbody"), "{out}");
}

#[test]
fn too_few_observations_give_not_enough_data_with_the_count() {
    let cell = example("underbody.cell");
    let dir = scratch("few");
    let journal = dir.join("run.journal");
    play(&cell, &journal, 4, 1, &[]);
    let (code, out, err) = cellc(&[
        "learn",
        &cell.display().to_string(),
        &journal.display().to_string(),
    ]);
    assert_eq!(code, 0, "{err}");
    // One cycle: three or so arrivals per robot, not the 20 an interruption
    // probability needs.
    let line = out
        .lines()
        .find(|l| l.starts_with("interrupt R00"))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(line.contains("not enough data"), "{line}");
    let learned = learn_json(&cell, &[&journal]);
    let p = learned["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["kind"] == "interrupt" && p["robot"] == "R00")
        .unwrap()
        .clone();
    let count = p["count"].as_u64().unwrap();
    assert!(count > 0 && count < 20, "{p}");
    assert!(line.contains(&format!("{count} of the 20")), "{line}");
    assert!(p["estimate"].is_null() && p["low"].is_null(), "{p}");
    assert_eq!(p["flagged"], false);
}

#[test]
fn serve_learn_detects_a_rise_of_the_interruption_rate_and_replans() {
    // R00 is interrupted at 1 % for its first 400 arrivals, then at 10 %; the others
    // stay at 1 % throughout (the file says 1.25 %).
    let cell = example("underbody.cell");
    let dir = scratch("change");
    let journal = dir.join("run.journal");
    let (_, log, seen) = play_with(
        &cell,
        &journal,
        5,
        300,
        &["--learn"],
        &[
            "--interrupt",
            "0.01",
            "--interrupt-change",
            "400:0.10:R00",
            "--noise",
            "0.2",
        ],
    );
    let changes: Vec<&String> = log
        .iter()
        .filter(|l| l.contains("learn: change:"))
        .collect();
    eprintln!("{changes:#?}");
    assert!(
        changes.iter().all(|l| l.contains("robot R00")),
        "only R00 changed: {changes:#?}"
    );
    let first = changes
        .first()
        .unwrap_or_else(|| panic!("no change found: {log:#?}"));
    assert!(first.contains("up from"), "{first}");
    // The alarm comes after the change and, at an expected delay of about 110
    // arrivals (the detector's tests), well within 400 more.
    let arrival: u64 = first
        .split("its arrival ")
        .nth(1)
        .and_then(|r| r.split(';').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{first}"));
    assert!(arrival > 400 && arrival < 800, "{first}");
    // The observer got the same as a `change` message.
    let msg: Value = seen
        .iter()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .find(|v| v["type"] == "change")
        .unwrap_or_else(|| panic!("no change message among {} lines", seen.len()));
    assert_eq!(msg["robot"], "R00");
    assert_eq!(msg["parameter"], "interrupt");
    assert_eq!(msg["direction"], "up");
    assert_eq!(msg["arrival"].as_u64(), Some(arrival));
    assert!(msg["after"].as_f64().unwrap() > msg["before"].as_f64().unwrap());
    // Re-plans happened while the cell ran (at cycle boundaries), and the twin saw no
    // violation (checked by `play_with`).
    assert!(
        log.iter()
            .any(|l| l.contains("learn: re-planned on the learned cell")),
        "{log:#?}"
    );
    // `cellc learn` on the journal finds the same change, and R00's estimate after it
    // is near 10 %.
    let learned = learn_json(&cell, &[&journal]);
    let c = &learned["changes"][0];
    assert_eq!(c["robot"], "R00");
    assert_eq!(c["arrival"].as_u64(), Some(arrival));
    let p = learned["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["kind"] == "interrupt" && p["robot"] == "R00")
        .unwrap();
    let (low, high) = (p["low"].as_f64().unwrap(), p["high"].as_f64().unwrap());
    assert!(low < 0.10 && 0.10 < high, "{p}");
}

/// Send `line` on `obs` and wait for the reply to it: the next `ack` of `reload` or
/// `error` naming it.
fn request(obs: &mut BufReader<TcpStream>, line: &str) -> Value {
    obs.get_mut()
        .write_all(format!("{line}\n").as_bytes())
        .unwrap();
    loop {
        let mut l = String::new();
        assert!(
            obs.read_line(&mut l).unwrap() > 0,
            "the executor closed the connection"
        );
        let v: Value = serde_json::from_str(&l).unwrap();
        if (v["type"] == "ack" && v["of"] == "reload")
            || (v["type"] == "error" && v["input"] == line)
        {
            return v;
        }
    }
}

#[test]
fn reload_during_cycles_refuses_a_broken_file_and_applies_good_ones() {
    let dir = scratch("reload");
    let cell = dir.join("underbody.cell");
    let original = std::fs::read_to_string(example("underbody.cell")).unwrap();
    std::fs::write(&cell, &original).unwrap();
    let mut serve = Command::new(CELLC)
        .arg("serve")
        .arg(&cell)
        .args(["--listen", "127.0.0.1:0", "--seed", "7"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start cellc serve");
    let pid = serve.id().to_string();
    let mut rd = BufReader::new(serve.stderr.take().unwrap());
    let serve = Killed(serve);
    let addr = loop {
        let mut line = String::new();
        assert!(rd.read_line(&mut line).unwrap_or(0) > 0);
        if let Some(a) = line.trim().strip_prefix("serve: listening on ") {
            break a.to_string();
        }
    };
    let log = std::thread::spawn(move || rd.lines().map_while(Result::ok).collect::<Vec<_>>());
    let mut obs = BufReader::new(TcpStream::connect(&addr).unwrap());
    obs.get_mut()
        .write_all(b"{\"type\":\"hello\",\"protocol\":1,\"role\":\"operator\"}\n")
        .unwrap();
    // A slow twin (a cycle is a few wall milliseconds), so that reloads land mid-cycle.
    let twin = Command::new(CELLC)
        .arg("twin")
        .arg(&cell)
        .args([
            "--connect",
            &addr,
            "--json",
            "--speed",
            "400",
            "--seed",
            "7",
        ])
        .args(["--cycles", "60", "--noise", "0.3", "--interrupt", "0.02"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(300));

    // 1. A file with an error: refused with its diagnostics; the old cell runs on.
    std::fs::write(
        &cell,
        original.replace("after = {t2, t7}", "after = {t2, t77}"),
    )
    .unwrap();
    let r = request(&mut obs, r#"{"type":"reload"}"#);
    assert_eq!(r["type"], "error", "{r}");
    let msg = r["message"].as_str().unwrap();
    assert!(
        msg.contains("does not check clean") && msg.contains("t77"),
        "{msg}"
    );

    // 2. A moved obstacle (geometry): accepted, from the next command on.
    let moved = original.replace(
        "center = (0.0, 0.0, 0.3) m; size = (2.4, 1.0, 0.6) m;",
        "center = (0.1, 0.0, 0.3) m; size = (2.5, 1.0, 0.6) m;",
    );
    assert_ne!(moved, original);
    std::fs::write(&cell, &moved).unwrap();
    let r = request(&mut obs, r#"{"type":"reload"}"#);
    assert_eq!(r["type"], "ack", "{r}");
    std::thread::sleep(std::time::Duration::from_millis(200));

    // 3. SIGHUP, with slower work on one task: accepted too.
    std::fs::write(
        &cell,
        moved.replace("{ duration = 1.5 s; }", "{ duration = 1.7 s; }"),
    )
    .unwrap();
    let hup = Command::new("kill").args(["-HUP", &pid]).status().unwrap();
    assert!(hup.success());
    // Compiled on a thread of its own: its `reloaded` comes to the observer too.
    loop {
        let mut l = String::new();
        assert!(obs.read_line(&mut l).unwrap() > 0, "the executor closed");
        if serde_json::from_str::<Value>(&l).unwrap()["type"] == "reloaded" {
            break;
        }
    }

    let out = twin.wait_with_output().unwrap();
    drop(serve);
    let log = log.join().unwrap();
    let s: Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stderr)));
    assert_eq!(s["violations"], 0, "{s}");
    assert_eq!(s["cycles"], 60, "{s}");
    assert_eq!(out.status.code(), Some(0), "{s}");
    let text = log.join("\n");
    assert!(
        text.contains("reload refused, the old cell keeps running"),
        "{text}"
    );
    assert!(
        text.contains("SIGHUP: reading the cell file again"),
        "{text}"
    );
    assert_eq!(
        log.iter()
            .filter(|l| l.contains("accepted: in effect from the next command"))
            .count(),
        2,
        "{text}"
    );
}

#[test]
fn serve_learn_resumed_from_a_journal_learns_from_it() {
    let cell = example("underbody.cell");
    let dir = scratch("resume");
    let journal = dir.join("run.journal");
    play(&cell, &journal, 6, 5, &[]);
    let records = std::fs::read_to_string(&journal).unwrap().lines().count() - 1;
    let mut serve = Command::new(CELLC)
        .arg("serve")
        .arg(&cell)
        .args([
            "--listen",
            "127.0.0.1:0",
            "--seed",
            "6",
            "--learn",
            "--journal",
        ])
        .arg(&journal)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut rd = BufReader::new(serve.stderr.take().unwrap());
    let _serve = Killed(serve);
    let mut seen = Vec::new();
    loop {
        let mut line = String::new();
        assert!(rd.read_line(&mut line).unwrap_or(0) > 0, "{seen:#?}");
        if line.contains("listening on") {
            break;
        }
        seen.push(line);
    }
    let want = format!("learned from the {records} records of the journal\n");
    assert!(seen.iter().any(|l| l.ends_with(&want)), "{want}: {seen:#?}");
}
