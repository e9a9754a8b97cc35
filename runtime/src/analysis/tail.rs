//! Bounds on what is left of a cycle that hold for **every** scheduler: how long the
//! rest of the cycle can take in expectation, how likely many more interruptions are,
//! and a proof that no state of the cell is a deadlock. [`super::levels`] values the
//! states it leaves unexplored with them.
//!
//! # Why a scheduler cannot make the cycle arbitrarily long
//! Time passes only on `advance`, which lasts until the first busy robot ends its
//! phase; so the cycle time is at most the sum of the lengths of the phases that end in
//! it. Every phase starts with an action: a move to a task starts with `assign` and ends
//! with an arrival; a success (the task is done) is followed by the work and by at most
//! one `home` before the robot's next arrival (a robot at home must be assigned to be
//! away again); an interruption is followed by the return home and the repair. Each
//! arrival is at an open task (an assigned task is nobody else's target), and a success
//! closes it, so from a state with `m` open tasks there are at most `m` successes, and
//! the interruptions before them are at most the failures before the `m`-th success of
//! independent trials that each fail with probability at most `q` (the largest
//! interruption probability): in expectation `m q / (1 - q)`. With the longest phase of
//! each kind, that bounds the expected rest of the cycle ([`TailBound::ticks_left`]) —
//! provided the cycle never stops in a deadlock, which [`deadlock_free`] proves for the
//! whole state space (reachable or not) where it can.

use crate::model::automaton::{Action, Automaton, Phase, RobotState, State};
use crate::model::spec::{HOME, LocalLoc, Motion};

/// The constants of the bound on the rest of a cycle, per cell.
#[derive(Clone, Debug)]
pub struct TailBound {
    /// Per task: the most one success at it can add (the move there, the work, the move
    /// home), over the robots that reach it.
    per_task: Vec<f64>,
    /// The most one interruption can add: a move to a task, the return home, the repair.
    per_interruption: f64,
    /// Per robot: the most its current job can still add beyond its ticks left (a
    /// return home and a repair, or a move home).
    per_robot: Vec<f64>,
    /// The largest interruption probability of a robot.
    q: f64,
}

impl TailBound {
    pub fn new(aut: &Automaton) -> TailBound {
        let spec = aut.spec();
        let mut per_task = vec![0.0f64; spec.tasks.len()];
        let (mut per_interruption, mut q) = (0.0f64, 0.0f64);
        let mut per_robot = Vec::with_capacity(spec.robots.len());
        for r in &spec.robots {
            let l = r.reach.len() + 1;
            let mv = |a: usize, b: usize| r.move_ticks[a * l + b] as f64;
            let to_home = (1..l).map(|a| mv(a, 0)).fold(0.0, f64::max);
            for (k, &t) in r.reach.iter().enumerate() {
                let into = (0..l).map(|a| mv(a, k + 1)).fold(0.0, f64::max);
                let cost = into + r.work_ticks[k] as f64 + mv(k + 1, 0);
                per_task[t] = per_task[t].max(cost);
                if r.interrupt > 0.0 {
                    per_interruption = per_interruption.max(into + to_home + r.repair_ticks as f64);
                }
            }
            per_robot.push(to_home + r.repair_ticks as f64);
            if !r.reach.is_empty() {
                q = q.max(r.interrupt);
            }
        }
        TailBound { per_task, per_interruption, per_robot, q }
    }

    /// The largest interruption probability (of a robot that reaches a task).
    pub fn q(&self) -> f64 {
        self.q
    }

    /// An upper bound on the expected ticks from `s` to the end of the cycle under any
    /// scheduler, if no deadlock is reachable (see the module documentation); infinite
    /// when a robot is interrupted on every arrival.
    pub fn ticks_left(&self, s: &State) -> f64 {
        if self.q >= 1.0 {
            return f64::INFINITY;
        }
        let mut open = 0usize;
        let mut ticks = 0.0;
        for (t, c) in self.per_task.iter().enumerate() {
            if !s.is_done(t) {
                open += 1;
                ticks += c;
            }
        }
        for (r, rs) in s.robots().iter().enumerate() {
            if rs.loc != HOME || rs.phase != Phase::Idle {
                ticks += rs.rt as f64 + self.per_robot[r];
            }
        }
        ticks + self.per_interruption * open as f64 * self.q / (1.0 - self.q)
    }

