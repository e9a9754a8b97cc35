//! One OPC UA server of the cell, as the bridge's client sees it: a session (the
//! client's event loop reconnects with backoff, at most 5 s between attempts, and
//! recreates the subscription after a restart of the server), the check of its
//! robots' nodes at the first connection, one subscription on every robot's `Phase`
//! and `At` (sampling interval 0, queue 16, source timestamps), and the `Start` calls.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use futures_util::StreamExt;
use opcua::client::{
    ClientBuilder, IdentityToken, MonitoredItemMap, OnSubscriptionNotificationCore, Password,
    Session, SessionPollResult,
};
use opcua::crypto::SecurityPolicy;
use opcua::types::{
    DataChangeNotification, EndpointDescription, MessageSecurityMode, MonitoredItemCreateRequest,
    MonitoringMode, MonitoringParameters, NodeId, NotificationMessage, StatusCode,
    TimestampsToReturn, Variant,
};
use tokio::sync::mpsc::{UnboundedReceiver, UnboundedSender};

use super::nodes::{Nodes, resolve};
use crate::commands::bridge::link::Backoff;
use crate::commands::bridge::map::{OpcuaRobot, Security};

/// How the bridge presents itself to every server.
pub struct Creds {
    pub security: Security,
    pub user: Option<(String, String)>,
    pub certificate: Option<PathBuf>,
    pub private_key: Option<PathBuf>,
    /// Trust any server certificate (none given in the map).
    pub trust_any_server: bool,
    pub pki_dir: PathBuf,
    pub application_uri: String,
    pub publishing_interval: Duration,
}

/// A server and the robots it holds.
pub struct Plan {
    pub endpoint: String,
    pub robots: Vec<(String, OpcuaRobot)>,
}

/// A value of a `Phase` or `At` variable.
#[derive(Clone, Debug)]
pub struct Sample {
    pub robot: String,
    /// `At` (else `Phase`).
    pub at: bool,
    pub node: String,
    pub value: Result<String, String>,
    /// The source timestamp, seconds since 1970.
    pub ts: f64,
}

/// What a server's task tells the bridge's OPC UA side.
pub enum Note {
    Up {
        server: usize,
        detail: String,
    },
    Down {
        server: usize,
        detail: String,
    },
    Refused(String),
    /// The values of one publish response (or the first ones of a subscription).
    Samples(Vec<Sample>),
    /// `Start` answered `Bad…`: a reject of command `id`.
    Reject {
        robot: String,
        id: u64,
        reason: String,
    },
}

/// A command to start.
pub struct Cmd {
    pub id: u64,
    pub robot: String,
    pub to: String,
}

/// Status codes no reconnection mends: the credentials, the certificates, the
/// security asked for.
fn fatal(s: StatusCode) -> Option<&'static str> {
    let why = match s {
        StatusCode::BadUserAccessDenied
        | StatusCode::BadIdentityTokenInvalid
        | StatusCode::BadIdentityTokenRejected => {
            "the user name or password was refused (`user`, `password_file`)"
        }
        StatusCode::BadCertificateUntrusted
        | StatusCode::BadSecurityChecksFailed
        | StatusCode::BadCertificateInvalid
        | StatusCode::BadCertificateUriInvalid
        | StatusCode::BadCertificateTimeInvalid
        | StatusCode::BadCertificateRevoked
        | StatusCode::BadCertificateUseNotAllowed => {
            "a certificate was refused (does the server trust the bridge's `certificate`, and the map's `server_certificate` the server's?)"
        }
        StatusCode::BadSecurityPolicyRejected | StatusCode::BadSecurityModeRejected => {
            "the server refused the security asked for (`security`)"
        }
        _ => return None,
    };
    Some(why)
}

fn policy_mode(s: Security) -> (SecurityPolicy, MessageSecurityMode) {
    match s {
        Security::None => (SecurityPolicy::None, MessageSecurityMode::None),
        Security::Sign => (SecurityPolicy::Basic256Sha256, MessageSecurityMode::Sign),
        Security::SignAndEncrypt => (
            SecurityPolicy::Basic256Sha256,
            MessageSecurityMode::SignAndEncrypt,
        ),
    }
}

