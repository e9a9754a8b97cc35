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
    /// Conflicting pairs of motions of different robots, each pair listed once.
    pub conflicts: Vec<(Motion, Motion)>,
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
        for (a, b) in &self.conflicts {
            for m in [a, b] {
                let Some(r) = self.robots.get(m.robot) else {
                    return err(format!("conflict names robot {}", m.robot));
                };
                if m.from as usize >= r.locations() || m.to as usize >= r.locations() {
                    return err(format!("conflict names a location outside robot {}", r.name));
                }
            }
            if a.robot == b.robot {
                return err(format!("conflict within robot {}", self.robots[a.robot].name));
            }
        }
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
            conflicts: vec![],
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
