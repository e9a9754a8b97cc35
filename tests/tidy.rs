//! Tidy checks of the code's layout, as `docs/ARCHITECTURE.md` states it: no import
//! circle among the modules of a crate, no printing or exiting in the library crates,
//! no over-long function or source file unless the architecture document names it and
//! says why, every module with its `//!` line, and every source file named in the
//! document (and nothing named there that is gone).
//!
//! It reads the sources as text with a small lexer of its own (comments and literals
//! blanked, `#[cfg(test)]` modules set aside): the checks need paths, braces and line
//! numbers, not types, and a parser crate would make this test build for longer than
//! the checks take to run.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

/// The longest function body, in lines, and the longest source file without its tests.
const MAX_FN_LINES: usize = 150;
const MAX_FILE_LINES: usize = 800;

/// A crate's source root and whether it is a library that must never print.
struct Root {
    dir: &'static str,
    library: bool,
}

const ROOTS: &[Root] = &[
    Root {
        dir: "compiler/src",
        library: true,
    },
    Root {
        dir: "compiler/cli/src",
        library: false,
    },
    Root {
        dir: "runtime/src",
        library: true,
    },
    Root {
        dir: "python/src",
        library: true,
    },
];

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the tests crate lies in the repository")
        .to_path_buf()
}

/// One source file of a crate.
struct File {
    /// Path relative to the repository, with `/`.
    path: String,
    /// Path relative to the crate's source root.
    rel: String,
    /// The module path below the crate root (`[]` for lib.rs and main.rs).
    module: Vec<String>,
    raw: String,
    /// The text with comments and literals blanked (newlines kept).
    code: String,
    /// `code` with `#[cfg(test)]` items blanked too.
    prod: String,
    /// A whole file of tests (declared `#[cfg(test)] mod name;`).
    test_file: bool,
}

fn rs_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<PathBuf> = entries.filter_map(|e| e.ok()).map(|e| e.path()).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rs_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

fn module_of(rel: &str) -> Vec<String> {
    let mut parts: Vec<String> = rel.split('/').map(str::to_string).collect();
    let last = parts.pop().unwrap_or_default();
    match last.as_str() {
        "lib.rs" | "main.rs" if parts.is_empty() => {}
        "mod.rs" => {}
        _ => parts.push(last.trim_end_matches(".rs").to_string()),
    }
    parts
}

/// Blank comments, strings and character literals, keeping every newline and the
/// length of the text, so that offsets and line numbers stay those of the file.
fn blank(src: &str) -> String {
    let b = src.as_bytes();
    let mut out = b.to_vec();
    let mut i = 0;
    let wipe = |out: &mut Vec<u8>, from: usize, to: usize| {
        for c in &mut out[from..to] {
            if *c != b'\n' {
                *c = b' ';
            }
        }
    };
    while i < b.len() {
        let c = b[i];
        if c == b'/' && b.get(i + 1) == Some(&b'/') {
            let end = src[i..].find('\n').map_or(b.len(), |n| i + n);
            wipe(&mut out, i, end);
            i = end;
        } else if c == b'/' && b.get(i + 1) == Some(&b'*') {
            let (mut depth, mut j) = (1, i + 2);
            while j < b.len() && depth > 0 {
                if b[j] == b'/' && b.get(j + 1) == Some(&b'*') {
                    depth += 1;
                    j += 2;
                } else if b[j] == b'*' && b.get(j + 1) == Some(&b'/') {
                    depth -= 1;
                    j += 2;
                } else {
                    j += 1;
                }
            }
            wipe(&mut out, i, j);
            i = j;
        } else if c == b'r'
            && (b.get(i + 1) == Some(&b'"') || b.get(i + 1) == Some(&b'#'))
            && (i == 0 || !is_ident(b[i - 1]))
        {
            let mut j = i + 1;
            let mut hashes = 0;
            while b.get(j) == Some(&b'#') {
                hashes += 1;
                j += 1;
            }
            if b.get(j) != Some(&b'"') {
                i += 1;
                continue;
            }
            let close: String = std::iter::once('"')
                .chain(std::iter::repeat_n('#', hashes))
                .collect();
            let end = src[j + 1..]
                .find(&close)
                .map_or(b.len(), |n| j + 1 + n + close.len());
            wipe(&mut out, i, end);
            i = end;
        } else if c == b'"' {
            let mut j = i + 1;
            while j < b.len() && b[j] != b'"' {
                j += if b[j] == b'\\' { 2 } else { 1 };
            }
            let end = (j + 1).min(b.len());
            wipe(&mut out, i, end);
            i = end;
        } else if c == b'\'' {
            // A character literal ('a', '\n', '\u{1F600}') or a lifetime ('a).
            let end = if b.get(i + 1) == Some(&b'\\') {
                src[i + 2..].find('\'').map(|n| i + 2 + n + 1)
            } else {
                let ch = src[i + 1..].chars().next();
                ch.and_then(|ch| {
                    let after = i + 1 + ch.len_utf8();
                    (b.get(after) == Some(&b'\'')).then_some(after + 1)
                })
            };
            match end {
                Some(end) => {
                    wipe(&mut out, i, end);
                    i = end;
                }
                None => i += 1,
            }
        } else {
            i += 1;
        }
    }
    String::from_utf8(out).unwrap_or_default()
}

