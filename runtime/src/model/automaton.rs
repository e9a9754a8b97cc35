//! The cell as an automaton (SEMANTICS.md): compact states, the shield, and the
//! environment step.
//!
//! [`Automaton::new`] turns a [`CellSpec`] into flat lookup tables once, so that every
//! question the hot loops ask (is task `t` done, are its dependencies done, does motion
//! `m` of robot `r` conflict with robot `s`'s current motion) is an array read or a bit
//! test. States are stepped in place and successor distributions are written into a
//! caller-owned [`Outcomes`] buffer, so simulation and exploration allocate nothing per
//! step once their buffers are warm.
//!
//! The shield ([`Automaton::allowed`]) is the only source of actions: simulation,
//! exploration and every scheduler choose among what it returns.

use crate::model::spec::{CellSpec, HOME, LocalLoc, Motion, SpecError};
use rand::Rng;
use std::sync::Arc;

/// What a robot is doing (SEMANTICS.md, "State").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum Phase {
    Idle = 0,
    Moving = 1,
    Working = 2,
    Broken = 3,
    Returning = 4,
    Repairing = 5,
}

impl Phase {
    const ALL: [Phase; 6] = [
        Phase::Idle,
        Phase::Moving,
        Phase::Working,
        Phase::Broken,
        Phase::Returning,
        Phase::Repairing,
    ];

    /// Moving, working, returning or repairing: time passes for it on `advance`.
    pub fn is_busy(self) -> bool {
        !matches!(self, Phase::Idle | Phase::Broken)
    }

    /// Broken, returning or repairing: interrupted and not yet repaired.
    pub fn is_interrupted(self) -> bool {
        matches!(self, Phase::Broken | Phase::Returning | Phase::Repairing)
    }

    pub fn name(self) -> &'static str {
        match self {
            Phase::Idle => "idle",
            Phase::Moving => "moving",
            Phase::Working => "working",
            Phase::Broken => "broken",
            Phase::Returning => "returning",
            Phase::Repairing => "repairing",
        }
    }
}

/// One robot's part of a state.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct RobotState {
    /// Last location reached (local: 0 = home).
    pub loc: LocalLoc,
    /// Target of the current job (a local location), `None` when there is none.
    pub tgt: Option<LocalLoc>,
    pub phase: Phase,
    /// Ticks left in the phase; 0 when idle or broken.
    pub rt: u32,
}

impl RobotState {
    const INITIAL: RobotState = RobotState { loc: HOME, tgt: None, phase: Phase::Idle, rt: 0 };

    /// The current motion `(from, to)`: `(loc, tgt)` while moving or returning,
    /// `(loc, loc)` otherwise.
    pub fn motion(&self) -> (LocalLoc, LocalLoc) {
        match (self.phase, self.tgt) {
            (Phase::Moving | Phase::Returning, Some(t)) => (self.loc, t),
            _ => (self.loc, self.loc),
        }
    }
}

/// A state of the cell. Cloning allocates; [`Clone::clone_from`] into an existing state
/// of the same automaton does not.
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash)]
pub struct State {
    robots: Vec<RobotState>,
    /// Done tasks, bit `t % 64` of word `t / 64`.
    done: Vec<u64>,
}

impl State {
    pub fn robots(&self) -> &[RobotState] {
        &self.robots
    }

    /// Robot `r`'s part (`None` if there is no robot `r`).
    pub fn robot(&self, r: usize) -> Option<&RobotState> {
        self.robots.get(r)
    }

    pub fn is_done(&self, task: usize) -> bool {
        self.done.get(task / 64).is_some_and(|w| w >> (task % 64) & 1 == 1)
    }

    /// The done set as words of 64 tasks.
    pub fn done_words(&self) -> &[u64] {
        &self.done
    }

    #[cfg(test)]
    pub(crate) fn set_robot_for_test(&mut self, r: usize, rs: RobotState) {
        self.robots[r] = rs;
    }

    /// Set robot `r`'s part, for a state that is observed rather than simulated (the
    /// executor, [`crate::control::executor`]). The caller keeps it a state of the automaton:
    /// `loc` and `tgt` local locations of robot `r`, `tgt` as [`Automaton::apply`] and
    /// `advance` leave it in each phase. Returns false (and changes nothing) when there
    /// is no robot `r`.
    pub fn set_robot(&mut self, r: usize, rs: RobotState) -> bool {
        match self.robots.get_mut(r) {
            Some(x) => {
                *x = rs;
                true
            }
            None => false,
        }
    }

    /// Mark task `task` done or not (see [`State::set_robot`]). Returns false (and
    /// changes nothing) when there is no such task word.
    pub fn set_done(&mut self, task: usize, done: bool) -> bool {
        match self.done.get_mut(task / 64) {
            Some(w) => {
                if done {
                    *w |= 1 << (task % 64);
                } else {
                    *w &= !(1 << (task % 64));
                }
                true
            }
            None => false,
        }
    }
}

/// An action of the scheduler or the environment (SEMANTICS.md, "Actions").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Action {
    /// Send idle robot `robot` to (global) task `task`.
    Assign { robot: u32, task: u32 },
    /// Send idle robot `robot` home.
    Home { robot: u32 },
    /// Take broken robot `robot` home for repair.
    Recover { robot: u32 },
    /// Let time pass.
    Advance,
}

/// More robots arrive at tasks in one step than [`Automaton::advance_outcomes`] will
/// enumerate branches for (2^n of them).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TooManyBranches {
    pub arriving: usize,
}

/// At most this many robots with an interruption probability strictly between 0 and 1
/// may arrive in one step when outcomes are enumerated (2^20 branches).
pub const MAX_JOINT_ARRIVALS: usize = 20;

const NONE: u32 = u32::MAX;

/// Per robot lookup tables.
#[derive(Clone, Debug)]
struct RobotTables {
    locs: usize,
    /// Row-major `locs × locs` move ticks.
    moves: Vec<u32>,
    /// Work ticks per local location (0 at home).
    work: Vec<u32>,
    /// Global task per local location (`NONE` at home).
    task_of: Vec<u32>,
    interrupt: f64,
    repair: u32,
    /// First global motion id of this robot: motion (a, b) is `base + a * locs + b`.
    base: u32,
}

/// The conflict relation over global motion ids. Only motions that take part in some
/// conflict get a row; the rows are dense bitsets over those motions, so a test is two
/// array reads and a bit test. If that matrix would be too large, sorted pairs with a
/// binary search are used instead.
#[derive(Clone, Debug)]
struct ConflictTable {
    /// Per global motion: its index among conflicting motions, or `NONE`.
    idx: Vec<u32>,
    words: usize,
    dense: Vec<u64>,
    /// Sorted `(a << 32) | b` for both orders of each pair, when not dense.
    sparse: Option<Vec<u64>>,
}

/// Beyond this size the conflict matrix is kept as sorted pairs.
const DENSE_CONFLICT_LIMIT_BYTES: usize = 64 << 20;

impl ConflictTable {
    fn new<I: Iterator<Item = (u32, u32)>>(motions: usize, pairs: impl Fn() -> I) -> ConflictTable {
        let mut idx = vec![NONE; motions];
        let mut n = 0u32;
        for (a, b) in pairs() {
            for m in [a, b] {
                if idx[m as usize] == NONE {
                    idx[m as usize] = n;
                    n += 1;
                }
            }
        }
        let n = n as usize;
        let words = n.div_ceil(64);
        if n.saturating_mul(words).saturating_mul(8) <= DENSE_CONFLICT_LIMIT_BYTES {
            let mut dense = vec![0u64; n * words];
            for (a, b) in pairs() {
                let (i, j) = (idx[a as usize] as usize, idx[b as usize] as usize);
                dense[i * words + j / 64] |= 1 << (j % 64);
                dense[j * words + i / 64] |= 1 << (i % 64);
            }
            ConflictTable { idx, words, dense, sparse: None }
        } else {
            let mut sparse: Vec<u64> = pairs()
                .flat_map(|(a, b)| [(a as u64) << 32 | b as u64, (b as u64) << 32 | a as u64])
                .collect();
            sparse.sort_unstable();
            sparse.dedup();
            ConflictTable { idx, words, dense: Vec::new(), sparse: Some(sparse) }
        }
    }

