fn main() {
    std::process::exit(cellc::cli::main());
}
