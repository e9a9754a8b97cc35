//! Reloading the cell file while the cell runs, end to end: `cellc serve` and `cellc
//! twin` as real processes over TCP on 127.0.0.1, with an observer that asks for the
//! reload in the middle of a cycle. The twin follows the reload as the physical cell
//! would (it reads the same file when the executor announces `reloaded`, and installs
//! other robots or tasks at `switched`), and checks with its own copy of the new
//! conflict relation that no two conflicting motions overlap. Each case: an added
//! task, a removed task, a moved obstacle that changes the conflict relation, and
//! files that are refused (the old cell keeps running); a restart from the journal
//! after a reload; and the control of the obstacle case (an executor never told of the
//! move collides in the twin).

use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use serde_json::Value;

const CELLC: &str = env!("CARGO_BIN_EXE_cellc-e2e");

/// The cell of these tests: two gluers and a handler around a fixture whose clamp
/// tower the handler's paths detour around (its tool paths, and so its conflicts with
/// the gluers, depend on where the tower stands).
fn station() -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/fixture_station.cell"),
    )
    .unwrap()
}

/// The twin's speed (a cycle of about 13 s is 130 ms of wall time): the executor
/// compiles a reload on a thread of its own while the twin plays on, and a compile
/// takes up to a second or two on a loaded machine, so the twin must not finish its
/// cycles meanwhile.
const SPEED: u64 = 100;

const TOWER: &str = "obstacle tower { center = (0.0, 0.55, 1.05) m;";

