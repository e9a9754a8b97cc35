//! The MQTT side of `cellc bridge` (and the broker options `cellc twin --mqtt` shares):
//! a persistent session (clean session off) on the broker, the bridge's status topic
//! (`online` retained, `offline` as its last will), commands published retained at
//! QoS 1 on `PREFIX/ROBOT/command`, events read at QoS 1 from `PREFIX/+/event` and
//! acknowledged to the broker only once the executor has answered them (manual
//! acknowledgements), so that the broker delivers them again after a restart of the
//! bridge. The client is `rumqttc`'s blocking one, its event loop on a thread of its
//! own that reconnects with backoff.

use std::collections::HashMap;
use std::path::Path;
use std::sync::mpsc::Sender;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use cell_runtime::control::executor::protocol::{Incoming, parse};
use rumqttc::{Client, Connection, LastWill, MqttOptions, Packet, Publish, QoS, Transport};

use super::link::{Backoff, Controllers, Input, Report};
use super::map::{MqttMap, broker_address, resolve, secret};

/// Where controllers meet the bridge: a broker and the topics' prefix (what `cellc
/// twin --mqtt` plays against).
#[derive(Clone, Debug)]
pub struct MqttTarget {
    pub broker: String,
    pub prefix: String,
    pub ca_file: Option<std::path::PathBuf>,
    /// User name and password on the broker.
    pub user: Option<(String, String)>,
}

/// Where and how to reach a broker.
#[derive(Clone, Debug)]
pub struct Broker {
    pub url: String,
    pub client_id: String,
    pub ca_file: Option<std::path::PathBuf>,
    pub user: Option<(String, String)>,
    /// A retained last will: topic and payload.
    pub will: Option<(String, String)>,
}

impl Broker {
    /// The broker of a bridge's map (its secrets read).
    pub fn of_map(map: &MqttMap, path: &Path) -> Result<Broker, String> {
        let user = match (&map.user, &map.password_file) {
            (Some(u), Some(f)) => Some((u.clone(), secret(path, "password_file", f)?)),
            _ => None,
        };
        Ok(Broker {
            url: map.broker.clone(),
            client_id: map.client_id.clone(),
            ca_file: map.ca_file.as_ref().map(|f| resolve(path, f)),
            user,
            will: Some((format!("{}/bridge/status", map.prefix), "offline".into())),
        })
    }

    /// The client's options: persistent session, keep-alive, manual acks, TLS.
    pub fn options(&self) -> Result<MqttOptions, String> {
        let (host, port, tls) = broker_address(&self.url)?;
        let mut o = MqttOptions::new(self.client_id.clone(), host, port);
        o.set_clean_session(false);
        o.set_keep_alive(Duration::from_secs(5));
        o.set_manual_acks(true);
        o.set_max_packet_size(1 << 20, 1 << 20);
        if let Some((u, p)) = &self.user {
            o.set_credentials(u.clone(), p.clone());
        }
        if let Some((topic, payload)) = &self.will {
            o.set_last_will(LastWill::new(
                topic,
                payload.clone(),
                QoS::AtLeastOnce,
                true,
            ));
        }
        if tls {
            o.set_transport(Transport::tls_with_config(
                rumqttc::TlsConfiguration::Rustls(Arc::new(self.tls_config()?)),
            ));
        }
        Ok(o)
    }

    /// A client and its connection (not yet connected: iterating the connection
    /// connects), TCP without Nagle's delay (every message is one the other side waits
    /// for).
    pub fn client(o: MqttOptions) -> (Client, Connection) {
        let (client, mut connection) = Client::new(o, 1024);
        let mut net = rumqttc::NetworkOptions::new();
        net.set_tcp_nodelay(true);
        connection.eventloop.set_network_options(net);
        (client, connection)
    }

    /// TLS with the `ring` provider, trusting the certificate authorities of
    /// `ca_file` (required with mqtts).
    fn tls_config(&self) -> Result<rustls::ClientConfig, String> {
        use rustls::pki_types::CertificateDer;
        use rustls::pki_types::pem::PemObject;
        let Some(ca) = &self.ca_file else {
            return Err(format!(
                "{}: an mqtts:// broker needs `ca_file` (its certificate authority, PEM)",
                self.url
            ));
        };
        let mut roots = rustls::RootCertStore::empty();
        let certs = CertificateDer::pem_file_iter(ca)
            .map_err(|e| format!("`ca_file` {}: {e}", ca.display()))?;
        for c in certs {
            let c = c.map_err(|e| format!("`ca_file` {}: {e}", ca.display()))?;
            roots
                .add(c)
                .map_err(|e| format!("`ca_file` {}: {e}", ca.display()))?;
        }
        if roots.is_empty() {
            return Err(format!("`ca_file` {} holds no certificate", ca.display()));
        }
        // `ring` is the workspace's TLS provider (no aws-lc, no OpenSSL); rustls marks
        // it deprecated for want of post-quantum key exchange, which brokers do not
        // need yet.
        #[allow(deprecated)]
        let provider = Arc::new(rustls::crypto::ring::default_provider());
        let cfg = rustls::ClientConfig::builder_with_provider(provider)
            .with_safe_default_protocol_versions()
            .map_err(|e| e.to_string())?
            .with_root_certificates(roots)
            .with_no_client_auth();
        Ok(cfg)
    }
}

