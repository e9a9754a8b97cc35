//! `cellc fmt`: idempotent, keeps every comment and the checked model (and, on the
//! error fixtures, the diagnostics' codes and messages), and holds on every `.cell`
//! file of the repository.

use std::path::{Path, PathBuf};

use cellc::format::{FormatError, format};
use cellc::source::{FileId, Sources};
use proptest::prelude::*;
use proptest::test_runner::RngSeed;

/// Every valid `.cell` file of the repository (those `scripts/test` checks too).
fn valid_files() -> Vec<PathBuf> {
    let mut out = Vec::new();
    for dir in [
        "../examples",
        "../stdlib",
        "fixtures/ok",
        "fixtures/ok/lib",
        "fixtures/storm",
    ] {
        out.extend(cellc_tests::cell_files(Path::new(dir)));
    }
    assert!(out.len() >= 20, "{out:?}");
    out
}

/// What the checker makes of a text, spans left out: the model (or none) and every
/// diagnostic's code and message. White space is dropped, so that a property's text as
/// written compares equal across a change of layout.
fn meaning(name: &Path, text: &str) -> String {
    let mut sources = Sources::new();
    let dir = name.parent().unwrap_or(Path::new("."));
    let canonical = std::fs::canonicalize(dir).unwrap().join("fmt_probe.cell");
    let id = sources.add(
        name.display().to_string(),
        text,
        cellc::source::Origin::Disk(canonical),
    );
    let checked = cellc::check::check(&mut sources, id);
    let diags: Vec<String> = checked
        .diagnostics
        .iter()
        .map(|d| format!("{} {}", d.code.as_str(), d.message))
        .collect();
    let raw = format!("{:?}\n{diags:?}", checked.cell);
    strip_spans(&raw)
}

fn strip_spans(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut rest = s;
    while let Some(i) = rest.find("start: ") {
        out.push_str(&rest[..i]);
        let after = &rest[i..];
        let end = after.find('}').unwrap_or(after.len());
        rest = &after[end..];
    }
    out.push_str(rest);
    // A line break inside a property's text shows as `\\n` in the debug text.
    out.replace("\\n", " ")
        .chars()
        .filter(|c| !c.is_whitespace())
        .collect()
}

fn comments(text: &str) -> Vec<String> {
    // Good enough for the fixtures: no `//` or `/*` inside their strings.
    let mut out = Vec::new();
    let mut rest = text;
    loop {
        let (l, b) = (rest.find("//"), rest.find("/*"));
        let i = match (l, b) {
            (Some(l), Some(b)) => l.min(b),
            (Some(i), None) | (None, Some(i)) => i,
            (None, None) => break,
        };
        let tail = &rest[i..];
        let end = if tail.starts_with("//") {
            tail.find('\n').unwrap_or(tail.len())
        } else {
            tail.find("*/").map_or(tail.len(), |e| e + 2)
        };
        out.push(tail[..end].trim_end().to_string());
        rest = &tail[end..];
    }
    out
}

/// Every `.cell` file under `dir`, sub-folders too (build output and tools' folders
/// left out), sorted.
fn all_cell_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()))
        .map(|e| e.expect("directory entry").path())
        .collect();
    entries.sort();
    for p in entries {
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        if p.is_dir() {
            if !name.starts_with('.') && name != "target" && name != "node_modules" {
                all_cell_files(&p, out);
            }
        } else if name.ends_with(".cell") {
            out.push(p);
        }
    }
}

