//! The geometry cache: what is expensive in the geometry of a cell with URDF robots —
//! the joint plans (inverse kinematics, the joint moves and the planner's detours) and
//! the derived conflict relation (the swept volumes and their distance tests) — kept in
//! a directory between runs, so that `cellc check`, the language server and every
//! command that compiles the same cell again read it instead of deriving it.
//!
//! An entry is keyed by SHA-256 over a canonical serialisation ([`super::codec`]) of
//! everything these results depend on: the cache format, cellc's version and a
//! fingerprint of the geometry and kinematics sources (made by the build script), the
//! clearance, every obstacle (box, and the digest of its mesh file's bytes), every
//! task's position and normal, and per robot its placement, home, reach set, arm and,
//! for a URDF robot, the digest of the bytes of every model file it was read from, its
//! flange, tool and joint speed; for a capsule robot its tool paths (which are planned
//! on every run: they are cheap, and their diagnostics point into the text). Nothing
//! of the text's layout is in the key (spans, comments, names), so an edit elsewhere in
//! the file keeps the entry.
//!
//! An entry holds its key and a SHA-256 of its payload; one that is truncated, corrupt,
//! of another format, or that does not fit the cell (counts of robots, locations and
//! joints) is ignored and the geometry derived afresh. Only results without errors are
//! stored (the diagnostics of a failed plan point into the text and are derived again).
//! Writes go to a temporary file renamed into place, so that a reader never sees half
//! an entry; a directory that cannot be written is no error, the results are simply not
//! kept. Cells without URDF robots are not cached: their geometry takes milliseconds.
//!
//! A folder keeps at most [`MAX_ENTRIES`] entries, the oldest removed first.
//!
//! Where: `CELLC_CACHE_DIR`, else `$XDG_CACHE_HOME/cellc`, else `~/.cache/cellc`.
//! Off: `CELLC_NO_CACHE=1`, or [`disable`] (the command line's `--no-cache`).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use sha2::{Digest, Sha256};

use super::codec::{Reader, Writer};
use super::layout::{BitMatrix, JointPlan, ToolPath};
use crate::model::Cell;

/// Bumped whenever the entry layout or the key's contents change.
pub const FORMAT_VERSION: u64 = 1;

const MAGIC: &[u8; 8] = b"CELLCGEO";

/// A digest of the sources of the geometry stage and the kinematics, from the build
/// script: an entry made by other code is never read.
const CODE_FINGERPRINT: &str = env!("CELLC_GEOMETRY_FINGERPRINT");

static DISABLED: AtomicBool = AtomicBool::new(false);

/// Turn the cache off for the rest of the process (`--no-cache`).
pub fn disable() {
    DISABLED.store(true, Ordering::Relaxed);
}

/// Where entries are read and written; `None`: the cache is off.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Cache {
    pub dir: Option<PathBuf>,
}

impl Cache {
    /// The cache as the environment sets it (see the module documentation).
    pub fn from_env() -> Cache {
        let var = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty());
        let off = DISABLED.load(Ordering::Relaxed)
            || var("CELLC_NO_CACHE").is_some_and(|v| v != "0" && v != "false");
        if off {
            return Cache::off();
        }
        let dir = var("CELLC_CACHE_DIR")
            .map(PathBuf::from)
            .or_else(|| {
                var("XDG_CACHE_HOME")
                    .map(PathBuf::from)
                    .filter(|p| p.is_absolute())
                    .map(|p| p.join("cellc"))
            })
            .or_else(|| var("HOME").map(|h| PathBuf::from(h).join(".cache").join("cellc")));
        Cache { dir }
    }

    /// A cache in `dir`, whatever the environment says.
    pub fn at(dir: impl Into<PathBuf>) -> Cache {
        Cache {
            dir: Some(dir.into()),
        }
    }

    /// No cache: everything is derived.
    pub fn off() -> Cache {
        Cache { dir: None }
    }

    /// The file of the entry with this key.
    pub fn entry_path(&self, key: &Key) -> Option<PathBuf> {
        self.dir
            .as_ref()
            .map(|d| d.join(format!("{}.geo", key.hex())))
    }
}

