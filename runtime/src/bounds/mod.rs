//! Lower bounds on the remaining cycle time beyond the per-task terms of
//! [`crate::search::Bound::eval`] and the route bound of [`crate::routes`]; each
//! module documents what it relaxes and why the result is admissible on every path,
//! interruptions included.
//!
//! * [`assign`]: a Lagrangian relaxation of sharing every remaining task out among
//!   the robots that reach it, each robot's load its work, a least move into (or out
//!   of) every task it does, its way home and its current job; pruned and searched
//!   over the cycle time as in the LP bound of unrelated parallel machines.
//! * [`tours`]: a Lagrangian relaxation over whole robot tours (each robot picks the
//!   set of remaining tasks it does, priced per task, its cost an exact tour from its
//!   Held–Karp table), over every remaining task where the route bound must drop
//!   some.
//! * [`partition`]: the exact optimum of the relaxation [`tours`] bounds from below,
//!   by counting the sharings that meet a cycle time (inclusion–exclusion, summed by
//!   eliminating tasks robot by robot), where the work allows.

pub mod assign;
pub mod partition;
pub mod tours;

use crate::automaton::{Automaton, State};
use crate::spec::RobotSpec;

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

/// Every robot of `s` released ([`crate::routes::release`]): into `avail` when it is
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
        let (a, e, task) = crate::routes::release(
            aut,
            s,
            r,
            |l| tb.work[l],
            |l| tb.d[l * tb.l],
            tb.repair,
            tb.chancy,
        );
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
