//! Who may do what (the hello and the roles' permissions), and the operators' hold on the run: the permissions of the three
//! roles (the cell reports events; an operator chooses, reloads, pauses, resumes and
//! stops; everyone may query and watch), `pause` (no new command; motions under way
//! finish), `resume`, and `stop` at the end of the cycle under way. Every operator
//! action and every refusal for want of a permission is journaled (`"dir":"op"`) with
//! the connection and its role, so a restart resumes in the run state it had.

use super::journal::{Logged, OpRecord};
use super::protocol::{OperatorAction, Outgoing, PROTOCOL, Role, Run};
use super::{Executor, Mode, Out, Session};
use crate::model::spec::HOME;

/// The role that may send a message of type `kind` (`None`: every role).
pub fn needs(kind: &str) -> Option<Role> {
    match kind {
        "arrived" | "interrupted" | "done" | "repaired" | "reject" | "bridge" => Some(Role::Cell),
        "choose" | "reload" | "pause" | "resume" | "stop" => Some(Role::Operator),
        _ => None,
    }
}

fn by(session: &Session) -> String {
    if session.peer.is_empty() { "the connection".into() } else { session.peer.clone() }
}

impl Executor {
    /// A `hello`: the protocol and the cell checked, the role taken (one cell at a
    /// time), the `welcome`, and to a cell the commands still unanswered.
    pub(super) fn hello(
        &mut self,
        session: &mut Session,
        protocol: u64,
        role: Option<Role>,
        cell: Option<String>,
        out: &mut Vec<Out>,
    ) -> Result<(), String> {
        let role = role.unwrap_or(Role::Cell);
        let name = &self.aut.spec().name;
        if protocol != PROTOCOL {
            session.close = true;
            return Err(format!(
                "protocol {protocol} is not supported (this executor speaks protocol {PROTOCOL})"
            ));
        }
        if let Some(c) = cell.filter(|c| c != name) {
            session.close = true;
            return Err(format!("this executor runs cell `{name}`, not `{c}`"));
        }
        if session.role.is_some() {
            return Err("hello was already received on this connection".into());
        }
        if role == Role::Cell && session.other_cell {
            session.close = true;
            return Err(
                "another cell is connected (one cell connection at a time; others may join \
                 with \"role\":\"observer\")"
                    .into(),
            );
        }
        session.role = Some(role);
        let spec = self.aut.spec();
        out.push(Out::Reply(Outgoing::Welcome {
            protocol: PROTOCOL,
            cell: spec.name.clone(),
            robots: spec.robots.iter().map(|r| r.name.clone()).collect(),
            tasks: spec.tasks.iter().map(|t| t.name.clone()).collect(),
            cycle: self.cycle,
            resumed: self.resumed,
            time: self.now,
            events: self.events,
            mode: self.cfg.mode.name().into(),
            run: self.run.name().into(),
        }));
        match role {
            Role::Cell => {
                // Commands sent and not yet answered, with their ids, in id order.
                let mut pending: Vec<(u64, usize)> = (0..self.watch.len())
                    .filter_map(|r| self.watch[r].cmd.map(|id| (id, r)))
                    .collect();
                pending.sort_unstable();
                for (id, r) in pending {
                    let rs = self.state.robots()[r];
                    let to = self.loc_name(r, rs.tgt.unwrap_or(HOME));
                    let robot = self.aut.spec().robots[r].name.clone();
                    out.push(Out::Reply(Outgoing::Command { id, robot, to }));
                }
                self.undecided = true;
                self.decide(out);
            }
            Role::Operator | Role::Observer => {
                if self.cfg.mode == Mode::Advise {
                    out.push(Out::Reply(self.actions_report()));
                }
            }
        }
        out.push(Out::Reply(Outgoing::Ack { of: "hello".into(), robot: None, duplicate: false }));
        Ok(())
    }

    /// The run state (operators' `pause`, `resume`, `stop`).
    pub fn run_state(&self) -> Run {
        self.run
    }