    /// An upper bound on the probability that a cycle has at least `k` interruptions
    /// from a state with `open` open tasks, under any scheduler: the tail of the
    /// negative binomial law of the failures before `open` successes, each trial failing
    /// with probability [`TailBound::q`] (a coupling: every arrival fails with
    /// probability at most `q`, independently of the past).
    pub fn interruptions_at_least(&self, open: usize, k: u32) -> f64 {
        let q = self.q;
        if k == 0 {
            return 1.0;
        }
        if q <= 0.0 || open == 0 {
            return 0.0;
        }
        if q >= 1.0 {
            return 1.0;
        }
        // P(N >= k) = sum_{j >= k} C(open + j - 1, j) q^j (1 - q)^open, summed from j = k
        // on (every term positive: no cancellation, unlike one minus the first k). The
        // ratio of term j + 1 to term j, (open + j) / (j + 1) q, falls with j towards q,
        // so once it is below 1 the rest is at most the next term over one minus it.
        let ratio = |j: f64| (open as f64 + j) / (j + 1.0) * q;
        let mut term = (1.0 - q).powi(open as i32);
        for j in 0..k {
            term *= ratio(j as f64);
        }
        let (mut sum, mut j) = (0.0f64, k as f64);
        loop {
            sum += term;
            term *= ratio(j);
            j += 1.0;
            let r = ratio(j);
            if r < 1.0 && (term <= 1e-18 * sum || j > k as f64 + 1e6) {
                sum += term / (1.0 - r);
                break;
            }
            if j > k as f64 + 1e7 {
                return 1.0;
            }
        }
        // A relative margin for the rounding of the products and sums.
        (sum * (1.0 + 1e-12)).min(1.0)
    }
}

/// What [`deadlock_free`] found.
#[derive(Clone, Debug, PartialEq)]
pub enum DeadlockProof {
    /// No state of the cell (reachable or not) is a deadlock.
    Proved,
    /// A state that may be a deadlock: every robot idle or broken, none allowed to
    /// move (the check does not ask whether it is reachable).
    Stuck(State),
    /// Too many configurations to check.
    TooMany,
}

/// Whether some state of `aut`, reachable or not, is a deadlock (see [`DeadlockProof`]).
///
/// A state where some robot is busy allows `advance`. So a deadlock has every robot idle
/// or broken; `home` and `recover` of a robot away from home ask the same thing (its way
/// home is clear of the others' current motions, here where they stand) and nothing of
/// the done set. With every robot at home, some open task has all its `after` tasks done
/// (the dependencies are acyclic), and whether a robot may be assigned to it does not
/// depend on the other tasks. So it is enough that (1) every task can be assigned to
/// some robot while all stand at home, and (2) in every placement of the robots with
/// some away from home, one of those away can go home. For (2) only the locations from
/// which a robot's way home is ever blocked need placing (a robot elsewhere can always
/// go home), which keeps the enumeration small; past `max_configs` placements the
/// answer is [`DeadlockProof::TooMany`]. A placement no run can reach is skipped: two
/// robots where every motion of one ending at its place conflicts with every motion of
/// the other ending at its own (two arms at one weld point, say).
pub fn deadlock_free(aut: &Automaton, max_configs: u64) -> DeadlockProof {
    let n = aut.n_robots();
    let spec = aut.spec();
    let idle_at = |loc: LocalLoc| RobotState { loc, tgt: None, phase: Phase::Idle, rt: 0 };
    let home_state = || {
        let mut s = aut.initial();
        for r in 0..n {
            s.set_robot(r, idle_at(HOME));
        }
        s
    };
    // (1) Every task assignable from the all-home state with only it open.
    for t in 0..aut.n_tasks() {
        let mut s = home_state();
        for u in 0..aut.n_tasks() {
            s.set_done(u, u != t);
        }
        let ok = (0..n).any(|r| aut.allows(&s, Action::Assign { robot: r as u32, task: t as u32 }));
        if !ok {
            return DeadlockProof::Stuck(s);
        }
    }
    // (2) The locations from which each robot's way home can be blocked (by one other
    // robot placed anywhere, the rest at home: conflicts are between pairs of motions).
    let locs = |r: usize| (0..=spec.robots[r].reach.len()).map(|l| l as LocalLoc);
    let mut blockable: Vec<Vec<LocalLoc>> = vec![vec![HOME]; n];
    for (r, places) in blockable.iter_mut().enumerate() {
        for a in locs(r).skip(1) {
            let blocked = (0..n).filter(|&o| o != r).any(|o| {
                locs(o).any(|b| {
                    let mut s = home_state();
                    s.set_robot(r, idle_at(a));
                    s.set_robot(o, idle_at(b));
                    !aut.allows(&s, Action::Home { robot: r as u32 })
                })
            });
            if blocked {
                places.push(a);
            }
        }
    }
    let configs = blockable.iter().fold(1u64, |acc, v| acc.saturating_mul(v.len() as u64));
    if configs > max_configs {
        return DeadlockProof::TooMany;
    }
    // Two robots never stand where every motion of one ending there conflicts with
    // every motion of the other ending at its place: whichever started its last move
    // later was refused it (the other stood or moved there then), or the other's was.
    let exclusive = |r: usize, a: LocalLoc, o: usize, b: LocalLoc| {
        locs(r).all(|x| {
            locs(o).all(|y| {
                spec.conflicts.contains(
                    Motion { robot: r, from: x, to: a },
                    Motion { robot: o, from: y, to: b },
                )
            })
        })
    };
    // Every placement over the blockable locations, as a mixed-radix counter.
    let mut digit = vec![0usize; n];
    let mut s = home_state();
    loop {
        let at = |r: usize| blockable[r][digit[r]];
        let away: Vec<usize> = (0..n).filter(|&r| at(r) != HOME).collect();
        let possible = || {
            away.iter().all(|&r| (0..n).filter(|&o| o != r).all(|o| !exclusive(r, at(r), o, at(o))))
        };
        if !away.is_empty() && possible() {
            for r in 0..n {
                s.set_robot(r, idle_at(blockable[r][digit[r]]));
            }
            if !away.iter().any(|&r| aut.allows(&s, Action::Home { robot: r as u32 })) {
                return DeadlockProof::Stuck(s);
            }
        }
        let mut r = 0;
        loop {
            if r == n {
                return DeadlockProof::Proved;
            }
            digit[r] += 1;
            if digit[r] < blockable[r].len() {
                break;
            }
            digit[r] = 0;
            r += 1;
        }
    }
}

