//! The twin over OPC UA (`cellc twin --opcua-server HOST:PORT`): it plays the cell's
//! controllers as one OPC UA server with the address space of `docs/BRIDGES.md`, for
//! `cellc bridge opcua`. Every robot is an object `ns=N;s=Cell/ROBOT` under `Objects`
//! with a method `Start(id: Int64, target: String)` and String variables `Phase` and
//! `At` (N is the twin's namespace, `urn:cellc:twin:robots`; the twin prints a map for the
//! bridge). The server is async-opcua's, on a thread of its own; the plant, its pacing
//! and its own safety check are the TCP twin's. As over MQTT, no executor answers
//! here: a command starts at the cell time of the wall clock when `Start` is called,
//! and a `Phase` change carries the cell time of the plant's event as its source
//! timestamp (seconds after the twin's start), so the executor's clock is the cell's.

use std::collections::HashMap;
use std::sync::Arc;
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::time::{Duration, Instant};

use cell_runtime::control::executor::protocol::{Event, Outgoing};
use opcua::server::diagnostics::NamespaceMetadata;
use opcua::server::node_manager::memory::{SimpleNodeManager, simple_node_manager};
use opcua::server::{ServerBuilder, ServerHandle, SubscriptionCache};
use opcua::types::{
    Argument, DataTypeId, DataValue, DateTime, NodeId, ObjectId, StatusCode, Variant,
};

use super::player::{Stop, Twin};

/// The twin's namespace URI.
pub const NAMESPACE: &str = "urn:cellc:twin:robots";

/// A call of `Start`, waiting for the plant's answer (`Err`: refused).
pub struct Call {
    pub id: u64,
    pub robot: String,
    pub to: String,
    pub reply: Sender<Result<(), String>>,
}

/// The server and the nodes the plant writes.
pub struct Served {
    nm: Arc<SimpleNodeManager>,
    subs: Arc<SubscriptionCache>,
    /// Each robot's `Phase` and `At`.
    nodes: HashMap<String, (NodeId, NodeId)>,
    pub handle: ServerHandle,
    /// When the cell's time 0 is, as OPC UA ticks (100 ns since 1601).
    epoch: i64,
}

fn ticks_now() -> i64 {
    let unix = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    (unix.as_secs() as i64 + 11_644_473_600) * 10_000_000 + i64::from(unix.subsec_nanos() / 100)
}

impl Served {
    /// Show `robot` at `phase` (and first at `at`), with the source timestamp of cell
    /// time `time`.
    pub fn write(&self, robot: &str, at: Option<&str>, phase: &str, time: f64) {
        let Some((p, a)) = self.nodes.get(robot) else {
            return;
        };
        let ts = DateTime::from(self.epoch + (time * 1e7) as i64);
        let dv = |v: &str| DataValue {
            value: Some(Variant::from(v)),
            status: Some(StatusCode::Good),
            source_timestamp: Some(ts),
            server_timestamp: Some(DateTime::now()),
            ..Default::default()
        };
        let mut values = Vec::new();
        if let Some(at) = at {
            values.push((a, None, dv(at)));
        }
        values.push((p, None, dv(phase)));
        let _ = self.nm.set_values(&self.subs, values.into_iter());
    }
}

/// The listening socket of `--opcua-server` (inside the server's runtime), and the
/// address it got; a bind that fails is tried again `retries` times, 100 ms apart.
fn bind(
    listen: &str,
    retries: u32,
) -> Result<(tokio::net::TcpListener, std::net::SocketAddr), String> {
    let mut tries = 0;
    loop {
        match bind_once(listen) {
            Err(_) if tries < retries => {
                tries += 1;
                std::thread::sleep(Duration::from_millis(100));
            }
            r => return r,
        }
    }
}

fn bind_once(listen: &str) -> Result<(tokio::net::TcpListener, std::net::SocketAddr), String> {
    let bad = |e: std::io::Error| format!("--opcua-server {listen}: {e}");
    let want = std::net::ToSocketAddrs::to_socket_addrs(listen)
        .map_err(bad)?
        .next()
        .ok_or_else(|| format!("--opcua-server {listen}: no address"))?;
    let sock = if want.is_ipv4() {
        tokio::net::TcpSocket::new_v4()
    } else {
        tokio::net::TcpSocket::new_v6()
    }
    .map_err(bad)?;
    // Accepted connections inherit it: every message is one the bridge waits for,
    // and async-opcua does not set it itself.
    sock.set_nodelay(true).map_err(bad)?;
    sock.set_reuseaddr(true).map_err(bad)?;
    sock.bind(want).map_err(bad)?;
    let listener = sock.listen(128).map_err(bad)?;
    let addr = listener.local_addr().map_err(bad)?;
    Ok((listener, addr))
}