    /// Whether global motions `a` and `b` conflict.
    #[inline]
    fn test(&self, a: u32, b: u32) -> bool {
        let i = self.idx[a as usize];
        if i == NONE {
            return false;
        }
        self.test_row(i, a, b)
    }

    /// `i` is `idx[a]`, already known not to be `NONE`.
    #[inline]
    fn test_row(&self, i: u32, a: u32, b: u32) -> bool {
        let j = self.idx[b as usize];
        if j == NONE {
            return false;
        }
        match &self.sparse {
            None => {
                let j = j as usize;
                self.dense[i as usize * self.words + j / 64] >> (j % 64) & 1 == 1
            }
            Some(s) => s.binary_search(&((a as u64) << 32 | b as u64)).is_ok(),
        }
    }
}

/// The shield's view of the conflict relation: for each motion `m` that conflicts with
/// something, a row of bits over *all* global motion ids (bit `g` set when `g` conflicts
/// with `m`). Because robot `r`'s motions from location `a` have the consecutive ids
/// `base + a * locs .. base + (a + 1) * locs`, the targets that the current motion of
/// another robot forbids for `r` at `a` are one unaligned `locs`-bit slice of that row:
/// two word reads and two shifts. The shield ORs one slice per other robot and then
/// tests each candidate with a single bit, instead of a [`ConflictTable`] lookup per
/// (candidate, other robot) pair. The underbody cell (4 robots, 290 motions, 44 % of
/// the motion pairs in conflict) has rows of 6 words and at most 14 KiB in all, which
/// stays in L1.
///
/// `bitvec` could load the same unaligned field, through its generic ordering and
/// element machinery in the simulator's hottest loop; `fixedbitset` cannot. The two
/// shifts here are a few lines and need no dependency. Built only when every robot has
/// at most 64 locations (a slice fits a word) and the rows fit
/// [`BLOCKING_LIMIT_BYTES`]; otherwise the shield tests pairs in [`ConflictTable`] as
/// before. The monitor does not use it (it checks independently).
#[derive(Clone, Debug)]
struct Blocking {
    /// Per global motion: the word offset of its row in `bits`, or `NONE` when the
    /// motion conflicts with nothing.
    row: Vec<u32>,
    /// The rows one after another, each `motions / 64 + 2` words: the last word is
    /// padding, so that a slice read may touch word `w + 1`.
    bits: Vec<u64>,
}

/// At most this many robots for the shield's one-pass path (per-robot data in masks of
/// 32 bits and a stack array).
const SMALL_ROBOTS: usize = 32;

/// Beyond this size the shield falls back to [`ConflictTable`] lookups.
const BLOCKING_LIMIT_BYTES: usize = 16 << 20;

impl Blocking {
    fn new<I: Iterator<Item = (u32, u32)>>(
        robots: &[RobotTables],
        motions: usize,
        pairs: impl Fn() -> I,
    ) -> Option<Blocking> {
        if robots.iter().any(|t| t.locs > 64) {
            return None;
        }
        let mut row = vec![NONE; motions];
        let mut n = 0usize;
        for (a, b) in pairs() {
            for m in [a, b] {
                if row[m as usize] == NONE {
                    row[m as usize] = n as u32;
                    n += 1;
                }
            }
        }
        let words = motions / 64 + 2;
        if n.saturating_mul(words).saturating_mul(8) > BLOCKING_LIMIT_BYTES
            || n * words > NONE as usize
        {
            return None;
        }
        for r in row.iter_mut().filter(|r| **r != NONE) {
            *r *= words as u32;
        }
        let mut bits = vec![0u64; n * words];
        for (a, b) in pairs() {
            for (m, g) in [(a, b), (b, a)] {
                bits[row[m as usize] as usize + g as usize / 64] |= 1 << (g % 64);
            }
        }
        Some(Blocking { row, bits })
    }

    /// Bits `off .. off + 64` of the row at word offset `row` (bit `i` = bit `off + i`).
    #[inline]
    fn slice(&self, row: u32, off: u32) -> u64 {
        let w = row as usize + off as usize / 64;
        let sh = off % 64;
        // `(x << 1) << (63 - sh)` is `x << (64 - sh)`, and 0 when `sh` is 0.
        self.bits[w] >> sh | (self.bits[w + 1] << 1) << (63 - sh)
    }
}

/// Bit layout of a packed state key.
#[derive(Clone, Debug)]
struct Packing {
    /// Per robot: bits of loc, tgt (0 = none, l + 1), rt. Phase takes 3 bits.
    fields: Vec<(u32, u32, u32)>,
    key_len: usize,
}

fn bits_for(max: u64) -> u32 {
    64 - max.leading_zeros()
}

/// Writes bit fields little-endian into a byte slice.
struct BitWriter<'a> {
    out: &'a mut [u8],
    pos: usize,
    acc: u64,
    n: u32,
}

impl BitWriter<'_> {
    #[inline]
    fn put(&mut self, v: u64, bits: u32) {
        if bits == 0 {
            return;
        }
        // `bits` is at most 32 for robot fields and 64 for done words; split wide writes.
        if bits > 32 {
            self.put(v & 0xffff_ffff, 32);
            self.put(v >> 32, bits - 32);
            return;
        }
        self.acc |= (v & ((1u64 << bits) - 1)) << self.n;
        self.n += bits;
        while self.n >= 8 {
            self.out[self.pos] = self.acc as u8;
            self.pos += 1;
            self.acc >>= 8;
            self.n -= 8;
        }
    }

    fn finish(mut self) {
        if self.n > 0 {
            self.out[self.pos] = self.acc as u8;
            self.pos += 1;
        }
        for b in &mut self.out[self.pos..] {
            *b = 0;
        }
    }
}

struct BitReader<'a> {
    key: &'a [u8],
    pos: usize,
    acc: u64,
    n: u32,
}

impl BitReader<'_> {
    #[inline]
    fn get(&mut self, bits: u32) -> u64 {
        if bits == 0 {
            return 0;
        }
        if bits > 32 {
            let lo = self.get(32);
            return lo | self.get(bits - 32) << 32;
        }
        while self.n < bits {
            let b = self.key.get(self.pos).copied().unwrap_or(0);
            self.acc |= (b as u64) << self.n;
            self.pos += 1;
            self.n += 8;
        }
        let v = self.acc & ((1u64 << bits) - 1);
        self.acc >>= bits;
        self.n -= bits;
        v
    }
}

/// A reusable buffer of successor states with their probabilities.
#[derive(Clone, Debug, Default)]
pub struct Outcomes {
    states: Vec<State>,
    probs: Vec<f64>,
    len: usize,
    arriving: Vec<u32>,
    base: State,
}

