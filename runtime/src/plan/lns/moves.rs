//! The local search's moves over a [`Plan`]: shift, reassign, swap, exchange robots,
//! block moves, flags, ruin and recreate, and the reroute of the start plans, over what
//! they know of the cell ([`Moves`]).

use super::decode::{Cost, HOLD, Plan, Timing, UNPLANNED, VIA_HOME};
use crate::model::automaton::{Automaton, State};
use crate::model::spec::{CellSpec, HOME, LocalLoc};
use rand::Rng;

/// What the moves know of the cell, shared by the streams.
pub(super) struct Moves<'a> {
    spec: &'a CellSpec,
    /// Per task: the robots that reach it.
    pub(super) capable: Vec<Vec<u32>>,
    /// Per task: the other tasks that some robot reaches along with it, nearest first
    /// (by the quickest move between the two of a robot that reaches both).
    near: Vec<Vec<u32>>,
    /// The mean work of a task, in ticks (the scale of the insertion's noise).
    mean_work: u64,
    /// Per robot: where it stands in the start state (where its route begins).
    from: Vec<LocalLoc>,
    /// The tasks in an order that puts each after its dependencies.
    topo: Vec<usize>,
}

impl<'a> Moves<'a> {
    pub(super) fn new(aut: &'a Automaton, start: &State) -> Moves<'a> {
        let spec = aut.spec();
        let n = aut.n_tasks();
        let mut capable = vec![Vec::new(); n];
        let mut dist = vec![u32::MAX; n * n];
        let (mut work, mut works) = (0u64, 0u64);
        for (r, rs) in spec.robots.iter().enumerate() {
            for (i, &t) in rs.reach.iter().enumerate() {
                capable[t].push(r as u32);
                work += rs.work_ticks[i] as u64;
                works += 1;
                for (j, &u) in rs.reach.iter().enumerate() {
                    let m = rs.move_time(i as LocalLoc + 1, j as LocalLoc + 1);
                    let d = &mut dist[t * n + u];
                    *d = (*d).min(m);
                }
            }
        }
        let near = (0..n)
            .map(|t| {
                let mut v: Vec<u32> = (0..n as u32)
                    .filter(|&u| u as usize != t && dist[t * n + u as usize] != u32::MAX)
                    .collect();
                v.sort_by_key(|&u| (dist[t * n + u as usize], u));
                v
            })
            .collect();
        let from = start.robots().iter().map(|rs| rs.loc).collect();
        Moves { spec, capable, near, mean_work: work / works.max(1), from, topo: spec.topo_order() }
    }

    /// Change `p` by one random move (the module documentation lists them); `tm` is
    /// the timing of `p`'s schedule (or of one near it), for the guided moves.
    pub(super) fn perturb(&self, p: &mut Plan, tm: &Timing, rng: &mut impl Rng) {
        let n = p.order.len();
        if n < 2 {
            if n == 1 {
                self.reassign(p, 0, rng);
            }
            return;
        }
        match rng.random_range(0..100u32) {
            0..8 => {
                let t = p.order[rng.random_range(0..n)] as usize;
                p.flags[t] ^= HOLD;
            }
            8..12 => {
                let t = p.order[rng.random_range(0..n)] as usize;
                p.flags[t] ^= VIA_HOME;
            }
            12..32 => {
                let i = rng.random_range(0..n);
                let j = near(i, n, rng);
                let t = p.order.remove(i);
                p.order.insert(j.min(n - 1), t);
            }
            32..50 => {
                let i = rng.random_range(0..n);
                self.reassign(p, i, rng);
            }
            50..60 => {
                let i = rng.random_range(0..n);
                let j = near(i, n, rng);
                p.order.swap(i, j);
            }
            60..70 => {
                // Exchange the robots of two tasks (each reachable by the other's robot).
                let i = rng.random_range(0..n);
                let ti = p.order[i] as usize;
                let ri = p.robot_of[ti];
                for _ in 0..8 {
                    let j = near(i, n, rng);
                    let tj = p.order[j] as usize;
                    let rj = p.robot_of[tj];
                    if rj != ri && self.capable[ti].contains(&rj) && self.capable[tj].contains(&ri)
                    {
                        p.robot_of[ti] = rj;
                        p.robot_of[tj] = ri;
                        if rng.random_bool(0.5) {
                            p.order.swap(i, j);
                        }
                        break;
                    }
                }
            }
            70..78 => {
                // Move a block of tasks.
                let len = rng.random_range(2..=(n / 2).clamp(2, 8));
                let i = rng.random_range(0..=n - len);
                let block: Vec<u32> = p.order.drain(i..i + len).collect();
                let j = rng.random_range(0..=p.order.len());
                for (k, t) in block.into_iter().enumerate() {
                    p.order.insert(j + k, t);
                }
            }
            _ => self.ruin_recreate(p, tm, rng),
        }
    }

    /// Reroute: improve the plan's routes with the conflicts, the dependencies and the
    /// order's priorities relaxed away, then order the tasks by when their robots
    /// would reach them. The decoded schedules of good plans wait little (their
    /// robots rarely block one another), so their cycle is about their longest
    /// route; and a route is evaluated in a few table reads where a decode simulates
    /// the whole cell, so this climbs many thousands of times further per
    /// millisecond. Moves: put one task where it lengthens a robot's route least
    /// (its own or another that reaches it); exchange two tasks of two robots, each
    /// put where it fits best. Accepted by late acceptance on the longest route, then
    /// the sum of the squares of the routes. Flags are cleared.
    pub(super) fn reroute(&self, p: &mut Plan, iters: u32, rng: &mut impl Rng) {
        let spec = self.spec;
        let nr = spec.robots.len();
        let planned = p.order.len();
        if planned == 0 {
            return;
        }
        let from = &self.from;
        let mut seq: Vec<Vec<u32>> = vec![Vec::new(); nr];
        for &t in &p.order {
            seq[p.robot_of[t as usize] as usize].push(t);
        }
        let mut len: Vec<u64> = (0..nr).map(|r| self.route(r, from[r], &seq[r])).collect();
        let cost = |len: &[u64]| -> Cost {
            (len.iter().copied().max().unwrap_or(0), len.iter().map(|&l| l * l).sum())
        };
        let mut cur = cost(&len);
        let mut hist = [cur; 32];
        let (mut best, mut best_seq) = (cur, seq.clone());
        let (mut qa, mut qb) = (Vec::new(), Vec::new());
        for it in 0..iters as usize {
            let t = p.order[rng.random_range(0..planned)];
            let a = p.robot_of[t as usize] as usize;
            let caps = &self.capable[t as usize];
            let b = caps[rng.random_range(0..caps.len())] as usize;
            qa.clone_from(&seq[a]);
            qa.retain(|&u| u != t);
            let (la, lb);
            if b == a || rng.random_bool(0.5) {
                // Relocate `t` (maybe within its own route).
                if b == a {
                    la = self.insert_best(b, from[b], &mut qa, t);
                    lb = la;
                } else {
                    la = self.route(a, from[a], &qa);
                    qb.clone_from(&seq[b]);
                    lb = self.insert_best(b, from[b], &mut qb, t);
                }
            } else {
                // Exchange `t` with a task of `b` that `a` reaches.
                let fits: Vec<u32> = seq[b]
                    .iter()
                    .copied()
                    .filter(|&u| self.capable[u as usize].contains(&(a as u32)))
                    .collect();
                if fits.is_empty() {
                    continue;
                }
                let u = fits[rng.random_range(0..fits.len())];
                qb.clone_from(&seq[b]);
                qb.retain(|&x| x != u);
                la = self.insert_best(a, from[a], &mut qa, u);
                lb = self.insert_best(b, from[b], &mut qb, t);
            }
            let (oa, ob) = (len[a], len[b]);
            len[a] = la;
            len[b] = lb;
            let c = cost(&len);
            let v = it % hist.len();
            if c <= cur || c <= hist[v] {
                cur = c;
                std::mem::swap(&mut seq[a], &mut qa);
                if b != a {
                    std::mem::swap(&mut seq[b], &mut qb);
                }
                for &x in seq[a].iter().chain(&seq[b]) {
                    p.robot_of[x as usize] = if seq[a].contains(&x) { a as u32 } else { b as u32 };
                }
                if c < best {
                    best = c;
                    best_seq.clone_from(&seq);
                }
            } else {
                len[a] = oa;
                len[b] = ob;
            }
            hist[v] = cur;
        }
        // The order: by when each robot would reach its tasks along its route.
        let mut at = vec![0u64; p.robot_of.len()];
        for (r, q) in best_seq.iter().enumerate() {
            let rs = &spec.robots[r];
            let (mut l0, mut clock) = (from[r], 0u64);
            for &t in q {
                let l = rs.local(t as usize).expect("in reach");
                at[t as usize] = clock;
                clock += rs.move_time(l0, l) as u64 + rs.work_ticks[l as usize - 1] as u64;
                l0 = l;
                p.robot_of[t as usize] = r as u32;
                p.flags[t as usize] = 0;
            }
        }
        // A task comes after its dependencies (which the routes ignored): with every
        // robot working through its tasks in an order that respects them, no robot
        // waits for a task queued behind another robot's waiting one.
        for &t in &self.topo {
            let deps = &self.spec.tasks[t].after;
            at[t] = deps.iter().map(|&d| at[d] + 1).fold(at[t], u64::max);
        }
        p.order.sort_by_key(|&t| (at[t as usize], p.robot_of[t as usize], t));
    }

    /// The length of robot `r`'s route from `from` through `seq` and home.
    pub(super) fn route(&self, r: usize, from: LocalLoc, seq: &[u32]) -> u64 {
        let rs = &self.spec.robots[r];
        let (mut at, mut len) = (from, 0u64);
        for &t in seq {
            let l = rs.local(t as usize).expect("a planned task is in its robot's reach");
            len += rs.move_time(at, l) as u64 + rs.work_ticks[l as usize - 1] as u64;
            at = l;
        }
        len + rs.move_time(at, HOME) as u64
    }

    /// Insert `t` into robot `r`'s route `seq` (from `from`) where it lengthens it
    /// least; the new length.
    fn insert_best(&self, r: usize, from: LocalLoc, seq: &mut Vec<u32>, t: u32) -> u64 {
        let rs = &self.spec.robots[r];
        let l = rs.local(t as usize).expect("a capable robot reaches the task");
        let w = rs.work_ticks[l as usize - 1] as u64;
        let base = self.route(r, from, seq);
        let mut prev = from;
        let mut best = (u64::MAX, 0usize);
        for j in 0..=seq.len() {
            let next = match seq.get(j) {
                Some(&u) => rs.local(u as usize).expect("in reach"),
                None => HOME,
            };
            let delta = (rs.move_time(prev, l) as u64 + w + rs.move_time(l, next) as u64)
                .saturating_sub(rs.move_time(prev, next) as u64);
            if delta < best.0 {
                best = (delta, j);
            }
            prev = next;
        }
        seq.insert(best.1, t);
        base + best.0
    }

    /// Give the task at position `i` to another robot that reaches it; now and then
    /// shift it too.
    fn reassign(&self, p: &mut Plan, i: usize, rng: &mut impl Rng) {
        let t = p.order[i] as usize;
        let c = &self.capable[t];
        if c.len() > 1 {
            let k = rng.random_range(0..c.len() - 1);
            let r = if c[k] == p.robot_of[t] { c[c.len() - 1] } else { c[k] };
            p.robot_of[t] = r;
        }
        if rng.random_bool(0.5) {
            let n = p.order.len();
            let j = near(i, n, rng);
            let x = p.order.remove(i);
            p.order.insert(j.min(n - 1), x);
        }
    }

    /// Ruin and recreate: take a few related tasks out of the plan and put them back
    /// one by one where they cost least by an estimate, which one decode then checks
    /// (the moves above change one or two tasks blindly; this one rebuilds a corner
    /// of the schedule with sense).
    ///
    /// The tasks taken out are one of: a task and its nearest neighbours (tasks that
    /// the same robots could trade); tasks of the robot that ends last and their
    /// neighbours (work to hand over to robots with time to spare); the tasks assigned
    /// nearest in time to one task (a slice of the schedule).
    ///
    /// The estimate of a robot's end is the length of its route (its moves and work,
    /// home to home, as the order sequences its tasks) plus the waiting it had in
    /// `tm`'s schedule; a task goes to the robot and the place in its sequence that
    /// end it soonest, with a little noise so that a repeated move may land
    /// differently, and into the order where its robot would be free for it.
    pub(super) fn ruin_recreate(&self, p: &mut Plan, tm: &Timing, rng: &mut impl Rng) {
        let spec = self.spec;
        let (n, nr) = (p.robot_of.len(), spec.robots.len());
        let planned = p.order.len();
        let timed = tm.assigned.len() == n && tm.end.len() == nr;
        let k = rng.random_range(2..=(planned / 4).clamp(2, 8));
        let mut out: Vec<u32> = Vec::with_capacity(k);
        let nearest = |out: &mut Vec<u32>, t0: u32| {
            out.push(t0);
            for &u in &self.near[t0 as usize] {
                if out.len() >= k {
                    break;
                }
                if p.robot_of[u as usize] != UNPLANNED && !out.contains(&u) {
                    out.push(u);
                }
            }
        };
        match if timed { rng.random_range(0..3u32) } else { 0 } {
            0 => nearest(&mut out, p.order[rng.random_range(0..planned)]),
            1 => {
                let last = (0..nr).max_by_key(|&r| (tm.end[r], std::cmp::Reverse(r))).unwrap_or(0);
                let mine: Vec<u32> = p.tasks_of(last).collect();
                if mine.is_empty() {
                    return;
                }
                nearest(&mut out, mine[rng.random_range(0..mine.len())]);
            }
            _ => {
                let t0 = p.order[rng.random_range(0..planned)] as usize;
                let at = tm.assigned[t0];
                let mut by_time = p.order.clone();
                by_time.sort_by_key(|&u| (tm.assigned[u as usize].abs_diff(at), u));
                out.extend_from_slice(&by_time[..k.min(planned)]);
            }
        }
        // The robots' sequences, routes and waits before and after the ruin.
        let route = |r: usize, seq: &[u32]| self.route(r, self.from[r], seq);
        let mut seq: Vec<Vec<u32>> = vec![Vec::new(); nr];
        for &t in &p.order {
            seq[p.robot_of[t as usize] as usize].push(t);
        }
        let wait: Vec<u64> = (0..nr)
            .map(|r| if timed { tm.end[r].saturating_sub(route(r, &seq[r])) } else { 0 })
            .collect();
        for q in &mut seq {
            q.retain(|t| !out.contains(t));
        }
        p.order.retain(|t| !out.contains(t));
        let mut len: Vec<u64> = (0..nr).map(|r| route(r, &seq[r])).collect();
        // Per task, when it is assigned and done: as decoded for the tasks kept, as
        // estimated for those put back.
        let (mut key, mut done) = if timed {
            (tm.assigned.clone(), tm.done.clone())
        } else {
            // Untimed: the order's ranks stand in for the times.
            let mut key = vec![0u64; n];
            for (i, &t) in p.order.iter().enumerate() {
                key[t as usize] = i as u64;
            }
            (key.clone(), key)
        };
        let noise = if rng.random_bool(0.5) { 0 } else { self.mean_work / 2 + 1 };
        // Put back in a random order.
        for i in (1..out.len()).rev() {
            out.swap(i, rng.random_range(0..=i));
        }
        for &t in &out {
            let mut best: Option<(u64, u32, usize, u64)> = None;
            for &r in &self.capable[t as usize] {
                let ru = r as usize;
                let rs = &spec.robots[ru];
                let l = rs.local(t as usize).expect("a capable robot reaches the task");
                let w = rs.work_ticks[l as usize - 1] as u64;
                let mut prev = self.from[ru];
                for j in 0..=seq[ru].len() {
                    let next = match seq[ru].get(j) {
                        Some(&u) => rs.local(u as usize).expect("in reach"),
                        None => HOME,
                    };
                    let delta = (rs.move_time(prev, l) as u64 + w + rs.move_time(l, next) as u64)
                        .saturating_sub(rs.move_time(prev, next) as u64);
                    let score = len[ru] + wait[ru] + delta + rng.random_range(0..=noise);
                    if best.is_none_or(|b| score < b.0) {
                        best = Some((score, r, j, delta));
                    }
                    prev = next;
                }
            }
            let Some((_, r, j, delta)) = best else { continue };
            let ru = r as usize;
            let rs = &spec.robots[ru];
            let l = rs.local(t as usize).expect("in reach");
            // Free for it when the task before it is done (at the start if none).
            let (free, from) = match j.checked_sub(1).map(|i| seq[ru][i]) {
                Some(u) => (done[u as usize], rs.local(u as usize).expect("in reach")),
                None => (0, self.from[ru]),
            };
            key[t as usize] = free;
            done[t as usize] =
                free + rs.move_time(from, l) as u64 + rs.work_ticks[l as usize - 1] as u64;
            seq[ru].insert(j, t);
            len[ru] += delta;
            let at = p.order.iter().position(|&u| key[u as usize] > free).unwrap_or(p.order.len());
            p.order.insert(at, t);
            p.robot_of[t as usize] = r;
            p.flags[t as usize] = 0;
        }
    }
}

/// A position near `i` (within a few places) or, one time in four, anywhere.
fn near(i: usize, n: usize, rng: &mut impl Rng) -> usize {
    if rng.random_range(0..4u32) == 0 {
        return rng.random_range(0..n);
    }
    let w = 6usize.min(n - 1).max(1);
    let lo = i.saturating_sub(w);
    let hi = (i + w).min(n - 1);
    rng.random_range(lo..=hi)
}
