//! The executor on a plant network, end to end with real processes and sockets:
//! tokens and roles (`--auth`), the permission of every message as tested, operators'
//! `pause`, `resume` and `stop` (and a restart that resumes paused), bounded
//! connections (a flood of idle and half-open ones while the twin runs), an observer
//! that reads nothing, and TLS with the right and the wrong CA.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::Value;

#[path = "tls_common.rs"]
mod tls_common;
use tls_common::certificates;

const CELLC: &str = env!("CARGO_BIN_EXE_cellc-e2e");

fn underbody() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/underbody.cell")
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cellc-plant-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A running `cellc serve`, with the lines of its standard error.
struct Serve {
    child: Child,
    addr: String,
    log: Arc<Mutex<Vec<String>>>,
}

impl Serve {
    fn start(args: &[&str]) -> Serve {
        let mut child = Command::new(CELLC)
            .arg("serve")
            .arg(underbody())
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
            log.push(line.trim_end().to_string());
            if let Some(a) = line.trim().strip_prefix("serve: listening on ") {
                break a.trim_end_matches(" (TLS)").to_string();
            }
        };
        let log = Arc::new(Mutex::new(log));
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

    fn cycles(&self) -> usize {
        self.log()
            .iter()
            .filter(|l| l.starts_with("serve: cycle "))
            .count()
    }

    /// Resident memory and threads of the process (Linux).
    fn rss_kib_and_threads(&self) -> (u64, u64) {
        let s = std::fs::read_to_string(format!("/proc/{}/status", self.child.id())).unwrap();
        let field = |k: &str| -> u64 {
            s.lines()
                .find_map(|l| l.strip_prefix(k))
                .and_then(|v| v.split_whitespace().next())
                .and_then(|v| v.parse().ok())
                .unwrap_or(0)
        };
        (field("VmRSS:"), field("Threads:"))
    }
}

impl Drop for Serve {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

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

fn summary(child: Child) -> (i32, Value, String) {
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    let v = serde_json::from_slice(&out.stdout).unwrap_or(Value::Null);
    (out.status.code().unwrap_or(-1), v, err)
}

/// A connection speaking the protocol by hand.
struct Client {
    rd: BufReader<TcpStream>,
    wr: TcpStream,
}

impl Client {
    fn connect(addr: &str) -> Client {
        let s = TcpStream::connect(addr).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
        Client {
            rd: BufReader::new(s.try_clone().unwrap()),
            wr: s,
        }
    }

    fn send(&mut self, line: &str) {
        let _ = self.wr.write_all(format!("{line}\n").as_bytes());
    }

    /// The next line, `None` at the end of the connection.
    fn recv(&mut self) -> Option<Value> {
        let mut line = String::new();
        match self.rd.read_line(&mut line) {
            Ok(0) | Err(_) => None,
            Ok(_) => Some(serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line}"))),
        }
    }

    /// Read until a message of type `kind`; everything read.
    fn until(&mut self, kind: &str) -> Vec<Value> {
        let mut got = Vec::new();
        loop {
            let v = self
                .recv()
                .unwrap_or_else(|| panic!("closed before `{kind}`: {got:?}"));
            let done = v["type"] == kind;
            got.push(v);
            if done {
                return got;
            }
        }
    }

    /// The answer to the line sent now: the next `ack` or `error` (messages to
    /// everyone that come meanwhile are skipped).
    fn ask(&mut self, line: &str) -> Value {
        self.send(line);
        loop {
            let v = self
                .recv()
                .unwrap_or_else(|| panic!("closed before the answer to {line}"));
            if v["type"] == "ack" || v["type"] == "error" {
                return v;
            }
        }
    }

