//! End-to-end tests of `cellc bridge opcua` against a real OPC UA server that cellc
//! did not write: Python's `asyncua`, with robot controllers played behind it by
//! `tests/opcua/controllers.py` (its own namespace URI and NodeIds, and one robot's
//! `Phase` under the browse name `State`, so that the map's override is used). The
//! Python is `CELLC_PYTHON` or the workspace's `.venv` (scripts/test installs asyncua
//! there). `cellc serve`, the bridge and the server run as real processes on loopback.
//!
//! - 25 underbody cycles with interruptions, rejected commands and a malformed `Phase`,
//!   the server killed and started again after 10 cycles and the bridge after 17:
//!   every task done once per cycle in the executor's journal, nothing refused by the
//!   executor, the bridge's state changes seen by an observer.
//! - Wrong maps refused before any command, naming the robot, the node and what was
//!   found there.
//! - Basic256Sha256 SignAndEncrypt with the certificate of `--make-cert` and a
//!   password; a server that demands it refuses `None`, a wrong password and a
//!   certificate it does not trust, each with a clear message.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

#[path = "bridge_common.rs"]
mod common;
use common::*;

const ROBOTS: &str = "R00,R01,R02,R03";
const TASKS: &str = "t0,t1,t2,t3,t4,t5,t6,t7,t8,t9,t10,t11";

fn python() -> PathBuf {
    let p = std::env::var_os("CELLC_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python"));
    let ok = Command::new(&p)
        .args(["-c", "import asyncua"])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        ok,
        "no Python with asyncua at {}: run ./scripts/test (or set CELLC_PYTHON)",
        p.display()
    );
    p
}

/// The asyncua server with its robots.
struct Plc {
    child: Option<Child>,
    args: Vec<String>,
    port: u16,
    out: Lines,
}

impl Plc {
    fn start(dir: &Path, extra: &[&str]) -> Plc {
        let port = free_port();
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("opcua/controllers.py");
        let mut args = vec![
            script.display().to_string(),
            "--port".into(),
            port.to_string(),
            "--robots".into(),
            ROBOTS.into(),
            "--tasks".into(),
            TASKS.into(),
            "--state".into(),
            dir.join("plc-state.json").display().to_string(),
            "--state-name".into(),
            "R01".into(),
        ];
        args.extend(extra.iter().map(|s| s.to_string()));
        let mut p = Plc {
            child: None,
            args,
            port,
            out: Lines::default(),
        };
        p.restart();
        p
    }