fn is_ident(c: u8) -> bool {
    c.is_ascii_alphanumeric() || c == b'_'
}

/// The offset just past the brace block that opens at or after `from`, or at the `;`
/// that ends an item without a body.
fn item_end(code: &str, from: usize) -> usize {
    let b = code.as_bytes();
    let mut i = from;
    while i < b.len() && b[i] != b'{' && b[i] != b';' {
        i += 1;
    }
    if i >= b.len() || b[i] == b';' {
        return (i + 1).min(b.len());
    }
    let mut depth = 0usize;
    while i < b.len() {
        match b[i] {
            b'{' => depth += 1,
            b'}' => {
                depth -= 1;
                if depth == 0 {
                    return i + 1;
                }
            }
            _ => {}
        }
        i += 1;
    }
    b.len()
}

/// `code` with every item under `#[cfg(test)]` blanked; the names of test modules
/// declared without a body (`#[cfg(test)] mod tests;`).
fn strip_tests(code: &str) -> (String, Vec<String>) {
    let mut out = code.to_string().into_bytes();
    let mut files = Vec::new();
    let mut at = 0;
    while let Some(n) = code[at..].find("#[cfg(test)]") {
        let start = at + n;
        let after = start + "#[cfg(test)]".len();
        let rest = code[after..].trim_start();
        if let Some(decl) = rest.strip_prefix("mod ") {
            let name: String = decl
                .trim_start()
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            let tail = decl.trim_start()[name.len()..].trim_start();
            if tail.starts_with(';') {
                files.push(name);
            }
        }
        let end = item_end(code, after);
        for c in &mut out[start..end] {
            if *c != b'\n' {
                *c = b' ';
            }
        }
        at = end;
    }
    (String::from_utf8(out).unwrap_or_default(), files)
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset].bytes().filter(|&c| c == b'\n').count() + 1
}

fn load(root: &Root) -> Vec<File> {
    let base = repo().join(root.dir);
    let mut paths = Vec::new();
    rs_files(&base, &mut paths);
    let mut files: Vec<File> = paths
        .iter()
        .map(|p| {
            let raw = fs::read_to_string(p).unwrap_or_default();
            let rel = p
                .strip_prefix(&base)
                .unwrap_or(p)
                .to_string_lossy()
                .replace('\\', "/");
            let code = blank(&raw);
            let (prod, _) = strip_tests(&code);
            File {
                path: format!("{}/{rel}", root.dir),
                module: module_of(&rel),
                rel,
                raw,
                code,
                prod,
                test_file: false,
            }
        })
        .collect();
    // Files declared `#[cfg(test)] mod name;` hold tests only, as does all below them.
    let mut test_modules: Vec<Vec<String>> = Vec::new();
    for f in &files {
        for name in strip_tests(&f.code).1 {
            let mut m = f.module.clone();
            m.push(name);
            test_modules.push(m);
        }
    }
    for f in &mut files {
        if test_modules.iter().any(|t| f.module.starts_with(t)) {
            f.test_file = true;
        }
    }
    files
}

