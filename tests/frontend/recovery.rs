//! Syntax error recovery: one typo in a valid file gives exactly one clear error, at the
//! typo, not a cascade.

use cellc::diagnostics::{Code, Diagnostic};
use cellc::source::{FileId, Origin, Sources};
use cellc::syntax::lexer::{Tok, lex};

fn valid_texts() -> Vec<(String, String)> {
    let mut out = Vec::new();
    for dir in ["../examples", "fixtures/ok"] {
        for p in cellc_tests::cell_files(std::path::Path::new(dir)) {
            out.push((
                p.display().to_string(),
                std::fs::read_to_string(&p).unwrap(),
            ));
        }
    }
    out
}

/// Check `text` as if it were the file `name` (so that its imports resolve).
fn diagnostics_as(name: &str, text: &str) -> (Sources, Vec<Diagnostic>) {
    let mut sources = Sources::new();
    let path = std::fs::canonicalize(name).unwrap();
    let id = sources.add(name, text, Origin::Disk(path));
    let checked = cellc::check::check(&mut sources, id);
    (sources, checked.diagnostics)
}

/// Apply `edit` to every token for which `pick` holds, one at a time; each result must
/// give exactly one diagnostic, with one of `codes`, whose primary label starts on the
/// line `line(token line)` says.
fn one_error_each(
    pick: impl Fn(&Tok<'_>) -> bool,
    edit: impl Fn(&str, usize, usize) -> String,
    codes: &[Code],
) -> usize {
    let mut tried = 0;
    let mut problems = Vec::new();
    for (name, text) in valid_texts() {
        let mut sink = Vec::new();
        let toks = lex(FileId(0), &text, &mut sink);
        for (l, tok, r) in &toks {
            if !pick(tok) {
                continue;
            }
            tried += 1;
            let broken = edit(&text, *l, *r);
            let (sources, diags) = diagnostics_as(&name, &broken);
            // At the typo, or where the parser notices it: the end of the token
            // before it or the token after it.
            let line_of = |offset: usize| text[..offset].matches('\n').count() + 1;
            let line = line_of(*l);
            let k = toks.partition_point(|t| t.0 < *l);
            let before = k.checked_sub(1).map_or(line, |p| line_of(toks[p].2));
            let after = toks.get(k + 1).map_or(line, |t| line_of(t.0));
            let ok = diags.len() == 1
                && codes.contains(&diags[0].code)
                && diags[0].primary.as_ref().is_some_and(|p| {
                    let (dl, _) = sources.line_col(p.span.file, p.span.start);
                    dl == line || dl == before || dl == after || (k + 1 == toks.len())
                });
            if !ok && problems.len() < 12 {
                problems.push(format!(
                    "{name}:{line}: editing `{}` gives:\n{}",
                    &text[*l..*r],
                    cellc::diagnostics::render_plain(&sources, &diags)
                ));
            }
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    tried
}

fn delete(text: &str, l: usize, r: usize) -> String {
    format!("{}{}", &text[..l], &text[r..])
}

#[test]
fn a_missing_semicolon_is_one_error() {
    let n = one_error_each(|t| *t == Tok::Semi, delete, &[Code::E0003]);
    assert!(n > 100);
}

#[test]
fn a_missing_closing_brace_is_one_error() {
    let n = one_error_each(|t| *t == Tok::RBrace, delete, &[Code::E0003, Code::E0004]);
    assert!(n > 50);
}

#[test]
fn a_reserved_word_as_a_name_is_one_error() {
    // Every robot and task name replaced by a reserved word.
    let mut tried = 0;
    let mut problems = Vec::new();
    for (name, text) in valid_texts() {
        let mut sink = Vec::new();
        let toks = lex(FileId(0), &text, &mut sink);
        for w in toks.windows(2) {
            if !matches!(w[0].1, Tok::Robot | Tok::Task | Tok::Kind | Tok::Obstacle) {
                continue;
            }
            tried += 1;
            let (l, _, r) = w[1];
            let broken = format!("{}X{}", &text[..l], &text[r..]);
            let (sources, diags) = diagnostics_as(&name, &broken);
            let ok = diags.len() == 1
                && diags[0].code == Code::E0003
                && diags[0]
                    .primary
                    .as_ref()
                    .is_some_and(|p| p.span.start as usize == l)
                && diags[0]
                    .help
                    .as_deref()
                    .is_some_and(|h| h.contains("reserved"));
            if !ok && problems.len() < 8 {
                problems.push(format!(
                    "{name}: naming `{}` X gives:\n{}",
                    &text[l..r],
                    cellc::diagnostics::render_plain(&sources, &diags)
                ));
            }
        }
    }
    assert!(tried > 50);
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn a_misspelt_keyword_is_one_error() {
    // `robot` → `robto`, `task` → `tsak`, …: the declaration is skipped whole.
    let n = one_error_each(
        |t| {
            matches!(
                t,
                Tok::Robot | Tok::Task | Tok::Obstacle | Tok::Property | Tok::Move
            )
        },
        |text, l, r| {
            let w = &text[l..r];
            let swapped: String = w.chars().rev().collect();
            format!("{}{}{}", &text[..l], swapped, &text[r..])
        },
        &[Code::E0003],
    );
    assert!(n > 50);
}
