fn main() {
    // Generates $OUT_DIR/syntax/grammar.rs from src/syntax/grammar.lalrpop.
    lalrpop::Configuration::new()
        .use_cargo_dir_conventions()
        .process()
        .expect("the cell grammar must build");
}
