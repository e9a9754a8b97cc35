//! The OPC UA side of `cellc bridge` (`docs/BRIDGES.md`): the bridge is a client of
//! every server that holds robots of the cell. A command is a call of the robot's
//! `Start(id, target)` (a `Bad…` status is a `reject`); events come from one
//! subscription per server on every robot's `Phase` and `At`, turned into protocol
//! events by the table of [`phases`], with the source timestamp of the `Phase` change
//! as their time.
//!
//! The side runs on a thread of its own with a tokio runtime: one task per server
//! ([`session`]) and this module's task, which keeps what the bridge knows of each
//! robot. It starts from the executor's view (`query state`, handed over by the
//! bridge's loop at every reconciliation) for a robot it knows nothing of yet, so that a
//! restarted bridge turns the first values of its subscription into the events the
//! executor has not seen; after a reconnection to a server, the first values are
//! compared with the last ones known in the same way.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::Path;
use std::sync::Arc;
use std::sync::mpsc::Sender;

use cell_runtime::control::executor::protocol::Event;
use tokio::sync::mpsc::{UnboundedReceiver, UnboundedSender, unbounded_channel};

use super::link::{Controllers, Input, Report};
use super::map::{OpcuaMap, Security, resolve as resolve_path, secret};
use super::mirror::{self, Mirror};

pub mod cert;
pub mod nodes;
pub mod phases;
pub mod session;

use phases::{Known, Phase};
use session::{Cmd, Creds, Note, Plan, Sample};

/// What the bridge's loop hands the side's task.
enum ToSide {
    Command(Cmd),
    /// The executor's time and view of every robot, at a reconciliation (and whether
    /// it has a command out).
    Reconciled {
        time: f64,
        view: Vec<(String, Known, bool)>,
    },
}

/// The bridge's OPC UA side.
pub struct OpcuaSide {
    tx: UnboundedSender<ToSide>,
    robots: HashSet<String>,
    map_path: String,
}

/// The credentials and servers of a map, its files read and checked.
fn plans(map: &OpcuaMap, path: &Path, security: Security) -> Result<(Creds, Vec<Plan>), String> {
    let user = match (&map.user, &map.password_file) {
        (Some(u), Some(f)) => Some((u.clone(), secret(path, "password_file", f)?)),
        _ => None,
    };
    let abs = |p: &Path| {
        let r = resolve_path(path, p);
        std::path::absolute(&r).unwrap_or(r)
    };
    let certificate = map.certificate.as_deref().map(abs);
    let private_key = map.private_key.as_deref().map(abs);
    if let (Some(c), Some(k)) = (&certificate, &private_key) {
        cert::check_pair(c, k).map_err(|e| format!("the map `{}`: {e}", path.display()))?;
    }
    let pki_dir = abs(map.pki_dir.as_deref().unwrap_or(Path::new("pki")));
    if let Some(s) = &map.server_certificate {
        cert::trust(&abs(s), &pki_dir).map_err(|e| format!("the map `{}`: {e}", path.display()))?;
    }
    let creds = Creds {
        security,
        user,
        certificate,
        private_key,
        trust_any_server: map.server_certificate.is_none(),
        pki_dir,
        application_uri: map.application_uri.clone(),
        publishing_interval: std::time::Duration::from_millis(map.publishing_interval_ms.max(1)),
    };
    let mut by_endpoint: BTreeMap<String, Vec<_>> = BTreeMap::new();
    for (name, r) in &map.robots {
        for (key, v) in [
            ("object", Some(&r.object)),
            ("start", r.start.as_ref()),
            ("phase", r.phase.as_ref()),
            ("at", r.at.as_ref()),
        ] {
            if let Some(v) = v {
                nodes::parse_node(name, key, v)
                    .map_err(|e| format!("the map `{}`: {e}", path.display()))?;
            }
        }
        let ep = r.endpoint.clone().unwrap_or_else(|| map.endpoint.clone());
        by_endpoint
            .entry(ep)
            .or_default()
            .push((name.clone(), r.clone()));
    }
    let plans = by_endpoint
        .into_iter()
        .map(|(endpoint, robots)| Plan { endpoint, robots })
        .collect();
    Ok((creds, plans))
}

impl OpcuaSide {
    /// Check the map's files and start the side's thread (reports and state changes
    /// go to `tx`).
    pub fn start(
        map: &OpcuaMap,
        path: &Path,
        security: Security,
        tx: Sender<Input>,
    ) -> Result<OpcuaSide, String> {
        let (creds, plans) = plans(map, path, security)?;
        let (side_tx, side_rx) = unbounded_channel();
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| format!("cannot start the OPC UA runtime: {e}"))?;
        std::thread::spawn(move || rt.block_on(main(plans, Arc::new(creds), side_rx, tx)));
        Ok(OpcuaSide {
            tx: side_tx,
            robots: map.robots.keys().cloned().collect(),
            map_path: path.display().to_string(),
        })
    }
}