/// The bridge's MQTT side.
pub struct MqttSide {
    client: Client,
    prefix: String,
    held: Arc<Mutex<HashMap<u64, Publish>>>,
}

impl MqttSide {
    /// Connect (on a thread of its own: reports and state changes go to `tx`).
    pub fn start(map: &MqttMap, path: &Path, tx: Sender<Input>) -> Result<MqttSide, String> {
        let broker = Broker::of_map(map, path)?;
        let (client, connection) = Broker::client(broker.options()?);
        let held = Arc::new(Mutex::new(HashMap::new()));
        let side = MqttSide {
            client: client.clone(),
            prefix: map.prefix.clone(),
            held: held.clone(),
        };
        let prefix = map.prefix.clone();
        std::thread::spawn(move || event_loop(connection, client, prefix, broker.url, held, tx));
        Ok(side)
    }
}

impl Controllers for MqttSide {
    fn command(&mut self, id: u64, robot: &str, to: &str) {
        let line = serde_json::json!({"type": "command", "id": id, "robot": robot, "to": to});
        let topic = format!("{}/{robot}/command", self.prefix);
        // Queued while the broker is away; the event loop sends it on reconnection.
        let _ = self
            .client
            .publish(topic, QoS::AtLeastOnce, true, line.to_string().into_bytes());
    }

    fn ack(&mut self, handle: u64) {
        let p = self.held.lock().ok().and_then(|mut h| h.remove(&handle));
        if let Some(p) = p {
            let _ = self.client.try_ack(&p);
        }
    }
}

/// What a payload on `PREFIX/ROBOT/event` says.
fn event_of(raw: &str) -> Result<cell_runtime::control::executor::protocol::Event, String> {
    match parse(raw) {
        Ok(Incoming::Event(e)) => Ok(e),
        Ok(_) => Err("not an event (arrived, interrupted, done, repaired, reject)".into()),
        Err(e) => Err(e),
    }
}

fn event_loop(
    mut connection: Connection,
    client: Client,
    prefix: String,
    url: String,
    held: Arc<Mutex<HashMap<u64, Publish>>>,
    tx: Sender<Input>,
) {
    let mut backoff = Backoff::default();
    let mut next = 0u64;
    for n in connection.iter() {
        let msg = match n {
            Ok(rumqttc::Event::Incoming(Packet::ConnAck(c))) => {
                backoff.reset();
                let _ = client.try_subscribe(format!("{prefix}/+/event"), QoS::AtLeastOnce);
                let _ = client.try_publish(
                    format!("{prefix}/bridge/status"),
                    QoS::AtLeastOnce,
                    true,
                    "online",
                );
                let s = if c.session_present {
                    ", session resumed"
                } else {
                    ""
                };
                Input::Up {
                    detail: format!("broker {url}{s}"),
                }
            }
            Ok(rumqttc::Event::Incoming(Packet::Publish(p))) => {
                let robot = p
                    .topic
                    .strip_prefix(&format!("{prefix}/"))
                    .and_then(|r| r.strip_suffix("/event"))
                    .unwrap_or("")
                    .to_string();
                let raw = String::from_utf8_lossy(&p.payload).into_owned();
                next += 1;
                let source = format!("`{}`", p.topic);
                if let Ok(mut h) = held.lock() {
                    h.insert(next, p);
                }
                Input::Report(Report {
                    robot,
                    source,
                    event: event_of(&raw),
                    raw,
                    ack: Some(next),
                })
            }
            Ok(_) => continue,
            Err(e) => {
                if let Some(why) = refusal(&e) {
                    let _ = tx.send(Input::Refused {
                        detail: format!("the broker {url} refused the bridge: {why}"),
                    });
                    return;
                }
                let _ = tx.send(Input::Down {
                    detail: format!("broker {url}: {e}"),
                });
                std::thread::sleep(backoff.sleep_time());
                continue;
            }
        };
        if tx.send(msg).is_err() {
            return;
        }
    }
}

/// Why the broker refused a client for good (its credentials, its certificate), or
/// `None` for a break that trying again may mend.
pub fn refusal(e: &rumqttc::ConnectionError) -> Option<String> {
    use rumqttc::{ConnectReturnCode as C, ConnectionError as E, TlsError as T};
    match e {
        E::ConnectionRefused(C::BadUserNamePassword) => Some("bad user name or password".into()),
        E::ConnectionRefused(C::NotAuthorized) => Some(
            "not authorized (a wrong user name or password, or none where the broker asks for one)"
                .into(),
        ),
        E::ConnectionRefused(C::BadClientId) => Some("the client id was refused".into()),
        E::Tls(T::Io(io)) if io.kind() == std::io::ErrorKind::InvalidData => Some(format!(
            "TLS: {io} (is `ca_file` the broker's certificate authority?)"
        )),
        E::Tls(T::Io(_)) => None,
        E::Tls(other) => Some(format!("TLS: {other}")),
        _ => None,
    }
}
