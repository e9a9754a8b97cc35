//! Protocol tests of `cellc lsp`: they start the real binary and speak JSON-RPC to it
//! over its standard input and output, as an editor does (initialize, open, change,
//! every feature, shutdown, exit). They live in the compiler's package so that cargo
//! builds the binary for them (`CARGO_BIN_EXE_cellc`).

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::{Duration, Instant};

use proptest::prelude::*;
use serde_json::{Value, json};

const TIMEOUT: Duration = Duration::from_secs(20);

struct Client {
    child: Child,
    stdin: ChildStdin,
    rx: Receiver<Value>,
    next_id: i64,
    /// Notifications received while waiting for a response.
    notes: Vec<Value>,
}

fn read_message(r: &mut impl BufRead) -> Option<Value> {
    let mut len = None;
    loop {
        let mut line = String::new();
        if r.read_line(&mut line).ok()? == 0 {
            return None;
        }
        let line = line.trim_end();
        if line.is_empty() {
            break;
        }
        if let Some(v) = line.strip_prefix("Content-Length: ") {
            len = v.parse::<usize>().ok();
        }
    }
    let mut buf = vec![0; len?];
    r.read_exact(&mut buf).ok()?;
    serde_json::from_slice(&buf).ok()
}

impl Client {
    fn start() -> Client {
        let mut child = Command::new(env!("CARGO_BIN_EXE_cellc"))
            .arg("lsp")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start cellc lsp");
        let stdin = child.stdin.take().unwrap();
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            let mut r = BufReader::new(stdout);
            while let Some(m) = read_message(&mut r) {
                if tx.send(m).is_err() {
                    break;
                }
            }
        });
        let mut c = Client {
            child,
            stdin,
            rx,
            next_id: 1,
            notes: Vec::new(),
        };
        let caps = c.request(
            "initialize",
            json!({"processId": null, "rootUri": null, "capabilities": {}}),
        );
        assert_eq!(caps["serverInfo"]["name"], "cellc");
        c.notify("initialized", json!({}));
        c
    }

    fn send(&mut self, v: Value) {
        let body = v.to_string();
        write!(self.stdin, "Content-Length: {}\r\n\r\n{body}", body.len()).unwrap();
        self.stdin.flush().unwrap();
    }

    fn notify(&mut self, method: &str, params: Value) {
        self.send(json!({"jsonrpc": "2.0", "method": method, "params": params}));
    }

    /// The whole response (`result` or `error`).
    fn call(&mut self, method: &str, params: Value) -> Value {
        let id = self.next_id;
        self.next_id += 1;
        self.send(json!({"jsonrpc": "2.0", "id": id, "method": method, "params": params}));
        let deadline = Instant::now() + TIMEOUT;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.rx.recv_timeout(left) {
                Ok(m) if m.get("id") == Some(&json!(id)) && m.get("method").is_none() => return m,
                Ok(m) => self.notes.push(m),
                Err(RecvTimeoutError::Timeout) => panic!("no answer to {method} in {TIMEOUT:?}"),
                Err(RecvTimeoutError::Disconnected) => panic!("the server died during {method}"),
            }
        }
    }

    fn request(&mut self, method: &str, params: Value) -> Value {
        let r = self.call(method, params);
        assert!(r.get("error").is_none(), "{method}: {r}");
        r["result"].clone()
    }

    /// The next diagnostics published for `uri` that satisfy `want`.
    fn diagnostics(&mut self, uri: &str, want: impl Fn(&[Value]) -> bool) -> Vec<Value> {
        let deadline = Instant::now() + TIMEOUT;
        let mut seen = Vec::new();
        loop {
            let m = if let Some(i) = self.notes.iter().position(|n| {
                n["method"] == "textDocument/publishDiagnostics" && n["params"]["uri"] == uri
            }) {
                self.notes.remove(i)
            } else {
                let left = deadline.saturating_duration_since(Instant::now());
                match self.rx.recv_timeout(left) {
                    Ok(m) => m,
                    Err(_) => panic!("no matching diagnostics for {uri}; seen {seen:#?}"),
                }
            };
            if m["method"] == "textDocument/publishDiagnostics" && m["params"]["uri"] == uri {
                let d = m["params"]["diagnostics"].as_array().unwrap().clone();
                if want(&d) {
                    return d;
                }
                seen.push(d);
            }
        }
    }

    fn open(&mut self, uri: &str, text: &str) {
        self.notify(
            "textDocument/didOpen",
            json!({"textDocument": {"uri": uri, "languageId": "cell", "version": 1, "text": text}}),
        );
    }

    fn change(&mut self, uri: &str, version: i64, text: &str) {
        self.notify(
            "textDocument/didChange",
            json!({"textDocument": {"uri": uri, "version": version}, "contentChanges": [{"text": text}]}),
        );
    }

    fn shutdown(mut self) {
        let r = self.call("shutdown", Value::Null);
        assert!(r.get("error").is_none(), "{r}");
        self.notify("exit", Value::Null);
        drop(self.stdin);
        let deadline = Instant::now() + TIMEOUT;
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                assert!(status.success(), "cellc lsp exited with {status}");
                return;
            }
            assert!(Instant::now() < deadline, "cellc lsp did not exit");
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

