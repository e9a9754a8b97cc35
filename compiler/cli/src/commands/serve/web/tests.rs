//! The web view's server against a small fake executor (real HTTP over a socket):
//! the model fed through the observer connection, the API's answers, the token rules
//! and the operator's requests. The real executor is tested in `tests/web.rs`.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::mpsc::{self, Receiver, Sender};

use super::*;

/// One end of a fake connection: what the web view sends goes to the fake's thread.
struct FakeLine {
    to: Sender<String>,
    from: Mutex<Receiver<String>>,
}

impl Line for FakeLine {
    fn send(&self, lines: Vec<String>) {
        for l in lines {
            let _ = self.to.send(l);
        }
    }
    fn recv_timeout(&self, t: Duration) -> Result<String, RecvTimeoutError> {
        self.from.lock().unwrap().recv_timeout(t)
    }
}

/// A fake executor: tokens `op` (operator) and `obs` (observer); R00 alternates
/// between moving and working at each `query state`, and every third answer is
/// followed by a completed cycle.
struct Fake;

fn pair() -> (Box<dyn Line>, Receiver<String>, Sender<String>) {
    let (to, their_rx) = mpsc::channel();
    let (their_tx, from) = mpsc::channel();
    (
        Box::new(FakeLine {
            to,
            from: Mutex::new(from),
        }),
        their_rx,
        their_tx,
    )
}