/// What the cache did for one derivation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Outcome {
    /// Off, or a cell it does not apply to (no URDF robot, or errors before the plans).
    #[default]
    Unused,
    /// Read from the cache.
    Hit,
    /// Not there (or unusable): derived and stored.
    Stored,
    /// Derived, but the entry could not be written.
    Unwritable,
    /// Derived with errors: nothing stored.
    Failed,
}

impl Outcome {
    pub fn as_str(self) -> &'static str {
        match self {
            Outcome::Unused => "not used",
            Outcome::Hit => "hit",
            Outcome::Stored => "miss, stored",
            Outcome::Unwritable => "miss, not writable",
            Outcome::Failed => "miss, errors (not stored)",
        }
    }
}

/// The key of a cell's entry.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Key(pub [u8; 32]);

impl Key {
    pub fn hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }
}

/// Whether the cache applies to a cell: it has a URDF robot that uses geometry.
pub fn applies(cell: &Cell) -> bool {
    cell.robots
        .iter()
        .any(|r| r.uses_geometry && r.urdf.is_some())
}

fn tool_path(w: &mut Writer, p: &ToolPath) {
    w.usize(p.points.len());
    for &q in &p.points {
        w.vec3(q);
    }
    w.f64(p.length_m);
    w.bool(p.detour);
}

/// The key of a cell's geometry, given the capsule robots' tool paths.
pub fn key(cell: &Cell, capsule_paths: &[Option<Vec<ToolPath>>]) -> Key {
    let mut w = Writer::default();
    w.str("cellc geometry");
    w.u64(FORMAT_VERSION);
    w.str(env!("CARGO_PKG_VERSION"));
    w.str(CODE_FINGERPRINT);
    w.f64(cell.clearance_m);
    w.usize(cell.obstacles.len());
    for o in &cell.obstacles {
        w.vec3(o.center);
        w.vec3(o.size);
        w.bool(o.mesh.is_some());
        if let Some(m) = &o.mesh {
            w.bytes(&m.digest);
        }
    }
    w.usize(cell.tasks.len());
    for t in &cell.tasks {
        w.opt_vec3(t.pos);
        w.vec3(t.normal);
    }
    w.usize(cell.robots.len());
    for (ri, r) in cell.robots.iter().enumerate() {
        w.bool(r.uses_geometry);
        w.opt_vec3(r.base);
        w.opt_vec3(r.home);
        w.usize(r.reach.len());
        for &t in &r.reach {
            w.usize(t);
        }
        w.f64(r.arm_radius_m);
        w.f64(r.shoulder_m);
        w.bool(r.urdf.is_some());
        if let Some(u) = &r.urdf {
            w.bytes(&u.placed.model.files_digest);
            w.str(&u.placed.model.flange);
            w.f64(u.yaw);
            w.vec3(u.tool);
            w.f64(u.joint_speed);
        }
        let paths = capsule_paths.get(ri).and_then(Option::as_ref);
        w.bool(paths.is_some());
        for p in paths.into_iter().flatten() {
            tool_path(&mut w, p);
        }
    }
    Key(Sha256::digest(&w.bytes).into())
}

/// A URDF robot's joint plan as stored: the configurations and, per unordered pair of
/// locations `i < j`, the waypoints of the motion `i → j` and whether the planner made
/// them (the samples and times follow from these, see [`super::joints::motion`]).
#[derive(Clone, Debug, PartialEq)]
pub struct StoredPlan {
    pub configs: Vec<Vec<f64>>,
    pub moves: Vec<(Vec<Vec<f64>>, bool)>,
}

impl StoredPlan {
    pub fn of(plan: &JointPlan) -> StoredPlan {
        let n = plan.configs.len();
        let mut moves = Vec::with_capacity(n * n.saturating_sub(1) / 2);
        for i in 0..n {
            for j in i + 1..n {
                let m = &plan.motions[i * n + j];
                moves.push((m.waypoints.clone(), m.planned));
            }
        }
        StoredPlan {
            configs: plan.configs.clone(),
            moves,
        }
    }
}