/// Start the server on `listen` with every robot's object; calls of `Start` go to
/// `tx`. Returns the server, the address it listens on and its namespace index. A
/// server started again after an outage keeps the first one's `epoch`, so that
/// source timestamps stay seconds of the one cell clock.
pub fn serve(
    listen: &str,
    robots: &[String],
    tx: Sender<Call>,
    epoch: Option<i64>,
) -> Result<(Served, String, u16), String> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| format!("cannot start the OPC UA runtime: {e}"))?;
    // The server's parts start tasks of their own when they are built.
    let guard = rt.enter();
    // After an outage the old server's socket may take a moment to close; a first
    // start that cannot bind says so at once.
    let (listener, addr) = bind(listen, if epoch.is_some() { 50 } else { 0 })?;
    let pki = std::env::temp_dir().join(format!("cellc-twin-pki-{}", std::process::id()));
    let mut builder = ServerBuilder::new_anonymous("cellc twin");
    // Changes as they come (a motion shorter than the defaults' 100 ms would be
    // missed), published within milliseconds.
    let limits = &mut builder.limits_mut().subscriptions;
    limits.min_sampling_interval_ms = 0.0;
    limits.min_publishing_interval_ms = 1.0;
    limits.max_monitored_item_queue_size = 64;
    let (server, handle) = builder
        .application_uri("urn:cellc:twin")
        .product_uri("urn:cellc:twin")
        .host(addr.ip().to_string())
        .port(addr.port())
        .pki_dir(pki)
        .create_sample_keypair(false)
        .subscription_poll_interval_ms(2)
        .with_node_manager(simple_node_manager(
            NamespaceMetadata {
                namespace_uri: NAMESPACE.into(),
                ..Default::default()
            },
            "cellc-twin",
        ))
        .build()
        .map_err(|e| format!("the OPC UA server: {e}"))?;
    let nm = handle
        .node_managers()
        .get_of_type::<SimpleNodeManager>()
        .ok_or("the OPC UA server has no node manager for the twin")?;
    let ns = nm
        .namespaces()
        .iter()
        .find(|(_, u)| *u == NAMESPACE)
        .map(|(i, _)| *i)
        .ok_or("the OPC UA server has not the twin's namespace")?;
    let mut nodes = HashMap::new();
    {
        let mut space = nm.address_space().write();
        for r in robots {
            let obj = NodeId::new(ns, format!("Cell/{r}"));
            let phase = NodeId::new(ns, format!("Cell/{r}/Phase"));
            let at = NodeId::new(ns, format!("Cell/{r}/At"));
            let start = NodeId::new(ns, format!("Cell/{r}/Start"));
            let args = NodeId::new(ns, format!("Cell/{r}/Start/InputArguments"));
            opcua::nodes::ObjectBuilder::new(&obj, r.as_str(), r.as_str())
                .organized_by(ObjectId::ObjectsFolder)
                .insert(&mut *space);
            opcua::nodes::VariableBuilder::new(&phase, "Phase", "Phase")
                .data_type(DataTypeId::String)
                .value("Idle")
                .component_of(obj.clone())
                .insert(&mut *space);
            opcua::nodes::VariableBuilder::new(&at, "At", "At")
                .data_type(DataTypeId::String)
                .value("home")
                .component_of(obj.clone())
                .insert(&mut *space);
            let arg = |name: &str, t: DataTypeId| Argument {
                name: name.into(),
                data_type: t.into(),
                value_rank: -1,
                array_dimensions: None,
                description: Default::default(),
            };
            opcua::nodes::MethodBuilder::new(&start, "Start", "Start")
                .component_of(obj.clone())
                .executable(true)
                .user_executable(true)
                .input_args(
                    &mut *space,
                    &args,
                    &[
                        arg("id", DataTypeId::Int64),
                        arg("target", DataTypeId::String),
                    ],
                )
                .insert(&mut *space);
            let (tx, robot) = (tx.clone(), r.clone());
            nm.inner().add_method_callback(start, move |a: &[Variant]| {
                let (Some(Variant::Int64(id)), Some(Variant::String(to))) = (a.first(), a.get(1))
                else {
                    return Err(StatusCode::BadInvalidArgument);
                };
                let (reply, answer) = mpsc::channel();
                let call = Call {
                    id: *id as u64,
                    robot: robot.clone(),
                    to: to.as_ref().to_string(),
                    reply,
                };
                tx.send(call).map_err(|_| StatusCode::BadShutdown)?;
                match answer.recv_timeout(Duration::from_secs(5)) {
                    Ok(Ok(())) => Ok(Vec::new()),
                    Ok(Err(_)) => Err(StatusCode::BadInvalidState),
                    Err(_) => Err(StatusCode::BadTimeout),
                }
            });
            nodes.insert(r.clone(), (phase, at));
        }
    }
    let subs = handle.subscriptions().clone();
    drop(guard);
    std::thread::spawn(move || {
        rt.block_on(async move {
            if let Err(e) = server.run_with(listener).await {
                eprintln!("twin: the OPC UA server: {e}");
            }
        })
    });
    let served = Served {
        nm,
        subs,
        nodes,
        handle,
        epoch: epoch.unwrap_or_else(ticks_now),
    };
    // Every robot idle at home, `At` and `Phase` with one timestamp (after an
    // outage, the plant writes what they are doing).
    if epoch.is_none() {
        for r in robots {
            served.write(r, Some("home"), "Idle", 0.0);
        }
    }
    Ok((served, addr.to_string(), ns))
}