impl Outcomes {
    pub fn new() -> Outcomes {
        Outcomes::default()
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Successor `i` and its probability.
    pub fn get(&self, i: usize) -> Option<(&State, f64)> {
        (i < self.len).then(|| (&self.states[i], self.probs[i]))
    }

    pub fn iter(&self) -> impl Iterator<Item = (&State, f64)> {
        self.states[..self.len].iter().zip(self.probs[..self.len].iter().copied())
    }

    fn slot(&mut self, base: &State) -> usize {
        if self.len == self.states.len() {
            self.states.push(base.clone());
            self.probs.push(0.0);
        } else {
            self.states[self.len].clone_from(base);
        }
        self.len += 1;
        self.len - 1
    }
}

/// The precomputed automaton of one cell.
#[derive(Clone, Debug)]
pub struct Automaton {
    spec: CellSpec,
    words: usize,
    robots: Vec<RobotTables>,
    /// `after` masks, `words` per task.
    after: Vec<u64>,
    has_after: Vec<bool>,
    /// Tasks with dependencies.
    with_after: Vec<u32>,
    /// Per robot, its reach set as a mask of the first 64 tasks.
    reach_word: Vec<u64>,
    /// All tasks, as a done mask.
    all_done: Vec<u64>,
    /// Local location of task t for robot r at `r * n_tasks + t` (`u16::MAX` if none).
    local: Vec<LocalLoc>,
    /// Shared by the automata of one relation ([`Automaton::with_interrupt`]): tens of
    /// megabytes on big cells.
    conflicts: Arc<ConflictTable>,
    /// The shield's per-location slices of the conflict relation (see [`Blocking`]).
    blocking: Option<Arc<Blocking>>,
    packing: Packing,
    /// First action id of each robot's assigns (see [`Automaton::action_id`]).
    assign_base: Vec<u32>,
    n_action_ids: u32,
    /// Test-only fault injection: the shield forgets the conflict relation.
    #[cfg(test)]
    pub(crate) fault_ignore_conflicts: bool,
    /// Test-only: always take the shield's general path.
    #[cfg(test)]
    pub(crate) force_general_shield: bool,
}

impl Automaton {
    /// Build the automaton; the spec must pass [`CellSpec::validate`].
    pub fn new(spec: &CellSpec) -> Result<Automaton, SpecError> {
        spec.validate()?;
        let n_tasks = spec.tasks.len();
        let n_robots = spec.robots.len();
        if n_robots >= (1 << 16) || n_tasks >= (1 << 31) {
            return Err(SpecError(format!("{n_robots} robots, {n_tasks} tasks: too many")));
        }
        let words = n_tasks.div_ceil(64).max(1);
        let mut robots = Vec::with_capacity(n_robots);
        let mut base = 0u64;
        let mut local = vec![LocalLoc::MAX; n_robots * n_tasks];
        let mut fields = Vec::with_capacity(n_robots);
        let mut assign_base = Vec::with_capacity(n_robots);
        let mut next_action = 1 + 2 * n_robots as u64;
        for (r, rs) in spec.robots.iter().enumerate() {
            let locs = rs.locations();
            let mut work = vec![0u32; locs];
            let mut task_of = vec![NONE; locs];
            for (k, &t) in rs.reach.iter().enumerate() {
                work[k + 1] = rs.work_ticks[k];
                task_of[k + 1] = t as u32;
                local[r * n_tasks + t] = (k + 1) as LocalLoc;
            }
            let max_rt = rs
                .move_ticks
                .iter()
                .chain(&rs.work_ticks)
                .chain([&rs.repair_ticks])
                .copied()
                .max()
                .unwrap_or(0);
            fields.push((
                bits_for(locs as u64 - 1),
                bits_for(locs as u64),
                bits_for(max_rt as u64),
            ));
            robots.push(RobotTables {
                locs,
                moves: rs.move_ticks.clone(),
                work,
                task_of,
                interrupt: rs.interrupt,
                repair: rs.repair_ticks,
                base: base as u32,
            });
            base += (locs * locs) as u64;
            assign_base.push(next_action as u32);
            next_action += rs.reach.len() as u64;
            if base > (NONE as u64) / 2 || next_action > (NONE as u64) / 2 {
                return Err(SpecError("too many motions for 32-bit motion ids".into()));
            }
        }
        let mut after = vec![0u64; n_tasks * words];
        let mut has_after = vec![false; n_tasks];
        for (t, task) in spec.tasks.iter().enumerate() {
            for &d in &task.after {
                after[t * words + d / 64] |= 1 << (d % 64);
                has_after[t] = true;
            }
        }
        let mut all_done = vec![0u64; words];
        for t in 0..n_tasks {
            all_done[t / 64] |= 1 << (t % 64);
        }
        let gid = |m: &Motion| {
            robots[m.robot].base + m.from as u32 * robots[m.robot].locs as u32 + m.to as u32
        };
        let pairs = || spec.conflicts.pairs().map(|(a, b)| (gid(&a), gid(&b)));
        let conflicts = Arc::new(ConflictTable::new(base as usize, pairs));
        let blocking = Blocking::new(&robots, base as usize, pairs).map(Arc::new);
        let bits: u64 =
            fields.iter().map(|&(a, b, c)| (a + b + c + 3) as u64).sum::<u64>() + n_tasks as u64;
        let packing = Packing { fields, key_len: bits.div_ceil(8).max(1) as usize };
        Ok(Automaton {
            spec: spec.clone(),
            words,
            robots,
            after,
            with_after: (0..n_tasks as u32).filter(|&t| has_after[t as usize]).collect(),
            reach_word: spec
                .robots
                .iter()
                .map(|r| r.reach.iter().filter(|&&t| t < 64).fold(0u64, |m, &t| m | 1 << t))
                .collect(),
            has_after,
            all_done,
            local,
            conflicts,
            blocking,
            packing,
            assign_base,
            n_action_ids: next_action as u32,
            #[cfg(test)]
            fault_ignore_conflicts: false,
            #[cfg(test)]
            force_general_shield: false,
        })
    }

    pub fn spec(&self) -> &CellSpec {
        &self.spec
    }

    /// The same cell with every robot's interruption probability `p` (in `[0, 1]`;
    /// `0` gives the deterministic cell the bounds and rollouts plan on): what
    /// [`Automaton::new`] builds from the spec with [`CellSpec::set_interrupt`], without
    /// building the conflict tables again (they are shared). The packing of states may
    /// differ from a fresh build's in nothing, since it depends on times only.
    pub fn with_interrupt(&self, p: f64) -> Automaton {
        let mut a = self.clone();
        a.spec.set_interrupt(p);
        for r in &mut a.robots {
            r.interrupt = p;
        }
        a
    }

    pub fn n_robots(&self) -> usize {
        self.robots.len()
    }

    pub fn n_tasks(&self) -> usize {
        self.spec.tasks.len()
    }

    pub fn tick_s(&self) -> f64 {
        self.spec.tick_s
    }

    /// The initial state: every robot idle at home, no task done.
    pub fn initial(&self) -> State {
        State { robots: vec![RobotState::INITIAL; self.robots.len()], done: vec![0; self.words] }
    }

    /// Put `s` back into the initial state (the `reset` after a completed cycle).
    pub fn reset(&self, s: &mut State) {
        s.robots.clear();
        s.robots.resize(self.robots.len(), RobotState::INITIAL);
        s.done.clear();
        s.done.resize(self.words, 0);
    }

    /// Global motion id of robot `r`'s motion `(a, b)`.
    #[inline]
    fn mid(&self, r: usize, a: LocalLoc, b: LocalLoc) -> u32 {
        let t = &self.robots[r];
        t.base + a as u32 * t.locs as u32 + b as u32
    }

    #[inline]
    fn current_mid(&self, r: usize, rs: &RobotState) -> u32 {
        let (a, b) = rs.motion();
        self.mid(r, a, b)
    }

    /// Whether robot `r`'s motion `m` conflicts with the current motion of any other
    /// robot.
    #[inline]
    fn conflicts_with_others(&self, s: &State, r: usize, m: u32) -> bool {
        #[cfg(test)]
        if self.fault_ignore_conflicts {
            return false;
        }
        let i = self.conflicts.idx[m as usize];
        if i == NONE {
            return false;
        }
        s.robots
            .iter()
            .enumerate()
            .any(|(o, os)| o != r && self.conflicts.test_row(i, m, self.current_mid(o, os)))
    }

    #[inline]
    fn done(&self, s: &State, t: usize) -> bool {
        s.done[t / 64] >> (t % 64) & 1 == 1
    }

    #[inline]
    fn deps_done(&self, s: &State, t: usize) -> bool {
        !self.has_after[t]
            || self.after[t * self.words..(t + 1) * self.words]
                .iter()
                .zip(&s.done)
                .all(|(a, d)| a & !d == 0)
    }

    /// Whether a robot other than `r` has task `t` as its target (moving to or working
    /// on it).
    #[inline]
    fn targeted_by_other(&self, s: &State, r: usize, t: u32) -> bool {
        s.robots.iter().enumerate().any(|(o, os)| {
            o != r
                && matches!(os.phase, Phase::Moving | Phase::Working)
                && os.tgt.is_some_and(|l| self.robots[o].task_of[l as usize] == t)
        })
    }