    fn restart(&mut self) {
        let mut child = Command::new(python())
            .args(&self.args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let lines = gather(child.stdout.take().unwrap());
        self.child = Some(child);
        wait_for("the OPC UA server to listen", 30, || {
            lines.lock().unwrap().iter().any(|l| l == "listening")
        });
        self.out = lines;
    }

    fn kill9(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    fn signal(&self, sig: &str) {
        if let Some(c) = &self.child {
            let _ = Command::new("kill")
                .args([sig, &c.id().to_string()])
                .status();
        }
    }

    fn endpoint(&self) -> String {
        format!("opc.tcp://127.0.0.1:{}/plc/", self.port)
    }

    /// `Start` calls the server has answered so far.
    fn starts(&self) -> usize {
        self.out
            .lock()
            .unwrap()
            .iter()
            .filter(|l| l.starts_with("start "))
            .count()
    }
}

impl Drop for Plc {
    fn drop(&mut self) {
        self.kill9();
    }
}

/// A map of the four robots on `endpoint` (`ns=2` is the server's first own
/// namespace), with `extra` keys before the robots and R01's `Phase` by NodeId.
fn map_text(endpoint: &str, extra: &str) -> String {
    let mut s = format!("endpoint = \"{endpoint}\"\n{extra}\n");
    for (i, r) in ROBOTS.split(',').enumerate() {
        s += &format!("[robots.{r}]\nobject = \"ns=2;s=PLC/Robots/{r}\"\n");
        if r == "R01" {
            s += &format!("phase = \"ns=2;i={}\"\n", 7000 + 10 * i);
        }
    }
    s
}

fn bridge(addr: &str, map: &Path) -> Proc {
    Proc::spawn(
        &[
            "bridge",
            "opcua",
            "--serve",
            addr,
            "--map",
            map.to_str().unwrap(),
        ],
        false,
    )
}

/// Run `cellc bridge opcua` until it stops: exit code and stderr.
fn bridge_refused(addr: &str, map: &Path) -> (Option<i32>, String) {
    let mut p = bridge(addr, map);
    p.wait_exit(30)
}

/// Count each kind of event and each task's `done` in a journal.
fn journal(path: &Path) -> (BTreeMap<String, u64>, BTreeMap<String, u64>) {
    let text = std::fs::read_to_string(path).unwrap();
    let (mut kinds, mut done) = (BTreeMap::new(), BTreeMap::new());
    for l in text.lines().skip(1) {
        let v: Value = serde_json::from_str(l).unwrap();
        let kind = v["msg"]["type"].as_str().unwrap_or_default().to_string();
        if kind == "done" {
            *done
                .entry(v["msg"]["task"].as_str().unwrap().to_string())
                .or_insert(0) += 1;
        }
        *kinds.entry(kind).or_insert(0) += 1;
    }
    (kinds, done)
}

/// 25 cycles through the asyncua server, killed and started again after 10.
#[test]
fn opcua_through_a_server_restart() {
    let dir = scratch("opcua-restart");
    let mut plc = Plc::start(
        &dir,
        &["--interrupt", "0.04", "--reject", "0.02", "--seed", "5"],
    );
    let map = dir.join("map.toml");
    std::fs::write(&map, map_text(&plc.endpoint(), "")).unwrap();
    let journal_path = dir.join("run.jsonl");
    let (serve, addr) = serve(&journal_path);
    let mut obs = Observer::connect(&addr);
    let started = Instant::now();
    let bridge_p = bridge(&addr, &map);
    let logs = |b: &Proc, s: &Proc| {
        format!(
            "bridge:\n{}\nserve:\n{}",
            b.log().join("\n"),
            s.log().join("\n")
        )
    };
    let until = Instant::now() + Duration::from_secs(60);
    while obs.cycles() < 2 {
        assert!(Instant::now() < until, "{}", logs(&bridge_p, &serve));
        std::thread::sleep(Duration::from_millis(20));
    }
    // A Phase no robot has: logged and counted, never an event.
    plc.signal("-USR1");
    wait_for("cycle 10", 60, || obs.cycles() >= 10);
    plc.kill9();
    std::thread::sleep(Duration::from_secs(2));
    plc.restart();
    // And the bridge itself killed and started again: it learns the executor's view
    // and compares the server's values with it.
    wait_for("cycle 17", 60, || obs.cycles() >= 17);
    let first = bridge_p.log().join("\n");
    drop(bridge_p);
    std::thread::sleep(Duration::from_millis(300));
    let bridge_p = bridge(&addr, &map);
    let until = Instant::now() + Duration::from_secs(90);
    while obs.cycles() < 25 {
        assert!(Instant::now() < until, "{}", logs(&bridge_p, &serve));
        std::thread::sleep(Duration::from_millis(20));
    }
    // No more events: the journal is final.
    plc.signal("-TERM");
    std::thread::sleep(Duration::from_millis(500));
    let cycles = obs.state()["cycle"].as_u64().unwrap();
    assert!(cycles >= 25, "{cycles}");
    let (kinds, done) = journal(&journal_path);
    assert_eq!(done.len(), 12, "{done:?}");
    // Every task done once per cycle (the last, unfinished one at most once more).
    assert!(
        done.values().all(|&n| n == cycles || n == cycles + 1),
        "{cycles} cycles: {done:?}\n{}",
        logs(&bridge_p, &serve)
    );
    for k in ["interrupted", "repaired", "reject"] {
        assert!(kinds.get(k).is_some_and(|&n| n > 0), "no {k}: {kinds:?}");
    }
    let refused = refusals(&serve);
    assert!(refused.is_empty(), "{refused:?}");
    let blog = bridge_p.log().join("\n");
    assert!(
        first.contains("bad input #1 (malformed)") && first.contains("Dancing"),
        "{first}"
    );
    assert!(
        blog.contains("reconciled with the executor's state: cycle 1"),
        "{blog}"
    );
    let blog = format!("{first}\n{blog}");
    let states = obs.bridge_states();
    for st in ["connected", "unreachable", "reconnected", "error"] {
        assert!(
            states.contains(&("controllers".into(), st.into())),
            "{st}: {states:?}\n{blog}"
        );
    }
    // The bad Phase value reached the observers as the bridge's error, with the input.
    assert!(
        obs.messages("bridge")
            .iter()
            .any(|b| b["state"] == "error" && b["detail"].as_str().unwrap().contains("Dancing")),
        "{:?}",
        obs.messages("bridge")
    );
    eprintln!(
        "restart run (OPC UA, asyncua controllers): {cycles} cycles, tasks done {}..{} times, \
         events {kinds:?}, server restarts 1, bridge restarts 1, mean cycle {:.3} s, \
         wall {:.1} s",
        done.values().min().unwrap(),
        done.values().max().unwrap(),
        obs.mean_cycle_s(),
        started.elapsed().as_secs_f64()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A map that does not fit the server or the cell is refused before any command, with
/// the robot, the node and what was found.
#[test]
fn a_wrong_opcua_map_is_refused_before_any_command() {
    let dir = scratch("opcua-maps");
    let plc = Plc::start(&dir, &[]);
    let journal_path = dir.join("run.jsonl");
    let (_serve, addr) = serve(&journal_path);
    let ep = plc.endpoint();
    let good = map_text(&ep, "");
    let cases: Vec<(String, Vec<&str>)> = vec![
        (
            good.replace("PLC/Robots/R02\"", "PLC/Robots/R09\""),
            vec!["robot `R02`", "ns=2;s=PLC/Robots/R09", "does not exist"],
        ),
        (
            good.replace("phase = \"ns=2;i=7010\"\n", ""),
            vec!["robot `R01`", "no child with browse name `Phase`", "State"],
        ),
        (
            good.replace(
                "object = \"ns=2;s=PLC/Robots/R03\"\n",
                "object = \"ns=2;s=PLC/Robots/R03\"\nat = \"i=2259\"\n",
            ),
            vec![
                "robot `R03`",
                "`at` `i=2259`",
                "data type i=852",
                "not String",
            ],
        ),
        (
            good.replace(
                "object = \"ns=2;s=PLC/Robots/R00\"\n",
                "object = \"ns=2;s=PLC/Robots/R00\"\nphase = \"ns=2;i=7002\"\n",
            ),
            vec![
                "robot `R00`",
                "`phase` `ns=2;i=7002`",
                "a Method, not a Variable",
            ],
        ),
        (
            good.replace("[robots.R03]\nobject = \"ns=2;s=PLC/Robots/R03\"\n", ""),
            vec!["has no `[robots.NAME]` for R03"],
        ),
        (
            good.clone() + "[robots.R09]\nobject = \"ns=2;s=PLC/Robots/R00\"\n",
            vec!["names R09, which the cell does not have"],
        ),
        (
            map_text(&ep, "security = \"Basic256Sha256:Sign\""),
            vec!["needs `certificate` and `private_key`", "--make-cert"],
        ),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        let map = dir.join(format!("map{i}.toml"));
        std::fs::write(&map, text).unwrap();
        let (code, err) = bridge_refused(&addr, &map);
        assert_eq!(code, Some(2), "{text}\n{err}");
        for w in want {
            assert!(err.contains(w), "case {i}: want {w}:\n{err}");
        }
    }
    // No command reached the server (the executor journals the ones it sent), and no
    // event the executor.
    assert_eq!(plc.starts(), 0);
    let (kinds, _) = journal(&journal_path);
    assert!(kinds.keys().all(|k| k == "command"), "{kinds:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Basic256Sha256 SignAndEncrypt with the bridge's own certificate (`--make-cert`) and
/// a user name and password, against a server that demands all of it.
#[test]
fn opcua_sign_and_encrypt_with_a_password() {
    let dir = scratch("opcua-secure");
    let pki = dir.join("server-pki");
    std::fs::create_dir_all(pki.join("trusted")).unwrap();
    let make = |d: &str| {
        let out = Command::new(CELLC)
            .args(["bridge", "opcua", "--make-cert"])
            .arg(dir.join(d))
            .output()
            .unwrap();
        assert!(out.status.success(), "{out:?}");
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        assert!(text.contains("urn:cellc:bridge"), "{text}");
    };
    make("client");
    make("stranger");
    // The server trusts the bridge's certificate (DER in its trusted folder).
    let pem = std::fs::read_to_string(dir.join("client/cert.pem")).unwrap();
    let der_out = Command::new(python())
        .args([
            "-c",
            "import sys, ssl; sys.stdout.buffer.write(ssl.PEM_cert_to_DER_cert(sys.stdin.read()))",
        ])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .and_then(|mut c| {
            use std::io::Write;
            c.stdin.take().unwrap().write_all(pem.as_bytes())?;
            c.wait_with_output()
        })
        .unwrap();
    std::fs::write(pki.join("trusted/client.der"), der_out.stdout).unwrap();
    let plc = Plc::start(
        &dir,
        &[
            "--secure",
            pki.to_str().unwrap(),
            "--user",
            "cell:s3cret-plc",
            "--interrupt",
            "0",
        ],
    );
    std::fs::write(dir.join("opcua.pass"), "s3cret-plc\n").unwrap();
    std::fs::write(dir.join("wrong.pass"), "not-it\n").unwrap();
    let secure = |cert: &str, pass: &str| {
        format!(
            "security = \"Basic256Sha256:SignAndEncrypt\"\ncertificate = \"{cert}/cert.pem\"\n\
             private_key = \"{cert}/key.pem\"\nserver_certificate = \"server-pki/server-cert.der\"\n\
             user = \"cell\"\npassword_file = \"{pass}\"\n"
        )
    };
    let journal_path = dir.join("run.jsonl");
    let (serve, addr) = serve(&journal_path);
    let mut obs = Observer::connect(&addr);
    let map = dir.join("map.toml");
    std::fs::write(
        &map,
        map_text(&plc.endpoint(), &secure("client", "opcua.pass")),
    )
    .unwrap();
    let b = bridge(&addr, &map);
    let until = Instant::now() + Duration::from_secs(60);
    while obs.cycles() < 3 {
        assert!(
            Instant::now() < until,
            "bridge:\n{}\nserve:\n{}",
            b.log().join("\n"),
            serve.log().join("\n")
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(obs.state()["cycle"].as_u64().unwrap() >= 3);
    drop(b);
    let refused = |extra: String, want: &[&str]| {
        std::fs::write(&map, map_text(&plc.endpoint(), &extra)).unwrap();
        let (code, err) = bridge_refused(&addr, &map);
        assert_eq!(code, Some(2), "{extra}\n{err}");
        for w in want {
            assert!(err.contains(w), "{extra}: want {w}:\n{err}");
        }
    };
    // No security: the server offers none.
    refused(
        String::new(),
        &["offers no endpoint with security None", "SignAndEncrypt"],
    );
    refused(
        secure("client", "wrong.pass"),
        &["refused the bridge", "user name or password"],
    );
    refused(
        secure("stranger", "opcua.pass"),
        &["refused the bridge", "certificate"],
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The whole chain on one machine: `cellc twin --opcua-server` plays the controllers
/// (with ±30 % durations, 4 % interruptions, refused commands and its own safety
/// check), the bridge drives them for `cellc serve`. After 10 cycles the twin's server
/// goes away for 2 s while the robots go on (`--outage 10:2`); after 17 the bridge is
/// killed (SIGKILL) and started again.
#[test]
fn opcua_through_the_twin_with_an_outage_and_a_killed_bridge() {
    let dir = scratch("opcua-twin");
    let cell = underbody();
    let cycles = 25u64;
    let n = cycles.to_string();
    let mut twin = Proc::spawn(
        &[
            "twin",
            cell.to_str().unwrap(),
            "--opcua-server",
            "127.0.0.1:0",
            "--outage",
            "10:2",
            "--speed",
            "25",
            "--noise",
            "0.3",
            "--interrupt",
            "0.04",
            "--seed",
            "3",
            "--faults",
            "reject=0.02",
            "--cycles",
            &n,
            "--timeout",
            "30",
            "--json",
        ],
        true,
    );
    // The map the twin prints for the bridge.
    let mut map = String::new();
    wait_for("the twin's map", 30, || {
        let log = twin.log();
        let Some(i) = log.iter().position(|l| l.starts_with("endpoint = ")) else {
            return false;
        };
        let lines: Vec<&String> = log[i..].iter().take_while(|l| !l.is_empty()).collect();
        if lines.len() < 9 {
            return false;
        }
        map = lines.iter().map(|l| format!("{l}\n")).collect();
        true
    });
    let map_path = dir.join("map.toml");
    std::fs::write(&map_path, &map).unwrap();
    let journal_path = dir.join("run.jsonl");
    let (serve, addr) = serve(&journal_path);
    let mut obs = Observer::connect(&addr);
    let started = Instant::now();
    let mut b = bridge(&addr, &map_path);
    wait_for("cycle 17", 90, || obs.cycles() >= 17);
    let first = b.log().join("\n");
    b.kill9();
    std::thread::sleep(Duration::from_millis(300));
    b = bridge(&addr, &map_path);
    let (code, text) = twin.output();
    let logs = || {
        format!(
            "twin:\n{}\nbridge before its kill:\n{first}\nbridge after:\n{}\nserve:\n{}",
            twin.log().join("\n"),
            b.log().join("\n"),
            serve.log().join("\n")
        )
    };
    let s: Value =
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("twin summary ({e}): {}", logs()));
    assert_eq!(s["violations"], 0, "{s}\n{}", logs());
    assert_eq!(
        (code, &s["cycles"]),
        (Some(0), &Value::from(cycles)),
        "{s}\n{}",
        logs()
    );
    assert_eq!(s["reconnects"], 1, "{s}");
    wait_for("the executor's last cycle", 20, || obs.cycles() >= cycles);
    assert_eq!(obs.state()["cycle"], cycles, "{}", logs());
    let (kinds, done) = journal(&journal_path);
    assert_eq!(done.len(), 12, "{done:?}");
    assert!(done.values().all(|&n| n == cycles), "{done:?}\n{}", logs());
    for k in ["interrupted", "repaired", "reject"] {
        assert!(kinds.get(k).is_some_and(|&n| n > 0), "no {k}: {kinds:?}");
    }
    let refused = refusals(&serve);
    assert!(refused.is_empty(), "{refused:?}");
    assert!(
        b.log()
            .join("\n")
            .contains("reconciled with the executor's state"),
        "{}",
        logs()
    );
    let states = obs.bridge_states();
    for st in ["connected", "unreachable", "reconnected"] {
        assert!(
            states.contains(&("controllers".into(), st.into())),
            "{st}: {states:?}\n{}",
            logs()
        );
    }
    // The figures of the run (`cargo test --test opcua -- --nocapture` shows them).
    eprintln!(
        "restart run (OPC UA, twin): {} cycles, executor {}, violations {}, \
         interruptions {}, rejected {}, commands {}, events {}, server outages {}, \
         bridge restarts 1, mean cycle {:.3} s (executor {:.3} s), wall {:.1} s",
        s["cycles"],
        obs.cycles(),
        s["violations"],
        s["interruptions"],
        s["rejected"],
        s["commands"],
        s["events"],
        s["reconnects"],
        s["mean_cycle_s"].as_f64().unwrap_or(0.0),
        obs.mean_cycle_s(),
        started.elapsed().as_secs_f64()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
