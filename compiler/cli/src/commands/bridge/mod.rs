//! `cellc bridge`: the cell's controllers connected to `cellc serve`. One connection
//! to the executor as the cell (`docs/PROTOCOL.md`); on the other side the controllers'
//! own interface, named by the subcommand and described by a map file
//! (`docs/BRIDGES.md`). The loop that both interfaces share is [`relay`]; each interface
//! is a module of its own that turns commands into its calls and its notifications
//! into reports.
//!
//! It runs until it is stopped. Either side may go away and come back: the bridge
//! reconnects with backoff (at most 5 s between attempts), says so on stderr and to
//! the executor's observers (`bridge` messages), re-issues the commands still
//! unanswered and forwards the events the executor has not acknowledged. A bad report
//! of a controller is logged with the input and counted; it never stops the bridge.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;

use codespan_reporting::term::termcolor::WriteColor;

use crate::common::usage_error;
use crate::net::ClientAuth;

pub mod executor;
pub mod link;
pub mod map;
pub mod mirror;
pub mod mqtt;
pub mod opcua;
pub mod order;
pub mod relay;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub interface: Interface,
}

#[derive(clap::Subcommand, Debug)]
pub enum Interface {
    /// The controllers are clients of an MQTT broker: commands on
    /// PREFIX/ROBOT/command (retained, QoS 1), events on PREFIX/ROBOT/event
    Mqtt(MqttArgs),
    /// Every controller (or the cell's PLC) is an OPC UA server: Start(id, target) is
    /// called on each robot's object, events come from a subscription on its Phase
    /// and At
    Opcua(OpcuaArgs),
}

/// How the bridge reaches the executor (the client options of `cellc twin`).
#[derive(clap::Args, Debug)]
pub struct ServeArgs {
    /// The executor (`cellc serve --listen HOST:PORT`)
    #[arg(long, value_name = "HOST:PORT")]
    pub serve: String,
    #[command(flatten)]
    pub auth: ExecutorAuth,
}

/// TLS and the cell token towards the executor, for both interfaces.
#[derive(clap::Args, Debug)]
pub struct ExecutorAuth {
    /// Connect with TLS, trusting the system's root certificates (or --tls-ca)
    #[arg(long)]
    pub tls: bool,
    /// Connect with TLS, trusting the certificates of this PEM file
    #[arg(long, value_name = "PEM")]
    pub tls_ca: Option<PathBuf>,
    /// The cell's token (first line of the file), for an executor with --auth (or the
    /// map's `serve_token_file`)
    #[arg(long, value_name = "FILE")]
    pub token_file: Option<PathBuf>,
}

impl ExecutorAuth {
    /// TLS and the cell token: `--token-file`, or else the map's `serve_token_file`.
    fn auth(&self, map_path: &Path, map_token: Option<&Path>) -> Result<ClientAuth, String> {
        let token_file = match (&self.token_file, map_token) {
            (Some(_), Some(_)) => {
                return Err(format!(
                    "--token-file and the map's `serve_token_file` (in `{}`) both give the cell token; keep one",
                    map_path.display()
                ));
            }
            (Some(f), None) => Some(f.clone()),
            (None, Some(f)) => Some(map::resolve(map_path, f)),
            (None, None) => None,
        };
        ClientAuth::from_args(self.tls, self.tls_ca.as_deref(), token_file.as_deref())
    }
}

#[derive(clap::Args, Debug)]
pub struct MqttArgs {
    #[command(flatten)]
    pub serve: ServeArgs,
    /// The map file (TOML): broker, prefix, client id, TLS and credentials
    #[arg(long, value_name = "FILE")]
    pub map: PathBuf,
}

#[derive(clap::Args, Debug)]
pub struct OpcuaArgs {
    /// The executor (`cellc serve --listen HOST:PORT`)
    #[arg(long, value_name = "HOST:PORT", required_unless_present = "make_cert")]
    pub serve: Option<String>,
    #[command(flatten)]
    pub auth: ExecutorAuth,
    /// The map file (TOML): endpoint, security, credentials, every robot's object
    #[arg(long, value_name = "FILE", required_unless_present = "make_cert")]
    pub map: Option<PathBuf>,
    /// Write a self-signed client certificate (DIR/cert.pem, DIR/key.pem) with the
    /// application URI the bridge presents, and stop
    #[arg(long, value_name = "DIR", conflicts_with_all = ["serve", "map"])]
    pub make_cert: Option<PathBuf>,
    /// The application URI for --make-cert (the map's `application_uri`)
    #[arg(long, value_name = "URI", default_value = map::APPLICATION_URI, requires = "make_cert")]
    pub application_uri: String,
}

