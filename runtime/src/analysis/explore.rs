//! Explicit state-space exploration: the reachable MDP of a cell, its strongly
//! connected components, and how large it is bound to be. The values over it are
//! [`super::values`].
//!
//! [`explore`] builds the reachable MDP breadth-first from the initial state. States are
//! kept as packed keys in one byte arena, found again through a hash table of `u32`
//! indices (hashbrown's `HashTable`, hashing the key bytes with foldhash), and the
//! transitions in compressed rows: per state a range of choices, per choice an action id
//! and a range of branches, per branch a target index and the id of its probability in a
//! small table of distinct probabilities. `cycle_completed` states end the cycle and get
//! no choices here (in the PRISM model their only transition is the self-loop
//! `[cycle_end]`: every property speaks of one cycle).
//!
//! # Memory
//! The hash table is needed to find states again only while the graph is built; it is
//! then as large as a quarter of the model (a power-of-two table at most 7/8 full), so
//! it is dropped at the end of [`explore`] and rebuilt on the first [`StateSpace::index_of`]
//! (the analyses never need it). The analyses allocate no predecessor lists: every
//! graph computation walks the components in reverse topological order, so a peak
//! during the values is the model, the component order (one `u32` per state) and the
//! value vectors.
//!
//! # What is counted
//! Counts follow Storm's for the PRISM model of the same cell:
//! - `states`: reachable states;
//! - `choices`: one per allowed action of each state, plus one for the `[cycle_end]`
//!   self-loop of each `cycle_completed` state and one self-loop Storm adds to each
//!   deadlock state;
//! - `transitions` (MDP): one per (state, choice, successor), i.e. the non-zero entries
//!   of Storm's MDP matrix, including those self-loops;
//! - `dtmc_transitions`: the same for the `dtmc` reading, where all the choices of a
//!   state are merged into one row (distinct successors per state).

use crate::model::automaton::{Action, Automaton, Outcomes, State};
use hashbrown::HashTable;
use std::hash::BuildHasher;
use std::time::Instant;

#[derive(Clone, Copy, Debug)]
pub struct ExploreOptions {
    /// Stop with [`ExploreError::TooManyStates`] beyond this many states.
    pub max_states: usize,
}

impl Default for ExploreOptions {
    fn default() -> Self {
        ExploreOptions { max_states: 50_000_000 }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum ExploreError {
    /// More than `limit` reachable states.
    TooManyStates { limit: usize },
    /// More than `limit` reachable states, known before exploring: robot `robot` alone
    /// can do `tasks` tasks in any order ([`StatesFloor`]).
    ProvablyTooMany { limit: usize, robot: String, tasks: usize },
    /// Too many robots arrive at once in some state for exact branching.
    TooManyBranches { arriving: usize },
    /// More transitions than 32-bit indices can address.
    TooLarge,
}

impl std::fmt::Display for ExploreError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ExploreError::TooManyStates { limit } => {
                write!(f, "more than {limit} reachable states")
            }
            ExploreError::ProvablyTooMany { limit, robot, tasks } => {
                write!(
                    f,
                    "at least 2^{tasks} reachable states, more than {limit}: robot {robot} alone can do {tasks} tasks without dependencies in any order, and every set of them done is another state (known before exploring)"
                )
            }
            ExploreError::TooManyBranches { arriving } => {
                write!(f, "{arriving} robots may be interrupted in one step: too many branches")
            }
            ExploreError::TooLarge => {
                write!(
                    f,
                    "more than 2^32 transitions, 2^16 actions or 2^16 distinct branch probabilities"
                )
            }
        }
    }
}

impl std::error::Error for ExploreError {}

/// Sizes of the explored model (see the module documentation for what is counted).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ExploreStats {
    pub states: u64,
    pub choices: u64,
    pub transitions: u64,
    pub dtmc_transitions: u64,
    pub deadlocks: u64,
    pub collision_states: u64,
    /// States left unexpanded by [`explore_within`] (0 for a whole exploration).
    pub frontier: u64,
    /// Wall time of the exploration.
    pub seconds: f64,
    /// Bytes held by the model's arrays at the end of the exploration (the hash table
    /// of the build is dropped then, see the module documentation).
    pub bytes: u64,
}

