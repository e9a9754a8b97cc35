//! End-to-end tests of `cellc bridge`: `cellc serve`, the bridge and `cellc twin`
//! (playing the controllers) as real processes, with Debian's `mosquitto` broker
//! between them, started by the test on a free loopback port with persistence on.
//! Each run plays 25 underbody cycles at 4 % interruptions and ±30 % durations, with
//! one side taken away after 10 cycles (the broker stopped for 2 s; the bridge or the
//! executor killed with SIGKILL and started again), and bad reports thrown in by
//! hand. The twin checks on its own that no conflicting motions overlapped and every
//! task was done once per cycle; the test checks the executor's cycle count and
//! journal against it. Then TLS and passwords on both sides, and wrong maps.

use std::collections::BTreeMap;
use std::io::Write;
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use serde_json::Value;

#[path = "tls_common.rs"]
mod tls_common;
use tls_common::certificates;
#[path = "bridge_common.rs"]
mod common;
use common::*;

const CYCLES: u64 = 25;

/// Debian's mosquitto, with persistence in `dir`.
struct Mosquitto {
    child: Option<Child>,
    conf: PathBuf,
    port: u16,
    tls: bool,
}

/// A broker's TLS listener and its one user.
struct BrokerTls {
    ca: PathBuf,
    cert: PathBuf,
    key: PathBuf,
    user: &'static str,
    password: &'static str,
}

impl Mosquitto {
    fn start(dir: &Path) -> Mosquitto {
        Mosquitto::start_with(dir, None)
    }

