//! The cell as the runtime sees it: plain numbers, no syntax.
//!
//! The compiler lowers its checked model (with geometry) into a [`CellSpec`]; both back
//! ends, the PRISM source and the runtime automaton, are generated from this one form,
//! so they cannot disagree on what the cell is.
//!
//! Locations are *local* to a robot: 0 is its home, `k >= 1` is the task `reach[k-1]`.
//! A motion is a robot and an ordered pair of its local locations; `(l, l)` is standing
//! still at `l`.

use std::fmt;

/// A location index local to one robot: 0 = home, k = `reach[k - 1]`.
pub type LocalLoc = u16;

pub const HOME: LocalLoc = 0;

/// The longest time, in ticks, that a cell may hold: each move, work and repair time,
/// and also the time of a cycle done one task at a time. Below this, the sums the
/// schedulers and bounds form (in `u32` tour tables whose infinity is this value) are
/// exact; the compiler rejects a cell beyond it (E0205, E0206).
pub const MAX_TICKS: u32 = u32::MAX / 4;

#[derive(Clone, Debug, PartialEq)]
pub struct CellSpec {
    pub name: String,
    /// Seconds per tick.
    pub tick_s: f64,
    pub robots: Vec<RobotSpec>,
    pub tasks: Vec<TaskSpec>,
    /// The conflict relation between motions of different robots, one bit matrix per
    /// robot pair (see [`Conflicts`]).
    pub conflicts: Conflicts,
}

#[derive(Clone, Debug, PartialEq)]
pub struct RobotSpec {
    pub name: String,
    /// The tasks this robot can do, sorted ascending.
    pub reach: Vec<usize>,
    /// Move time in ticks between local locations, row-major `L × L` with
    /// `L = reach.len() + 1`; zero exactly on the diagonal.
    pub move_ticks: Vec<u32>,
    /// Working time in ticks of each task of `reach`, in the same order.
    pub work_ticks: Vec<u32>,
    /// Probability of an interruption on arriving at a task.
    pub interrupt: f64,
    /// Ticks of repair at home after an interruption.
    pub repair_ticks: u32,
}

#[derive(Clone, Debug, PartialEq)]
pub struct TaskSpec {
    pub name: String,
    /// Tasks that must be done before this one may start.
    pub after: Vec<usize>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Motion {
    pub robot: usize,
    pub from: LocalLoc,
    pub to: LocalLoc,
}

/// The conflict relation: a symmetric relation between motions of different robots,
/// stored once per unordered robot pair `a < b` that has any conflict, as a bit matrix
/// whose rows are the motions of `a` and whose columns are the motions of `b` (a motion
/// of a robot with `L` locations has index `from * L + to`). This is the geometry's own
/// layout, so lowering copies words; a big cell (20 robots x 200 tasks, 16.5 M
/// conflicting pairs) takes a few megabytes instead of a quarter of a gigabyte as a list
/// of pairs.
///
/// The form is canonical: blocks sorted by robot pair, no block without a bit, so two
/// values are equal exactly when they hold the same relation.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Conflicts {
    blocks: Vec<PairBlock>,
}

/// The conflicts between the motions of robots `a < b` (see [`Conflicts`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PairBlock {
    a: usize,
    b: usize,
    /// Locations of `a` and of `b`: rows are `la * la` motions, columns `lb * lb`.
    la: usize,
    lb: usize,
    /// Row-major, each row `words_per_row` words.
    words_per_row: usize,
    words: Vec<u64>,
}

impl PairBlock {
    /// An empty block for robots `a < b` with `la` and `lb` locations.
    fn new(a: usize, la: usize, b: usize, lb: usize) -> PairBlock {
        let words_per_row = (lb * lb).div_ceil(64);
        PairBlock { a, b, la, lb, words_per_row, words: vec![0; la * la * words_per_row] }
    }

    /// The lower robot of the pair.
    pub fn a(&self) -> usize {
        self.a
    }

    /// The higher robot of the pair.
    pub fn b(&self) -> usize {
        self.b
    }

    /// Motions of robot `a` (the rows).
    pub fn rows(&self) -> usize {
        self.la * self.la
    }

    /// Motions of robot `b` (the columns).
    pub fn cols(&self) -> usize {
        self.lb * self.lb
    }

    /// The motion of robot `a` with row index `i`.
    pub fn motion_a(&self, i: usize) -> Motion {
        Motion { robot: self.a, from: (i / self.la) as LocalLoc, to: (i % self.la) as LocalLoc }
    }