/// The station with the clamp tower moved 25 cm towards the fixture: the handler
/// detours on the other side (the relation changes, see `moved_tower_changes_conflicts`).
fn moved_tower(text: &str) -> String {
    assert!(text.contains(TOWER));
    text.replace(TOWER, "obstacle tower { center = (0.0, 0.3, 1.05) m;")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cellc-reload-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A running `cellc serve` with an observer and a twin, both on the cell file `cell`.
struct Run {
    serve: Killed,
    log: std::thread::JoinHandle<Vec<String>>,
    obs: TcpStream,
    /// Every line the observer received, as it arrives.
    seen: mpsc::Receiver<Value>,
    /// The lines received so far.
    lines: Vec<Value>,
    twin: Child,
}

impl Run {
    /// Start the executor on `cell` and a twin of `cycles` cycles at `speed` times real
    /// time; returns once the observer saw the twin's first cycle complete.
    fn start(cell: &Path, seed: u64, cycles: u64, speed: u64) -> Run {
        Run::start_with(cell, seed, cycles, speed, &[])
    }

    /// [`Run::start`] with more arguments for `cellc serve`.
    fn start_with(cell: &Path, seed: u64, cycles: u64, speed: u64, serve_args: &[&str]) -> Run {
        let seed = seed.to_string();
        let mut serve = Command::new(CELLC)
            .arg("serve")
            .arg(cell)
            .args(["--listen", "127.0.0.1:0", "--seed", &seed])
            .args(serve_args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start cellc serve");
        let mut rd = BufReader::new(serve.stderr.take().unwrap());
        let serve = Killed(serve);
        let mut first = Vec::new();
        let addr = loop {
            let mut line = String::new();
            assert!(
                rd.read_line(&mut line).unwrap_or(0) > 0,
                "serve ended: {first:#?}"
            );
            first.push(line.trim_end().to_string());
            if let Some(a) = line.trim().strip_prefix("serve: listening on ") {
                break a.to_string();
            }
        };
        let log = std::thread::spawn(move || {
            first.extend(rd.lines().map_while(Result::ok));
            first
        });
        let mut obs = TcpStream::connect(&addr).unwrap();
        obs.write_all(b"{\"type\":\"hello\",\"protocol\":1,\"role\":\"operator\"}\n")
            .unwrap();
        let (tx, seen) = mpsc::channel();
        let rd = BufReader::new(obs.try_clone().unwrap());
        std::thread::spawn(move || {
            for l in rd.lines().map_while(Result::ok) {
                let v: Value = serde_json::from_str(&l).unwrap_or(Value::Null);
                if tx.send(v).is_err() {
                    return;
                }
            }
        });
        let twin = Command::new(CELLC)
            .arg("twin")
            .arg(cell)
            .args(["--connect", &addr, "--json", "--seed", &seed])
            .args([
                "--speed",
                &speed.to_string(),
                "--cycles",
                &cycles.to_string(),
            ])
            .args(["--noise", "0.2"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut run = Run {
            serve,
            log,
            obs,
            seen,
            lines: Vec::new(),
            twin,
        };
        run.until(|v| v["type"] == "cycle");
        run
    }

    /// Read the observer's lines until one satisfies `f` (which is returned).
    fn until(&mut self, f: impl Fn(&Value) -> bool) -> Value {
        let end = Instant::now() + Duration::from_secs(60);
        loop {
            let left = end.saturating_duration_since(Instant::now());
            let v = self
                .seen
                .recv_timeout(left)
                .unwrap_or_else(|e| panic!("{e} after {} lines", self.lines.len()));
            self.lines.push(v.clone());
            if f(&v) {
                return v;
            }
        }
    }

    /// Ask for a reload and wait for its answer (`ack` or `error`).
    fn reload(&mut self) -> Value {
        let line = r#"{"type":"reload"}"#;
        self.obs.write_all(format!("{line}\n").as_bytes()).unwrap();
        self.until(|v| {
            (v["type"] == "ack" && v["of"] == "reload")
                || (v["type"] == "error" && v["input"] == line)
        })
    }

    /// The cycles completed so far, as the observer saw them.
    fn cycles_seen(&self) -> u64 {
        self.lines
            .iter()
            .filter(|v| v["type"] == "cycle")
            .filter_map(|v| v["cycle"].as_u64())
            .max()
            .unwrap_or(0)
    }

    /// Wait for the twin; its exit code, summary, the executor's log and the
    /// observer's lines (the rest of them read too).
    fn finish(self) -> (i32, Value, Vec<String>, Vec<Value>) {
        let Run {
            serve,
            log,
            obs,
            seen,
            mut lines,
            twin,
        } = self;
        let out = twin.wait_with_output().unwrap();
        let s: Value = serde_json::from_slice(&out.stdout)
            .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stderr)));
        // The executor's last lines to the observer.
        std::thread::sleep(Duration::from_millis(100));
        while let Ok(v) = seen.try_recv() {
            lines.push(v);
        }
        drop(serve);
        let _ = obs.shutdown(std::net::Shutdown::Both);
        let log = log.join().unwrap();
        (out.status.code().unwrap_or(-1), s, log, lines)
    }
}

/// The twin's summary says: every cycle ran, nothing overlapped, and it followed
/// `reloads` reloads, all of them switched to.
fn assert_clean(code: i32, s: &Value, cycles: u64, reloads: u64) {
    assert_eq!(s["violations"], 0, "{s}");
    assert_eq!(code, 0, "{s}");
    assert_eq!(s["cycles"], cycles, "{s}");
    assert_eq!(s["reloads"], reloads, "{s}");
    assert_eq!(s["switches"], reloads, "{s}");
}

/// The index in `lines` of the `switched` message and the cycle it names, and the
/// cycles completed when the reload was accepted (the observer receives every
/// message in the executor's order).
fn switched(lines: &[Value]) -> (usize, u64, u64) {
    let i = lines
        .iter()
        .position(|v| v["type"] == "switched")
        .unwrap_or_else(|| panic!("no switched message"));
    let r = lines
        .iter()
        .position(|v| v["type"] == "reloaded")
        .unwrap_or_else(|| panic!("no reloaded message"));
    let before = lines[..r]
        .iter()
        .filter(|v| v["type"] == "cycle")
        .filter_map(|v| v["cycle"].as_u64())
        .max()
        .unwrap_or(0);
    (i, lines[i]["cycle"].as_u64().unwrap(), before)
}

/// The reload was accepted in the middle of a cycle: after the last `cycle` message
/// before it, some robot had been commanded already.
fn assert_mid_cycle(lines: &[Value]) {
    let r = lines.iter().position(|v| v["type"] == "reloaded").unwrap();
    let c = lines[..r]
        .iter()
        .rposition(|v| v["type"] == "cycle")
        .unwrap_or(0);
    assert!(
        lines[c..r].iter().any(|v| v["type"] == "command"),
        "no command between the cycle's start and the reload"
    );
}

/// The commands in `lines` that send a robot to `task`.
fn commands_to(lines: &[Value], task: &str) -> usize {
    lines
        .iter()
        .filter(|v| v["type"] == "command" && v["to"] == task)
        .count()
}

#[test]
fn moved_tower_changes_conflicts() {
    // The precondition of the obstacle case: moving the tower really changes the
    // conflict relation (pairs of the handler with each gluer appear and disappear).
    let dir = scratch("relation");
    let counts = |text: &str| -> Vec<(String, String, u64)> {
        let f = dir.join("c.cell");
        std::fs::write(&f, text).unwrap();
        let out = Command::new(CELLC)
            .args(["show", "--json", "--conflicts", "counts", "-q"])
            .arg(&f)
            .output()
            .unwrap();
        let v: Value = serde_json::from_slice(&out.stdout).unwrap();
        v["conflict_counts"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| {
                (
                    c["a"].as_str().unwrap().to_string(),
                    c["b"].as_str().unwrap().to_string(),
                    c["pairs"].as_u64().unwrap(),
                )
            })
            .collect()
    };
    let before = counts(&station());
    let after = counts(&moved_tower(&station()));
    let gl_h =
        |c: &[(String, String, u64)]| c.iter().find(|x| x.0 == "GL" && x.1 == "H").unwrap().2;
    let gr_h =
        |c: &[(String, String, u64)]| c.iter().find(|x| x.0 == "GR" && x.1 == "H").unwrap().2;
    assert!(gl_h(&after) > gl_h(&before), "{before:?} {after:?}");
    assert!(gr_h(&after) < gr_h(&before), "{before:?} {after:?}");
}

#[test]
fn reload_mid_cycle_with_an_added_task() {
    let dir = scratch("added");
    let cell = dir.join("station.cell");
    let text = station();
    std::fs::write(&cell, &text).unwrap();
    let mut run = Run::start(&cell, 11, 30, SPEED);
    let added = text.replace(
        "  task load at",
        "  task bead_l3 at (-0.9, -0.5, 0.85) m { duration = 1 s; }\n  task load at",
    );
    std::fs::write(&cell, &added).unwrap();
    let r = run.reload();
    assert_eq!(r["type"], "ack", "{r}");
    let msg = run
        .lines
        .iter()
        .find(|v| v["type"] == "reloaded")
        .cloned()
        .unwrap();
    assert_eq!(msg["applies"], "next_cycle", "{msg}");
    assert!(
        msg["tasks"]
            .as_array()
            .unwrap()
            .iter()
            .any(|t| t == "bead_l3")
    );
    let (code, s, log, lines) = run.finish();
    assert_clean(code, &s, 30, 1);
    // The cycle under way when the reload came ran on the old cell; the new task is
    // done from the next cycle on (the twin requires every task of the cycle's cell
    // done exactly once).
    assert_mid_cycle(&lines);
    let (i, at, before) = switched(&lines);
    assert_eq!(
        at,
        before + 1,
        "the reload came during cycle {}",
        before + 1
    );
    assert_eq!(commands_to(&lines[..i], "bead_l3"), 0);
    assert!(
        commands_to(&lines[i..], "bead_l3") as u64 >= 30 - at,
        "{} cycles after the switch",
        30 - at
    );
    assert!(
        log.iter()
            .any(|l| l.contains("the new cell is in effect (3 robots, 7 tasks, from this cycle)")),
        "{log:#?}"
    );
}

#[test]
fn reload_mid_cycle_with_a_removed_task() {
    let dir = scratch("removed");
    let cell = dir.join("station.cell");
    let text = station();
    std::fs::write(&cell, &text).unwrap();
    let mut run = Run::start(&cell, 12, 30, SPEED);
    let removed: String = text
        .lines()
        .filter(|l| !l.contains("task bead_r1"))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&cell, &removed).unwrap();
    let r = run.reload();
    assert_eq!(r["type"], "ack", "{r}");
    let (code, s, _log, lines) = run.finish();
    assert_clean(code, &s, 30, 1);
    assert_mid_cycle(&lines);
    let (i, at, before) = switched(&lines);
    assert_eq!(at, before + 1);
    // Done in every cycle before the switch, never after.
    assert!(commands_to(&lines[..i], "bead_r1") as u64 >= at);
    assert_eq!(commands_to(&lines[i..], "bead_r1"), 0);
}