fn at(uri: &str, text: &str, needle: &str, nth: usize, shift: usize) -> Value {
    let (line, col) = pos(text, needle, nth, shift);
    json!({"textDocument": {"uri": uri}, "position": {"line": line, "character": col}})
}

/// (line, column) of the `nth` occurrence of `needle`, `shift` characters in.
fn pos(text: &str, needle: &str, nth: usize, shift: usize) -> (usize, usize) {
    let off = text
        .match_indices(needle)
        .nth(nth)
        .unwrap_or_else(|| panic!("{needle:?} #{nth} not in the text"))
        .0
        + shift;
    let line = text[..off].matches('\n').count();
    let col = off - text[..off].rfind('\n').map_or(0, |i| i + 1);
    (line, col)
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cellc-lsp-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn uri_of(p: &Path) -> String {
    format!("file://{}", p.display())
}

/// A cell with an error (the misspelt task `t01`), a derived reach set, a duration that
/// rounding changes, and an import of the standard library.
const CELL: &str = "import std.robots;

cell demo {
  tick = 100 ms;

  robot R00 : spot_welder {
    base = (-1.0, -1.5, 0.0) m;
    home = (-1.0, -1.05, 1.45) m;
    reach = {t0, t1};
    interrupt = 1.25 %;
    repair = 8 s;
  }
  robot R01 : spot_welder { base = (1.0, -1.5, 0.0) m; home = (1.0, -1.05, 1.45) m; }

  task t0 at (-0.9, -0.2, 0.9) m { duration = 1.55 s; }
  task t1 at (-0.6, 0.2, 0.9) m { after = {t01}; }
  task t2 at (0.6, 0.2, 0.9) m { after = {t0, t1}; }

  property completes = P >= 0.98 [ F done(t2) ];
}
";

#[test]
fn a_whole_session() {
    let dir = temp_dir("session");
    let path = dir.join("demo.cell");
    std::fs::write(&path, CELL).unwrap();
    let uri = uri_of(&path);
    let mut c = Client::start();
    c.open(&uri, CELL);

    // Diagnostics on open: the unknown task, with its code, a link to its explanation
    // and the "did you mean" in the message.
    let d = c.diagnostics(&uri, |d| !d.is_empty());
    let e = d.iter().find(|d| d["code"] == "E0102").expect("E0102");
    assert_eq!(e["severity"], 1);
    assert_eq!(e["source"], "cellc");
    assert!(
        e["message"]
            .as_str()
            .unwrap()
            .contains("did you mean `t0`?"),
        "{e}"
    );
    let (line, col) = pos(CELL, "t01", 0, 0);
    assert_eq!(e["range"]["start"], json!({"line": line, "character": col}));
    assert_eq!(
        e["range"]["end"],
        json!({"line": line, "character": col + 3})
    );
    let href = e["codeDescription"]["href"].as_str().unwrap();
    let explained = std::fs::read_to_string(href.strip_prefix("file://").unwrap()).unwrap();
    assert!(explained.starts_with("# E0102"), "{explained}");

    // The code action fixes it.
    let actions = c.request(
        "textDocument/codeAction",
        json!({"textDocument": {"uri": uri}, "range": e["range"], "context": {"diagnostics": [e]}}),
    );
    let fix = &actions[0];
    assert_eq!(fix["kind"], "quickfix");
    assert_eq!(fix["title"], "change `t01` to `t0`");
    let edit = &fix["edit"]["changes"][&uri][0];
    assert_eq!(edit["newText"], "t0");
    assert_eq!(edit["range"], e["range"]);

    // Change the text as the fix says: the error goes.
    let fixed = CELL.replace("{t01}", "{t0}");
    c.change(&uri, 2, &fixed);
    let d = c.diagnostics(&uri, |d| d.iter().all(|d| d["severity"] != 1));
    assert!(d.iter().all(|d| d["code"] != "E0102"), "{d:?}");
    let text = fixed.as_str();

    // Hover: a robot (derived reach), a task (durations, dependants), a field, a number.
    let h = c.request("textDocument/hover", at(&uri, text, "R01", 0, 1));
    let h = h["contents"]["value"].as_str().unwrap();
    assert!(h.contains("**robot** `R01` : `spot_welder`"), "{h}");
    assert!(h.contains("derived: tasks within"), "{h}");
    let h = c.request("textDocument/hover", at(&uri, text, "t0 at", 0, 0));
    let h = h["contents"]["value"].as_str().unwrap();
    assert!(h.contains("- R00: 1.6 s (16 ticks)"), "{h}");
    assert!(h.contains("Needed by: `t1`, `t2`"), "{h}");
    let h = c.request("textDocument/hover", at(&uri, text, "repair", 0, 2));
    let h = h["contents"]["value"].as_str().unwrap();
    assert!(
        h.starts_with("**repair**") && h.contains("unit: ms, s, min, h"),
        "{h}"
    );
    let h = c.request("textDocument/hover", at(&uri, text, "1.55 s", 0, 1));
    let h = h["contents"]["value"].as_str().unwrap();
    assert!(
        h.contains("= 1.55 s = 16 ticks of 0.1 s, rounded up"),
        "{h}"
    );

    // Definition and references of a task.
    let def = c.request("textDocument/definition", at(&uri, text, "t0,", 0, 0));
    let (l, col) = pos(text, "t0 at", 0, 0);
    assert_eq!(def["uri"], uri);
    assert_eq!(def["range"]["start"], json!({"line": l, "character": col}));
    let mut p = at(&uri, text, "t0 at", 0, 1);
    p["context"] = json!({"includeDeclaration": true});
    let refs = c.request("textDocument/references", p);
    // The declaration, the reach set, `after = {t0}` and `after = {t0, t1}`.
    assert_eq!(refs.as_array().unwrap().len(), 4, "{refs}");

    // Definition of a kind goes into the standard library, opened read-only.
    let def = c.request(
        "textDocument/definition",
        at(&uri, text, "spot_welder", 0, 2),
    );
    let std_path = def["uri"]
        .as_str()
        .unwrap()
        .strip_prefix("file://")
        .unwrap()
        .to_string();
    assert!(std_path.ends_with("robots.cell"), "{def}");
    let std_text = std::fs::read_to_string(&std_path).unwrap();
    assert!(
        std::fs::metadata(&std_path)
            .unwrap()
            .permissions()
            .readonly()
    );
    let l = def["range"]["start"]["line"].as_u64().unwrap() as usize;
    assert!(std_text.lines().nth(l).unwrap().contains("spot_welder"));
    // ...and so does the import.
    let def = c.request(
        "textDocument/definition",
        at(&uri, text, "std.robots", 0, 5),
    );
    assert_eq!(def["uri"].as_str().unwrap(), format!("file://{std_path}"));

    // Rename: refused for a taken or reserved name, else every use.
    let mut p = at(&uri, text, "t0 at", 0, 0);
    let prep = c.request("textDocument/prepareRename", p.clone());
    assert_eq!(
        prep["start"],
        json!({"line": l_of(text, "t0 at"), "character": 7})
    );
    p["newName"] = json!("t1");
    let r = c.call("textDocument/rename", p.clone());
    assert!(
        r["error"]["message"]
            .as_str()
            .unwrap()
            .contains("already declared"),
        "{r}"
    );
    p["newName"] = json!("move");
    let r = c.call("textDocument/rename", p.clone());
    assert!(
        r["error"]["message"].as_str().unwrap().contains("reserved"),
        "{r}"
    );
    p["newName"] = json!("home");
    assert!(
        c.call("textDocument/rename", p.clone())
            .get("error")
            .is_some()
    );
    p["newName"] = json!("weld_0");
    let r = c.request("textDocument/rename", p);
    let edits = r["changes"][&uri].as_array().unwrap();
    assert_eq!(edits.len(), 4);
    assert!(edits.iter().all(|e| e["newText"] == "weld_0"));

    // Completion: task names in `after`, units after a number, fields at a statement,
    // atoms inside a property, `std.` in an import.
    let names = |v: &Value| -> Vec<String> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|i| i["label"].as_str().unwrap().to_string())
            .collect()
    };
    let l = c.request("textDocument/completion", at(&uri, text, "t0, t1}", 0, 0));
    assert_eq!(names(&l), ["t0", "t1", "t2"]);
    let l = c.request("textDocument/completion", at(&uri, text, " s; }", 0, 1));
    assert!(names(&l).contains(&"ms".to_string()), "{l}");
    let l = c.request("textDocument/completion", at(&uri, text, "repair", 0, 0));
    let fields = names(&l);
    assert!(fields.contains(&"reach_radius".to_string()) && !fields.contains(&"tick".into()));
    let item = l
        .as_array()
        .unwrap()
        .iter()
        .find(|i| i["label"] == "move_time")
        .unwrap();
    assert_eq!(item["insertTextFormat"], 2);
    assert!(
        item["insertText"]
            .as_str()
            .unwrap()
            .starts_with("move_time = ")
    );
    let l = c.request("textDocument/completion", at(&uri, text, "done(t2)", 0, 0));
    assert!(names(&l).contains(&"cycle_completed".to_string()), "{l}");
    let l = c.request("textDocument/completion", at(&uri, text, "t2)", 0, 0));
    assert_eq!(names(&l), ["t0", "t1", "t2"]);
    let l = c.request("textDocument/completion", at(&uri, text, "robots;", 0, 0));
    assert_eq!(names(&l), ["robots"]);

    // The outline: the cell with its robots, tasks and property.
    let s = c.request(
        "textDocument/documentSymbol",
        json!({"textDocument": {"uri": uri}}),
    );
    assert_eq!(s[0]["name"], "demo");
    let kids: Vec<&str> = s[0]["children"]
        .as_array()
        .unwrap()
        .iter()
        .map(|k| k["name"].as_str().unwrap())
        .collect();
    assert_eq!(kids, ["R00", "R01", "t0", "t1", "t2", "completes"]);

    // Inlay hints: R01's derived reach set, the rounded duration.
    let end = text.lines().count();
    let hints = c.request(
        "textDocument/inlayHint",
        json!({"textDocument": {"uri": uri}, "range": {"start": {"line": 0, "character": 0}, "end": {"line": end, "character": 0}}}),
    );
    let labels: Vec<&str> = hints
        .as_array()
        .unwrap()
        .iter()
        .map(|h| h["label"].as_str().unwrap())
        .collect();
    assert!(
        labels
            .iter()
            .any(|l| l.starts_with("reach = {") && l.contains("t0")),
        "{labels:?}"
    );
    assert!(labels.contains(&"= 16 ticks"), "{labels:?}");

    // Formatting: the canonical layout as one edit; none when already formatted.
    let messy = text.replace("tick = 100 ms;", "tick=100 ms ;");
    c.change(&uri, 3, &messy);
    let f = c.request(
        "textDocument/formatting",
        json!({"textDocument": {"uri": uri}, "options": {"tabSize": 2, "insertSpaces": true}}),
    );
    assert_eq!(f[0]["newText"].as_str().unwrap(), text);
    c.change(&uri, 4, text);
    let f = c.request(
        "textDocument/formatting",
        json!({"textDocument": {"uri": uri}, "options": {"tabSize": 2, "insertSpaces": true}}),
    );
    assert_eq!(f, json!([]));

    // A half-typed file: diagnostics, and hover still answers from the last good model.
    let broken = text.replace("task t2 at", "task t2 at (");
    c.change(&uri, 5, &broken);
    let d = c.diagnostics(&uri, |d| d.iter().any(|d| d["code"] == "E0003"));
    assert!(!d.is_empty());
    let h = c.request("textDocument/hover", at(&uri, &broken, "R00", 0, 1));
    let h = h["contents"]["value"].as_str().unwrap();
    assert!(
        h.contains("from the last version of the file without errors"),
        "{h}"
    );
    let miss = c.call("textDocument/hover", json!({"textDocument": {"uri": "file:///nowhere.cell"}, "position": {"line": 0, "character": 0}}));
    assert!(miss.get("error").is_some());
    let unknown = c.call("cell/unknown", json!({}));
    assert_eq!(unknown["error"]["code"], -32601);
    c.shutdown();
    std::fs::remove_dir_all(&dir).unwrap();
}

