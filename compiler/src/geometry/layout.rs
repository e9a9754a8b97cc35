//! What the geometry stage derives, as the later stages read it: per robot its
//! locations, move times and tool paths ([`RobotLayout`]), and the conflict relation as
//! one pair of bit matrices per robot pair ([`ConflictBlock`]); the invariants are
//! listed in the module documentation of [`crate::geometry`]. A leaf of the geometry
//! stage: it uses only the checked model's types.

use crate::model::{Loc, RobotId, Vec3};

/// Where a move time came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MoveSource {
    /// A `move` declaration.
    Declared,
    /// The planned tool path and the robot's `speed`.
    Geometry,
    /// The robot's `move_time` (no geometry), or standing still (0 ticks).
    MoveTime,
}

/// The tool path of one motion.
#[derive(Clone, Debug, PartialEq)]
pub struct ToolPath {
    /// The polyline from the motion's start to its end (one point when standing).
    pub points: Vec<Vec3>,
    pub length_m: f64,
    /// Whether the straight segment was blocked and A* found a way around.
    pub detour: bool,
}

/// A motion of a robot: from one of its locations to another (or the same one).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Motion {
    pub robot: RobotId,
    pub from: Loc,
    pub to: Loc,
}

/// What the geometry stage derived for one robot.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotLayout {
    /// Home first, then the reach set in order.
    pub locations: Vec<Loc>,
    /// Move time in ticks, `[from * n + to]`.
    pub move_ticks: Vec<u32>,
    pub move_source: Vec<MoveSource>,
    /// Tool paths `[from * n + to]`; empty when the robot has no geometry.
    pub paths: Vec<ToolPath>,
    /// A URDF robot's configurations and joint motions (`None` for the capsule model).
    pub joints: Option<JointPlan>,
}

impl RobotLayout {
    /// The number of locations.
    pub fn len(&self) -> usize {
        self.locations.len()
    }

    pub fn is_empty(&self) -> bool {
        self.locations.is_empty()
    }

    /// The index of a location (0 = home), if it is one of this robot's.
    pub fn index(&self, loc: Loc) -> Option<usize> {
        match loc {
            Loc::Home => Some(0),
            Loc::Task(_) => self.locations.iter().position(|&l| l == loc),
        }
    }

    /// The index of a motion in the per-motion tables.
    pub fn motion_index(&self, from: Loc, to: Loc) -> Option<usize> {
        Some(self.index(from)? * self.len() + self.index(to)?)
    }

    /// Move time of (from, to) in ticks.
    pub fn ticks(&self, from: Loc, to: Loc) -> Option<u32> {
        self.motion_index(from, to).map(|m| self.move_ticks[m])
    }

    /// The tool path of (from, to), where the robot has geometry.
    pub fn path(&self, from: Loc, to: Loc) -> Option<&ToolPath> {
        self.motion_index(from, to).and_then(|m| self.paths.get(m))
    }

    /// The motion with table index `m`.
    pub fn motion(&self, robot: RobotId, m: usize) -> Motion {
        let n = self.len();
        Motion {
            robot,
            from: self.locations[m / n],
            to: self.locations[m % n],
        }
    }
}

/// A dense bit matrix (rows × cols), row-major.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BitMatrix {
    rows: usize,
    cols: usize,
    words_per_row: usize,
    words: Vec<u64>,
}

impl BitMatrix {
    pub fn new(rows: usize, cols: usize) -> BitMatrix {
        let words_per_row = cols.div_ceil(64);
        BitMatrix {
            rows,
            cols,
            words_per_row,
            words: vec![0; rows * words_per_row],
        }
    }

