//! `cellc twin`: the digital twin. It plays the cell against an executor (`cellc
//! serve`, or anything that speaks `docs/PROTOCOL.md`): it starts the commanded
//! motions, lets them take the model's time times a random factor within `--noise`,
//! draws interruptions and repairs as the cell declares them, and reports the events.
//!
//! Its clock is the cell's: a discrete-event clock in seconds that moves from one
//! robot's end of phase to the next, paced against the wall clock by `--speed` (events
//! are sent when they are due, `speed` times faster than real time). Commands start at
//! the time of the events they answer, so a run is reproducible from its `--seed`; a
//! command that arrives unasked (advise mode) starts at the wall clock's cell time.
//!
//! It keeps its own ground truth, independently of the executor's shield: every arm's
//! current motion over continuous time, checked with the compiled conflict relation,
//! each task done once per cycle, every command for a robot that can take it, and the
//! executor's cycle times against its own. It exits 1 on any violation, 2 on a usage
//! error or when the executor cannot be reached, and 3 when the cell stops short of its
//! cycles without a violation (a stall, or the executor gone).
//!
//! The plant (the physics, the truth and the faults' draws, the ground-truth check,
//! the plant's side of reloads) is the runtime's [`cell_runtime::twin::plant::Plant`];
//! this module is its transport: the connection to the executor, the pacing by the
//! wall clock, the faults of the dialogue, reading the cell file again on a reload,
//! and the summary.
//!
//! Reloads: the twin is the physical cell, and a reload is what follows a change of
//! it. On the executor's `reloaded` the twin reads its own cell file again (the same
//! text: the digests must agree) and, for a change of geometry or timings, plays and
//! checks the new cell from that moment (two motions current at the change and in
//! conflict under the new relation are excused while they last: they were not the
//! executor's doing); other robots or tasks are installed at the executor's
//! `switched`, which must come between two cycles.
//!
//! Faults (`--faults drop=N,dup=P,delay=P,reject=P,malformed=P`, or `all`): drop the
//! connection every N events and reconnect; send an event twice; hold a batch of
//! events back for a while; reject a command; send a malformed line first.

use std::collections::VecDeque;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use cell_runtime::twin::plant::{Plant, PlantOptions};
use cell_runtime::twin::truth::{Faults, InterruptChange, Truth};
use codespan_reporting::term::termcolor::WriteColor;

use crate::common::usage_error;

mod mqtt;
pub mod opcua;
mod parse;
mod player;
mod summary;