/// What an entry holds.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    /// Per robot, its joint plan (`None` for a capsule robot).
    pub plans: Vec<Option<StoredPlan>>,
    /// The derived conflicts of every robot pair that has any, `a < b`, sorted.
    pub derived: Vec<(usize, usize, BitMatrix)>,
    /// The conflict search's counts: motion pairs, broad-phase pairs, exact queries.
    pub counts: [u64; 3],
}

impl Entry {
    fn encode(&self) -> Vec<u8> {
        let mut w = Writer::default();
        w.usize(self.plans.len());
        for p in &self.plans {
            w.bool(p.is_some());
            let Some(p) = p else { continue };
            w.usize(p.configs.len());
            for c in &p.configs {
                w.f64s(c);
            }
            w.usize(p.moves.len());
            for (wps, planned) in &p.moves {
                w.bool(*planned);
                w.usize(wps.len());
                for q in wps {
                    w.f64s(q);
                }
            }
        }
        w.usize(self.derived.len());
        for (a, b, m) in &self.derived {
            w.usize(*a);
            w.usize(*b);
            w.usize(m.rows());
            w.usize(m.cols());
            w.usize(m.words().len());
            for &x in m.words() {
                w.u64(x);
            }
        }
        for c in self.counts {
            w.u64(c);
        }
        w.bytes
    }

    fn decode(bytes: &[u8]) -> Option<Entry> {
        let mut r = Reader::new(bytes);
        let limit = bytes.len();
        let plans = (0..r.len(limit)?)
            .map(|_| {
                if !r.bool()? {
                    return Some(None);
                }
                let configs = (0..r.len(limit)?)
                    .map(|_| r.f64s())
                    .collect::<Option<Vec<_>>>()?;
                let moves = (0..r.len(limit)?)
                    .map(|_| {
                        let planned = r.bool()?;
                        let wps = (0..r.len(limit)?)
                            .map(|_| r.f64s())
                            .collect::<Option<Vec<_>>>()?;
                        Some((wps, planned))
                    })
                    .collect::<Option<Vec<_>>>()?;
                Some(Some(StoredPlan { configs, moves }))
            })
            .collect::<Option<Vec<_>>>()?;
        let derived = (0..r.len(limit)?)
            .map(|_| {
                let (a, b) = (r.len(usize::MAX)?, r.len(usize::MAX)?);
                let (rows, cols) = (r.len(usize::MAX)?, r.len(usize::MAX)?);
                let words = (0..r.len(limit / 8)?)
                    .map(|_| r.u64())
                    .collect::<Option<Vec<_>>>()?;
                Some((a, b, BitMatrix::from_words(rows, cols, words)?))
            })
            .collect::<Option<Vec<_>>>()?;
        let counts = [r.u64()?, r.u64()?, r.u64()?];
        r.done().then_some(Entry {
            plans,
            derived,
            counts,
        })
    }

    /// Whether the entry has the shape of `cell`'s results: a plan exactly for the URDF
    /// robots that use geometry, with a configuration of the model's joints per location
    /// and every motion from its start to its end; conflict blocks of the robots'
    /// sizes, in order. (The key already says the entry is this cell's; this guards
    /// against an entry that decodes but was damaged in a way the checksum missed.)
    pub fn fits(&self, cell: &Cell) -> bool {
        if self.plans.len() != cell.robots.len() {
            return false;
        }
        let locs: Vec<usize> = cell.robots.iter().map(|r| r.reach.len() + 1).collect();
        for ((r, p), &n) in cell.robots.iter().zip(&self.plans).zip(&locs) {
            let want = r.uses_geometry && r.urdf.is_some();
            match (p, &r.urdf) {
                (None, _) if !want => {}
                (Some(p), Some(u)) if want => {
                    let dof = u.placed.model.dof();
                    if p.configs.len() != n
                        || p.configs.iter().any(|c| c.len() != dof)
                        || p.moves.len() != n * (n - 1) / 2
                    {
                        return false;
                    }
                    let mut k = 0;
                    for i in 0..n {
                        for j in i + 1..n {
                            let w = &p.moves[k].0;
                            k += 1;
                            if w.len() < 2
                                || w.iter().any(|q| q.len() != dof)
                                || w[0] != p.configs[i]
                                || w[w.len() - 1] != p.configs[j]
                            {
                                return false;
                            }
                        }
                    }
                }
                _ => return false,
            }
        }
        let mut last = None;
        for (a, b, m) in &self.derived {
            let (a, b) = (*a, *b);
            if a >= b || b >= locs.len() || last >= Some((a, b)) {
                return false;
            }
            last = Some((a, b));
            if m.rows() != locs[a] * locs[a] || m.cols() != locs[b] * locs[b] {
                return false;
            }
        }
        true
    }
}