    /// A matrix from its [`Self::words`]; `None` when there are not exactly as many
    /// words as the shape needs, or a bit is set beyond the last column.
    pub fn from_words(rows: usize, cols: usize, words: Vec<u64>) -> Option<BitMatrix> {
        let words_per_row = cols.div_ceil(64);
        if words.len() != rows.checked_mul(words_per_row)? {
            return None;
        }
        let tail = cols % 64;
        if tail != 0
            && words
                .chunks(words_per_row)
                .any(|row| row[words_per_row - 1] >> tail != 0)
        {
            return None;
        }
        Some(BitMatrix {
            rows,
            cols,
            words_per_row,
            words,
        })
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    pub fn cols(&self) -> usize {
        self.cols
    }

    pub fn set(&mut self, r: usize, c: usize) {
        self.words[r * self.words_per_row + c / 64] |= 1 << (c % 64);
    }

    pub fn get(&self, r: usize, c: usize) -> bool {
        r < self.rows
            && c < self.cols
            && self.words[r * self.words_per_row + c / 64] & (1 << (c % 64)) != 0
    }

    pub fn count(&self) -> u64 {
        self.words.iter().map(|w| u64::from(w.count_ones())).sum()
    }

    /// The bits, row-major, each row `cols.div_ceil(64)` words (bit `c % 64` of word
    /// `c / 64` of a row is column `c`).
    pub fn words(&self) -> &[u64] {
        &self.words
    }

    /// The set columns of row `r` of `self` or of `other` (same shape), in order.
    pub fn row_union<'a>(
        &'a self,
        other: &'a BitMatrix,
        r: usize,
    ) -> impl Iterator<Item = usize> + 'a {
        let range = r * self.words_per_row..(r + 1) * self.words_per_row;
        let (a, b) = (&self.words[range.clone()], &other.words[range]);
        ones(a.iter().zip(b).map(|(&x, &y)| x | y))
    }

    /// The set columns of row `r`, in order.
    pub fn row(&self, r: usize) -> impl Iterator<Item = usize> + '_ {
        let words = &self.words[r * self.words_per_row..(r + 1) * self.words_per_row];
        ones(words.iter().copied())
    }
}

/// The set bits of a run of words, ascending (bit `b` of word `k` is `k * 64 + b`).
fn ones(words: impl Iterator<Item = u64>) -> impl Iterator<Item = usize> {
    words.enumerate().flat_map(|(k, mut w)| {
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

/// The conflicts between the motions of two robots `a < b`: rows are motions of `a`,
/// columns motions of `b` (both by table index).
#[derive(Clone, Debug, PartialEq)]
pub struct ConflictBlock {
    pub a: RobotId,
    pub b: RobotId,
    pub derived: BitMatrix,
    pub declared: BitMatrix,
}

impl ConflictBlock {
    /// The words of the relation, derived or declared, in the layout of
    /// [`BitMatrix::words`].
    pub fn union_words(&self) -> impl Iterator<Item = u64> + '_ {
        self.derived
            .words()
            .iter()
            .zip(self.declared.words())
            .map(|(x, y)| x | y)
    }

    /// The pairs of motions in the relation, derived or declared.
    pub fn union_count(&self) -> u64 {
        self.union_words().map(|w| u64::from(w.count_ones())).sum()
    }
}

/// Where a conflict came from. A pair that is both derived and declared has both
/// flags in [`ConflictPair`]; its single [`ConflictPair::source`] is `Declared` (what
/// the engineer wrote wins in reports, the geometry agreeing with it is a detail).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    Derived,
    Declared,
}

impl Source {
    pub fn as_str(self) -> &'static str {
        match self {
            Source::Derived => "derived",
            Source::Declared => "declared",
        }
    }
}

/// One unordered pair of conflicting motions (`a.robot < b.robot`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConflictPair {
    pub a: Motion,
    pub b: Motion,
    pub derived: bool,
    pub declared: bool,
}

impl ConflictPair {
    pub fn source(&self) -> Source {
        if self.declared {
            Source::Declared
        } else {
            Source::Derived
        }
    }
}

/// Counts of the conflict search, in (unordered) pairs of motions of different robots.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stats {
    /// Pairs of motions of two different robots that both have geometry.
    pub motion_pairs: u64,
    /// Those whose bounding boxes overlap (reached the exact test).
    pub broad_phase_pairs: u64,
    /// Exact volume-pair tests run (one covers up to four motion pairs).
    pub exact_queries: u64,
    pub derived: u64,
    pub declared: u64,
    /// Pairs in the relation (derived or declared).
    pub conflicts: u64,
}

