use std::hash::{DefaultHasher, Hasher};

fn main() {
    // Generates $OUT_DIR/syntax/grammar.rs from src/syntax/grammar.lalrpop.
    lalrpop::Configuration::new()
        .use_cargo_dir_conventions()
        .process()
        .expect("the cell grammar must build");
    // The geometry cache keys its entries by the code that made them too: a digest of
    // the geometry stage's and the kinematics' sources (not cryptographic; it only has
    // to change when they do).
    let mut h = DefaultHasher::new();
    for dir in ["src/geometry", "src/kinematics"] {
        let mut files: Vec<_> = std::fs::read_dir(dir)
            .expect("the geometry sources are there")
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "rs"))
            .collect();
        files.sort();
        for f in files {
            h.write(f.to_string_lossy().as_bytes());
            h.write(&std::fs::read(&f).expect("a source file reads"));
        }
        println!("cargo:rerun-if-changed={dir}");
    }
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=src/syntax/grammar.lalrpop");
    println!(
        "cargo:rustc-env=CELLC_GEOMETRY_FINGERPRINT={:016x}",
        h.finish()
    );
}