/// The entry of `key` in `cache`, when there is a sound one that fits `cell`.
pub fn load(cache: &Cache, key: &Key, cell: &Cell) -> Option<Entry> {
    let bytes = std::fs::read(cache.entry_path(key)?).ok()?;
    let payload = unwrap(&bytes, key)?;
    let entry = Entry::decode(payload)?;
    entry.fits(cell).then_some(entry)
}

/// The payload of an entry file: magic, format, key, length, payload, SHA-256 of it.
fn unwrap<'a>(bytes: &'a [u8], key: &Key) -> Option<&'a [u8]> {
    let mut r = Reader::new(bytes);
    let magic = r.bytes()?;
    let format = r.u64()?;
    let stored_key = r.bytes()?;
    let payload = r.bytes()?;
    let sum = r.bytes()?;
    let ok = magic == MAGIC
        && format == FORMAT_VERSION
        && stored_key == key.0
        && r.done()
        && sum == Sha256::digest(payload).as_slice();
    ok.then_some(payload)
}

/// Write an entry (a temporary file renamed into place); whether it was written.
pub fn store(cache: &Cache, key: &Key, entry: &Entry) -> bool {
    let Some(path) = cache.entry_path(key) else {
        return false;
    };
    let payload = entry.encode();
    let mut w = Writer::default();
    w.bytes(MAGIC);
    w.u64(FORMAT_VERSION);
    w.bytes(&key.0);
    w.bytes(&payload);
    w.bytes(&Sha256::digest(&payload));
    let written = write_atomic(&path, &w.bytes).is_ok();
    if written {
        prune(path.parent().unwrap_or(Path::new(".")), &path);
    }
    written
}

/// The most entries a cache folder keeps: the language server stores one for every
/// edit that moves a task, so the oldest go (by modification time) beyond this.
pub const MAX_ENTRIES: usize = 256;

/// Remove the oldest entries of `dir` beyond [`MAX_ENTRIES`], never `keep`; problems
/// are ignored (another process may be pruning too).
fn prune(dir: &Path, keep: &Path) {
    let Ok(read) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<(std::time::SystemTime, PathBuf)> = read
        .filter_map(|e| {
            let p = e.ok()?.path();
            if p.extension()? != "geo" || p == keep {
                return None;
            }
            Some((std::fs::metadata(&p).ok()?.modified().ok()?, p))
        })
        .collect();
    if entries.len() < MAX_ENTRIES {
        return;
    }
    entries.sort();
    for (_, p) in &entries[..entries.len() + 1 - MAX_ENTRIES] {
        let _ = std::fs::remove_file(p);
    }
}

fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    static SERIAL: AtomicU64 = AtomicU64::new(0);
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)?;
    let tmp = dir.join(format!(
        ".{}.{}.{}.tmp",
        path.file_name().and_then(|n| n.to_str()).unwrap_or("entry"),
        std::process::id(),
        SERIAL.fetch_add(1, Ordering::Relaxed)
    ));
    let written = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

#[cfg(test)]
mod tests {
    use std::path::{Path, PathBuf};

    use super::*;
    use crate::pipeline::{Compiled, compile_with, load};
    use crate::source::Sources;