/// Everything the geometry stage derives. See the module doc for the invariants.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    pub robots: Vec<RobotLayout>,
    /// One block per unordered robot pair that has any conflict, sorted by (a, b).
    pub blocks: Vec<ConflictBlock>,
    pub stats: Stats,
}

impl Layout {
    fn block(&self, a: RobotId, b: RobotId) -> Option<&ConflictBlock> {
        self.blocks
            .binary_search_by(|blk| (blk.a, blk.b).cmp(&(a, b)))
            .ok()
            .map(|i| &self.blocks[i])
    }

    /// Whether motion `ma` of robot `a` and motion `mb` of robot `b` (table indices)
    /// conflict, and why. Fast: the runtime's shield can call this in its inner loop.
    pub fn conflict_ix(&self, a: RobotId, ma: usize, b: RobotId, mb: usize) -> Option<Source> {
        if a == b {
            return None;
        }
        let (a, ma, b, mb) = if a < b {
            (a, ma, b, mb)
        } else {
            (b, mb, a, ma)
        };
        let blk = self.block(a, b)?;
        if blk.declared.get(ma, mb) {
            Some(Source::Declared)
        } else if blk.derived.get(ma, mb) {
            Some(Source::Derived)
        } else {
            None
        }
    }

    /// Whether two motions conflict, and why.
    pub fn conflict(&self, x: Motion, y: Motion) -> Option<Source> {
        let mx = self.robots.get(x.robot)?.motion_index(x.from, x.to)?;
        let my = self.robots.get(y.robot)?.motion_index(y.from, y.to)?;
        self.conflict_ix(x.robot, mx, y.robot, my)
    }

    /// Every conflicting pair once, sorted by robot pair, then by the motions' table
    /// indices (home first, then reach order).
    pub fn conflicts(&self) -> impl Iterator<Item = ConflictPair> + '_ {
        self.blocks
            .iter()
            .flat_map(move |blk| self.block_conflicts(blk))
    }

    /// The conflicting pairs of one robot pair's block, in the order of [`Self::conflicts`]
    /// (a report per robot pair reads its own block, not every pair of the cell).
    pub fn block_conflicts<'a>(
        &'a self,
        blk: &'a ConflictBlock,
    ) -> impl Iterator<Item = ConflictPair> + 'a {
        let ra = &self.robots[blk.a];
        let rb = &self.robots[blk.b];
        (0..blk.derived.rows()).flat_map(move |ma| {
            blk.derived
                .row_union(&blk.declared, ma)
                .map(move |mb| ConflictPair {
                    a: ra.motion(blk.a, ma),
                    b: rb.motion(blk.b, mb),
                    derived: blk.derived.get(ma, mb),
                    declared: blk.declared.get(ma, mb),
                })
        })
    }
}

/// A URDF robot's motion between two of its locations.
#[derive(Clone, Debug, PartialEq)]
pub struct JointMotion {
    /// The joint-space corners: the start, any via points the planner found, the end.
    pub waypoints: Vec<Vec<f64>>,
    /// Configurations along the motion, no point of a link moving more than δ between
    /// two consecutive ones (the first is the start, the last the end).
    pub samples: Vec<Vec<f64>>,
    /// Seconds, the sum of the point-to-point times of its segments.
    pub time_s: f64,
    /// Whether the straight joint move was blocked and the planner found this one.
    pub planned: bool,
}

/// What the geometry stage derives for a URDF robot.
#[derive(Clone, Debug, PartialEq)]
pub struct JointPlan {
    /// The configuration at each location (home first, then the reach set).
    pub configs: Vec<Vec<f64>>,
    /// `[from * n + to]`; (b, a) is (a, b) reversed.
    pub motions: Vec<JointMotion>,
}
