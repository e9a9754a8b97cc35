//! TLS over the protocol's TCP connections (rustls, its `ring` provider): the
//! executor's server configuration from PEM files, a client's from a CA file or the
//! system's roots, and a connection split into a reading and a writing half that two
//! threads use at once, as the plain TCP connections are (`TcpStream::try_clone`).
//!
//! rustls is sans-I/O: one `Connection` holds the session, and bytes go in and out
//! through `read_tls`/`write_tls`. `rustls::StreamOwned` joins it to one socket for
//! one thread; the executor and the twin read on one thread and write on another, so
//! this module shares the session behind a mutex instead. The reader blocks on the
//! socket without the lock; both halves send the session's records under a second
//! lock, the writing socket's, taken before the session's, so that records leave in
//! the order the session made them and no two locks are ever taken the other way.

use std::io::{self, Read, Write};
use std::net::TcpStream;
use std::path::Path;
use std::sync::{Arc, Mutex, MutexGuard};

use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, PrivateKeyDer, ServerName};

/// ring's provider: it builds with a C compiler alone (aws-lc-rs, rustls's other one,
/// also needs CMake). rustls marks it deprecated for want of post-quantum key
/// exchange; its classical suites are what controllers and browsers speak today.
#[allow(deprecated)]
fn provider() -> Arc<rustls::crypto::CryptoProvider> {
    Arc::new(rustls::crypto::ring::default_provider())
}

/// The executor's TLS configuration: its certificate chain and private key (PEM).
pub fn server_config(cert: &Path, key: &Path) -> Result<Arc<rustls::ServerConfig>, String> {
    let certs: Vec<CertificateDer<'static>> = CertificateDer::pem_file_iter(cert)
        .and_then(|it| it.collect::<Result<Vec<_>, _>>())
        .map_err(|e| format!("cannot read the certificate `{}`: {e}", cert.display()))?;
    if certs.is_empty() {
        return Err(format!("`{}` holds no PEM certificate", cert.display()));
    }
    let key = PrivateKeyDer::from_pem_file(key)
        .map_err(|e| format!("cannot read the private key `{}`: {e}", key.display()))?;
    rustls::ServerConfig::builder_with_provider(provider())
        .with_safe_default_protocol_versions()
        .map_err(|e| e.to_string())?
        .with_no_client_auth()
        .with_single_cert(certs, key)
        .map(Arc::new)
        .map_err(|e| format!("the certificate and the key do not make a TLS server: {e}"))
}

/// A client's TLS configuration: the certificates of `ca` (PEM) as the only roots, or
/// the system's roots without one.
pub fn client_config(ca: Option<&Path>) -> Result<Arc<rustls::ClientConfig>, String> {
    let mut roots = rustls::RootCertStore::empty();
    match ca {
        Some(ca) => {
            let certs = CertificateDer::pem_file_iter(ca)
                .and_then(|it| it.collect::<Result<Vec<_>, _>>())
                .map_err(|e| format!("cannot read the CA file `{}`: {e}", ca.display()))?;
            if certs.is_empty() {
                return Err(format!("`{}` holds no PEM certificate", ca.display()));
            }
            for c in certs {
                roots
                    .add(c)
                    .map_err(|e| format!("`{}`: not a CA certificate: {e}", ca.display()))?;
            }
        }
        None => {
            for c in rustls_native_certs::load_native_certs().certs {
                let _ = roots.add(c);
            }
            if roots.is_empty() {
                return Err(
                    "no system root certificates were found; give the executor's \
                            CA with --tls-ca"
                        .into(),
                );
            }
        }
    }
    Ok(Arc::new(
        rustls::ClientConfig::builder_with_provider(provider())
            .with_safe_default_protocol_versions()
            .map_err(|e| e.to_string())?
            .with_root_certificates(roots)
            .with_no_client_auth(),
    ))
}

