//! `cellc serve --http HOST:PORT`: the live web view. One page (HTML, plain JavaScript
//! and SVG, embedded in the binary) and a JSON API, served by axum on a tokio runtime
//! that runs on a thread of its own beside the executor's threads.
//!
//! The web view talks to the executor only as a client of the protocol would: its
//! model ([`state::Model`]) is fed by an observer connection (everything observers
//! receive, and the answers to its own `query state`, asked after every command and
//! at least ten times a second); every operator action of a request (`POST
//! /api/pause`…) opens a connection of its own with a hello that carries the request's
//! bearer token, so the executor applies the same roles and permissions to it as to a
//! TCP client. Nothing here touches the executor's state directly.

use std::collections::HashMap;
use std::convert::Infallible;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::RecvTimeoutError;
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use axum::Router;
use axum::extract::{ConnectInfo, Path, Query, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use serde_json::{Value, json};
use tokio::sync::broadcast;

mod bounded;
mod context;
pub(crate) mod state;

use state::Model;

const INDEX: &str = include_str!("assets/index.html");
const APP: &str = include_str!("assets/app.js");
const STYLE: &str = include_str!("assets/style.css");

/// How often the feed asks for the state when nothing else makes it ask.
const POLL: Duration = Duration::from_millis(100);
/// How long an operator request waits for the executor's answer (a reload compiles
/// the cell and builds its scheduler first).
const ANSWER: Duration = Duration::from_secs(120);
/// Lines kept for an event stream that reads slowly; one that falls further behind is
/// cut off.
const STREAM_QUEUE: usize = 1024;
/// Operator requests under way at once (each holds a connection to the executor).
const ACTIONS: usize = 4;
/// Event streams open at once.
const MAX_STREAMS: usize = 32;
/// HTTP connections open at once; more wait in the kernel's backlog.
const MAX_HTTP_CONNECTIONS: usize = 128;

/// A way to open connections to the executor, served exactly like TCP connections.
pub(crate) trait Connector: Send + Sync {
    /// A connection as a TCP client opens it: its first line must be a hello.
    fn connect(&self, peer: &str) -> Option<Box<dyn Line>>;
    /// A connection already welcomed as an observer.
    fn observe(&self, peer: &str) -> Option<Box<dyn Line>>;
    /// The executor's connections open now (the web view's own among them), and
    /// how many may be.
    fn connections(&self) -> (usize, usize);
    /// Whether a cell connection is welcomed now.
    fn cell_connected(&self) -> bool;
}

/// One open connection to the executor.
pub(crate) trait Line: Send {
    /// Send lines (JSON without newline) as one batch.
    fn send(&self, lines: Vec<String>);
    /// The executor's next line; `Disconnected` once it closed the connection.
    fn recv_timeout(&self, t: Duration) -> Result<String, RecvTimeoutError>;
}

/// The role of a valid token (`cell`, `operator` or `observer`); `None` if it is not one.
pub(crate) type TokenRole = Arc<dyn Fn(&str) -> Option<String> + Send + Sync>;

/// What the page needs from the compiled program.
pub(crate) struct Context {
    pub cell: String,
    pub robots: Vec<String>,
    pub tasks: Vec<String>,
    pub mode: String,
    /// The cell from above (`cellc plot`'s top view), with its locations in pixels.
    pub map: Option<cellc::geometry::plot::TopView>,
    /// A lower bound on the expected cycle time, seconds (the scheduler's admissible
    /// bound from the initial state).
    pub bound_s: Option<f64>,
    /// With `--auth`: the role of a token; every API request then needs one.
    pub auth: Option<TokenRole>,
}

struct Shared {
    ctx: Context,
    model: Mutex<Model>,
    /// What observers receive, for the event streams.
    feed: broadcast::Sender<String>,
    hub: Arc<dyn Connector>,
    /// Places for operator requests under way.
    actions: Arc<tokio::sync::Semaphore>,
    /// Event streams open.
    streams: Arc<AtomicUsize>,
}

impl Shared {
    fn model(&self) -> MutexGuard<'_, Model> {
        self.model.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// Bind the web view's address: at start, so that an address in use is said at once.
/// An address other than loopback is refused unless `insecure` (the web view speaks
/// plain HTTP: a token sent to it crosses the network in the clear).
pub(crate) fn bind(addr: &str, insecure: bool) -> Result<(std::net::TcpListener, bool), String> {
    let listener = std::net::TcpListener::bind(addr)
        .map_err(|e| format!("cannot listen on {addr} (--http): {e}"))?;
    let local = listener
        .local_addr()
        .map(|a| a.ip().is_loopback())
        .map_err(|e| format!("--http {addr}: {e}"))?;
    if !local && !insecure {
        return Err(format!(
            "--http {addr} is not a loopback address: the web view speaks plain HTTP, so its \
             tokens would cross the network in the clear (serve it on loopback behind a TLS \
             proxy, or give --insecure to run it anyway)"
        ));
    }
    Ok((listener, !local))
}

/// Serve the web view on `listener` on a thread of its own; the address bound and
/// that thread.
pub(crate) fn start(
    listener: std::net::TcpListener,
    hub: Arc<dyn Connector>,
    ctx: Context,
) -> Result<(SocketAddr, JoinHandle<()>), String> {
    let bound = listener.local_addr().map_err(|e| format!("--http: {e}"))?;
    listener
        .set_nonblocking(true)
        .map_err(|e| format!("--http: {e}"))?;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_io()
        .enable_time()
        .max_blocking_threads(ACTIONS)
        .build()
        .map_err(|e| format!("--http: cannot start its runtime: {e}"))?;
    let model = Model::new(&ctx.robots, &ctx.tasks, &ctx.mode);
    let shared = Arc::new(Shared {
        ctx,
        model: Mutex::new(model),
        feed: broadcast::channel(STREAM_QUEUE).0,
        hub,
        actions: Arc::new(tokio::sync::Semaphore::new(ACTIONS)),
        streams: Arc::new(AtomicUsize::new(0)),
    });
    let fed = shared.clone();
    std::thread::Builder::new()
        .name("web-feed".into())
        .spawn(move || feed(&fed))
        .map_err(|e| format!("--http: {e}"))?;
    let app = routes(shared);
    let handle = std::thread::Builder::new()
        .name("web".into())
        .spawn(move || {
            rt.block_on(async move {
                let Ok(listener) = tokio::net::TcpListener::from_std(listener) else {
                    return;
                };
                let listener = bounded::Bounded::new(listener, MAX_HTTP_CONNECTIONS);
                let _ = axum::serve(
                    listener,
                    app.into_make_service_with_connect_info::<bounded::Client>(),
                )
                .await;
            });
        })
        .map_err(|e| format!("--http: {e}"))?;
    Ok((bound, handle))
}

fn routes(shared: Arc<Shared>) -> Router {
    Router::new()
        .route(
            "/",
            get(|| async { page(INDEX, "text/html; charset=utf-8") }),
        )
        .route(
            "/app.js",
            get(|| async { page(APP, "text/javascript; charset=utf-8") }),
        )
        .route(
            "/style.css",
            get(|| async { page(STYLE, "text/css; charset=utf-8") }),
        )
        .route("/map.svg", get(map))
        .route("/api/cell", get(cell))
        .route("/api/state", get(api_state))
        .route("/api/cycles", get(cycles))
        .route("/api/learned", get(learned))
        .route("/api/events", get(events))
        .route("/api/{action}", post(action))
        .with_state(shared)
}

fn page(body: &'static str, kind: &'static str) -> Response {
    ([(header::CONTENT_TYPE, kind)], body).into_response()
}

fn refuse(code: StatusCode, message: &str) -> Response {
    (code, axum::Json(json!({"error": message}))).into_response()
}

/// The request's token: `Authorization: Bearer TOKEN`, or `?token=` (an event
/// stream in a browser cannot set headers).
fn token(headers: &HeaderMap, q: &HashMap<String, String>) -> Option<String> {
    headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(|t| t.trim().to_string())
        .or_else(|| q.get("token").cloned())
        .filter(|t| !t.is_empty())
}

/// With `--auth`, a request needs a valid token (any role reads); its role.
fn allowed(
    sh: &Shared,
    headers: &HeaderMap,
    q: &HashMap<String, String>,
) -> Result<Option<String>, Response> {
    let Some(role_of) = &sh.ctx.auth else {
        return Ok(None);
    };
    let Some(t) = token(headers, q) else {
        return Err(refuse(
            StatusCode::UNAUTHORIZED,
            "this executor needs a token: `Authorization: Bearer TOKEN` (or `?token=` on the event stream)",
        ));
    };
    match role_of(&t) {
        Some(role) => Ok(Some(role)),
        None => Err(refuse(StatusCode::UNAUTHORIZED, "the token is not valid")),
    }
}

type Req = (
    State<Arc<Shared>>,
    HeaderMap,
    Query<HashMap<String, String>>,
);

async fn map((State(sh), headers, Query(q)): Req) -> Response {
    if let Err(r) = allowed(&sh, &headers, &q) {
        return r;
    }
    match &sh.ctx.map {
        Some(m) => ([(header::CONTENT_TYPE, "image/svg+xml")], m.svg.clone()).into_response(),
        None => refuse(StatusCode::NOT_FOUND, "the cell has no geometry to draw"),
    }
}

/// What does not change while the cell runs: names, the map's locations, the bound.
async fn cell((State(sh), headers, Query(q)): Req) -> Response {
    if let Err(r) = allowed(&sh, &headers, &q) {
        return r;
    }
    let c = &sh.ctx;
    let places = |names: &[String], at: &[Option<(i32, i32)>]| {
        let mut m = serde_json::Map::new();
        for (n, p) in names.iter().zip(at) {
            if let Some((x, y)) = p {
                m.insert(n.clone(), json!([x, y]));
            }
        }
        Value::Object(m)
    };
    let map = c.map.as_ref().map(|m| {
        json!({"width": m.width, "height": m.height,
               "homes": places(&c.robots, &m.homes), "tasks": places(&c.tasks, &m.tasks)})
    });
    axum::Json(json!({
        "cell": c.cell, "robots": c.robots, "tasks": c.tasks, "mode": c.mode,
        "bound_s": c.bound_s, "map": map, "auth": c.auth.is_some(),
    }))
    .into_response()
}

async fn api_state((State(sh), headers, Query(q)): Req) -> Response {
    if let Err(r) = allowed(&sh, &headers, &q) {
        return r;
    }
    let streams = sh.streams.load(Ordering::SeqCst);
    let (open, max) = sh.hub.connections();
    let m = sh.model();
    axum::Json(json!({
        "cell": sh.ctx.cell,
        "mode": m.mode,
        "status": m.status,
        "connected": m.connected,
        "cycles": m.cycles_done,
        "time": m.time,
        "mean_cycle_s": m.mean_cycle_s(),
        "bound_s": sh.ctx.bound_s,
        "robots": m.robots_json(),
        "tasks": m.tasks,
        "done": m.done,
        "commands": m.commands,
        "gantt": m.gantt_json(),
        "recent": m.cycles_json(200),
        "changes": m.changes,
        "bridge": m.bridge,
        "connections": {
            "executor": open,
            "max": max,
            "event_streams": streams,
            "cell": sh.hub.cell_connected(),
        },
        "notices": m.notices,
    }))
    .into_response()
}

async fn cycles((State(sh), headers, Query(q)): Req) -> Response {
    if let Err(r) = allowed(&sh, &headers, &q) {
        return r;
    }
    let last = match q.get("last").map(|s| s.parse::<usize>()) {
        None => 100,
        Some(Ok(n)) => n.min(state::KEEP_CYCLES),
        Some(Err(_)) => {
            return refuse(StatusCode::BAD_REQUEST, "`last` must be a whole number");
        }
    };
    let m = sh.model();
    axum::Json(json!({
        "cycles": m.cycles_json(last),
        "count": m.cycles_done,
        "mean_s": m.mean_cycle_s(),
        "bound_s": sh.ctx.bound_s,
    }))
    .into_response()
}

async fn learned((State(sh), headers, Query(q)): Req) -> Response {
    if let Err(r) = allowed(&sh, &headers, &q) {
        return r;
    }
    let m = sh.model();
    axum::Json(json!({"parameters": m.learned, "changes": m.changes})).into_response()
}

/// Server-Sent Events: every line observers receive, as it comes (`data:` the JSON).
/// A stream that falls [`STREAM_QUEUE`] lines behind gets an `error` event and ends.
async fn events((State(sh), headers, Query(q)): Req) -> Response {
    if let Err(r) = allowed(&sh, &headers, &q) {
        return r;
    }
    let Some(guard) = StreamPlace::take(&sh.streams) else {
        return refuse(
            StatusCode::SERVICE_UNAVAILABLE,
            &format!("at most {MAX_STREAMS} event streams are open at once"),
        );
    };
    let rx = sh.feed.subscribe();
    let stream = futures_util::stream::unfold(Some((rx, guard)), |st| async move {
        let (mut rx, guard) = st?;
        let ev = match rx.recv().await {
            Ok(line) => Event::default().data(line),
            Err(broadcast::error::RecvError::Lagged(n)) => {
                let ev = Event::default().event("error").data(format!(
                    "this stream fell {n} messages behind: cut off (the cell does not wait \
                     for observers)"
                ));
                return Some((Ok::<_, Infallible>(ev), None));
            }
            Err(broadcast::error::RecvError::Closed) => return None,
        };
        Some((Ok(ev), Some((rx, guard))))
    });
    Sse::new(stream)
        .keep_alive(KeepAlive::default())
        .into_response()
}

/// A place among the open event streams, given back when dropped.
struct StreamPlace(Arc<AtomicUsize>);

impl StreamPlace {
    fn take(n: &Arc<AtomicUsize>) -> Option<StreamPlace> {
        let mut cur = n.load(Ordering::SeqCst);
        loop {
            if cur >= MAX_STREAMS {
                return None;
            }
            match n.compare_exchange(cur, cur + 1, Ordering::SeqCst, Ordering::SeqCst) {
                Ok(_) => return Some(StreamPlace(n.clone())),
                Err(c) => cur = c,
            }
        }
    }
}

impl Drop for StreamPlace {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

/// `POST /api/pause|resume|stop|reload`: the operator's message sent on a connection
/// of its own, and the executor's answer.
async fn action(
    State(sh): State<Arc<Shared>>,
    Path(what): Path<String>,
    ConnectInfo(bounded::Client(peer)): ConnectInfo<bounded::Client>,
    headers: HeaderMap,
) -> Response {
    let msg = match what.as_str() {
        "pause" => json!({"type": "pause"}),
        "resume" => json!({"type": "resume"}),
        "stop" => json!({"type": "stop", "at": "cycle_end"}),
        "reload" => json!({"type": "reload"}),
        _ => return refuse(StatusCode::NOT_FOUND, &format!("no action `{what}`")),
    };
    let none = HashMap::new();
    let token = token(&headers, &none);
    // The executor decides, as for a TCP client, and journals what it refuses; the
    // token's role here only chooses the hello's role and the status of a refusal: 401
    // without a valid token, 403 for a role without the permission. A cell's token
    // claims the operator's role, and its hello is refused.
    let (role, refused) = match allowed(&sh, &headers, &none) {
        Err(_) => ("operator", StatusCode::UNAUTHORIZED),
        Ok(Some(role)) if role == "observer" => ("observer", StatusCode::FORBIDDEN),
        Ok(_) => ("operator", StatusCode::FORBIDDEN),
    };
    let Ok(place) = sh.actions.clone().try_acquire_owned() else {
        return refuse(
            StatusCode::SERVICE_UNAVAILABLE,
            &format!("{ACTIONS} operator requests are under way: try again"),
        );
    };
    let hub = sh.hub.clone();
    let cell = sh.ctx.cell.clone();
    let peer = format!("http {peer}");
    let asked = tokio::task::spawn_blocking(move || {
        let _place = place;
        let hello = Hello {
            cell: &cell,
            role,
            token,
        };
        ask(&*hub, &peer, &hello, &msg, refused)
    });
    match asked.await {
        Ok((code, body)) => (code, axum::Json(body)).into_response(),
        Err(e) => refuse(StatusCode::INTERNAL_SERVER_ERROR, &e.to_string()),
    }
}

/// The hello of an operator's request.
struct Hello<'a> {
    cell: &'a str,
    role: &'a str,
    token: Option<String>,
}

/// Open a connection, say `hello`, send `msg`, and wait for its answer: 200 and the
/// `ack`; `refused` (401 or 403) when the executor refused the hello, 403 when it
/// refused the permission, 409 for another refusal (a reload that does not compile),
/// 503 when there is no executor to ask.
fn ask(
    hub: &dyn Connector,
    peer: &str,
    hello: &Hello,
    msg: &Value,
    refused: StatusCode,
) -> (StatusCode, Value) {
    let Some(link) = hub.connect(peer) else {
        return (
            StatusCode::SERVICE_UNAVAILABLE,
            json!({"error": "the executor refused the connection (too many) or is gone"}),
        );
    };
    let mut hi = json!({"type": "hello", "protocol": 1, "role": hello.role, "cell": hello.cell});
    if let Some(t) = &hello.token {
        hi["token"] = Value::String(t.clone());
    }
    let hello = hi;
    let kind = msg["type"].as_str().unwrap_or_default().to_string();
    link.send(vec![hello.to_string(), msg.to_string()]);
    let deadline = Instant::now() + ANSWER;
    let mut welcomed = false;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match link.recv_timeout(left) {
            Ok(line) => {
                let v: Value = serde_json::from_str(&line).unwrap_or(Value::Null);
                match v["type"].as_str() {
                    Some("welcome") => welcomed = true,
                    Some("ack") if v["of"] == kind.as_str() => {
                        return (StatusCode::OK, json!({"ok": true, "answer": v}));
                    }
                    Some("error") => {
                        let text = v["message"].as_str().unwrap_or_default();
                        let code = if !welcomed {
                            refused
                        } else if text.contains("permission") {
                            StatusCode::FORBIDDEN
                        } else {
                            StatusCode::CONFLICT
                        };
                        return (code, json!({"error": text, "answer": v}));
                    }
                    _ => {}
                }
            }
            Err(RecvTimeoutError::Timeout) => {
                return (
                    StatusCode::GATEWAY_TIMEOUT,
                    json!({"error": format!("no answer to `{kind}` within {} s", ANSWER.as_secs())}),
                );
            }
            Err(RecvTimeoutError::Disconnected) => {
                let code = if welcomed {
                    StatusCode::BAD_GATEWAY
                } else {
                    refused
                };
                return (
                    code,
                    json!({"error": "the executor closed the connection before answering"}),
                );
            }
        }
    }
}

/// The web view's own observer connection: every line applied to the model (and
/// passed on to the event streams); `query state` after every command and cycle and
/// at least every [`POLL`]. Opened again a second after the executor closed it.
fn feed(sh: &Shared) {
    const QUERY: &str = r#"{"type":"query","what":"state"}"#;
    loop {
        let Some(link) = sh.hub.observe("http feed") else {
            sh.model().connected = false;
            std::thread::sleep(Duration::from_secs(1));
            continue;
        };
        sh.model().connected = true;
        let mut asked: Option<Instant> = None;
        let mut last = Instant::now();
        let mut due = true;
        loop {
            if asked.is_some_and(|t| t.elapsed() > Duration::from_secs(2)) {
                asked = None;
            }
            if asked.is_none() && (due || last.elapsed() >= POLL) {
                link.send(vec![QUERY.to_string()]);
                asked = Some(Instant::now());
                last = Instant::now();
                due = false;
            }
            match link.recv_timeout(POLL / 2) {
                Ok(line) => {
                    let (pass, answered) = {
                        let mut m = sh.model();
                        let states = m.states;
                        (m.apply(&line), m.states > states)
                    };
                    if answered {
                        asked = None;
                    }
                    if pass {
                        due = true;
                        let _ = sh.feed.send(line);
                    }
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
        }
        sh.model().connected = false;
        std::thread::sleep(Duration::from_secs(1));
    }
}

#[cfg(test)]
mod tests;
