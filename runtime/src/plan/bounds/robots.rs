//! What the bounds read of each robot ([`RobotTab`]: shortest moves, work, repair,
//! whether arrivals may be interrupted) and when each robot of a state is next free
//! and where ([`release`], [`release_all`]): the start of every bound's relaxation.

use crate::model::automaton::{Automaton, Phase, State};
use crate::model::spec::RobotSpec;

/// "Unreachable" in move tables: far above any sum of real ticks.
pub(crate) const INF: u64 = u64::MAX / 8;

/// What the relaxations read of one robot, in ticks over its local locations (0 =
/// home, then its reach set).
pub(crate) struct RobotTab {
    /// Shortest move times (a chain of moves where that is quicker), row-major
    /// `L × L`, at most [`INF`].
    pub(crate) d: Vec<u64>,
    pub(crate) l: usize,
    /// Per local location: work ticks (0 at home).
    pub(crate) work: Vec<u64>,
    pub(crate) repair: u64,
    /// Arrivals may be interrupted.
    pub(crate) chancy: bool,
}

impl RobotTab {
    pub(crate) fn new(r: &RobotSpec) -> RobotTab {
        RobotTab {
            d: r.shortest_move_ticks().iter().map(|&x| x.min(INF)).collect(),
            l: r.locations(),
            work: std::iter::once(0).chain(r.work_ticks.iter().map(|&w| w as u64)).collect(),
            repair: r.repair_ticks as u64,
            chancy: r.interrupt > 0.0,
        }
    }
}

/// Every robot of `s` released ([`release`]): into `avail` when it is
/// next free (at most [`INF`]), into `end` where it then stands, and into `committed`
/// (sized to the cell's tasks) the tasks its current job finishes. Returns the least
/// cycle time this alone implies: every robot free and back home.
pub(crate) fn release_all(
    aut: &Automaton,
    s: &State,
    robots: &[RobotTab],
    avail: &mut Vec<u64>,
    end: &mut Vec<usize>,
    committed: &mut Vec<bool>,
) -> u64 {
    avail.clear();
    end.clear();
    committed.clear();
    committed.resize(aut.n_tasks(), false);
    let mut lo = 0u64;
    for (r, tb) in robots.iter().enumerate() {
        let (a, e, task) =
            release(aut, s, r, |l| tb.work[l], |l| tb.d[l * tb.l], tb.repair, tb.chancy);
        let a = a.min(INF);
        avail.push(a);
        end.push(e);
        if let Some(t) = task {
            committed[t] = true;
        }
        lo = lo.max(a + tb.d[e * tb.l]);
    }
    lo
}

/// When robot `r` of `s` is next free (ticks from now), the local location it then
/// stands at, and the task its current job finishes by then, if any; for both bounds
/// ([`super::routes::RouteBound::eval`], [`crate::plan::search::Bound::eval`]). `work` and `to_home` are
/// per local location; `chancy`: arrivals may be interrupted, so a robot moving to a
/// task counts as free on arrival with the task not committed (see
/// [`super::routes::RouteBound::eval`]).
pub(crate) fn release(
    aut: &Automaton,
    s: &State,
    r: usize,
    work: impl Fn(usize) -> u64,
    to_home: impl Fn(usize) -> u64,
    repair: u64,
    chancy: bool,
) -> (u64, usize, Option<usize>) {
    let rs = &s.robots()[r];
    let rt = rs.rt as u64;
    match rs.phase {
        Phase::Idle => (0, rs.loc as usize, None),
        Phase::Moving => {
            let tg = rs.tgt.unwrap_or(rs.loc) as usize;
            match aut.target_task(s, r) {
                Some(_) if chancy => (rt, tg, None),
                t => (rt + work(tg), tg, t),
            }
        }
        Phase::Working => (rt, rs.loc as usize, aut.task_at(s, r)),
        Phase::Broken => (to_home(rs.loc as usize) + repair, 0, None),
        Phase::Returning => (rt + repair, 0, None),
        Phase::Repairing => (rt, 0, None),
    }
}