    fn start_with(dir: &Path, tls: Option<&BrokerTls>) -> Mosquitto {
        let port = free_port();
        let conf = dir.join("mosquitto.conf");
        let mut text = format!(
            "listener {port} 127.0.0.1\npersistence true\n\
             persistence_location {}/\nautosave_interval 1\nset_tcp_nodelay true\nuser root\nlog_dest file {}\n",
            dir.display(),
            dir.join("mosquitto.log").display()
        );
        match tls {
            None => text += "allow_anonymous true\n",
            Some(t) => {
                let passwd = dir.join("mosquitto.passwd");
                let ok = Command::new("mosquitto_passwd")
                    .arg("-b")
                    .arg("-c")
                    .arg(&passwd)
                    .args([t.user, t.password])
                    .stdout(Stdio::null())
                    .stderr(Stdio::null())
                    .status()
                    .expect("mosquitto_passwd (of the mosquitto package)");
                assert!(ok.success());
                text += &format!(
                    "allow_anonymous false\npassword_file {}\ncafile {}\ncertfile {}\nkeyfile {}\n",
                    passwd.display(),
                    t.ca.display(),
                    t.cert.display(),
                    t.key.display()
                );
            }
        }
        std::fs::write(&conf, text).unwrap();
        let mut m = Mosquitto {
            child: None,
            conf,
            port,
            tls: tls.is_some(),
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
        let scheme = if self.tls { "mqtts" } else { "mqtt" };
        format!("{scheme}://127.0.0.1:{}", self.port)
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

fn bridge(addr: &str, map: &Path) -> Proc {
    bridge_with(addr, map, &[])
}

fn bridge_with(addr: &str, map: &Path, extra: &[&str]) -> Proc {
    let mut args = vec![
        "bridge",
        "mqtt",
        "--serve",
        addr,
        "--map",
        map.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    Proc::spawn(&args, false)
}

/// Run `cellc bridge mqtt` to its end (it stops on a refusal): exit code and stderr.
fn bridge_refused(addr: &str, map: &Path, extra: &[&str]) -> (Option<i32>, String) {
    let mut p = bridge_with(addr, map, extra);
    p.wait_exit(20)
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
    Serve,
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
    let (mut serve, addr) = serve(&journal);
    let mut obs = Observer::connect(&addr);
    let started = std::time::Instant::now();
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
            "dup=0.05,malformed=0.02,reject=0.02",
            "--json",
        ],
        true,
    );
    // Bad reports by hand, once the cell runs: none may reach the executor.
    wait_for("cycle 2", 60, || obs.cycles() >= 2);
    // Only the cell (the bridge) may report a bridge's state.
    obs.wr
        .write_all(b"{\"type\":\"bridge\",\"side\":\"controllers\",\"state\":\"connected\"}\n")
        .unwrap();
    wait_for("the observer's bridge refused", 10, || {
        obs.messages("error").iter().any(|e| {
            e["message"].as_str().is_some_and(|m| {
                m.contains("permission denied") && m.contains("report a bridge's state")
            })
        })
    });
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
        Break::Serve => {
            // The executor killed and started again on its journal, at its address.
            serve.kill9();
            std::thread::sleep(Duration::from_millis(500));
            serve = serve_on(&journal, &addr, &[]).0;
            obs = Observer::connect(&addr);
        }
    }
    let (code, text) = twin.output();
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
    // Refused commands went to the executor as `reject`s, and it sent others.
    assert!(s["rejected"].as_u64().unwrap() > 0, "{s}");
    // The executor's count is the twin's once the last events are through.
    wait_for("the executor's last cycle", 30, || obs.cycles() >= CYCLES);
    assert_eq!(obs.state()["cycle"], CYCLES, "{}", logs());
    // Every task done once per cycle, in the executor's journal too.
    let text = std::fs::read_to_string(&journal).unwrap();
    let mut done: BTreeMap<String, u64> = BTreeMap::new();
    let mut rejects = 0;
    for l in text.lines().skip(1) {
        let v: Value = serde_json::from_str(l).unwrap();
        rejects += u64::from(v["msg"]["type"] == "reject");
        if v["msg"]["type"] == "done" {
            *done
                .entry(v["msg"]["task"].as_str().unwrap().to_string())
                .or_default() += 1;
        }
    }
    assert_eq!(done.len(), 12, "{done:?}");
    assert!(done.values().all(|&n| n == CYCLES), "{done:?}");
    assert!(rejects > 0, "no reject reached the journal");
    // No wrong event reached the executor; the bad ones were logged and counted.
    let refused: Vec<_> = refusals(&serve)
        .into_iter()
        .filter(|l| !l.contains("the role `observer` may not report a bridge's state"))
        .collect();
    assert!(refused.is_empty(), "{refused:?}");
    let blog = bridge_p.log().join("\n");
    // The figures of the run (`cargo test --test bridge -- --nocapture` shows them).
    eprintln!(
        "restart run (MQTT, {name}): {} cycles, executor {}, violations {}, interruptions {}, \
         rejected {} (journal {rejects}), duplicates {}, malformed {}, commands {}, events {}, \
         twin reconnects {}, mean cycle {:.3} s (executor {:.3} s), wall {:.1} s",
        s["cycles"],
        obs.cycles(),
        s["violations"],
        s["interruptions"],
        s["rejected"],
        s["duplicates"],
        s["malformed"],
        s["commands"],
        s["events"],
        s["reconnects"],
        s["mean_cycle_s"].as_f64().unwrap_or(0.0),
        obs.mean_cycle_s(),
        started.elapsed().as_secs_f64()
    );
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
            let states = obs.bridge_states();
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
        Break::Serve => {
            assert!(blog.contains("executor reconnected"), "{blog}");
            let resumed = serve.log().iter().any(|l| l.contains("resum"));
            assert!(resumed, "{}", serve.log().join("\n"));
        }
    }
}

#[test]
fn mqtt_through_a_killed_executor() {
    run("serve", Break::Serve);
}

#[test]
fn mqtt_through_a_broker_restart() {
    run("broker", Break::Broker);
}

#[test]
fn mqtt_through_a_killed_bridge() {
    run("killed", Break::Bridge);
}

