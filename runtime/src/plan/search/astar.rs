//! The best-first loop (A*) over the shield's actions: one [`Search`] holds the met
//! states, the open queue, the incumbent and the budget; seeded, probed, improved by
//! the local search, expanded with the interleaving reduction below, until no open
//! state is below the incumbent or a budget runs out.
//!
//! # Interleavings within one instant
//! Zero-time actions of different robots mostly commute, so the search takes them in
//! increasing robot order, with one exception. The rule: after robot `r` acted with
//! action `b`, a robot `r' < r` may act with `a` only if `a` was *not* allowed in the
//! state just before `b`.
//!
//! Why it loses no schedule: an action of robot `x` only changes `x`'s own part of the
//! state, and the shield's guard for it reads the other robots' current motions and
//! targets (which the same-instant actions of others change) and the done set and
//! dependencies (which zero-time actions do not change). Let `a` (robot `x`) and `b`
//! (robot `y != x`) both be allowed in `s`, and `b; a` be allowed. Then `a; b` is
//! allowed too: `a` is allowed in `s`, and `b` after `a` needs `b`'s new motion not to
//! conflict with `a`'s new motion (the conflict relation is symmetric and `b; a` checked
//! exactly this pair), `b`'s target not to be `a`'s (`b; a` checked it), and everything
//! else as in `s`. Both orders reach the same state. So in any sequence of one instant
//! that breaks the rule (`b` by `r`, then `a` by `r' < r` with `a` allowed before `b`),
//! swapping the two gives an allowed sequence to the same state with one inversion
//! fewer; repeating this ends in a sequence that keeps the rule. Since the successor
//! set depends on the last actor, the last actor is part of the duplicate key.

use super::bound::Bound;
use super::options::{
    LNS_SHARE, PARTITION_WORK_PER_EXPANSION, PARTITION_WORK_PER_STEP, PROBE_WORK, Progress,
    SearchError, SearchOptions, SearchResult, default_steps, dive_max_steps,
};
use super::seed::{greedy, rollout_schedule};
use crate::model::automaton::{Action, Automaton, Outcomes, State};
use crate::plan::bounds::routes::RouteScratch;
use crate::plan::budget::{Budget, Limit, take};
use crate::sched::eval::Evaluator;
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::hash::BuildHasher;
use std::time::Instant;

const NO_ACTOR: u8 = u8::MAX;

fn check_deterministic(aut: &Automaton) -> Result<(), SearchError> {
    for r in &aut.spec().robots {
        if r.interrupt > 0.0 && r.interrupt < 1.0 {
            return Err(SearchError::Stochastic { robot: r.name.clone(), p: r.interrupt });
        }
    }
    Ok(())
}

fn actor(a: Action) -> u8 {
    match a {
        Action::Assign { robot, .. } | Action::Home { robot } | Action::Recover { robot } => {
            robot as u8
        }
        Action::Advance => NO_ACTOR,
    }
}

/// The minimum cycle time from the initial state of a deterministic cell.
pub fn optimal(aut: &Automaton, opts: &SearchOptions) -> Result<SearchResult, SearchError> {
    search_from(aut, &aut.initial(), opts)
}

