//! End-to-end tests of the model at run time: `cellc serve` and `cellc twin` as real
//! processes over TCP on 127.0.0.1, and the protocol of `docs/PROTOCOL.md` spoken to a
//! real `cellc serve` by hand. The twin checks, independently of the executor's shield,
//! that no two conflicting motions ever overlap, that every task is done once per
//! cycle and that the executor's cycle times are its own; the tests read its summary.

use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::Value;

const CELLC: &str = env!("CARGO_BIN_EXE_cellc-e2e");

fn underbody() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/underbody.cell")
}

/// A running `cellc serve --listen`, with the lines of its standard error.
struct Serve {
    child: Child,
    addr: String,
    log: Arc<Mutex<Vec<String>>>,
}

impl Serve {
    /// Start `cellc serve underbody.cell --listen ADDR ARGS…` and wait until it listens.
    /// `127.0.0.1:0` lets the system choose a free port; `addr` is then the real one.
    fn start(listen: &str, args: &[&str]) -> Serve {
        let mut child = Command::new(CELLC)
            .arg("serve")
            .arg(underbody())
            .args(["--listen", listen])
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start cellc serve");
        let mut rd = BufReader::new(child.stderr.take().unwrap());
        let mut log = Vec::new();
        let addr = loop {
            let mut line = String::new();
            if rd.read_line(&mut line).unwrap_or(0) == 0 {
                let _ = child.wait();
                panic!("cellc serve ended before listening:\n{}", log.join(""));
            }
            log.push(line.clone());
            if let Some(a) = line.trim().strip_prefix("serve: listening on ") {
                break a.to_string();
            }
        };
        let log = Arc::new(Mutex::new(
            log.into_iter()
                .map(|l| l.trim_end().to_string())
                .collect::<Vec<_>>(),
        ));
        let sink = log.clone();
        std::thread::spawn(move || {
            for line in rd.lines() {
                let Ok(line) = line else { break };
                sink.lock().unwrap().push(line);
            }
        });
        Serve { child, addr, log }
    }

    fn log(&self) -> Vec<String> {
        self.log.lock().unwrap().clone()
    }

    /// The cycle times the executor logged (`serve: cycle N: T s`).
    fn cycle_times(&self) -> Vec<f64> {
        self.log()
            .iter()
            .filter_map(|l| {
                let rest = l.strip_prefix("serve: cycle ")?;
                let (_, t) = rest.split_once(": ")?;
                t.strip_suffix(" s")?.parse().ok()
            })
            .collect()
    }