/// Whether no state of `aut` reachable under any scheduler has a collision (two
/// current motions that conflict). The shield refuses every new motion that conflicts
/// with another's current one, so a collision could only arise when a motion ends: a
/// robot arriving at `l` (or reaching home) then stands at `l`. It is enough that the
/// robots start apart (all standing at home) and that the conflicts are closed under
/// that change: whenever standing at `l` conflicts with a motion of another robot, so
/// does every motion of the robot that ends at `l` (as swept volumes and the declared
/// conflicts, which take every motion ending at a task, are). Then, by induction over
/// the steps, no two current motions ever conflict.
pub fn collision_free(aut: &Automaton) -> bool {
    let spec = aut.spec();
    let n = spec.robots.len();
    let standing = |robot: usize, l: LocalLoc| Motion { robot, from: l, to: l };
    let apart = (0..n).all(|r| {
        (r + 1..n).all(|o| !spec.conflicts.contains(standing(r, HOME), standing(o, HOME)))
    });
    let locs = |r: usize| (0..=spec.robots[r].reach.len()).map(|l| l as LocalLoc);
    let closed = spec.conflicts.pairs().all(|(a, b)| {
        let ends = |m: Motion, other: Motion| {
            m.from != m.to
                || locs(m.robot).all(|x| {
                    spec.conflicts.contains(Motion { robot: m.robot, from: x, to: m.to }, other)
                })
        };
        ends(a, b) && ends(b, a)
    });
    apart && closed
}

/// What holds in every reachable state under every scheduler, proved for the whole
/// cell: the values of the properties these decide do not depend on any exploration.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Facts {
    /// No state deadlocks ([`deadlock_free`]).
    pub deadlock_free: bool,
    /// The cycle completes with probability 1 under every scheduler: no deadlock, and
    /// no robot interrupted on every arrival (a path that never completes needs
    /// infinitely many interruptions, see the module documentation).
    pub completes: bool,
    /// No reachable state has a collision ([`collision_free`]).
    pub collision_free: bool,
}

impl Facts {
    /// The facts of `aut`, checking at most `max_configs` placements for deadlocks.
    pub fn of(aut: &Automaton, max_configs: u64) -> Facts {
        let deadlock_free = deadlock_free(aut, max_configs) == DeadlockProof::Proved;
        Facts {
            deadlock_free,
            completes: deadlock_free && TailBound::new(aut).q() < 1.0,
            collision_free: collision_free(aut),
        }
    }

    /// The probability of `f` from any reachable state under any scheduler, where these
    /// facts decide it: `F cycle_completed`, `G F` and `F G cycle_completed` (1 when the
    /// cycle surely completes), `G !collision` and `G !deadlock` (1), and reaching a
    /// collision or a deadlock (0).
    pub fn decide(&self, f: &crate::sim::props::PathFormula) -> Option<f64> {
        use crate::sim::props::{PathFormula as P, StateExpr as S};
        let never = |e: &S| match e {
            S::Collision => self.collision_free,
            S::Deadlock => self.deadlock_free,
            S::False => true,
            _ => false,
        };
        match f {
            P::Until { left: S::True, right: S::CycleCompleted, bound: None }
            | P::GloballyEventually(S::CycleCompleted)
            | P::EventuallyGlobally(S::CycleCompleted)
                if self.completes =>
            {
                Some(1.0)
            }
            P::Until { right, .. } if never(right) => Some(0.0),
            P::Globally { expr: S::Not(e), .. } if never(e) => Some(1.0),
            _ => None,
        }
    }
}