/// The reachable state space of a cell as an MDP.
pub struct StateSpace {
    key_len: usize,
    keys: Vec<u8>,
    /// Index of each key, for [`StateSpace::index_of`]; built on first use (see the
    /// module documentation, "Memory").
    table: std::sync::OnceLock<HashTable<u32>>,
    hasher: foldhash::fast::FixedState,
    choice_start: Vec<u32>,
    /// The action id of each choice (16 bits: a cell small enough to explore has far
    /// fewer than 65 536 actions; a larger one is `TooLarge`).
    pub(super) choice_action: Vec<u16>,
    branch_start: Vec<u32>,
    pub(super) target: Vec<u32>,
    /// Index into `probs` of each branch; few distinct probabilities occur (products of
    /// the robots' p and 1 - p), so 16 bits suffice and halve the largest array but one.
    pub(super) prob_id: Vec<u16>,
    pub(super) probs: Vec<f64>,
    /// Ticks of the `advance` of each state (0 if it has none).
    advance_dt: Vec<u32>,
    pub(super) goal: Vec<u64>,
    pub(super) collision: Vec<u64>,
    /// States left unexpanded (no choices, not deadlocks) by [`explore_within`].
    pub(super) frontier: Vec<u64>,
    deadlocks: Vec<u32>,
    pub(super) tick_s: f64,
    stats: ExploreStats,
    pub(super) sccs: std::sync::OnceLock<Sccs>,
}

/// A set of packed state keys in one byte arena, found again through a hash table of
/// `u32` indices: how the exploration dedups its states while it builds them (the arena
/// becomes the [`StateSpace`]'s keys, the table is dropped) and how the passes that
/// choose which states to build ([`super::partial`], [`super::levels`]) remember theirs.
pub(super) struct KeySet {
    len: usize,
    keys: Vec<u8>,
    table: HashTable<u32>,
    hasher: foldhash::fast::FixedState,
}

impl KeySet {
    pub(super) fn new(len: usize) -> KeySet {
        KeySet {
            len,
            keys: Vec::new(),
            table: HashTable::new(),
            hasher: foldhash::fast::FixedState::with_seed(KEY_SEED),
        }
    }

    pub(super) fn get(&self, i: u32) -> &[u8] {
        &self.keys[i as usize * self.len..(i as usize + 1) * self.len]
    }

    pub(super) fn find(&self, key: &[u8]) -> Option<u32> {
        find_key(&self.table, &self.keys, self.len, self.hasher.hash_one(key), key)
    }

    /// The index of `key` and whether it is new, refusing a new key once `max` keys (or
    /// 2^32) are held: one hash and one probe of the table per key (this is the
    /// exploration's hot path).
    pub(super) fn intern_within(
        &mut self,
        key: &[u8],
        max: usize,
    ) -> Result<(u32, bool), ExploreError> {
        let h = self.hasher.hash_one(key);
        if let Some(i) = find_key(&self.table, &self.keys, self.len, h, key) {
            return Ok((i, false));
        }
        let n = self.n();
        if n >= max || n >= u32::MAX as usize {
            return Err(ExploreError::TooManyStates { limit: max });
        }
        self.keys.extend_from_slice(key);
        let (keys, len, hasher) = (&self.keys, self.len, &self.hasher);
        self.table.insert_unique(h, n as u32, |&i| {
            hasher.hash_one(&keys[i as usize * len..(i as usize + 1) * len])
        });
        Ok((n as u32, true))
    }

    pub(super) fn n(&self) -> usize {
        self.keys.len() / self.len
    }
}

/// The seed of every key hash (fixed: runs repeat).
const KEY_SEED: u64 = 0x243f_6a88_85a3_08d3;