    fn hello(addr: &str, extra: &str) -> (Client, Value) {
        let mut c = Client::connect(addr);
        let v = c.ask(&format!(r#"{{"type":"hello","protocol":1{extra}}}"#));
        (c, v)
    }
}

/// Three tokens (cell, operator, observer) and the `--auth` file of their digests.
fn tokens(dir: &Path) -> (PathBuf, [String; 3]) {
    let mut entries = String::new();
    let mut toks = Vec::new();
    for role in ["cell", "operator", "observer"] {
        let out = Command::new(CELLC)
            .args(["serve", "--new-token", role])
            .output()
            .unwrap();
        assert!(out.status.success());
        let text = String::from_utf8(out.stdout).unwrap();
        let err = String::from_utf8(out.stderr).unwrap();
        let token = err.lines().next().unwrap_or_default().to_string();
        assert_eq!(token.len(), 64, "{err}");
        assert!(
            text.starts_with("[[token]]") && !text.contains(&token),
            "{text}"
        );
        entries += &text;
        toks.push(token);
    }
    let p = dir.join("auth.toml");
    std::fs::write(&p, entries).unwrap();
    std::fs::write(dir.join("cell.token"), format!("{}\n", toks[0])).unwrap();
    (p, [toks[0].clone(), toks[1].clone(), toks[2].clone()])
}

fn token(t: &str) -> String {
    format!(r#","token":"{t}""#)
}

const OPERATOR_MESSAGES: [&str; 5] = [
    r#"{"type":"pause"}"#,
    r#"{"type":"resume"}"#,
    r#"{"type":"stop","at":"cycle_end"}"#,
    r#"{"type":"reload"}"#,
    r#"{"type":"choose","action":"advance"}"#,
];
const EVENTS: [&str; 5] = [
    r#"{"type":"arrived","robot":"R00","at":"t0","time":1}"#,
    r#"{"type":"interrupted","robot":"R00","at":"t0","time":1}"#,
    r#"{"type":"done","robot":"R00","task":"t0","time":1}"#,
    r#"{"type":"repaired","robot":"R00","time":1}"#,
    r#"{"type":"reject","id":0}"#,
];

#[test]
fn every_message_is_refused_to_a_role_without_its_permission() {
    let dir = temp("perm");
    let (auth, [cell, op, obs]) = tokens(&dir);
    let journal = dir.join("run.jsonl");
    let serve = Serve::start(&[
        "--listen",
        "127.0.0.1:0",
        "--auth",
        auth.to_str().unwrap(),
        "--journal",
        journal.to_str().unwrap(),
    ]);
    // Without a token, with a wrong one, or claiming another role: refused, closed.
    for (extra, why) in [
        (String::new(), "asks for a token"),
        (token("0123"), "not valid"),
        (
            format!(r#"{},"role":"operator""#, token(&obs)),
            "not `operator`",
        ),
        (r#","role":"cell""#.to_string(), "asks for a token"),
    ] {
        let (mut c, v) = Client::hello(&serve.addr, &extra);
        assert_eq!(v["type"], "error", "{extra}: {v}");
        assert!(v["message"].as_str().unwrap().contains(why), "{extra}: {v}");
        assert!(c.recv().is_none(), "{extra}: the connection stays open");
    }
    let (mut watcher, v) = Client::hello(&serve.addr, &token(&obs));
    assert_eq!(v["of"], "hello", "{v}");
    let state = |c: &mut Client| {
        c.send(r#"{"type":"query","what":"state"}"#);
        c.until("state").pop().unwrap()
    };
    let before = state(&mut watcher);
    // Each role tries what it may not: every operator message and every event.
    let (mut oper, _) = Client::hello(&serve.addr, &token(&op));
    let mut refused = 0;
    for (who, c, lines, need) in [
        (
            "observer",
            &mut watcher,
            OPERATOR_MESSAGES.to_vec(),
            "operator",
        ),
        (
            "observer",
            &mut Client::hello(&serve.addr, &token(&obs)).0,
            EVENTS.to_vec(),
            "cell",
        ),
        ("operator", &mut oper, EVENTS.to_vec(), "cell"),
    ] {
        for line in lines {
            let v = c.ask(line);
            let m = v["message"].as_str().unwrap_or_default();
            assert!(
                m.contains(&format!("permission denied: the role `{who}`"))
                    && m.contains(&format!("only the {need} may")),
                "{who} {line}: {v}"
            );
            refused += 1;
        }
    }
    assert_eq!(
        state(&mut watcher),
        before,
        "a refused message changed the state"
    );
    // The cell may not act as an operator either.
    let (mut c, v) = Client::hello(
        &serve.addr,
        &format!(r#"{},"cell":"underbody""#, token(&cell)),
    );
    assert_eq!(v["of"], "hello", "{v}");
    for line in &OPERATOR_MESSAGES[..3] {
        let v = c.ask(line);
        assert!(
            v["message"]
                .as_str()
                .unwrap()
                .contains("the role `cell` may not send"),
            "{v}"
        );
        refused += 1;
    }
    drop(c);
    // The operator may.
    let v = oper.ask(OPERATOR_MESSAGES[0]);
    assert_eq!(
        (v["type"].as_str(), v["of"].as_str()),
        (Some("ack"), Some("pause")),
        "{v}"
    );
    let v = oper.ask(OPERATOR_MESSAGES[1]);
    assert_eq!(v["of"], "resume", "{v}");
    // Everything refused is journaled, with role and connection; no token anywhere.
    std::thread::sleep(Duration::from_millis(200));
    let j = std::fs::read_to_string(&journal).unwrap();
    let ops: Vec<Value> = j
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|v| v["dir"] == "op")
        .collect();
    let refusals = ops
        .iter()
        .filter(|v| v["msg"]["refused"].is_string())
        .count();
    assert_eq!(refusals, refused + 4, "{ops:#?}");
    assert!(
        ops.iter()
            .all(|v| v["msg"]["by"].as_str().unwrap().contains("connection"))
    );
    assert!(
        ops.iter()
            .any(|v| v["msg"]["type"] == "pause" && v["msg"]["role"] == "operator")
    );
    let log = serve.log().join("\n");
    for t in [&cell, &op, &obs] {
        assert!(
            !j.contains(t.as_str()) && !log.contains(t.as_str()),
            "a token was written"
        );
    }
    // And the cell's token runs the twin.
    let t = twin(
        &serve.addr,
        &[
            "--speed",
            "1e9",
            "--cycles",
            "5",
            "--token-file",
            dir.join("cell.token").to_str().unwrap(),
        ],
    );
    let (code, s, err) = summary(t);
    assert_eq!((code, s["violations"].as_u64()), (0, Some(0)), "{s} {err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Lines of an observer until `pred` holds for one; all of them.
fn watch_until(c: &mut Client, pred: impl Fn(&Value) -> bool) -> Vec<Value> {
    let mut got = Vec::new();
    loop {
        let v = c
            .recv()
            .unwrap_or_else(|| panic!("closed; read {} lines", got.len()));
        let done = pred(&v);
        got.push(v);
        if done {
            return got;
        }
    }
}

#[test]
fn pause_resume_stop_and_a_restart_resumes_paused() {
    let dir = temp("pause");
    let journal = dir.join("run.jsonl");
    let args = [
        "--listen",
        "127.0.0.1:0",
        "--journal",
        journal.to_str().unwrap(),
    ];
    let serve = Serve::start(&args);
    let t = twin(
        &serve.addr,
        &["--speed", "2000", "--cycles", "100000", "--timeout", "30"],
    );
    let (mut op, _) = Client::hello(&serve.addr, r#","role":"operator""#);
    watch_until(&mut op, |v| v["type"] == "cycle" && v["cycle"] == 2);
    op.send(r#"{"type":"pause"}"#);
    let seen = watch_until(&mut op, |v| v["type"] == "ack" && v["of"] == "pause");
    assert!(
        seen.iter()
            .any(|v| v["type"] == "run" && v["state"] == "paused"),
        "{seen:?}"
    );
    // Motions under way finish; nothing new is commanded.
    op.wr
        .set_read_timeout(Some(Duration::from_millis(1500)))
        .unwrap();
    let mut quiet = Vec::new();
    while let Some(v) = op.recv() {
        quiet.push(v);
    }
    assert!(
        quiet.iter().all(|v| v["type"] != "command"),
        "commands while paused: {quiet:?}"
    );
    op.wr
        .set_read_timeout(Some(Duration::from_secs(20)))
        .unwrap();
    op.send(r#"{"type":"query","what":"state"}"#);
    let st = op.until("state").pop().unwrap();
    assert_eq!(st["run"], "paused", "{st}");
    // A restart (kill -9) resumes paused: the journal keeps the operator's pause.
    drop(serve);
    let addr = {
        let serve = Serve::start(&[
            "--listen",
            "127.0.0.1:0",
            "--journal",
            journal.to_str().unwrap(),
        ]);
        let (mut op, v) = Client::hello(&serve.addr, r#","role":"operator""#);
        assert_eq!(v["of"], "hello");
        op.send(r#"{"type":"query","what":"state"}"#);
        assert_eq!(op.until("state").pop().unwrap()["run"], "paused");
        // The twin plays against the restarted executor from its journal.
        let t2 = twin(
            &serve.addr,
            &["--speed", "2000", "--cycles", "100000", "--timeout", "30"],
        );
        let c0 = serve.cycles();
        std::thread::sleep(Duration::from_millis(500));
        assert_eq!(serve.cycles(), c0, "cycles while paused");
        let v = op.ask(r#"{"type":"resume"}"#);
        assert_eq!(v["of"], "resume", "{v}");
        watch_until(&mut op, |v| v["type"] == "cycle");
        // Stop at the end of the cycle: it finishes, then nothing more is sent.
        op.send(r#"{"type":"stop","at":"cycle_end"}"#);
        let seen = watch_until(&mut op, |v| v["type"] == "run" && v["state"] == "stopped");
        assert!(
            seen.iter()
                .any(|v| v["type"] == "run" && v["state"] == "stopping"),
            "{seen:?}"
        );
        let cycle_at = seen.iter().rposition(|v| v["type"] == "cycle").unwrap();
        assert_eq!(
            cycle_at,
            seen.len() - 2,
            "the stop took effect at a cycle's end: {seen:?}"
        );
        op.wr
            .set_read_timeout(Some(Duration::from_millis(1000)))
            .unwrap();
        while let Some(v) = op.recv() {
            assert_ne!(v["type"], "command", "a command after the stop");
        }
        let mut t2 = t2;
        let _ = t2.kill();
        let _ = t2.wait();
        serve.addr.clone()
    };
    let mut t = t;
    let _ = t.kill();
    let _ = t.wait();
    assert!(!addr.is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_thousand_connection_attempts_do_not_change_the_cycles() {
    let run = |flood: bool| -> (Value, usize, u64, u64) {
        let serve = Serve::start(&["--listen", "127.0.0.1:0", "--max-connections", "16"]);
        let t = twin(
            &serve.addr,
            &[
                "--speed", "200", "--cycles", "50", "--seed", "3", "--noise", "0.2",
            ],
        );
        // Let the twin take the cell's place first.
        let t0 = Instant::now();
        while serve.cycles() == 0 && t0.elapsed() < Duration::from_secs(20) {
            std::thread::sleep(Duration::from_millis(20));
        }
        let mut errors = 0;
        let mut peak = (0, 0);
        if flood {
            let mut open = Vec::new();
            for i in 0..1000 {
                let Ok(mut s) = TcpStream::connect(&serve.addr) else {
                    continue;
                };
                if i % 2 == 0 {
                    let _ = s.write_all(br#"{"type":"hel"#); // half a line, never finished
                }
                open.push(s);
                if i % 100 == 99 {
                    let (r, th) = serve.rss_kib_and_threads();
                    peak = (peak.0.max(r), peak.1.max(th));
                }
            }
            for mut s in open {
                let _ = s.set_read_timeout(Some(Duration::from_secs(10)));
                let mut text = String::new();
                let _ = s.read_to_string(&mut text);
                if text.contains("too many connections") || text.contains("no hello within") {
                    errors += 1;
                }
            }
        }
        let (code, s, err) = summary(t);
        assert_eq!((code, s["violations"].as_u64()), (0, Some(0)), "{s} {err}");
        (s, errors, peak.0, peak.1)
    };
    let (quiet, _, _, _) = run(false);
    let (flooded, errors, rss, threads) = run(true);
    assert_eq!(
        quiet["mean_cycle_s"], flooded["mean_cycle_s"],
        "{quiet} {flooded}"
    );
    assert_eq!(quiet["cycles"], 50);
    // Every one of the 1000 got its error line: refused at once, or no hello in 5 s.
    assert_eq!(errors, 1000, "error lines");
    assert!(threads <= 2 * 16 + 16, "{threads} threads");
    assert!(rss < 200 * 1024, "{rss} KiB resident");
    eprintln!("flood: peak {rss} KiB resident, {threads} threads");
}

#[test]
fn an_observer_that_reads_nothing_is_cut_off_and_the_cell_runs_on() {
    let serve = Serve::start(&["--listen", "127.0.0.1:0"]);
    let mut lazy = Client::connect(&serve.addr);
    lazy.send(r#"{"type":"hello","protocol":1,"role":"observer"}"#);
    let t = twin(
        &serve.addr,
        &["--speed", "1e9", "--cycles", "100000", "--timeout", "30"],
    );
    let t0 = Instant::now();
    while !serve.log().iter().any(|l| l.contains("dropped")) {
        assert!(
            // Loopback's socket buffers take many lines before the queue fills;
            // on a loaded machine the cell makes them slowly.
            t0.elapsed() < Duration::from_secs(150),
            "the observer was never cut off"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    let at = serve.cycles();
    while serve.cycles() < at + 20 {
        assert!(
            t0.elapsed() < Duration::from_secs(180),
            "the cell did not run on"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    // Its end: everything queued, then the error saying why.
    let mut last = None;
    while let Some(v) = lazy.recv() {
        last = Some(v);
    }
    let last = last.unwrap();
    assert_eq!(last["type"], "error", "{last}");
    assert!(
        last["message"].as_str().unwrap().contains("cut off"),
        "{last}"
    );
    let mut t = t;
    let _ = t.kill();
    let _ = t.wait();
}

#[test]
fn tls_with_the_right_ca_and_the_wrong_one() {
    let dir = temp("tls");
    let (ca, cert, key, other) = certificates(&dir);
    let serve = Serve::start(&[
        "--listen",
        "127.0.0.1:0",
        "--tls-cert",
        cert.to_str().unwrap(),
        "--tls-key",
        key.to_str().unwrap(),
    ]);
    let (code, s, err) = summary(twin(
        &serve.addr,
        &[
            "--speed",
            "1e9",
            "--cycles",
            "10",
            "--tls-ca",
            ca.to_str().unwrap(),
        ],
    ));
    assert_eq!(
        (code, s["violations"].as_u64(), s["cycles"].as_u64()),
        (0, Some(0), Some(10)),
        "{s} {err}"
    );
    let (code, s, err) = summary(twin(
        &serve.addr,
        &[
            "--speed",
            "1e9",
            "--cycles",
            "10",
            "--tls-ca",
            other.to_str().unwrap(),
            "--timeout",
            "2",
        ],
    ));
    assert_ne!(code, 0, "{s}");
    assert!(
        err.contains("certificate") || s.to_string().contains("certificate"),
        "{err} {s}"
    );
    // A plain client gets no protocol from a TLS port.
    let mut plain = Client::connect(&serve.addr);
    plain
        .wr
        .set_read_timeout(Some(Duration::from_secs(3)))
        .unwrap();
    plain.send(r#"{"type":"hello","protocol":1,"role":"observer"}"#);
    let mut buf = String::new();
    let _ = plain.rd.read_line(&mut buf);
    assert!(!buf.contains("welcome"), "{buf}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_plant_address_needs_tokens_and_tls_or_insecure() {
    let out = Command::new(CELLC)
        .arg("serve")
        .arg(underbody())
        .args(["--listen", "0.0.0.0:0"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("not a loopback address") && err.contains("--auth and TLS"),
        "{err}"
    );
    let serve = Serve::start(&["--listen", "0.0.0.0:0", "--insecure"]);
    assert!(
        serve
            .log()
            .iter()
            .any(|l| l.starts_with("warning: listening on 0.0.0.0:0 without")),
        "{:?}",
        serve.log()
    );
    let out = Command::new(CELLC)
        .args(["serve", "--new-token", "admin"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a role"));
}
