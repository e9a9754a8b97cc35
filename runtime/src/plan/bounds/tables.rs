//! Per robot, its tour table: by Held–Karp over the subsets of its reach set, the
//! least time from each location through a subset of its tasks (working at each) and
//! home (`RobotTours`); built once per automaton where reach sets are small enough
//! (`tour_tables`) and shared by the route bound ([`super::routes`]), the tour
//! relaxation ([`super::tours`]) and the partition bound ([`super::partition`]).

use crate::model::automaton::Automaton;
use crate::model::spec::RobotSpec;
use std::sync::Arc;

/// Largest reach set for which tours are tabulated (the table has `(k + 1) · 2^k`
/// entries of 4 bytes: 4.25 MiB per robot at 16).
pub const MAX_REACH: usize = 16;

/// "Unreachable" in the tour tables: far above any sum of real ticks.
pub(crate) const INF: u32 = u32::MAX / 4;

/// The least `f(i)` over the set bits `i` of `mask` (`INF` for none).
fn min_over_bits(mask: usize, f: impl Fn(usize) -> u32) -> u32 {
    let mut best = INF;
    let mut b = mask;
    while b != 0 {
        best = best.min(f(b.trailing_zeros() as usize));
        b &= b - 1;
    }
    best
}

/// One robot's tour table (also used by [`super::tours`]).
pub(crate) struct RobotTours {
    /// `tour[e << k | mask]`: from local location `e` through the local tasks of
    /// `mask` (bit `i` = `reach[i]`) and home.
    pub(crate) tour: Vec<u32>,
    pub(crate) k: usize,
    /// Per local location: the shortest way home.
    pub(crate) to_home: Vec<u32>,
    /// Per local location: work ticks (0 at home).
    pub(crate) work: Vec<u32>,
    pub(crate) repair: u32,
    /// `interrupt > 0`: arrivals may be interrupted (see [`super::routes::RouteBound::eval`]).
    pub(crate) chancy: bool,
}

impl RobotTours {
    /// The table by Held–Karp; `2^k · k²` work for a reach set of `k` tasks (keep `k`
    /// at most [`MAX_REACH`]).
    pub(crate) fn new(r: &RobotSpec) -> RobotTours {
        let k = r.reach.len();
        let l = k + 1;
        let d: Vec<u32> =
            r.shortest_move_ticks().iter().map(|&x| x.min(INF as u64) as u32).collect();
        let work: Vec<u32> = std::iter::once(0).chain(r.work_ticks.iter().copied()).collect();
        let full = 1usize << k;
        // q[mask * k + f]: work at task f (in mask), then the rest of mask, then home.
        let mut q = vec![INF; full * k];
        for mask in 1..full {
            for f in 0..k {
                if mask >> f & 1 == 0 {
                    continue;
                }
                let rest = mask & !(1 << f);
                let fl = f + 1;
                let tail = if rest == 0 {
                    d[fl * l]
                } else {
                    min_over_bits(rest, |x| d[fl * l + x + 1].saturating_add(q[rest * k + x]))
                };
                q[mask * k + f] = work[fl].saturating_add(tail).min(INF);
            }
        }
        let mut tour = vec![INF; l * full];
        for e in 0..l {
            tour[e * full] = d[e * l];
            for mask in 1..full {
                let best =
                    min_over_bits(mask, |f| d[e * l + f + 1].saturating_add(q[mask * k + f]));
                tour[e * full + mask] = best.min(INF);
            }
        }
        let to_home = (0..l).map(|a| d[a * l]).collect();
        let chancy = r.interrupt > 0.0;
        RobotTours { tour, k, to_home, work, repair: r.repair_ticks, chancy }
    }
}

/// Per robot of `aut`: its tour table, where its reach set has at most [`MAX_REACH`]
/// tasks (shared by the route bound and [`super::tours`]).
pub(crate) fn tour_tables(aut: &Automaton) -> Arc<[Option<RobotTours>]> {
    let spec = aut.spec();
    spec.robots.iter().map(|r| (r.reach.len() <= MAX_REACH).then(|| RobotTours::new(r))).collect()
}