    /// Two IRB 6640 facing each other across a table, two tasks each, one shared: a
    /// cell small enough to derive in a test, with derived conflicts.
    const CELL: &str = r#"cell mini {
  tick = 100 ms;
  clearance = 50 mm;
  kind gun {
    urdf = "robots/irb6640_185_280.urdf";
    flange = tool0;
    tool = (0, 0, 0.45) m;
    joint_speed = 80 %;
    duration = 1 s;
  }
  robot A : gun { base = (0, -1.9, 0) m; base_yaw = 90 deg; home = (0, -1.2, 1.6) m; reach = {t0, t1}; }
  robot B : gun { base = (0.3, 1.9, 0) m; base_yaw = -90 deg; home = (0.3, 1.2, 1.6) m; reach = {t1, t2}; }
  task t0 at (-0.3, -0.3, 0.9) m;
  task t1 at (0.1, 0.0, 0.9) m;
  task t2 at (0.5, 0.3, 0.9) m;
  obstacle table { center = (0, 0, 0.3) m; size = (2.0, 1.0, 0.6) m; }
}
"#;

    /// A fresh folder with the cell and a copy of the robot's model files.
    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("cellc-cache-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("robots")).unwrap();
        let models =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/robots/abb_irb6640_185_280");
        for f in ["irb6640_185_280.urdf", "spot_gun.stl"] {
            std::fs::copy(models.join(f), dir.join("robots").join(f)).unwrap();
        }
        std::fs::write(dir.join("mini.cell"), CELL).unwrap();
        dir
    }

    fn compile(dir: &Path, cache: &Cache) -> Compiled {
        let mut sources = Sources::new();
        let id = load(&mut sources, &dir.join("mini.cell")).unwrap();
        let c = compile_with(&mut sources, id, cache);
        assert!(
            !crate::diagnostics::has_errors(&c.diagnostics),
            "{:?}",
            c.diagnostics
        );
        c
    }

    /// The outcome, after checking that the result is the one derived without a cache.
    fn same_as_fresh(dir: &Path, cache: &Cache) -> Outcome {
        let fresh = compile(dir, &Cache::off());
        assert_eq!(fresh.timings.cache, Outcome::Unused);
        let c = compile(dir, cache);
        assert!(c.layout.is_some());
        // The whole geometry output: every robot's locations, move times, tool paths,
        // joint configurations, motions and samples, the conflict blocks and counts.
        assert_eq!(c.layout, fresh.layout);
        assert_eq!(c.diagnostics, fresh.diagnostics);
        c.timings.cache
    }

    fn edit(path: &Path, from: &str, to: &str) {
        let text = std::fs::read_to_string(path).unwrap();
        assert!(text.contains(from), "{from} in {}", path.display());
        std::fs::write(path, text.replacen(from, to, 1)).unwrap();
    }

    #[test]
    fn cached_results_equal_fresh_ones_and_every_input_invalidates() {
        let dir = scratch("inputs");
        let cache = Cache::at(dir.join("cache"));
        let first = compile(&dir, &cache);
        assert_eq!(first.timings.cache, Outcome::Stored);
        assert!(first.layout.as_ref().unwrap().stats.derived > 0);
        assert_eq!(same_as_fresh(&dir, &cache), Outcome::Hit);
        // Comments and layout are not inputs: still a hit.
        edit(
            &dir.join("mini.cell"),
            "cell mini {",
            "// a note\ncell mini  {",
        );
        assert_eq!(same_as_fresh(&dir, &cache), Outcome::Hit);
        // A task moved: derived again, and the answer is the new cell's.
        edit(&dir.join("mini.cell"), "(0.5, 0.3, 0.9)", "(0.6, 0.3, 0.9)");
        assert_eq!(same_as_fresh(&dir, &cache), Outcome::Stored);
        assert_eq!(same_as_fresh(&dir, &cache), Outcome::Hit);
        // A joint's speed in the URDF: new move times, derived again.
        let urdf = dir.join("robots/irb6640_185_280.urdf");
        let before = compile(&dir, &cache).layout.unwrap();
        edit(&urdf, r#"velocity="1.745""#, r#"velocity="0.9""#);
        assert_eq!(same_as_fresh(&dir, &cache), Outcome::Stored);
        assert_ne!(compile(&dir, &cache).layout.unwrap().robots, before.robots);
        // The mesh's bytes alone (its name): the same geometry, but a new entry.
        edit(
            &dir.join("robots/spot_gun.stl"),
            "solid spot_gun",
            "solid gun",
        );
        assert_eq!(same_as_fresh(&dir, &cache), Outcome::Stored);
        // The clearance.
        edit(
            &dir.join("mini.cell"),
            "clearance = 50 mm",
            "clearance = 80 mm",
        );
        assert_eq!(same_as_fresh(&dir, &cache), Outcome::Stored);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_damaged_entry_is_derived_again_and_an_unwritable_cache_is_no_error() {
        let dir = scratch("damaged");
        let cache = Cache::at(dir.join("cache"));
        assert_eq!(compile(&dir, &cache).timings.cache, Outcome::Stored);
        let entry = std::fs::read_dir(dir.join("cache"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.extension().is_some_and(|x| x == "geo"))
            .expect("an entry");
        let good = std::fs::read(&entry).unwrap();
        let mut flipped = good.clone();
        let mid = flipped.len() / 2;
        flipped[mid] ^= 0x40;
        let mut longer = good.clone();
        longer.push(0);
        let damaged: [&[u8]; 5] = [
            &good[..good.len() / 3],
            &flipped,
            &longer,
            b"",
            b"not an entry at all",
        ];
        for bytes in damaged {
            std::fs::write(&entry, bytes).unwrap();
            assert_eq!(same_as_fresh(&dir, &cache), Outcome::Stored);
            assert_eq!(std::fs::read(&entry).unwrap(), good, "rewritten whole");
        }
        // A payload that decodes but does not fit the cell is refused too.
        let mut sources = Sources::new();
        let id = load(&mut sources, &dir.join("mini.cell")).unwrap();
        let cell = crate::check::check(&mut sources, id).cell.unwrap();
        let k = key(&cell, &[None, None]);
        assert!(entry.ends_with(format!("{}.geo", k.hex())));
        let mut e = Entry::decode(unwrap(&good, &k).unwrap()).unwrap();
        assert!(e.fits(&cell));
        e.plans[0].as_mut().unwrap().configs[1].pop();
        assert!(!e.fits(&cell));
        // A cache "directory" that is a file: derived, nothing written, no error.
        let file = dir.join("mini.cell");
        assert_eq!(same_as_fresh(&dir, &Cache::at(&file)), Outcome::Unwritable);
        // Off, and a capsule-only cell: not used, nothing written.
        assert_eq!(same_as_fresh(&dir, &Cache::off()), Outcome::Unused);
        let capsule = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/underbody.cell");
        let mut sources = Sources::new();
        let id = load(&mut sources, &capsule).unwrap();
        let c = compile_with(&mut sources, id, &Cache::at(dir.join("capsule")));
        assert!(c.layout.is_some());
        assert_eq!(c.timings.cache, Outcome::Unused);
        assert!(!dir.join("capsule").exists());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_full_folder_loses_its_oldest_entries_but_never_the_new_one() {
        let dir = std::env::temp_dir().join(format!("cellc-cache-prune-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let t0 = std::time::SystemTime::UNIX_EPOCH + std::time::Duration::from_secs(1_000_000);
        for i in 0..MAX_ENTRIES + 5 {
            let p = dir.join(format!("{i}.geo"));
            let f = std::fs::File::create(&p).unwrap();
            f.set_modified(t0 + std::time::Duration::from_secs(i as u64))
                .unwrap();
        }
        std::fs::write(dir.join("notes.txt"), "not an entry").unwrap();
        prune(&dir, &dir.join("0.geo"));
        assert_eq!(entries_in(&dir), MAX_ENTRIES);
        assert!(dir.join("0.geo").exists() && dir.join("notes.txt").exists());
        assert!((1..=5).all(|i| !dir.join(format!("{i}.geo")).exists()));
        assert!(dir.join("6.geo").exists());
        let _ = std::fs::remove_dir_all(&dir);
    }

    fn entries_in(dir: &Path) -> usize {
        std::fs::read_dir(dir)
            .unwrap()
            .filter(|e| {
                e.as_ref()
                    .unwrap()
                    .path()
                    .extension()
                    .is_some_and(|x| x == "geo")
            })
            .count()
    }
}