/// What the twin's server shows of each robot besides the plant: whether its motion
/// is a recover, and the last command id it started.
#[derive(Default)]
struct Shown {
    recover: bool,
    last_id: Option<u64>,
    phase: &'static str,
    /// Where the robot is (`At`), and the cell time of its last change.
    at: String,
    since: f64,
}

/// Where the server is in an outage (`--outage`).
enum Down {
    /// Not yet.
    Before,
    /// Away until then.
    Until(Instant),
    /// Over.
    Past,
}

impl Twin<'_> {
    /// Play the cell as an OPC UA server until its cycles are done.
    pub(crate) fn run_opcua(&mut self, listen: &str) -> Result<(), Stop> {
        let robots: Vec<String> = self
            .plant
            .spec()
            .robots
            .iter()
            .map(|r| r.name.clone())
            .collect();
        let (tx, rx): (Sender<Call>, Receiver<Call>) = mpsc::channel();
        let (mut served, addr, ns) =
            serve(listen, &robots, tx.clone(), None).map_err(Stop::Unreachable)?;
        let mut map = format!("endpoint = \"opc.tcp://{addr}/\"\n");
        for r in &robots {
            map += &format!("[robots.{r}]\nobject = \"ns={ns};s=Cell/{r}\"\n");
        }
        eprintln!(
            "twin: OPC UA server at opc.tcp://{addr}/ (namespace {ns} = {NAMESPACE}); a map for `cellc bridge opcua`:\n{map}"
        );
        let mut shown: HashMap<String, Shown> = robots
            .iter()
            .map(|r| {
                (
                    r.clone(),
                    Shown {
                        phase: "Idle",
                        at: "home".into(),
                        ..Default::default()
                    },
                )
            })
            .collect();
        self.connected_once = true;
        self.plant.begin(0.0, 0);
        self.t0 = 0.0;
        self.wall0 = Instant::now();
        let mut last_progress: Option<Instant> = None;
        let mut down = Down::Before;
        loop {
            let done = self.plant.cycle_times().len() as u64;
            match (&down, self.o.outage) {
                (Down::Before, Some(o)) if done >= o.after && done < self.o.cycles => {
                    eprintln!(
                        "twin: the OPC UA server goes away for {} s after cycle {done}",
                        o.seconds
                    );
                    served.handle.cancel();
                    down = Down::Until(Instant::now() + Duration::from_secs_f64(o.seconds));
                }
                (Down::Until(t), _) if Instant::now() >= *t => {
                    let (again, _, _) = serve(&addr, &robots, tx.clone(), Some(served.epoch))
                        .map_err(Stop::Unreachable)?;
                    served = again;
                    for (r, s) in &shown {
                        served.write(r, Some(&s.at), s.phase, s.since);
                    }
                    self.reconnects += 1;
                    eprintln!("twin: the OPC UA server is back at opc.tcp://{addr}/");
                    down = Down::Past;
                    // The bridge needs a moment to find it again.
                    last_progress = Some(Instant::now());
                }
                _ => {}
            }
            if done >= self.o.cycles {
                // Let the last notifications go out before the server stops.
                std::thread::sleep(Duration::from_millis(500));
                served.handle.cancel();
                return Ok(());
            }
            let next = self.plant.next_end();
            let mut deadline = if next.is_finite() {
                self.wall_at_cell(next)
            } else {
                match last_progress {
                    Some(t) => t + Duration::from_secs_f64(self.o.timeout_s),
                    // Nothing asked yet: wait for the bridge as long as it takes.
                    None => Instant::now() + Duration::from_secs(3600),
                }
            };
            let mut back_first = false;
            if let Down::Until(t) = down {
                back_first = t < deadline;
                deadline = deadline.min(t);
            }
            match rx.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
                Ok(call) => {
                    last_progress = Some(Instant::now());
                    self.start_call(call, next, &mut shown, &served);
                }
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(Stop::Stalled("the OPC UA server stopped".into()));
                }
                // The outage is over before anything else is due.
                Err(RecvTimeoutError::Timeout) if back_first => {}
                Err(RecvTimeoutError::Timeout) if next.is_finite() => {
                    self.advance_shown(next, &mut shown, &served);
                    last_progress = Some(Instant::now());
                }
                Err(RecvTimeoutError::Timeout) => {
                    served.handle.cancel();
                    return Err(Stop::Stalled(format!(
                        "stalled: no robot is busy and no Start came for {} s (cycle {} of {})",
                        self.o.timeout_s,
                        self.plant.cycle_times().len() + 1,
                        self.o.cycles
                    )));
                }
            }
        }
    }

    /// A call of `Start`: the plant starts the command (the robot shown `Moving`), or
    /// refuses it. A repeat of the id last started is a no-op answering `Good`; a
    /// repeat of a refused one (its `Bad…` answer lost with a bridge or a connection)
    /// is refused again.
    fn start_call(
        &mut self,
        call: Call,
        next: f64,
        shown: &mut HashMap<String, Shown>,
        served: &Served,
    ) {
        let s = shown.entry(call.robot.clone()).or_default();
        if s.last_id == Some(call.id) {
            let _ = call.reply.send(Ok(()));
            return;
        }
        if let Some(why) = self.plant.refusal(call.id) {
            let _ = call.reply.send(Err(why.to_string()));
            return;
        }
        let t = self.cell_now().max(self.plant.now()).min(next);
        self.plant.set_now(t);
        let cmd = Outgoing::Command {
            id: call.id,
            robot: call.robot.clone(),
            to: call.to.clone(),
        };
        match self.plant.message(&cmd) {
            Some(Event::Reject { reason, .. }) => {
                self.events += 1;
                let _ = call.reply.send(Err(reason));
            }
            _ => {
                s.last_id = Some(call.id);
                s.recover = s.phase == "Broken";
                s.phase = "Moving";
                s.since = t;
                served.write(&call.robot, None, "Moving", t);
                let _ = call.reply.send(Ok(()));
            }
        }
    }

    /// The plant's events due at `next`, shown as `Phase` and `At` changes.
    fn advance_shown(&mut self, next: f64, shown: &mut HashMap<String, Shown>, served: &Served) {
        for e in self.plant.advance_to(next) {
            self.events += 1;
            let robot = e.robot().unwrap_or_default().to_string();
            let s = shown.entry(robot.clone()).or_default();
            let (at, phase) = match &e {
                Event::Arrived { at, .. } if s.recover => (Some(at.as_str()), "Repairing"),
                Event::Arrived { at, .. } if at == "home" => (Some(at.as_str()), "Idle"),
                Event::Arrived { at, .. } => (Some(at.as_str()), "Working"),
                Event::Interrupted { at, .. } => (Some(at.as_str()), "Broken"),
                Event::Done { .. } => (None, "Idle"),
                Event::Repaired { .. } => {
                    s.recover = false;
                    (None, "Idle")
                }
                Event::Reject { .. } => continue,
            };
            let t = e.time().unwrap_or(next);
            s.phase = phase;
            s.since = t;
            if let Some(at) = at {
                s.at = at.to_string();
            }
            served.write(&robot, at, phase, t);
        }
    }

    fn cell_now(&self) -> f64 {
        self.t0 + self.wall0.elapsed().as_secs_f64() * self.o.speed
    }

    fn wall_at_cell(&self, t: f64) -> Instant {
        self.wall0 + Duration::from_secs_f64(((t - self.t0) / self.o.speed).max(0.0))
    }
}
