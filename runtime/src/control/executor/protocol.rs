//! The messages of the cell protocol, version 1 (`docs/PROTOCOL.md`), as types, and
//! their JSON Lines form. Parsing gives a message that names what is wrong with a line;
//! nothing here does I/O.

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// The protocol version this executor speaks.
pub const PROTOCOL: u64 = 1;

/// What the cell reports (and `reject`): the messages that change the executor's
/// state, and what the journal records as `in`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum Event {
    /// The commanded motion of `robot` ended at `at` (a task or `home`).
    Arrived { robot: String, at: String, time: f64 },
    /// `robot` arrived at task `at` and is interrupted instead of working (or was
    /// interrupted while working there).
    Interrupted { robot: String, at: String, time: f64 },
    /// Work on `task` finished; the robot stands at it, idle.
    Done { robot: String, task: String, time: f64 },
    /// The repair of `robot` finished; it is idle at home.
    Repaired { robot: String, time: f64 },
    /// The cell did not start command `id`. `time` is an addition of this project
    /// (optional; the cell's clock when it refused).
    Reject {
        id: u64,
        #[serde(default)]
        reason: String,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        time: Option<f64>,
    },
}

impl Event {
    /// The message type (`"arrived"`, …).
    pub fn kind(&self) -> &'static str {
        match self {
            Event::Arrived { .. } => "arrived",
            Event::Interrupted { .. } => "interrupted",
            Event::Done { .. } => "done",
            Event::Repaired { .. } => "repaired",
            Event::Reject { .. } => "reject",
        }
    }

    /// The robot it names (`None` for `reject`, which names a command).
    pub fn robot(&self) -> Option<&str> {
        match self {
            Event::Arrived { robot, .. }
            | Event::Interrupted { robot, .. }
            | Event::Done { robot, .. }
            | Event::Repaired { robot, .. } => Some(robot),
            Event::Reject { .. } => None,
        }
    }

    /// The cell's clock, in seconds (`reject` may leave it out).
    pub fn time(&self) -> Option<f64> {
        match self {
            Event::Arrived { time, .. }
            | Event::Interrupted { time, .. }
            | Event::Done { time, .. }
            | Event::Repaired { time, .. } => Some(*time),
            Event::Reject { time, .. } => *time,
        }
    }

    /// The JSON line of the event (without the newline).
    pub fn to_line(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// Who is on the other end of a connection.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// The running cell: it reports events and receives commands (one at a time).
    Cell,
    /// Someone who runs the cell: in advise mode `choose`, and `reload`, `pause`,
    /// `resume`, `stop`; sees what observers see. An addition of this project.
    Operator,
    /// Anyone else: it may query; it sees the commands and cycles.
    Observer,
}

impl Role {
    /// The role's word in a `hello` (`cell`, `operator`, `observer`).
    pub fn name(self) -> &'static str {
        match self {
            Role::Cell => "cell",
            Role::Operator => "operator",
            Role::Observer => "observer",
        }
    }

    /// The role named `word` in a `hello` or a token file.
    pub fn parse(word: &str) -> Option<Role> {
        match word {
            "cell" => Some(Role::Cell),
            "operator" => Some(Role::Operator),
            "observer" => Some(Role::Observer),
            _ => None,
        }
    }
}

/// What an operator asks of the run (`pause`, `resume`, `stop`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OperatorAction {
    /// Send no new command; motions under way finish.
    Pause,
    /// Decide again (after a pause or a stop).
    Resume,
    /// Finish the cycle under way, then send nothing more.
    StopAtCycleEnd,
}

impl OperatorAction {
    /// The message type that asks for it.
    pub fn name(self) -> &'static str {
        match self {
            OperatorAction::Pause => "pause",
            OperatorAction::Resume => "resume",
            OperatorAction::StopAtCycleEnd => "stop",
        }
    }
}

