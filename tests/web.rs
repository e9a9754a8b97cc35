//! The web view of `cellc serve --http`, end to end: a real `cellc serve` and `cellc
//! twin` over sockets, the JSON API and its event stream read over HTTP, the token
//! rules of operator requests (refusals journaled by the executor), and the page in
//! a real browser (Debian's chromium, headless) drawing robots and Gantt bars from
//! live data.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::Value;

const CELLC: &str = env!("CARGO_BIN_EXE_cellc-e2e");

fn underbody() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/underbody.cell")
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cellc-web-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A running `cellc serve --listen … --http …`.
struct Serve {
    child: Child,
    addr: String,
    http: String,
}

impl Serve {
    fn start(args: &[&str]) -> Serve {
        let mut child = Command::new(CELLC)
            .arg("serve")
            .arg(underbody())
            .args(["--listen", "127.0.0.1:0", "--http", "127.0.0.1:0"])
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start cellc serve");
        let mut rd = BufReader::new(child.stderr.take().unwrap());
        let mut log = Vec::new();
        let mut http = None;
        let addr = loop {
            let mut line = String::new();
            if rd.read_line(&mut line).unwrap_or(0) == 0 {
                let _ = child.wait();
                panic!("cellc serve ended before listening:\n{}", log.join(""));
            }
            log.push(line.clone());
            if let Some(a) = line.trim().strip_prefix("serve: web view on http://") {
                http = Some(a.trim_end_matches('/').to_string());
            }
            if let Some(a) = line.trim().strip_prefix("serve: listening on ") {
                break a.to_string();
            }
        };
        std::thread::spawn(move || for _ in rd.lines() {});
        let http = http.unwrap_or_else(|| panic!("no web view address:\n{}", log.join("")));
        Serve { child, addr, http }
    }
}