/// The index of `key` (hash `h`) in `table` over the arena `keys` of `len`-byte keys.
#[inline]
fn find_key(table: &HashTable<u32>, keys: &[u8], len: usize, h: u64, key: &[u8]) -> Option<u32> {
    let at = |i: u32| &keys[i as usize * len..(i as usize + 1) * len];
    if len <= 8 {
        // Short keys (the common case) compare as one word, not through memcmp.
        let k = word(key);
        table.find(h, |&i| word(at(i)) == k).copied()
    } else {
        table.find(h, |&i| at(i) == key).copied()
    }
}

/// A key of at most 8 bytes as a word.
#[inline]
fn word(key: &[u8]) -> u64 {
    let mut b = [0u8; 8];
    b[..key.len()].copy_from_slice(key);
    u64::from_le_bytes(b)
}

pub(super) fn bit(v: &[u64], i: usize) -> bool {
    v[i / 64] >> (i % 64) & 1 == 1
}

pub(super) fn set(v: &mut [u64], i: usize) {
    v[i / 64] |= 1 << (i % 64);
}

/// A proved lower bound on the number of reachable states: robot `robot` alone (every
/// other robot idle at home) can do each of `tasks` tasks in any order, so every one of
/// the `2^tasks` sets of them is the done set of some reachable state.
///
/// The argument, from the semantics: the tasks counted have no `after` tasks, the
/// robot reaches them and is interrupted with probability below 1 (so the branch where
/// it works exists), and none of its motions from home or from one of them to one of
/// them conflicts with another robot standing at home, which the others do throughout.
/// So `assign` is allowed for each next task of any order, and `advance` brings it to
/// done. Cheap (a pass over the robots' motions between these tasks), and it lets
/// `cellc explore` refuse at once a cell whose state space is sure to exceed its limit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StatesFloor {
    pub robot: usize,
    pub tasks: usize,
}

impl StatesFloor {
    /// `2^tasks`, saturating.
    pub fn states(&self) -> u128 {
        if self.tasks >= 128 { u128::MAX } else { 1u128 << self.tasks }
    }
}

/// The largest [`StatesFloor`] over the robots of `spec` (`None` without robots).
pub fn states_floor(spec: &crate::model::spec::CellSpec) -> Option<StatesFloor> {
    use crate::model::spec::{HOME, LocalLoc, Motion};
    let n = spec.robots.len();
    let mut best: Option<StatesFloor> = None;
    for (r, robot) in spec.robots.iter().enumerate() {
        // Local locations of the tasks without dependencies, then those whose every
        // motion from home or from such a task is clear of the others standing home.
        let free: Vec<LocalLoc> = robot
            .reach
            .iter()
            .enumerate()
            .filter(|&(_, &t)| spec.tasks[t].after.is_empty())
            .map(|(k, _)| (k + 1) as LocalLoc)
            .collect();
        let clear = |from: LocalLoc, to: LocalLoc| {
            let m = Motion { robot: r, from, to };
            (0..n)
                .filter(|&o| o != r)
                .all(|o| !spec.conflicts.contains(m, Motion { robot: o, from: HOME, to: HOME }))
        };
        // A robot interrupted on every arrival never works: nothing counts for it.
        let tasks = if robot.interrupt >= 1.0 {
            0
        } else {
            free.iter()
                .filter(|&&to| clear(HOME, to) && free.iter().all(|&from| clear(from, to)))
                .count()
        };
        if best.is_none_or(|b| tasks > b.tasks) {
            best = Some(StatesFloor { robot: r, tasks });
        }
    }
    best
}

/// Explore the reachable states of `aut` (index 0 is the initial state).
pub fn explore(aut: &Automaton, opts: &ExploreOptions) -> Result<StateSpace, ExploreError> {
    if let Some(f) = states_floor(aut.spec()).filter(|f| f.states() > opts.max_states as u128) {
        return Err(ExploreError::ProvablyTooMany {
            limit: opts.max_states,
            robot: aut.spec().robots[f.robot].name.clone(),
            tasks: f.tasks,
        });
    }
    build(aut, opts, None, None)
}