/// `url` with the scheme, host and port of `ours` (a server may advertise a name the
/// bridge cannot reach).
fn with_our_host(url: &str, ours: &str) -> String {
    let path = |u: &str| {
        u.strip_prefix("opc.tcp://")
            .and_then(|r| r.find('/').map(|i| r[i..].to_string()))
            .unwrap_or_default()
    };
    let base = ours.strip_prefix("opc.tcp://").unwrap_or(ours);
    let hostport = base.split('/').next().unwrap_or(base);
    format!("opc.tcp://{hostport}{}", path(url))
}

/// The subscription's callback: each publish response becomes one [`Note::Samples`].
struct Notify {
    by_node: HashMap<NodeId, (String, bool)>,
    notes: UnboundedSender<Note>,
}

impl OnSubscriptionNotificationCore for Notify {
    fn on_subscription_notification(
        &mut self,
        notification: NotificationMessage,
        items: MonitoredItemMap<'_>,
    ) {
        let mut out = Vec::new();
        for obj in notification.notification_data.into_iter().flatten() {
            if let Some(v) = obj.into_inner_as::<DataChangeNotification>() {
                for n in v.monitored_items.into_iter().flatten() {
                    let Some(item) = items.get(n.client_handle) else {
                        continue;
                    };
                    let node = &item.item_to_monitor().node_id;
                    let Some((robot, at)) = self.by_node.get(node) else {
                        continue;
                    };
                    let d = n.value;
                    let ts = d
                        .source_timestamp
                        .or(d.server_timestamp)
                        .map(|t| t.as_chrono().timestamp_micros() as f64 / 1e6)
                        .unwrap_or_else(now_s);
                    let value = match (&d.value, d.status()) {
                        (_, s) if !s.is_good() => Err(format!("status {s}")),
                        (Some(Variant::String(s)), _) => Ok(s.as_ref().to_string()),
                        (other, _) => Err(format!("not a String: {other:?}")),
                    };
                    out.push(Sample {
                        robot: robot.clone(),
                        at: *at,
                        node: node.to_string(),
                        value,
                        ts,
                    });
                }
            }
        }
        if !out.is_empty() {
            let _ = self.notes.send(Note::Samples(out));
        }
    }
}

fn now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or_default()
}

/// Connect: the server's endpoints, the one of the map's security, a session.
async fn connect(
    client: &mut opcua::client::Client,
    endpoint: &str,
    creds: &Creds,
) -> Result<
    (
        Arc<Session>,
        opcua::client::SessionEventLoop<opcua::client::transport::TcpConnector>,
    ),
    (String, bool),
> {
    let eps = tokio::time::timeout(
        Duration::from_secs(5),
        client.get_server_endpoints_from_url(endpoint),
    )
    .await
    .map_err(|_| (format!("{endpoint}: no answer in 5 s"), false))?
    .map_err(|e| (format!("{endpoint}: {e}"), false))?;
    let (policy, mode) = policy_mode(creds.security);
    let Some(ep) = eps
        .iter()
        .find(|e| {
            e.security_mode == mode
                && SecurityPolicy::from_uri(e.security_policy_uri.as_ref()) == policy
        })
        .cloned()
    else {
        let offered: Vec<String> = eps
            .iter()
            .map(|e| {
                format!(
                    "{}:{}",
                    SecurityPolicy::from_uri(e.security_policy_uri.as_ref()),
                    e.security_mode
                )
            })
            .collect();
        return Err((
            format!(
                "the server at {endpoint} offers no endpoint with security {} (it offers {})",
                match creds.security {
                    Security::None => "None".to_string(),
                    _ => format!("{policy}:{mode}"),
                },
                offered.join(", ")
            ),
            true,
        ));
    };
    let ep = EndpointDescription {
        endpoint_url: with_our_host(ep.endpoint_url.as_ref(), endpoint).into(),
        ..ep
    };
    let identity = match &creds.user {
        Some((u, p)) => IdentityToken::UserName(u.clone(), Password(p.clone())),
        None => IdentityToken::Anonymous,
    };
    client
        .connect_to_endpoint_directly(ep, identity)
        .map_err(|e| (format!("{endpoint}: {e}"), false))
}