    /// With one word of tasks: the tasks not done, not the target of a robot, and with
    /// every dependency done.
    #[inline]
    fn open_tasks_word(&self, s: &State) -> u64 {
        let done = s.done[0];
        let mut targeted = 0u64;
        for (o, os) in s.robots.iter().enumerate() {
            if let (Phase::Moving | Phase::Working, Some(l)) = (os.phase, os.tgt) {
                let t = self.robots[o].task_of[l as usize];
                if t != NONE {
                    targeted |= 1 << t;
                }
            }
        }
        let mut open = self.all_done[0] & !done & !targeted;
        for &t in &self.with_after {
            if open >> t & 1 == 1 && self.after[t as usize] & !done != 0 {
                open &= !(1 << t);
            }
        }
        open
    }

    /// The targets robot `r` at location `a` may not move to because of another robot's
    /// current motion, as a mask over its local locations (bit `b`: motion `(a, b)`
    /// conflicts with the current motion of a robot other than `r`).
    #[inline]
    fn blocked_targets(&self, b: &Blocking, s: &State, r: usize, a: LocalLoc) -> u64 {
        #[cfg(test)]
        if self.fault_ignore_conflicts {
            return 0;
        }
        let tab = &self.robots[r];
        let off = tab.base + a as u32 * tab.locs as u32;
        let mut blocked = 0;
        for (o, os) in s.robots.iter().enumerate() {
            let row = b.row[self.current_mid(o, os) as usize];
            if o != r && row != NONE {
                blocked |= b.slice(row, off);
            }
        }
        blocked
    }

    /// Call `f` on every action the shield allows in `s`, in a fixed order (per robot:
    /// assigns by local location, then home or recover; `Advance` last). Stops early
    /// when `f` returns false.
    #[inline]
    pub fn for_each_allowed(&self, s: &State, f: impl FnMut(Action) -> bool) {
        #[cfg(test)]
        if self.force_general_shield {
            return self.for_each_allowed_general(s, f);
        }
        match &self.blocking {
            Some(b) if self.words == 1 && s.robots.len() <= SMALL_ROBOTS => {
                self.for_each_allowed_small(b, s, f)
            }
            _ => self.for_each_allowed_general(s, f),
        }
    }

    /// [`Automaton::for_each_allowed`] for the common cell: at most 64 tasks,
    /// [`SMALL_ROBOTS`] robots, and the [`Blocking`] table. One pass over the robots
    /// collects what the guards need (the row of each current motion, the targeted
    /// tasks, who waits for a decision); then each waiting robot ORs one slice per other
    /// robot and tests each candidate with one bit. It yields exactly the actions, in
    /// exactly the order, of the general path (a unit test walks both side by side).
    #[inline]
    fn for_each_allowed_small(&self, b: &Blocking, s: &State, mut f: impl FnMut(Action) -> bool) {
        let n = s.robots.len();
        let mut rows = [NONE; SMALL_ROBOTS];
        // Robots whose current motion conflicts with something, and robots that wait
        // for a decision (idle or broken), as bit masks.
        let (mut conflicting, mut waiting) = (0u32, 0u32);
        let mut targeted = 0u64;
        // Phases as bit sets (bit `phase as u32`), so that this loop, which sees every
        // robot on every call, has no branch on the phase: those mispredict.
        const MOVES: u32 = 1 << Phase::Moving as u32 | 1 << Phase::Returning as u32;
        const TARGETS: u32 = 1 << Phase::Moving as u32 | 1 << Phase::Working as u32;
        const WAITS: u32 = 1 << Phase::Idle as u32 | 1 << Phase::Broken as u32;
        for (o, (os, tab)) in s.robots.iter().zip(&self.robots).enumerate() {
            let p = os.phase as u32;
            let tgt = os.tgt.unwrap_or(os.loc);
            // The current motion, as [`RobotState::motion`].
            let to = if MOVES >> p & 1 == 1 { tgt } else { os.loc };
            let row = b.row[(tab.base + os.loc as u32 * tab.locs as u32 + to as u32) as usize];
            rows[o] = row;
            conflicting |= ((row != NONE) as u32) << o;
            waiting |= (WAITS >> p & 1) << o;
            // Moving to or working on a task: the task is targeted.
            let t = tab.task_of[tgt as usize];
            let targets = (TARGETS >> p & 1 == 1) & os.tgt.is_some() & (t != NONE);
            targeted |= (targets as u64) << (t & 63);
        }
        let any_busy = waiting.count_ones() as usize != n;
        if waiting != 0 {
            #[cfg(test)]
            let ignore = self.fault_ignore_conflicts;
            #[cfg(not(test))]
            let ignore = false;
            let done = s.done[0];
            let mut open = self.all_done[0] & !done & !targeted;
            for &t in &self.with_after {
                if open >> t & 1 == 1 && self.after[t as usize] & !done != 0 {
                    open &= !(1 << t);
                }
            }
            let mut w = waiting;
            while w != 0 {
                let r = w.trailing_zeros() as usize;
                w &= w - 1;
                let (rs, tab) = (&s.robots[r], &self.robots[r]);
                let off = tab.base + rs.loc as u32 * tab.locs as u32;
                let mut blocked = 0u64;
                let mut c = conflicting & !(1 << r);
                while c != 0 && !ignore {
                    let o = c.trailing_zeros() as usize;
                    c &= c - 1;
                    blocked |= b.slice(rows[o], off);
                }
                let robot = r as u32;
                if rs.phase == Phase::Broken {
                    if blocked & 1 == 0 && !f(Action::Recover { robot }) {
                        return;
                    }
                    continue;
                }
                // The candidates' tests first, without branches, then the allowed ones.
                let local = &self.local[r * self.n_tasks()..(r + 1) * self.n_tasks()];
                let (mut m, mut ok) = (self.reach_word[r] & open, 0u64);
                while m != 0 {
                    let t = m.trailing_zeros();
                    m &= m - 1;
                    ok |= (!blocked >> local[t as usize] & 1) << t;
                }
                while ok != 0 {
                    let t = ok.trailing_zeros();
                    ok &= ok - 1;
                    if !f(Action::Assign { robot, task: t }) {
                        return;
                    }
                }
                if rs.loc != HOME && blocked & 1 == 0 && !f(Action::Home { robot }) {
                    return;
                }
            }
        }
        if any_busy {
            f(Action::Advance);
        }
    }

    /// [`Automaton::for_each_allowed`] for any cell.
    fn for_each_allowed_general(&self, s: &State, mut f: impl FnMut(Action) -> bool) {
        let mut any_busy = false;
        // With at most 64 tasks the assignable tasks are one word, computed once.
        let mut open: Option<u64> = None;
        for (r, rs) in s.robots.iter().enumerate() {
            let tab = &self.robots[r];
            if rs.phase.is_busy() {
                any_busy = true;
                continue;
            }
            // Bit b set: motion (loc, b) conflicts with another robot's current motion;
            // `None` without the table, when each candidate is tested on its own.
            let blocked = self.blocking.as_ref().map(|b| self.blocked_targets(b, s, r, rs.loc));
            let free = |k: LocalLoc| match blocked {
                Some(m) => m >> k & 1 == 0,
                None => !self.conflicts_with_others(s, r, self.mid(r, rs.loc, k)),
            };
            match rs.phase {
                Phase::Idle if self.words == 1 => {
                    let open = *open.get_or_insert_with(|| self.open_tasks_word(s));
                    let mut m = self.reach_word[r] & open;
                    while m != 0 {
                        let t = m.trailing_zeros();
                        m &= m - 1;
                        if !free(self.local[r * self.n_tasks() + t as usize]) {
                            continue;
                        }
                        if !f(Action::Assign { robot: r as u32, task: t }) {
                            return;
                        }
                    }
                    if rs.loc != HOME && free(HOME) && !f(Action::Home { robot: r as u32 }) {
                        return;
                    }
                }
                Phase::Idle => {
                    for k in 1..tab.locs {
                        let t = tab.task_of[k];
                        if self.done(s, t as usize)
                            || !self.deps_done(s, t as usize)
                            || self.targeted_by_other(s, r, t)
                            || !free(k as LocalLoc)
                        {
                            continue;
                        }
                        if !f(Action::Assign { robot: r as u32, task: t }) {
                            return;
                        }
                    }
                    if rs.loc != HOME && free(HOME) && !f(Action::Home { robot: r as u32 }) {
                        return;
                    }
                }
                Phase::Broken => {
                    if free(HOME) && !f(Action::Recover { robot: r as u32 }) {
                        return;
                    }
                }
                Phase::Moving | Phase::Working | Phase::Returning | Phase::Repairing => {}
            }
        }
        if any_busy {
            f(Action::Advance);
        }
    }