/// A memoryless deterministic scheduler: the index, in the allowed actions, of the one
/// it takes in a state.
pub type Policy<'a> = &'a mut dyn FnMut(&State, &[Action]) -> usize;

/// Explore the Markov chain `aut` induces under `policy`, built on the fly from the
/// initial state: each state keeps only the choice the policy takes there (asked once
/// per state, when the state is first expanded), so only what the policy reaches is
/// stored. Every analysis of [`StateSpace`] then gives the policy's values (the least
/// and the greatest over schedulers coincide, one choice a state).
pub fn explore_policy(
    aut: &Automaton,
    opts: &ExploreOptions,
    policy: Policy,
) -> Result<StateSpace, ExploreError> {
    build(aut, opts, Some(policy), None)
}

/// The part of the MDP reachable from the initial state through the states `expand`
/// accepts (given their packed key): those are expanded with all their choices, the
/// others reached from them are kept without choices, as the *frontier*
/// ([`StateSpace::is_frontier`]), to be valued by bounds ([`super::partial`]).
pub fn explore_within(
    aut: &Automaton,
    opts: &ExploreOptions,
    expand: &dyn Fn(&[u8]) -> bool,
) -> Result<StateSpace, ExploreError> {
    build(aut, opts, None, Some(expand))
}

/// Which states [`explore_within`] expands, by packed key.
type Filter<'f> = &'f dyn Fn(&[u8]) -> bool;

