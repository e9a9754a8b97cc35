//! The executor's decisions and reports: commands from the scheduler's choices
//! (control mode), the allowed actions pushed and `choose` taken (advise mode), why an
//! action is refused, and the `state` and `actions` reports.

use super::journal::Logged;
use super::protocol::{ActionInfo, Outgoing, RobotReport};
use super::{Executor, Mode, Out, Watch, phase_word};
use crate::model::automaton::{Action, Phase};
use crate::model::spec::HOME;

impl Executor {
    /// Apply a scheduler action as command `id`.
    pub(super) fn start(&mut self, a: Action, id: u64) -> Option<Outgoing> {
        let r = match a {
            Action::Assign { robot, .. } | Action::Home { robot } | Action::Recover { robot } => {
                robot as usize
            }
            Action::Advance => return None,
        };
        if !self.aut.apply(&mut self.state, a) {
            return None;
        }
        self.watch[r] = Watch { since: self.now, cmd: Some(id) };
        let rs = self.state.robots()[r];
        Some(Outgoing::Command {
            id,
            robot: self.aut.spec().robots[r].name.clone(),
            to: self.loc_name(r, rs.tgt.unwrap_or(HOME)),
        })
    }

    /// Send command for action `a` (allowed by the shield).
    pub(super) fn command(&mut self, a: Action, out: &mut Vec<Out>) {
        let id = self.next_id;
        if let Some(c) = self.start(a, id) {
            self.next_id += 1;
            self.log_record(Logged::Out(c.clone()));
            out.push(Out::Cell(c));
        }
    }

    /// Decide in the current state: control mode commands the scheduler's choices
    /// until it waits; advise mode pushes the allowed actions when they changed.
    pub(super) fn decide(&mut self, out: &mut Vec<Out>) {
        self.undecided = false;
        if self.run.holds() {
            // Paused or stopped by an operator: nothing new starts (`operator.rs`).
            return;
        }
        self.try_reload();
        out.extend(self.take_announced().into_iter().map(Out::Cell));
        if self.cfg.mode == Mode::Advise {
            self.push_actions(out);
            return;
        }
        // Each command makes a waiting robot busy: at most one per robot.
        for _ in 0..=self.watch.len() {
            // A reload that waits for current motions in conflict under its relation:
            // meanwhile only actions both relations allow (`reload.rs`).
            let waiting = !self.try_reload();
            out.extend(self.take_announced().into_iter().map(Out::Cell));
            self.estimate_ticks();
            self.aut.allowed(&self.state, &mut self.allowed);
            if waiting {
                self.keep_allowed_by_reload();
            }
            if self.allowed.is_empty() {
                if !self.aut.cycle_completed(&self.state) && !self.deadlock_reported {
                    self.deadlock_reported = true;
                    self.log.push(
                        "deadlock: no action is allowed and the cycle is not complete".into(),
                    );
                }
                return;
            }
            let i = if self.allowed.len() == 1 {
                0
            } else {
                self.sched.choose(&self.state, &self.allowed, &mut self.rng)
            };
            match self.allowed.get(i).copied() {
                Some(Action::Advance) | None => return,
                Some(a) => self.command(a, out),
            }
        }
    }

    pub(super) fn push_actions(&mut self, out: &mut Vec<Out>) {
        self.estimate_ticks();
        self.aut.allowed(&self.state, &mut self.allowed);
        if self.pushed.as_ref() != Some(&self.allowed) {
            self.pushed = Some(self.allowed.clone());
            out.push(Out::Observers(self.actions_report()));
        }
    }