/// Every path the code names that starts at `crate`, `super`, `self` or a child module,
/// resolved to a module path from the crate root, `use` groups expanded.
fn paths_used(f: &File, children: &BTreeSet<String>) -> Vec<Vec<String>> {
    let toks = tokens(&f.prod);
    let mut out = Vec::new();
    let mut i = 0;
    while i < toks.len() {
        let t = toks[i].as_str();
        let prev_is_sep = i > 0 && (toks[i - 1] == "::" || toks[i - 1] == ".");
        let starts = !prev_is_sep
            && toks.get(i + 1).is_some_and(|n| n == "::")
            && (t == "crate" || t == "super" || t == "self" || children.contains(t));
        if !starts {
            i += 1;
            continue;
        }
        let base: Vec<String> = match t {
            "crate" => Vec::new(),
            "self" => f.module.clone(),
            "super" => {
                let mut m = f.module.clone();
                m.pop();
                m
            }
            child => {
                let mut m = f.module.clone();
                m.push(child.to_string());
                m
            }
        };
        let (paths, next) = path_tree(&toks, i + 2, base);
        out.extend(paths);
        i = next;
    }
    out
}

fn is_word(t: &str) -> bool {
    t.bytes().all(is_ident)
}

/// Parse `seg :: seg :: { a, b :: c, self }` from `toks[i]` on (after a `::`), each
/// leaf appended to `base`; the paths and the index after them.
fn path_tree(toks: &[String], mut i: usize, mut base: Vec<String>) -> (Vec<Vec<String>>, usize) {
    let mut out = Vec::new();
    loop {
        match toks.get(i).map(String::as_str) {
            Some("{") => {
                i += 1;
                loop {
                    match toks.get(i).map(String::as_str) {
                        Some("}") => {
                            i += 1;
                            break;
                        }
                        Some(",") => i += 1,
                        Some("self") => {
                            out.push(base.clone());
                            i += 1;
                        }
                        Some(w) if is_word(w) || w == "*" => {
                            let (more, next) = path_tree(toks, i, base.clone());
                            out.extend(more);
                            i = next;
                        }
                        _ => {
                            i += 1;
                            break;
                        }
                    }
                }
                return (out, i);
            }
            Some("super") => {
                base.pop();
                i += 1;
            }
            Some(w) if is_word(w) => {
                base.push(w.to_string());
                i += 1;
            }
            _ => {
                out.push(base);
                return (out, i);
            }
        }
        if toks.get(i).map(String::as_str) == Some("::") {
            i += 1;
        } else {
            out.push(base);
            return (out, i);
        }
    }
}

fn tokens(code: &str) -> Vec<String> {
    let b = code.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        if is_ident(c) {
            let s = i;
            while i < b.len() && is_ident(b[i]) {
                i += 1;
            }
            out.push(code[s..i].to_string());
        } else if c == b':' && b.get(i + 1) == Some(&b':') {
            out.push("::".into());
            i += 2;
        } else if c.is_ascii_whitespace() {
            i += 1;
        } else {
            out.push((c as char).to_string());
            i += 1;
        }
    }
    out
}

/// The module graph of one crate: an edge from each file's module to every other
/// module it names (the longest prefix of a named path that is a module).
fn graph(files: &[File]) -> BTreeMap<Vec<String>, BTreeSet<Vec<String>>> {
    let modules: BTreeSet<Vec<String>> = files
        .iter()
        .filter(|f| !f.test_file)
        .map(|f| f.module.clone())
        .collect();
    let mut g: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
    for f in files.iter().filter(|f| !f.test_file) {
        let children: BTreeSet<String> = modules
            .iter()
            .filter(|m| m.len() == f.module.len() + 1 && m.starts_with(&f.module))
            .map(|m| m[m.len() - 1].clone())
            .collect();
        let edges = g.entry(f.module.clone()).or_default();
        for p in paths_used(f, &children) {
            let target = (0..=p.len())
                .rev()
                .map(|n| p[..n].to_vec())
                .find(|m| modules.contains(m));
            if let Some(t) = target
                && t != f.module
            {
                edges.insert(t);
            }
        }
    }
    g
}