/// `cellc bridge …`.
pub fn run(a: &Args, _stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    match &a.interface {
        Interface::Mqtt(m) => run_mqtt(m, stderr),
        Interface::Opcua(o) => run_opcua(o, _stdout, stderr),
    }
}

fn run_opcua(a: &OpcuaArgs, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    if let Some(dir) = &a.make_cert {
        return match opcua::cert::make(dir, &a.application_uri) {
            Ok((c, k)) => {
                let _ = writeln!(
                    stdout,
                    "wrote {c} and {k} (application URI {}): give them as `certificate` and `private_key` in the map, and make the server trust {c}",
                    a.application_uri
                );
                0
            }
            Err(e) => usage_error(stderr, &e),
        };
    }
    let (Some(map_path), Some(serve)) = (&a.map, &a.serve) else {
        return usage_error(stderr, "--serve and --map are needed");
    };
    let map: map::OpcuaMap = match map::load(map_path) {
        Ok(m) => m,
        Err(e) => return usage_error(stderr, &e),
    };
    let security = match map.validate(map_path) {
        Ok(s) => s,
        Err(e) => return usage_error(stderr, &e),
    };
    let auth = match a.auth.auth(map_path, map.serve_token_file.as_deref()) {
        Ok(x) => x,
        Err(e) => return usage_error(stderr, &e),
    };
    let (tx, rx) = mpsc::channel();
    let mut side = match opcua::OpcuaSide::start(&map, map_path, security, tx.clone()) {
        Ok(s) => s,
        Err(e) => return usage_error(stderr, &e),
    };
    if security != map::Security::None && map.server_certificate.is_none() {
        let _ = writeln!(
            stderr,
            "bridge: warning: the map gives no `server_certificate`: any server certificate is trusted"
        );
    }
    let _ = writeln!(
        stderr,
        "bridge: opcua endpoint {} security {}, {} robots, executor {serve}",
        map.endpoint,
        map.security,
        map.robots.len()
    );
    let exec = executor::ExecutorLink::new(serve.clone(), auth, tx);
    let window = Duration::from_millis(map.order_window_ms);
    let mut bridge = relay::Bridge::new(exec, &mut side, rx, window, stderr);
    match bridge.run() {
        Ok(()) => 0,
        Err(e) => {
            drop(bridge);
            usage_error(stderr, &e)
        }
    }
}

fn run_mqtt(a: &MqttArgs, stderr: &mut dyn WriteColor) -> i32 {
    let map: map::MqttMap = match map::load(&a.map) {
        Ok(m) => m,
        Err(e) => return usage_error(stderr, &e),
    };
    if let Err(e) = map.validate(&a.map) {
        return usage_error(stderr, &e);
    }
    let auth = match a.serve.auth.auth(&a.map, map.serve_token_file.as_deref()) {
        Ok(x) => x,
        Err(e) => return usage_error(stderr, &e),
    };
    let (tx, rx) = mpsc::channel();
    let mut side = match mqtt::MqttSide::start(&map, &a.map, tx.clone()) {
        Ok(s) => s,
        Err(e) => return usage_error(stderr, &e),
    };
    let _ = writeln!(
        stderr,
        "bridge: mqtt broker {} prefix `{}`, executor {}",
        map.broker, map.prefix, a.serve.serve
    );
    let exec = executor::ExecutorLink::new(a.serve.serve.clone(), auth, tx);
    let window = Duration::from_millis(map.order_window_ms);
    let mut bridge = relay::Bridge::new(exec, &mut side, rx, window, stderr);
    match bridge.run() {
        Ok(()) => 0,
        Err(e) => {
            drop(bridge);
            usage_error(stderr, &e)
        }
    }
}