impl Drop for Serve {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn twin(addr: &str, args: &[&str]) -> Child {
    Command::new(CELLC)
        .arg("twin")
        .arg(underbody())
        .args(["--connect", addr, "--json"])
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start cellc twin")
}

/// One HTTP/1.1 request: the status and the body.
fn http(addr: &str, method: &str, path: &str, token: Option<&str>) -> (u16, String) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    let auth = token.map_or(String::new(), |t| format!("Authorization: Bearer {t}\r\n"));
    write!(
        s,
        "{method} {path} HTTP/1.1\r\nHost: x\r\n{auth}Content-Length: 0\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut text = String::new();
    s.read_to_string(&mut text).unwrap();
    let code = text.get(9..12).and_then(|c| c.parse().ok()).unwrap_or(0);
    let body = text.split_once("\r\n\r\n").map_or("", |x| x.1).to_string();
    (code, body)
}

fn json(body: &str) -> Value {
    serde_json::from_str(body).unwrap_or_else(|e| panic!("not JSON ({e}): {body}"))
}

fn state(addr: &str, token: Option<&str>) -> Value {
    let (code, body) = http(addr, "GET", "/api/state", token);
    assert_eq!(code, 200, "{body}");
    json(&body)
}

fn until(addr: &str, token: Option<&str>, what: &str, done: impl Fn(&Value) -> bool) -> Value {
    let t0 = Instant::now();
    loop {
        let v = state(addr, token);
        if done(&v) {
            return v;
        }
        assert!(t0.elapsed() < Duration::from_secs(30), "never {what}: {v}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The event stream's text, read on a thread of its own.
fn stream(addr: &str, path: &str) -> Arc<Mutex<String>> {
    let mut s = TcpStream::connect(addr).unwrap();
    write!(s, "GET {path} HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
    let seen = Arc::new(Mutex::new(String::new()));
    let sink = seen.clone();
    std::thread::spawn(move || {
        let mut buf = [0u8; 8192];
        while let Ok(n) = s.read(&mut buf) {
            if n == 0 {
                break;
            }
            sink.lock()
                .unwrap()
                .push_str(&String::from_utf8_lossy(&buf[..n]));
        }
    });
    seen
}

#[test]
fn the_api_and_the_event_stream_follow_a_running_twin() {
    let s = Serve::start(&[]);
    let events = stream(&s.http, "/api/events");
    // The view's feed connects through the hub just after the server starts.
    let before = until(&s.http, None, "the feed connected", |v| {
        v["connected"] == true
    });
    let names: Vec<&str> = before["robots"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["robot"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["R00", "R01", "R02", "R03"]);
    let bound = before["bound_s"].as_f64().unwrap();
    assert!(bound > 0.0, "{before}");
    let out = twin(&s.addr, &["--speed", "40", "--cycles", "6"])
        .wait_with_output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = until(&s.http, None, "6 cycles", |v| v["cycles"] == 6);
    let mean = v["mean_cycle_s"].as_f64().unwrap();
    assert!(
        mean >= bound - 1e-9,
        "the mean {mean} s is under the bound {bound} s"
    );
    assert!(v["commands"].as_u64().unwrap() >= 6 * 12, "{v}");
    let last = v["gantt"]["last"]["segments"].as_array().unwrap();
    assert!(
        last.iter().any(|b| b["phase"] == "working") && last.iter().any(|b| b["phase"] == "moving"),
        "the last cycle's chart has no work or no move: {v}"
    );
    let (code, body) = http(&s.http, "GET", "/api/cycles?last=3", None);
    assert_eq!(code, 200, "{body}");
    let c = json(&body);
    let numbers: Vec<u64> = c["cycles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["cycle"].as_u64().unwrap())
        .collect();
    assert_eq!(numbers, [4, 5, 6], "{c}");
    assert_eq!(c["count"], 6);
    assert_eq!(http(&s.http, "GET", "/api/cycles?last=many", None).0, 400);
    let (code, body) = http(&s.http, "GET", "/api/learned", None);
    assert_eq!(code, 200, "{body}");
    let (code, map) = http(&s.http, "GET", "/map.svg", None);
    assert_eq!(code, 200);
    assert!(map.contains("<svg"), "{map}");
    let text = events.lock().unwrap().clone();
    assert!(text.starts_with("HTTP/1.1 200"), "{text}");
    let data: Vec<Value> = text
        .lines()
        .filter_map(|l| l.strip_prefix("data: "))
        .filter_map(|d| serde_json::from_str(d).ok())
        .collect();
    let cycles = data.iter().filter(|d| d["type"] == "cycle").count();
    assert_eq!(cycles, 6, "{text}");
    assert!(data.iter().any(|d| d["type"] == "command"), "{text}");
    // The answers to the web view's own queries are not what observers receive.
    assert!(!data.iter().any(|d| d["type"] == "state"), "{text}");
}

#[test]
fn what_is_learned_and_the_cell_connection_reach_the_view() {
    let s = Serve::start(&["--learn"]);
    let v = until(&s.http, None, "the feed connected", |v| {
        v["connected"] == true
    });
    assert_eq!(v["connections"]["cell"], false, "{v}");
    let (code, body) = http(&s.http, "GET", "/api/learned", None);
    assert_eq!(code, 200, "{body}");
    assert!(
        json(&body)["parameters"].is_null(),
        "learned before any cycle: {body}"
    );
    let mut t = twin(&s.addr, &["--speed", "40", "--cycles", "6"]);
    until(&s.http, None, "the cell connected", |v| {
        v["connections"]["cell"] == true
    });
    let out = t.wait().unwrap();
    assert!(out.success(), "the twin: {out}");
    until(&s.http, None, "the cell gone", |v| {
        v["connections"]["cell"] == false
    });
    let (code, body) = http(&s.http, "GET", "/api/learned", None);
    assert_eq!(code, 200, "{body}");
    let l = json(&body);
    let params = l["parameters"].as_array().unwrap_or_else(|| panic!("{l}"));
    // Every robot's interruption probability against the file's, and the work seen.
    for r in ["R00", "R01", "R02", "R03"] {
        assert!(
            params
                .iter()
                .any(|p| p["robot"] == r && p["kind"] == "interrupt" && p["declared"].is_f64()),
            "no interruption estimate of {r}: {l}"
        );
    }
    let seen = params
        .iter()
        .filter(|p| p["kind"] == "duration" && p["count"].as_u64() >= Some(1))
        .count();
    assert!(seen >= 4, "only {seen} work durations observed: {l}");
}

/// Three tokens (cell, operator, observer) and the `--auth` file of their digests.
fn tokens(dir: &Path) -> (PathBuf, [String; 3]) {
    let mut entries = String::new();
    let mut toks = Vec::new();
    for role in ["cell", "operator", "observer"] {
        let out = Command::new(CELLC)
            .args(["serve", "--new-token", role])
            .output()
            .unwrap();
        assert!(out.status.success());
        entries += &String::from_utf8(out.stdout).unwrap();
        let err = String::from_utf8(out.stderr).unwrap();
        toks.push(err.lines().next().unwrap_or_default().to_string());
    }
    let p = dir.join("auth.toml");
    std::fs::write(&p, entries).unwrap();
    std::fs::write(dir.join("cell.token"), format!("{}\n", toks[0])).unwrap();
    (p, [toks[0].clone(), toks[1].clone(), toks[2].clone()])
}

#[test]
fn tokens_decide_who_reads_and_who_pauses_resumes_and_stops() {
    let dir = temp("auth");
    let (auth, [cell, op, obs]) = tokens(&dir);
    let journal = dir.join("journal.jsonl");
    let s = Serve::start(&[
        "--auth",
        auth.to_str().unwrap(),
        "--journal",
        journal.to_str().unwrap(),
    ]);
    let token_file = dir.join("cell.token");
    let mut t = twin(
        &s.addr,
        &[
            "--token-file",
            token_file.to_str().unwrap(),
            "--speed",
            "20",
            "--cycles",
            "1000",
        ],
    );
    // Reading needs a token of any role.
    assert_eq!(http(&s.http, "GET", "/api/state", None).0, 401);
    assert_eq!(http(&s.http, "GET", "/api/state", Some("wrong")).0, 401);
    for tk in [&cell, &op, &obs] {
        assert_eq!(http(&s.http, "GET", "/api/state", Some(tk)).0, 200);
    }
    assert_eq!(http(&s.http, "GET", "/api/events", None).0, 401);
    let events = stream(&s.http, &format!("/api/events?token={obs}"));
    until(&s.http, Some(&obs), "a cycle", |v| {
        v["cycles"].as_u64() >= Some(1)
    });
    // Operator requests: refused without the operator's token, with the reason.
    let refusals = [
        (None, 401, "token"),
        (Some("wrong"), 401, "token"),
        (Some(obs.as_str()), 403, "permission"),
        (Some(cell.as_str()), 403, "role"),
    ];
    for what in ["pause", "resume", "stop"] {
        for (tk, code, why) in refusals {
            let (c, body) = http(&s.http, "POST", &format!("/api/{what}"), tk);
            assert_eq!(c, code, "{what} with {tk:?}: {body}");
            let e = json(&body)["error"]
                .as_str()
                .unwrap_or_default()
                .to_string();
            assert!(e.contains(why), "{what} with {tk:?}: {body}");
        }
    }
    assert_eq!(state(&s.http, Some(&obs))["status"], "running");
    // The operator pauses: no command is sent any more.
    let (c, body) = http(&s.http, "POST", "/api/pause", Some(&op));
    assert_eq!(c, 200, "{body}");
    assert_eq!(json(&body)["answer"]["of"], "pause");
    until(&s.http, Some(&obs), "paused", |v| v["status"] == "paused");
    std::thread::sleep(Duration::from_millis(300));
    let n = state(&s.http, Some(&obs))["commands"].clone();
    std::thread::sleep(Duration::from_millis(700));
    assert_eq!(
        state(&s.http, Some(&obs))["commands"],
        n,
        "commands while paused"
    );
    // Resumed, the cycles go on; stopped, the run ends at a cycle's end.
    assert_eq!(http(&s.http, "POST", "/api/resume", Some(&op)).0, 200);
    let c0 = state(&s.http, Some(&obs))["cycles"].as_u64().unwrap();
    until(&s.http, Some(&obs), "a cycle after the resume", |v| {
        v["status"] == "running" && v["cycles"].as_u64() > Some(c0)
    });
    assert_eq!(http(&s.http, "POST", "/api/stop", Some(&op)).0, 200);
    until(&s.http, Some(&obs), "stopped", |v| v["status"] == "stopped");
    let _ = t.kill();
    let _ = t.wait();
    let text = events.lock().unwrap().clone();
    for st in ["paused", "running", "stopped"] {
        assert!(
            text.contains(&format!(r#""state":"{st}""#)),
            "no run {st} on the stream: {text}"
        );
    }
    // The executor journaled every refusal and every action, with the web view's peer.
    let ops: Vec<Value> = std::fs::read_to_string(&journal)
        .unwrap()
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|v| v["dir"] == "op")
        .map(|v| v["msg"].clone())
        .collect();
    let refused = ops.iter().filter(|o| o.get("refused").is_some()).count();
    assert!(refused >= 12, "{refused} refusals journaled: {ops:?}");
    for what in ["pause", "resume", "stop"] {
        assert!(
            ops.iter().any(|o| o["type"] == what
                && o["role"] == "operator"
                && o.get("refused").is_none()
                && o["by"].as_str().unwrap_or_default().contains("http")),
            "no {what} journaled: {ops:?}"
        );
    }
    let journal_text = std::fs::read_to_string(&journal).unwrap();
    for tk in [&cell, &op, &obs] {
        assert!(
            !journal_text.contains(tk.as_str()),
            "a token in the journal"
        );
    }
}

/// Debian's chromium, or `CELLC_CHROMIUM`; `None` (the test skipped, and says so) only
/// with `CELLC_SKIP_BROWSER=1`.
fn chromium() -> Option<PathBuf> {
    if std::env::var_os("CELLC_SKIP_BROWSER").is_some_and(|v| v == "1") {
        eprintln!("CELLC_SKIP_BROWSER=1: the real-browser test is skipped");
        return None;
    }
    if let Some(p) = std::env::var_os("CELLC_CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    let found = ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
        .iter()
        .map(PathBuf::from)
        .find(|p| p.exists());
    assert!(
        found.is_some(),
        "no chromium: run ./scripts/test (it installs Debian's chromium), set CELLC_CHROMIUM, or CELLC_SKIP_BROWSER=1 to skip"
    );
    found
}

/// The page in a real browser: headless chromium loads it from a live server while the
/// twin runs, and the document it has built says what it drew (every robot with its
/// phase, Gantt bars, the cycles counted).
#[test]
fn the_page_in_a_real_browser_draws_the_running_cell() {
    let Some(browser) = chromium() else { return };
    let s = Serve::start(&[]);
    let mut t = twin(&s.addr, &["--speed", "4", "--cycles", "1000"]);
    until(&s.http, None, "2 cycles", |v| {
        v["cycles"].as_u64() >= Some(2)
    });
    let profile = temp("chromium");
    let out = Command::new(&browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--virtual-time-budget=4000",
            "--dump-dom",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(format!("http://{}/", s.http))
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .output()
        .expect("run chromium");
    let _ = t.kill();
    let _ = t.wait();
    let _ = std::fs::remove_dir_all(&profile);
    assert!(out.status.success(), "chromium: {}", out.status);
    let dom = String::from_utf8_lossy(&out.stdout);
    let phases = [
        "idle",
        "moving",
        "working",
        "broken",
        "returning",
        "repairing",
    ];
    for r in ["R00", "R01", "R02", "R03"] {
        let at = dom
            .find(&format!(r#"data-robot="{r}""#))
            .unwrap_or_else(|| panic!("robot {r} not drawn:\n{dom}"));
        // Its element's attributes: the phase it is coloured by.
        let tag = &dom[dom[..at].rfind('<').unwrap()..at + dom[at..].find('>').unwrap()];
        let phase = tag
            .split("data-phase=\"")
            .nth(1)
            .and_then(|p| p.split('"').next())
            .unwrap_or_else(|| panic!("robot {r} without a phase: {tag}"));
        assert!(phases.contains(&phase), "robot {r}: phase {phase}");
    }
    assert!(dom.contains("data-segment="), "no Gantt bar drawn:\n{dom}");
    let cycles: u64 = dom
        .split("data-cycles=\"")
        .nth(1)
        .and_then(|c| c.split('"').next())
        .and_then(|c| c.parse().ok())
        .unwrap_or_else(|| panic!("no cycle count in the page:\n{dom}"));
    assert!(cycles >= 2, "the page counts {cycles} cycles");
    assert!(
        dom.contains(r#"data-cell="connected""#),
        "the page does not show the cell connected:\n{dom}"
    );
}