/// Create the subscription on every robot's `Phase` and `At`.
async fn subscribe(
    session: &Session,
    nodes: &[(String, Nodes)],
    creds: &Creds,
    notes: &UnboundedSender<Note>,
) -> Result<(), String> {
    let mut by_node = HashMap::new();
    let mut items = Vec::new();
    for (robot, n) in nodes {
        for (id, at) in [(&n.at, true), (&n.phase, false)] {
            by_node.insert(id.clone(), (robot.clone(), at));
            items.push(MonitoredItemCreateRequest::new(
                id.clone().into(),
                MonitoringMode::Reporting,
                MonitoringParameters {
                    sampling_interval: 0.0,
                    queue_size: 16,
                    discard_oldest: true,
                    ..Default::default()
                },
            ));
        }
    }
    let cb = Notify {
        by_node,
        notes: notes.clone(),
    };
    let sub = session
        .create_subscription(creds.publishing_interval, 600, 10, 0, 0, true, cb)
        .await
        .map_err(|e| format!("creating the subscription: {e}"))?;
    let made = session
        .create_monitored_items(sub, TimestampsToReturn::Both, items)
        .await
        .map_err(|e| format!("creating the monitored items: {e}"))?;
    for m in made {
        if !m.result.status_code.is_good() {
            return Err(format!(
                "monitoring `{}`: {}",
                m.item_to_monitor.node_id, m.result.status_code
            ));
        }
    }
    Ok(())
}

/// Call `Start(id, to)` on `robot`'s object; a `Bad…` status is a reject.
async fn start(session: Arc<Session>, n: Nodes, cmd: Cmd, notes: UnboundedSender<Note>) {
    let args = vec![Variant::Int64(cmd.id as i64), Variant::from(cmd.to.clone())];
    match session
        .call_one((n.object.clone(), n.start.clone(), Some(args)))
        .await
    {
        Ok(r) if r.status_code.is_bad() => {
            let _ = notes.send(Note::Reject {
                robot: cmd.robot,
                id: cmd.id,
                reason: r.status_code.to_string(),
            });
        }
        // Good; or the call did not get through: the bridge calls it again at the
        // reconnection (a repeat is a no-op on the server).
        _ => {}
    }
}

