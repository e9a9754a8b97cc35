//! Language-server speed on a large cell: `cellc gen --robots 20 --tasks 200`, edited.
//! Run with `cargo bench -p cellc-cli --bench lsp`; it prints one table of medians with the
//! targets (diagnostics within 50 ms of a change, hover and completion within 5 ms).
//!
//! "change → diagnostics" is measured end to end through the server (an in-memory
//! connection, the same loop as `cellc lsp`): from sending `didChange` to receiving the
//! `publishDiagnostics` of that version (the language checks). Geometry's diagnostics
//! follow on their own schedule (300 ms after the last change); the time it takes is
//! shown on its own row.

use std::time::{Duration, Instant};

use cellc::generate::{GenOptions, generate};
use cellc::ide::{self, Analysis};
use lsp_server::{Connection, Message, Notification, Request, RequestId};
use serde_json::{Value, json};

const RUNS: usize = 41;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn time<T>(runs: usize, mut f: impl FnMut(usize) -> T) -> f64 {
    median(
        (0..runs)
            .map(|i| {
                let start = Instant::now();
                std::hint::black_box(f(i));
                start.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    )
}

/// The text with the `i`-th edit: one duration changed, as a user types.
fn edited(text: &str, i: usize) -> String {
    text.replacen("duration = ", &format!("duration = {}", i % 10), 1)
}

fn offset_of(text: &str, needle: &str, shift: usize) -> usize {
    text.find(needle)
        .unwrap_or_else(|| panic!("{needle:?} not in the cell"))
        + shift
}

struct Client {
    conn: Connection,
    next: i32,
}

impl Client {
    fn request(&mut self, method: &str, params: Value) -> Value {
        self.next += 1;
        let id = RequestId::from(self.next);
        self.conn
            .sender
            .send(Message::Request(Request::new(
                id.clone(),
                method.into(),
                params,
            )))
            .unwrap();
        loop {
            match self
                .conn
                .receiver
                .recv_timeout(Duration::from_secs(30))
                .unwrap()
            {
                Message::Response(r) if r.id == id => return r.result.unwrap_or(Value::Null),
                _ => {}
            }
        }
    }

    fn notify(&self, method: &str, params: Value) {
        self.conn
            .sender
            .send(Message::Notification(Notification::new(
                method.into(),
                params,
            )))
            .unwrap();
    }

    fn diagnostics_of(&self, version: i64) -> usize {
        loop {
            if let Message::Notification(n) = self
                .conn
                .receiver
                .recv_timeout(Duration::from_secs(30))
                .unwrap()
            {
                if n.method == "textDocument/publishDiagnostics" && n.params["version"] == version {
                    return n.params["diagnostics"].as_array().map_or(0, Vec::len);
                }
            }
        }
    }
}

fn main() {
    let text = generate(&GenOptions {
        robots: 20,
        tasks: 200,
        seed: 1,
        interrupt: 0.0125,
    })
    .expect("valid generator options");
    let task = text
        .lines()
        .find_map(|l| {
            l.trim()
                .strip_prefix("task ")
                .map(|r| r.split_whitespace().next().unwrap().to_string())
        })
        .unwrap();
    let robot_line = text
        .lines()
        .find(|l| l.trim().starts_with("robot "))
        .unwrap();
    let robot = robot_line.trim()[6..]
        .split_whitespace()
        .next()
        .unwrap()
        .to_string();
    println!(
        "cell: cellc gen --robots 20 --tasks 200 --seed 1 ({} bytes, {} lines)",
        text.len(),
        text.lines().count()
    );

    let mut rows: Vec<(&str, f64, Option<f64>)> = Vec::new();
    rows.push((
        "check an edited text (ide::Analysis::new)",
        time(RUNS, |i| {
            Analysis::new(None, &edited(&text, i)).diagnostics.len()
        }),
        None,
    ));
    let a = Analysis::new(None, &text);
    let cell = a.cell.clone().expect("the generated cell checks");
    rows.push((
        "geometry of the cell (geometry::derive)",
        time(5, |_| cellc::geometry::derive(&cell).1.len()),
        None,
    ));
    let at_task = offset_of(&text, &format!("task {task}"), 6);
    let at_robot = offset_of(&text, &format!("robot {robot}"), 7);
    let at_field = offset_of(&text, "duration = ", 2);
    let at_number = offset_of(&text, "duration = ", 12);
    rows.push((
        "hover on a task",
        time(RUNS, |_| ide::hover(&a, None, at_task)),
        Some(5.0),
    ));
    rows.push((
        "hover on a robot",
        time(RUNS, |_| ide::hover(&a, None, at_robot)),
        Some(5.0),
    ));
    rows.push((
        "hover on a field",
        time(RUNS, |_| ide::hover(&a, None, at_field)),
        Some(5.0),
    ));
    rows.push((
        "hover on a number",
        time(RUNS, |_| ide::hover(&a, None, at_number)),
        Some(5.0),
    ));
    let in_after = offset_of(&text, "after = {", 9);
    let at_statement = offset_of(&text, "duration = ", 0);
    rows.push((
        "completion in `after = {`",
        time(RUNS, |_| ide::completions(&a, in_after).len()),
        Some(5.0),
    ));
    rows.push((
        "completion at a statement",
        time(RUNS, |_| ide::completions(&a, at_statement).len()),
        Some(5.0),
    ));
    rows.push((
        "definition",
        time(RUNS, |_| ide::Analysis::definition(&a, at_task)),
        Some(5.0),
    ));

    // End to end through the server.
    let (server, client) = Connection::memory();
    let thread = std::thread::spawn(move || cellc_cli::lsp::serve(server));
    let mut c = Client {
        conn: client,
        next: 0,
    };
    c.request("initialize", json!({"capabilities": {}}));
    c.notify("initialized", json!({}));
    let uri = "file:///bench/gen.cell";
    c.notify(
        "textDocument/didOpen",
        json!({"textDocument": {"uri": uri, "languageId": "cell", "version": 0, "text": text}}),
    );
    c.diagnostics_of(0);
    let mut version = 0;
    rows.push((
        "server: didChange → publishDiagnostics",
        time(RUNS, |i| {
            version += 1;
            c.notify(
                "textDocument/didChange",
                json!({"textDocument": {"uri": uri, "version": version}, "contentChanges": [{"text": edited(&text, i)}]}),
            );
            c.diagnostics_of(version)
        }),
        Some(50.0),
    ));
    // The last edit put the text back as generated, so the offsets hold.
    version += 1;
    c.notify(
        "textDocument/didChange",
        json!({"textDocument": {"uri": uri, "version": version}, "contentChanges": [{"text": text}]}),
    );
    c.diagnostics_of(version);
    let idx = ide::LineIndex::new(&text);
    let (l, ch) = idx.position(&text, at_task);
    let pos = json!({"textDocument": {"uri": uri}, "position": {"line": l, "character": ch}});
    rows.push((
        "server: hover request → response",
        time(RUNS, |_| c.request("textDocument/hover", pos.clone())),
        Some(5.0),
    ));
    let (l, ch) = idx.position(&text, in_after);
    let pos = json!({"textDocument": {"uri": uri}, "position": {"line": l, "character": ch}});
    rows.push((
        "server: completion request → response",
        time(RUNS, |_| c.request("textDocument/completion", pos.clone())),
        Some(5.0),
    ));
    c.request("shutdown", Value::Null);
    c.notify("exit", Value::Null);
    thread.join().unwrap().unwrap();

    println!(
        "\n| {:<42} | {:>10} | {:>8} | {:<4} |",
        "what", "median ms", "target", "met"
    );
    println!("| {:-<42} | {:->10} | {:->8} | {:-<4} |", "", "", "", "");
    for (what, ms, target) in rows {
        let (t, met) = match target {
            Some(t) => (format!("< {t} ms"), if ms < t { "yes" } else { "NO" }),
            None => ("".into(), ""),
        };
        println!("| {what:<42} | {ms:>10.3} | {t:>8} | {met:<4} |");
    }
}
