//! Changing the cell on the fly: a new compiled cell (the transport compiled and
//! checked the file) replaces the executor's automaton without losing the state.
//!
//! - The same robots, tasks, reach sets and dependencies (equal
//!   [`CellSpec::structure_digest`]): only geometry and timings differ, so the state
//!   maps onto the new cell as it is. The new conflict relation applies from the next
//!   command on. If two current motions conflict under the new relation (they were
//!   free under the old one), the executor waits, says why, and until they no longer
//!   do sends only commands that both the old and the new shield allow: no command
//!   ever starts a motion in conflict under either relation, and the new relation
//!   takes over as soon as the current motions are free under it.
//! - Robots or tasks added or removed, reach sets or dependencies changed: the new cell
//!   takes effect at the next cycle boundary, where every robot is idle at home and no
//!   task is done (so a robot is only ever removed idle at home). The robots' names
//!   must be those of the running cell, in the same order, or a superset or subset of
//!   them at the end; otherwise the reload is refused.
//!
//! Until the switch, the old automaton and scheduler decide. A second reload replaces
//! a pending one.

use super::journal::Logged;
use super::pending::{PendingReload, ReloadWhen};
use super::protocol::Outgoing;
use super::{Executor, Watch};
use crate::model::automaton::{Automaton, Phase};
use crate::model::spec::{CellSpec, HOME, Motion};
use crate::sched::Evaluator;
use crate::sim::Scheduler;
use std::sync::Arc;

fn current_motions(x: &Executor) -> Vec<Motion> {
    x.state
        .robots()
        .iter()
        .enumerate()
        .map(|(r, rs)| Motion {
            robot: r,
            from: rs.loc,
            to: match rs.phase {
                Phase::Moving | Phase::Returning => rs.tgt.unwrap_or(rs.loc),
                _ => rs.loc,
            },
        })
        .collect()
}

/// The pairs of `motions` that conflict under `spec`'s relation, as words.
fn conflicts_under(spec: &CellSpec, motions: &[Motion], names: &CellSpec) -> Vec<String> {
    let loc = |m: Motion, l| match names.robots[m.robot].task_at(l) {
        Some(t) => names.tasks[t].name.clone(),
        None => "home".into(),
    };
    let word = |m: Motion| {
        let r = &names.robots[m.robot].name;
        if m.from == m.to {
            format!("{r} standing at {}", loc(m, m.from))
        } else {
            format!("{r} moving {} -> {}", loc(m, m.from), loc(m, m.to))
        }
    };
    let mut out = Vec::new();
    for (i, &a) in motions.iter().enumerate() {
        for &b in &motions[i + 1..] {
            if spec.conflicts.contains(a, b) {
                out.push(format!("{} and {}", word(a), word(b)));
            }
        }
    }
    out
}

