//! The bridge's connection to the executor (`cellc serve --listen`), as the cell: TCP
//! or TLS (the client options `cellc twin` has, `crate::net`), the `hello` with the
//! cell token when one is given, a reader thread that hands every line to the bridge's
//! loop, and the lines the loop writes.

use std::io::{BufReader, ErrorKind, Write};
use std::net::{Shutdown, TcpStream, ToSocketAddrs};
use std::sync::mpsc::Sender;
use std::time::Duration;

use cell_runtime::control::executor::protocol::PROTOCOL;

use super::link::Input;
use crate::commands::serve::lines::read_batch;
use crate::net::{ClientAuth, client};

/// The connection (or its absence) to the executor.
pub struct ExecutorLink {
    pub addr: String,
    auth: ClientAuth,
    writer: Option<Box<dyn Write + Send>>,
    sock: Option<TcpStream>,
    /// The number of the current connection: lines of older ones are ignored.
    pub conn: u64,
    tx: Sender<Input>,
}

impl ExecutorLink {
    pub fn new(addr: String, auth: ClientAuth, tx: Sender<Input>) -> ExecutorLink {
        ExecutorLink {
            addr,
            auth,
            writer: None,
            sock: None,
            conn: 0,
            tx,
        }
    }

    pub fn is_up(&self) -> bool {
        self.writer.is_some()
    }

    /// Connect and send the `hello` (its answers come to the loop as lines).
    pub fn connect(&mut self) -> Result<(), String> {
        let addrs: Vec<_> = self
            .addr
            .to_socket_addrs()
            .map_err(|e| format!("{}: {e}", self.addr))?
            .collect();
        let mut last = format!("{}: no address", self.addr);
        for a in addrs {
            match TcpStream::connect_timeout(&a, Duration::from_secs(2)) {
                Ok(s) => {
                    let d = client(s, &self.addr, &self.auth)
                        .map_err(|e| format!("{}: {e}", self.addr))?;
                    self.conn += 1;
                    let conn = self.conn;
                    let tx = self.tx.clone();
                    let reader = d.reader;
                    std::thread::spawn(move || {
                        let mut rd = BufReader::new(reader);
                        let refused = loop {
                            match read_batch(&mut rd) {
                                Ok(Some(lines)) => {
                                    for line in lines {
                                        if tx.send(Input::Serve { conn, line }).is_err() {
                                            return;
                                        }
                                    }
                                }
                                Ok(None) => break None,
                                // TLS refused (a certificate not trusted, …): a break
                                // that no reconnection mends.
                                Err(e) if e.kind() == ErrorKind::InvalidData => {
                                    break Some(e.to_string());
                                }
                                Err(_) => break None,
                            }
                        };
                        let _ = tx.send(Input::ServeClosed { conn, refused });
                    });
                    self.writer = Some(d.writer);
                    self.sock = Some(d.sock);
                    let mut hello = serde_json::json!({
                        "type": "hello", "protocol": PROTOCOL, "role": "cell",
                    });
                    if let Some(t) = &self.auth.token {
                        hello["token"] = serde_json::Value::String(t.clone());
                    }
                    if !self.send(&hello.to_string()) {
                        return Err(format!("{}: the connection closed at hello", self.addr));
                    }
                    return Ok(());
                }
                Err(e) => last = format!("{a}: {e}"),
            }
        }
        Err(last)
    }

    /// Write one line; `false` (and the link is down) when the connection broke.
    pub fn send(&mut self, line: &str) -> bool {
        let Some(w) = &mut self.writer else {
            return false;
        };
        let ok = w
            .write_all(line.as_bytes())
            .and_then(|_| w.write_all(b"\n"))
            .and_then(|_| w.flush())
            .is_ok();
        if !ok {
            self.close();
        }
        ok
    }

    /// Close the connection (its reader's lines are ignored from now on).
    pub fn close(&mut self) {
        self.writer = None;
        if let Some(s) = self.sock.take() {
            let _ = s.shutdown(Shutdown::Both);
        }
        self.conn += 1;
    }
}