    /// `kill -9`.
    fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Serve {
    fn drop(&mut self) {
        self.kill();
    }
}

/// Start `cellc twin underbody.cell --connect ADDR --json ARGS…`.
fn twin(addr: &str, args: &[&str]) -> Child {
    Command::new(CELLC)
        .arg("twin")
        .arg(underbody())
        .args(["--connect", addr, "--json"])
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start cellc twin")
}

/// Wait for the twin; its exit code and JSON summary.
fn summary(child: Child) -> (i32, Value) {
    let out = child.wait_with_output().expect("wait for cellc twin");
    let text = String::from_utf8_lossy(&out.stdout);
    let v: Value = serde_json::from_str(&text).unwrap_or_else(|e| {
        panic!(
            "twin summary is not JSON ({e}):\n{text}\nstderr:\n{}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    (out.status.code().unwrap_or(-1), v)
}

fn num(v: &Value, k: &str) -> f64 {
    v[k].as_f64()
        .unwrap_or_else(|| panic!("summary has no number `{k}`: {v}"))
}

/// The twin's summary says: every cycle ran, nothing overlapped, the executor's cycle
/// times are the twin's (and those the executor logged).
fn assert_clean(code: i32, s: &Value, cycles: u64, serve_cycles: &[f64]) {
    assert_eq!(s["violations"], 0, "violations: {s}");
    assert_eq!(code, 0, "{s}");
    assert_eq!(num(s, "cycles"), cycles as f64, "{s}");
    let mean = num(s, "mean_cycle_s");
    assert!(mean > 0.0, "{s}");
    let seen = num(s, "executor_cycles_seen");
    assert!(seen >= 1.0, "{s}");
    if seen == cycles as f64 {
        assert!(
            (num(s, "executor_mean_cycle_s") - mean).abs() < 1e-6 * mean,
            "{s}"
        );
    }
    if serve_cycles.len() as u64 == cycles {
        let m = serve_cycles.iter().sum::<f64>() / serve_cycles.len() as f64;
        // The log shows each cycle to the millisecond.
        assert!(
            (m - mean).abs() <= 5e-4 + 1e-9,
            "executor logged mean {m}, twin {mean}"
        );
    }
}

#[test]
fn two_hundred_cycles_with_noise_and_interruptions() {
    let serve = Serve::start("127.0.0.1:0", &["--interrupt", "0.05"]);
    let t = twin(
        &serve.addr,
        &[
            "--speed",
            "20000",
            "--noise",
            "0.5",
            "--interrupt",
            "0.05",
            "--cycles",
            "200",
        ],
    );
    let (code, s) = summary(t);
    // The executor's log is read by a thread of this test: let it catch up.
    wait_cycles(&serve, 200);
    assert_clean(code, &s, 200, &serve.cycle_times());
    assert_eq!(num(&s, "executor_cycles_seen"), 200.0, "{s}");
    assert_eq!(serve.cycle_times().len(), 200, "{:?}", serve.log());
    assert!(num(&s, "interruptions") > 0.0, "{s}");
    assert_eq!(num(&s, "reconnects"), 0.0, "{s}");
}

#[test]
fn the_twin_exits_1_when_the_cell_is_another() {
    // A twin of another cell talks to the underbody executor: the hello is refused.
    let serve = Serve::start("127.0.0.1:0", &[]);
    let other = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/small_glue.cell");
    let out = Command::new(CELLC)
        .arg("twin")
        .arg(other)
        .args(["--connect", &serve.addr, "--json", "--timeout", "3"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let s: Value = serde_json::from_slice(&out.stdout).unwrap();
    let v = s["first_violations"].to_string();
    assert!(v.contains("hello refused") && v.contains("not `"), "{s}");
    assert_eq!(s["cycles"], 0);
    assert_eq!(s["mean_cycle_s"].to_string(), "0.0", "{s}");
}

/// A connection speaking the protocol by hand.
struct Client {
    rd: BufReader<TcpStream>,
    wr: TcpStream,
}

impl Client {
    fn connect(addr: &str) -> Client {
        let s = TcpStream::connect(addr).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        Client {
            rd: BufReader::new(s.try_clone().unwrap()),
            wr: s,
        }
    }

    fn send(&mut self, line: &str) {
        self.wr.write_all(format!("{line}\n").as_bytes()).unwrap();
    }

    fn recv(&mut self) -> Value {
        let mut line = String::new();
        let n = self
            .rd
            .read_line(&mut line)
            .expect("a line from the executor in time");
        assert!(n > 0, "the executor closed the connection");
        serde_json::from_str(&line).unwrap_or_else(|e| panic!("not JSON ({e}): {line}"))
    }

    /// Read until a message of type `kind`; everything read, in order.
    fn until(&mut self, kind: &str) -> Vec<Value> {
        let mut got = Vec::new();
        loop {
            let v = self.recv();
            let done = v["type"] == kind;
            got.push(v);
            if done {
                return got;
            }
        }
    }
}

#[test]
fn a_second_cell_connection_is_refused_and_observers_see_the_commands() {
    let serve = Serve::start("127.0.0.1:0", &[]);
    let mut cell = Client::connect(&serve.addr);
    cell.send(r#"{"type":"hello","protocol":1,"role":"cell","cell":"underbody"}"#);
    let got = cell.until("ack");
    assert_eq!(got[0]["type"], "welcome", "{got:?}");
    assert_eq!(got[0]["resumed"], false);
    let cmds: Vec<&Value> = got.iter().filter(|v| v["type"] == "command").collect();
    assert!(!cmds.is_empty(), "{got:?}");
    let mut second = Client::connect(&serve.addr);
    second.send(r#"{"type":"hello","protocol":1,"role":"cell"}"#);
    let e = second.recv();
    assert_eq!(e["type"], "error", "{e}");
    assert!(
        e["message"]
            .as_str()
            .unwrap()
            .contains("another cell is connected"),
        "{e}"
    );
    let mut obs = Client::connect(&serve.addr);
    obs.send(r#"{"type":"hello","protocol":1,"role":"observer"}"#);
    assert_eq!(obs.until("ack")[0]["type"], "welcome");
    // The cell's event is answered to the cell; its commands reach the observer too.
    let c = cmds[0];
    let (robot, to) = (c["robot"].as_str().unwrap(), c["to"].as_str().unwrap());
    cell.send(&format!(
        r#"{{"type":"arrived","robot":"{robot}","at":"{to}","time":1.0}}"#
    ));
    let got = cell.until("ack");
    assert_eq!(got.last().unwrap()["of"], "arrived", "{got:?}");
    obs.send(r#"{"type":"query","what":"state"}"#);
    let st = obs.until("state");
    let st = st.last().unwrap();
    let r = st["robots"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["robot"] == robot)
        .unwrap();
    assert_eq!(r["phase"], "working", "{st}");
    assert_eq!(r["at"], to, "{st}");
    // An observer may not report events.
    obs.send(&format!(
        r#"{{"type":"done","robot":"{robot}","task":"{to}","time":2.0}}"#
    ));
    let e = obs.recv();
    assert_eq!(e["type"], "error", "{e}");
    let _ = Instant::now();
}

/// The twin with faults injected: the noisy, interrupted run still completes with no
/// violation, and the executor's cycle times are the twin's.
fn with_faults(faults: &str, cycles: u64) -> Value {
    let serve = Serve::start("127.0.0.1:0", &["--interrupt", "0.05"]);
    let n = cycles.to_string();
    let t = twin(
        &serve.addr,
        &[
            "--speed",
            "1e9",
            "--noise",
            "0.5",
            "--interrupt",
            "0.05",
            "--cycles",
            &n,
            "--faults",
            faults,
            "--seed",
            "5",
        ],
    );
    let (code, s) = summary(t);
    assert_clean(code, &s, cycles, &serve.cycle_times());
    s
}

#[test]
fn fault_drop_the_connection_every_20_events() {
    let s = with_faults("drop=20", 100);
    assert!(num(&s, "reconnects") >= 50.0, "{s}");
}

#[test]
fn fault_duplicate_events() {
    let s = with_faults("dup=0.1", 100);
    assert!(num(&s, "duplicates") > 50.0, "{s}");
}

#[test]
fn fault_delayed_events() {
    let s = with_faults("delay=0.05", 100);
    assert!(num(&s, "delayed") > 20.0, "{s}");
}

#[test]
fn fault_rejected_commands() {
    let s = with_faults("reject=0.1", 100);
    assert!(num(&s, "rejected") > 50.0, "{s}");
}

#[test]
fn fault_malformed_lines() {
    let s = with_faults("malformed=0.1", 100);
    assert!(num(&s, "malformed") > 50.0, "{s}");
}

#[test]
fn all_faults_at_once_200_cycles() {
    let s = with_faults("all", 200);
    for k in [
        "reconnects",
        "duplicates",
        "delayed",
        "rejected",
        "malformed",
    ] {
        assert!(num(&s, k) > 0.0, "{k}: {s}");
    }
}

/// Wait until the executor has logged `n` cycles (or give up after a while).
fn wait_cycles(serve: &Serve, n: usize) {
    let t0 = Instant::now();
    while serve.cycle_times().len() < n {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no cycle {n}: {:?}",
            serve.log()
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn kill_9_mid_cycle_and_resume_from_the_journal() {
    let dir = std::env::temp_dir().join(format!("cellc-serve-kill-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let jpath = dir.join("journal.jsonl");
    let _ = std::fs::remove_file(&jpath);
    let j = jpath.to_str().unwrap();
    let args = ["--interrupt", "0.05", "--journal", j, "--seed", "2"];
    let mut serve = Serve::start("127.0.0.1:0", &args);
    let addr = serve.addr.clone();
    let t = twin(
        &addr,
        &[
            "--speed",
            "1e9",
            "--noise",
            "0.5",
            "--interrupt",
            "0.05",
            "--cycles",
            "30",
            "--seed",
            "4",
        ],
    );
    for at in [6, 14] {
        wait_cycles(&serve, at);
        // Into the next cycle, then kill -9.
        std::thread::sleep(Duration::from_millis(15));
        serve.kill();
        serve = Serve::start(&addr, &args);
        let log = serve.log().join("\n");
        assert!(log.contains("resumed from the journal"), "{log}");
    }
    let (code, s) = summary(t);
    assert_eq!(s["violations"], 0, "{s}\n{:?}", serve.log());
    assert_eq!(code, 0, "{s}");
    assert_eq!(num(&s, "cycles"), 30.0, "{s}");
    assert!(num(&s, "reconnects") >= 2.0, "{s}");
    // The executor counted every cycle across the crashes.
    let resumed_at = serve
        .log()
        .iter()
        .find_map(|l| {
            let rest = l.split("records, ").nth(1)?;
            rest.split(" cycles done").next()?.parse::<usize>().ok()
        })
        .unwrap();
    // (The second executor logged 14 cycles of its own after the first crash; a cycle
    // journaled just before a crash is not logged by the process that made it.)
    assert!(resumed_at >= 14 + 6 - 1, "{resumed_at}");
    wait_cycles(&serve, 30 - resumed_at);
    assert_eq!(
        resumed_at + serve.cycle_times().len(),
        30,
        "{:?}",
        serve.log()
    );
    // The journal: its header, and command ids that increase by one across the crashes.
    let text = std::fs::read_to_string(&jpath).unwrap();
    let mut lines = text.lines();
    let h: Value = serde_json::from_str(lines.next().unwrap()).unwrap();
    assert_eq!(h["type"], "journal");
    assert_eq!(h["cell"], "underbody");
    assert_eq!(h["seed"], 2);
    let mut ids = Vec::new();
    let mut seqs = Vec::new();
    for l in lines {
        let r: Value = serde_json::from_str(l).unwrap();
        seqs.push(r["seq"].as_u64().unwrap());
        if r["msg"]["type"] == "command" {
            ids.push(r["msg"]["id"].as_u64().unwrap());
        }
    }
    assert!(
        ids.windows(2).all(|w| w[1] == w[0] + 1),
        "command ids: {ids:?}"
    );
    assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "seq");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_journal_of_another_cell_or_cut_off_mid_line() {
    let dir = std::env::temp_dir().join(format!("cellc-serve-journal-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let jpath = dir.join("journal.jsonl");
    // A journal written for another cell is refused before anything runs.
    std::fs::write(
        &jpath,
        "{\"type\":\"journal\",\"version\":1,\"protocol\":1,\"cell\":\"glue\",\"cell_hash\":\"0\",\"seed\":0}\n",
    )
    .unwrap();
    let out = Command::new(CELLC)
        .arg("serve")
        .arg(underbody())
        .args(["--journal", jpath.to_str().unwrap()])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("written for cell `glue`, not `underbody`"),
        "{err}"
    );
    // A short run over standard input, then the journal cut in the middle of its last line.
    let _ = std::fs::remove_file(&jpath);
    let mut child = Command::new(CELLC)
        .arg("serve")
        .arg(underbody())
        .args(["--journal", jpath.to_str().unwrap()])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    writeln!(stdin, "{HELLO}").unwrap();
    drop(stdin);
    let out = child.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let commands = text.lines().filter(|l| l.contains("\"command\"")).count();
    assert!(commands >= 2, "{text}");
    let journal = std::fs::read(&jpath).unwrap();
    let cut = journal.len() - 10;
    std::fs::write(&jpath, &journal[..cut]).unwrap();
    let mut child = Command::new(CELLC)
        .arg("serve")
        .arg(underbody())
        .args(["--journal", jpath.to_str().unwrap()])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    writeln!(stdin, "{HELLO}").unwrap();
    drop(stdin);
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("resumed from the journal") && err.contains("cut-off last line"),
        "{err}"
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let welcome: Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
    assert_eq!(welcome["resumed"], true, "{text}");
    // The commands of the whole lines are sent again with their ids; the one cut off
    // is decided anew.
    let again = text.lines().filter(|l| l.contains("\"command\"")).count();
    assert!(again >= commands - 1, "{text}");
    // The journal was cut back to its last whole line and goes on from there.
    let j = std::fs::read_to_string(&jpath).unwrap();
    assert!(j.ends_with('\n'));
    for l in j.lines() {
        let _: Value = serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}"));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

const HELLO: &str = r#"{"type":"hello","protocol":1,"role":"cell","cell":"underbody"}"#;

#[test]
fn advise_mode_an_operator_chooses_and_an_unsafe_choose_is_refused() {
    let serve = Serve::start("127.0.0.1:0", &["--mode", "advise"]);
    let mut t = twin(
        &serve.addr,
        &["--speed", "1e9", "--noise", "0.3", "--cycles", "3"],
    );
    let mut obs = Client::connect(&serve.addr);
    obs.wr
        .set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    obs.send(r#"{"type":"hello","protocol":1,"role":"operator"}"#);
    let mut chosen = 0;
    let mut refused = Vec::new();
    let mut last_choice: Option<String> = None;
    let t0 = Instant::now();
    loop {
        if let Ok(Some(_)) = t.try_wait() {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the twin did not finish"
        );
        let mut line = String::new();
        match obs.rd.read_line(&mut line) {
            Ok(0) => break,
            Ok(_) => {}
            Err(_) => {
                // Quiet for a while: the list last read may be stale (a choice taken
                // from it was refused); ask for the current one.
                obs.send(r#"{"type":"query","what":"actions"}"#);
                continue;
            }
        }
        let v: Value = serde_json::from_str(&line).unwrap();
        match v["type"].as_str().unwrap() {
            "actions" => {
                let acts: Vec<String> = v["actions"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|a| a["action"].as_str().unwrap().to_string())
                    .collect();
                // Once: take an action twice in a row; the second is unsafe (the robot
                // is moving already).
                if let (true, Some(prev)) = (refused.is_empty(), &last_choice) {
                    obs.send(&format!(r#"{{"type":"choose","action":"{prev}"}}"#));
                }
                if let Some(a) = acts.iter().find(|a| {
                    a.starts_with("assign") || a.starts_with("home") || a.starts_with("recover")
                }) {
                    obs.send(&format!(r#"{{"type":"choose","action":"{a}"}}"#));
                    last_choice = Some(a.clone());
                    chosen += 1;
                }
            }
            "error" => refused.push(v),
            _ => {}
        }
    }
    let (code, s) = summary(t);
    assert_clean(code, &s, 3, &serve.cycle_times());
    assert!(chosen > 10, "{chosen}");
    assert!(!refused.is_empty(), "no unsafe choose was refused");
    let m = refused[0]["message"].as_str().unwrap();
    assert!(m.contains("is not allowed by the shield"), "{m}");
}

#[test]
fn the_protocol_over_standard_input_and_output() {
    let mut child = Command::new(CELLC)
        .arg("serve")
        .arg(underbody())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let mut rd = BufReader::new(child.stdout.take().unwrap());
    let mut recv_until = |kind: &str| -> Vec<Value> {
        let mut got = Vec::new();
        loop {
            let mut line = String::new();
            assert!(
                rd.read_line(&mut line).unwrap() > 0,
                "closed early: {got:?}"
            );
            let v: Value = serde_json::from_str(&line).unwrap();
            let end = v["type"] == kind;
            got.push(v);
            if end {
                return got;
            }
        }
    };
    writeln!(stdin, "{HELLO}").unwrap();
    let got = recv_until("ack");
    assert_eq!(got[0]["type"], "welcome");
    let c = got.iter().find(|v| v["type"] == "command").unwrap().clone();
    writeln!(stdin, "this is not json").unwrap();
    let e = recv_until("error");
    assert!(
        e[0]["message"].as_str().unwrap().starts_with("not JSON"),
        "{e:?}"
    );
    assert_eq!(e[0]["input"], "this is not json");
    let (robot, to) = (c["robot"].as_str().unwrap(), c["to"].as_str().unwrap());
    writeln!(
        stdin,
        r#"{{"type":"arrived","robot":"{robot}","at":"{to}","time":0.5}}"#
    )
    .unwrap();
    let got = recv_until("ack");
    assert_eq!(got.last().unwrap()["robot"], robot);
    writeln!(stdin, r#"{{"type":"query","what":"state"}}"#).unwrap();
    let st = recv_until("state");
    assert_eq!(st[0]["time"], 0.5);
    writeln!(stdin, r#"{{"type":"query","what":"actions"}}"#).unwrap();
    let a = recv_until("actions");
    assert!(
        a[0]["actions"]
            .as_array()
            .unwrap()
            .iter()
            .any(|a| a["action"] == "advance")
    );
    writeln!(stdin, r#"{{"type":"bye"}}"#).unwrap();
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(0));
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(log.contains("refused: not JSON"), "{log}");
}

#[test]
fn usage_errors_of_serve_and_twin() {
    let run = |args: &[&str]| {
        let out = Command::new(CELLC)
            .args(args)
            .stdin(Stdio::null())
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let cell = underbody();
    let cell = cell.to_str().unwrap();
    let (code, err) = run(&["serve", cell, "--scheduler", "greedy", "--decision-ms", "1"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("--decision-ms is for --scheduler mcts"),
        "{err}"
    );
    let (code, err) = run(&["serve", cell, "--scheduler", "nosuch"]);
    assert_ne!(code, Some(0), "{err}");
    let (code, err) = run(&["serve", cell, "--listen", "not-an-address"]);
    assert_ne!(code, Some(0), "{err}");
    assert!(err.contains("cannot listen on not-an-address"), "{err}");
    let (code, err) = run(&["twin", cell, "--stdio", "--faults", "drop=0"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("positive number of events"), "{err}");
    let (code, err) = run(&["twin", cell, "--stdio", "--faults", "wobble=0.1"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("unknown fault `wobble`"), "{err}");
    let (code, err) = run(&["twin", cell, "--stdio", "--noise", "1.5"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--noise must be in [0, 1)"), "{err}");
}

#[test]
fn serve_and_twin_over_pipes() {
    // `cellc serve` on standard input and output, `cellc twin --stdio` on the other
    // end of the pipes: the twin's summary goes to its standard error.
    let mut serve = Command::new(CELLC)
        .arg("serve")
        .arg(underbody())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let to_serve = serve.stdin.take().unwrap();
    let from_serve = serve.stdout.take().unwrap();
    let twin = Command::new(CELLC)
        .arg("twin")
        .arg(underbody())
        .args([
            "--stdio", "--json", "--speed", "1e9", "--noise", "0.5", "--cycles", "20",
        ])
        .stdin(Stdio::from(from_serve))
        .stdout(Stdio::from(to_serve))
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let out = twin.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let json = &err[err
        .find("{\n")
        .unwrap_or_else(|| panic!("no summary: {err}"))..];
    let s: Value = serde_json::from_str(json).unwrap_or_else(|e| panic!("{e}: {err}"));
    assert_clean(out.status.code().unwrap_or(-1), &s, 20, &[]);
    // The twin said bye: the executor ends.
    assert_eq!(serve.wait().unwrap().code(), Some(0));
}

#[test]
fn a_learned_scheduler_is_trained_before_the_first_command() {
    let serve = Serve::start("127.0.0.1:0", &["--scheduler", "ql", "--episodes", "300"]);
    // The log line that says it is ready comes before the listening line.
    let log = serve.log();
    let ready = log
        .iter()
        .position(|l| l.contains("scheduler ql ready in"))
        .expect("ready line");
    let listening = log.iter().position(|l| l.contains("listening on")).unwrap();
    assert!(ready < listening, "{log:?}");
    assert!(log[ready].contains("training"), "{}", log[ready]);
    let t = twin(
        &serve.addr,
        &["--speed", "1e9", "--noise", "0.5", "--cycles", "20"],
    );
    let (code, s) = summary(t);
    assert_clean(code, &s, 20, &serve.cycle_times());
}

/// A port already in use is said at once, before the scheduler is trained (a learned
/// scheduler trains for seconds on a large cell): the error, exit code 2, and no
/// training or "ready" line before it.
#[test]
fn a_port_in_use_is_refused_before_training() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let out = Command::new(CELLC)
        .arg("serve")
        .arg(underbody())
        .args(["--listen", &addr, "--scheduler", "ql", "-q"])
        .stdin(Stdio::null())
        .output()
        .expect("run cellc serve");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains(&format!("cannot listen on {addr}")), "{err}");
    assert!(
        !err.contains("scheduler ql ready"),
        "refused before the scheduler was built: {err}"
    );
}

/// The twin's exit codes tell a collision from a setup problem and a stall: nobody
/// listening is exit 2 with what to start first (no violation, no summary); an
/// executor in advise mode that nobody advises stalls the cell, exit 3 with the reason
/// in the summary and no violation.
#[test]
fn the_twin_tells_unreachable_and_stalled_from_a_violation() {
    let free = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = free.local_addr().unwrap().to_string();
    drop(free);
    let out = twin(&addr, &["--timeout", "0.5", "-q"])
        .wait_with_output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains(&format!("cannot connect to {addr}")), "{err}");
    assert!(err.contains("start the executor first"), "{err}");
    assert!(out.stdout.is_empty(), "no summary of nothing");

    let serve = Serve::start("127.0.0.1:0", &["--mode", "advise", "-q"]);
    let (code, s) = summary(twin(
        &serve.addr,
        &["--timeout", "1", "--cycles", "2", "-q"],
    ));
    assert_eq!(code, 3, "{s}");
    assert_eq!(s["violations"], 0, "{s}");
    assert!(
        s["stopped"].as_str().is_some_and(|m| m.contains("stalled")),
        "{s}"
    );
    drop(serve);
}