impl Controllers for OpcuaSide {
    fn command(&mut self, id: u64, robot: &str, to: &str) {
        let _ = self.tx.send(ToSide::Command(Cmd {
            id,
            robot: robot.into(),
            to: to.into(),
        }));
    }

    fn ack(&mut self, _handle: u64) {}

    fn welcome(&mut self, robots: &HashSet<String>) -> Result<(), String> {
        let mut missing: Vec<&String> = robots.difference(&self.robots).collect();
        let mut extra: Vec<&String> = self.robots.difference(robots).collect();
        missing.sort();
        extra.sort();
        if !missing.is_empty() {
            let m: Vec<&str> = missing.iter().map(|s| s.as_str()).collect();
            return Err(format!(
                "the map `{}` has no `[robots.NAME]` for {} of the cell",
                self.map_path,
                m.join(", ")
            ));
        }
        if !extra.is_empty() {
            let m: Vec<&str> = extra.iter().map(|s| s.as_str()).collect();
            return Err(format!(
                "the map `{}` names {}, which the cell does not have",
                self.map_path,
                m.join(", ")
            ));
        }
        Ok(())
    }

    fn reconciled(&mut self, time: f64, view: &Mirror) {
        let view = view
            .robots()
            .map(|(name, r)| {
                // A motion with its command unanswered may not have started on the
                // server yet: the robot is known where it was before it, with the
                // command out (its start is then one step of the table).
                let phase = match &r.phase {
                    mirror::Phase::Idle | mirror::Phase::Moving { recover: false, .. } => {
                        Phase::Idle
                    }
                    mirror::Phase::Moving { recover: true, .. } | mirror::Phase::Broken => {
                        Phase::Broken
                    }
                    mirror::Phase::Working => Phase::Working,
                    mirror::Phase::Repairing => Phase::Repairing,
                };
                let known = Known {
                    phase,
                    at: r.at.clone(),
                    recover: false,
                };
                (name.clone(), known, r.command.is_some())
            })
            .collect();
        let _ = self.tx.send(ToSide::Reconciled { time, view });
    }
}

/// What the side knows of one robot.
#[derive(Default)]
struct RobotState {
    known: Option<Known>,
    /// The last `At` value seen.
    at: Option<String>,
    /// A command was started that no change has consumed yet.
    commanded: bool,
    /// The last `Phase` value seen.
    phase: Option<Phase>,
}

/// The side's task: routes commands to the servers' tasks and turns their samples
/// into reports.
struct Side {
    tx: Sender<Input>,
    robots: HashMap<String, RobotState>,
    /// Times: `base + (ts - t0)`, once the executor's time is known.
    clock: Option<(f64, Option<f64>)>,
    /// Samples that came before the executor's view.
    held: Vec<Sample>,
    up: Vec<Option<String>>,
    said_up: Option<bool>,
}

async fn main(
    plans: Vec<Plan>,
    creds: Arc<Creds>,
    mut rx: UnboundedReceiver<ToSide>,
    tx: Sender<Input>,
) {
    let (notes_tx, mut notes) = unbounded_channel();
    let mut route: HashMap<String, UnboundedSender<Cmd>> = HashMap::new();
    let n = plans.len();
    for (i, p) in plans.into_iter().enumerate() {
        let (ctx, crx) = unbounded_channel();
        for (r, _) in &p.robots {
            route.insert(r.clone(), ctx.clone());
        }
        tokio::spawn(session::run(i, p, creds.clone(), crx, notes_tx.clone()));
    }
    let mut side = Side {
        tx,
        robots: route
            .keys()
            .map(|r| (r.clone(), RobotState::default()))
            .collect(),
        clock: None,
        held: Vec::new(),
        up: vec![None; n],
        said_up: None,
    };
    loop {
        tokio::select! {
            m = rx.recv() => match m {
                None => return,
                Some(ToSide::Command(c)) => {
                    if let Some(r) = side.robots.get_mut(&c.robot) {
                        r.commanded = true;
                    }
                    if let Some(t) = route.get(&c.robot) {
                        let _ = t.send(c);
                    }
                }
                Some(ToSide::Reconciled { time, view }) => side.reconciled(time, view),
            },
            n = notes.recv() => match n {
                None => return,
                Some(n) => if !side.note(n) { return },
            },
        }
    }
}

impl Side {
    fn send(&self, i: Input) -> bool {
        self.tx.send(i).is_ok()
    }

    fn note(&mut self, n: Note) -> bool {
        match n {
            Note::Up { server, detail } => {
                self.up[server] = Some(detail);
                self.state_changed()
            }
            Note::Down { server, detail } => {
                self.up[server] = None;
                self.said_up = Some(false);
                self.send(Input::Down { detail })
            }
            Note::Refused(detail) => {
                let _ = self.send(Input::Refused { detail });
                false
            }
            Note::Reject { robot, id, reason } => self.send(Input::Report(Report {
                robot,
                source: format!("`Start` of command {id}"),
                raw: reason.clone(),
                event: Ok(Event::Reject {
                    id,
                    reason,
                    time: None,
                }),
                ack: None,
            })),
            Note::Samples(s) => {
                if self.clock.is_none() {
                    self.held.extend(s);
                    true
                } else {
                    self.samples(s)
                }
            }
        }
    }

