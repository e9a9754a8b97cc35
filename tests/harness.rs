//! Shared helpers of the cellc test suite: finding fixtures, checking them through the
//! library exactly as `cellc check` does, and reading the expectations written in them.
//!
//! An error fixture marks each diagnostic it expects with `<- CODE` in a comment on the
//! line where the diagnostic's primary label must start (several codes may follow one
//! arrow). The tests compare those marks with what the checker reports, independently of
//! the snapshot of the rendered text.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use cellc::check::Checked;
use cellc::diagnostics::{Code, Diagnostic};
use cellc::source::Sources;

/// The workspace's root folder.
pub fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the tests crate lies in the workspace")
}

/// The Python with stormpy that the Storm cross-checks run: `$CELLC_PYTHON`, or the
/// workspace's `.venv` that `scripts/test` makes. `None` only when `CELLC_SKIP_STORM=1`
/// asks to skip them (said on standard error); a missing Python fails the test.
pub fn storm_python() -> Option<PathBuf> {
    if std::env::var_os("CELLC_SKIP_STORM").is_some_and(|v| v == "1") {
        eprintln!("CELLC_SKIP_STORM=1: the Storm cross-checks are skipped");
        return None;
    }
    let p = std::env::var_os("CELLC_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join(".venv/bin/python"));
    assert!(
        p.exists(),
        "no Python with stormpy at {}: run ./scripts/test (it installs stormpy), or set CELLC_SKIP_STORM=1 to skip",
        p.display()
    );
    Some(p)
}

/// The folder of the fixtures, relative to the package (cargo runs tests from there), so
/// that file names in rendered diagnostics do not depend on where the tree is checked out.
pub fn fixtures() -> PathBuf {
    PathBuf::from("fixtures")
}

/// The `.cell` files directly in `dir` (not in sub-folders such as `lib/`), sorted.
pub fn cell_files(dir: &Path) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()))
        .map(|e| e.expect("directory entry").path())
        .filter(|p| p.is_file() && p.extension().is_some_and(|x| x == "cell"))
        .collect();
    out.sort();
    out
}

/// Check one file through the library, as `cellc check` does (the front end only).
pub fn check_file(path: &Path) -> (Sources, Checked) {
    let mut sources = Sources::new();
    let checked = cellc::pipeline::load_and_check(&mut sources, path)
        .unwrap_or_else(|e| panic!("cannot load {}: {e}", path.display()));
    (sources, checked)
}

/// Check one file and derive its geometry (`cellc::pipeline::compile`): every
/// diagnostic the language promises, front end and geometry.
pub fn compile_file(path: &Path) -> (Sources, cellc::pipeline::Compiled) {
    let mut sources = Sources::new();
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    let canonical = std::fs::canonicalize(path).unwrap();
    let id = sources.add(
        path.display().to_string(),
        text,
        cellc::source::Origin::Disk(canonical),
    );
    let compiled = cellc::pipeline::compile(&mut sources, id);
    (sources, compiled)
}

/// (file name, 1-based line, code) of one diagnostic or one expectation mark.
pub type Site = (String, usize, String);

/// The primary sites of diagnostics, counted.
pub fn actual_sites(sources: &Sources, diags: &[Diagnostic]) -> BTreeMap<Site, usize> {
    let mut out = BTreeMap::new();
    for d in diags {
        let site = match &d.primary {
            Some(p) => {
                let (line, _) = sources.line_col(p.span.file, p.span.start);
                (sources.name(p.span.file).to_string(), line, d.code.as_str())
            }
            None => ("<no primary label>".to_string(), 0, d.code.as_str()),
        };
        *out.entry(site).or_insert(0) += 1;
    }
    out
}

/// The `<- CODE …` marks in the text of one file.
pub fn marks_in(name: &str, text: &str) -> BTreeMap<Site, usize> {
    let mut out = BTreeMap::new();
    for (i, line) in text.lines().enumerate() {
        let Some(at) = line.find("<- ") else { continue };
        for word in line[at + 3..].split_whitespace() {
            let Some(code) = Code::parse(word) else { break };
            *out.entry((name.to_string(), i + 1, code.as_str()))
                .or_insert(0) += 1;
        }
    }
    out
}

/// The marks in every file of `paths` (the fixture and the libraries it imports).
pub fn marks(paths: &[PathBuf]) -> BTreeMap<Site, usize> {
    let mut out = BTreeMap::new();
    for p in paths {
        let text = std::fs::read_to_string(p).unwrap_or_default();
        for (site, n) in marks_in(&p.display().to_string(), &text) {
            *out.entry(site).or_insert(0) += n;
        }
    }
    out
}

/// The diagnostic code a fixture is named after: `E0102_unknown_task.cell` → E0102.
pub fn code_of_fixture(path: &Path) -> Option<Code> {
    let stem = path.file_stem()?.to_str()?;
    Code::parse(stem.split('_').next()?)
}

/// The fixture's description: its leading `//` comment lines, joined.
pub fn description(text: &str) -> String {
    text.lines()
        .take_while(|l| l.trim_start().starts_with("//"))
        .map(|l| l.trim_start().trim_start_matches('/').trim())
        .filter(|l| !l.starts_with("expect:"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Every file on disk loaded while checking, as it is named in diagnostics.
pub fn loaded_disk_files(sources: &Sources) -> Vec<PathBuf> {
    use codespan_reporting::files::Files;
    let mut out = Vec::new();
    for id in (0u32..).map(cellc::source::FileId) {
        let Ok(name) = Files::name(sources, id) else {
            break;
        };
        if let cellc::source::Origin::Disk(_) = sources.origin(id) {
            out.push(PathBuf::from(name));
        }
    }
    out
}
