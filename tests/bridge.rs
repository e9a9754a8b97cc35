//! End-to-end tests of `cellc bridge`: `cellc serve`, the bridge and `cellc twin`
//! (playing the controllers) as real processes, with Debian's `mosquitto` broker
//! between them, started by the test on a free loopback port with persistence on.
//! Each run plays 25 underbody cycles at 4 % interruptions and ±30 % durations, with
//! one side taken away after 10 cycles (the broker stopped for 2 s; the bridge killed
//! with SIGKILL and started again), and bad reports thrown in by hand. The twin checks
//! on its own that no conflicting motions overlapped and every task was done once per
//! cycle; the test checks the executor's cycle count and journal against it.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::Value;

const CELLC: &str = env!("CARGO_BIN_EXE_cellc-e2e");
const CYCLES: u64 = 25;

fn underbody() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/underbody.cell")
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cellc-bridge-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The lines a child writes to a pipe, gathered by a thread.
type Lines = Arc<Mutex<Vec<String>>>;

fn gather(r: impl std::io::Read + Send + 'static) -> Lines {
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

fn wait_for(what: &str, secs: u64, mut f: impl FnMut() -> bool) {
    let until = Instant::now() + Duration::from_secs(secs);
    while !f() {
        assert!(Instant::now() < until, "gave up waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Debian's mosquitto, with persistence in `dir`.
struct Mosquitto {
    child: Option<Child>,
    conf: PathBuf,
    port: u16,
}

impl Mosquitto {
    fn start(dir: &Path) -> Mosquitto {
        let port = free_port();
        let conf = dir.join("mosquitto.conf");
        let text = format!(
            "listener {port} 127.0.0.1\nallow_anonymous true\npersistence true\n\
             persistence_location {}/\nautosave_interval 1\nset_tcp_nodelay true\nuser root\nlog_dest file {}\n",
            dir.display(),
            dir.join("mosquitto.log").display()
        );
        std::fs::write(&conf, text).unwrap();
        let mut m = Mosquitto {
            child: None,
            conf,
            port,
        };
        m.restart();
        m
    }

    fn restart(&mut self) {
        let bin = std::env::var("CELLC_MOSQUITTO").unwrap_or_else(|_| "/usr/sbin/mosquitto".into());
        let child = Command::new(&bin)
            .arg("-c")
            .arg(&self.conf)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| {
                panic!("cannot start {bin} ({e}): install mosquitto (scripts/test does) or set CELLC_MOSQUITTO")
            });
        self.child = Some(child);
        let port = self.port;
        wait_for("mosquitto to listen", 10, || {
            TcpStream::connect(("127.0.0.1", port)).is_ok()
        });
    }

    /// SIGTERM: mosquitto saves its sessions and retained messages, then exits.
    fn stop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = Command::new("kill")
                .args(["-TERM", &c.id().to_string()])
                .status();
            let _ = c.wait();
        }
    }

    fn url(&self) -> String {
        format!("mqtt://127.0.0.1:{}", self.port)
    }
}

impl Drop for Mosquitto {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// A child process killed when the test ends, with its stderr's lines.
struct Proc {
    child: Child,
    err: Lines,
}

impl Proc {
    fn spawn(args: &[&str], stdout: bool) -> Proc {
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

    fn log(&self) -> Vec<String> {
        self.err.lock().unwrap().clone()
    }

    fn kill9(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill9();
    }
}

fn serve(journal: &Path) -> (Proc, String) {
    let cell = underbody();
    let args = [
        "serve",
        cell.to_str().unwrap(),
        "--listen",
        "127.0.0.1:0",
        "--journal",
        journal.to_str().unwrap(),
    ];
    let p = Proc::spawn(&args, false);
    let mut addr = String::new();
    wait_for("serve to listen", 20, || {
        addr = p
            .log()
            .iter()
            .find_map(|l| l.strip_prefix("serve: listening on ").map(str::to_string))
            .unwrap_or_default();
        !addr.is_empty()
    });
    (p, addr)
}

fn bridge(addr: &str, map: &Path) -> Proc {
    Proc::spawn(
        &[
            "bridge",
            "mqtt",
            "--serve",
            addr,
            "--map",
            map.to_str().unwrap(),
        ],
        false,
    )
}

/// An observer of the executor: every message it was sent.
struct Observer {
    wr: TcpStream,
    seen: Lines,
}

impl Observer {
    fn connect(addr: &str) -> Observer {
        let mut wr = TcpStream::connect(addr).unwrap();
        wr.write_all(b"{\"type\":\"hello\",\"protocol\":1,\"role\":\"observer\"}\n")
            .unwrap();
        let seen = gather(wr.try_clone().unwrap());
        Observer { wr, seen }
    }

    fn messages(&self, kind: &str) -> Vec<Value> {
        let seen = self.seen.lock().unwrap();
        seen.iter()
            .filter_map(|l| serde_json::from_str::<Value>(l).ok())
            .filter(|v| v["type"] == kind)
            .collect()
    }

    fn cycles(&self) -> u64 {
        self.messages("cycle")
            .iter()
            .filter_map(|c| c["cycle"].as_u64())
            .max()
            .unwrap_or(0)
    }

    /// The executor's `state` (asked now).
    fn state(&mut self) -> Value {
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

/// Publish raw payloads on the broker (a misbehaving controller).
fn publish(url: &str, msgs: &[(&str, &str)]) {
    let port: u16 = url.rsplit(':').next().unwrap().parse().unwrap();
    let o = rumqttc::MqttOptions::new(
        format!("cellc-test-bad-{}", std::process::id()),
        "127.0.0.1",
        port,
    );
    let (client, mut conn) = rumqttc::Client::new(o, 16);
    for (topic, payload) in msgs {
        client
            .publish(
                *topic,
                rumqttc::QoS::AtLeastOnce,
                false,
                payload.as_bytes().to_vec(),
            )
            .unwrap();
    }
    let mut acked = 0;
    for e in conn.iter() {
        match e {
            Ok(rumqttc::Event::Incoming(rumqttc::Packet::PubAck(_))) => acked += 1,
            Ok(_) => {}
            Err(e) => panic!("publishing to {url}: {e}"),
        }
        if acked == msgs.len() {
            break;
        }
    }
    let _ = client.disconnect();
}

/// How each run breaks a side after 10 cycles.
#[derive(Clone, Copy, PartialEq)]
enum Break {
    Broker,
    Bridge,
}

fn run(name: &str, brk: Break) {
    let dir = scratch(name);
    let mut broker = Mosquitto::start(&dir);
    let prefix = format!("cell/{name}");
    let map = dir.join("map.toml");
    std::fs::write(
        &map,
        format!(
            "broker = \"{}\"\nprefix = \"{prefix}\"\nclient_id = \"bridge-{name}\"\n",
            broker.url()
        ),
    )
    .unwrap();
    let journal = dir.join("run.jsonl");
    let (serve, addr) = serve(&journal);
    let mut obs = Observer::connect(&addr);
    let mut bridge_p = bridge(&addr, &map);
    let cell = underbody();
    let url = broker.url();
    let cycles = CYCLES.to_string();
    let mut twin = Proc::spawn(
        &[
            "twin",
            cell.to_str().unwrap(),
            "--mqtt",
            &url,
            "--prefix",
            &prefix,
            "--speed",
            "25",
            "--noise",
            "0.3",
            "--interrupt",
            "0.04",
            "--seed",
            "11",
            "--cycles",
            &cycles,
            "--timeout",
            "30",
            "--faults",
            "dup=0.05,malformed=0.02",
            "--json",
        ],
        true,
    );
    // Bad reports by hand, once the cell runs: none may reach the executor.
    wait_for("cycle 2", 60, || obs.cycles() >= 2);
    publish(
        &url,
        &[
            (
                &format!("{prefix}/R99/event"),
                "{\"type\":\"done\",\"robot\":\"R99\",\"task\":\"t1\",\"time\":1.0}",
            ),
            (
                &format!("{prefix}/R00/event"),
                "{\"type\":\"arrived\",\"robot\":\"R00\",\"at\":\"t99\",\"time\":1.0}",
            ),
            (&format!("{prefix}/R01/event"), "not json at all"),
            (
                &format!("{prefix}/R02/event"),
                "{\"type\":\"interrupted\",\"robot\":\"R02\",\"at\":\"home\",\"time\":1.0}",
            ),
        ],
    );
    wait_for("cycle 10", 60, || obs.cycles() >= 10);
    match brk {
        Break::Broker => {
            broker.stop();
            std::thread::sleep(Duration::from_secs(2));
            broker.restart();
        }
        Break::Bridge => {
            bridge_p.kill9();
            std::thread::sleep(Duration::from_millis(500));
            bridge_p = bridge(&addr, &map);
        }
    }
    let out = twin.child.stdout.take().unwrap();
    let mut text = String::new();
    std::io::Read::read_to_string(&mut BufReader::new(out), &mut text).unwrap();
    let code = twin.child.wait().unwrap().code();
    let s: Value = serde_json::from_str(&text)
        .unwrap_or_else(|e| panic!("twin summary ({e}): {text}\n{}", twin.log().join("\n")));
    let logs = || {
        format!(
            "bridge:\n{}\nserve:\n{}",
            bridge_p.log().join("\n"),
            serve.log().join("\n")
        )
    };
    assert_eq!(s["violations"], 0, "{s}\n{}", logs());
    assert_eq!(code, Some(0), "{s}\n{}", logs());
    assert_eq!(s["cycles"], CYCLES, "{s}");
    assert!(s["interruptions"].as_u64().unwrap() > 0, "{s}");
    // The executor's count is the twin's once the last events are through.
    wait_for("the executor's last cycle", 30, || obs.cycles() >= CYCLES);
    assert_eq!(obs.state()["cycle"], CYCLES, "{}", logs());
    // Every task done once per cycle, in the executor's journal too.
    let text = std::fs::read_to_string(&journal).unwrap();
    let mut done: BTreeMap<String, u64> = BTreeMap::new();
    for l in text.lines().skip(1) {
        let v: Value = serde_json::from_str(l).unwrap();
        if v["msg"]["type"] == "done" {
            *done
                .entry(v["msg"]["task"].as_str().unwrap().to_string())
                .or_default() += 1;
        }
    }
    assert_eq!(done.len(), 12, "{done:?}");
    assert!(done.values().all(|&n| n == CYCLES), "{done:?}");
    // No wrong event reached the executor; the bad ones were logged and counted.
    let refused: Vec<_> = serve
        .log()
        .into_iter()
        .filter(|l| l.contains("refused") && !l.contains("another cell"))
        .collect();
    assert!(refused.is_empty(), "{refused:?}");
    let blog = bridge_p.log().join("\n");
    match brk {
        Break::Broker => {
            for bad in [
                "(unknown robot)",
                "(unknown task)",
                "(malformed)",
                "(not applicable)",
            ] {
                assert!(
                    blog.contains(&format!("bad input #1 {bad}")),
                    "{bad}:\n{blog}"
                );
            }
            assert!(s["reconnects"].as_u64().unwrap() >= 1, "{s}");
            let states: Vec<(String, String)> = obs
                .messages("bridge")
                .iter()
                .map(|b| {
                    (
                        b["side"].as_str().unwrap().into(),
                        b["state"].as_str().unwrap().into(),
                    )
                })
                .collect();
            for st in ["unreachable", "reconnected"] {
                assert!(
                    states.contains(&("controllers".into(), st.into())),
                    "{states:?}"
                );
            }
        }
        Break::Bridge => {
            assert!(
                blog.contains("reconciled with the executor's state"),
                "{blog}"
            );
            assert!(blog.contains("session resumed"), "{blog}");
        }
    }
}

#[test]
fn mqtt_through_a_broker_restart() {
    run("broker", Break::Broker);
}

#[test]
fn mqtt_through_a_killed_bridge() {
    run("killed", Break::Bridge);
}