/// Strongly connected components of more than one node (Tarjan's algorithm).
fn circles(g: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>) -> Vec<Vec<Vec<String>>> {
    struct T<'a> {
        g: &'a BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
        index: BTreeMap<&'a Vec<String>, usize>,
        low: BTreeMap<&'a Vec<String>, usize>,
        stack: Vec<&'a Vec<String>>,
        on: BTreeSet<&'a Vec<String>>,
        out: Vec<Vec<Vec<String>>>,
    }
    fn visit<'a>(t: &mut T<'a>, v: &'a Vec<String>) {
        let n = t.index.len();
        t.index.insert(v, n);
        t.low.insert(v, n);
        t.stack.push(v);
        t.on.insert(v);
        if let Some(ws) = t.g.get(v) {
            for w in ws {
                let Some((w, _)) = t.g.get_key_value(w) else {
                    continue;
                };
                if !t.index.contains_key(w) {
                    visit(t, w);
                    let lw = t.low[w];
                    let lv = t.low.get_mut(v).expect("visited");
                    *lv = (*lv).min(lw);
                } else if t.on.contains(w) {
                    let iw = t.index[w];
                    let lv = t.low.get_mut(v).expect("visited");
                    *lv = (*lv).min(iw);
                }
            }
        }
        if t.low[v] == t.index[v] {
            let mut comp = Vec::new();
            while let Some(w) = t.stack.pop() {
                t.on.remove(w);
                comp.push(w.clone());
                if w == v {
                    break;
                }
            }
            if comp.len() > 1 {
                comp.sort();
                t.out.push(comp);
            }
        }
    }
    let mut t = T {
        g,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        out: Vec::new(),
    };
    for v in g.keys() {
        if !t.index.contains_key(v) {
            visit(&mut t, v);
        }
    }
    t.out
}

fn name(m: &[String]) -> String {
    if m.is_empty() {
        "crate".into()
    } else {
        m.join("::")
    }
}

/// The functions of a file's non-test code: name, first line, length in lines.
fn functions(f: &File) -> Vec<(String, usize, usize)> {
    let code = &f.prod;
    let b = code.as_bytes();
    let mut out = Vec::new();
    let mut at = 0;
    while let Some(n) = code[at..].find("fn ") {
        let start = at + n;
        at = start + 3;
        if start > 0 && is_ident(b[start - 1]) {
            continue;
        }
        let fname: String = code[at..]
            .trim_start()
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        if fname.is_empty() {
            continue; // `fn(` types
        }
        let end = item_end(code, at);
        if b.get(end - 1) != Some(&b'}') {
            continue; // a declaration without a body
        }
        let (first, last) = (line_of(code, start), line_of(code, end - 1));
        out.push((fname, first, last - first + 1));
    }
    out
}

/// The file's lines less those of its `#[cfg(test)]` items.
fn prod_lines(f: &File) -> usize {
    let tests = f
        .code
        .lines()
        .zip(f.prod.lines())
        .filter(|(c, p)| !c.trim().is_empty() && p.trim().is_empty())
        .count();
    f.raw.lines().count() - tests
}

/// The architecture document and what it names: per crate section (a heading naming
/// the crate's source root in backticks), every backticked word in that section; and
/// the exceptions to the size rules (`path` or `path::function` items under the
/// heading "Exceptions to the size rules").
struct Doc {
    sections: BTreeMap<String, BTreeSet<String>>,
    exceptions: BTreeSet<String>,
}