fn l_of(text: &str, needle: &str) -> usize {
    pos(text, needle, 0, 0).0
}

/// Geometry's diagnostics arrive after the language checks', once the text is still.
#[test]
fn geometry_diagnostics_after_the_change() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tests/fixtures/ok/language_example.cell"
    ))
    .unwrap();
    let dir = temp_dir("geometry");
    let path = dir.join("example.cell");
    std::fs::write(&path, &text).unwrap();
    let uri = uri_of(&path);
    let mut c = Client::start();
    c.open(&uri, &text);
    let d = c.diagnostics(&uri, |d| d.iter().any(|d| d["code"] == "W0504"));
    let w = d.iter().find(|d| d["code"] == "W0504").unwrap();
    assert_eq!(w["severity"], 2);
    // A W0504 names the robot standing in the way: related information.
    assert!(
        !w["relatedInformation"].as_array().unwrap().is_empty(),
        "{w}"
    );
    c.shutdown();
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Geometry runs on its own thread: a request sent while it derives a large cell is
/// answered before geometry's diagnostics arrive.
#[test]
fn requests_are_answered_while_geometry_runs() {
    let text = cellc::generate::generate(&cellc::generate::GenOptions {
        robots: 20,
        tasks: 200,
        seed: 1,
        interrupt: 0.0125,
    })
    .unwrap();
    let uri = "file:///tmp/cellc-lsp-big/gen.cell";
    let mut c = Client::start();
    c.open(uri, &text);
    c.diagnostics(uri, |_| true);
    // Past the delay: geometry has started (it takes seconds on this cell).
    std::thread::sleep(Duration::from_millis(600));
    let r = c.request("textDocument/hover", at(uri, &text, "robot ", 0, 7));
    assert!(
        r["contents"]["value"]
            .as_str()
            .unwrap()
            .contains("**robot**"),
        "{r}"
    );
    let geometry_done = c
        .notes
        .iter()
        .any(|n| n["method"] == "textDocument/publishDiagnostics");
    assert!(
        !geometry_done,
        "geometry finished before the hover was answered"
    );
    c.shutdown();
}