#[test]
fn reload_mid_cycle_with_a_moved_obstacle() {
    // The tower goes back and forth: each reload changes the conflict relation, while
    // robots move. The twin switches to the new relation when the executor accepts the
    // reload, and counts as a violation any motion that starts in conflict under it.
    let dir = scratch("moved");
    let cell = dir.join("station.cell");
    let text = station();
    let moved = moved_tower(&text);
    std::fs::write(&cell, &text).unwrap();
    // Flips stop well before the twin's last cycle, so that it follows every one of
    // them, however long the compiles take.
    let cycles = 60u64;
    let mut run = Run::start(&cell, 13, cycles, SPEED);
    let mut applies = Vec::new();
    let mut flips = 0u64;
    for k in 0..6 {
        if run.cycles_seen() + 20 > cycles {
            break;
        }
        flips += 1;
        std::fs::write(&cell, if k % 2 == 0 { &moved } else { &text }).unwrap();
        let r = run.reload();
        assert_eq!(r["type"], "ack", "{r}");
        // Two cycles on: the one under way may end on events the twin sent before it
        // read the reloaded file, and the next flip must not rewrite the file before
        // the twin has read it (it reads its own copy when the executor announces the
        // reload, and the digests must agree).
        let at = run.cycles_seen();
        run.until(|v| v["type"] == "cycle" && v["cycle"].as_u64() > Some(at + 1));
        let m = run
            .lines
            .iter()
            .filter(|v| v["type"] == "reloaded")
            .nth(k as usize)
            .cloned()
            .unwrap();
        applies.push(m["applies"].as_str().unwrap().to_string());
    }
    let (code, s, log, lines) = run.finish();
    eprintln!("applies: {applies:?}; twin: {s}");
    assert!(flips >= 3, "{flips} flips only");
    assert_clean(code, &s, cycles, flips);
    assert!(
        applies.iter().all(|a| a == "now" || a == "after_conflicts"),
        "{applies:?}"
    );
    // Every reload switched, in order, and the reloads that waited said why.
    assert_eq!(
        lines.iter().filter(|v| v["type"] == "switched").count() as u64,
        flips
    );
    let waited = applies.iter().filter(|a| *a == "after_conflicts").count();
    let said = log
        .iter()
        .filter(|l| l.contains("reload: waiting: under the new conflict relation"))
        .count();
    assert!(said >= waited, "{log:#?}");
}