fn doc() -> Doc {
    let text =
        fs::read_to_string(repo().join("docs/ARCHITECTURE.md")).expect("docs/ARCHITECTURE.md");
    let mut sections: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut exceptions = BTreeSet::new();
    let mut current: Option<String> = None;
    let mut in_exceptions = false;
    for line in text.lines() {
        if line.starts_with('#') {
            in_exceptions = line.contains("Exceptions to the size rules");
            current = ROOTS
                .iter()
                .find(|r| line.contains(&format!("`{}/`", r.dir)))
                .map(|r| r.dir.to_string());
            continue;
        }
        let ticks: Vec<&str> = line.split('`').skip(1).step_by(2).collect();
        if in_exceptions
            && line.trim_start().starts_with("- ")
            && let Some(first) = ticks.first()
        {
            exceptions.insert(first.to_string());
        }
        if let Some(c) = &current {
            sections
                .entry(c.clone())
                .or_default()
                .extend(ticks.iter().map(|t| t.to_string()));
        }
    }
    Doc {
        sections,
        exceptions,
    }
}

fn all() -> Vec<(&'static Root, Vec<File>)> {
    ROOTS
        .iter()
        .filter(|r| repo().join(r.dir).is_dir())
        .map(|r| (r, load(r)))
        .collect()
}

#[test]
fn no_import_circles() {
    let mut bad = Vec::new();
    for (root, files) in all() {
        for c in circles(&graph(&files)) {
            let names: Vec<String> = c.iter().map(|m| name(m)).collect();
            bad.push(format!("{}: {}", root.dir, names.join(" <-> ")));
        }
    }
    assert!(
        bad.is_empty(),
        "import circles (strongly connected modules; break each by moving what both use into a module of its own):\n  {}",
        bad.join("\n  ")
    );
}

#[test]
fn libraries_never_print() {
    const BANNED: &[&str] = &[
        "print!(",
        "println!(",
        "eprint!(",
        "eprintln!(",
        "dbg!(",
        "process::exit",
        "io::stdout(",
        "io::stderr(",
        "io::stdin(",
        "StandardStream::",
    ];
    let mut bad = Vec::new();
    for (root, files) in all() {
        if !root.library {
            continue;
        }
        for f in files.iter().filter(|f| !f.test_file) {
            for (n, line) in f.prod.lines().enumerate() {
                let squeezed: String = line.split_whitespace().collect();
                for b in BANNED {
                    let at = squeezed.find(b);
                    let prefixed = at.is_some_and(|i| {
                        i > 0 && is_ident(squeezed.as_bytes()[i - 1]) && !b.starts_with("io::")
                    });
                    if at.is_some() && !prefixed {
                        bad.push(format!("{}:{}: {}", f.path, n + 1, line.trim()));
                    }
                }
            }
        }
    }
    assert!(
        bad.is_empty(),
        "the library crates print, exit or take a standard stream (report into a value and let the command line print it):\n  {}",
        bad.join("\n  ")
    );
}

#[test]
fn no_long_functions_or_files() {
    let doc = doc();
    let mut bad = Vec::new();
    let mut used = BTreeSet::new();
    for (_, files) in all() {
        for f in files.iter().filter(|f| !f.test_file) {
            let lines = prod_lines(f);
            if lines > MAX_FILE_LINES {
                if doc.exceptions.contains(&f.path) {
                    used.insert(f.path.clone());
                } else {
                    bad.push(format!(
                        "{}: {lines} lines without its tests (at most {MAX_FILE_LINES})",
                        f.path
                    ));
                }
            }
            for (fname, first, len) in functions(f) {
                let key = format!("{}::{fname}", f.path);
                if len > MAX_FN_LINES {
                    if doc.exceptions.contains(&key) {
                        used.insert(key);
                    } else {
                        bad.push(format!(
                            "{}:{first}: fn {fname} is {len} lines (at most {MAX_FN_LINES})",
                            f.path
                        ));
                    }
                }
            }
        }
    }
    for e in doc.exceptions.difference(&used) {
        bad.push(format!("docs/ARCHITECTURE.md names `{e}` as an exception, but it is within the limits or gone: drop the line"));
    }
    assert!(
        bad.is_empty(),
        "over-long code (split it, or name it under \"Exceptions to the size rules\" in docs/ARCHITECTURE.md and say why):\n  {}",
        bad.join("\n  ")
    );
}

