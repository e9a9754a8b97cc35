//! Property tests: the lexer, the parser and the whole checker never panic, whatever
//! the input; mutated valid files give diagnostics, never a crash.

use cellc::source::{FileId, Sources};
use proptest::prelude::*;

/// Valid texts to mutate: the examples and the valid fixtures.
fn seeds() -> &'static [String] {
    static SEEDS: std::sync::OnceLock<Vec<String>> = std::sync::OnceLock::new();
    SEEDS.get_or_init(load_seeds)
}

fn load_seeds() -> Vec<String> {
    let mut out = Vec::new();
    for dir in ["../examples", "fixtures/ok"] {
        for p in cellc_tests::cell_files(std::path::Path::new(dir)) {
            out.push(std::fs::read_to_string(p).unwrap());
        }
    }
    assert!(out.len() >= 10);
    out
}

/// Lex, parse and check `text`; check that every diagnostic points into the text.
fn run_all(text: &str) {
    let mut diags = Vec::new();
    let tokens = cellc::syntax::lexer::lex(FileId(0), text, &mut diags);
    for (l, _, r) in &tokens {
        assert!(l <= r && *r <= text.len());
    }
    let (tree, diags) = cellc::syntax::parse(FileId(0), text);
    assert!(tree.is_some() || cellc::diagnostics::has_errors(&diags));
    let mut sources = Sources::new();
    let checked = cellc::check::check_text(&mut sources, "fuzz.cell", text);
    for d in &checked.diagnostics {
        for l in d.primary.iter().chain(&d.secondary) {
            let t = sources.text(l.span.file);
            assert!(
                l.span.start <= l.span.end && l.span.end as usize <= t.len(),
                "{d:?}"
            );
            assert!(t.is_char_boundary(l.span.start as usize), "{d:?}");
            assert!(t.is_char_boundary(l.span.end as usize), "{d:?}");
        }
    }
    // Rendering and JSON work for every diagnostic.
    let _ = cellc::diagnostics::render_plain(&sources, &checked.diagnostics);
    for d in &checked.diagnostics {
        let _ = cellc::diagnostics::to_json(&sources, d);
    }
    if checked.cell.is_some() {
        assert!(!cellc::diagnostics::has_errors(&checked.diagnostics));
    }
}

#[derive(Clone, Debug)]
enum Mutation {
    Delete(usize),
    Duplicate(usize),
    Swap(usize, usize),
    Insert(usize, &'static str),
}

const PUNCT: &[&str] = &[
    "{", "}", "(", ")", "[", "]", ",", ";", ":", ".", "=", "-", "->", "<->", "!", "&", "|", "<",
    "<=", ">=", "=?", "/", "%", "\"", "/*", "*/", "//", "1e999", "task", "at", "P", "home",
];

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        any::<usize>().prop_map(Mutation::Delete),
        any::<usize>().prop_map(Mutation::Duplicate),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::Swap(a, b)),
        (any::<usize>(), proptest::sample::select(PUNCT)).prop_map(|(a, p)| Mutation::Insert(a, p)),
    ]
}

/// Apply mutations to token-sized slices of `text` (the lexer's tokens; where the text
/// no longer lexes well, whatever slices it gives).
fn mutate(text: &str, muts: &[Mutation]) -> String {
    let mut s = text.to_string();
    for m in muts {
        let mut sink = Vec::new();
        let toks: Vec<(usize, usize)> = cellc::syntax::lexer::lex(FileId(0), &s, &mut sink)
            .iter()
            .map(|(l, _, r)| (*l, *r))
            .collect();
        if toks.is_empty() {
            break;
        }
        let pick = |i: usize| toks[i % toks.len()];
        s = match m {
            Mutation::Delete(i) => {
                let (l, r) = pick(*i);
                format!("{}{}", &s[..l], &s[r..])
            }
            Mutation::Duplicate(i) => {
                let (l, r) = pick(*i);
                format!("{}{}{}", &s[..r], &s[l..r], &s[r..])
            }
            Mutation::Swap(i, j) => {
                let (a, b) = (pick(*i), pick(*j));
                let (a, b) = if a.0 <= b.0 { (a, b) } else { (b, a) };
                if a == b || a.1 > b.0 {
                    continue;
                }
                format!(
                    "{}{}{}{}{}",
                    &s[..a.0],
                    &s[b.0..b.1],
                    &s[a.1..b.0],
                    &s[a.0..a.1],
                    &s[b.1..]
                )
            }
            Mutation::Insert(i, p) => {
                let (l, _) = pick(*i);
                format!("{}{} {}", &s[..l], p, &s[l..])
            }
        };
    }
    s
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        run_all(&String::from_utf8_lossy(&bytes));
    }

    #[test]
    fn cell_like_text_never_panics(words in proptest::collection::vec(
        proptest::sample::select(&[
            "cell", "c", "{", "}", "robot", "R1", "task", "t", "at", "(", "0", ",", "1.5", ")",
            "m", "s", ";", "=", "reach", "after", "move", "home", "->", "<->", "conflict", ".",
            "property", "p", "P", ">=", "[", "F", "G", "U", "X", "]", "!", "&", "|", "done",
            "kind", "k", ":", "import", "std", "-", "%", "/", "duration", "tick", "obstacle",
        ][..]), 0..80)) {
        run_all(&words.join(" "));
    }

    #[test]
    fn mutated_valid_files_never_panic(
        which in any::<usize>(),
        muts in proptest::collection::vec(mutation(), 1..6),
    ) {
        let seeds = seeds();
        let text = mutate(&seeds[which % seeds.len()], &muts);
        run_all(&text);
    }
}