/// Run one server's side until the bridge stops.
pub async fn run(
    server: usize,
    plan: Plan,
    creds: Arc<Creds>,
    mut cmds: UnboundedReceiver<Cmd>,
    notes: UnboundedSender<Note>,
) {
    let mut b = ClientBuilder::new()
        .application_name("cellc bridge")
        .application_uri(creds.application_uri.clone())
        .product_uri(creds.application_uri.clone())
        .pki_dir(creds.pki_dir.clone())
        .trust_server_certs(creds.trust_any_server)
        .session_retry_limit(0)
        .recreate_subscriptions(false)
        .session_retry_initial(Duration::from_millis(100))
        .session_retry_max(crate::commands::bridge::link::MAX_BACKOFF)
        .keep_alive_interval(Duration::from_secs(1))
        .max_failed_keep_alive_count(3)
        .request_timeout(Duration::from_secs(5))
        .min_publish_interval(Duration::from_millis(1))
        .session_timeout(30_000);
    if let (Some(c), Some(k)) = (&creds.certificate, &creds.private_key) {
        b = b.certificate_path(c.clone()).private_key_path(k.clone());
    }
    let mut client = match b.client() {
        Ok(c) => c,
        Err(e) => {
            let _ = notes.send(Note::Refused(format!(
                "the OPC UA client for {}: {}",
                plan.endpoint,
                e.join("; ")
            )));
            return;
        }
    };
    let mut backoff = Backoff::default();
    let mut resolved: Option<Vec<(String, Nodes)>> = None;
    let mut queued: Vec<Cmd> = Vec::new();
    loop {
        let (session, event_loop) = match connect(&mut client, &plan.endpoint, &creds).await {
            Ok(x) => x,
            Err((why, true)) => {
                let _ = notes.send(Note::Refused(why));
                return;
            }
            Err((why, false)) => {
                let _ = notes.send(Note::Down {
                    server,
                    detail: why,
                });
                let wait = backoff.sleep_time();
                drain(&mut cmds, &mut queued, wait).await;
                continue;
            }
        };
        // The event loop runs on a task of its own (every request needs it polled);
        // what it reports comes here.
        let (poll_tx, mut polls) = tokio::sync::mpsc::unbounded_channel();
        let poller = tokio::spawn(async move {
            let stream = event_loop.enter();
            tokio::pin!(stream);
            while let Some(r) = stream.next().await {
                let end = r.is_err();
                if poll_tx.send(r).is_err() || end {
                    return;
                }
            }
        });
        let mut up = false;
        loop {
            tokio::select! {
                r = polls.recv() => match r {
                    Some(Ok(SessionPollResult::Reconnected(_))) => {
                        backoff.reset();
                        if resolved.is_none() {
                            let mut all = Vec::new();
                            for (robot, r) in &plan.robots {
                                match resolve(&session, &plan.endpoint, robot, r).await {
                                    Ok(n) => all.push((robot.clone(), n)),
                                    Err(e) => {
                                        let _ = notes.send(Note::Refused(format!("the map: {e}")));
                                        return;
                                    }
                                }
                            }
                            resolved = Some(all);
                        }
                        // A new session every time: a new subscription, whose first
                        // values the side compares with what it knew.
                        let nodes = resolved.as_deref().unwrap_or_default();
                        if let Err(e) = subscribe(&session, nodes, &creds, &notes).await {
                            let _ = notes.send(Note::Down { server, detail: format!("{}: {e}", plan.endpoint) });
                            break;
                        }
                        up = true;
                        let _ = notes.send(Note::Up { server, detail: format!("OPC UA server {}", plan.endpoint) });
                        for c in queued.drain(..) {
                            dispatch(&session, resolved.as_deref(), c, &notes);
                        }
                    }
                    // The session is given up at once and made anew by this loop
                    // (with its backoff), rather than reactivated by the client.
                    Some(Ok(SessionPollResult::ConnectionLost(s))) => {
                        let _ = notes.send(Note::Down { server, detail: format!("{}: connection lost ({s})", plan.endpoint) });
                        break;
                    }
                    Some(Ok(SessionPollResult::ReconnectFailed(s))) | Some(Err(s)) => {
                        if let Some(why) = fatal(s) {
                            let _ = notes.send(Note::Refused(format!("the server at {} refused the bridge: {why} ({s})", plan.endpoint)));
                            return;
                        }
                        let _ = notes.send(Note::Down { server, detail: format!("{}: {s}", plan.endpoint) });
                        break;
                    }
                    Some(Ok(_)) => {}
                    None => break,
                },
                c = cmds.recv() => match c {
                    Some(c) if up => dispatch(&session, resolved.as_deref(), c, &notes),
                    Some(c) => queued.push(c),
                    None => return,
                },
            }
        }
        let _ = tokio::time::timeout(Duration::from_secs(2), session.disconnect()).await;
        poller.abort();
        let wait = backoff.sleep_time();
        drain(&mut cmds, &mut queued, wait).await;
    }
}

/// Start `c` on its robot's nodes.
fn dispatch(
    session: &Arc<Session>,
    resolved: Option<&[(String, Nodes)]>,
    c: Cmd,
    notes: &UnboundedSender<Note>,
) {
    let Some(n) = resolved.and_then(|r| r.iter().find(|(name, _)| *name == c.robot)) else {
        return;
    };
    tokio::spawn(start(session.clone(), n.1.clone(), c, notes.clone()));
}

/// Wait `wait`, keeping the commands that come meanwhile (only the last of each
/// robot matters: the bridge re-sends every unanswered one at the reconnection).
async fn drain(cmds: &mut UnboundedReceiver<Cmd>, queued: &mut Vec<Cmd>, wait: Duration) {
    let until = tokio::time::Instant::now() + wait;
    while let Ok(Some(c)) = tokio::time::timeout_at(until, cmds.recv()).await {
        queued.retain(|q| q.robot != c.robot);
        queued.push(c);
    }
}