struct Shared {
    session: Mutex<rustls::Connection>,
    /// The writing socket; its lock orders the records sent by both halves.
    wsock: Mutex<TcpStream>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Shared {
    /// Send every record the session has made.
    fn send_records(&self) -> io::Result<()> {
        let mut w = lock(&self.wsock);
        loop {
            let mut bytes = Vec::new();
            {
                let mut s = lock(&self.session);
                while s.wants_write() {
                    s.write_tls(&mut bytes)?;
                }
            }
            if bytes.is_empty() {
                return w.flush();
            }
            w.write_all(&bytes)?;
        }
    }
}

/// The reading half of a TLS connection.
pub struct TlsReader {
    shared: Arc<Shared>,
    sock: TcpStream,
    /// Bytes read from the socket and not yet given to the session.
    pending: Vec<u8>,
}

/// The writing half of a TLS connection.
pub struct TlsWriter {
    shared: Arc<Shared>,
}

/// Split a TLS session over `sock` into halves for two threads. The handshake runs
/// as the reader reads (and the writer's data waits in the session until it is done).
pub fn split(sock: TcpStream, session: rustls::Connection) -> io::Result<(TlsReader, TlsWriter)> {
    let shared = Arc::new(Shared {
        session: Mutex::new(session),
        wsock: Mutex::new(sock.try_clone()?),
    });
    shared.send_records()?;
    Ok((
        TlsReader {
            shared: shared.clone(),
            sock,
            pending: Vec::new(),
        },
        TlsWriter { shared },
    ))
}

/// A client's session with the executor at `host` (a name or an address, as in
/// `--connect`), split as [`split`] does.
pub fn connect(
    sock: TcpStream,
    host: &str,
    config: Arc<rustls::ClientConfig>,
) -> io::Result<(TlsReader, TlsWriter)> {
    let name = ServerName::try_from(host.to_string())
        .map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, format!("`{host}`: {e}")))?;
    let session = rustls::ClientConnection::new(config, name).map_err(io::Error::other)?;
    split(sock, session.into())
}

/// An executor's session with a client that just connected.
pub fn accept(
    sock: TcpStream,
    config: Arc<rustls::ServerConfig>,
) -> io::Result<(TlsReader, TlsWriter)> {
    let session = rustls::ServerConnection::new(config).map_err(io::Error::other)?;
    split(sock, session.into())
}

impl Read for TlsReader {
    fn read(&mut self, out: &mut [u8]) -> io::Result<usize> {
        loop {
            {
                let mut s = lock(&self.shared.session);
                match s.reader().read(out) {
                    Ok(n) => return Ok(n),
                    Err(e) if e.kind() == io::ErrorKind::WouldBlock => {}
                    Err(e) => return Err(e),
                }
            }
            if self.pending.is_empty() {
                let mut buf = [0u8; 16 * 1024];
                let n = self.sock.read(&mut buf)?;
                if n == 0 {
                    return Ok(0);
                }
                self.pending.extend_from_slice(&buf[..n]);
            }
            let processed = {
                let mut s = lock(&self.shared.session);
                let mut slice = &self.pending[..];
                let r = s.read_tls(&mut slice);
                let used = self.pending.len() - slice.len();
                self.pending.drain(..used);
                r.and_then(|_| {
                    s.process_new_packets()
                        .map(|_| ())
                        .map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e))
                })
            };
            // Alerts too: a peer refused learns why.
            let sent = self.shared.send_records();
            processed?;
            sent?;
        }
    }
}

impl Write for TlsWriter {
    fn write(&mut self, data: &[u8]) -> io::Result<usize> {
        lock(&self.shared.session).writer().write_all(data)?;
        self.shared.send_records()?;
        Ok(data.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        self.shared.send_records()
    }
}

impl TlsWriter {
    /// Say goodbye (a TLS close notification) and shut the socket down.
    pub fn close(&mut self) {
        lock(&self.shared.session).send_close_notify();
        let _ = self.shared.send_records();
        let _ = lock(&self.shared.wsock).shutdown(std::net::Shutdown::Both);
    }
}