/// Whether the executor sends commands.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Run {
    /// Deciding as usual.
    #[default]
    Running,
    /// An operator paused: no new command; events are applied as they come.
    Paused,
    /// An operator asked to stop at the end of the cycle under way: deciding until
    /// then.
    Stopping,
    /// Stopped between two cycles: nothing is sent until `resume`.
    Stopped,
}

impl Run {
    /// `running`, `paused`, `stopping` or `stopped`.
    pub fn name(self) -> &'static str {
        match self {
            Run::Running => "running",
            Run::Paused => "paused",
            Run::Stopping => "stopping",
            Run::Stopped => "stopped",
        }
    }

    /// No command may be sent now.
    pub fn holds(self) -> bool {
        matches!(self, Run::Paused | Run::Stopped)
    }
}

/// A parsed message from a connection.
#[derive(Clone, Debug, PartialEq)]
pub enum Incoming {
    Hello {
        protocol: u64,
        /// `None`: the hello names no role (a cell, unless a token says otherwise).
        role: Option<Role>,
        cell: Option<String>,
    },
    Event(Event),
    /// `what` is `state` or `actions`.
    Query {
        what: String,
    },
    /// Advise mode: take this action (named as in `actions`, e.g. `assign(R01, t5)`).
    Choose {
        action: String,
    },
    /// `pause`, `resume` or `stop` (an operator's).
    Operator(OperatorAction),
    /// Something a transport answers itself (`reload`), passed on so that the core
    /// can refuse it to a connection without the permission.
    Reload,
    Bye,
    /// An addition of this project: a bridge (`cellc bridge`, holding the cell
    /// connection) says that one of its sides changed state. The executor relays it to
    /// the observers unchanged and acknowledges it; it changes nothing.
    Bridge(BridgeState),
}

/// A bridge's side and its state: `side` is `executor` or `controllers`, `state` is
/// `connected`, `unreachable` or `reconnected`, or `error` for an input the bridge
/// could not forward (logged and counted there, and the bridge goes on); `detail` says
/// more (an address, the input and why).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BridgeState {
    pub side: String,
    pub state: String,
    #[serde(default)]
    pub detail: String,
}