    /// The motion of robot `b` with column index `j`.
    pub fn motion_b(&self, j: usize) -> Motion {
        Motion { robot: self.b, from: (j / self.lb) as LocalLoc, to: (j % self.lb) as LocalLoc }
    }

    /// Whether row `i` and column `j` conflict.
    pub fn get(&self, i: usize, j: usize) -> bool {
        i < self.rows()
            && j < self.cols()
            && self.words[i * self.words_per_row + j / 64] >> (j % 64) & 1 == 1
    }

    fn set(&mut self, i: usize, j: usize) {
        self.words[i * self.words_per_row + j / 64] |= 1 << (j % 64);
    }

    /// The words of row `i` (bit `j % 64` of word `j / 64` is column `j`).
    pub fn row_words(&self, i: usize) -> &[u64] {
        &self.words[i * self.words_per_row..(i + 1) * self.words_per_row]
    }

    /// The columns of row `i` that conflict with it, ascending.
    pub fn row(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        ones(self.row_words(i))
    }

    /// The rows of column `j` that conflict with it, ascending (a scan of the column).
    pub fn column(&self, j: usize) -> impl Iterator<Item = usize> + '_ {
        (0..self.rows()).filter(move |&i| self.get(i, j))
    }

    /// Number of conflicting pairs in the block.
    pub fn count(&self) -> u64 {
        self.words.iter().map(|w| u64::from(w.count_ones())).sum()
    }

    /// The same relation seen from the other robot: rows are the motions of `b`,
    /// columns those of `a` (in the result, [`PairBlock::a`] is the higher robot). For
    /// readers that walk one robot's motions against every other robot's; not a block
    /// of a [`Conflicts`] value.
    pub fn transposed(&self) -> PairBlock {
        let mut t = PairBlock::new(self.b, self.lb, self.a, self.la);
        for i in 0..self.rows() {
            for j in self.row(i) {
                t.set(j, i);
            }
        }
        t
    }

    /// Every conflicting pair of the block (robot `a`'s motion first), by row then column.
    pub fn pairs(&self) -> impl Iterator<Item = (Motion, Motion)> + '_ {
        (0..self.rows())
            .flat_map(move |i| self.row(i).map(move |j| (self.motion_a(i), self.motion_b(j))))
    }
}

/// The set bits of a run of words, ascending.
fn ones(words: &[u64]) -> impl Iterator<Item = usize> + '_ {
    words.iter().enumerate().flat_map(|(k, &w)| {
        let mut w = w;
        std::iter::from_fn(move || {
            if w == 0 {
                return None;
            }
            let b = w.trailing_zeros() as usize;
            w &= w - 1;
            Some(k * 64 + b)
        })
    })
}

impl Conflicts {
    /// No conflicts.
    pub fn new() -> Conflicts {
        Conflicts::default()
    }

    /// The relation holding exactly `pairs` (either order, repeats allowed); every
    /// motion must name a robot of `robots` and locations of it, and the two motions of
    /// a pair must belong to different robots ([`Conflicts::insert`]).
    pub fn from_pairs(
        robots: &[RobotSpec],
        pairs: impl IntoIterator<Item = (Motion, Motion)>,
    ) -> Result<Conflicts, SpecError> {
        let mut c = Conflicts::new();
        for (a, b) in pairs {
            c.insert(robots, a, b)?;
        }
        Ok(c)
    }

    /// Add the pair `a`, `b` (either order).
    pub fn insert(&mut self, robots: &[RobotSpec], a: Motion, b: Motion) -> Result<(), SpecError> {
        let (a, b) = if a.robot <= b.robot { (a, b) } else { (b, a) };
        if a.robot == b.robot {
            return Err(SpecError(format!("conflict within robot {}", a.robot)));
        }
        let loc = |m: Motion| -> Result<usize, SpecError> {
            let r = robots.get(m.robot).ok_or_else(|| {
                SpecError(format!("conflict names robot {}, of {}", m.robot, robots.len()))
            })?;
            let l = r.locations();
            if usize::from(m.from) >= l || usize::from(m.to) >= l {
                return Err(SpecError(format!(
                    "conflict names a location outside robot {}",
                    r.name
                )));
            }
            Ok(l)
        };
        let (la, lb) = (loc(a)?, loc(b)?);
        let blk = self.block_mut(a.robot, la, b.robot, lb);
        blk.set(
            usize::from(a.from) * la + usize::from(a.to),
            usize::from(b.from) * lb + usize::from(b.to),
        );
        Ok(())
    }

