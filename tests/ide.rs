//! The IDE queries (`cellc::ide`) the language server answers from: a snapshot of the
//! hover texts of two fixtures, and the quick fixes of every error fixture, which must
//! remove the diagnostic they fix.

use std::path::Path;

use cellc::ide::{self, Analysis};
use cellc::source::FileId;
use cellc::syntax::lexer;

/// The hover at the start of every token of `path` (each distinct answer once).
fn hovers(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let a = Analysis::new(Some(path), &text);
    assert!(a.cell.is_some(), "{} has errors", path.display());
    let mut ignore = Vec::new();
    let toks = lexer::lex(FileId(0), &text, &mut ignore);
    let mut out = format!("=== {}\n", path.display());
    let mut last = None;
    for (l, _, _) in toks {
        let Some((span, h)) = ide::hover(&a, None, l) else {
            continue;
        };
        if last == Some((span.start, span.end)) {
            continue;
        }
        last = Some((span.start, span.end));
        let (line, col) = a.sources.line_col(span.file, span.start);
        out.push_str(&format!(
            "--- {line}:{col} `{}`\n{h}\n",
            a.sources.snippet(span).lines().next().unwrap_or("")
        ));
    }
    out
}

#[test]
fn hover_texts() {
    let mut snap = String::new();
    for f in [
        "fixtures/ok/language_example.cell",
        "fixtures/ok/all_fields.cell",
    ] {
        snap.push_str(&hovers(Path::new(f)));
    }
    // Every sort of hover is there.
    for want in [
        "**robot** `R00` : `spot_welder`",
        "derived: tasks within",
        "**task** `t1`",
        "Needed by:",
        "**tick**:",
        "= 0.05 s = 1 ticks of 0.05 s",
        "**conflict**",
        "**move** `R00`",
        "**obstacle** `pillar`",
        "**kind** `welder`",
        "**property** `done_all`",
    ] {
        assert!(snap.contains(want), "no {want:?} in the hovers");
    }
    insta::assert_snapshot!("hover_texts", snap);
}

/// Every quick fix on the error fixtures removes a diagnostic of its code at its place,
/// and the fixes cover every "did you mean".
#[test]
fn quick_fixes_fix() {
    let mut fixed = 0;
    let mut suggestions = 0;
    for p in cellc_tests::cell_files(Path::new("fixtures/err")) {
        let text = std::fs::read_to_string(&p).unwrap();
        let a = Analysis::new(Some(&p), &text);
        for d in &a.diagnostics {
            let Some(primary) = &d.primary else { continue };
            if primary.span.file != a.main {
                continue;
            }
            let fixes = ide::fixes(&a, d);
            if d.help
                .as_deref()
                .is_some_and(|h| h.starts_with("did you mean"))
            {
                suggestions += 1;
                assert!(!fixes.is_empty(), "{}: no fix for {d:?}", p.display());
            }
            for fix in fixes {
                let mut new = text.clone();
                let mut edits = fix.edits.clone();
                edits.sort_by_key(|(s, _)| std::cmp::Reverse(s.start));
                for (span, with) in edits {
                    new.replace_range(span.start as usize..span.end as usize, &with);
                }
                let b = Analysis::new(Some(&p), &new);
                let line = a.sources.line_col(a.main, primary.span.start).0;
                let count = |x: &Analysis| {
                    x.diagnostics
                        .iter()
                        .filter(|e| {
                            e.code == d.code
                                && e.primary.as_ref().is_some_and(|q| {
                                    q.span.file == x.main
                                        && x.sources.line_col(x.main, q.span.start).0 == line
                                })
                        })
                        .count()
                };
                assert!(
                    count(&b) < count(&a),
                    "{}: `{}` did not fix {:?}\n{new}",
                    p.display(),
                    fix.title,
                    d.message
                );
                fixed += 1;
            }
        }
    }
    assert!(suggestions >= 10, "{suggestions}");
    assert!(fixed >= suggestions, "{fixed} < {suggestions}");
}