    /// The shield: the actions allowed in `s`, written into `out` (cleared first).
    ///
    /// It reads each robot's phase, location and target and the done set, never the
    /// ticks left (`rt`): the guards of SEMANTICS.md speak of phases and current motions
    /// only. So it is also the shield of a state observed from a real cell, where a
    /// motion lasts until the cell reports its end and no clock is known
    /// ([`crate::control::executor`]); `shield_ignores_ticks_left` tests this.
    pub fn allowed(&self, s: &State, out: &mut Vec<Action>) {
        out.clear();
        self.for_each_allowed(s, |a| {
            out.push(a);
            true
        });
    }

    /// Whether the shield allows `a` in `s`.
    pub fn is_allowed(&self, s: &State, a: Action) -> bool {
        let mut found = false;
        self.for_each_allowed(s, |b| {
            found = a == b;
            !found
        });
        found
    }

    /// Whether the shield allows `a` in `s`: the same answer as
    /// [`Automaton::is_allowed`] (a unit test compares them on every action in many
    /// states), from the guard of `a` alone, without going through the other actions.
    /// For callers that ask about a few actions of a large cell.
    pub fn allows(&self, s: &State, a: Action) -> bool {
        match a {
            Action::Assign { robot, task } => {
                let (r, t) = (robot as usize, task as usize);
                if r >= self.robots.len() || t >= self.n_tasks() {
                    return false;
                }
                let rs = &s.robots[r];
                let l = self.local[r * self.n_tasks() + t];
                rs.phase == Phase::Idle
                    && l != LocalLoc::MAX
                    && !self.done(s, t)
                    && self.deps_done(s, t)
                    && !self.targeted_by_other(s, r, task)
                    && !self.conflicts_with_others(s, r, self.mid(r, rs.loc, l))
            }
            Action::Home { robot } | Action::Recover { robot } => {
                let r = robot as usize;
                let Some(rs) = s.robots.get(r) else {
                    return false;
                };
                let phase_ok = match a {
                    Action::Home { .. } => rs.phase == Phase::Idle && rs.loc != HOME,
                    _ => rs.phase == Phase::Broken,
                };
                phase_ok && !self.conflicts_with_others(s, r, self.mid(r, rs.loc, HOME))
            }
            Action::Advance => s.robots.iter().any(|r| r.phase.is_busy()),
        }
    }

    /// Whether some action is allowed in `s`.
    pub fn any_allowed(&self, s: &State) -> bool {
        let mut any = false;
        self.for_each_allowed(s, |_| {
            any = true;
            false
        });
        any
    }

    /// Every task done and every robot idle at home.
    pub fn cycle_completed(&self, s: &State) -> bool {
        // Word by word rather than `==` on the vectors, which calls `memcmp`: this runs
        // once per simulation step.
        s.done.len() == self.all_done.len()
            && s.done.iter().zip(&self.all_done).all(|(d, a)| d == a)
            && s.robots.iter().all(|r| r.phase == Phase::Idle && r.loc == HOME)
    }

    /// No action allowed and the cycle not complete.
    pub fn is_deadlock(&self, s: &State) -> bool {
        !self.cycle_completed(s) && !self.any_allowed(s)
    }

    /// The `collision` label: the current motions of two robots conflict. Computed
    /// from the conflict relation alone, independently of the shield's guards.
    pub fn collision(&self, s: &State) -> bool {
        let n = s.robots.len();
        (0..n).any(|a| {
            let ma = self.current_mid(a, &s.robots[a]);
            (a + 1..n).any(|b| self.conflicts.test(ma, self.current_mid(b, &s.robots[b])))
        })
    }

    /// The `done(t)` label.
    pub fn label_done(&self, s: &State, t: usize) -> bool {
        s.is_done(t)
    }

    /// Robot `r` is broken, returning or repairing.
    pub fn label_interrupted(&self, s: &State, r: usize) -> bool {
        s.robot(r).is_some_and(|x| x.phase.is_interrupted())
    }

    pub fn label_idle(&self, s: &State, r: usize) -> bool {
        s.robot(r).is_some_and(|x| x.phase == Phase::Idle)
    }

    /// Moving, working, returning or repairing.
    pub fn label_busy(&self, s: &State, r: usize) -> bool {
        s.robot(r).is_some_and(|x| x.phase.is_busy())
    }

    /// `loc_r == loc` (local location).
    pub fn label_at(&self, s: &State, r: usize, loc: LocalLoc) -> bool {
        s.robot(r).is_some_and(|x| x.loc == loc)
    }

    /// Apply a scheduler action (`Assign`, `Home`, `Recover`) in place. Guards are not
    /// checked: take actions from the shield. `Advance` is not applied here (it is
    /// random): use [`Automaton::advance_sample`] or [`Automaton::advance_outcomes`], or
    /// [`Automaton::step`]. Returns false (and leaves `s` as it was) for `Advance` or an
    /// action naming a robot or task the cell does not have.
    pub fn apply(&self, s: &mut State, a: Action) -> bool {
        match a {
            Action::Assign { robot, task } => {
                let (r, t) = (robot as usize, task as usize);
                if r >= self.robots.len() || t >= self.n_tasks() {
                    return false;
                }
                let l = self.local[r * self.n_tasks() + t];
                if l == LocalLoc::MAX {
                    return false;
                }
                let tab = &self.robots[r];
                let rs = &mut s.robots[r];
                rs.rt = tab.moves[rs.loc as usize * tab.locs + l as usize];
                rs.tgt = Some(l);
                rs.phase = Phase::Moving;
                true
            }
            Action::Home { robot } | Action::Recover { robot } => {
                let r = robot as usize;
                let Some(tab) = self.robots.get(r) else {
                    return false;
                };
                let rs = &mut s.robots[r];
                rs.rt = tab.moves[rs.loc as usize * tab.locs];
                rs.tgt = Some(HOME);
                rs.phase =
                    if matches!(a, Action::Home { .. }) { Phase::Moving } else { Phase::Returning };
                true
            }
            Action::Advance => false,
        }
    }

    /// Take action `a` in place, drawing interruptions from `rng`; returns the ticks
    /// that passed (0 for anything but `Advance`).
    #[inline]
    pub fn step<R: Rng + ?Sized>(&self, s: &mut State, a: Action, rng: &mut R) -> u32 {
        match a {
            Action::Advance => self.advance_sample(s, rng),
            _ => {
                self.apply(s, a);
                0
            }
        }
    }

    /// Let time pass by `dt` and finish every deterministic phase; robots that arrive at
    /// a task are left with `rt == 0` in `Moving` for the caller to decide. Returns dt.
    #[inline]
    fn advance_time(&self, s: &mut State) -> u32 {
        let dt = s.robots.iter().filter(|r| r.phase.is_busy()).map(|r| r.rt).min().unwrap_or(0);
        for r in s.robots.iter_mut() {
            if r.phase.is_busy() {
                r.rt -= dt;
            }
        }
        dt
    }