    /// Add every pair of a bit matrix for robots `a < b` with `la` and `lb` locations,
    /// laid out as a [`PairBlock`] (row-major, rows `la * la` motions of `a`, each row
    /// `(lb * lb).div_ceil(64)` words): the geometry's own form, copied without listing
    /// pairs. Bits beyond the last column are ignored.
    pub fn insert_words(
        &mut self,
        (a, la): (usize, usize),
        (b, lb): (usize, usize),
        words: &[u64],
    ) -> Result<(), SpecError> {
        let cols = lb * lb;
        let wpr = cols.div_ceil(64);
        if a >= b || words.len() != la * la * wpr {
            return Err(SpecError(format!(
                "conflict block of robots {a} and {b}: {} words for {} x {cols} bits",
                words.len(),
                la * la
            )));
        }
        let tail = if cols % 64 == 0 { u64::MAX } else { (1u64 << (cols % 64)) - 1 };
        let masked = |k: usize, w: u64| if k % wpr == wpr - 1 { w & tail } else { w };
        if words.iter().enumerate().all(|(k, &w)| masked(k, w) == 0) {
            return Ok(());
        }
        let blk = self.block_mut(a, la, b, lb);
        if blk.la != la || blk.lb != lb {
            return Err(SpecError(format!("conflict blocks of robots {a} and {b} differ in size")));
        }
        for (k, (x, &w)) in blk.words.iter_mut().zip(words).enumerate() {
            *x |= masked(k, w);
        }
        Ok(())
    }

    fn block_mut(&mut self, a: usize, la: usize, b: usize, lb: usize) -> &mut PairBlock {
        let i = match self.blocks.binary_search_by(|blk| (blk.a, blk.b).cmp(&(a, b))) {
            Ok(i) => i,
            Err(i) => {
                self.blocks.insert(i, PairBlock::new(a, la, b, lb));
                i
            }
        };
        &mut self.blocks[i]
    }

    /// The block of robots `a` and `b` (either order), if they have any conflict.
    pub fn block(&self, a: usize, b: usize) -> Option<&PairBlock> {
        let (a, b) = (a.min(b), a.max(b));
        self.blocks
            .binary_search_by(|blk| (blk.a, blk.b).cmp(&(a, b)))
            .ok()
            .map(|i| &self.blocks[i])
    }

    /// The blocks, sorted by robot pair; none is empty.
    pub fn blocks(&self) -> &[PairBlock] {
        &self.blocks
    }

    /// Whether motions `x` and `y` conflict (either order).
    pub fn contains(&self, x: Motion, y: Motion) -> bool {
        let (x, y) = if x.robot <= y.robot { (x, y) } else { (y, x) };
        if x.robot == y.robot {
            return false;
        }
        let Some(blk) = self.block(x.robot, y.robot) else { return false };
        let (fx, tx, fy, ty) = (x.from as usize, x.to as usize, y.from as usize, y.to as usize);
        if fx >= blk.la || tx >= blk.la || fy >= blk.lb || ty >= blk.lb {
            return false;
        }
        blk.get(fx * blk.la + tx, fy * blk.lb + ty)
    }

    /// Number of conflicting pairs.
    pub fn len(&self) -> u64 {
        self.blocks.iter().map(PairBlock::count).sum()
    }

    pub fn is_empty(&self) -> bool {
        self.blocks.is_empty()
    }

    /// Remove every conflict.
    pub fn clear(&mut self) {
        self.blocks.clear();
    }

    /// Every conflicting pair once, the lower robot's motion first, by robot pair, then
    /// by that motion's index, then by the other's.
    pub fn pairs(&self) -> impl Iterator<Item = (Motion, Motion)> + '_ {
        self.blocks.iter().flat_map(PairBlock::pairs)
    }

    /// Bytes of memory the relation holds (its bit words and block headers).
    pub fn heap_bytes(&self) -> usize {
        self.blocks.capacity() * std::mem::size_of::<PairBlock>()
            + self.blocks.iter().map(|b| b.words.capacity() * 8).sum::<usize>()
    }

    /// Check the blocks against the robots.
    fn validate(&self, robots: &[RobotSpec]) -> Result<(), SpecError> {
        for (i, blk) in self.blocks.iter().enumerate() {
            let (Some(ra), Some(rb)) = (robots.get(blk.a), robots.get(blk.b)) else {
                return Err(SpecError(format!(
                    "conflict names robots {} and {}, of {}",
                    blk.a,
                    blk.b,
                    robots.len()
                )));
            };
            if blk.a >= blk.b
                || i > 0 && (self.blocks[i - 1].a, self.blocks[i - 1].b) >= (blk.a, blk.b)
            {
                return Err(SpecError("conflict blocks out of order".into()));
            }
            if blk.la != ra.locations() || blk.lb != rb.locations() {
                return Err(SpecError(format!(
                    "conflicts of robots {} and {} are sized for other reach sets",
                    ra.name, rb.name
                )));
            }
        }
        Ok(())
    }
}

