//! The geometry cache and `cellc gen --urdf` from the command line, with the real
//! binary (`CARGO_BIN_EXE_cellc`) and a cache folder of the test's own
//! (`CELLC_CACHE_DIR`): the first `check` derives and stores, the second reads; `show`
//! prints the same from the cache as without it; `--no-cache` and `CELLC_NO_CACHE=1`
//! leave the cache alone; a cache that cannot be written is no error.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cellc-cli-cache-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn cellc(cache: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cellc"))
        .args(args)
        .env("CELLC_CACHE_DIR", cache)
        .env_remove("CELLC_NO_CACHE")
        .env("NO_COLOR", "1")
        .output()
        .expect("cellc runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The `cache: …` part of `check --timings`.
fn cache_use(o: &Output) -> String {
    let err = stderr(o);
    assert!(o.status.success(), "{err}");
    let line = err
        .lines()
        .find(|l| l.starts_with("timings: "))
        .unwrap_or_else(|| panic!("no timings line in {err}"));
    line.split("; cache: ")
        .nth(1)
        .and_then(|r| r.split(';').next())
        .unwrap_or_default()
        .to_string()
}

fn entries(dir: &Path) -> usize {
    std::fs::read_dir(dir).map_or(0, |d| {
        d.filter(|e| {
            e.as_ref()
                .is_ok_and(|e| e.path().extension().is_some_and(|x| x == "geo"))
        })
        .count()
    })
}

#[test]
fn check_stores_then_reads_and_show_is_the_same_either_way() {
    let dir = scratch("roundtrip");
    let cache = dir.join("cache");
    // A generated URDF line written outside examples/, naming the models absolutely.
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/robots");
    let models = std::fs::canonicalize(models).unwrap();
    let generated = cellc(
        &cache,
        &[
            "gen",
            "--urdf",
            "--models",
            models.to_str().unwrap(),
            "--robots",
            "2",
            "--tasks",
            "4",
        ],
    );
    assert!(generated.status.success(), "{}", stderr(&generated));
    let cell = dir.join("line.cell");
    std::fs::write(&cell, &generated.stdout).unwrap();
    let path = cell.to_str().unwrap();

    assert_eq!(
        cache_use(&cellc(&cache, &["check", "--timings", path])),
        "miss, stored"
    );
    assert_eq!(entries(&cache), 1);
    assert_eq!(
        cache_use(&cellc(&cache, &["check", "--timings", path])),
        "hit"
    );
    let cached = cellc(&cache, &["show", path]);
    let fresh = cellc(&cache, &["--no-cache", "show", path]);
    assert!(cached.status.success() && fresh.status.success());
    assert!(String::from_utf8_lossy(&fresh.stdout).contains("R00"));
    assert_eq!(cached.stdout, fresh.stdout);

    // Off: the flag (before or after the subcommand) and the variable.
    let other = dir.join("other-cache");
    for args in [
        &["--no-cache", "check", "--timings", path][..],
        &["check", "--timings", "--no-cache", path][..],
    ] {
        assert_eq!(cache_use(&cellc(&other, args)), "not used");
    }
    let mut off = Command::new(env!("CARGO_BIN_EXE_cellc"));
    off.args(["check", "--timings", path])
        .env("CELLC_CACHE_DIR", &other)
        .env("CELLC_NO_CACHE", "1");
    assert_eq!(cache_use(&off.output().unwrap()), "not used");
    assert!(!other.exists());

    // A cache "folder" that is a file: derived, no error.
    assert_eq!(
        cache_use(&cellc(&cell, &["check", "--timings", path])),
        "miss, not writable"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
