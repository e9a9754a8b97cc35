//! `cellc lsp`: the language server, over standard input and output.
//!
//! Built on `lsp-server` and `lsp-types`, rust-analyzer's own crates, rather than
//! `tower-lsp-server`: the server is one synchronous loop over a channel of messages
//! (no async runtime, a small dependency tree), which makes debouncing a matter of
//! `recv_timeout`, and every request is answered in order from the current analysis.
//! The requests' answers come from `cellc::ide`; this module only converts between
//! the protocol's positions and byte offsets and sends the results (`handlers.rs`, one
//! function per request kind).
//!
//! Checking on change is in two steps. The language checks (parse, names, units,
//! kinds, dependencies) run as soon as no other message is waiting, and their
//! diagnostics are published at once. Geometry (tool paths, move times, swept-volume
//! conflicts; seconds on a large cell) starts [`GEOMETRY_DELAY`] after the last change
//! on a thread of its own, one at a time per document, so that requests are answered
//! meanwhile; its diagnostics are published with the language checks' when it ends, if
//! the text has not changed since (else it runs again for the newer text). Requests
//! always see the newest text.
//!
//! A malformed request gets an error response; nothing a client sends ends the server
//! but `shutdown` and `exit`.

mod convert;
mod doc;
mod handlers;

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, Sender, select};
use lsp_server::{Connection, ErrorCode, Message, Notification, Request, RequestId, Response};
use lsp_types::notification::{self as notif, Notification as _};
use lsp_types::{
    CodeActionProviderCapability, CompletionOptions, HoverProviderCapability, InitializeParams,
    OneOf, RenameOptions, ServerCapabilities, ServerInfo, TextDocumentSyncCapability,
    TextDocumentSyncKind, Url,
};

use cellc::diagnostics::Diagnostic;

use doc::{Doc, Docs};

/// How long after the last change geometry is derived.
pub const GEOMETRY_DELAY: Duration = Duration::from_millis(300);

pub(crate) struct Server {
    conn: Connection,
    pub docs: Docs,
    /// Documents whose diagnostics are not yet published.
    dirty: Vec<Url>,
    /// Geometry's results: the document, the version it was derived for, diagnostics.
    geometry_tx: Sender<(Url, i32, Vec<Diagnostic>)>,
    geometry_rx: Receiver<(Url, i32, Vec<Diagnostic>)>,
}

/// Run the server on standard input and output until `exit` (or until the client
/// closes the input).
pub fn run() -> Result<(), String> {
    let (conn, io) = Connection::stdio();
    let served = serve(conn);
    match io.join() {
        // The session ended as the client asked (`shutdown` and `exit`, or its input
        // closed), and the client closed its end of the pipes before every last
        // message was written (Neovim does as it quits): not a failure of the server.
        Err(e)
            if served.is_ok()
                && matches!(
                    e.kind(),
                    std::io::ErrorKind::BrokenPipe
                        | std::io::ErrorKind::UnexpectedEof
                        | std::io::ErrorKind::ConnectionReset
                ) => {}
        Err(e) => return Err(e.to_string()),
        Ok(()) => {}
    }
    served
}

fn capabilities() -> ServerCapabilities {
    ServerCapabilities {
        text_document_sync: Some(TextDocumentSyncCapability::Kind(TextDocumentSyncKind::FULL)),
        hover_provider: Some(HoverProviderCapability::Simple(true)),
        definition_provider: Some(OneOf::Left(true)),
        references_provider: Some(OneOf::Left(true)),
        document_symbol_provider: Some(OneOf::Left(true)),
        document_formatting_provider: Some(OneOf::Left(true)),
        rename_provider: Some(OneOf::Right(RenameOptions {
            prepare_provider: Some(true),
            work_done_progress_options: Default::default(),
        })),
        completion_provider: Some(CompletionOptions {
            trigger_characters: Some(vec![".".into(), "(".into(), "{".into(), " ".into()]),
            ..Default::default()
        }),
        code_action_provider: Some(CodeActionProviderCapability::Simple(true)),
        inlay_hint_provider: Some(OneOf::Left(true)),
        ..Default::default()
    }
}

