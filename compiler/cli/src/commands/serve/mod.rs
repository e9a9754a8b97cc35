//! `cellc serve`: the model at run time. It compiles the cell, builds (and trains)
//! the scheduler, restores the state from `--journal` if the file holds one, and then
//! runs the executor core ([`cell_runtime::control::executor`]) behind a transport: standard
//! input and output, or TCP with `--listen` (one cell connection at a time, any number
//! of observers). The protocol is `docs/PROTOCOL.md`.
//!
//! Every batch of lines read is handled by the core; its journal records are written
//! and synced to disk before any message it produced is sent and before the next line
//! is read, so that a crash at any moment loses nothing the cell has seen.
//!
//! Threads: one per TCP connection reads lines and passes them, a batch at a time
//! (the lines that arrived together), to the one thread that owns the executor and
//! writes every reply. A reload's compile (and its scheduler's training) runs on a
//! thread of its own and sends its result to that thread, which goes on answering the
//! cell meanwhile. std threads and channels are enough for a handful of
//! connections; an async runtime would add a dependency and nothing the cell needs.

use std::io::Write;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use cell_runtime::control::executor::journal;
use cell_runtime::control::executor::{Config, Executor, Mode};
use cell_runtime::model::automaton::Automaton;
use cell_runtime::sched::Evaluator;
use cell_runtime::sched::mcts::{Mcts, MctsConfig};
use cellc::api::schedulers::Deployable;
use codespan_reporting::term::termcolor::WriteColor;

use crate::common::usage_error;

mod auth;
mod conn;
pub(crate) mod hub;
mod journal_file;
pub(crate) mod lines;
mod reload;
mod server;
pub(crate) mod web;

use journal_file::open_journal;
use lines::log;
use reload::ReloadCtx;
use server::Server;

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ServeMode {
    Control,
    Advise,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The cell file
    #[arg(required_unless_present = "new_token")]
    pub file: Option<PathBuf>,
    /// Accept TCP connections on HOST:PORT (one cell, any number of observers)
    #[arg(long)]
    pub listen: Option<String>,
    /// random, greedy, mcts, ql-paper, ql or optimal (learned ones are trained first)
    #[arg(long, default_value = "greedy")]
    pub scheduler: String,
    /// Training episodes of the learned schedulers
    #[arg(long)]
    pub episodes: Option<u64>,
    /// Seed of every random choice
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// control: the scheduler commands; advise: push the allowed actions and wait
    /// for `choose`
    #[arg(long, value_enum, default_value_t = ServeMode::Control)]
    pub mode: ServeMode,
    /// Journal every applied event and command here (synced before the next
    /// message is read), and resume from it if it holds one
    #[arg(long)]
    pub journal: Option<PathBuf>,
    /// Override every robot's interruption probability, in [0, 1]
    #[arg(long)]
    pub interrupt: Option<f64>,
    /// mcts only: stop each decision's search after this many milliseconds (or its
    /// usual iterations, if sooner); decisions then depend on the machine's speed
    #[arg(long)]
    pub decision_ms: Option<f64>,
    /// Learn durations, moves, repairs and interruption rates from the events, report
    /// changes of behaviour, and re-plan the scheduler on what was learned
    #[arg(long)]
    pub learn: bool,
    /// With --learn: re-plan every N applied events (default: at each cycle boundary)
    #[arg(long, value_name = "N", requires = "learn", value_parser = crate::common::at_least_one)]
    pub learn_every: Option<u64>,
    /// With --learn: a re-plan that takes longer is dropped (the old scheduler stays)
    #[arg(long, value_name = "DURATION", default_value = "1s", value_parser = cellc::pipeline::parse_duration)]
    pub replan_budget: std::time::Duration,
    /// Admit only connections whose hello carries a token of this file (TOML
    /// `[[token]]` entries: `role` and the token's `sha256`); the role is the token's
    #[arg(long, value_name = "FILE")]
    pub auth: Option<PathBuf>,
    /// Print a fresh random token for ROLE (cell, operator or observer) and its entry
    /// for an --auth file, and exit
    #[arg(long, value_name = "ROLE", conflicts_with_all = ["file", "listen"])]
    pub new_token: Option<String>,
    /// TLS: the executor's certificate chain (PEM), with --tls-key
    #[arg(long, value_name = "PEM", requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// TLS: the private key of --tls-cert (PEM)
    #[arg(long, value_name = "PEM", requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// Listen on an address other than loopback without --auth and TLS (a warning says
    /// so at every start)
    #[arg(long)]
    pub insecure: bool,
    /// At most this many connections at once (one place is kept for the cell)
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u64).range(2..=100_000))]
    pub max_connections: u64,
    /// Serve the live web view and its JSON API on HOST:PORT (with --listen)
    #[arg(long, value_name = "HOST:PORT", requires = "listen")]
    pub http: Option<String>,
}