    /// May `session` send a message of type `kind`? A refusal names the role and the
    /// permission, and is journaled.
    pub fn permit(&mut self, session: &Session, kind: &str) -> Result<(), String> {
        let Some(need) = needs(kind) else {
            return Ok(());
        };
        let role = session.role.map_or("none", Role::name);
        if session.role == Some(need) {
            return Ok(());
        }
        let what = match (need, kind) {
            (Role::Cell, "bridge") => "report a bridge's state".to_string(),
            (Role::Cell, _) => "report events".to_string(),
            _ => format!("send `{kind}`"),
        };
        let why = format!(
            "permission denied: the role `{role}` may not {what} (only the {} may)",
            need.name()
        );
        self.journal_refusal(session, kind, &why);
        Err(why)
    }

    /// Journal a request the transport or the core refused (a hello without a valid
    /// token, a message without the permission). Nothing else changes.
    pub fn journal_refusal(&mut self, session: &Session, kind: &str, why: &str) {
        self.log_record(Logged::Op(OpRecord {
            kind: kind.into(),
            role: session.role.map_or("none", Role::name).into(),
            by: by(session),
            refused: Some(why.into()),
        }));
    }

    /// Journal an operator's request that was applied (`reload` is answered by the
    /// transport, which journals it here).
    pub fn journal_op(&mut self, session: &Session, kind: &str) {
        self.log_record(Logged::Op(OpRecord {
            kind: kind.into(),
            role: session.role.map_or("none", Role::name).into(),
            by: by(session),
            refused: None,
        }));
    }

    /// `pause`, `resume` or `stop` from an operator: applied, journaled, acknowledged,
    /// and announced to the cell and the observers (`run`). A resume decides at once.
    pub(super) fn operator(
        &mut self,
        session: &Session,
        action: OperatorAction,
        out: &mut Vec<Out>,
    ) -> Result<(), String> {
        self.permit(session, action.name())?;
        let next = match action {
            OperatorAction::Pause => Run::Paused,
            OperatorAction::Resume => Run::Running,
            OperatorAction::StopAtCycleEnd if self.at_cycle_start() => Run::Stopped,
            OperatorAction::StopAtCycleEnd if self.run == Run::Stopped => Run::Stopped,
            OperatorAction::StopAtCycleEnd => Run::Stopping,
        };
        self.journal_op(session, action.name());
        self.run = next;
        let msg = Outgoing::Run {
            state: next.name().into(),
            action: action.name().into(),
            by: format!("{} {}", session.role.map_or("none", Role::name), by(session)),
        };
        self.log_record(Logged::Out(msg.clone()));
        out.push(Out::Cell(msg));
        if next == Run::Running {
            self.decide(out);
        }
        out.push(Out::Reply(Outgoing::Ack {
            of: action.name().into(),
            robot: None,
            duplicate: false,
        }));
        Ok(())
    }

    /// A cycle just completed: a stop under way takes effect, announced (`run`) and
    /// journaled. The announcement is returned for the cell and the observers.
    pub(super) fn cycle_ended(&mut self) -> Option<Outgoing> {
        if self.run != Run::Stopping {
            return None;
        }
        self.run = Run::Stopped;
        let msg = Outgoing::Run {
            state: Run::Stopped.name().into(),
            action: "cycle_end".into(),
            by: "the end of the cycle".into(),
        };
        self.log_record(Logged::Out(msg.clone()));
        Some(msg)
    }

    /// Replay an operator's journaled action (at a restart from the journal).
    pub(super) fn replay_op(&mut self, rec: &OpRecord) {
        if rec.refused.is_some() {
            return;
        }
        self.run = match rec.kind.as_str() {
            "pause" => Run::Paused,
            "resume" => Run::Running,
            "stop" if self.at_cycle_start() || self.run == Run::Stopped => Run::Stopped,
            "stop" => Run::Stopping,
            _ => self.run,
        };
    }

    /// Every robot idle at home and no task done: between two cycles.
    fn at_cycle_start(&self) -> bool {
        let mut fresh = self.state.clone();
        self.aut.reset(&mut fresh);
        fresh == self.state
    }
}