/// Serve one connection (stdio, or an in-memory one in tests).
pub fn serve(conn: Connection) -> Result<(), String> {
    let caps = serde_json::to_value(capabilities()).map_err(|e| e.to_string())?;
    let (id, params) = conn.initialize_start().map_err(|e| {
        format!(
            "no `initialize` from the client ({e}): `cellc lsp` speaks the Language Server Protocol on standard input and output, for an editor to start (docs/EDITORS.md)"
        )
    })?;
    let _: Option<InitializeParams> = serde_json::from_value(params).ok();
    let result = serde_json::json!({
        "capabilities": caps,
        "serverInfo": ServerInfo { name: "cellc".into(), version: Some(env!("CARGO_PKG_VERSION").into()) },
    });
    conn.initialize_finish(id, result)
        .map_err(|e| e.to_string())?;
    let (geometry_tx, geometry_rx) = crossbeam_channel::unbounded();
    let mut server = Server {
        conn,
        docs: BTreeMap::new(),
        dirty: Vec::new(),
        geometry_tx,
        geometry_rx,
    };
    server.main_loop()
}

impl Server {
    fn main_loop(&mut self) -> Result<(), String> {
        loop {
            let due = self
                .docs
                .values()
                .filter(|d| !d.geometry_running)
                .filter_map(|d| d.geometry_due)
                .min();
            let wait = due.map_or(Duration::from_secs(3600), |d| {
                d.saturating_duration_since(Instant::now())
            });
            let (messages, geometry) = (self.conn.receiver.clone(), self.geometry_rx.clone());
            let msg = select! {
                recv(messages) -> m => m.map_err(|_| ()),
                recv(geometry) -> g => {
                    if let Ok((uri, version, diags)) = g {
                        self.geometry_done(uri, version, diags);
                    }
                    continue;
                }
                default(wait) => {
                    self.run_due_geometry();
                    continue;
                }
            };
            match msg {
                Ok(Message::Request(req)) => {
                    match self.conn.handle_shutdown(&req) {
                        Ok(true) => return Ok(()),
                        Ok(false) => {}
                        // Shut down as asked, then the client closed the connection
                        // (or never sent `exit`): a clean end all the same.
                        Err(_) => return Ok(()),
                    }
                    self.request(req);
                }
                Ok(Message::Notification(n)) => {
                    if n.method == notif::Exit::METHOD {
                        return Ok(());
                    }
                    self.notification(n);
                }
                Ok(Message::Response(_)) => {}
                Err(()) => return Ok(()),
            }
            // Coalesce a burst of changes: check only when nothing else is waiting.
            if self.conn.receiver.is_empty() {
                self.publish_dirty();
                self.run_due_geometry();
            }
        }
    }

    pub fn send(&self, msg: Message) {
        let _ = self.conn.sender.send(msg);
    }

    fn respond(&self, id: RequestId, result: Result<serde_json::Value, (ErrorCode, String)>) {
        let resp = match result {
            Ok(v) => Response::new_ok(id, v),
            Err((code, msg)) => Response::new_err(id, code as i32, msg),
        };
        self.send(Message::Response(resp));
    }

    fn request(&mut self, req: Request) {
        let id = req.id.clone();
        let result = handlers::request(&mut self.docs, req);
        self.respond(id, result);
    }