impl Connector for Fake {
    fn connect(&self, _peer: &str) -> Option<Box<dyn Line>> {
        let (line, rx, tx) = pair();
        std::thread::spawn(move || {
            let mut role = None;
            for l in rx {
                let v: Value = serde_json::from_str(&l).unwrap();
                match v["type"].as_str().unwrap() {
                    "hello" => {
                        role = match v["token"].as_str() {
                            Some("op") => Some("operator"),
                            Some("obs") => Some("observer"),
                            _ => None,
                        };
                        if role.is_none() {
                            let _ = tx.send(
                                r#"{"type":"error","message":"a token is needed","input":""}"#
                                    .into(),
                            );
                            return;
                        }
                        let _ = tx.send(r#"{"type":"welcome","protocol":1}"#.into());
                        let _ =
                            tx.send(r#"{"type":"command","id":9,"robot":"R00","to":"t0"}"#.into());
                        let _ = tx.send(r#"{"type":"ack","of":"hello"}"#.into());
                    }
                    kind if role == Some("operator") && kind != "reload" => {
                        let _ = tx.send(json!({"type": "ack", "of": kind}).to_string());
                    }
                    kind => {
                        let _ = tx.send(
                            json!({"type": "error", "message": format!("`{kind}` is not allowed without the operator role (permission)"), "input": l})
                                .to_string(),
                        );
                    }
                }
            }
        });
        Some(line)
    }

    fn connections(&self) -> (usize, usize) {
        (1, 8)
    }

    fn cell_connected(&self) -> bool {
        true
    }

    fn observe(&self, _peer: &str) -> Option<Box<dyn Line>> {
        let (line, rx, tx) = pair();
        std::thread::spawn(move || {
            let mut n = 0u64;
            for l in rx {
                if !l.contains("query") {
                    continue;
                }
                n += 1;
                let phase = if n % 2 == 0 { "working" } else { "moving" };
                let state = json!({"type": "state", "cycle": n / 3, "time": n as f64, "mode": "control",
                    "robots": [{"robot": "R00", "phase": phase, "at": "t0", "target": "t0"},
                               {"robot": "R01", "phase": "idle", "at": "home"}],
                    "done": []});
                if tx.send(state.to_string()).is_err() {
                    return;
                }
                if n % 3 == 0 {
                    let c =
                        json!({"type": "cycle", "cycle": n / 3, "time_s": 2.5 + (n % 2) as f64});
                    let _ = tx.send(c.to_string());
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        });
        Some(line)
    }
}

fn context(auth: bool) -> Context {
    Context {
        cell: "fake".into(),
        robots: vec!["R00".into(), "R01".into()],
        tasks: vec!["t0".into()],
        mode: "control".into(),
        map: None,
        bound_s: Some(2.0),
        auth: auth.then(|| {
            Arc::new(|t: &str| match t {
                "op" => Some("operator".to_string()),
                "obs" => Some("observer".to_string()),
                _ => None,
            }) as TokenRole
        }),
    }
}

fn serve(ctx: Context) -> (SocketAddr, JoinHandle<()>) {
    let (l, open) = bind("127.0.0.1:0", false).unwrap();
    assert!(!open);
    start(l, Arc::new(Fake), ctx).unwrap()
}

/// One HTTP/1.1 request; the status code and the body.
fn http(addr: SocketAddr, method: &str, path: &str, token: Option<&str>) -> (u16, String) {
    let mut s = TcpStream::connect(addr).unwrap();
    let auth = token.map_or(String::new(), |t| format!("Authorization: Bearer {t}\r\n"));
    write!(
        s,
        "{method} {path} HTTP/1.1\r\nHost: x\r\n{auth}Content-Length: 0\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut text = String::new();
    s.read_to_string(&mut text).unwrap();
    let code = text[9..12].parse().unwrap();
    let body = text.split_once("\r\n\r\n").map_or("", |x| x.1).to_string();
    (code, body)
}

fn json_of(body: &str) -> Value {
    serde_json::from_str(body).unwrap_or_else(|e| panic!("not JSON ({e}): {body}"))
}

/// Poll `/api/state` until `done` says so (the fake runs on its own threads).
fn until(addr: SocketAddr, token: Option<&str>, done: impl Fn(&Value) -> bool) -> Value {
    for _ in 0..500 {
        let (code, body) = http(addr, "GET", "/api/state", token);
        assert_eq!(code, 200, "{body}");
        let v = json_of(&body);
        if done(&v) {
            return v;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let (_, body) = http(addr, "GET", "/api/state", token);
    panic!("the state never got there: {body}");
}

#[test]
fn the_api_follows_the_observer_feed() {
    let (addr, _) = serve(context(false));
    let busy =
        |v: &Value| v["robots"][0]["phase"] == "moving" || v["robots"][0]["phase"] == "working";
    let v = until(addr, None, |v| v["cycles"].as_u64() >= Some(2) && busy(v));
    assert_eq!(v["cell"], "fake");
    assert_eq!(v["connected"], true);
    assert_eq!(v["robots"][1]["phase"], "idle");
    let phase = v["robots"][0]["phase"].as_str().unwrap().to_string();
    assert!(phase == "moving" || phase == "working", "{v}");
    until(addr, None, |v| {
        busy(v) && v["robots"][0]["phase"] != phase.as_str()
    });
    let (code, body) = http(addr, "GET", "/api/cycles?last=1", None);
    assert_eq!(code, 200);
    let c = json_of(&body);
    assert_eq!(c["cycles"].as_array().unwrap().len(), 1, "{c}");
    assert_eq!(c["bound_s"], 2.0);
    assert!(c["mean_s"].as_f64().unwrap() >= 2.5, "{c}");
    assert_eq!(http(addr, "GET", "/api/cycles?last=x", None).0, 400);
    let (code, page) = http(addr, "GET", "/", None);
    assert_eq!(code, 200);
    assert!(page.contains("data-cycles"), "{page}");
    assert_eq!(http(addr, "GET", "/map.svg", None).0, 404);
    let (code, body) = http(addr, "GET", "/api/learned", None);
    assert_eq!(code, 200);
    assert_eq!(json_of(&body)["parameters"], Value::Null);
}

#[test]
fn the_event_stream_passes_on_cycles() {
    let (addr, _) = serve(context(false));
    let mut s = TcpStream::connect(addr).unwrap();
    write!(s, "GET /api/events HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
    let mut seen = String::new();
    let mut buf = [0u8; 4096];
    while !seen
        .lines()
        .any(|l| l.starts_with("data: {") && l.contains(r#""type":"cycle""#))
    {
        let n = s.read(&mut buf).unwrap();
        assert!(n > 0, "the stream ended: {seen}");
        seen.push_str(&String::from_utf8_lossy(&buf[..n]));
    }
    assert!(seen.starts_with("HTTP/1.1 200"), "{seen}");
    assert!(seen.contains("text/event-stream"), "{seen}");
    // The answers to the feed's own queries are not what observers receive.
    assert!(!seen.contains(r#""type":"state""#), "{seen}");
}

#[test]
fn tokens_and_roles_decide_what_a_request_may_do() {
    let (addr, _) = serve(context(true));
    assert_eq!(http(addr, "GET", "/api/state", None).0, 401);
    assert_eq!(http(addr, "GET", "/api/state", Some("nope")).0, 401);
    assert_eq!(http(addr, "GET", "/api/state", Some("obs")).0, 200);
    assert_eq!(http(addr, "GET", "/api/cycles?token=obs", None).0, 200);
    // The page itself holds no data and needs no token.
    assert_eq!(http(addr, "GET", "/", None).0, 200);
    assert_eq!(http(addr, "POST", "/api/pause", None).0, 401);
    let (code, body) = http(addr, "POST", "/api/pause", Some("obs"));
    assert_eq!(code, 403, "{body}");
    assert!(body.contains("operator"), "{body}");
    let (code, body) = http(addr, "POST", "/api/pause", Some("op"));
    assert_eq!(code, 200, "{body}");
    assert_eq!(json_of(&body)["answer"]["of"], "pause");
    let (code, body) = http(addr, "POST", "/api/stop", Some("op"));
    assert_eq!(
        (code, json_of(&body)["answer"]["of"].clone()),
        (200, json!("stop"))
    );
    // The executor's own refusal is passed on.
    let (code, body) = http(addr, "POST", "/api/reload", Some("op"));
    assert_eq!(code, 403, "{body}");
    assert_eq!(http(addr, "POST", "/api/launch", Some("op")).0, 404);
}

#[test]
fn without_auth_the_executor_decides() {
    let (addr, _) = serve(context(false));
    // The fake refuses a hello without a token, as an executor with --auth would.
    let (code, body) = http(addr, "POST", "/api/resume", None);
    assert_eq!(code, 403, "{body}");
    assert!(body.contains("token"), "{body}");
    let taken = addr.to_string();
    let e = bind(&taken, false).unwrap_err();
    assert!(e.contains("cannot listen"), "{e}");
}