impl Executor {
    /// Accept a new compiled cell (its automaton, evaluator and a scheduler built on
    /// it); `digest` names the file it came from. Refused, with the reason, when its
    /// robots do not map onto the running ones; the running cell is then unchanged.
    /// Accepted, it makes a `reloaded` message, and a `switched` one when the new cell
    /// is in effect at once ([`Executor::take_announced`]); both are journaled.
    pub fn reload(
        &mut self,
        aut: Arc<Automaton>,
        ev: Arc<Evaluator>,
        sched: Box<dyn Scheduler>,
        digest: &str,
    ) -> Result<ReloadWhen, String> {
        let old = self.aut.spec();
        let new = aut.spec();
        if new.name != old.name {
            return Err(format!("the new file holds cell `{}`, not `{}`", new.name, old.name));
        }
        let same = new.structure_digest() == old.structure_digest();
        if !same {
            let n = old.robots.len().min(new.robots.len());
            if let Some(i) = (0..n).find(|&i| old.robots[i].name != new.robots[i].name) {
                return Err(format!(
                    "robot {} is `{}` in the new file and `{}` in the running cell: robots may \
                     be added or removed at the end only, not renamed or reordered",
                    i + 1,
                    new.robots[i].name,
                    old.robots[i].name
                ));
            }
        }
        let reloaded = |applies: &str| Outgoing::Reloaded {
            digest: digest.to_string(),
            structure: new.structure_digest(),
            applies: applies.into(),
            robots: new.robots.iter().map(|r| r.name.clone()).collect(),
            tasks: new.tasks.iter().map(|t| t.name.clone()).collect(),
        };
        let when = if !same {
            ReloadWhen::NextCycle
        } else if conflicts_under(new, &current_motions(self), old).is_empty() {
            ReloadWhen::Now
        } else {
            ReloadWhen::AfterConflicts
        };
        let msg = reloaded(match when {
            ReloadWhen::Now => "now",
            ReloadWhen::AfterConflicts => "after_conflicts",
            ReloadWhen::NextCycle => "next_cycle",
        });
        self.log_record(Logged::Out(msg.clone()));
        self.announced.push(msg);
        self.pending_reload = Some(PendingReload {
            aut,
            ev,
            sched,
            at_cycle_end: !same,
            waiting: None,
            digest: digest.to_string(),
        });
        if !same {
            self.log.push(
                "reload: robots, tasks, reach sets or dependencies changed: the new cell takes \
                 effect at the next cycle boundary"
                    .into(),
            );
            return Ok(ReloadWhen::NextCycle);
        }
        if self.try_reload() { Ok(ReloadWhen::Now) } else { Ok(ReloadWhen::AfterConflicts) }
    }

    /// Keep in `allowed` the actions that the pending reload's shield allows too.
    pub(super) fn keep_allowed_by_reload(&mut self) {
        if let Some(p) = &self.pending_reload {
            let aut = p.aut.clone();
            let state = &self.state;
            self.allowed.retain(|&a| {
                a == crate::model::automaton::Action::Advance || aut.is_allowed(state, a)
            });
        }
    }

    /// Whether a reload waits for its moment.
    pub fn reload_pending(&self) -> bool {
        self.pending_reload.is_some()
    }