#[test]
fn reload_of_a_broken_or_unmappable_file_is_refused_and_the_old_cell_runs_on() {
    let dir = scratch("refused");
    let cell = dir.join("station.cell");
    let text = station();
    std::fs::write(&cell, &text).unwrap();
    let mut run = Run::start(&cell, 14, 20, SPEED);
    // A name that is not declared: the check fails.
    std::fs::write(&cell, text.replace("after = {load}; }", "after = {lod}; }")).unwrap();
    let r = run.reload();
    assert_eq!(r["type"], "error", "{r}");
    let m = r["message"].as_str().unwrap();
    assert!(
        m.contains("does not check clean") && m.contains("lod"),
        "{m}"
    );
    // A robot renamed: it checks clean, and does not map onto the running robots.
    std::fs::write(&cell, text.replace("robot H :", "robot HX :")).unwrap();
    let r = run.reload();
    assert_eq!(r["type"], "error", "{r}");
    assert!(
        r["message"]
            .as_str()
            .unwrap()
            .contains("not renamed or reordered"),
        "{r}"
    );
    // The old cell keeps running: every cycle completes with no violation, and the
    // twin (which reads the file only when a reload is accepted) saw no reload.
    let (code, s, log, lines) = run.finish();
    assert_eq!(s["violations"], 0, "{s}");
    assert_eq!(code, 0, "{s}");
    assert_eq!(s["cycles"], 20, "{s}");
    assert_eq!(s["reloads"], 0, "{s}");
    assert!(
        !lines
            .iter()
            .any(|v| v["type"] == "reloaded" || v["type"] == "switched")
    );
    assert_eq!(
        log.iter()
            .filter(|l| l.contains("reload refused, the old cell keeps running"))
            .count(),
        2,
        "{log:#?}"
    );
}