impl RobotSpec {
    /// Number of local locations (home and the reach set).
    pub fn locations(&self) -> usize {
        self.reach.len() + 1
    }

    pub fn move_time(&self, from: LocalLoc, to: LocalLoc) -> u32 {
        self.move_ticks[from as usize * self.locations() + to as usize]
    }

    /// Shortest move times between local locations (row-major `L × L`), by
    /// Floyd–Warshall: declared move times need not obey the triangle inequality, and
    /// bounds must not exceed what a chain of moves achieves.
    pub fn shortest_move_ticks(&self) -> Vec<u64> {
        let l = self.locations();
        let mut d: Vec<u64> = self.move_ticks.iter().map(|&m| m as u64).collect();
        for k in 0..l {
            for i in 0..l {
                for j in 0..l {
                    let via = d[i * l + k] + d[k * l + j];
                    if via < d[i * l + j] {
                        d[i * l + j] = via;
                    }
                }
            }
        }
        d
    }

    /// The local location of a task, if the robot reaches it.
    pub fn local(&self, task: usize) -> Option<LocalLoc> {
        self.reach.binary_search(&task).ok().map(|i| (i + 1) as LocalLoc)
    }

    /// The task at a local location (`None` for home).
    pub fn task_at(&self, l: LocalLoc) -> Option<usize> {
        (l != HOME).then(|| self.reach[l as usize - 1])
    }
}

/// What is wrong with a spec that does not describe a valid cell.
#[derive(Clone, Debug, PartialEq)]
pub struct SpecError(pub String);

impl fmt::Display for SpecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "invalid cell spec: {}", self.0)
    }
}

impl std::error::Error for SpecError {}

impl CellSpec {
    /// A digest of the cell's structure: its name, each robot's name and reach set,
    /// each task's name and dependencies, in order. Timings, interruption rates and
    /// conflicts are left out on purpose, so that a journal stays valid for a cell whose
    /// parameters were re-estimated or whose geometry was edited, and is refused for a
    /// cell whose robots or tasks differ. Sixteen hex digits of 64-bit FNV-1a over a
    /// canonical byte string (written here: a dozen lines, and no hashing crate offers a
    /// digest that is stable across versions and platforms by contract).
    pub fn structure_digest(&self) -> String {
        let mut h = Fnv::default();
        h.text(&self.name);
        h.count(self.robots.len());
        for r in &self.robots {
            h.text(&r.name);
            h.count(r.reach.len());
            r.reach.iter().for_each(|&t| h.count(t));
        }
        h.count(self.tasks.len());
        for t in &self.tasks {
            h.text(&t.name);
            h.count(t.after.len());
            t.after.iter().for_each(|&a| h.count(a));
        }
        format!("{:016x}", h.0)
    }

    /// The tasks in dependency order (Kahn's algorithm, ready tasks in index order);
    /// a cyclic remainder, which the compiler rejects, goes last in index order.
    pub fn topo_order(&self) -> Vec<usize> {
        let n = self.tasks.len();
        let mut indeg: Vec<usize> = self.tasks.iter().map(|t| t.after.len()).collect();
        let mut users = vec![Vec::new(); n];
        for (t, task) in self.tasks.iter().enumerate() {
            for &d in &task.after {
                users[d].push(t);
            }
        }
        let mut topo: Vec<usize> = (0..n).filter(|&t| indeg[t] == 0).collect();
        let mut i = 0;
        while i < topo.len() {
            for &u in &users[topo[i]] {
                indeg[u] -= 1;
                if indeg[u] == 0 {
                    topo.push(u);
                }
            }
            i += 1;
        }
        if topo.len() < n {
            let mut seen = vec![false; n];
            topo.iter().for_each(|&t| seen[t] = true);
            topo.extend((0..n).filter(|&t| !seen[t]));
        }
        topo
    }

