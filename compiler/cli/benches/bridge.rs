//! The bridges' round trip on loopback, MQTT then OPC UA.
//!
//! MQTT: a controller written against the topics of `docs/BRIDGES.md` (not the twin)
//! reports a robot's `done` and waits for that robot's next command, through the whole
//! chain: controller → mosquitto → `cellc bridge mqtt` → `cellc serve` → bridge →
//! mosquitto → controller. Needs Debian's `mosquitto` (`scripts/test` installs it;
//! `CELLC_MOSQUITTO` names another binary).
//!
//! OPC UA: an OPC UA server in this process (the address space of `cellc twin
//! --opcua-server`, played here by the bench's own controller, not the twin's plant)
//! answers `Start` and at once shows the robot `Moving`, then at its target and `Idle`
//! (arrived and done); the time runs from that `Phase` change to the next `Start` of
//! the same robot: server → subscription → `cellc bridge opcua` → `cellc serve` →
//! bridge → `Start` call → server.
//!
//! Every motion and every piece of work ends at once, so the time is the chain's, not
//! the cell's. Run with `cargo bench -p cellc-cli --bench bridge`; prints p50, p99 and
//! the count for each.
//! (The executor may hold a robot back while another robot's motion conflicts with
//! its next one; those waits are in the figures too, so p99 is the chain's worst case
//! under the scheduler, and p50 its usual latency.)

use std::collections::HashMap;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use rumqttc::{Client, Event, MqttOptions, Packet, QoS};
use serde_json::{Value, json};

const SAMPLES: usize = 3000;
/// OPC UA round trips (fewer: each is slower).
const OPCUA_SAMPLES: usize = 1000;

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn wait_port(port: u16) {
    let until = Instant::now() + Duration::from_secs(20);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(Instant::now() < until, "nothing listens on {port}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn cellc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cellc"))
}