use parse::{Outage, parse_faults, parse_interrupt_change, parse_outage};
use player::TwinOptions;
use player::{Stop, Twin};
use summary::Summary;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The cell file
    pub file: PathBuf,
    /// Connect to the executor at HOST:PORT
    #[arg(long, conflicts_with_all = ["stdio", "mqtt", "opcua_server"], required_unless_present_any = ["stdio", "mqtt", "opcua_server"])]
    pub connect: Option<String>,
    /// Speak the protocol on standard input and output (the summary goes to stderr)
    #[arg(long, conflicts_with_all = ["mqtt", "opcua_server"])]
    pub stdio: bool,
    /// Play the controllers as an OPC UA server listening on HOST:PORT (each robot an
    /// object with Start, Phase and At), for `cellc bridge opcua`
    #[arg(long, value_name = "HOST:PORT", conflicts_with = "mqtt")]
    pub opcua_server: Option<String>,
    /// With --opcua-server: once CYCLES cycles are done, take the server away for
    /// SECONDS of wall time (the robots go on) and start it again on the same address
    #[arg(long, value_name = "CYCLES:SECONDS", value_parser = parse_outage, requires = "opcua_server")]
    pub outage: Option<Outage>,
    /// Connect with TLS, trusting the system's root certificates (or --tls-ca)
    #[arg(long, requires = "connect")]
    pub tls: bool,
    /// Connect with TLS, trusting the certificates of this PEM file
    #[arg(long, value_name = "PEM", requires = "connect")]
    pub tls_ca: Option<PathBuf>,
    /// The cell's token (first line of the file), for an executor with --auth
    #[arg(long, value_name = "FILE", requires = "connect")]
    pub token_file: Option<PathBuf>,
    /// Play the controllers as clients of the MQTT broker at this address
    /// (mqtt://HOST:PORT or mqtts://HOST:PORT), for `cellc bridge mqtt`
    #[arg(long, value_name = "BROKER")]
    pub mqtt: Option<String>,
    /// The topics' prefix with --mqtt (PREFIX/ROBOT/command, PREFIX/ROBOT/event)
    #[arg(long, default_value = "cell", requires = "mqtt")]
    pub prefix: String,
    /// The certificate authority (PEM) of an mqtts:// broker
    #[arg(long, value_name = "FILE", requires = "mqtt")]
    pub mqtt_ca: Option<PathBuf>,
    /// The user name on the broker (with --mqtt-password-file)
    #[arg(long, value_name = "NAME", requires_all = ["mqtt", "mqtt_password_file"])]
    pub mqtt_user: Option<String>,
    /// The broker password (first line of the file), with --mqtt-user
    #[arg(long, value_name = "FILE", requires = "mqtt_user")]
    pub mqtt_password_file: Option<PathBuf>,
    /// How many times faster than real time the cell runs
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Every duration is the model's times a random factor within 1 ± NOISE
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// Seed of every random choice
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Override every robot's interruption probability, in [0, 1]
    #[arg(long)]
    pub interrupt: Option<f64>,
    /// Faults to inject: drop=N,dup=P,delay=P,reject=P,malformed=P or all
    #[arg(long, value_parser = parse_faults)]
    pub faults: Option<Faults>,
    /// Stop after this many completed cycles
    #[arg(long, default_value_t = 10)]
    pub cycles: u64,
    /// Wall seconds without an answer or progress before giving up (a stall, exit 3),
    /// and to wait for the executor when connecting (then exit 2)
    #[arg(long, default_value_t = 10.0)]
    pub timeout: f64,
    /// The true work durations: the model's times this factor
    #[arg(long, default_value_t = 1.0)]
    pub work_factor: f64,
    /// The true move times: the model's times this factor
    #[arg(long, default_value_t = 1.0)]
    pub move_factor: f64,
    /// The true repair time in seconds, for every robot (default: the model's)
    #[arg(long, value_name = "SECONDS")]
    pub repair: Option<f64>,
    /// From each robot's N-th arrival on (or ROBOT's only), interrupt with
    /// probability P: a change of behaviour for `serve --learn` to detect
    #[arg(long, value_name = "N:P[:ROBOT]", value_parser = parse_interrupt_change)]
    pub interrupt_change: Option<InterruptChange>,
    /// Print the summary as JSON
    #[arg(long)]
    pub json: bool,
}

/// `cellc twin FILE`.
pub fn run(a: &Args, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    let auth = match crate::net::ClientAuth::from_args(
        a.tls,
        a.tls_ca.as_deref(),
        a.token_file.as_deref(),
    ) {
        Ok(x) => x,
        Err(e) => return usage_error(stderr, &e),
    };
    let mqtt_user = match (&a.mqtt_user, &a.mqtt_password_file) {
        (Some(u), Some(f)) => match crate::net::read_token(f) {
            Ok(p) => Some((u.clone(), p)),
            Err(e) => return usage_error(stderr, &e),
        },
        _ => None,
    };
    play(
        &a.file,
        &TwinOptions {
            connect: a.connect.as_deref(),
            auth,
            mqtt: a
                .mqtt
                .as_ref()
                .map(|b| crate::commands::bridge::mqtt::MqttTarget {
                    broker: b.clone(),
                    prefix: a.prefix.clone(),
                    ca_file: a.mqtt_ca.clone(),
                    user: mqtt_user,
                }),
            opcua_server: a.opcua_server.clone(),
            outage: a.outage,
            speed: a.speed,
            noise: a.noise,
            seed: a.seed,
            interrupt: a.interrupt,
            faults: a.faults.unwrap_or_default(),
            cycles: a.cycles,
            json: a.json,
            timeout_s: a.timeout,
            truth: Truth {
                work_factor: a.work_factor,
                move_factor: a.move_factor,
                repair_s: a.repair,
                interrupt_change: a.interrupt_change.clone(),
            },
        },
        stdout,
        stderr,
    )
}