    /// The tasks that can never be done, so that no cycle can complete, found by a
    /// cheap structural analysis: every robot that reaches the task is interrupted on
    /// every arrival (interrupt 1), so none ever works there. Empty when every task has
    /// a robot that can do it (which does not prove that a cycle completes: the shield
    /// may still deadlock, which exploration finds).
    /// A task that no robot reaches at all is left out: that is a different error,
    /// which [`CellSpec::validate`] reports.
    pub fn never_done(&self) -> Vec<usize> {
        let mut reached = vec![false; self.tasks.len()];
        let mut doable = vec![false; self.tasks.len()];
        for r in &self.robots {
            for &t in r.reach.iter().filter(|&&t| t < self.tasks.len()) {
                reached[t] = true;
                doable[t] |= r.interrupt < 1.0;
            }
        }
        (0..self.tasks.len()).filter(|&t| reached[t] && !doable[t]).collect()
    }

    /// Add conflicting pairs of motions (see [`Conflicts::insert`]).
    pub fn add_conflicts(
        &mut self,
        pairs: impl IntoIterator<Item = (Motion, Motion)>,
    ) -> Result<(), SpecError> {
        for (a, b) in pairs {
            self.conflicts.insert(&self.robots, a, b)?;
        }
        Ok(())
    }

    /// Override every robot's interruption probability (`--interrupt P`).
    pub fn set_interrupt(&mut self, p: f64) {
        for r in &mut self.robots {
            r.interrupt = p;
        }
    }

    /// Check the structural invariants every consumer relies on.
    pub fn validate(&self) -> Result<(), SpecError> {
        let err = |m: String| Err(SpecError(m));
        if !(self.tick_s > 0.0 && self.tick_s.is_finite()) {
            return err(format!("tick {} s is not positive", self.tick_s));
        }
        let n = self.tasks.len();
        for (t, task) in self.tasks.iter().enumerate() {
            if let Some(&d) = task.after.iter().find(|&&d| d >= n || d == t) {
                return err(format!("task {} has a bad dependency {d}", task.name));
            }
        }
        let mut reached = vec![false; n];
        for r in &self.robots {
            let l = r.locations();
            if r.reach.windows(2).any(|w| w[0] >= w[1]) || r.reach.iter().any(|&t| t >= n) {
                return err(format!("robot {}: reach set not sorted or out of range", r.name));
            }
            if l > LocalLoc::MAX as usize {
                return err(format!("robot {}: too many locations", r.name));
            }
            if r.move_ticks.len() != l * l || r.work_ticks.len() != r.reach.len() {
                return err(format!("robot {}: table sizes do not match its reach set", r.name));
            }
            for a in 0..l {
                for b in 0..l {
                    let m = r.move_ticks[a * l + b];
                    if (a == b) != (m == 0) {
                        return err(format!("robot {}: move time {a} -> {b} is {m}", r.name));
                    }
                }
            }
            if !(0.0..=1.0).contains(&r.interrupt) {
                return err(format!("robot {}: interrupt {} outside [0, 1]", r.name, r.interrupt));
            }
            for &t in &r.reach {
                reached[t] = true;
            }
        }
        if let Some(t) = reached.iter().position(|x| !x) {
            return err(format!("task {} is reached by no robot", self.tasks[t].name));
        }
        self.conflicts.validate(&self.robots)?;
        Ok(())
    }
}

/// Sixteen hex digits of 64-bit FNV-1a over texts, each with its length (the digest
/// [`CellSpec::structure_digest`] uses): the compiler names a cell file's sources with
/// it, so that two processes can tell that they read the same text.
pub fn text_digest(texts: &[&str]) -> String {
    let mut h = Fnv::default();
    h.count(texts.len());
    texts.iter().for_each(|t| h.text(t));
    format!("{:016x}", h.0)
}

/// 64-bit FNV-1a, for [`CellSpec::structure_digest`].
struct Fnv(u64);

impl Default for Fnv {
    fn default() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    fn bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn count(&mut self, n: usize) {
        self.bytes(&(n as u64).to_le_bytes());
    }
    fn text(&mut self, text: &str) {
        self.count(text.len());
        self.bytes(text.as_bytes());
    }
}

#[cfg(test)]
mod digest_tests {
    use super::*;