/// `cellc serve FILE`.
pub fn run(a: &Args, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    if let Some(role) = &a.new_token {
        return new_token(role, stdout, stderr);
    }
    let Some(file) = &a.file else {
        return usage_error(stderr, "give the cell file");
    };
    serve(
        file,
        &ServeOptions {
            listen: a.listen.as_deref(),
            auth: a.auth.as_deref(),
            tls: a.tls_cert.as_deref().zip(a.tls_key.as_deref()),
            insecure: a.insecure,
            max_connections: a.max_connections as usize,
            http: a.http.as_deref(),
            scheduler: &a.scheduler,
            episodes: a.episodes,
            seed: a.seed,
            mode: match a.mode {
                ServeMode::Control => Mode::Control,
                ServeMode::Advise => Mode::Advise,
            },
            journal: a.journal.as_deref(),
            interrupt: a.interrupt,
            decision_ms: a.decision_ms,
            learn: a.learn.then_some(crate::commands::learning::LearnOptions {
                every: a.learn_every,
                budget: a.replan_budget,
            }),
        },
        stdout,
        stderr,
    )
}

pub struct ServeOptions<'a> {
    pub listen: Option<&'a str>,
    /// `--auth`: the token file.
    pub auth: Option<&'a Path>,
    /// `--tls-cert`, `--tls-key`.
    pub tls: Option<(&'a Path, &'a Path)>,
    pub insecure: bool,
    pub max_connections: usize,
    /// `--http`: the web view's address.
    pub http: Option<&'a str>,
    pub scheduler: &'a str,
    pub episodes: Option<u64>,
    pub seed: u64,
    pub mode: Mode,
    pub journal: Option<&'a Path>,
    pub interrupt: Option<f64>,
    /// mcts: a wall-clock budget per decision (ms); the search stops at the budget or
    /// after its usual iterations, whichever comes first.
    pub decision_ms: Option<f64>,
    /// `--learn`: learn from the events and re-plan on what was learned.
    pub learn: Option<crate::commands::learning::LearnOptions>,
}