    pub(super) fn choose(&mut self, name: &str, out: &mut Vec<Out>) -> Result<(), String> {
        if self.cfg.mode != Mode::Advise {
            return Err("`choose` is for an executor in advise mode (`--mode advise`)".into());
        }
        let want: String = name.chars().filter(|c| !c.is_whitespace()).collect();
        let norm = |a: Action| -> String {
            self.aut.action_name(a).chars().filter(|c| !c.is_whitespace()).collect()
        };
        let Some(a) = (0..self.aut.n_action_ids())
            .filter_map(|id| self.aut.action_of(id))
            .find(|&a| norm(a) == want)
        else {
            return Err(format!(
                "unknown action `{name}` (actions are named assign(ROBOT, TASK), home(ROBOT), \
                 recover(ROBOT) or advance)"
            ));
        };
        self.estimate_ticks();
        if !self.aut.is_allowed(&self.state, a) {
            return Err(format!(
                "`{}` is not allowed by the shield in the current state ({})",
                self.aut.action_name(a),
                self.why_not(a)
            ));
        }
        if a != Action::Advance {
            self.command(a, out);
        }
        self.push_actions(out);
        out.push(Out::Reply(Outgoing::Ack { of: "choose".into(), robot: None, duplicate: false }));
        Ok(())
    }

    /// Why the shield refuses `a` (a best effort, in words).
    pub(super) fn why_not(&self, a: Action) -> String {
        let (r, task) = match a {
            Action::Assign { robot, task } => (robot as usize, Some(task as usize)),
            Action::Home { robot } | Action::Recover { robot } => (robot as usize, None),
            Action::Advance => return "no robot is busy".into(),
        };
        let rs = self.state.robots()[r];
        match (a, rs.phase) {
            (Action::Recover { .. }, p) if p != Phase::Broken => self.describe(r) + ", not broken",
            (Action::Assign { .. } | Action::Home { .. }, p) if p != Phase::Idle => {
                self.describe(r) + ", not idle"
            }
            _ => {
                let spec = self.aut.spec();
                if let Some(t) = task {
                    if self.state.is_done(t) {
                        return format!("task `{}` is done", spec.tasks[t].name);
                    }
                    if let Some(&d) = spec.tasks[t].after.iter().find(|&&d| !self.state.is_done(d))
                    {
                        return format!(
                            "task `{}` waits for `{}`",
                            spec.tasks[t].name, spec.tasks[d].name
                        );
                    }
                    if let Some(o) = (0..spec.robots.len()).find(|&o| {
                        o != r
                            && self.aut.target_task(&self.state, o) == Some(t)
                            && matches!(
                                self.state.robots()[o].phase,
                                Phase::Moving | Phase::Working
                            )
                    }) {
                        return format!(
                            "robot `{}` has task `{}`",
                            spec.robots[o].name, spec.tasks[t].name
                        );
                    }
                }
                "the motion conflicts with another robot's current motion".into()
            }
        }
    }

    pub(super) fn state_report(&self) -> Outgoing {
        let spec = self.aut.spec();
        let robots = (0..spec.robots.len())
            .map(|r| {
                let rs = self.state.robots()[r];
                RobotReport {
                    robot: spec.robots[r].name.clone(),
                    phase: phase_word(rs.phase).into(),
                    at: self.loc_name(r, rs.loc),
                    target: rs.tgt.map(|l| self.loc_name(r, l)),
                    command: self.watch[r].cmd,
                }
            })
            .collect();
        Outgoing::State {
            cycle: self.cycle,
            time: self.now,
            mode: self.cfg.mode.name().into(),
            run: self.run.name().into(),
            robots,
            done: (0..spec.tasks.len())
                .filter(|&t| self.state.is_done(t))
                .map(|t| spec.tasks[t].name.clone())
                .collect(),
        }
    }

    pub(super) fn actions_report(&mut self) -> Outgoing {
        self.estimate_ticks();
        self.aut.allowed(&self.state, &mut self.allowed);
        let tick = self.aut.tick_s();
        let evals = self.ev.evaluate(&self.state, &self.allowed);
        Outgoing::Actions {
            actions: evals
                .iter()
                .map(|e| ActionInfo {
                    action: self.aut.action_name(e.action),
                    lower_bound_s: e.lower_bound as f64 * tick,
                    rollout_s: e.rollout.map(|x| x as f64 * tick),
                })
                .collect(),
        }
    }
}