pub(super) fn build(
    aut: &Automaton,
    opts: &ExploreOptions,
    mut policy: Option<Policy>,
    expand: Option<Filter>,
) -> Result<StateSpace, ExploreError> {
    let start = Instant::now();
    let key_len = aut.key_len();
    let mut sp = StateSpace {
        key_len,
        keys: Vec::new(),
        table: std::sync::OnceLock::new(),
        hasher: foldhash::fast::FixedState::with_seed(KEY_SEED),
        choice_start: vec![0],
        choice_action: Vec::new(),
        branch_start: vec![0],
        target: Vec::new(),
        prob_id: Vec::new(),
        probs: vec![1.0],
        advance_dt: Vec::new(),
        goal: Vec::new(),
        collision: Vec::new(),
        frontier: Vec::new(),
        deadlocks: Vec::new(),
        tick_s: aut.tick_s(),
        stats: ExploreStats::default(),
        sccs: std::sync::OnceLock::new(),
    };
    // The states of the build; its arena becomes the space's keys, its table is dropped.
    let mut seen = KeySet::new(key_len);
    let mut prob_index: hashbrown::HashMap<u64, u16, foldhash::fast::FixedState> =
        hashbrown::HashMap::with_hasher(foldhash::fast::FixedState::with_seed(1));
    prob_index.insert(1f64.to_bits(), 0);
    let mut key = vec![0u8; key_len];
    let mut state = aut.initial();
    let mut succ = aut.initial();
    let mut actions = Vec::new();
    let mut outcomes = Outcomes::new();
    let mut succ_ids: Vec<u32> = Vec::new();
    let mut extra_choices = 0u64;
    let mut dtmc_transitions = 0u64;
    aut.pack(&state, &mut key);
    seen.intern_within(&key, opts.max_states)?;
    let mut i = 0usize;
    while i < seen.n() {
        aut.unpack(seen.get(i as u32), &mut state);
        if sp.goal.len() * 64 <= i {
            sp.goal.push(0);
            sp.collision.push(0);
            sp.frontier.push(0);
        }
        let mut dt = 0;
        let completed = aut.cycle_completed(&state);
        if !completed && expand.is_some_and(|e| !e(seen.get(i as u32))) {
            set(&mut sp.frontier, i);
            if aut.collision(&state) {
                set(&mut sp.collision, i);
            }
        } else if completed {
            set(&mut sp.goal, i);
            extra_choices += 1;
            dtmc_transitions += 1;
        } else {
            if aut.collision(&state) {
                set(&mut sp.collision, i);
            }
            aut.allowed(&state, &mut actions);
            if let Some(choose) = policy.as_mut().filter(|_| actions.len() > 1) {
                let k = choose(&state, &actions).min(actions.len() - 1);
                actions.swap(0, k);
                actions.truncate(1);
            }
            if actions.is_empty() {
                sp.deadlocks.push(i as u32);
                extra_choices += 1;
                dtmc_transitions += 1;
            }
            succ_ids.clear();
            for &a in &actions {
                let id = aut.action_id(a).unwrap_or(0);
                sp.choice_action.push(u16::try_from(id).map_err(|_| ExploreError::TooLarge)?);
                if a == Action::Advance {
                    dt = aut
                        .advance_outcomes(&state, &mut outcomes)
                        .map_err(|e| ExploreError::TooManyBranches { arriving: e.arriving })?;
                    for (s, p) in outcomes.iter() {
                        aut.pack(s, &mut key);
                        let t = seen.intern_within(&key, opts.max_states)?.0;
                        let next =
                            u16::try_from(prob_index.len()).map_err(|_| ExploreError::TooLarge)?;
                        let pid = *prob_index.entry(p.to_bits()).or_insert(next);
                        if pid == next {
                            sp.probs.push(p);
                        }
                        sp.target.push(t);
                        sp.prob_id.push(pid);
                        succ_ids.push(t);
                    }
                } else {
                    succ.clone_from(&state);
                    aut.apply(&mut succ, a);
                    aut.pack(&succ, &mut key);
                    let t = seen.intern_within(&key, opts.max_states)?.0;
                    sp.target.push(t);
                    sp.prob_id.push(0);
                    succ_ids.push(t);
                }
                let b = u32::try_from(sp.target.len()).map_err(|_| ExploreError::TooLarge)?;
                sp.branch_start.push(b);
            }
            succ_ids.sort_unstable();
            succ_ids.dedup();
            dtmc_transitions += succ_ids.len() as u64;
        }
        sp.advance_dt.push(dt);
        let c = u32::try_from(sp.choice_action.len()).map_err(|_| ExploreError::TooLarge)?;
        sp.choice_start.push(c);
        i += 1;
    }
    sp.keys = std::mem::take(&mut seen.keys);
    drop(seen);
    let n = sp.n_states();
    sp.goal.resize(n.div_ceil(64), 0);
    sp.collision.resize(n.div_ceil(64), 0);
    sp.frontier.resize(n.div_ceil(64), 0);
    for v in [&mut sp.choice_start, &mut sp.branch_start, &mut sp.target] {
        v.shrink_to_fit();
    }
    sp.prob_id.shrink_to_fit();
    sp.choice_action.shrink_to_fit();
    sp.keys.shrink_to_fit();
    sp.advance_dt.shrink_to_fit();
    sp.stats = ExploreStats {
        states: n as u64,
        choices: sp.choice_action.len() as u64 + extra_choices,
        transitions: sp.target.len() as u64 + extra_choices,
        dtmc_transitions,
        deadlocks: sp.deadlocks.len() as u64,
        collision_states: sp.collision.iter().map(|w| w.count_ones() as u64).sum(),
        frontier: sp.frontier.iter().map(|w| w.count_ones() as u64).sum(),
        seconds: start.elapsed().as_secs_f64(),
        bytes: 0,
    };
    sp.stats.bytes = sp.bytes() as u64;
    Ok(sp)
}

impl StateSpace {
    fn hash(&self, key: &[u8]) -> u64 {
        self.hasher.hash_one(key)
    }