#[test]
fn a_restart_after_a_reload_of_other_tasks_resumes_from_the_journal() {
    let dir = scratch("journal");
    let cell = dir.join("station.cell");
    let journal = dir.join("run.journal");
    let _ = std::fs::remove_file(&journal);
    let j = journal.to_str().unwrap();
    let text = station();
    std::fs::write(&cell, &text).unwrap();
    let mut run = Run::start_with(&cell, 15, 30, SPEED, &["--journal", j]);
    let added = text.replace(
        "  task load at",
        "  task bead_l3 at (-0.9, -0.5, 0.85) m { duration = 1 s; }\n  task load at",
    );
    std::fs::write(&cell, &added).unwrap();
    assert_eq!(run.reload()["type"], "ack");
    let (code, s, _, _) = run.finish();
    assert_clean(code, &s, 30, 1);
    // The executor is gone; a new one on the file as it is now resumes from the journal
    // (written for the cell before the reload) and runs on with a new twin.
    let run = Run::start_with(&cell, 15, 5, SPEED, &["--journal", j]);
    let (code, s, log, lines) = run.finish();
    assert_clean(code, &s, 5, 0);
    assert!(
        log.iter()
            .any(|l| l.contains("resumed from the journal") && l.contains("30 cycles done")),
        "{log:#?}"
    );
    assert!(commands_to(&lines, "bead_l3") >= 5);
    // `cellc learn` reads the same journal against the new file: what it learned is of
    // the cell after the reload.
    let out = Command::new(CELLC)
        .arg("learn")
        .arg(&cell)
        .arg(&journal)
        .arg("--json")
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(
        v["parameters"]
            .as_array()
            .unwrap()
            .iter()
            .any(|p| p["kind"] == "duration" && p["task"] == "bead_l3"),
        "{v}"
    );
}

#[test]
fn an_executor_that_keeps_the_old_relation_collides_with_the_moved_tower() {
    // The control of the moved-obstacle case: the twin plays the station with the
    // tower moved, and the executor was never told (it runs the file as it was). The
    // old relation lets the handler leave the unload station while a gluer comes home
    // through what is now its path: the twin sees the conflicting motions overlap.
    let dir = scratch("control");
    let (old, new) = (dir.join("old.cell"), dir.join("new.cell"));
    std::fs::write(&old, station()).unwrap();
    std::fs::write(&new, moved_tower(&station())).unwrap();
    let mut serve = Command::new(CELLC)
        .arg("serve")
        .arg(&old)
        .args(["--listen", "127.0.0.1:0", "--seed", "3", "-q"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut rd = BufReader::new(serve.stderr.take().unwrap());
    let _serve = Killed(serve);
    let addr = loop {
        let mut line = String::new();
        assert!(rd.read_line(&mut line).unwrap_or(0) > 0, "serve ended");
        if let Some(a) = line.trim().strip_prefix("serve: listening on ") {
            break a.to_string();
        }
    };
    let out = Command::new(CELLC)
        .arg("twin")
        .arg(&new)
        .args([
            "--connect",
            &addr,
            "--json",
            "--seed",
            "3",
            "--speed",
            "50000",
        ])
        .args(["--cycles", "40", "--noise", "0.2", "-q"])
        .output()
        .unwrap();
    let s: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(out.status.code(), Some(1), "{s}");
    assert!(s["violations"].as_u64().unwrap() > 0, "{s}");
    let first = s["first_violations"][0].as_str().unwrap();
    assert!(
        first.contains("overlaps") && first.contains("H "),
        "{first}"
    );
}
