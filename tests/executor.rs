//! The executor's core (`cell_runtime::control::executor`) on the underbody cell, driven line by
//! line as the transports drive it: every documented message, the bad inputs of the
//! protocol (each refused with an `error` that names it, the state unchanged), the
//! journal (a resumed executor is the one that crashed), and a proptest fuzz of random
//! event sequences, valid and invalid interleaved, with the invariant monitor on the
//! states the accepted ones reach.

use std::path::Path;
use std::sync::Arc;

use cell_runtime::control::executor::journal::{self, Header};
use cell_runtime::control::executor::protocol::{Event, Outgoing, parse};
use cell_runtime::control::executor::{Config, Executor, Mode, Out, Session};
use cell_runtime::model::automaton::{Automaton, Phase};
use cell_runtime::model::spec::HOME;
use cell_runtime::sched::Evaluator;
use cell_runtime::sim::monitor::Monitor;
use proptest::prelude::*;
use proptest::test_runner::RngSeed;

fn prepared() -> (Arc<Automaton>, Arc<Evaluator>) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/underbody.cell");
    cellc::api::compile::prepare(&path, Some(0.1)).unwrap_or_else(|e| panic!("{e}"))
}

fn executor(mode: Mode, sched: &str, seed: u64) -> Executor {
    let (aut, ev) = prepared();
    let built = cellc::api::schedulers::build(
        sched,
        &aut,
        &ev,
        Some(200),
        seed,
        &cellc::api::progress::Silent,
    )
    .unwrap();
    Executor::new(aut, ev, built.sched, Config { mode, seed })
}

const HELLO: &str = r#"{"type":"hello","protocol":1,"role":"cell","cell":"underbody"}"#;

fn msgs(out: &[Out]) -> Vec<&Outgoing> {
    out.iter().map(Out::msg).collect()
}

fn last_ack(out: &[Out], of: &str) {
    match out.last().map(Out::msg) {
        Some(Outgoing::Ack { of: o, .. }) if o == of => {}
        other => panic!("expected the ack of {of}, got {other:?} in {:?}", msgs(out)),
    }
}

fn error_of(out: &[Out]) -> String {
    match msgs(out).as_slice() {
        [Outgoing::Error { message, .. }] => message.clone(),
        other => panic!("expected one error, got {other:?}"),
    }
}

/// What every robot can report next in the executor's state, at time `t`: the end of
/// its motion (or an interruption there), the end of its work (or an interruption), the
/// end of its repair, or a `reject` of its unanswered command. The ends of phases come
/// first, then the interruptions and rejects.
fn possible(x: &Executor, t: f64) -> Vec<Event> {
    let mut evs = possible_all(x, t);
    evs.sort_by_key(|e| matches!(e, Event::Interrupted { .. } | Event::Reject { .. }));
    evs
}

/// The ends of phases only (no interruption, no reject).
fn ends(x: &Executor, t: f64) -> Vec<Event> {
    let mut evs = possible_all(x, t);
    evs.retain(|e| !matches!(e, Event::Interrupted { .. } | Event::Reject { .. }));
    evs
}

fn possible_all(x: &Executor, t: f64) -> Vec<Event> {
    let spec = x.automaton().spec();
    let name = |r: usize, l| match spec.robots[r].task_at(l) {
        Some(t) => spec.tasks[t].name.clone(),
        None => "home".to_string(),
    };
    let mut evs = Vec::new();
    for (r, rs) in x.state().robots().iter().enumerate() {
        let robot = spec.robots[r].name.clone();
        match rs.phase {
            Phase::Moving | Phase::Returning => {
                let to = rs.tgt.unwrap_or(HOME);
                evs.push(Event::Arrived {
                    robot: robot.clone(),
                    at: name(r, to),
                    time: t,
                });
                if to != HOME && rs.phase == Phase::Moving {
                    evs.push(Event::Interrupted {
                        robot: robot.clone(),
                        at: name(r, to),
                        time: t,
                    });
                }
                if let Some(id) = x.pending_command(r) {
                    evs.push(Event::Reject {
                        id,
                        reason: "fuzz".into(),
                        time: Some(t),
                    });
                }
            }
            Phase::Working => {
                evs.push(Event::Done {
                    robot: robot.clone(),
                    task: name(r, rs.loc),
                    time: t,
                });
                evs.push(Event::Interrupted {
                    robot,
                    at: name(r, rs.loc),
                    time: t,
                });
            }
            Phase::Repairing => evs.push(Event::Repaired { robot, time: t }),
            Phase::Idle | Phase::Broken => {}
        }
    }
    evs
}