    /// Up once every server is.
    fn state_changed(&mut self) -> bool {
        if self.up.iter().all(Option::is_some) {
            self.said_up = Some(true);
            let detail: Vec<&str> = self.up.iter().flatten().map(String::as_str).collect();
            return self.send(Input::Up {
                detail: detail.join(", "),
            });
        }
        true
    }

    fn reconciled(&mut self, time: f64, view: Vec<(String, Known, bool)>) {
        for (name, k, commanded) in view {
            if let Some(r) = self.robots.get_mut(&name) {
                if r.known.is_none() {
                    r.known = Some(k);
                    r.commanded |= commanded;
                }
            }
        }
        if self.clock.is_none() {
            // The latest change the servers have shown is the executor's present.
            let t0 = self
                .held
                .iter()
                .filter(|s| !s.at)
                .map(|s| s.ts)
                .reduce(f64::max);
            self.clock = Some((time, t0));
            let held = std::mem::take(&mut self.held);
            self.samples(held);
        }
    }

    fn time(&mut self, ts: f64) -> f64 {
        match &mut self.clock {
            Some((base, Some(t0))) => *base + (ts - *t0).max(0.0),
            Some((base, t0 @ None)) => {
                *t0 = Some(ts);
                *base
            }
            None => 0.0,
        }
    }

    /// The samples of one publish response, in order of their source timestamps
    /// (`At` before `Phase` at the same time). A server that samples its variables
    /// may show a new `At` with no change of `Phase` (the robot left and came back to
    /// the same phase between two samples): such an `At` counts as a change to the
    /// phase last seen, at its time.
    fn samples(&mut self, mut s: Vec<Sample>) -> bool {
        let mut same_phase = Vec::new();
        for x in s.iter().filter(|x| x.at) {
            let of = |y: &&Sample| !y.at && y.robot == x.robot;
            if s.iter().filter(of).any(|y| y.ts >= x.ts) {
                continue; // a change of Phase follows: it reads this At
            }
            let before = s
                .iter()
                .filter(of)
                .max_by(|a, b| a.ts.total_cmp(&b.ts))
                .and_then(|y| y.value.as_ref().ok())
                .and_then(|v| Phase::parse(v));
            let last = self.robots.get(&x.robot).and_then(|r| r.phase);
            if let Some(p) = before.or(last) {
                same_phase.push(Sample {
                    at: false,
                    value: Ok(p.name().to_string()),
                    ..x.clone()
                });
            }
        }
        s.extend(same_phase);
        s.sort_by(|a, b| a.ts.total_cmp(&b.ts).then(b.at.cmp(&a.at)));
        for x in s {
            if !self.sample(x) {
                return false;
            }
        }
        true
    }

    fn sample(&mut self, x: Sample) -> bool {
        let source = format!("node `{}` of {}", x.node, x.robot);
        let bad = |raw: String, why: String| {
            Input::Report(Report {
                robot: x.robot.clone(),
                source: source.clone(),
                raw,
                event: Err(why),
                ack: None,
            })
        };
        let value = match &x.value {
            Ok(v) => v.clone(),
            Err(e) => return self.send(bad(String::new(), e.clone())),
        };
        if x.at {
            if let Some(r) = self.robots.get_mut(&x.robot) {
                r.at = Some(value);
            }
            return true;
        }
        let Some(phase) = Phase::parse(&value) else {
            return self.send(bad(
                format!("Phase `{value}`"),
                "not one of Idle, Moving, Working, Broken, Repairing".into(),
            ));
        };
        let time = self.time(x.ts);
        let Some(r) = self.robots.get_mut(&x.robot) else {
            return true;
        };
        r.phase = Some(phase);
        let Some(known) = r.known.clone() else {
            r.known = Some(Known {
                phase,
                at: r.at.clone().unwrap_or_else(|| "home".into()),
                recover: false,
            });
            return true;
        };
        // No `At` seen yet: the robot is where the bridge knew it.
        let at = r.at.clone().unwrap_or_else(|| known.at.clone());
        let raw = format!(
            "Phase {} -> {} (At `{at}`, before `{}`)",
            known.phase.name(),
            phase.name(),
            known.at
        );
        match phases::change(&x.robot, &known, phase, &at, time, r.commanded) {
            Ok(c) => {
                if c.started {
                    r.commanded = false;
                }
                r.known = Some(c.known);
                for e in c.events {
                    let rep = Report {
                        robot: x.robot.clone(),
                        source: source.clone(),
                        raw: raw.clone(),
                        event: Ok(e),
                        ack: None,
                    };
                    if !self.send(Input::Report(rep)) {
                        return false;
                    }
                }
                true
            }
            Err(why) => {
                // The robot is where the server says, whatever came before.
                r.known = Some(Known {
                    phase,
                    at,
                    recover: false,
                });
                self.send(bad(raw, why))
            }
        }
    }
}