/// [`optimal`], reporting its progress to `progress` now and then (after the seed
/// schedules, then every few thousand expansions).
pub fn optimal_with_progress(
    aut: &Automaton,
    opts: &SearchOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<SearchResult, SearchError> {
    check_deterministic(aut)?;
    Ok(search_impl(aut, &aut.initial(), opts, false, Some(progress)))
}

/// [`best_case`], reporting its progress as [`optimal_with_progress`] does.
pub fn best_case_with_progress(
    aut: &Automaton,
    opts: &SearchOptions,
    progress: &mut dyn FnMut(&Progress),
) -> SearchResult {
    let mut r = search_impl(aut, &aut.initial(), opts, true, Some(progress));
    r.actions.clear();
    r
}

/// The minimum time from `start` to `cycle_completed` in a deterministic cell.
pub fn search_from(
    aut: &Automaton,
    start: &State,
    opts: &SearchOptions,
) -> Result<SearchResult, SearchError> {
    check_deterministic(aut)?;
    Ok(search_impl(aut, start, opts, false, None))
}

/// The best case of a stochastic cell: the least cycle time of any run, the
/// scheduler's choices and the interruptions' outcomes taken together (every outcome
/// of `advance` with a positive probability is a successor). Every run of every
/// policy takes at least this long, so it is a lower bound on every policy's expected
/// cycle time, proven without assuming that interruptions only add time. On a
/// deterministic cell it is [`optimal`]. `actions` is left empty: a best run may
/// contain interruptions, which no scheduler can choose.
pub fn best_case(aut: &Automaton, opts: &SearchOptions) -> SearchResult {
    let mut r = search_impl(aut, &aut.initial(), opts, true, None);
    r.actions.clear();
    r
}

/// A search node: how the state was reached, its cost so far and its strong bound.
struct Node {
    parent: u32,
    action: u32,
    g: u64,
    /// [`Bound::eval_strong`] of the state, once computed (`UNKNOWN` before).
    h: u32,
    last: u8,
}

const UNKNOWN: u32 = u32::MAX;

/// A queue entry: `f`, `g` and the node, the least `f` first, then the greatest `g`,
/// then the oldest node.
type Open = (Reverse<u64>, u64, Reverse<u32>);

/// The states a search has met: each one's packed key and last actor (`stride` bytes
/// per node, in node order), its node, the hash table from key to node, and the open
/// queue.
struct Graph {
    kl: usize,
    stride: usize,
    hasher: foldhash::fast::FixedState,
    keys: Vec<u8>,
    nodes: Vec<Node>,
    table: hashbrown::HashTable<u32>,
    heap: BinaryHeap<Open>,
}

impl Graph {
    fn new(aut: &Automaton) -> Graph {
        let kl = aut.key_len();
        Graph {
            kl,
            stride: kl + 1,
            hasher: foldhash::fast::FixedState::with_seed(0x5eed),
            keys: Vec::new(),
            nodes: Vec::new(),
            table: hashbrown::HashTable::new(),
            heap: BinaryHeap::new(),
        }
    }

    /// The key of node `i` (the packed state and its last actor).
    fn key(&self, i: u32) -> &[u8] {
        &self.keys[i as usize * self.stride..(i as usize + 1) * self.stride]
    }

    /// Unpack the state of node `i` into `s`.
    fn unpack(&self, aut: &Automaton, i: u32, s: &mut State) {
        let at = i as usize * self.stride;
        aut.unpack(&self.keys[at..at + self.kl], s);
    }

    /// Append a node under `key` (not yet in the table, whose hash is `hsh`); its id.
    fn insert(&mut self, key: &[u8], hsh: u64, node: Node) -> u32 {
        let i = self.nodes.len() as u32;
        self.keys.extend_from_slice(key);
        self.nodes.push(node);
        let (keys, stride, hasher) = (&self.keys, self.stride, &self.hasher);
        self.table.insert_unique(hsh, i, |&j| {
            hasher.hash_one(&keys[j as usize * stride..(j as usize + 1) * stride])
        });
        i
    }

    /// The actions from the start to node `i`.
    fn path_to(&self, aut: &Automaton, mut i: u32) -> Vec<Action> {
        let nodes = &self.nodes;
        let mut p = Vec::new();
        while nodes[i as usize].parent != u32::MAX {
            p.push(aut.action_of(nodes[i as usize].action).unwrap_or(Action::Advance));
            i = nodes[i as usize].parent;
        }
        p.reverse();
        p
    }

    /// The bytes held (keys, nodes, table, queue).
    fn held(&self) -> u64 {
        (self.keys.capacity()
            + self.nodes.capacity() * std::mem::size_of::<Node>()
            + self.table.capacity() * (std::mem::size_of::<u32>() + 1)
            + self.heap.capacity() * std::mem::size_of::<Open>()) as u64
    }
}

/// One run of the search: what it knows and the scratch space it reuses.
struct Search<'a, 'p> {
    aut: &'a Automaton,
    opts: &'a SearchOptions,
    branch_outcomes: bool,
    progress: Option<&'p mut dyn FnMut(&Progress)>,
    budget: Budget,
    bound: Bound,
    ev: Evaluator,
    graph: Graph,
    /// The start state's bound, with its one-off budget.
    root_h: u64,
    /// Most actions of a seed or a dive.
    max_actions: usize,
    /// The cycle time of the better seed schedule, if one completed.
    greedy_ticks: Option<u64>,
    /// Incumbent: ticks and how to get there.
    inc_ticks: u64,
    inc_path: Vec<Action>,
    /// The proven lower bound so far.
    lb: u64,
    /// The local search has run (or is not to run).
    lns_done: bool,
    expanded: u64,
    generated: u64,
    /// The loop ran out of open states below the incumbent (no budget stopped it).
    exhausted: bool,
    stopped_by_memory: bool,
    // Scratch space.
    buf: Vec<u64>,
    sc: RouteScratch,
    outcomes: Outcomes,
    /// Successors of one action: a pool of states reused between expansions.
    pool: Vec<State>,
    pool_g: Vec<u64>,
    key: Vec<u8>,
    s: State,
    pred: State,
    t: State,
    acts: Vec<Action>,
}

fn search_impl(
    aut: &Automaton,
    start: &State,
    opts: &SearchOptions,
    branch_outcomes: bool,
    progress: Option<&mut dyn FnMut(&Progress)>,
) -> SearchResult {
    let t0 = Instant::now();
    let mut search = Search::new(aut, start, opts, branch_outcomes, progress);
    search.run(start);
    search.finish(t0)
}

impl<'a, 'p> Search<'a, 'p> {
    /// The start state's bound, the two seed schedules and the start node.
    fn new(
        aut: &'a Automaton,
        start: &State,
        opts: &'a SearchOptions,
        branch_outcomes: bool,
        progress: Option<&'p mut dyn FnMut(&Progress)>,
    ) -> Search<'a, 'p> {
        let mut budget = Budget::new(opts.time_limit, opts.max_steps);
        let bound = Bound::new(aut);
        let mut buf = Vec::new();
        let graph = Graph::new(aut);
        let mut sc = RouteScratch::default();
        let ev = Evaluator::new(aut);
        // The partition bound's work at the start is kept in proportion to the budget.
        let mut partition_work = crate::plan::bounds::partition::ROOT_WORK;
        partition_work = partition_work.min(budget.left() as f64 * PARTITION_WORK_PER_STEP);
        if let Some(e) = opts.max_expansions {
            partition_work = partition_work.min(e as f64 * PARTITION_WORK_PER_EXPANSION);
        }
        let root_h = bound.eval_root_within(aut, start, &mut buf, &mut sc, partition_work);
        let max_actions = 64 * (aut.n_tasks() + 4) * (aut.n_robots() + 1) + 1000;
        // Two cheap seeds for the incumbent: the bound-greedy schedule and the schedule
        // of the controller evaluation's rollout policy (often much better where
        // conflicts make robots wait, which the bound does not see); the better one
        // starts. On a large cell the rollout seed costs about (actions per cycle)^2 x
        // (actions per state) steps: it gets at most half the budget and
        // [`dive_max_steps`].
        let g_seed = greedy(aut, &bound, start, max_actions, &mut budget, u64::MAX);
        let r_cap = (budget.left() / 2).min(dive_max_steps(aut));
        let r_seed = rollout_schedule(aut, &ev, start, max_actions, &mut budget, r_cap);
        let greedy_seed = match (g_seed, r_seed) {
            (Some(a), Some(b)) => Some(if b.1 < a.1 { b } else { a }),
            (a, b) => a.or(b),
        };
        let greedy_ticks = greedy_seed.as_ref().map(|x| x.1);
        let key = vec![0u8; graph.stride];
        let mut search = Search {
            aut,
            opts,
            branch_outcomes,
            progress,
            budget,
            bound,
            ev,
            graph,
            root_h,
            max_actions,
            greedy_ticks,
            inc_ticks: greedy_ticks.unwrap_or(u64::MAX),
            inc_path: greedy_seed.map(|x| x.0).unwrap_or_default(),
            lb: 0,
            lns_done: !opts.improve,
            expanded: 0,
            generated: 1,
            exhausted: true,
            stopped_by_memory: false,
            buf,
            sc,
            outcomes: Outcomes::new(),
            pool: Vec::new(),
            pool_g: Vec::new(),
            key,
            s: start.clone(),
            pred: start.clone(),
            t: start.clone(),
            acts: Vec::new(),
        };
        search.push_start(start);
        search.lb = root_h.min(search.inc_ticks);
        search
    }

    /// The start node; queued unless the start completes the cycle.
    fn push_start(&mut self, start: &State) {
        let (aut, g, key) = (self.aut, &mut self.graph, &mut self.key);
        aut.pack(start, &mut key[..g.kl]);
        key[g.kl] = NO_ACTOR;
        let hsh = g.hasher.hash_one(&key[..]);
        let h = self.root_h.min(UNKNOWN as u64 - 1) as u32;
        g.insert(key, hsh, Node { parent: u32::MAX, action: 0, g: 0, h, last: NO_ACTOR });
        if aut.cycle_completed(start) {
            self.inc_ticks = 0;
            self.inc_path.clear();
        } else {
            g.heap.push((Reverse(self.root_h), 0, Reverse(0)));
        }
    }

    fn report(&mut self) {
        if let Some(p) = self.progress.as_mut() {
            p(&Progress {
                expanded: self.expanded,
                steps: self.budget.steps(),
                incumbent_ticks: (self.inc_ticks != u64::MAX).then_some(self.inc_ticks),
                bound_ticks: self.lb,
            });
        }
    }

    /// The local search from the incumbent, bounded below by `floor`; whether it
    /// improved the incumbent.
    fn improve(&mut self, start: &State, floor: u64) -> bool {
        let inc = (self.inc_ticks != u64::MAX).then_some(&self.inc_path[..]);
        let found = improve_phase(self.aut, start, inc, floor, self.opts, &mut self.budget);
        match found {
            Some((p, c)) if c < self.inc_ticks => {
                self.inc_ticks = c;
                self.inc_path = p;
                true
            }
            _ => false,
        }
    }

    /// Whether a limit stops the loop before the next expansion (and then, which).
    fn out_of_budget(&mut self) -> bool {
        if self.expanded % 16 == 0 && self.opts.max_bytes.is_some_and(|m| self.graph.held() >= m) {
            self.exhausted = false;
            self.stopped_by_memory = true;
            self.budget.hit = Some(Limit::Memory);
            return true;
        }
        if self.opts.max_expansions.is_some_and(|m| self.expanded >= m) {
            self.exhausted = false;
            self.budget.hit = self.budget.hit.or(Some(Limit::Expansions));
            return true;
        }
        if !self.budget.spend(1) {
            self.exhausted = false;
            return true;
        }
        false
    }

    /// The best-first loop, until no open state is below the incumbent or a budget
    /// runs out; the probe of the exact search, then the local search, on the way.
    fn run(&mut self, start: &State) {
        let aut = self.aut;
        // The probe: the exact search alone (see [`PROBE_WORK`]); then the local search.
        let size = (aut.n_robots() * aut.n_tasks()).max(1) as u64;
        let probe_at =
            self.budget.steps().saturating_add((PROBE_WORK / size).min(self.budget.left() / 10));
        let probe_until = self.opts.time_limit.map(|d| {
            let now = self.budget.elapsed();
            now + d.saturating_sub(now) / 10
        });
        self.report();
        while let Some(&(Reverse(f), g, Reverse(id))) = self.graph.heap.peek() {
            // Every run passes the start state, so no open state's value is below the
            // start's bound, whatever its own (cheaper) bound says.
            if f.max(self.root_h) >= self.inc_ticks {
                break;
            }
            if !self.lns_done
                && (self.budget.steps() >= probe_at
                    || (self.expanded % 16 == 0
                        && probe_until.is_some_and(|t| self.budget.elapsed() >= t)))
            {
                self.lns_done = true;
                if self.improve(start, self.lb.max(f)) {
                    self.report();
                    continue;
                }
            }
            if self.out_of_budget() {
                break;
            }
            self.graph.heap.pop();
            let node = &self.graph.nodes[id as usize];
            if node.g < g {
                continue; // a better path to this state was found since
            }
            let (last, parent, h) = (node.last, node.parent, node.h);
            self.graph.unpack(aut, id, &mut self.s);
            if h == UNKNOWN {
                // Lazy evaluation of the strong bound: states are queued with the cheap
                // one and get the strong one when they first reach the front.
                let h = self.bound.eval_strong(aut, &self.s, &mut self.buf, &mut self.sc);
                self.graph.nodes[id as usize].h = h.min(UNKNOWN as u64 - 1) as u32;
                if g.saturating_add(h) > f {
                    self.graph.heap.push((Reverse(g.saturating_add(h)), g, Reverse(id)));
                    continue;
                }
            }
            self.lb = self.lb.max(f);
            if self.expanded % 4096 == 0 {
                self.report();
            }
            if last != NO_ACTOR {
                self.graph.unpack(aut, parent, &mut self.pred);
            }
            self.expanded += 1;
            if self.opts.dive_every > 0 && self.expanded % self.opts.dive_every == 0 {
                self.dive(id, g);
            }
            self.expand(id, g, last);
        }
        if !self.lns_done && self.stopped_by_memory {
            // Out of memory for the exact search, not for the local one.
            self.budget.hit = None;
            self.improve(start, self.lb);
            self.budget.hit = Some(Limit::Memory);
        }
    }

    /// A dive from node `id` (state `s`, reached in `g`): the bound-greedy schedule and
    /// the (costlier) controller rollout in turn; an improvement becomes the incumbent.
    fn dive(&mut self, id: u32, g: u64) {
        let aut = self.aut;
        let cap = dive_max_steps(aut).min(self.budget.left() / 4);
        let (s, max_actions, budget) = (&self.s, self.max_actions, &mut self.budget);
        let dive = if (self.expanded / self.opts.dive_every) % 2 == 1 {
            greedy(aut, &self.bound, s, max_actions, budget, cap)
        } else {
            rollout_schedule(aut, &self.ev, s, max_actions, budget, cap)
        };
        if let Some((rest, dt)) = dive {
            if g + dt < self.inc_ticks {
                self.inc_ticks = g + dt;
                self.inc_path = self.graph.path_to(aut, id);
                self.inc_path.extend(rest);
            }
        }
    }

    /// Queue the successors of node `id` (state `s`, reached in `g` with `last` the
    /// last actor; `pred` the state before that actor's action).
    fn expand(&mut self, id: u32, g: u64, last: u8) {
        let Search { bound, graph, budget, buf, outcomes, pool, pool_g, key, .. } = self;
        let (s, pred, t, acts) = (&self.s, &self.pred, &mut self.t, &mut self.acts);
        let (inc_ticks, inc_path) = (&mut self.inc_ticks, &mut self.inc_path);
        let (aut, kl, generated) = (self.aut, graph.kl, &mut self.generated);
        aut.allowed(s, acts);
        for &a in acts.iter() {
            let who = actor(a);
            if last != NO_ACTOR && who != NO_ACTOR && who < last && aut.is_allowed(pred, a) {
                continue; // the reduction of the module documentation
            }
            let mut n_succ = 0;
            let mut put = |st: &State, g2: u64, n: &mut usize| {
                if *n == pool.len() {
                    pool.push(st.clone());
                    pool_g.push(g2);
                } else {
                    pool[*n].clone_from(st);
                    pool_g[*n] = g2;
                }
                *n += 1;
            };
            let branched = self.branch_outcomes
                && a == Action::Advance
                && match aut.advance_outcomes(s, outcomes) {
                    Ok(dt) => {
                        for (st, _) in outcomes.iter() {
                            put(st, g + dt as u64, &mut n_succ);
                        }
                        true
                    }
                    // Too many joint arrivals (`Automaton::new` rules this out).
                    Err(_) => false,
                };
            if !branched {
                t.clone_from(s);
                let dt = take(aut, t, a);
                put(t, g + dt, &mut n_succ);
            }
            budget.count(n_succ as u64);
            for (t, &g2) in pool[..n_succ].iter().zip(&pool_g[..n_succ]) {
                if aut.cycle_completed(t) {
                    if g2 < *inc_ticks {
                        *inc_ticks = g2;
                        *inc_path = graph.path_to(aut, id);
                        inc_path.push(a);
                    }
                    continue;
                }
                let mut f2 = g2 + bound.eval(aut, t, buf);
                if f2 >= *inc_ticks {
                    continue;
                }
                aut.pack(t, &mut key[..kl]);
                key[kl] = who;
                let hsh = graph.hasher.hash_one(&key[..]);
                let found = graph.table.find(hsh, |&i| *graph.key(i) == key[..]).copied();
                let aid = aut.action_id(a).unwrap_or(0);
                let nid = match found {
                    Some(i) => {
                        let n = &mut graph.nodes[i as usize];
                        if n.g <= g2 {
                            continue;
                        }
                        n.g = g2;
                        n.parent = id;
                        n.action = aid;
                        if n.h != UNKNOWN {
                            f2 = f2.max(g2 + n.h as u64);
                            if f2 >= *inc_ticks {
                                continue;
                            }
                        }
                        i
                    }
                    None => {
                        let node = Node { parent: id, action: aid, g: g2, h: UNKNOWN, last: who };
                        graph.insert(key, hsh, node)
                    }
                };
                *generated += 1;
                graph.heap.push((Reverse(f2), g2, Reverse(nid)));
            }
        }
    }

    /// The result: proven when the loop closed, else the least open bound.
    fn finish(self, t0: Instant) -> SearchResult {
        let (inc_ticks, root_h) = (self.inc_ticks, self.root_h);
        let mut lb = self.lb;
        let open_min = self.graph.heap.peek().map(|&(Reverse(f), _, _)| f);
        // The loop ended without a break for the budget or memory: every state whose
        // bound is below the incumbent was expanded (an expansion queues all its
        // successors, whatever the budget), so the incumbent is optimal, even where a
        // seed, a dive or the local search met a limit meanwhile.
        let proven = self.exhausted || open_min.is_some_and(|f| f.max(root_h) >= inc_ticks);
        if proven {
            lb = inc_ticks;
        } else if let Some(f) = open_min {
            lb = lb.max(f).min(inc_ticks);
        }
        let found = inc_ticks != u64::MAX;
        SearchResult {
            actions: if found { self.inc_path } else { Vec::new() },
            cycle_ticks: found.then_some(inc_ticks),
            lower_bound_ticks: if found { lb } else { lb.min(u64::MAX - 1) },
            proven,
            root_bound_ticks: root_h,
            greedy_ticks: self.greedy_ticks,
            expanded: self.expanded,
            generated: self.generated,
            seconds: t0.elapsed().as_secs_f64(),
            stopped_by_memory: self.stopped_by_memory,
            stopped_by: if proven { None } else { self.budget.hit },
            steps: self.budget.steps(),
            bytes: self.graph.held(),
        }
    }
}

/// The local search ([`crate::plan::lns`]) from the incumbent `inc`, with [`LNS_SHARE`] of
/// the steps and the time left (or, with neither bounded, [`default_steps`]; a
/// decoded action counts [`crate::plan::lns::ACTIONS_PER_STEP`]th of a step).
fn improve_phase(
    aut: &Automaton,
    start: &State,
    inc: Option<&[Action]>,
    floor: u64,
    opts: &SearchOptions,
    budget: &mut Budget,
) -> Option<(Vec<Action>, u64)> {
    let left = budget.left();
    let steps = match (opts.max_steps, opts.time_limit) {
        (Some(_), _) => {
            ((left as f64 * LNS_SHARE) as u64).saturating_mul(crate::plan::lns::ACTIONS_PER_STEP)
        }
        (None, Some(_)) => u64::MAX,
        (None, None) => default_steps(aut),
    };
    let deadline = opts.time_limit.map(|d| {
        let now = budget.elapsed();
        now + d.saturating_sub(now).mul_f64(LNS_SHARE)
    });
    let lo = crate::plan::lns::LnsOptions {
        seed: opts.seed,
        threads: opts.threads,
        max_steps: steps,
        floor,
        deadline,
    };
    crate::plan::lns::improve(aut, start, inc, &lo, budget)
}