/// The messages the executor sends.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum Outgoing {
    /// The answer to a `hello`. `time`, `events` and `mode` are additions: the
    /// executor's clock (the latest event's time), the number of events it has
    /// applied in its life, and `control` or `advise`.
    Welcome {
        protocol: u64,
        cell: String,
        robots: Vec<String>,
        tasks: Vec<String>,
        cycle: u64,
        resumed: bool,
        #[serde(default)]
        time: f64,
        #[serde(default)]
        events: u64,
        #[serde(default)]
        mode: String,
        /// An addition: `running`, `paused`, `stopping` or `stopped` (operators'
        /// `pause`, `resume`, `stop`).
        #[serde(default = "running")]
        run: String,
    },
    /// Start the motion of `robot` from where it stands to `to` (a task or `home`).
    Command { id: u64, robot: String, to: String },
    /// Cycle number `cycle` (counted from 1) completed, taking `time_s` on the cell's
    /// clock.
    Cycle { cycle: u64, time_s: f64 },
    /// The input was not applied.
    Error { message: String, input: String },
    /// A message was applied (`duplicate`, an addition: it was an exact repeat of the
    /// event applied last and changed nothing).
    Ack {
        of: String,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        robot: Option<String>,
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        duplicate: bool,
    },
    /// The answer to `{"type":"query","what":"state"}`.
    State {
        cycle: u64,
        time: f64,
        mode: String,
        /// An addition: as in `welcome`.
        #[serde(default = "running")]
        run: String,
        robots: Vec<RobotReport>,
        done: Vec<String>,
    },
    /// An addition of this project (to the cell and the observers): the run changed,
    /// to `state` (`running`, `paused`, `stopping`, `stopped`), by an operator's
    /// `action` (`pause`, `resume`, `stop`; `cycle_end` when a stop took effect), as
    /// `by` (the role and connection).
    Run { state: String, action: String, by: String },
    /// The shield's allowed actions with the controller's evaluations.
    Actions { actions: Vec<ActionInfo> },
    /// An addition of this project (`cellc serve --learn`, sent to observers): the
    /// change detector found that `robot`'s interruption probability moved
    /// (`direction` `up` or `down`) from `before` to `after` (posterior means); the
    /// estimate restarts from the `since` arrivals after the estimated change point.
    /// `arrival` counts the robot's arrivals, the alarming one included; `time` is the
    /// cell's clock at it.
    Change {
        robot: String,
        parameter: String,
        direction: String,
        before: f64,
        after: f64,
        arrival: u64,
        since: u64,
        time: f64,
    },
    /// An addition of this project (sent to the cell and to observers): a reload of
    /// the cell file was accepted. `digest` names the file's text (every file of the
    /// cell, imports included; `cellc twin` checks that it reads the same), `structure`
    /// is the new cell's structure digest (the journal header's `cell_hash`), and
    /// `applies` says when the new cell decides: `now` (from the next command),
    /// `after_conflicts` (once no two current motions conflict under the new relation;
    /// meanwhile only commands both relations allow) or `next_cycle` (robots or tasks
    /// changed: at the next cycle boundary). `robots` and `tasks` are the new cell's.
    Reloaded {
        digest: String,
        structure: String,
        applies: String,
        robots: Vec<String>,
        tasks: Vec<String>,
    },
    /// An addition of this project (to the cell and to observers): the reload named by
    /// `digest` is in effect from here on: the commands after this line are the new
    /// cell's. `cycle` counts the cycles completed before it, `time` is the cell's
    /// clock. A structural change is in effect only between two cycles.
    Switched { digest: String, structure: String, cycle: u64, time: f64 },
    /// An addition of this project (to the observers): a bridge's state change, as the
    /// cell connection sent it ([`Incoming::Bridge`]).
    Bridge(BridgeState),
    /// An addition of this project (`cellc serve --learn` over TCP, to the observers,
    /// at most once a second at a cycle's end): every parameter the learner estimates
    /// against the cell's value, in the shape of `cellc learn --json`'s `parameters`
    /// (kind, robot, task or from/to, declared, estimate, low, high, count, flagged,
    /// p_value, significant, …). `cycle` counts the cycles completed, `time` is the
    /// cell's clock. Not journaled: it says what the journal's events already hold.
    Learned { cycle: u64, time: f64, parameters: serde_json::Value },
}

fn running() -> String {
    "running".into()
}

impl Outgoing {
    /// The JSON line of the message (without the newline).
    pub fn to_line(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// One robot in a `state` reply.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobotReport {
    pub robot: String,
    /// `idle`, `moving`, `working`, `broken`, `returning` or `repairing`.
    pub phase: String,
    /// The last location reached (a task or `home`).
    pub at: String,
    /// The target of the current job, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<String>,
    /// The unanswered command of a moving or returning robot.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub command: Option<u64>,
}

/// One allowed action in an `actions` message.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ActionInfo {
    /// `assign(R01, t5)`, `home(R01)`, `recover(R01)` or `advance` (wait for events).
    pub action: String,
    /// Admissible lower bound on the rest of the cycle after the action, seconds.
    pub lower_bound_s: f64,
    /// The greedy rollout's rest of the cycle after it (interruptions off), seconds;
    /// `null` when the rollout does not complete.
    pub rollout_s: Option<f64>,
}

fn field<'a>(
    obj: &'a serde_json::Map<String, Value>,
    kind: &str,
    name: &str,
) -> Result<&'a Value, String> {
    obj.get(name).ok_or_else(|| format!("`{kind}` needs the field `{name}`"))
}

fn text(obj: &serde_json::Map<String, Value>, kind: &str, name: &str) -> Result<String, String> {
    match field(obj, kind, name)? {
        Value::String(s) => Ok(s.clone()),
        other => Err(format!("`{kind}`: field `{name}` must be a string, not {other}")),
    }
}