#[test]
fn every_documented_message_on_the_core() {
    let mut x = executor(Mode::Control, "greedy", 0);
    let mut cell = Session::default();
    // Before hello, nothing but hello.
    let out = x.handle_line(&mut cell, r#"{"type":"query","what":"state"}"#);
    assert!(error_of(&out).contains("hello first"));
    // A wrong protocol or cell closes the connection.
    let mut s = Session::default();
    let out = x.handle_line(&mut s, r#"{"type":"hello","protocol":2,"role":"cell"}"#);
    assert!(error_of(&out).contains("protocol 2 is not supported"));
    assert!(s.close);
    let mut s = Session::default();
    let out = x.handle_line(&mut s, r#"{"type":"hello","protocol":1,"cell":"glue"}"#);
    assert!(error_of(&out).contains("runs cell `underbody`, not `glue`"));
    // hello: welcome, the first commands, the ack.
    let out = x.handle_line(&mut cell, HELLO);
    let m = msgs(&out);
    assert!(
        matches!(m[0], Outgoing::Welcome { cycle: 0, resumed: false, robots, tasks, .. }
            if robots.len() == 4 && tasks.len() == 12),
        "{m:?}"
    );
    let cmds: Vec<_> = m
        .iter()
        .filter(|o| matches!(o, Outgoing::Command { .. }))
        .collect();
    assert!(!cmds.is_empty(), "{m:?}");
    last_ack(&out, "hello");
    let out = x.handle_line(&mut cell, HELLO);
    assert!(error_of(&out).contains("already"));
    // A second cell connection is refused.
    let mut second = Session {
        other_cell: true,
        ..Default::default()
    };
    let out = x.handle_line(&mut second, HELLO);
    assert!(error_of(&out).contains("another cell is connected"));
    // An observer: welcome and ack; it queries state and actions.
    let mut obs = Session::default();
    let out = x.handle_line(
        &mut obs,
        r#"{"type":"hello","protocol":1,"role":"observer"}"#,
    );
    last_ack(&out, "hello");
    let out = x.handle_line(&mut obs, r#"{"type":"query","what":"state"}"#);
    let Outgoing::State {
        robots,
        done,
        cycle: 0,
        ..
    } = out[0].msg()
    else {
        panic!()
    };
    assert!(done.is_empty());
    assert_eq!(
        robots.iter().filter(|r| r.phase == "moving").count(),
        cmds.len()
    );
    let out = x.handle_line(&mut obs, r#"{"type":"query","what":"actions"}"#);
    let Outgoing::Actions { actions } = out[0].msg() else {
        panic!("{:?}", msgs(&out))
    };
    assert!(!actions.is_empty());
    assert!(actions.iter().all(|a| a.lower_bound_s >= 0.0));
    let out = x.handle_line(&mut obs, r#"{"type":"query","what":"everything"}"#);
    assert!(error_of(&out).contains("`what` must be"));
    // choose is an operator's, and for advise mode.
    let out = x.handle_line(&mut obs, r#"{"type":"choose","action":"advance"}"#);
    assert!(
        error_of(&out).contains("permission denied: the role `observer` may not send `choose`")
    );
    let mut op = Session::default();
    last_ack(
        &x.handle_line(
            &mut op,
            r#"{"type":"hello","protocol":1,"role":"operator"}"#,
        ),
        "hello",
    );
    let out = x.handle_line(&mut op, r#"{"type":"choose","action":"advance"}"#);
    assert!(error_of(&out).contains("advise mode"));

    // Drive a robot through arrived, interrupted, recover (a command home), arrived
    // home (repairing), repaired; another through a reject.
    let Outgoing::Command { id, robot, to } = cmds[0] else {
        unreachable!()
    };
    let (id, robot, to) = (*id, robot.clone(), to.clone());
    let line = format!(r#"{{"type":"arrived","robot":"{robot}","at":"{to}","time":1.0}}"#);
    let out = x.handle_line(&mut cell, &line);
    last_ack(&out, "arrived");
    // The same again right after: a duplicate, acknowledged, nothing changes.
    let before = x.state().clone();
    let out = x.handle_line(&mut cell, &line);
    assert!(
        matches!(
            msgs(&out)[..],
            [Outgoing::Ack {
                duplicate: true,
                ..
            }]
        ),
        "{:?}",
        msgs(&out)
    );
    assert_eq!(x.state(), &before);
    let out = x.handle_line(
        &mut cell,
        &format!(r#"{{"type":"interrupted","robot":"{robot}","at":"{to}","time":1.5}}"#),
    );
    last_ack(&out, "interrupted");
    let home: Vec<_> = msgs(&out)
        .into_iter()
        .filter_map(|o| match o {
            Outgoing::Command { id, robot: r, to } if *r == robot => Some((*id, to.clone())),
            _ => None,
        })
        .collect();
    assert_eq!(
        home.len(),
        1,
        "the broken robot is sent home: {:?}",
        msgs(&out)
    );
    assert_eq!(home[0].1, "home");
    assert!(home[0].0 > id);
    let out = x.handle_line(
        &mut cell,
        &format!(r#"{{"type":"arrived","robot":"{robot}","at":"home","time":2.0}}"#),
    );
    last_ack(&out, "arrived");
    let r = x
        .automaton()
        .spec()
        .robots
        .iter()
        .position(|r| r.name == robot)
        .unwrap();
    assert_eq!(x.state().robots()[r].phase, Phase::Repairing);
    let out = x.handle_line(
        &mut cell,
        &format!(r#"{{"type":"repaired","robot":"{robot}","time":3.0}}"#),
    );
    last_ack(&out, "repaired");
    if let Some(Outgoing::Command { id, .. }) = cmds.get(1) {
        let out = x.handle_line(
            &mut cell,
            &format!(r#"{{"type":"reject","id":{id},"reason":"no"}}"#),
        );
        last_ack(&out, "reject");
        let n = x.automaton().n_robots();
        assert!((0..n).all(|r| x.pending_command(r) != Some(*id)));
    }
    // bye closes the connection and keeps the state.
    let before = x.state().clone();
    let out = x.handle_line(&mut cell, r#"{"type":"bye"}"#);
    assert!(out.is_empty(), "{:?}", msgs(&out));
    assert!(cell.close);
    assert_eq!(x.state(), &before);
}

#[test]
fn bad_input_is_refused_and_changes_nothing() {
    let mut x = executor(Mode::Control, "greedy", 0);
    let mut cell = Session::default();
    let out = x.handle_line(&mut cell, HELLO);
    let Some(Outgoing::Command { robot, to, .. }) = msgs(&out)
        .into_iter()
        .find(|o| matches!(o, Outgoing::Command { .. }))
        .cloned()
    else {
        panic!()
    };
    x.take_journal();
    let ok = format!(r#"{{"type":"arrived","robot":"{robot}","at":"{to}","time":5.0}}"#);
    let out = x.handle_line(&mut cell, &ok);
    last_ack(&out, "arrived");
    x.take_journal();
    let spec = x.automaton().spec().clone();
    let idle = x
        .state()
        .robots()
        .iter()
        .position(|r| r.phase == Phase::Idle)
        .map(|r| spec.robots[r].name.clone());
    let other_task = spec
        .robots
        .iter()
        .find(|r| r.name == robot)
        .and_then(|r| {
            r.reach
                .iter()
                .map(|&t| spec.tasks[t].name.clone())
                .find(|t| *t != to)
        })
        .unwrap();
    let mut bad: Vec<(String, &str)> = vec![
        ("not json".into(), "not JSON"),
        ("{\"type\":".into(), "not JSON"),
        ("[1,2]".into(), "JSON object"),
        (r#"{"robot":"R00"}"#.into(), "needs a `type`"),
        (
            r#"{"type":"teleport","robot":"R00"}"#.into(),
            "unknown message type `teleport`",
        ),
        (
            r#"{"type":"arrived","robot":"R00","time":6}"#.into(),
            "`at`",
        ),
        (
            r#"{"type":"arrived","robot":"R99","at":"t0","time":6}"#.into(),
            "unknown robot `R99`",
        ),
        (
            format!(r#"{{"type":"arrived","robot":"{robot}","at":"t99","time":6}}"#),
            "unknown location `t99`",
        ),
        (
            format!(r#"{{"type":"done","robot":"{robot}","task":"{other_task}","time":6}}"#),
            "not working on",
        ),
        (
            format!(r#"{{"type":"done","robot":"{robot}","task":"{to}","time":4}}"#),
            "backwards",
        ),
        (
            format!(r#"{{"type":"done","robot":"{robot}","task":"{to}","time":-1}}"#),
            "non-negative",
        ),
        (
            format!(r#"{{"type":"repaired","robot":"{robot}","time":6}}"#),
            "not being repaired",
        ),
        (
            r#"{"type":"reject","id":999999}"#.into(),
            "no unanswered command 999999",
        ),
        (
            r#"{"type":"choose","action":"advance"}"#.into(),
            "the role `cell` may not send `choose` (only the operator may)",
        ),
    ];
    if let Some(i) = &idle {
        bad.push((
            format!(r#"{{"type":"arrived","robot":"{i}","at":"home","time":6}}"#),
            "no motion to end",
        ));
        bad.push((
            format!(r#"{{"type":"done","robot":"{i}","task":"{to}","time":6}}"#),
            "not working on",
        ));
        bad.push((
            format!(r#"{{"type":"interrupted","robot":"{i}","at":"{to}","time":6}}"#),
            "can be interrupted",
        ));
    }
    // A moving robot reported at another place than it was sent to.
    if let Some((r, rs)) = x
        .state()
        .robots()
        .iter()
        .enumerate()
        .find(|(_, r)| r.phase == Phase::Moving)
    {
        let name = spec.robots[r].name.clone();
        let wrong = spec.robots[r]
            .reach
            .iter()
            .map(|&t| spec.tasks[t].name.clone())
            .find(|t| {
                Some(t.as_str())
                    != rs
                        .tgt
                        .and_then(|l| spec.robots[r].task_at(l))
                        .map(|t| spec.tasks[t].name.as_str())
            })
            .unwrap();
        bad.push((
            format!(r#"{{"type":"arrived","robot":"{name}","at":"{wrong}","time":6}}"#),
            "is moving to",
        ));
    }
    for (line, why) in &bad {
        let before = x.state().clone();
        let out = x.handle_line(&mut cell, line);
        let msg = error_of(&out);
        assert!(msg.contains(why), "{line}: `{msg}` does not say `{why}`");
        let Outgoing::Error { input, .. } = out[0].msg() else {
            unreachable!()
        };
        assert_eq!(input, line);
        assert_eq!(x.state(), &before, "{line}");
        // Nothing applied is journaled; a refusal for want of a permission is.
        let j = x.take_journal();
        assert!(
            j.iter()
                .all(|r| r.to_line().contains(r#""dir":"op""#) && r.to_line().contains("refused")),
            "{line}: {j:?}"
        );
    }
    // An observer may not report events.
    let mut obs = Session::default();
    x.handle_line(
        &mut obs,
        r#"{"type":"hello","protocol":1,"role":"observer"}"#,
    );
    let done = format!(r#"{{"type":"done","robot":"{robot}","task":"{to}","time":6}}"#);
    assert!(
        error_of(&x.handle_line(&mut obs, &done))
            .contains("the role `observer` may not report events (only the cell may)")
    );
    // The refusal is journaled (who, and why), and nothing else is.
    let j = x.take_journal();
    assert_eq!(j.len(), 1, "{j:?}");
    assert!(
        j[0].to_line()
            .contains(r#""dir":"op","msg":{"type":"done","role":"observer""#),
        "{}",
        j[0].to_line()
    );
    last_ack(&x.handle_line(&mut cell, &done), "done");
}

#[test]
fn a_resumed_executor_is_the_one_that_crashed() {
    let mut x = executor(Mode::Control, "greedy", 3);
    let mut cell = Session::default();
    let mut text = Header::new(x.automaton().spec(), 3).to_line() + "\n";
    x.handle_line(&mut cell, HELLO);
    let mut snapshots = Vec::new(); // (journal length, state, cycles, next command)
    let mut t = 0.0;
    for step in 0..400u64 {
        for r in x.take_journal() {
            text += &(r.to_line() + "\n");
        }
        snapshots.push((text.len(), x.state().clone(), x.cycles(), x.now()));
        // Mostly ends of phases; now and then an interruption or a reject.
        let evs = if step % 11 == 5 {
            possible(&x, t)
        } else {
            ends(&x, t)
        };
        let e = evs[(step as usize * 7) % evs.len()].clone();
        let out = x.handle_line(&mut cell, &e.to_line());
        assert!(
            !matches!(out.last().map(Out::msg), Some(Outgoing::Error { .. })),
            "{:?}",
            msgs(&out)
        );
        t += 0.25;
    }
    assert!(x.cycles() >= 2, "{} cycles", x.cycles());
    let (aut, ev) = prepared();
    for &k in &[1usize, 57, 200, 399] {
        let (len, state, cycles, now) = &snapshots[k];
        // Cut off in the middle of the next line: the reader ignores the rest.
        let cut = (*len + 9).min(text.len());
        let j = journal::read(&text.as_bytes()[..cut]).unwrap();
        assert_eq!(j.valid_len, *len);
        let built = cellc::api::schedulers::build(
            "greedy",
            &aut,
            &ev,
            None,
            3,
            &cellc::api::progress::Silent,
        )
        .unwrap();
        let y = Executor::resume(
            aut.clone(),
            ev.clone(),
            built.sched,
            Config {
                mode: Mode::Control,
                seed: 3,
            },
            &j,
        )
        .unwrap();
        assert!(y.resumed());
        assert_eq!(y.cycles(), *cycles);
        assert_eq!(y.now(), *now);
        let strip = |s: &cell_runtime::model::automaton::State| {
            s.robots()
                .iter()
                .map(|r| (r.phase, r.loc, r.tgt))
                .collect::<Vec<_>>()
        };
        assert_eq!(strip(y.state()), strip(state), "after {k} events");
    }
    // Another cell's journal is refused.
    let mut other = x.automaton().spec().clone();
    other.tasks[3].after.push(0);
    let j = journal::read(text.as_bytes()).unwrap();
    assert!(
        j.check_cell(&other)
            .unwrap_err()
            .0
            .contains("another version of cell `underbody`")
    );
}

/// One step of the fuzz: a valid event (chosen among the possible ones) or some bad
/// input.
#[derive(Clone, Debug)]
enum Step {
    Valid(usize, u8),
    Garbage(String),
    UnknownRobot(usize),
    WrongPlace(usize, usize),
    Backwards(usize),
    IdleEvent(usize),
    RepeatLast,
}

fn step() -> impl Strategy<Value = Step> {
    prop_oneof![
        6 => (any::<usize>(), 0u8..4).prop_map(|(i, dt)| Step::Valid(i, dt)),
        1 => "\\PC{0,40}".prop_map(Step::Garbage),
        1 => any::<usize>().prop_map(Step::UnknownRobot),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Step::WrongPlace(a, b)),
        1 => any::<usize>().prop_map(Step::Backwards),
        1 => any::<usize>().prop_map(Step::IdleEvent),
        1 => Just(Step::RepeatLast),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, rng_seed: RngSeed::Fixed(23), ..ProptestConfig::default() })]

    #[test]
    fn fuzz_the_core(steps in prop::collection::vec(step(), 1..250), seed in 0u64..4) {
        let mut x = executor(Mode::Control, "greedy", seed);
        let spec = x.automaton().spec().clone();
        let mut mon = Monitor::new(&spec, u64::MAX);
        let mut cell = Session::default();
        x.handle_line(&mut cell, HELLO);
        let mut t = 0.0f64;
        let mut last = String::new();
        let mut unrepaired = vec![false; spec.robots.len()];
        let mut history: Vec<String> = Vec::new();
        for s in steps {
            let before = x.state().clone();
            let (line, valid) = match &s {
                Step::Valid(i, dt) => {
                    t += *dt as f64 * 0.3;
                    let evs = possible(&x, t);
                    if evs.is_empty() { continue; }
                    (evs[i % evs.len()].to_line(), true)
                }
                Step::Garbage(g) => (g.clone(), false),
                Step::UnknownRobot(i) => (format!(r#"{{"type":"repaired","robot":"X{i}","time":{t}}}"#), false),
                Step::WrongPlace(r, l) => {
                    let r = r % spec.robots.len();
                    let rs = x.state().robots()[r];
                    let locs: Vec<_> = std::iter::once(HOME).chain(1..=spec.robots[r].reach.len() as cell_runtime::model::spec::LocalLoc).collect();
                    let l = locs[l % locs.len()];
                    if rs.phase.is_busy() && (rs.tgt == Some(l) || (rs.phase == Phase::Returning && l == HOME)) { continue; }
                    let at = spec.robots[r].task_at(l).map_or("home".to_string(), |t| spec.tasks[t].name.clone());
                    (format!(r#"{{"type":"arrived","robot":"{}","at":"{at}","time":{t}}}"#, spec.robots[r].name), false)
                }
                Step::Backwards(i) => {
                    if x.now() == 0.0 { continue; }
                    let evs = possible(&x, x.now() / 2.0);
                    if evs.is_empty() { continue; }
                    (evs[i % evs.len()].to_line(), false)
                }
                Step::IdleEvent(r) => {
                    let r = r % spec.robots.len();
                    if x.state().robots()[r].phase != Phase::Idle { continue; }
                    (format!(r#"{{"type":"repaired","robot":"{}","time":{t}}}"#, spec.robots[r].name), false)
                }
                Step::RepeatLast => {
                    if last.is_empty() { continue; }
                    // An exact repeat of the event applied last: acknowledged, no change.
                    let out = x.handle_line(&mut cell, &last);
                    prop_assert!(matches!(msgs(&out)[..], [Outgoing::Ack { duplicate: true, .. }]), "{:?}", msgs(&out));
                    prop_assert_eq!(x.state(), &before);
                    continue;
                }
            };
            if !valid && parse(&line) == parse(&last) {
                continue; // an exact repeat of the last event is a duplicate, not bad input
            }
            let out = x.handle_line(&mut cell, &line);
            let refused = matches!(msgs(&out)[..], [Outgoing::Error { .. }]);
            if valid {
                prop_assert!(!refused, "{} refused: {:?}", line, msgs(&out));
                let cmds: Vec<String> = out.iter().filter(|o| matches!(o.msg(), Outgoing::Command { .. })).map(|o| o.msg().to_line()).collect();
                history.push(format!("{line} -> {cmds:?} -> {:?}", x.state().robots()));
                last = line;
            } else {
                prop_assert!(refused, "{} accepted: {:?}", line, msgs(&out));
                prop_assert_eq!(x.state(), &before, "{}", line);
            }
            prop_assert!(!cell.close);
            // The monitor watches model steps, one action at a time; the executor's
            // steps are coarser (an event and the commands it brings), so the monitor
            // checks every state reached (no conflicting current motions, no task
            // targeted twice), and the test itself checks the rules that span steps:
            // dependencies done before work, and a repair before any work.
            mon.begin(x.state());
            prop_assert_eq!(mon.count(), 0, "{:?} after {:?}", mon.violations(), &history[history.len().saturating_sub(6)..]);
            for (r, rs) in x.state().robots().iter().enumerate() {
                match rs.phase {
                    Phase::Broken => unrepaired[r] = true,
                    Phase::Repairing => unrepaired[r] = false,
                    Phase::Working => {
                        prop_assert!(!unrepaired[r], "robot {} works before its repair", r);
                        let t = spec.robots[r].task_at(rs.loc).unwrap();
                        for &d in &spec.tasks[t].after {
                            prop_assert!(x.state().is_done(d), "task {} works before {} is done", t, d);
                        }
                    }
                    Phase::Moving => prop_assert!(!unrepaired[r] || rs.tgt == Some(HOME), "robot {} moves to work before its repair", r),
                    Phase::Idle | Phase::Returning => {}
                }
            }
            for o in &out {
                if let Outgoing::Command { .. } = o.msg() {
                    prop_assert!(matches!(o, Out::Cell(_)));
                }
            }
        }
    }
}