    /// Finish robot `r`'s phase (its `rt` is 0), and at once every following phase of
    /// zero ticks. `interrupted` decides an arrival at a task.
    #[inline]
    fn finish(&self, s: &mut State, r: usize, interrupted: bool) {
        let tab = &self.robots[r];
        let rs = &mut s.robots[r];
        loop {
            match rs.phase {
                Phase::Moving => match rs.tgt {
                    Some(l) if l != HOME => {
                        rs.loc = l;
                        if interrupted {
                            rs.phase = Phase::Broken;
                            rs.tgt = None;
                            rs.rt = 0;
                            return;
                        }
                        rs.phase = Phase::Working;
                        rs.rt = tab.work[l as usize];
                    }
                    _ => {
                        rs.loc = HOME;
                        rs.phase = Phase::Idle;
                        rs.tgt = None;
                        rs.rt = 0;
                    }
                },
                Phase::Working => {
                    let t = tab.task_of[rs.loc as usize] as usize;
                    s.done[t / 64] |= 1 << (t % 64);
                    rs.phase = Phase::Idle;
                    rs.tgt = None;
                    rs.rt = 0;
                }
                Phase::Returning => {
                    rs.loc = HOME;
                    rs.phase = Phase::Repairing;
                    rs.rt = tab.repair;
                }
                Phase::Repairing => {
                    rs.phase = Phase::Idle;
                    rs.tgt = None;
                    rs.rt = 0;
                }
                Phase::Idle | Phase::Broken => return,
            }
            if rs.rt > 0 || !rs.phase.is_busy() {
                return;
            }
        }
    }

    /// Whether robot `rs` is finishing a move to a task (an arrival that may be
    /// interrupted).
    #[inline]
    fn arriving(rs: &RobotState) -> bool {
        rs.phase == Phase::Moving && rs.rt == 0 && rs.tgt.is_some_and(|l| l != HOME)
    }

    /// `advance`, sampling interruptions from `rng` (one draw per arriving robot whose
    /// interruption probability is strictly between 0 and 1, in robot order). Returns dt.
    pub fn advance_sample<R: Rng + ?Sized>(&self, s: &mut State, rng: &mut R) -> u32 {
        // Written without branches on the phase (they mispredict): idle and broken
        // robots count as `u64::MAX` ticks left and lose 0 ticks.
        let dt = s
            .robots
            .iter()
            .map(|r| if r.phase.is_busy() { r.rt as u64 } else { u64::MAX })
            .min()
            .filter(|&d| d != u64::MAX)
            .unwrap_or(0) as u32;
        // One pass: finishing robot r's phase touches only robot r and the done set, so
        // time may pass for the next robot after r has finished.
        for r in 0..s.robots.len() {
            let rs = &mut s.robots[r];
            let busy = rs.phase.is_busy();
            rs.rt -= if busy { dt } else { 0 };
            if !busy || rs.rt != 0 {
                continue;
            }
            let interrupted = Self::arriving(rs) && {
                let p = self.robots[r].interrupt;
                if p <= 0.0 {
                    false
                } else if p >= 1.0 {
                    true
                } else {
                    rng.random::<f64>() < p
                }
            };
            self.finish(s, r, interrupted);
        }
        dt
    }

    /// `advance` as a distribution: every successor of `s` with its probability, into
    /// `out`. Returns dt. Branches differ in at least one arriving robot being broken
    /// in one and not in the other, so successors are pairwise distinct and nothing
    /// needs merging; zero-probability branches are not listed.
    pub fn advance_outcomes(&self, s: &State, out: &mut Outcomes) -> Result<u32, TooManyBranches> {
        out.len = 0;
        out.arriving.clear();
        let mut base = std::mem::take(&mut out.base);
        base.clone_from(s);
        let dt = self.advance_time(&mut base);
        for r in 0..base.robots.len() {
            let rs = &base.robots[r];
            if !rs.phase.is_busy() || rs.rt != 0 {
                continue;
            }
            let p = self.robots[r].interrupt;
            let arriving = Self::arriving(rs);
            if arriving && p > 0.0 && p < 1.0 {
                out.arriving.push(r as u32);
            } else {
                self.finish(&mut base, r, arriving && p >= 1.0);
            }
        }
        let k = out.arriving.len();
        let result = if k > MAX_JOINT_ARRIVALS {
            Err(TooManyBranches { arriving: k })
        } else {
            let arriving = std::mem::take(&mut out.arriving);
            for mask in 0u32..(1 << k) {
                let i = out.slot(&base);
                let mut p = 1.0;
                for (bit, &r) in arriving.iter().enumerate() {
                    let hit = mask >> bit & 1 == 1;
                    let q = self.robots[r as usize].interrupt;
                    p *= if hit { q } else { 1.0 - q };
                    self.finish(&mut out.states[i], r as usize, hit);
                }
                out.probs[i] = p;
            }
            out.arriving = arriving;
            Ok(dt)
        };
        out.base = base;
        result
    }

    /// Length in bytes of a packed state key.
    pub fn key_len(&self) -> usize {
        self.packing.key_len
    }

    /// Pack `s` into `out` (`key_len()` bytes): the key identifies the state.
    pub fn pack(&self, s: &State, out: &mut [u8]) {
        let mut w = BitWriter { out, pos: 0, acc: 0, n: 0 };
        for (rs, &(lb, tb, rb)) in s.robots.iter().zip(&self.packing.fields) {
            w.put(rs.loc as u64, lb);
            w.put(rs.tgt.map_or(0, |t| t as u64 + 1), tb);
            w.put(rs.phase as u64, 3);
            w.put(rs.rt as u64, rb);
        }
        let n = self.n_tasks();
        for (i, &d) in s.done.iter().enumerate() {
            let bits = (n - i * 64).min(64) as u32;
            w.put(d, bits);
        }
        w.finish();
    }

    /// The packed key of `s` as a new vector.
    pub fn key(&self, s: &State) -> Vec<u8> {
        let mut k = vec![0; self.key_len()];
        self.pack(s, &mut k);
        k
    }

    /// Unpack a key made by [`Automaton::pack`] into `s`.
    pub fn unpack(&self, key: &[u8], s: &mut State) {
        let mut rd = BitReader { key, pos: 0, acc: 0, n: 0 };
        s.robots.resize(self.robots.len(), RobotState::INITIAL);
        for (rs, &(lb, tb, rb)) in s.robots.iter_mut().zip(&self.packing.fields) {
            rs.loc = rd.get(lb) as LocalLoc;
            rs.tgt = match rd.get(tb) {
                0 => None,
                t => Some((t - 1) as LocalLoc),
            };
            rs.phase = Phase::ALL.get(rd.get(3) as usize).copied().unwrap_or(Phase::Idle);
            rs.rt = rd.get(rb) as u32;
        }
        s.done.resize(self.words, 0);
        let n = self.n_tasks();
        for i in 0..self.words {
            let bits = (n.saturating_sub(i * 64)).min(64) as u32;
            s.done[i] = rd.get(bits);
        }
    }

    /// Number of distinct action ids (see [`Automaton::action_id`]).
    pub fn n_action_ids(&self) -> u32 {
        self.n_action_ids
    }

    /// A dense id of an action: `Advance` = 0, `Home(r)` = 1 + r, `Recover(r)` =
    /// 1 + R + r, assigns of robot r follow in reach order. `None` for an action that
    /// names a robot or task the cell does not have.
    pub fn action_id(&self, a: Action) -> Option<u32> {
        let nr = self.robots.len() as u32;
        match a {
            Action::Advance => Some(0),
            Action::Home { robot } => (robot < nr).then_some(1 + robot),
            Action::Recover { robot } => (robot < nr).then_some(1 + nr + robot),
            Action::Assign { robot, task } => {
                let r = robot as usize;
                if r >= self.robots.len() || task as usize >= self.n_tasks() {
                    return None;
                }
                let l = self.local[r * self.n_tasks() + task as usize];
                (l != LocalLoc::MAX).then(|| self.assign_base[r] + l as u32 - 1)
            }
        }
    }

    /// The action with id `id`.
    pub fn action_of(&self, id: u32) -> Option<Action> {
        let nr = self.robots.len() as u32;
        if id == 0 {
            return Some(Action::Advance);
        }
        if id <= nr {
            return Some(Action::Home { robot: id - 1 });
        }
        if id <= 2 * nr {
            return Some(Action::Recover { robot: id - 1 - nr });
        }
        if id >= self.n_action_ids {
            return None;
        }
        let r = self.assign_base.partition_point(|&b| b <= id) - 1;
        let k = (id - self.assign_base[r]) as usize;
        Some(Action::Assign { robot: r as u32, task: self.robots[r].task_of[k + 1] })
    }