fn play(path: &Path, o: &TwinOptions, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    if !(o.speed > 0.0 && o.speed.is_finite()) {
        return usage_error(
            stderr,
            &format!("--speed must be positive, not {}", o.speed),
        );
    }
    if !(0.0..1.0).contains(&o.noise) {
        return usage_error(
            stderr,
            &format!("--noise must be in [0, 1), not {}", o.noise),
        );
    }
    if let Err(m) = o.truth.validate() {
        return usage_error(stderr, &m);
    }
    let (_sources, _cell, spec) = match crate::common::compile_spec(path, o.interrupt, stderr) {
        Ok(x) => x,
        Err(c) => return c,
    };
    if let Err(c) = crate::common::automaton_of(&spec, stderr) {
        return c;
    }
    if let Some(InterruptChange { robot: Some(r), .. }) = &o.truth.interrupt_change {
        if !spec.robots.iter().any(|x| x.name == *r) {
            return usage_error(
                stderr,
                &format!("--interrupt-change: the cell has no robot `{r}`"),
            );
        }
    }
    let wall = Instant::now();
    let cell = spec.name.clone();
    let plant = Plant::new(
        spec,
        PlantOptions {
            noise: o.noise,
            seed: o.seed,
            truth: o.truth.clone(),
            faults: o.faults,
        },
    );
    let mut twin = Twin {
        plant,
        path,
        o,
        t0: 0.0,
        wall0: Instant::now(),
        outbox: VecDeque::new(),
        applied: 0,
        connected_once: false,
        events_since_drop: 0,
        events: 0,
        duplicates: 0,
        malformed: 0,
        delayed: 0,
        reconnects: 0,
        held: false,
    };
    let stop = match (&o.mqtt, &o.opcua_server) {
        (Some(t), _) => twin.run_mqtt(t).err(),
        (None, Some(listen)) => twin.run_opcua(listen).err(),
        (None, None) => twin.run().err(),
    };
    match &stop {
        // Nobody to play against: say what to start, no summary of nothing.
        Some(Stop::Unreachable(m)) if !twin.connected_once => {
            let _ = writeln!(stderr, "error: {m}");
            return 2;
        }
        Some(Stop::Refused(m)) => twin.violation(m.clone()),
        _ => {}
    }
    // The executor's cycle times against the twin's own.
    let exec = twin.plant.check_executor_cycles();
    let times = twin.plant.cycle_times();
    let cycles = times.len() as u64;
    let tally = twin.plant.tally().clone();
    let summary = Summary {
        cell,
        cycles,
        mean_cycle_s: times.iter().fold(0.0, |a, b| a + b) / cycles.max(1) as f64,
        executor_mean_cycle_s: exec.mean_s,
        executor_cycles_seen: exec.seen,
        violations: tally.violations,
        first_violations: tally.first_violations,
        events: twin.events,
        commands: tally.commands,
        interruptions: tally.interruptions,
        rejected: tally.rejected,
        duplicates: twin.duplicates,
        malformed: twin.malformed,
        delayed: twin.delayed,
        reconnects: twin.reconnects,
        reloads: tally.reloads,
        switches: tally.switches,
        excused: tally.excused,
        stopped: match &stop {
            Some(Stop::Refused(_)) | None => None,
            Some(s) => Some(s.message().to_string()),
        },
        wall_s: wall.elapsed().as_secs_f64(),
    };
    let s = &summary;
    // On --stdio the protocol owns standard output: the summary goes to stderr.
    let mut text = String::new();
    if o.json {
        text = serde_json::to_string_pretty(s).unwrap_or_default() + "\n";
    } else {
        text += &format!("twin of cell `{}`: {} cycles\n", s.cell, s.cycles);
        text += &format!(
            "  mean cycle   {:.3} s (executor: {:.3} s over {} cycles)\n",
            s.mean_cycle_s, s.executor_mean_cycle_s, s.executor_cycles_seen
        );
        text += &format!("  violations   {}\n", s.violations);
        for v in &s.first_violations {
            text += &format!("    {v}\n");
        }
        if let Some(m) = &s.stopped {
            text += &format!("  stopped      {m}\n");
        }
        text += &format!(
            "  events {}, commands {}, interruptions {}, rejected {}, duplicates {}, \
             malformed {}, delayed {}, reconnects {}, wall {:.2} s\n",
            s.events,
            s.commands,
            s.interruptions,
            s.rejected,
            s.duplicates,
            s.malformed,
            s.delayed,
            s.reconnects,
            s.wall_s
        );
    }
    if o.connect.is_some() || o.mqtt.is_some() || o.opcua_server.is_some() {
        let _ = write!(stdout, "{text}");
    } else {
        let _ = write!(stderr, "{text}");
    }
    // 1: the twin's own check failed (a safety violation, or the executor disagrees
    // with the plant); 3: no violation, but the cell stopped short of its cycles.
    if s.violations > 0 {
        1
    } else if s.stopped.is_some() || s.cycles < o.cycles {
        3
    } else {
        0
    }
}