    fn notification(&mut self, n: Notification) {
        match n.method.as_str() {
            notif::DidOpenTextDocument::METHOD => {
                let Ok(p) =
                    serde_json::from_value::<lsp_types::DidOpenTextDocumentParams>(n.params)
                else {
                    return;
                };
                let uri = p.text_document.uri;
                let path = uri.to_file_path().ok();
                self.docs.insert(
                    uri.clone(),
                    Doc {
                        text: p.text_document.text,
                        version: p.text_document.version,
                        path,
                        analysis: None,
                        last_good: None,
                        geometry: None,
                        geometry_due: None,
                        geometry_running: false,
                    },
                );
                self.changed(uri);
            }
            notif::DidChangeTextDocument::METHOD => {
                let Ok(p) =
                    serde_json::from_value::<lsp_types::DidChangeTextDocumentParams>(n.params)
                else {
                    return;
                };
                let uri = p.text_document.uri;
                let Some(doc) = self.docs.get_mut(&uri) else {
                    return;
                };
                for change in p.content_changes {
                    match change.range {
                        None => doc.text = change.text,
                        Some(r) => {
                            // Incremental changes are applied too, though the server
                            // asks for whole texts.
                            let idx = cellc::ide::LineIndex::new(&doc.text);
                            let a = idx.offset(&doc.text, r.start.line, r.start.character);
                            let b = idx.offset(&doc.text, r.end.line, r.end.character);
                            if a <= b {
                                doc.text.replace_range(a..b, &change.text);
                            }
                        }
                    }
                }
                doc.version = p.text_document.version;
                self.changed(uri);
            }
            notif::DidCloseTextDocument::METHOD => {
                let Ok(p) =
                    serde_json::from_value::<lsp_types::DidCloseTextDocumentParams>(n.params)
                else {
                    return;
                };
                self.docs.remove(&p.text_document.uri);
                self.dirty.retain(|u| *u != p.text_document.uri);
                self.publish(p.text_document.uri, Vec::new(), None);
            }
            _ => {}
        }
    }

    fn changed(&mut self, uri: Url) {
        if let Some(doc) = self.docs.get_mut(&uri) {
            doc.analysis = None;
            doc.geometry = None;
            doc.geometry_due = Some(Instant::now() + GEOMETRY_DELAY);
        }
        if !self.dirty.contains(&uri) {
            self.dirty.push(uri);
        }
    }

    fn publish_dirty(&mut self) {
        for uri in std::mem::take(&mut self.dirty) {
            self.publish_doc(&uri);
        }
    }

    /// Start geometry for the documents whose text has been still for
    /// [`GEOMETRY_DELAY`], each on a thread of its own.
    fn run_due_geometry(&mut self) {
        let now = Instant::now();
        let due: Vec<Url> = self
            .docs
            .iter()
            .filter(|(_, d)| !d.geometry_running && d.geometry_due.is_some_and(|t| t <= now))
            .map(|(u, _)| u.clone())
            .collect();
        for uri in due {
            let Some(doc) = self.docs.get_mut(&uri) else {
                continue;
            };
            doc.geometry_due = None;
            let version = doc.version;
            match doc.analysis().cell.clone() {
                Some(cell) => {
                    doc.geometry_running = true;
                    let tx = self.geometry_tx.clone();
                    std::thread::spawn(move || {
                        let diags = cellc::geometry::derive(&cell).1;
                        let _ = tx.send((uri, version, diags));
                    });
                }
                None => {
                    doc.geometry = Some(Vec::new());
                    self.publish_doc(&uri);
                }
            }
        }
    }

    /// Geometry's diagnostics for `version` of a document: published if the text is
    /// still that version.
    fn geometry_done(&mut self, uri: Url, version: i32, diags: Vec<Diagnostic>) {
        let Some(doc) = self.docs.get_mut(&uri) else {
            return;
        };
        doc.geometry_running = false;
        if doc.version == version {
            doc.geometry = Some(diags);
            self.publish_doc(&uri);
        }
    }

    fn publish_doc(&mut self, uri: &Url) {
        let Some(doc) = self.docs.get_mut(uri) else {
            return;
        };
        let version = doc.version;
        let geometry = doc.geometry.clone().unwrap_or_default();
        let a = doc.analysis();
        let mut diags: Vec<&Diagnostic> = a.diagnostics.iter().chain(&geometry).collect();
        diags.sort_by_key(|d| d.primary.as_ref().map(|p| (p.span.file.0, p.span.start)));
        let converted = diags
            .into_iter()
            .map(|d| convert::diagnostic(a, uri, d))
            .collect();
        self.publish(uri.clone(), converted, Some(version));
    }

    fn publish(&self, uri: Url, diagnostics: Vec<lsp_types::Diagnostic>, version: Option<i32>) {
        let params = lsp_types::PublishDiagnosticsParams {
            uri,
            diagnostics,
            version,
        };
        self.send(Message::Notification(Notification::new(
            notif::PublishDiagnostics::METHOD.into(),
            params,
        )));
    }
}