fn start(dir: &Path) -> (Vec<Killed>, u16) {
    let broker_port = free_port();
    let conf = dir.join("mosquitto.conf");
    std::fs::write(
        &conf,
        format!(
            "listener {broker_port} 127.0.0.1\nallow_anonymous true\npersistence true\n\
             persistence_location {}/\nset_tcp_nodelay true\nuser root\n",
            dir.display()
        ),
    )
    .unwrap();
    let bin = std::env::var("CELLC_MOSQUITTO").unwrap_or_else(|_| "/usr/sbin/mosquitto".into());
    let broker = Command::new(&bin)
        .arg("-c")
        .arg(&conf)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {bin} ({e}): install mosquitto"));
    let mut procs = vec![Killed(broker)];
    wait_port(broker_port);
    let (serve, addr) = serve_only();
    procs.push(serve);
    let map = dir.join("map.toml");
    std::fs::write(
        &map,
        format!("broker = \"mqtt://127.0.0.1:{broker_port}\"\nprefix = \"bench\"\nclient_id = \"bench-bridge\"\n"),
    )
    .unwrap();
    let bridge = cellc()
        .args(["bridge", "mqtt", "--serve", &addr, "--map"])
        .arg(&map)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    procs.push(Killed(bridge));
    (procs, broker_port)
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn main() {
    if std::env::var_os("CELLC_BENCH_ONLY").is_none_or(|v| v == "mqtt") {
        mqtt();
    }
    if std::env::var_os("CELLC_BENCH_ONLY").is_none_or(|v| v == "opcua") {
        opcua();
    }
}

fn table(title: &str, rtt: &mut [f64]) {
    assert!(!rtt.is_empty(), "no round trip completed");
    rtt.sort_by(f64::total_cmp);
    println!("{title}");
    println!("| samples | p50 ms | p99 ms | max ms |");
    println!("| --- | --- | --- | --- |");
    println!(
        "| {} | {:.2} | {:.2} | {:.2} |",
        rtt.len(),
        percentile(rtt, 0.5),
        percentile(rtt, 0.99),
        rtt[rtt.len() - 1]
    );
}

/// `cellc serve` on a free port (its processes and address).
fn serve_only() -> (Killed, String) {
    let serve_port = free_port();
    let cell: PathBuf = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/underbody.cell");
    let addr = format!("127.0.0.1:{serve_port}");
    let serve = cellc()
        .arg("serve")
        .arg(&cell)
        .args(["--listen", &addr])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let k = Killed(serve);
    wait_port(serve_port);
    (k, addr)
}

fn opcua() {
    use cellc_cli::commands::twin::opcua::{Call, serve};
    let dir = std::env::temp_dir().join(format!("cellc-bench-opcua-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let (_serve, addr) = serve_only();
    let robots: Vec<String> = ["R00", "R01", "R02", "R03"].map(String::from).to_vec();
    let (tx, rx) = std::sync::mpsc::channel::<Call>();
    let (served, listen, ns) = serve("127.0.0.1:0", &robots, tx, None).unwrap();
    let mut map = format!("endpoint = \"opc.tcp://{listen}/\"\npublishing_interval_ms = 1\n");
    for r in &robots {
        map += &format!("[robots.{r}]\nobject = \"ns={ns};s=Cell/{r}\"\n");
    }
    let map_path = dir.join("map.toml");
    std::fs::write(&map_path, map).unwrap();
    let _bridge = Killed(
        cellc()
            .args(["bridge", "opcua", "--serve", &addr, "--map"])
            .arg(&map_path)
            .stdout(Stdio::null())
            .stderr(if std::env::var_os("CELLC_BENCH_LOG").is_some() {
                Stdio::inherit()
            } else {
                Stdio::null()
            })
            .spawn()
            .unwrap(),
    );
    let t0 = Instant::now();
    let mut last_id: HashMap<String, u64> = HashMap::new();
    let mut waiting: HashMap<String, Instant> = HashMap::new();
    let mut rtt = Vec::with_capacity(SAMPLES);
    let deadline = Instant::now() + Duration::from_secs(120);
    while rtt.len() < OPCUA_SAMPLES && Instant::now() < deadline {
        let Ok(call) = rx.recv_timeout(Duration::from_secs(10)) else {
            break;
        };
        let _ = call.reply.send(Ok(()));
        if std::env::var_os("CELLC_BENCH_LOG").is_some() {
            eprintln!("bench: Start({}, {}) on {}", call.id, call.to, call.robot);
        }
        if last_id.get(&call.robot) == Some(&call.id) {
            continue; // a repeat: a no-op, as the contract asks
        }
        last_id.insert(call.robot.clone(), call.id);
        if let Some(t) = waiting.remove(&call.robot) {
            rtt.push(t.elapsed().as_secs_f64() * 1e3);
        }
        let t = t0.elapsed().as_secs_f64();
        served.write(&call.robot, None, "Moving", t);
        served.write(&call.robot, Some(&call.to), "Idle", t + 1e-6);
        waiting.insert(call.robot.clone(), Instant::now());
    }
    served.handle.cancel();
    table(
        "OPC UA bridge round trip on loopback (Phase change → next Start of the same robot)",
        &mut rtt,
    );
    let _ = std::fs::remove_dir_all(&dir);
}

fn mqtt() {
    let dir = std::env::temp_dir().join(format!("cellc-bench-bridge-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let (_procs, port) = start(&dir);
    let mut o = MqttOptions::new("bench-controllers", "127.0.0.1", port);
    o.set_clean_session(true);
    let (client, mut conn) = Client::new(o, 1024);
    // Every message is one the other side waits for: no Nagle delay.
    let mut net = rumqttc::NetworkOptions::new();
    net.set_tcp_nodelay(true);
    conn.eventloop.set_network_options(net);
    let t0 = Instant::now();
    let clock = || t0.elapsed().as_secs_f64();
    let publish = |c: &Client, robot: &str, e: Value| {
        c.publish(
            format!("bench/{robot}/event"),
            QoS::AtLeastOnce,
            false,
            e.to_string(),
        )
        .unwrap();
    };
    let mut last_id: HashMap<String, u64> = HashMap::new();
    let mut waiting: HashMap<String, Instant> = HashMap::new();
    let mut rtt = Vec::with_capacity(SAMPLES);
    let deadline = Instant::now() + Duration::from_secs(120);
    for ev in conn.iter() {
        match ev {
            Ok(Event::Incoming(Packet::ConnAck(_))) => {
                client
                    .subscribe("bench/+/command", QoS::AtLeastOnce)
                    .unwrap();
            }
            Ok(Event::Incoming(Packet::Publish(p))) => {
                let Ok(cmd) = serde_json::from_slice::<Value>(&p.payload) else {
                    continue;
                };
                let (Some(id), Some(robot), Some(to)) = (
                    cmd["id"].as_u64(),
                    cmd["robot"].as_str(),
                    cmd["to"].as_str(),
                ) else {
                    continue;
                };
                if last_id.get(robot) == Some(&id) {
                    continue; // a repeat: a no-op, as the contract asks
                }
                last_id.insert(robot.to_string(), id);
                if let Some(t) = waiting.remove(robot) {
                    rtt.push(t.elapsed().as_secs_f64() * 1e3);
                }
                publish(
                    &client,
                    robot,
                    json!({"type":"arrived","robot":robot,"at":to,"time":clock()}),
                );
                if to != "home" {
                    publish(
                        &client,
                        robot,
                        json!({"type":"done","robot":robot,"task":to,"time":clock()}),
                    );
                }
                waiting.insert(robot.to_string(), Instant::now());
            }
            Ok(_) => {}
            Err(e) => panic!("the broker: {e}"),
        }
        if rtt.len() >= SAMPLES || Instant::now() > deadline {
            break;
        }
    }
    table(
        "MQTT bridge round trip on loopback (done → next command of the same robot)",
        &mut rtt,
    );
    let _ = std::fs::remove_dir_all(&dir);
}