/// Parse one line of the protocol. The error names what is wrong (not JSON, no type,
/// an unknown type, a missing or mistyped field).
pub fn parse(line: &str) -> Result<Incoming, String> {
    let line = line.trim_end_matches(['\n', '\r']);
    let v: Value = serde_json::from_str(line).map_err(|e| format!("not JSON: {e}"))?;
    let Value::Object(obj) = &v else {
        return Err("a message must be a JSON object".into());
    };
    let kind = match obj.get("type") {
        Some(Value::String(s)) => s.as_str(),
        Some(other) => return Err(format!("`type` must be a string, not {other}")),
        None => return Err("a message needs a `type`".into()),
    };
    match kind {
        "hello" => {
            let protocol = match field(obj, kind, "protocol")? {
                Value::Number(n) if n.as_u64().is_some() => n.as_u64().unwrap_or(0),
                other => {
                    return Err(format!(
                        "`hello`: `protocol` must be a version number, not {other}"
                    ));
                }
            };
            let role = match obj.get("role") {
                None | Some(Value::Null) => None,
                Some(Value::String(r)) if Role::parse(r).is_some() => Role::parse(r),
                Some(other) => {
                    return Err(format!(
                        "`hello`: `role` must be \"cell\", \"operator\" or \"observer\", not \
                         {other}"
                    ));
                }
            };
            let cell = match obj.get("cell") {
                None | Some(Value::Null) => None,
                Some(Value::String(c)) => Some(c.clone()),
                Some(other) => {
                    return Err(format!("`hello`: `cell` must be a string, not {other}"));
                }
            };
            Ok(Incoming::Hello { protocol, role, cell })
        }
        "arrived" | "interrupted" | "done" | "repaired" | "reject" => {
            let ev: Event =
                serde_json::from_value(v.clone()).map_err(|e| format!("`{kind}`: {e}"))?;
            Ok(Incoming::Event(ev))
        }
        "query" => {
            let what = text(obj, kind, "what")?;
            if what != "state" && what != "actions" {
                return Err(format!(
                    "`query`: `what` must be \"state\" or \"actions\", not \"{what}\""
                ));
            }
            Ok(Incoming::Query { what })
        }
        "choose" => Ok(Incoming::Choose { action: text(obj, kind, "action")? }),
        "bye" => Ok(Incoming::Bye),
        "pause" => Ok(Incoming::Operator(OperatorAction::Pause)),
        "resume" => Ok(Incoming::Operator(OperatorAction::Resume)),
        "stop" => match obj.get("at") {
            None | Some(Value::Null) => Ok(Incoming::Operator(OperatorAction::StopAtCycleEnd)),
            Some(Value::String(a)) if a == "cycle_end" => {
                Ok(Incoming::Operator(OperatorAction::StopAtCycleEnd))
            }
            Some(other) => Err(format!(
                "`stop`: `at` must be \"cycle_end\" (finish the cycle, then send nothing more), \
                 not {other}"
            )),
        },
        "reload" => Ok(Incoming::Reload),
        "bridge" => {
            let side = text(obj, kind, "side")?;
            let state = text(obj, kind, "state")?;
            if side != "executor" && side != "controllers" {
                return Err(format!(
                    "`bridge`: `side` must be \"executor\" or \"controllers\", not \"{side}\""
                ));
            }
            if !["connected", "unreachable", "reconnected", "error"].contains(&state.as_str()) {
                return Err(format!(
                    "`bridge`: `state` must be \"connected\", \"unreachable\", \"reconnected\" or \"error\", not \"{state}\""
                ));
            }
            let detail = match obj.get("detail") {
                None | Some(Value::Null) => String::new(),
                Some(Value::String(d)) => d.clone(),
                Some(other) => {
                    return Err(format!("`bridge`: `detail` must be a string, not {other}"));
                }
            };
            Ok(Incoming::Bridge(BridgeState { side, state, detail }))
        }
        other => Err(format!(
            "unknown message type `{other}` (the cell sends hello, arrived, interrupted, done, \
             repaired, reject, query, bridge, bye; an operator choose, reload, pause, resume, stop)"
        )),
    }
}