    fn cell() -> CellSpec {
        CellSpec {
            name: "c".into(),
            tick_s: 0.1,
            robots: vec![RobotSpec {
                name: "R0".into(),
                reach: vec![0, 1],
                move_ticks: vec![0, 1, 1, 1, 0, 1, 1, 1, 0],
                work_ticks: vec![3, 4],
                interrupt: 0.0,
                repair_ticks: 10,
            }],
            tasks: vec![
                TaskSpec { name: "t0".into(), after: vec![] },
                TaskSpec { name: "t1".into(), after: vec![0] },
            ],
            conflicts: Conflicts::new(),
        }
    }

    #[test]
    fn never_done_names_the_tasks_only_always_interrupted_robots_reach() {
        let mut spec = cell();
        spec.robots.push(RobotSpec {
            name: "B".into(),
            reach: vec![1],
            move_ticks: vec![0, 1, 1, 0],
            work_ticks: vec![2],
            interrupt: 0.0,
            repair_ticks: 10,
        });
        assert_eq!(spec.validate(), Ok(()));
        assert!(spec.never_done().is_empty());
        spec.robots[0].interrupt = 1.0;
        // t1 is still done by B, t0 by nobody.
        assert_eq!(spec.never_done(), vec![0]);
        spec.robots[0].interrupt = 0.99;
        assert!(spec.never_done().is_empty());
        spec.set_interrupt(1.0);
        assert_eq!(spec.never_done(), vec![0, 1]);
    }

    #[test]
    fn digest_ignores_timings_and_sees_structure() {
        let a = cell();
        let d = a.structure_digest();
        assert_eq!(d.len(), 16);
        let mut timed = a.clone();
        timed.robots[0].work_ticks = vec![30, 40];
        timed.robots[0].interrupt = 0.5;
        assert_eq!(timed.structure_digest(), d);
        let mut renamed = a.clone();
        renamed.tasks[1].name = "t2".into();
        assert_ne!(renamed.structure_digest(), d);
        let mut reordered = a.clone();
        reordered.tasks[1].after.clear();
        assert_ne!(reordered.structure_digest(), d);
    }
}

#[cfg(test)]
mod conflict_tests {
    use super::*;

    fn robot(name: &str, reach: Vec<usize>) -> RobotSpec {
        let l = reach.len() + 1;
        RobotSpec {
            name: name.into(),
            move_ticks: (0..l * l).map(|i| u32::from(i % (l + 1) != 0)).collect(),
            work_ticks: vec![1; reach.len()],
            reach,
            interrupt: 0.0,
            repair_ticks: 1,
        }
    }

    fn m(robot: usize, from: LocalLoc, to: LocalLoc) -> Motion {
        Motion { robot, from, to }
    }

    /// Three robots with 3, 2 and 4 locations.
    fn robots() -> Vec<RobotSpec> {
        vec![robot("A", vec![0, 1]), robot("B", vec![1]), robot("C", vec![0, 1, 2])]
    }

    fn motions(robots: &[RobotSpec]) -> Vec<Motion> {
        robots
            .iter()
            .enumerate()
            .flat_map(|(r, rs)| {
                let l = rs.locations() as LocalLoc;
                (0..l).flat_map(move |f| (0..l).map(move |t| m(r, f, t)))
            })
            .collect()
    }

    #[test]
    fn holds_exactly_the_listed_pairs_both_ways() {
        let robots = robots();
        let listed = [
            (m(2, 1, 0), m(0, 2, 2)),
            (m(1, 0, 0), m(2, 3, 1)),
            (m(0, 0, 1), m(1, 1, 1)),
            (m(0, 2, 1), m(2, 3, 3)),
            // A repeat, in the other order.
            (m(0, 2, 2), m(2, 1, 0)),
        ];
        let c = Conflicts::from_pairs(&robots, listed).unwrap();
        let is_listed = |a: Motion, b: Motion| listed.iter().any(|&p| p == (a, b) || p == (b, a));
        for a in motions(&robots) {
            for b in motions(&robots) {
                assert_eq!(c.contains(a, b), is_listed(a, b), "{a:?} {b:?}");
            }
        }
        assert_eq!(c.len(), 4);
        assert_eq!(c.blocks().len(), 3);
        // The pairs come back once each, lower robot first, by robot pair then motion.
        let pairs: Vec<_> = c.pairs().collect();
        assert_eq!(
            pairs,
            vec![
                (m(0, 0, 1), m(1, 1, 1)),
                (m(0, 2, 1), m(2, 3, 3)),
                (m(0, 2, 2), m(2, 1, 0)),
                (m(1, 0, 0), m(2, 3, 1)),
            ]
        );
        // Out of range or within one robot: never a conflict, never a panic.
        assert!(!c.contains(m(0, 9, 0), m(1, 0, 0)));
        assert!(!c.contains(m(7, 0, 0), m(1, 0, 0)));
        assert!(!c.contains(m(0, 2, 2), m(0, 2, 2)));
        // Seen from C, the block of A and C transposed holds the same pairs.
        let t = c.block(0, 2).unwrap().transposed();
        assert_eq!((t.a(), t.b(), t.rows(), t.cols()), (2, 0, 16, 9));
        let seen: Vec<_> = t.pairs().collect();
        assert_eq!(seen, vec![(m(2, 1, 0), m(0, 2, 2)), (m(2, 3, 3), m(0, 2, 1))]);
    }

