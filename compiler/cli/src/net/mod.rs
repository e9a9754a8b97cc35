//! A client's connection to the executor (`cellc twin`, `cellc bridge`): plain TCP or
//! TLS, split into a reading and a writing half for two threads, and the token a
//! client presents in its `hello` (read from a file, so that it is never on a command
//! line or in a process listing).

pub mod tls;

use std::io::{self, Read, Write};
use std::net::TcpStream;
use std::path::Path;
use std::sync::Arc;

/// How a client reaches the executor: TLS (with the CA that signed the executor's
/// certificate, or the system's roots) and the token of its role.
#[derive(Clone, Default)]
pub struct ClientAuth {
    /// TLS: `None` for plain TCP.
    pub tls: Option<Arc<rustls::ClientConfig>>,
    /// The token of the `hello`.
    pub token: Option<String>,
}

impl ClientAuth {
    /// From the command line's `--tls`, `--tls-ca` and `--token-file`.
    pub fn from_args(
        tls: bool,
        ca: Option<&Path>,
        token_file: Option<&Path>,
    ) -> Result<ClientAuth, String> {
        let tls = if tls || ca.is_some() {
            Some(tls::client_config(ca)?)
        } else {
            None
        };
        let token = token_file.map(read_token).transpose()?;
        Ok(ClientAuth { tls, token })
    }

    /// The `"token"` member of a hello (with its leading comma), or nothing.
    pub fn hello_field(&self) -> String {
        match &self.token {
            Some(t) => format!(",\"token\":{}", serde_json::Value::String(t.clone())),
            None => String::new(),
        }
    }
}

/// The token in the first line of `path` (surrounding white space removed).
pub fn read_token(path: &Path) -> Result<String, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read the token file `{}`: {e}", path.display()))?;
    let token = text.lines().next().unwrap_or("").trim().to_string();
    if token.is_empty() {
        return Err(format!("the token file `{}` is empty", path.display()));
    }
    Ok(token)
}

/// The two halves of a connection, and what shuts it down.
pub struct Duplex {
    pub reader: Box<dyn Read + Send>,
    pub writer: Box<dyn Write + Send>,
    /// The socket (a clone), to shut the connection down from either side.
    pub sock: TcpStream,
}

/// Split an open TCP connection to `addr` (`HOST:PORT`), with TLS when `auth` asks.
pub fn client(sock: TcpStream, addr: &str, auth: &ClientAuth) -> io::Result<Duplex> {
    let _ = sock.set_nodelay(true);
    let shut = sock.try_clone()?;
    match &auth.tls {
        None => {
            let r = sock.try_clone()?;
            Ok(Duplex {
                reader: Box::new(r),
                writer: Box::new(sock),
                sock: shut,
            })
        }
        Some(cfg) => {
            let (r, w) = tls::connect(sock, host_of(addr), cfg.clone())?;
            Ok(Duplex {
                reader: Box::new(r),
                writer: Box::new(w),
                sock: shut,
            })
        }
    }
}

/// The host of `HOST:PORT` (`[::1]:7811` gives `::1`).
pub fn host_of(addr: &str) -> &str {
    let host = addr.rsplit_once(':').map_or(addr, |(h, _)| h);
    host.trim_start_matches('[').trim_end_matches(']')
}