/// `cellc fmt --check` holds on every `.cell` file of the repository. The only files
/// it may refuse are error fixtures with lexical or syntax errors (the formatter leaves
/// broken text alone), and those must be refused, not half formatted.
#[test]
fn fmt_check_holds_on_every_cell_file_of_the_repository() {
    let mut files = Vec::new();
    all_cell_files(Path::new(".."), &mut files);
    let mut formattable = Vec::new();
    let mut refused = 0;
    for p in &files {
        let text = std::fs::read_to_string(p).unwrap();
        match format(FileId(0), &text) {
            Ok(out) => {
                assert_eq!(out, text, "{} is not in `cellc fmt`'s layout", p.display());
                formattable.push(p.to_str().unwrap().to_string());
            }
            Err(FormatError::Syntax(d)) => {
                assert!(
                    p.starts_with("../tests/fixtures/err"),
                    "{} does not parse: {d:?}",
                    p.display()
                );
                refused += 1;
            }
            Err(FormatError::Internal(m)) => panic!("{}: {m}", p.display()),
        }
    }
    // The examples, the standard library and most fixtures.
    assert!(formattable.len() >= 60, "{formattable:?}");
    assert!(refused <= 25, "{refused} files refused");
    for must in ["../examples/underbody.cell", "../stdlib/robots.cell"] {
        assert!(formattable.iter().any(|f| f == must), "{must} not found");
    }
    // The command says the same.
    let mut out = Vec::new();
    let mut err = codespan_reporting::term::termcolor::NoColor::new(Vec::new());
    let mut args = vec!["cellc".to_string(), "fmt".into(), "--check".into()];
    args.extend(formattable);
    let code = cellc_cli::run(args, &mut out, &mut err);
    let err = String::from_utf8(err.into_inner()).unwrap();
    assert_eq!(
        (code, String::from_utf8(out).unwrap()),
        (0, String::new()),
        "{err}"
    );
}

/// A file's text with its layout undone: every line trimmed and joined to the next with
/// one space, except around line comments. What `fmt` makes of it is its layout from
/// scratch.
fn flatten(text: &str) -> String {
    let mut out = String::new();
    // Inside a block comment that spans lines, lines are kept as they are.
    let mut in_block = false;
    for line in text.lines() {
        if in_block {
            out.push_str(line);
            out.push('\n');
            in_block = !line.contains("*/");
            continue;
        }
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        // A comment on a line of its own stays on a line of its own.
        if line.starts_with("//") && !out.is_empty() && !out.ends_with('\n') {
            out.pop();
            out.push('\n');
        }
        out.push_str(line);
        let opens = line
            .rfind("/*")
            .is_some_and(|o| line.rfind("*/").is_none_or(|c| c < o));
        in_block = opens;
        out.push(if opens || line.contains("//") {
            '\n'
        } else {
            ' '
        });
    }
    out
}

/// Every fixture and example, its layout undone, formatted: one snapshot of the layout
/// `fmt` chooses. Formatting keeps what the checker says about each file (the model,
/// or the diagnostics' codes and messages), every comment, and is idempotent.
#[test]
fn fmt_of_every_fixture_flattened() {
    let mut snap = String::new();
    let mut formatted = 0;
    let mut files = Vec::new();
    for dir in [
        "fixtures/ok",
        "fixtures/err",
        "fixtures/storm",
        "../examples",
    ] {
        files.extend(cellc_tests::cell_files(Path::new(dir)));
    }
    for p in &files {
        let text = std::fs::read_to_string(p).unwrap();
        let flat = flatten(&text);
        let name = p.display().to_string();
        match format(FileId(0), &flat) {
            Ok(out) => {
                formatted += 1;
                assert_eq!(format(FileId(0), &out).unwrap(), out, "{name}");
                assert_eq!(meaning(p, &out), meaning(p, &text), "{name}");
                assert_eq!(comments(&out), comments(&text), "{name}");
                snap.push_str(&format!("=== {name}\n{out}"));
            }
            Err(FormatError::Syntax(d)) => {
                assert!(cellc::diagnostics::has_errors(&d));
                assert!(p.starts_with("fixtures/err"), "{name}");
                snap.push_str(&format!("=== {name}: not formatted (syntax errors)\n"));
            }
            Err(FormatError::Internal(m)) => panic!("{name}: {m}"),
        }
    }
    assert!(formatted >= 50, "{formatted}");
    insta::assert_snapshot!("fmt_fixtures_flattened", snap);
}