/// A client that shuts the server down and closes the connection without `exit` (as
/// Neovim does when it quits) ends it cleanly.
#[test]
fn shutdown_then_closing_the_input_is_a_clean_end() {
    let mut c = Client::start();
    let r = c.call("shutdown", Value::Null);
    assert!(r.get("error").is_none(), "{r}");
    let Client {
        mut child, stdin, ..
    } = c;
    drop(stdin);
    let status = child.wait().unwrap();
    assert!(status.success(), "cellc lsp exited with {status}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]

    /// Random edits (cuts, insertions of stray text, deletions) with requests at random
    /// places in between: every request gets an answer and the server ends cleanly.
    #[test]
    fn the_server_survives_random_edits(
        edits in prop::collection::vec((any::<prop::sample::Index>(), 0usize..4, any::<prop::sample::Index>()), 1..25),
    ) {
        let mut text = CELL.to_string();
        let uri = "file:///tmp/cellc-lsp-random/demo.cell";
        let mut c = Client::start();
        c.open(uri, &text);
        let junk = ["{", "}", ";", "= ", "task ", "(", "1.5 s", "\"", "/*", "@", "é", "\n"];
        for (k, (at_i, op, other)) in edits.iter().enumerate() {
            let mut cut = at_i.index(text.len() + 1);
            while !text.is_char_boundary(cut) { cut -= 1; }
            match op {
                0 => text.truncate(cut),
                1 => text.insert_str(cut, junk[other.index(junk.len())]),
                2 => {
                    let mut end = (cut + other.index(20)).min(text.len());
                    while !text.is_char_boundary(end) { end -= 1; }
                    text.replace_range(cut..end, "");
                }
                _ => {}
            }
            c.change(uri, k as i64 + 2, &text);
            let lines = text.lines().count().max(1);
            let line = other.index(lines);
            let character = at_i.index(40);
            let p = json!({"textDocument": {"uri": uri}, "position": {"line": line, "character": character}});
            for m in ["textDocument/hover", "textDocument/completion", "textDocument/definition"] {
                let r = c.call(m, p.clone());
                prop_assert!(r.get("result").is_some() || r.get("error").is_some());
            }
            let r = c.call("textDocument/inlayHint", json!({"textDocument": {"uri": uri}, "range": {"start": {"line": 0, "character": 0}, "end": {"line": lines, "character": 0}}}));
            prop_assert!(r.get("result").is_some());
            let r = c.call("textDocument/formatting", json!({"textDocument": {"uri": uri}, "options": {"tabSize": 2, "insertSpaces": true}}));
            prop_assert!(r.get("result").is_some(), "{}", r);
        }
        c.shutdown();
    }
}

/// An editor that quits closes its end of the pipes as it sends `shutdown` and `exit`
/// (Neovim does): the server's last answers then meet a closed pipe, and it must still
/// end with exit code 0, as after any clean shutdown and exit.
#[test]
fn a_client_that_stops_reading_still_gets_a_clean_exit() {
    let frame = |v: Value| {
        let body = v.to_string();
        format!("Content-Length: {}\r\n\r\n{body}", body.len())
    };
    for close_output_first in [false, true] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_cellc"))
            .arg("lsp")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start cellc lsp");
        let mut stdin = child.stdin.take().unwrap();
        let mut stdout = BufReader::new(child.stdout.take().unwrap());
        let init = json!({"jsonrpc": "2.0", "id": 1, "method": "initialize",
            "params": {"processId": null, "rootUri": null, "capabilities": {}}});
        stdin.write_all(frame(init).as_bytes()).unwrap();
        stdin.flush().unwrap();
        let answer = read_message(&mut stdout).expect("an answer to initialize");
        assert_eq!(answer["id"], 1);
        if close_output_first {
            drop(stdout);
        }
        for m in [
            json!({"jsonrpc": "2.0", "method": "initialized", "params": {}}),
            json!({"jsonrpc": "2.0", "id": 2, "method": "shutdown"}),
            json!({"jsonrpc": "2.0", "method": "exit"}),
        ] {
            stdin.write_all(frame(m).as_bytes()).unwrap();
        }
        drop(stdin);
        let out = child.wait_with_output().expect("cellc lsp ends");
        assert!(
            out.status.success(),
            "exit {} with the output {}: {}",
            out.status,
            if close_output_first { "closed" } else { "open" },
            String::from_utf8_lossy(&out.stderr)
        );
    }
}