/// The `--auth` file of a cell token, and the token's file.
fn cell_token(dir: &Path) -> (PathBuf, PathBuf) {
    let out = Command::new(CELLC)
        .args(["serve", "--new-token", "cell"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let token = String::from_utf8(out.stderr).unwrap();
    let token = token.lines().next().unwrap_or_default().to_string();
    assert_eq!(token.len(), 64, "{token}");
    let auth = dir.join("auth.toml");
    std::fs::write(&auth, out.stdout).unwrap();
    let file = dir.join("cell.token");
    std::fs::write(&file, format!("{token}\n")).unwrap();
    (auth, file)
}

/// Everything over TLS: the broker (mqtts, a password, anonymous clients refused) and
/// the executor (TLS and a cell token). Then each wrong credential is refused with a
/// message that says which, and the bridge stops.
#[test]
fn mqtt_over_tls_with_a_password_and_the_executor_over_tls_with_a_token() {
    let dir = scratch("tls");
    let (ca, cert, key, other_ca) = certificates(&dir);
    let tls = BrokerTls {
        ca: ca.clone(),
        cert: cert.clone(),
        key: key.clone(),
        user: "cell",
        password: "s3cret-broker",
    };
    let broker = Mosquitto::start_with(&dir, Some(&tls));
    std::fs::write(dir.join("mqtt.pass"), "s3cret-broker\n").unwrap();
    std::fs::write(dir.join("wrong.pass"), "not-it\n").unwrap();
    let (auth, token) = cell_token(&dir);
    let journal = dir.join("run.jsonl");
    let (cert_s, key_s, auth_s) = (
        cert.to_str().unwrap(),
        key.to_str().unwrap(),
        auth.to_str().unwrap(),
    );
    let (serve, addr) = serve_with(
        &journal,
        &["--tls-cert", cert_s, "--tls-key", key_s, "--auth", auth_s],
    );
    let map_text = |pass: &str| {
        format!(
            "broker = \"{}\"\nprefix = \"cell/tls\"\nclient_id = \"bridge-tls\"\n\
             ca_file = \"ca.pem\"\nuser = \"cell\"\npassword_file = \"{pass}\"\n",
            broker.url()
        )
    };
    let map = dir.join("map.toml");
    std::fs::write(&map, map_text("mqtt.pass")).unwrap();
    let (ca_s, token_s) = (ca.to_str().unwrap(), token.to_str().unwrap());
    let bridge_p = bridge_with(&addr, &map, &["--tls-ca", ca_s, "--token-file", token_s]);
    let cell = underbody();
    let url = broker.url();
    let pass = dir.join("mqtt.pass");
    let twin = Proc::spawn(
        &[
            "twin",
            cell.to_str().unwrap(),
            "--mqtt",
            &url,
            "--prefix",
            "cell/tls",
            "--mqtt-ca",
            ca_s,
            "--mqtt-user",
            "cell",
            "--mqtt-password-file",
            pass.to_str().unwrap(),
            "--speed",
            "40",
            "--cycles",
            "5",
            "--timeout",
            "20",
            "--json",
        ],
        true,
    );
    let mut twin = twin;
    let (code, text) = twin.output();
    let logs = || {
        format!(
            "twin:\n{}\nbridge:\n{}\nserve:\n{}",
            twin.log().join("\n"),
            bridge_p.log().join("\n"),
            serve.log().join("\n")
        )
    };
    let s: Value =
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("twin summary ({e}): {}", logs()));
    assert_eq!(
        (code, &s["violations"], &s["cycles"]),
        (Some(0), &Value::from(0), &Value::from(5)),
        "{s}\n{}",
        logs()
    );
    // Every task of the 5 cycles reached the executor's journal through both TLS links.
    wait_for("the journal's last done", 20, || dones(&journal) >= 5 * 12);
    assert_eq!(dones(&journal), 5 * 12, "{}", logs());
    drop(bridge_p);

    // A wrong broker password: refused, said, and the bridge stops (exit 2).
    std::fs::write(&map, map_text("wrong.pass")).unwrap();
    let (code, err) = bridge_refused(&addr, &map, &["--tls-ca", ca_s, "--token-file", token_s]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("refused the bridge") && err.contains("password"),
        "{err}"
    );
    // A broker certificate that `ca_file` did not sign.
    std::fs::write(
        &map,
        map_text("mqtt.pass").replace("ca.pem", other_ca.to_str().unwrap()),
    )
    .unwrap();
    let (code, err) = bridge_refused(&addr, &map, &["--tls-ca", ca_s, "--token-file", token_s]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("TLS") && err.contains("certificate"), "{err}");
    // The executor's certificate not signed by --tls-ca.
    std::fs::write(&map, map_text("mqtt.pass")).unwrap();
    let other_s = other_ca.to_str().unwrap();
    let (code, err) = bridge_refused(&addr, &map, &["--tls-ca", other_s, "--token-file", token_s]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains(&addr) && err.contains("certificate"), "{err}");
    // No token, and a wrong one.
    let (code, err) = bridge_refused(&addr, &map, &["--tls-ca", ca_s]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("refused the bridge") && err.contains("token"),
        "{err}"
    );
    let wrong = dir.join("wrong.token");
    std::fs::write(&wrong, format!("{}\n", "0".repeat(64))).unwrap();
    let (code, err) = bridge_refused(
        &addr,
        &map,
        &["--tls-ca", ca_s, "--token-file", wrong.to_str().unwrap()],
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("the token is not valid"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A wrong map is refused at start, before anything is connected, with the map, the
/// key and what is wrong.
#[test]
fn a_wrong_map_is_refused_with_the_key() {
    let dir = scratch("maps");
    let cases: [(&str, &str); 6] = [
        (
            "broker = \"mqtt://127.0.0.1:1\"\nprefix = \"p\"\nbrokr = 1\n",
            "unknown field `brokr`",
        ),
        ("prefix = \"p\"\n", "missing field `broker`"),
        (
            "broker = \"tcp://127.0.0.1:1\"\nprefix = \"p\"\n",
            "must start with mqtt:// or mqtts://",
        ),
        (
            "broker = \"mqtt://127.0.0.1:1\"\nprefix = \"p/#\"\n",
            "`prefix` `p/#` must be a topic without wildcards",
        ),
        (
            "broker = \"mqtt://127.0.0.1:1\"\nprefix = \"p\"\nuser = \"u\"\n",
            "`user` and `password_file` go together",
        ),
        (
            "broker = \"mqtt://127.0.0.1:1\"\nprefix = \"p\"\nuser = \"u\"\npassword_file = \"none.pass\"\n",
            "cannot read `password_file`",
        ),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        let map = dir.join(format!("map{i}.toml"));
        std::fs::write(&map, text).unwrap();
        // Nothing listens at 127.0.0.1:1: a map refused never gets as far as trying.
        let (code, err) = bridge_refused("127.0.0.1:1", &map, &[]);
        assert_eq!(code, Some(2), "{text}: {err}");
        assert!(
            err.contains(want) && err.contains(&format!("map{i}.toml")),
            "{text}: {err}"
        );
        assert!(!err.contains("unreachable"), "{text}: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Commands the executor sends while the broker is down reach the controllers once it
/// is back: the bridge keeps them and publishes them (retained, QoS 1) after its
/// reconnection. The executor is paused before the broker stops and resumed while it
/// is down, so the only way a command can reach the broker is by the bridge's
/// publishing it again after the restart. A controller of our own (a plain MQTT
/// client, not the twin) then checks that it got each of them, as sent.
#[test]
fn mqtt_commands_sent_while_the_broker_is_down_arrive_after_its_restart() {
    let dir = scratch("reissue");
    let mut broker = Mosquitto::start(&dir);
    let prefix = "cell/reissue";
    let map = dir.join("map.toml");
    std::fs::write(
        &map,
        format!(
            "broker = \"{}\"\nprefix = \"{prefix}\"\nclient_id = \"bridge-reissue\"\n",
            broker.url()
        ),
    )
    .unwrap();
    let journal = dir.join("run.jsonl");
    let (serve, addr) = serve(&journal);
    let mut op = TcpStream::connect(&addr).unwrap();
    op.write_all(
        b"{\"type\":\"hello\",\"protocol\":1,\"role\":\"operator\"}\n{\"type\":\"pause\"}\n",
    )
    .unwrap();
    let op_seen = common::gather(op.try_clone().unwrap());
    wait_for("the pause's ack", 10, || {
        op_seen
            .lock()
            .unwrap()
            .iter()
            .any(|l| l.contains("\"ack\"") && l.contains("pause"))
    });
    let obs = Observer::connect(&addr);
    let bridge_p = bridge(&addr, &map);
    let logs = || {
        format!(
            "bridge:\n{}\nserve:\n{}",
            bridge_p.log().join("\n"),
            serve.log().join("\n")
        )
    };
    let said = |side: &str, state: &str| {
        obs.messages("bridge")
            .iter()
            .any(|b| b["side"] == side && b["state"] == state)
    };
    wait_for("the bridge on the broker", 20, || {
        said("controllers", "connected")
    });
    broker.stop();
    wait_for("the bridge to find the broker gone", 20, || {
        said("controllers", "unreachable")
    });
    op.write_all(b"{\"type\":\"resume\"}\n").unwrap();
    // The executor sends its first commands now, to a bridge without a broker.
    let sent = |j: &Path| -> Vec<Value> {
        std::fs::read_to_string(j)
            .unwrap_or_default()
            .lines()
            .skip(1)
            .filter_map(|l| serde_json::from_str::<Value>(l).ok())
            .filter(|v| v["dir"] == "out" && v["msg"]["type"] == "command")
            .map(|v| v["msg"].clone())
            .collect()
    };
    wait_for("the executor's first commands", 20, || {
        !sent(&journal).is_empty()
    });
    std::thread::sleep(Duration::from_secs(2));
    let commands = sent(&journal);
    broker.restart();
    wait_for("the bridge back on the broker", 30, || {
        said("controllers", "reconnected")
    });
    // The controller: every retained command on the broker, by robot.
    let port: u16 = broker.url().rsplit(':').next().unwrap().parse().unwrap();
    let o = rumqttc::MqttOptions::new("reissue-controller", "127.0.0.1", port);
    let (client, mut conn) = rumqttc::Client::new(o, 16);
    client
        .subscribe(format!("{prefix}/+/command"), rumqttc::QoS::AtLeastOnce)
        .unwrap();
    let mut got: BTreeMap<String, Value> = BTreeMap::new();
    let until = std::time::Instant::now() + Duration::from_secs(20);
    while got.len() < commands.len() {
        assert!(
            std::time::Instant::now() < until,
            "got {got:?} of {commands:?}\n{}",
            logs()
        );
        match conn.recv_timeout(Duration::from_millis(200)) {
            Ok(Ok(rumqttc::Event::Incoming(rumqttc::Packet::Publish(p)))) => {
                let v: Value = serde_json::from_slice(&p.payload).unwrap();
                got.insert(v["robot"].as_str().unwrap().to_string(), v);
            }
            Ok(Ok(_)) | Err(_) => {}
            Ok(Err(e)) => panic!("the controller's connection: {e}"),
        }
    }
    let _ = client.disconnect();
    for c in &commands {
        let g = &got[c["robot"].as_str().unwrap()];
        assert_eq!(
            (&g["id"], &g["to"], &g["type"]),
            (&c["id"], &c["to"], &c["type"]),
            "{got:?}"
        );
    }
    eprintln!(
        "re-issue run (MQTT): {} commands sent while the broker was down, all {} delivered after its restart",
        commands.len(),
        got.len()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