fn serve(
    path: &Path,
    o: &ServeOptions,
    stdout: &mut dyn Write,
    stderr: &mut dyn WriteColor,
) -> i32 {
    let (aut, ev) = match crate::common::prepare(path, o.interrupt, stderr) {
        Ok(x) => x,
        Err(c) => return c,
    };
    // The journal first: a journal of another cell is refused before any training.
    let old = match read_journal(o, &aut, stderr) {
        Ok(j) => j,
        Err(code) => return code,
    };
    if let Some(ms) = o.decision_ms {
        if o.scheduler != "mcts" {
            return usage_error(stderr, "--decision-ms is for --scheduler mcts");
        }
        if !(ms > 0.0 && ms.is_finite()) {
            return usage_error(stderr, &format!("--decision-ms must be positive, not {ms}"));
        }
    }
    // The port before the training: a port in use is said at once, not after it.
    let (listener, tokens) = match plant_network(o, stderr) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let http = match o.http.map(|h| web::bind(h, o.insecure)) {
        None => None,
        Some(Ok((l, open))) => {
            if open {
                let _ = writeln!(
                    stderr,
                    "warning: the web view on {} speaks plain HTTP (--insecure): its tokens \
                     cross the network in the clear",
                    o.http.unwrap_or_default()
                );
            }
            Some(l)
        }
        Some(Err(e)) => return usage_error(stderr, &e),
    };
    let t0 = Instant::now();
    let mut built = match cellc::api::schedulers::build(
        o.scheduler,
        &aut,
        &ev,
        o.episodes,
        o.seed,
        &crate::progress::Terminal,
    ) {
        Ok(b) => b,
        Err(e) => return usage_error(stderr, &e),
    };
    if let Some(ms) = o.decision_ms {
        built.sched = Box::new(Mcts::new(
            ev.clone(),
            MctsConfig {
                seed: o.seed,
                time: Some(Duration::from_secs_f64(ms / 1000.0)),
                ..Default::default()
            },
        ));
    }
    log(
        stderr,
        &format!(
            "cell `{}`: scheduler {} ready in {:.3} s (training {:.3} s), {} mode",
            aut.spec().name,
            o.scheduler,
            t0.elapsed().as_secs_f64(),
            built.train_s,
            o.mode.name()
        ),
    );
    let exec = match executor(o, (&aut, &ev), built.sched, old.as_ref(), stderr) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let journal = match o.journal {
        None => None,
        Some(p) => match open_journal(p, &exec, old.as_ref()) {
            Ok(f) => Some(f),
            Err(e) => {
                return usage_error(stderr, &format!("cannot write `{}`: {e}", p.display()));
            }
        },
    };
    let live = live(o, aut.spec(), old.as_ref(), stderr);
    let reload = ReloadCtx {
        path: path.to_path_buf(),
        scheduler: o.scheduler.to_string(),
        episodes: o.episodes,
        seed: o.seed,
        interrupt: o.interrupt,
        learn: o.learn.clone(),
    };
    let web = http.map(|l| {
        let ctx = web::Context::of(path, &aut, &ev, o.mode.name(), tokens.clone());
        (l, ctx)
    });
    let mut server = Server::new(exec, journal, live, reload, tokens);
    match listener {
        None => server.stdio(stdout, stderr),
        Some((addr, listen)) => {
            if let Some((http, ctx)) = web {
                let hub = server.hub(&listen.places);
                match web::start(http, Arc::new(hub), ctx) {
                    Ok((at, _)) => log(stderr, &format!("web view on http://{at}/")),
                    Err(e) => return usage_error(stderr, &e),
                }
            }
            server.tcp(addr, listen, stderr)
        }
    }
}

/// `--new-token ROLE`: a fresh token (standard error) and its entry (standard output).
fn new_token(role: &str, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    let Some(r) = cell_runtime::control::executor::protocol::Role::parse(role) else {
        return usage_error(
            stderr,
            &format!("--new-token: `{role}` is not a role (cell, operator or observer)"),
        );
    };
    match auth::new_token(r) {
        Ok((token, entry)) => {
            // The entry on standard output (to append to the --auth file), the token
            // on standard error (for the client, and shown only now).
            let _ = write!(stdout, "{entry}");
            let _ = writeln!(stderr, "{token}");
            let _ = writeln!(
                stderr,
                "(the {role}'s token above is shown only now: give it to the client, e.g. \
                 in a --token-file; the entry on standard output goes into the --auth file)"
            );
            0
        }
        Err(e) => usage_error(stderr, &e),
    }
}