    /// The table from keys to indices, built on the first call.
    fn table(&self) -> &HashTable<u32> {
        self.table.get_or_init(|| {
            let (n, len) = (self.n_states(), self.key_len);
            let key = |i: u32| &self.keys[i as usize * len..(i as usize + 1) * len];
            let mut table = HashTable::with_capacity(n);
            for i in 0..n as u32 {
                table.insert_unique(self.hash(key(i)), i, |&j| self.hash(key(j)));
            }
            table
        })
    }

    pub fn n_states(&self) -> usize {
        self.keys.len() / self.key_len
    }

    pub fn stats(&self) -> &ExploreStats {
        &self.stats
    }

    /// Bytes held by the arrays: the model's, the component order once an analysis has
    /// computed it, and the hash table once [`StateSpace::index_of`] has built it.
    pub fn bytes(&self) -> usize {
        let v4 = self.choice_start.capacity()
            + self.branch_start.capacity()
            + self.target.capacity()
            + self.advance_dt.capacity()
            + self.deadlocks.capacity();
        self.keys.capacity()
            + 4 * v4
            + 2 * (self.prob_id.capacity() + self.choice_action.capacity())
            + 8 * (self.probs.capacity()
                + self.goal.capacity()
                + self.collision.capacity()
                + self.frontier.capacity())
            + self.table.get().map_or(0, |t| t.allocation_size())
            + 4 * self.sccs.get().map_or(0, |c| c.order.capacity())
            + 8 * self.sccs.get().map_or(0, |c| c.starts.capacity())
    }

    /// The state with index `i`.
    pub fn state(&self, aut: &Automaton, i: usize) -> Option<State> {
        let key = self.keys.get(i * self.key_len..(i + 1) * self.key_len)?;
        let mut s = aut.initial();
        aut.unpack(key, &mut s);
        Some(s)
    }

    /// The index of a state, if it is reachable.
    pub fn index_of(&self, aut: &Automaton, s: &State) -> Option<usize> {
        let key = aut.key(s);
        let len = self.key_len;
        self.table()
            .find(self.hash(&key), |&i| {
                self.keys[i as usize * len..(i as usize + 1) * len] == key[..]
            })
            .map(|&i| i as usize)
    }

    /// Indices of the deadlock states.
    pub fn deadlocks(&self) -> &[u32] {
        &self.deadlocks
    }

    pub fn is_goal(&self, i: usize) -> bool {
        bit(&self.goal, i)
    }

    pub fn is_collision(&self, i: usize) -> bool {
        bit(&self.collision, i)
    }

    /// Whether state `i` was left unexpanded ([`explore_within`]).
    pub fn is_frontier(&self, i: usize) -> bool {
        bit(&self.frontier, i)
    }

    /// Seconds per tick of the cell explored.
    pub fn tick_s(&self) -> f64 {
        self.tick_s
    }

    pub(crate) fn choices(&self, s: usize) -> std::ops::Range<usize> {
        self.choice_start[s] as usize..self.choice_start[s + 1] as usize
    }

    pub(crate) fn branches(&self, c: usize) -> std::ops::Range<usize> {
        self.branch_start[c] as usize..self.branch_start[c + 1] as usize
    }

    /// All successors of state `s` (over all choices), as one slice.
    pub(super) fn successors(&self, s: usize) -> &[u32] {
        let c = self.choices(s);
        &self.target[self.branch_start[c.start] as usize..self.branch_start[c.end] as usize]
    }

    /// The ticks that pass on choice `c` of state `s` (its `advance`; 0 otherwise).
    pub(crate) fn reward(&self, s: usize, c: usize) -> f64 {
        if self.choice_action[c] == 0 { self.advance_dt[s] as f64 } else { 0.0 }
    }

    /// Branch `b`: its target state and probability.
    #[inline]
    pub(crate) fn branch(&self, b: usize) -> (usize, f64) {
        (self.target[b] as usize, self.probs[self.prob_id[b] as usize])
    }

    /// The action id of choice `c` (0 is `advance`).
    pub(crate) fn choice_action(&self, c: usize) -> u32 {
        u32::from(self.choice_action[c])
    }