    /// A readable name of an action, with robot and task names.
    pub fn action_name(&self, a: Action) -> String {
        let rn = |r: u32| self.spec.robots.get(r as usize).map_or("?", |x| x.name.as_str());
        match a {
            Action::Assign { robot, task } => {
                let tn = self.spec.tasks.get(task as usize).map_or("?", |x| x.name.as_str());
                format!("assign({}, {})", rn(robot), tn)
            }
            Action::Home { robot } => format!("home({})", rn(robot)),
            Action::Recover { robot } => format!("recover({})", rn(robot)),
            Action::Advance => "advance".into(),
        }
    }

    /// The global task robot `r` is at in `s`, if it is at a task.
    pub fn task_at(&self, s: &State, r: usize) -> Option<usize> {
        let rs = s.robot(r)?;
        let t = self.robots[r].task_of[rs.loc as usize];
        (t != NONE).then_some(t as usize)
    }

    /// The global task of robot `r`'s target in `s`, if it is a task.
    pub fn target_task(&self, s: &State, r: usize) -> Option<usize> {
        let rs = s.robot(r)?;
        let t = self.robots[r].task_of[rs.tgt? as usize];
        (t != NONE).then_some(t as usize)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::model::spec::{Conflicts, RobotSpec, TaskSpec};

    /// One robot, tasks given by `work`, symmetric moves `home <-> k` = `home_ticks[k]`,
    /// between tasks the sum.
    pub(crate) fn robot(
        name: &str,
        reach: Vec<usize>,
        home: &[u32],
        work: Vec<u32>,
        p: f64,
        repair: u32,
    ) -> RobotSpec {
        let l = reach.len() + 1;
        let mut move_ticks = vec![0; l * l];
        let d = |k: usize| if k == 0 { 0 } else { home[k - 1] };
        for a in 0..l {
            for b in 0..l {
                if a != b {
                    move_ticks[a * l + b] =
                        if a == 0 || b == 0 { d(a) + d(b) } else { d(a) + d(b) - 1 };
                }
            }
        }
        RobotSpec {
            name: name.into(),
            reach,
            move_ticks,
            work_ticks: work,
            interrupt: p,
            repair_ticks: repair,
        }
    }

    pub(crate) fn tasks(n: usize) -> Vec<TaskSpec> {
        (0..n).map(|t| TaskSpec { name: format!("t{t}"), after: vec![] }).collect()
    }

    /// Two robots that can both do both tasks; declared conflicts between robot A at
    /// task 0 and robot B at task 1 (every motion ending there); task 1 does not wait
    /// for task 0 (they may run at once when not in conflict). Shared by the monitor's
    /// and the executor's tests.
    pub(crate) fn conflicting() -> CellSpec {
        let ends =
            |r: usize, at: LocalLoc| (0..3).map(move |from| Motion { robot: r, from, to: at });
        let conflicts = ends(0, 1).flat_map(|a| ends(1, 2).map(move |b| (a, b)));
        let mut spec = CellSpec {
            name: "conflicting".into(),
            tick_s: 0.5,
            robots: vec![
                robot("A", vec![0, 1], &[2, 3], vec![4, 1], 0.2, 3),
                robot("B", vec![0, 1], &[3, 2], vec![1, 4], 0.2, 3),
            ],
            tasks: tasks(2),
            conflicts: Conflicts::new(),
        };
        spec.add_conflicts(conflicts).unwrap();
        spec
    }

    fn two_robots() -> CellSpec {
        let mut spec = CellSpec {
            name: "two".into(),
            tick_s: 0.1,
            robots: vec![
                robot("A", vec![0, 1], &[3, 4], vec![2, 5], 0.25, 7),
                robot("B", vec![1, 2], &[2, 6], vec![1, 3], 0.0, 0),
            ],
            tasks: {
                let mut t = tasks(3);
                t[2].after = vec![0];
                t
            },
            conflicts: Conflicts::new(),
        };
        spec.add_conflicts([(
            Motion { robot: 0, from: 0, to: 2 },
            Motion { robot: 1, from: 1, to: 1 },
        )])
        .unwrap();
        spec
    }

    #[test]
    fn pack_roundtrip_and_action_ids() {
        let a = Automaton::new(&two_robots()).unwrap();
        let mut s = a.initial();
        let mut rng = rand_pcg::Pcg64::new(1, 2);
        let mut acts = Vec::new();
        let mut back = a.initial();
        for _ in 0..200 {
            if a.cycle_completed(&s) {
                a.reset(&mut s);
            }
            let k = a.key(&s);
            a.unpack(&k, &mut back);
            assert_eq!(back, s);
            a.allowed(&s, &mut acts);
            assert!(!acts.is_empty());
            for &x in &acts {
                let id = a.action_id(x).unwrap();
                assert_eq!(a.action_of(id), Some(x));
            }
            let x = acts[rng.random_range(0..acts.len())];
            a.step(&mut s, x, &mut rng);
        }
    }

    #[test]
    fn dependencies_and_targets_guard_assigns() {
        let a = Automaton::new(&two_robots()).unwrap();
        let mut s = a.initial();
        let mut acts = Vec::new();
        a.allowed(&s, &mut acts);
        // Task 2 waits for task 0; nothing is busy, so no advance.
        assert_eq!(
            acts,
            vec![
                Action::Assign { robot: 0, task: 0 },
                Action::Assign { robot: 0, task: 1 },
                Action::Assign { robot: 1, task: 1 },
            ]
        );
        a.apply(&mut s, Action::Assign { robot: 0, task: 1 });
        a.allowed(&s, &mut acts);
        // B may not take task 1 now, and B standing at home does not conflict.
        assert_eq!(acts, vec![Action::Advance]);
    }

    #[test]
    fn declared_conflict_blocks_the_assign() {
        let a = Automaton::new(&two_robots()).unwrap();
        let mut s = a.initial();
        let mut rng = rand_pcg::Pcg64::new(3, 4);
        a.apply(&mut s, Action::Assign { robot: 1, task: 1 });
        let dt = a.step(&mut s, Action::Advance, &mut rng);
        assert_eq!(dt, 2);
        assert_eq!(s.robot(1).unwrap().phase, Phase::Working);
        // B stands at task 1 (its local 1); A's motion home -> task 1 (local 2) conflicts.
        assert!(!a.is_allowed(&s, Action::Assign { robot: 0, task: 1 }));
        assert!(a.is_allowed(&s, Action::Assign { robot: 0, task: 0 }));
        assert!(!a.collision(&s));
    }

    #[test]
    fn outcomes_split_on_interruption() {
        let a = Automaton::new(&two_robots()).unwrap();
        let mut s = a.initial();
        a.apply(&mut s, Action::Assign { robot: 0, task: 0 });
        let mut out = Outcomes::new();
        let dt = a.advance_outcomes(&s, &mut out).unwrap();
        assert_eq!(dt, 3);
        assert_eq!(out.len(), 2);
        let (ok, p) = out.get(0).unwrap();
        assert_eq!(ok.robot(0).unwrap().phase, Phase::Working);
        assert!((p - 0.75).abs() < 1e-15);
        let (bad, q) = out.get(1).unwrap();
        assert_eq!(bad.robot(0).unwrap().phase, Phase::Broken);
        assert_eq!(bad.robot(0).unwrap().loc, 1);
        assert!((q - 0.25).abs() < 1e-15);
    }

    #[test]
    fn zero_tick_phases_finish_at_once() {
        // B works 0 ticks on nothing here; use repair 0: returning finishes straight to idle.
        let mut spec = two_robots();
        spec.robots[1].interrupt = 1.0;
        spec.robots[1].work_ticks = vec![0, 0];
        let a = Automaton::new(&spec).unwrap();
        let mut s = a.initial();
        let mut rng = rand_pcg::Pcg64::new(5, 6);
        a.apply(&mut s, Action::Assign { robot: 1, task: 2 });
        a.step(&mut s, Action::Advance, &mut rng);
        assert_eq!(s.robot(1).unwrap().phase, Phase::Broken);
        a.apply(&mut s, Action::Recover { robot: 1 });
        a.step(&mut s, Action::Advance, &mut rng);
        assert_eq!(*s.robot(1).unwrap(), RobotState::INITIAL);
        spec.robots[1].interrupt = 0.0;
        let a = Automaton::new(&spec).unwrap();
        let mut s = a.initial();
        a.apply(&mut s, Action::Assign { robot: 1, task: 1 });
        a.step(&mut s, Action::Advance, &mut rng);
        assert!(s.is_done(1));
        assert_eq!(s.robot(1).unwrap().phase, Phase::Idle);
        assert_eq!(s.robot(1).unwrap().loc, 1);
    }

    /// The shield does not read the ticks left: on random walks through dense cells,
    /// every state allows the same actions as the same state with other `rt` values
    /// (zero, one, or random), which is what the executor's observed states rely on.
    #[test]
    fn shield_ignores_ticks_left() {
        for spec in [two_robots(), dense_cell(5, 4, 12, 0.44), dense_cell(6, 3, 70, 0.02)] {
            let a = Automaton::new(&spec).unwrap();
            let mut general = a.clone();
            general.force_general_shield = true;
            let mut rng = rand_pcg::Pcg64::new(13, 14);
            let (mut s, mut x, mut y) = (a.initial(), vec![], vec![]);
            let mut busy_seen = 0;
            for _ in 0..5_000 {
                a.allowed(&s, &mut x);
                for variant in 0..3 {
                    let mut t = s.clone();
                    for r in 0..t.robots().len() {
                        let mut rs = t.robots()[r];
                        if rs.phase.is_busy() {
                            busy_seen += 1;
                            rs.rt = match variant {
                                0 => 0,
                                1 => 1,
                                _ => rng.random_range(0..1000),
                            };
                        }
                        assert!(t.set_robot(r, rs));
                    }
                    for aut in [&a, &general] {
                        aut.allowed(&t, &mut y);
                        assert_eq!(x, y, "{}: {s:?} vs {t:?}", spec.name);
                    }
                }
                if a.cycle_completed(&s) || x.is_empty() {
                    a.reset(&mut s);
                    continue;
                }
                let act = x[rng.random_range(0..x.len())];
                a.step(&mut s, act, &mut rng);
            }
            assert!(busy_seen > 1000, "{}: {busy_seen}", spec.name);
        }
    }

    /// A random cell with dense conflicts (about `density` of the motion pairs of
    /// different robots), dependencies on earlier tasks, and interruptions.
    pub(crate) fn dense_cell(seed: u64, robots: usize, n_tasks: usize, density: f64) -> CellSpec {
        let mut rng = rand_pcg::Pcg64::new(seed as u128, 7);
        let mut specs = Vec::new();
        for r in 0..robots {
            let mut reach: Vec<usize> =
                (0..n_tasks).filter(|&t| t % robots == r || rng.random::<f64>() < 0.5).collect();
            reach.dedup();
            let home: Vec<u32> = reach.iter().map(|_| rng.random_range(1..6)).collect();
            let work = reach.iter().map(|_| rng.random_range(0..4)).collect();
            specs.push(robot(&format!("R{r}"), reach, &home, work, 0.1, 3));
        }
        let mut tasks = tasks(n_tasks);
        for (t, task) in tasks.iter_mut().enumerate().skip(1) {
            if rng.random::<f64>() < 0.2 {
                task.after = vec![rng.random_range(0..t)];
            }
        }
        let mut conflicts = Vec::new();
        let motions = |r: usize| {
            let l = specs[r].locations() as LocalLoc;
            (0..l).flat_map(move |a| (0..l).map(move |b| Motion { robot: r, from: a, to: b }))
        };
        for a in 0..robots {
            for b in a + 1..robots {
                for ma in motions(a) {
                    for mb in motions(b) {
                        if rng.random::<f64>() < density {
                            conflicts.push((ma, mb));
                        }
                    }
                }
            }
        }
        let conflicts = Conflicts::from_pairs(&specs, conflicts).unwrap();
        CellSpec { name: "dense".into(), tick_s: 0.1, robots: specs, tasks, conflicts }
    }

    /// The shield's one-pass path, its general path with the [`Blocking`] table and its
    /// general path with pair tests yield the same actions in the same order, on random
    /// walks through dense cells (small, 4 x 12 as the underbody cell, more than 64
    /// tasks, and robots with more than 64 locations).
    #[test]
    fn shield_paths_agree() {
        let cells = [
            two_robots(),
            dense_cell(1, 4, 12, 0.44),
            dense_cell(2, 4, 12, 0.05),
            dense_cell(3, 3, 70, 0.02),
            dense_cell(4, 2, 140, 0.001),
        ];
        for spec in &cells {
            let fast = Automaton::new(spec).unwrap();
            let mut general = fast.clone();
            general.force_general_shield = true;
            let mut pairs = general.clone();
            pairs.blocking = None;
            let mut rng = rand_pcg::Pcg64::new(11, 12);
            let (mut s, mut a, mut b, mut c) = (fast.initial(), vec![], vec![], vec![]);
            let (mut choices, mut deadlocks) = (0, 0);
            for _ in 0..20_000 {
                fast.allowed(&s, &mut a);
                general.allowed(&s, &mut b);
                pairs.allowed(&s, &mut c);
                assert_eq!(a, b, "{}: {s:?}", spec.name);
                assert_eq!(a, c, "{}: {s:?}", spec.name);
                assert_eq!(!a.is_empty(), fast.any_allowed(&s));
                if fast.cycle_completed(&s) || a.is_empty() {
                    deadlocks += a.is_empty() as usize;
                    fast.reset(&mut s);
                    continue;
                }
                // The guard of one action alone says the same.
                for id in 0..fast.n_action_ids() {
                    let x = fast.action_of(id).unwrap();
                    assert_eq!(fast.allows(&s, x), a.contains(&x), "{}: {x:?} in {s:?}", spec.name);
                }
                assert_eq!(fast.allows(&s, Action::Advance), a.contains(&Action::Advance));
                choices += a.len();
                let x = a[rng.random_range(0..a.len())];
                assert!(fast.is_allowed(&s, x));
                fast.step(&mut s, x, &mut rng);
            }
            assert!(choices > 20_000, "{}: {choices} choices, {deadlocks} deadlocks", spec.name);
        }
    }

    /// `with_interrupt` gives the automaton a fresh build of the changed spec gives: the
    /// same actions and the same outcomes with the same probabilities, on random walks
    /// (sampled with the original's interruptions, so that broken robots are seen too).
    #[test]
    fn with_interrupt_equals_a_fresh_build() {
        for spec in [two_robots(), dense_cell(7, 4, 12, 0.3)] {
            let a = Automaton::new(&spec).unwrap();
            for p in [0.0, 0.5, 1.0] {
                let shared = a.with_interrupt(p);
                let mut changed = spec.clone();
                changed.set_interrupt(p);
                let fresh = Automaton::new(&changed).unwrap();
                assert_eq!(shared.spec(), fresh.spec());
                let mut rng = rand_pcg::Pcg64::new(3, 4);
                let (mut s, mut x, mut y) = (a.initial(), vec![], vec![]);
                let (mut ox, mut oy) = (Outcomes::new(), Outcomes::new());
                for _ in 0..3_000 {
                    shared.allowed(&s, &mut x);
                    fresh.allowed(&s, &mut y);
                    assert_eq!(x, y);
                    assert_eq!(shared.key(&s), fresh.key(&s));
                    if a.cycle_completed(&s) || x.is_empty() {
                        a.reset(&mut s);
                        continue;
                    }
                    let act = x[rng.random_range(0..x.len())];
                    if act == Action::Advance {
                        let dx = shared.advance_outcomes(&s, &mut ox).unwrap();
                        let dy = fresh.advance_outcomes(&s, &mut oy).unwrap();
                        assert_eq!(dx, dy);
                        let vx: Vec<_> = ox.iter().map(|(t, q)| (t.clone(), q)).collect();
                        let vy: Vec<_> = oy.iter().map(|(t, q)| (t.clone(), q)).collect();
                        assert_eq!(vx, vy);
                    }
                    a.step(&mut s, act, &mut rng);
                }
            }
        }
    }
}
