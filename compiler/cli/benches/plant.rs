//! The executor on a plant network under load, with real processes on loopback:
//! `cellc serve` and `cellc twin` (as fast as it can play, `--speed 1e9`) run 300
//! underbody cycles, quiet and while a client floods the listener with 1000
//! connection attempts (idle ones and half-open ones that send half a hello and
//! wait). Measured per run: cycles per wall second, the executor's peak resident
//! memory and threads, the twin's mean cycle (cell seconds: it must not change), and
//! how many flood connections got their `error` line. Runs alternate quiet and
//! flooded, three each, and the table gives medians.
//!
//! Run with `cargo bench -p cellc-cli --bench plant`.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const CELLC: &str = env!("CARGO_BIN_EXE_cellc");

fn underbody() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../examples/underbody.cell")
}

struct Run {
    cycles_per_s: f64,
    rss_kib: u64,
    threads: u64,
    mean_cycle_s: f64,
    errors: usize,
}

fn status(pid: u32) -> (u64, u64) {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    let field = |k: &str| -> u64 {
        s.lines()
            .find_map(|l| l.strip_prefix(k))
            .and_then(|v| v.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .unwrap_or(0)
    };
    (field("VmRSS:"), field("Threads:"))
}

fn start_serve() -> (Child, String) {
    let mut child = Command::new(CELLC)
        .arg("serve")
        .arg(underbody())
        .args(["--listen", "127.0.0.1:0"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("cellc serve");
    let mut rd = BufReader::new(child.stderr.take().unwrap());
    let addr = loop {
        let mut line = String::new();
        assert!(rd.read_line(&mut line).unwrap() > 0, "serve ended");
        if let Some(a) = line.trim().strip_prefix("serve: listening on ") {
            break a.to_string();
        }
    };
    std::thread::spawn(move || for _ in rd.lines() {});
    (child, addr)
}

fn flood(addr: &str) -> usize {
    let mut open = Vec::new();
    for i in 0..1000 {
        let Ok(mut s) = TcpStream::connect(addr) else {
            continue;
        };
        if i % 2 == 0 {
            let _ = s.write_all(br#"{"type":"hel"#);
        }
        open.push(s);
    }
    let mut errors = 0;
    for mut s in open {
        let _ = s.set_read_timeout(Some(Duration::from_secs(10)));
        let mut text = String::new();
        let _ = s.read_to_string(&mut text);
        if text.contains("\"type\":\"error\"") {
            errors += 1;
        }
    }
    errors
}

fn run(with_flood: bool) -> Run {
    let (mut serve, addr) = start_serve();
    let t0 = Instant::now();
    let twin = Command::new(CELLC)
        .arg("twin")
        .arg(underbody())
        .args([
            "--connect",
            &addr,
            "--json",
            "--speed",
            "1e9",
            "--cycles",
            "300",
            "--seed",
            "5",
        ])
        .args(["--noise", "0.2", "--interrupt", "0.04"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("cellc twin");
    let pid = serve.id();
    let watch = std::thread::spawn(move || {
        let mut peak = (0, 0);
        let until = Instant::now() + Duration::from_secs(120);
        while Instant::now() < until {
            let (r, t) = status(pid);
            if r == 0 {
                break;
            }
            peak = (peak.0.max(r), peak.1.max(t));
            std::thread::sleep(Duration::from_millis(20));
        }
        peak
    });
    let errors = if with_flood {
        std::thread::sleep(Duration::from_millis(50));
        flood(&addr)
    } else {
        0
    };
    let out = twin.wait_with_output().unwrap();
    let wall = t0.elapsed().as_secs_f64();
    let _ = serve.kill();
    let _ = serve.wait();
    let (rss_kib, threads) = watch.join().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_default();
    assert_eq!(v["violations"], 0, "{v}");
    Run {
        cycles_per_s: v["cycles"].as_f64().unwrap_or(0.0) / wall,
        rss_kib,
        threads,
        mean_cycle_s: v["mean_cycle_s"].as_f64().unwrap_or(f64::NAN),
        errors,
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn main() {
    let mut quiet = Vec::new();
    let mut loud = Vec::new();
    for _ in 0..3 {
        quiet.push(run(false));
        loud.push(run(true));
    }
    println!(
        "| run | cycles/s (median) | peak RSS MiB | peak threads | mean cycle s | flood error lines |"
    );
    println!("| --- | --- | --- | --- | --- | --- |");
    for (name, rs) in [("quiet", &quiet), ("1000 connection attempts", &loud)] {
        println!(
            "| {name} | {:.1} | {:.1} | {} | {:.4} | {} |",
            median(rs.iter().map(|r| r.cycles_per_s).collect()),
            median(rs.iter().map(|r| r.rss_kib as f64).collect()) / 1024.0,
            rs.iter().map(|r| r.threads).max().unwrap_or(0),
            rs[0].mean_cycle_s,
            rs.iter()
                .map(|r| r.errors.to_string())
                .collect::<Vec<_>>()
                .join(" / "),
        );
    }
    let same = quiet
        .iter()
        .chain(&loud)
        .all(|r| r.mean_cycle_s == quiet[0].mean_cycle_s);
    println!("\nthe twin's mean cycle identical in every run: {same}");
    let ratio = median(loud.iter().map(|r| r.cycles_per_s).collect())
        / median(quiet.iter().map(|r| r.cycles_per_s).collect());
    println!("cycles/s flooded / quiet: {ratio:.3}");
}
