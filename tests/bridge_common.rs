//! What the end-to-end tests of `cellc bridge` share (tests/bridge.rs for MQTT,
//! tests/opcua.rs for OPC UA): free ports, scratch folders, `cellc` child processes
//! with their stderr gathered, `cellc serve` on a free port, and an observer of the
//! executor. Each test file uses a part of it.

#![allow(dead_code)]

use std::io::{BufRead, BufReader, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::Value;

pub const CELLC: &str = env!("CARGO_BIN_EXE_cellc-e2e");

pub fn underbody() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/underbody.cell")
}

pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cellc-bridge-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The lines a child writes to a pipe, gathered by a thread.
pub type Lines = Arc<Mutex<Vec<String>>>;

pub fn gather(r: impl std::io::Read + Send + 'static) -> Lines {
    let lines: Lines = Arc::default();
    let sink = lines.clone();
    std::thread::spawn(move || {
        for l in BufReader::new(r).lines() {
            let Ok(l) = l else { break };
            sink.lock().unwrap().push(l);
        }
    });
    lines
}

pub fn wait_for(what: &str, secs: u64, mut f: impl FnMut() -> bool) {
    let until = Instant::now() + Duration::from_secs(secs);
    while !f() {
        assert!(Instant::now() < until, "gave up waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A child process killed when the test ends, with its stderr's lines.
pub struct Proc {
    pub child: Child,
    pub err: Lines,
}

impl Proc {
    pub fn spawn(args: &[&str], stdout: bool) -> Proc {
        let mut child = Command::new(CELLC)
            .args(args)
            .stdin(Stdio::null())
            .stdout(if stdout {
                Stdio::piped()
            } else {
                Stdio::null()
            })
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let err = gather(child.stderr.take().unwrap());
        Proc { child, err }
    }

    pub fn log(&self) -> Vec<String> {
        self.err.lock().unwrap().clone()
    }

    /// Read the process's stdout (spawned with it piped) to its end, then wait for it:
    /// the exit code and the text.
    pub fn output(&mut self) -> (Option<i32>, String) {
        let out = self.child.stdout.take().expect("stdout piped");
        let mut text = String::new();
        std::io::Read::read_to_string(&mut std::io::BufReader::new(out), &mut text).unwrap();
        (self.child.wait().unwrap().code(), text)
    }

    /// Wait (at most `secs`) for the process to end by itself: its exit code and its
    /// stderr.
    pub fn wait_exit(&mut self, secs: u64) -> (Option<i32>, String) {
        let until = std::time::Instant::now() + std::time::Duration::from_secs(secs);
        let code = loop {
            if let Some(st) = self.child.try_wait().unwrap() {
                break st.code();
            }
            assert!(
                std::time::Instant::now() < until,
                "the process did not stop:\n{}",
                self.log().join("\n")
            );
            std::thread::sleep(std::time::Duration::from_millis(20));
        };
        // The last lines of its stderr, read by the gathering thread.
        std::thread::sleep(std::time::Duration::from_millis(100));
        (code, self.log().join("\n"))
    }

    pub fn kill9(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill9();
    }
}

pub fn serve(journal: &Path) -> (Proc, String) {
    serve_with(journal, &[])
}

/// The events `serve` refused, from its log (a second cell's refused hello aside):
/// none may reach it from a bridge.
pub fn refusals(serve: &Proc) -> Vec<String> {
    serve
        .log()
        .into_iter()
        .filter(|l| l.contains("refused") && !l.contains("another cell"))
        .collect()
}

/// `cellc serve` on a free port with `extra` options; its address.
pub fn serve_with(journal: &Path, extra: &[&str]) -> (Proc, String) {
    serve_on(journal, "127.0.0.1:0", extra)
}

/// `cellc serve` listening on `listen`; its address.
pub fn serve_on(journal: &Path, listen: &str, extra: &[&str]) -> (Proc, String) {
    let cell = underbody();
    let mut args = vec![
        "serve",
        cell.to_str().unwrap(),
        "--listen",
        listen,
        "--journal",
        journal.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let p = Proc::spawn(&args, false);
    let mut addr = String::new();
    wait_for("serve to listen", 20, || {
        addr = p
            .log()
            .iter()
            .find_map(|l| l.strip_prefix("serve: listening on "))
            .map(|a| a.trim_end_matches(" (TLS)").to_string())
            .unwrap_or_default();
        !addr.is_empty()
    });
    (p, addr)
}

/// An observer of the executor: every message it was sent.
pub struct Observer {
    pub wr: TcpStream,
    pub seen: Lines,
}

impl Observer {
    pub fn connect(addr: &str) -> Observer {
        let mut wr = TcpStream::connect(addr).unwrap();
        wr.write_all(b"{\"type\":\"hello\",\"protocol\":1,\"role\":\"observer\"}\n")
            .unwrap();
        let seen = gather(wr.try_clone().unwrap());
        Observer { wr, seen }
    }

    pub fn messages(&self, kind: &str) -> Vec<Value> {
        let seen = self.seen.lock().unwrap();
        seen.iter()
            .filter_map(|l| serde_json::from_str::<Value>(l).ok())
            .filter(|v| v["type"] == kind)
            .collect()
    }

    pub fn cycles(&self) -> u64 {
        self.messages("cycle")
            .iter()
            .filter_map(|c| c["cycle"].as_u64())
            .max()
            .unwrap_or(0)
    }

    /// The mean of the cycle times the executor told (`time_s` of its `cycle`
    /// messages), each cycle once.
    pub fn mean_cycle_s(&self) -> f64 {
        let mut by_cycle = std::collections::BTreeMap::new();
        for c in self.messages("cycle") {
            if let (Some(n), Some(t)) = (c["cycle"].as_u64(), c["time_s"].as_f64()) {
                by_cycle.insert(n, t);
            }
        }
        by_cycle.values().sum::<f64>() / by_cycle.len().max(1) as f64
    }

    /// The bridge's states told so far, as (side, state).
    pub fn bridge_states(&self) -> Vec<(String, String)> {
        self.messages("bridge")
            .iter()
            .map(|b| {
                (
                    b["side"].as_str().unwrap_or_default().into(),
                    b["state"].as_str().unwrap_or_default().into(),
                )
            })
            .collect()
    }

    /// The executor's `state` (asked now).
    pub fn state(&mut self) -> Value {
        let before = self.messages("state").len();
        self.wr
            .write_all(b"{\"type\":\"query\",\"what\":\"state\"}\n")
            .unwrap();
        wait_for("a state reply", 10, || {
            self.messages("state").len() > before
        });
        self.messages("state").pop().unwrap()
    }
}

/// The `done` events in an executor's journal.
pub fn dones(journal: &Path) -> usize {
    let text = std::fs::read_to_string(journal).unwrap_or_default();
    text.lines()
        .skip(1)
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|v| v["msg"]["type"] == "done")
        .count()
}