/// The command: `--check` lists what would change and exits 1; in place rewrites.
#[test]
fn command_check_and_rewrite() {
    let dir = std::env::temp_dir().join(format!("cellc-fmt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("a.cell");
    std::fs::write(&file, "cell a{tick=1 s;robot Rb{reach={t};}task t;}").unwrap();
    let run = |args: &[&str]| {
        let mut out = Vec::new();
        let mut err = codespan_reporting::term::termcolor::NoColor::new(Vec::new());
        let mut all = vec!["cellc", "fmt"];
        all.extend_from_slice(args);
        let code = cellc_cli::run(all.iter().map(std::ffi::OsString::from), &mut out, &mut err);
        (code, String::from_utf8(out).unwrap())
    };
    let f = file.to_str().unwrap();
    let (code, out) = run(&["--check", f]);
    assert_eq!((code, out.trim()), (1, f));
    assert_eq!(run(&[f]).0, 0);
    assert_eq!(
        std::fs::read_to_string(&file).unwrap(),
        "cell a {\n  tick = 1 s;\n  robot Rb { reach = {t}; }\n  task t;\n}\n"
    );
    assert_eq!(run(&["--check", f]), (0, String::new()));
    std::fs::write(&file, "cell a { tick = ; }").unwrap();
    assert_eq!(run(&[f]).0, 1);
    assert_eq!(
        std::fs::read_to_string(&file).unwrap(),
        "cell a { tick = ; }"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[derive(Clone, Debug)]
enum Edit {
    DeleteLine(usize),
    DuplicateLine(usize),
    SwapLines(usize, usize),
    JoinLine(usize),
    BreakAt(usize),
    CommentAfter(usize),
    Spaces(usize, usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        any::<usize>().prop_map(Edit::DeleteLine),
        any::<usize>().prop_map(Edit::DuplicateLine),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Edit::SwapLines(a, b)),
        any::<usize>().prop_map(Edit::JoinLine),
        any::<usize>().prop_map(Edit::BreakAt),
        any::<usize>().prop_map(Edit::CommentAfter),
        (any::<usize>(), 1usize..6).prop_map(|(a, n)| Edit::Spaces(a, n)),
    ]
}

fn apply(text: &str, e: &Edit) -> String {
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    if lines.is_empty() {
        return text.to_string();
    }
    let n = lines.len();
    match *e {
        Edit::DeleteLine(i) => {
            lines.remove(i % n);
        }
        Edit::DuplicateLine(i) => {
            let l = lines[i % n].clone();
            lines.insert(i % n, l);
        }
        Edit::SwapLines(a, b) => lines.swap(a % n, b % n),
        Edit::JoinLine(i) if n > 1 => {
            let i = i % (n - 1);
            if !lines[i].contains("//") {
                let next = lines.remove(i + 1);
                lines[i].push(' ');
                lines[i].push_str(&next);
            }
        }
        Edit::JoinLine(_) => {}
        Edit::CommentAfter(i) => lines[i % n].push_str(" /* c */"),
        Edit::BreakAt(i) | Edit::Spaces(i, _) => {
            // At a space outside comments and strings (the start of a line's code).
            let spaces: Vec<usize> = text
                .char_indices()
                .filter(|&(_, c)| c == ' ')
                .map(|(k, _)| k)
                .collect();
            if spaces.is_empty() {
                return text.to_string();
            }
            let at = spaces[i % spaces.len()];
            let line_start = text[..at].rfind('\n').map_or(0, |k| k + 1);
            if text[line_start..at].contains("//") || text[line_start..at].contains('"') {
                return text.to_string();
            }
            let insert = match *e {
                Edit::Spaces(_, k) => " ".repeat(k),
                _ => "\n".to_string(),
            };
            return format!("{}{insert}{}", &text[..at], &text[at..]);
        }
    }
    lines.join("\n") + "\n"
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, rng_seed: RngSeed::Fixed(7), ..ProptestConfig::default() })]

    /// On mutated valid files: whatever parses formats idempotently, keeps the comments
    /// and means the same.
    #[test]
    fn fmt_is_idempotent_and_keeps_the_meaning(
        seed in any::<prop::sample::Index>(),
        edits in prop::collection::vec(edit(), 0..6),
    ) {
        let files = valid_files();
        let path = seed.get(&files);
        let mut text = std::fs::read_to_string(path).unwrap();
        for e in &edits {
            text = apply(&text, e);
        }
        match format(FileId(0), &text) {
            Ok(out) => {
                prop_assert_eq!(&format(FileId(0), &out).unwrap(), &out);
                prop_assert_eq!(comments(&out), comments(&text));
                prop_assert_eq!(meaning(path, &out), meaning(path, &text));
            }
            Err(FormatError::Syntax(d)) => prop_assert!(cellc::diagnostics::has_errors(&d)),
            Err(FormatError::Internal(m)) => prop_assert!(false, "{}", m),
        }
    }
}