    /// Apply the pending reload if its moment has come. `false`: a geometry change
    /// still waits for current motions that conflict under the new relation; meanwhile
    /// only actions both shields allow may be commanded.
    pub(super) fn try_reload(&mut self) -> bool {
        let motions = current_motions(self);
        let Some(mut p) = self.pending_reload.take() else {
            return true;
        };
        if p.at_cycle_end {
            let n_tasks = self.aut.spec().tasks.len();
            let at_rest =
                self.state.robots().iter().all(|r| r.phase == Phase::Idle && r.loc == HOME)
                    && (0..n_tasks).all(|t| !self.state.is_done(t));
            if !at_rest {
                // The old cell runs its cycle to the end.
                self.pending_reload = Some(p);
                return true;
            }
        } else {
            let clash = conflicts_under(p.aut.spec(), &motions, self.aut.spec());
            if !clash.is_empty() {
                let why = format!(
                    "reload: waiting: under the new conflict relation {} conflict; until they \
                     no longer do, only commands that both relations allow",
                    clash.join(", ")
                );
                if p.waiting.as_ref() != Some(&why) {
                    self.log.push(why.clone());
                    p.waiting = Some(why);
                }
                self.pending_reload = Some(p);
                return false;
            }
        }
        let spec = p.aut.spec();
        let switched = Outgoing::Switched {
            digest: p.digest.clone(),
            structure: spec.structure_digest(),
            cycle: self.cycle,
            time: self.now,
        };
        self.log_record(Logged::Out(switched.clone()));
        self.announced.push(switched);
        if p.at_cycle_end {
            self.state = p.aut.initial();
            self.watch = vec![Watch::default(); p.aut.n_robots()];
            self.robot_ix =
                spec.robots.iter().enumerate().map(|(i, r)| (r.name.clone(), i)).collect();
            self.task_ix =
                spec.tasks.iter().enumerate().map(|(i, t)| (t.name.clone(), i)).collect();
        }
        self.log.push(format!(
            "reload: the new cell is in effect ({} robots, {} tasks{})",
            spec.robots.len(),
            spec.tasks.len(),
            if p.at_cycle_end {
                ", from this cycle"
            } else {
                "; the new conflicts apply from the next command"
            }
        ));
        self.aut = p.aut;
        self.ev = p.ev;
        self.sched = p.sched;
        self.allowed.clear();
        self.pushed = None;
        self.deadlock_reported = false;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::super::protocol::Outgoing;
    use super::super::tests::cell;
    use super::super::{Config, Mode, Out, Session};
    use super::*;
    use crate::model::automaton::tests::robot;
    use crate::model::spec::{Conflicts, TaskSpec};

    fn quiet(mut spec: CellSpec) -> CellSpec {
        for r in &mut spec.robots {
            r.interrupt = 0.0;
        }
        spec
    }

    fn parts(spec: &CellSpec) -> (Arc<Automaton>, Arc<Evaluator>, Box<dyn Scheduler>) {
        let aut = Arc::new(Automaton::new(spec).unwrap());
        let ev = Arc::new(Evaluator::new(&aut));
        let sched = Box::new(crate::sched::greedy::Greedy::new(ev.clone()));
        (aut, ev, sched)
    }

    /// A cell that answers every command at once: a motion to a task ends with
    /// `arrived` and then `done`, one to home with `arrived`. Events go one per line, in
    /// command order; `hook` runs before each event (to reload at a chosen moment).
    /// Returns the cycles completed and, after each event, the current motions.
    struct Fake {
        x: Executor,
        s: Session,
        queue: std::collections::VecDeque<(String, String)>,
        time: f64,
        cycles: u64,
        tasks_done: Vec<Vec<String>>,
    }

    impl Fake {
        fn new(spec: &CellSpec) -> Fake {
            let (aut, ev, sched) = parts(spec);
            let x = Executor::new(aut, ev, sched, Config { mode: Mode::Control, seed: 0 });
            let mut f = Fake {
                x,
                s: Session::default(),
                queue: Default::default(),
                time: 0.0,
                cycles: 0,
                tasks_done: vec![Vec::new()],
            };
            let out = f.x.handle_line(&mut f.s, r#"{"type":"hello","protocol":1,"role":"cell"}"#);
            f.take(&out);
            f
        }

        fn take(&mut self, out: &[Out]) {
            for o in out {
                match o.msg() {
                    Outgoing::Command { robot, to, .. } => {
                        self.queue.push_back((robot.clone(), to.clone()))
                    }
                    Outgoing::Cycle { .. } => {
                        self.cycles += 1;
                        self.tasks_done.push(Vec::new());
                    }
                    Outgoing::Error { message, input } => panic!("{message}: {input}"),
                    _ => {}
                }
            }
        }

        fn send(&mut self, line: String) {
            let out = self.x.handle_line(&mut self.s, &line);
            self.take(&out);
        }

        /// Answer the oldest command; `false` when there is none.
        fn step(&mut self) -> bool {
            let Some((robot, to)) = self.queue.pop_front() else { return false };
            self.time += 1.0;
            let t = self.time;
            self.send(format!(r#"{{"type":"arrived","robot":"{robot}","at":"{to}","time":{t}}}"#));
            if to != "home" {
                self.time += 1.0;
                let t = self.time;
                self.tasks_done.last_mut().unwrap().push(to.clone());
                self.send(format!(
                    r#"{{"type":"done","robot":"{robot}","task":"{to}","time":{t}}}"#
                ));
            }
            true
        }
    }

    /// The current motions conflict-free under `spec`'s relation.
    fn clean_under(x: &Executor, spec: &CellSpec) -> bool {
        conflicts_under(spec, &current_motions(x), spec).is_empty()
    }

    #[test]
    fn a_geometry_change_waits_for_conflicting_motions_and_then_applies() {
        // The running cell has no conflicts: both robots go out at once. The new
        // relation makes A's motions to t0 conflict with B's to t1.
        let mut free = quiet(cell());
        free.conflicts.clear();
        // The new relation: A's motions ending at t1 against B's ending at t0.
        let mut strict = quiet(cell());
        let ends = |r: usize, at: crate::model::spec::LocalLoc| {
            (0..3).map(move |from| Motion { robot: r, from, to: at })
        };
        strict.conflicts.clear();
        strict.add_conflicts(ends(0, 2).flat_map(|a| ends(1, 1).map(move |b| (a, b)))).unwrap();
        let mut f = Fake::new(&free);
        assert_eq!(f.queue.len(), 2, "both robots commanded at once");
        let (aut, ev, sched) = parts(&strict);
        let when = f.x.reload(aut, ev, sched, "d").unwrap();
        // Greedy sends A to t1 and B to t0: in conflict under the new relation.
        assert!(!clean_under(&f.x, &strict), "{:?}", f.queue);
        assert_eq!(when, ReloadWhen::AfterConflicts);
        assert!(f.x.take_log().iter().any(|l| l.contains("reload: waiting")));
        // From now on no command starts a motion in conflict under the new relation
        // with the current ones (the twin's check, on the executor's state).
        let mut guard = 0;
        while f.cycles < 3 {
            let before: Vec<Motion> = current_motions(&f.x);
            assert!(f.step(), "stalled after {} cycles: {:?}", f.cycles, f.x.take_log());
            let now = current_motions(&f.x);
            for m in &now {
                if m.from != m.to && !before.contains(m) {
                    let others: Vec<Motion> =
                        now.iter().copied().filter(|o| o.robot != m.robot).collect();
                    let mut pair = others.clone();
                    pair.push(*m);
                    assert!(
                        conflicts_under(&strict, &pair, &strict).len()
                            == conflicts_under(&strict, &others, &strict).len(),
                        "{m:?} started in conflict with {others:?}"
                    );
                }
            }
            guard += 1;
            assert!(guard < 200);
        }
        assert!(!f.x.reload_pending(), "applied");
        assert_eq!(f.x.automaton().spec().conflicts, strict.conflicts);
    }

    #[test]
    fn an_added_and_a_removed_task_take_effect_at_the_next_cycle() {
        let old = quiet(cell());
        let mut added = old.clone();
        added.tasks.push(TaskSpec { name: "t2".into(), after: vec![] });
        added.robots[0] = robot("A", vec![0, 1, 2], &[2, 3, 2], vec![4, 1, 2], 0.0, 3);
        // The same motion pairs (t2 is A's last location, so the others keep their
        // indices), in blocks sized for A's new reach set.
        added.conflicts = Conflicts::from_pairs(&added.robots, old.conflicts.pairs()).unwrap();
        let mut f = Fake::new(&old);
        f.step();
        let (aut, ev, sched) = parts(&added);
        assert_eq!(f.x.reload(aut, ev, sched, "d").unwrap(), ReloadWhen::NextCycle);
        while f.cycles < 3 {
            assert!(f.step(), "stalled: {:?}", f.x.take_log());
        }
        // The cycle under way ran on the old cell; the next ones do the new task once.
        let count = |c: &[String], t: &str| c.iter().filter(|x| *x == t).count();
        assert_eq!(count(&f.tasks_done[0], "t2"), 0);
        assert_eq!(count(&f.tasks_done[1], "t2"), 1, "{:?}", f.tasks_done);
        assert_eq!(count(&f.tasks_done[2], "t2"), 1);
        // And back: the task removed at the next cycle.
        let (aut, ev, sched) = parts(&old);
        f.step();
        assert_eq!(f.x.reload(aut, ev, sched, "d").unwrap(), ReloadWhen::NextCycle);
        let at = f.cycles;
        while f.cycles < at + 2 {
            assert!(f.step(), "stalled: {:?}", f.x.take_log());
        }
        assert_eq!(count(&f.tasks_done[at as usize + 1], "t2"), 0, "{:?}", f.tasks_done);
        assert_eq!(f.x.automaton().spec().tasks.len(), 2);
    }

    #[test]
    fn a_journal_across_reloads_resumes_on_the_new_cell() {
        let old = quiet(cell());
        let mut added = old.clone();
        added.tasks.push(TaskSpec { name: "t2".into(), after: vec![] });
        added.robots[0] = robot("A", vec![0, 1, 2], &[2, 3, 2], vec![4, 1, 2], 0.0, 3);
        added.conflicts = Conflicts::from_pairs(&added.robots, old.conflicts.pairs()).unwrap();
        // Then a change of geometry only: the new task's motions conflict with B's.
        let mut strict = added.clone();
        strict.conflicts = Conflicts::from_pairs(
            &strict.robots,
            (0..4).flat_map(|from| (0..3).map(move |b| (from, b))).map(|(from, b)| {
                (Motion { robot: 0, from, to: 3 }, Motion { robot: 1, from: b, to: b })
            }),
        )
        .unwrap();
        let mut f = Fake::new(&old);
        f.step();
        let (aut, ev, sched) = parts(&added);
        assert_eq!(f.x.reload(aut, ev, sched, "added").unwrap(), ReloadWhen::NextCycle);
        while f.cycles < 2 {
            assert!(f.step());
        }
        let (aut, ev, sched) = parts(&strict);
        f.x.reload(aut, ev, sched, "strict").unwrap();
        while f.cycles < 4 {
            assert!(f.step());
        }
        f.step();
        let records = f.x.take_journal();
        let switched: Vec<&str> = records
            .iter()
            .filter_map(|r| match &r.msg {
                Logged::Out(Outgoing::Switched { digest, .. }) => Some(digest.as_str()),
                _ => None,
            })
            .collect();
        assert_eq!(switched, ["added", "strict"]);
        let j = super::super::journal::Journal {
            header: super::super::journal::Header::new(&old, 0),
            records,
            cut_off: None,
            valid_len: 0,
        };
        let cfg = Config { mode: Mode::Control, seed: 0 };
        // The cell the journal began with is refused now, and says why.
        let (aut, ev, sched) = parts(&old);
        let e = Executor::resume(aut, ev, sched, cfg, &j).err().unwrap();
        assert!(e.0.contains("after the reload it records last"), "{e}");
        // The file as it is now resumes where the executor was.
        let (aut, ev, sched) = parts(&strict);
        let y = Executor::resume(aut, ev, sched, cfg, &j).unwrap();
        assert_eq!(y.cycles(), f.x.cycles());
        assert_eq!(y.now(), f.x.now());
        let words = |x: &Executor| {
            let robots: Vec<_> =
                x.state().robots().iter().map(|r| (r.phase, r.loc, r.tgt)).collect();
            let done: Vec<bool> = (0..3).map(|t| x.state().is_done(t)).collect();
            (robots, done, (0..2).map(|r| x.pending_command(r)).collect::<Vec<_>>())
        };
        assert_eq!(words(&y), words(&f.x));
    }

    #[test]
    fn a_cell_whose_robots_do_not_map_is_refused_and_nothing_changes() {
        let old = quiet(cell());
        let mut f = Fake::new(&old);
        f.step();
        let before = f.x.state().clone();
        let mut renamed = old.clone();
        renamed.robots[0].name = "Z".into();
        let (aut, ev, sched) = parts(&renamed);
        let e = f.x.reload(aut, ev, sched, "d").unwrap_err();
        assert!(e.contains("not renamed or reordered"), "{e}");
        let mut other = old.clone();
        other.name = "other".into();
        let (aut, ev, sched) = parts(&other);
        assert!(f.x.reload(aut, ev, sched, "d").unwrap_err().contains("cell `other`"));
        assert!(!f.x.reload_pending());
        assert_eq!(f.x.state(), &before);
        while f.cycles < 2 {
            assert!(f.step());
        }
    }
}