#[test]
fn every_module_documented_and_named() {
    let doc = doc();
    let mut bad = Vec::new();
    for (root, files) in all() {
        let named = doc.sections.get(root.dir).cloned().unwrap_or_default();
        if !doc.sections.contains_key(root.dir) {
            bad.push(format!(
                "docs/ARCHITECTURE.md has no section whose heading names `{}/`",
                root.dir
            ));
        }
        for f in &files {
            let first = f
                .raw
                .lines()
                .map(str::trim)
                .find(|l| !l.is_empty() && !l.starts_with("#!["));
            if !first.is_some_and(|l| l.starts_with("//!")) {
                bad.push(format!(
                    "{}: no `//!` line saying what the module is for",
                    f.path
                ));
            }
            if !f.test_file && !named.contains(&f.rel) {
                bad.push(format!(
                    "{}: not named in docs/ARCHITECTURE.md (as `{}` in the section of `{}/`)",
                    f.path, f.rel, root.dir
                ));
            }
        }
        let base = repo().join(root.dir);
        for n in &named {
            let looks_like_path =
                (n.ends_with(".rs") || n.ends_with('/')) && !n.contains(' ') && !n.contains("::");
            if looks_like_path && !base.join(n).exists() {
                bad.push(format!(
                    "docs/ARCHITECTURE.md names `{n}` under `{}/`, which does not exist",
                    root.dir
                ));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "the architecture document and the code disagree:\n  {}",
        bad.join("\n  ")
    );
}

/// The figures the issue of the layout asked for, printed (`--nocapture`) for the
/// record: circles, long functions and long files per crate.
#[test]
fn report() {
    for (root, files) in all() {
        let g = graph(&files);
        let edges: usize = g.values().map(BTreeSet::len).sum();
        let circ = circles(&g);
        let long_fns: Vec<String> = files
            .iter()
            .filter(|f| !f.test_file)
            .flat_map(|f| {
                functions(f)
                    .into_iter()
                    .filter(|(_, _, n)| *n > MAX_FN_LINES)
                    .map(move |(n, _, l)| format!("{}::{n} ({l})", f.rel))
            })
            .collect();
        let long_files: Vec<String> = files
            .iter()
            .filter(|f| !f.test_file && prod_lines(f) > MAX_FILE_LINES)
            .map(|f| format!("{} ({})", f.rel, prod_lines(f)))
            .collect();
        println!(
            "{}: {} files, {} module edges, {} circles {:?}, long functions {:?}, long files {:?}",
            root.dir,
            files.len(),
            edges,
            circ.len(),
            circ.iter()
                .map(|c| c.iter().map(|m| name(m)).collect::<Vec<_>>())
                .collect::<Vec<_>>(),
            long_fns,
            long_files
        );
    }
}

/// The test command builds once: nothing is compiled again after the workspace's tests
/// (a `cargo build -p …` resolves features otherwise and recompiles the workspace; the
/// Python tests use the debug binary the tests built), and every `apt-get` waits for
/// the package lock instead of failing when another one holds it.
#[test]
fn the_test_script_builds_once_and_waits_for_the_package_lock() {
    let script = fs::read_to_string(repo().join("scripts/test")).expect("scripts/test");
    let code: Vec<&str> = script
        .lines()
        .map(str::trim)
        .filter(|l| !l.starts_with('#'))
        .collect();
    let tests = code
        .iter()
        .position(|l| l.starts_with("cargo test --workspace"))
        .expect("scripts/test runs the workspace's tests");
    for l in &code[tests + 1..] {
        assert!(
            !(l.contains("cargo build") || l.contains("cargo run")),
            "scripts/test builds again after the tests: {l}"
        );
    }
    let apt: Vec<&&str> = code
        .iter()
        .filter(|l| l.contains("apt-get ") && !l.starts_with("echo "))
        .collect();
    assert!(!apt.is_empty(), "scripts/test installs Neovim with apt-get");
    for l in apt {
        assert!(
            l.contains("DPkg::Lock::Timeout="),
            "apt-get without a lock timeout: {l}"
        );
    }
}