    #[test]
    fn equal_values_are_equal_relations_whatever_the_way_built() {
        let robots = robots();
        let pairs = [(m(0, 1, 2), m(1, 0, 1)), (m(1, 1, 0), m(2, 2, 2)), (m(0, 0, 0), m(1, 1, 1))];
        let a = Conflicts::from_pairs(&robots, pairs).unwrap();
        let mut rev = pairs;
        rev.reverse();
        let b = Conflicts::from_pairs(&robots, rev.map(|(x, y)| (y, x))).unwrap();
        assert_eq!(a, b);
        // Word by word, as the lowering copies the geometry's blocks.
        let mut w = Conflicts::new();
        for blk in a.blocks() {
            let words: Vec<u64> = (0..blk.rows()).flat_map(|i| blk.row_words(i).to_vec()).collect();
            let (la, lb) = (robots[blk.a()].locations(), robots[blk.b()].locations());
            w.insert_words((blk.a(), la), (blk.b(), lb), &words).unwrap();
        }
        // An all-zero block adds nothing, and bits past the last column are ignored.
        w.insert_words((0, 3), (2, 4), &[0; 9]).unwrap();
        assert_eq!(w, a);
        let mut stray = Conflicts::new();
        stray.insert_words((0, 3), (1, 2), &[1 << 4; 9]).unwrap();
        assert!(stray.is_empty() && stray == Conflicts::new());
        assert!(w.insert_words((0, 3), (1, 2), &[0; 8]).is_err());
        assert!(w.insert_words((1, 2), (0, 3), &[0; 4]).is_err());
        assert_ne!(a, Conflicts::new());
    }

    #[test]
    fn bad_pairs_and_stale_blocks_are_refused() {
        let robots = robots();
        let mut c = Conflicts::new();
        assert!(c.insert(&robots, m(0, 0, 1), m(0, 1, 1)).is_err());
        assert!(c.insert(&robots, m(0, 0, 3), m(1, 1, 1)).is_err());
        assert!(c.insert(&robots, m(0, 0, 1), m(5, 0, 0)).is_err());
        assert!(c.is_empty());
        let mut spec = CellSpec {
            name: "c".into(),
            tick_s: 0.1,
            robots,
            tasks: (0..3).map(|t| TaskSpec { name: format!("t{t}"), after: vec![] }).collect(),
            conflicts: Conflicts::new(),
        };
        spec.add_conflicts([(m(0, 0, 1), m(2, 3, 0))]).unwrap();
        assert_eq!(spec.validate(), Ok(()));
        // Robot C's reach set changed after the relation was built for it.
        spec.robots[2] = robot("C", vec![0, 2]);
        assert!(spec.validate().is_err());
        spec.robots.truncate(2);
        assert!(spec.validate().is_err());
    }

    #[test]
    fn the_relation_takes_a_bit_a_pair_of_motions() {
        // Two robots of 41 locations (40 tasks each), every pair in conflict: 2.8 M
        // pairs, which a list of motion pairs would hold in 45 MB.
        let n: usize = 41 * 41;
        let words = vec![u64::MAX; n * n.div_ceil(64)];
        let mut c = Conflicts::new();
        c.insert_words((0, 41), (1, 41), &words).unwrap();
        assert_eq!(c.len(), (n * n) as u64);
        assert!(c.heap_bytes() < n * n / 8 + n * 8 + 1024, "{}", c.heap_bytes());
    }
}