    /// The strongly connected components in reverse topological order (a component
    /// after every component it can reach), computed on first use.
    pub(crate) fn components(&self) -> impl Iterator<Item = &[u32]> + '_ {
        self.sccs.get_or_init(|| self.sccs()).components()
    }

    /// Strongly connected components in reverse topological order (a component comes
    /// after every component it can reach), as the states of each component in
    /// `order`, each component starting where `starts` has a bit.
    pub(super) fn sccs(&self) -> Sccs {
        let n = self.n_states();
        const UNSEEN: u32 = u32::MAX;
        let mut index = vec![UNSEEN; n];
        let mut low = vec![0u32; n];
        let mut on_stack = vec![0u64; n.div_ceil(64)];
        let mut stack: Vec<u32> = Vec::new();
        let mut call: Vec<(u32, u32)> = Vec::new();
        let mut order = Vec::with_capacity(n);
        let mut starts = vec![0u64; n.div_ceil(64)];
        let mut counter = 0u32;
        let edge_range = |v: usize| {
            let c = self.choices(v);
            (self.branch_start[c.start], self.branch_start[c.end])
        };
        for root in 0..n {
            if index[root] != UNSEEN {
                continue;
            }
            index[root] = counter;
            low[root] = counter;
            counter += 1;
            stack.push(root as u32);
            set(&mut on_stack, root);
            call.push((root as u32, edge_range(root).0));
            while let Some(&mut (v, ref mut pos)) = call.last_mut() {
                let v = v as usize;
                let end = edge_range(v).1;
                if *pos < end {
                    let w = self.target[*pos as usize] as usize;
                    *pos += 1;
                    if index[w] == UNSEEN {
                        index[w] = counter;
                        low[w] = counter;
                        counter += 1;
                        stack.push(w as u32);
                        set(&mut on_stack, w);
                        call.push((w as u32, edge_range(w).0));
                    } else if bit(&on_stack, w) {
                        low[v] = low[v].min(index[w]);
                    }
                } else {
                    call.pop();
                    if low[v] == index[v] {
                        set(&mut starts, order.len());
                        while let Some(w) = stack.pop() {
                            on_stack[w as usize / 64] &= !(1 << (w % 64));
                            order.push(w);
                            if w as usize == v {
                                break;
                            }
                        }
                    }
                    if let Some(&(p, _)) = call.last() {
                        low[p as usize] = low[p as usize].min(low[v]);
                    }
                }
            }
        }
        drop((index, low, on_stack, stack, call));
        let mut sccs = Sccs { order, starts, cyclic: false };
        let cyclic = sccs
            .components()
            .any(|comp| comp.len() > 1 || self.successors(comp[0] as usize).contains(&comp[0]));
        sccs.cyclic = cyclic;
        sccs
    }
}

/// The strongly connected components: `order` lists the states component by component,
/// and bit `i` of `starts` is set where a component begins in `order`. (A bit per state
/// rather than a `u32` bound per component: most components are single states.)
pub(super) struct Sccs {
    order: Vec<u32>,
    starts: Vec<u64>,
    /// Whether some component has a cycle (more than one state, or a self-loop).
    pub(super) cyclic: bool,
}

impl Sccs {
    /// The components, in reverse topological order.
    pub(super) fn components(&self) -> impl Iterator<Item = &[u32]> + '_ {
        let n = self.order.len();
        let mut at = 0;
        std::iter::from_fn(move || {
            if at >= n {
                return None;
            }
            let start = at;
            // The next set bit after `start`, or `n`.
            let mut w = (start + 1) / 64;
            let mut bits = self.starts.get(w).map_or(0, |&x| x & (!0u64 << ((start + 1) % 64)));
            while bits == 0 && w + 1 < self.starts.len() {
                w += 1;
                bits = self.starts[w];
            }
            at = if bits == 0 { n } else { (w * 64 + bits.trailing_zeros() as usize).min(n) };
            Some(&self.order[start..at])
        })
    }
}