/// The listening socket with its TLS and its places, and the tokens: what a plant
/// network needs. A listener on an address other than loopback without tokens and TLS
/// is refused, unless `--insecure` (then a warning says so).
#[allow(clippy::type_complexity)]
fn plant_network<'a>(
    o: &ServeOptions<'a>,
    stderr: &mut dyn WriteColor,
) -> Result<(Option<(&'a str, server::Listen)>, Option<auth::Tokens>), i32> {
    let tokens = match o.auth {
        None => None,
        Some(p) => Some(auth::Tokens::load(p).map_err(|e| usage_error(stderr, &e))?),
    };
    let tls = match o.tls {
        None => None,
        Some((cert, key)) => {
            Some(crate::net::tls::server_config(cert, key).map_err(|e| usage_error(stderr, &e))?)
        }
    };
    let Some(addr) = o.listen else {
        if tokens.is_some() || tls.is_some() {
            return Err(usage_error(
                stderr,
                "--auth and --tls-cert are for --listen",
            ));
        }
        return Ok((None, None));
    };
    let listener = TcpListener::bind(addr)
        .map_err(|e| usage_error(stderr, &format!("cannot listen on {addr}: {e}")))?;
    let local = listener
        .local_addr()
        .map(|a| a.ip().is_loopback())
        .unwrap_or(false);
    if !local && (tokens.is_none() || tls.is_none()) {
        let missing = match (tokens.is_none(), tls.is_none()) {
            (true, true) => "--auth and TLS (--tls-cert, --tls-key)",
            (true, false) => "--auth",
            _ => "TLS (--tls-cert, --tls-key)",
        };
        if !o.insecure {
            return Err(usage_error(
                stderr,
                &format!(
                    "{addr} is not a loopback address: a plant network needs {missing} \
                     (or --insecure, to run without them anyway)"
                ),
            ));
        }
        let _ = writeln!(
            stderr,
            "warning: listening on {addr} without {missing} (--insecure): anyone who can \
             reach this address can command the cell"
        );
    }
    let places = conn::Places::new(o.max_connections);
    Ok((
        Some((
            addr,
            server::Listen {
                listener,
                tls,
                places,
            },
        )),
        tokens,
    ))
}

/// The journal of `--journal`, if the file holds one: refused (exit code 1) when it
/// is of another cell, before any training.
fn read_journal(
    o: &ServeOptions,
    aut: &Automaton,
    stderr: &mut dyn WriteColor,
) -> Result<Option<journal::Journal>, i32> {
    let mut old = None;
    if let Some(p) = o.journal {
        match std::fs::read(p) {
            Ok(bytes) if !bytes.is_empty() => match journal::read(&bytes) {
                Ok(j) => {
                    if let Err(e) = j.check_cell(aut.spec()) {
                        let _ = writeln!(stderr, "error: journal `{}`: {e}", p.display());
                        return Err(1);
                    }
                    old = Some(j);
                }
                Err(e) => {
                    let _ = writeln!(stderr, "error: journal `{}`: {e}", p.display());
                    return Err(1);
                }
            },
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => {
                return Err(usage_error(
                    stderr,
                    &format!("cannot read `{}`: {e}", p.display()),
                ));
            }
        }
    }
    Ok(old)
}

/// The executor: resumed from the journal `old` when there is one.
fn executor(
    o: &ServeOptions,
    (aut, ev): (&Arc<Automaton>, &Arc<Evaluator>),
    sched: Box<dyn Deployable>,
    old: Option<&journal::Journal>,
    stderr: &mut dyn WriteColor,
) -> Result<Executor, i32> {
    let cfg = Config {
        mode: o.mode,
        seed: o.seed,
    };
    Ok(match old {
        Some(j) => match Executor::resume(aut.clone(), ev.clone(), sched, cfg, j) {
            Ok(x) => {
                log(
                    stderr,
                    &format!(
                        "resumed from the journal: {} records, {} cycles done, time {}{}",
                        j.records.len(),
                        x.cycles(),
                        x.now(),
                        match j.cut_off {
                            Some(n) => format!(" (a cut-off last line of {n} bytes ignored)"),
                            None => String::new(),
                        }
                    ),
                );
                x
            }
            Err(e) => {
                let _ = writeln!(
                    stderr,
                    "error: journal `{}`: {e}",
                    o.journal
                        .map(|p| p.display().to_string())
                        .unwrap_or_default()
                );
                return Err(1);
            }
        },
        None => Executor::new(aut.clone(), ev.clone(), sched, cfg),
    })
}

/// `--learn`: the live learner, primed with what a resumed journal holds.
fn live(
    o: &ServeOptions,
    spec: &cell_runtime::model::spec::CellSpec,
    old: Option<&journal::Journal>,
    stderr: &mut dyn WriteColor,
) -> Option<crate::commands::learning::Live> {
    o.learn.clone().map(|l| {
        log(
            stderr,
            &format!(
                "learning from the events; re-planning {} within {:.3} s",
                match l.every {
                    Some(n) => format!("every {n} events"),
                    None => "at each cycle boundary".into(),
                },
                l.budget.as_secs_f64()
            ),
        );
        let mut live =
            crate::commands::learning::Live::new(spec, l, o.scheduler, o.episodes, o.seed);
        live.decision_ms = o.decision_ms;
        if let Some(j) = old {
            // A resumed executor learns from what its journal already holds.
            // Of the cell in effect: after the last change of robots or tasks.
            let skipped = live.prime(&j.records[j.current_start()..]);
            log(
                stderr,
                &format!(
                    "learned from the {} records of the journal{}",
                    j.records.len(),
                    if skipped > 0 {
                        format!(" ({skipped} not followed)")
                    } else {
                        String::new()
                    }
                ),
            );
        }
        live
    })
}
