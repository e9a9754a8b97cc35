//! Lexing and parsing: text to [`ast::File`], with syntax diagnostics.
//!
//! Recovery from syntax errors works on the token stream, outside the generated parser:
//! on an error, [`parse`] reports it, repairs the stream and parses again. A repair
//! inserts the `;` or `}` that is evidently missing (the next token starts a new line or
//! a new declaration), or else removes the whole field or declaration around the error,
//! brackets balanced, so that the parser resumes at the next one. An error that is a
//! consequence of an earlier repair or of a lexical error is not reported.

pub mod ast;
pub mod lexer;

#[allow(clippy::all, clippy::pedantic, unused_qualifications, unused_parens)]
mod grammar {
    include!(concat!(env!("OUT_DIR"), "/syntax/grammar.rs"));
}

use std::collections::HashSet;
use std::convert::Infallible;

use lalrpop_util::ParseError;

use crate::diagnostics::{Code, Diagnostic};
use crate::source::{FileId, Span};
use lexer::Tok;

/// At most this many syntax errors are reported per file (each costs one parse).
const MAX_ERRORS: usize = 20;

/// One token of the working stream; `virt` marks a token inserted by a repair.
#[derive(Clone)]
struct T<'s> {
    l: usize,
    tok: Tok<'s>,
    r: usize,
    virt: bool,
    /// The number of line breaks before the token.
    line: usize,
}

type PErr<'s> = ParseError<usize, Tok<'s>, Infallible>;

/// Parse one file. Returns the tree (absent only when the parser could not recover at
/// all) and every lexical and syntax diagnostic.
pub fn parse(file: FileId, text: &str) -> (Option<ast::File>, Vec<Diagnostic>) {
    let mut diags = Vec::new();
    let lexed = lexer::lex(file, text, &mut diags);
    // Where the lexical errors are; an unterminated comment reaches to the end.
    let lex_errors: Vec<(usize, usize)> = diags
        .iter()
        .filter_map(|d| {
            let p = d.primary.as_ref()?;
            let (l, r) = (p.span.start as usize, p.span.end as usize);
            let comment = d.code == Code::E0002 && text[l..].starts_with("/*");
            Some((l, if comment { text.len() } else { r }))
        })
        .collect();
    let mut line = 0;
    let mut counted = 0;
    let mut toks: Vec<T<'_>> = lexed
        .into_iter()
        .map(|(l, tok, r)| {
            line += text[counted..l].matches('\n').count();
            counted = l;
            T {
                l,
                tok,
                r,
                virt: false,
                line,
            }
        })
        .collect();
    // Offsets where a token was inserted, so that a repair is never tried twice.
    let mut inserted: HashSet<usize> = HashSet::new();
    let mut last_reported: Option<usize> = None;
    let mut reported = 0;
    // Every pass removes or inserts a token; this bounds the work on garbage input.
    for _ in 0..(4 * MAX_ERRORS + 40) {
        let result = grammar::FileParser::new().parse(
            file,
            toks.iter()
                .map(|t| Ok::<_, Infallible>((t.l, t.tok.clone(), t.r))),
        );
        let error = match result {
            Ok(tree) => return (Some(tree), diags),
            Err(e) => e,
        };
        let (idx, expected): (usize, Vec<String>) = match &error {
            ParseError::UnrecognizedToken {
                token: (l, _, r),
                expected,
            } => (find(&toks, *l, *r), expected.clone()),
            ParseError::ExtraToken { token: (l, _, r) } => (find(&toks, *l, *r), Vec::new()),
            ParseError::UnrecognizedEof { .. } | ParseError::InvalidToken { .. } => {
                (toks.len(), Vec::new())
            }
            ParseError::User { error } => match *error {},
        };
        let at = toks.get(idx).map_or(text.len(), |t| t.l);
        let virt = toks.get(idx).is_some_and(|t| t.virt);
        let start = statement_start(&toks, idx);
        let stmt_from = toks.get(start).map_or(text.len(), |t| t.l);
        // A lexical error in the same statement explains this one.
        let after_lex_error = lex_errors.iter().any(|&(l, r)| {
            (l >= stmt_from.min(at) && l <= at.max(stmt_from)) || (l <= at && r >= at)
        });
        let report = !virt && last_reported != Some(at) && !after_lex_error;
        if idx >= toks.len() {
            // The end of the file: nothing left to repair.
            if report && reported < MAX_ERRORS {
                diags.push(eof_diagnostic(file, text, &toks, &expected_of(&error)));
            }
            return (None, diags);
        }
        if virt {
            // The inserted token did not help: take it out and skip the statement.
            toks.remove(idx);
            skip_statement(&mut toks, idx);
            continue;
        }
        let tok = toks[idx].tok.clone();
        let wants = |t: &str| expected.iter().any(|e| e == &format!("\"{t}\""));
        let new_line = idx > 0 && line_start(&toks, idx);
        let starts_field =
            matches!(tok, Tok::Ident(_)) && toks.get(idx + 1).is_some_and(|t| t.tok == Tok::Eq);
        let repair = if inserted.contains(&at) {
            None
        } else if wants("}")
            && tok.is_item_keyword()
            && toks.get(idx + 1).is_none_or(|t| t.tok != Tok::Eq)
        {
            Some(Tok::RBrace)
        } else if wants(";")
            && (new_line || tok.is_item_keyword() || tok == Tok::RBrace || starts_field)
        {
            Some(Tok::Semi)
        } else {
            None
        };
        if report {
            reported += 1;
            last_reported = Some(at);
            if reported <= MAX_ERRORS {
                diags.push(syntax_diagnostic(file, &toks, idx, &error, repair.as_ref()));
            }
        }
        match repair {
            Some(t) => {
                inserted.insert(at);
                toks.insert(
                    idx,
                    T {
                        l: at,
                        tok: t,
                        r: at,
                        virt: true,
                        line: toks[idx].line,
                    },
                );
            }
            None => skip_statement(&mut toks, idx),
        }
        if reported > MAX_ERRORS {
            return (None, diags);
        }
    }
    (None, diags)
}

fn expected_of(e: &PErr<'_>) -> Vec<String> {
    match e {
        ParseError::UnrecognizedToken { expected, .. }
        | ParseError::UnrecognizedEof { expected, .. } => expected.clone(),
        _ => Vec::new(),
    }
}

/// The index of the token spanning `l..r` (virtual tokens are empty, real ones not).
fn find(toks: &[T<'_>], l: usize, r: usize) -> usize {
    let from = toks.partition_point(|t| t.l < l);
    (from..toks.len())
        .find(|&i| toks[i].l == l && toks[i].r == r)
        .unwrap_or(from)
}

fn closes(open: &Tok<'_>, close: &Tok<'_>) -> bool {
    matches!(
        (open, close),
        (Tok::LParen, Tok::RParen) | (Tok::LBracket, Tok::RBracket) | (Tok::LBrace, Tok::RBrace)
    )
}

/// Whether the `{` at `i` opens a set value (`= {a, b}`) rather than a block.
fn is_set_brace(toks: &[T<'_>], i: usize) -> bool {
    i > 0 && toks[i - 1].tok == Tok::Eq
}

/// The first token of the field or declaration that holds token `idx`: after the
/// nearest `;`, block `{` or block `}` before it, or at an item keyword.
fn statement_start(toks: &[T<'_>], idx: usize) -> usize {
    let mut parens = 0usize;
    let mut j = idx.min(toks.len());
    while j > 0 {
        j -= 1;
        match &toks[j].tok {
            Tok::RParen | Tok::RBracket => parens += 1,
            Tok::LParen | Tok::LBracket => parens = parens.saturating_sub(1),
            Tok::Semi => return j + 1,
            Tok::LBrace if !is_set_brace(toks, j) => return j + 1,
            Tok::RBrace => {
                // Find the matching `{`; a set is part of this statement.
                let mut depth = 0usize;
                let mut k = j;
                let open = loop {
                    match toks[k].tok {
                        Tok::RBrace => depth += 1,
                        Tok::LBrace => {
                            depth -= 1;
                            if depth == 0 {
                                break Some(k);
                            }
                        }
                        _ => {}
                    }
                    if k == 0 {
                        break None;
                    }
                    k -= 1;
                };
                match open {
                    Some(k) if is_set_brace(toks, k) => j = k,
                    _ => return j + 1,
                }
            }
            t if t.is_item_keyword() => return j,
            _ => {}
        }
    }
    0
}

/// Whether token `j` is the first on its line (there is a line break before it).
fn line_start(toks: &[T<'_>], j: usize) -> bool {
    j == 0 || toks[j - 1].line < toks[j].line
}

/// Remove the field or declaration around token `idx` (at least that token), leaving
/// the brackets of what encloses it balanced.
fn skip_statement(toks: &mut Vec<T<'_>>, idx: usize) {
    if idx >= toks.len() {
        return;
    }
    let s = statement_start(toks, idx);
    // A cell's block holds declarations; any other block only fields.
    let in_cell = match &toks[s].tok {
        Tok::Cell => true,
        Tok::Ident(w) => crate::diagnostics::did_you_mean(w, ["cell"]).is_some(),
        _ => false,
    };
    // Open brackets, each with whether it is a block `{`.
    let mut stack: Vec<(Tok<'_>, bool)> = Vec::new();
    let blocks = |st: &[(Tok<'_>, bool)]| st.iter().filter(|(_, b)| *b).count();
    let mut end = toks.len();
    for j in s..toks.len() {
        let tok = &toks[j].tok;
        match tok {
            Tok::LParen | Tok::LBracket => stack.push((tok.clone(), false)),
            Tok::LBrace => stack.push((tok.clone(), !is_set_brace(toks, j))),
            Tok::RParen | Tok::RBracket if stack.last().is_some_and(|(o, _)| closes(o, tok)) => {
                stack.pop();
            }
            Tok::RBrace => {
                if let Some(pos) = stack.iter().rposition(|(o, _)| *o == Tok::LBrace) {
                    let block = stack[pos].1;
                    stack.truncate(pos);
                    if stack.is_empty() && block {
                        end = j + 1;
                        break;
                    }
                } else {
                    // It closes what encloses the statement: keep it.
                    end = j;
                    break;
                }
            }
            Tok::Semi if j >= idx && blocks(&stack) == 0 => {
                end = j + 1;
                break;
            }
            // A keyword after the error, or at it where it begins a line, starts the
            // next declaration.
            t if t.is_item_keyword() && (j > idx || (j == idx && j > s && line_start(toks, j))) => {
                let b = blocks(&stack);
                if b == 0 || (b == 1 && !in_cell) {
                    end = j;
                    break;
                }
            }
            _ => {}
        }
    }
    // Nothing to remove before the error: remove the token at it.
    let (s, end) = if end <= s { (idx, idx + 1) } else { (s, end) };
    toks.drain(s..end);
}

/// A friendly name for one of lalrpop's expected-terminal strings.
fn expected_name(raw: &str) -> String {
    match raw {
        "IDENT" => "a name".to_string(),
        "NUMBER" => "a number".to_string(),
        "STRING" => "a string".to_string(),
        _ => format!("`{}`", raw.trim_matches('"').replace("\\\"", "\"")),
    }
}

/// What the parser expected, in words: groups of terminals that always come together
/// (every declaration keyword, every start of a value or a formula) get one name.
fn expected_list(expected: &[String]) -> String {
    let has = |t: &str| expected.iter().any(|e| e.trim_matches('"') == t);
    let mut rest: Vec<&str> = expected.iter().map(String::as_str).collect();
    let mut names: Vec<String> = Vec::new();
    let mut take = |group: &[&str], name: &str, rest: &mut Vec<&str>| {
        rest.retain(|e| !group.contains(&e.trim_matches('"')));
        names.push(name.to_string());
    };
    if [
        "kind", "robot", "task", "obstacle", "conflict", "move", "property",
    ]
    .iter()
    .all(|t| has(t))
    {
        let group = [
            "kind", "robot", "task", "obstacle", "conflict", "move", "property", "IDENT",
        ];
        take(&group, "a field or a declaration", &mut rest);
    } else if has("NUMBER") && has("(") && has("{") && has("-") {
        let group = ["NUMBER", "(", "{", "-", "IDENT", "true", "false"];
        take(&group, "a value", &mut rest);
    } else if has("!") && has("at") && has("(") {
        let group = ["!", "at", "(", "IDENT", "true", "false"];
        let name = if has("F") && has("G") {
            rest.retain(|e| !["F", "G", "X"].contains(&e.trim_matches('"')));
            "a path formula (`F …`, `G …`, `X …`, `… U …`)"
        } else {
            "a state formula"
        };
        take(&group, name, &mut rest);
    }
    for e in rest {
        let n = expected_name(e);
        if !names.contains(&n) {
            names.push(n);
        }
    }
    match names.len() {
        0 => "the end of the file".to_string(),
        1 => names.remove(0),
        n if n <= 6 => {
            let last = names.pop().unwrap_or_default();
            format!("{} or {}", names.join(", "), last)
        }
        _ => {
            names.truncate(5);
            format!("one of {}, …", names.join(", "))
        }
    }
}

/// The innermost `{` still open before token `idx`.
fn unclosed_brace(toks: &[T<'_>], idx: usize) -> Option<usize> {
    let mut open = Vec::new();
    for (i, t) in toks[..idx.min(toks.len())].iter().enumerate() {
        match t.tok {
            Tok::LBrace => open.push(i),
            Tok::RBrace => {
                open.pop();
            }
            _ => {}
        }
    }
    open.pop()
}

fn syntax_diagnostic(
    file: FileId,
    toks: &[T<'_>],
    idx: usize,
    e: &PErr<'_>,
    repair: Option<&Tok<'_>>,
) -> Diagnostic {
    let t = &toks[idx];
    let span = Span::new(file, t.l, t.r);
    let expected = expected_of(e);
    let wants = expected_list(&expected);
    let found = &t.tok;
    match repair {
        Some(Tok::Semi) => {
            let prev = idx.checked_sub(1).map(|p| &toks[p]);
            let here = prev.map_or(span, |p| Span::new(file, p.r, p.r));
            let mut d = Diagnostic::new(Code::E0003, format!("expected `;`, found {found}"))
                .primary(here, "expected `;` here");
            if prev.is_some_and(|p| p.r < t.l && t.l - p.r > 1) {
                d = d.secondary(span, "the next item starts here");
            }
            return d.help("each field and declaration ends with `;`");
        }
        Some(Tok::RBrace) => {
            let mut d = Diagnostic::new(Code::E0003, format!("expected `}}`, found {found}"))
                .primary(span, "expected `}` before this");
            if let Some(open) = unclosed_brace(toks, idx) {
                let o = &toks[open];
                d = d.secondary(Span::new(file, o.l, o.r), "this `{` is not closed");
            }
            return d.help("close the declaration with `}` before the next one begins");
        }
        _ => {}
    }
    let mut d = match e {
        ParseError::ExtraToken { .. } => {
            Diagnostic::new(Code::E0003, format!("unexpected {found}"))
                .primary(span, "expected the end of the file here")
        }
        _ => Diagnostic::new(Code::E0003, format!("expected {wants}, found {found}"))
            .primary(span, format!("expected {wants}")),
    };
    let wants_name = expected.iter().any(|e| e == "IDENT");
    let bound_without_unit = idx >= 4
        && matches!(
            (
                &toks[idx - 4].tok,
                &toks[idx - 3].tok,
                &toks[idx - 2].tok,
                &toks[idx - 1].tok
            ),
            (Tok::F, Tok::Le, Tok::Number(_), Tok::Ident(_))
        );
    if bound_without_unit {
        d = d.help(format!(
            "the time bound needs a unit, so `{}` was read as the unit: write e.g. `F <= {} s {}`",
            toks[idx - 1].tok.text(),
            toks[idx - 2].tok.text(),
            toks[idx - 1].tok.text()
        ));
    } else if wants_name && found.is_reserved_word() {
        d = d.help(format!(
            "`{}` is a reserved word and cannot be used as a name; choose another name",
            found.text()
        ));
    } else if expected.is_empty() {
        if *found == Tok::Import {
            d = d.help("imports come first, before the cell or the kinds");
        } else {
            if let Some(p) = idx.checked_sub(1).filter(|&p| toks[p].tok == Tok::RBrace) {
                d = d.secondary(Span::new(file, toks[p].l, toks[p].r), "the cell ends here");
            }
            d = d.help(
                "a file holds imports, then either one `cell` or only `kind` declarations; everything of a cell goes inside its braces",
            );
        }
    } else if let Some(Tok::Ident(w)) = idx.checked_sub(1).map(|p| &toks[p].tok) {
        // `robto R1 { … }`: a misspelt keyword reads as the name of a field.
        let keywords = [
            "import", "cell", "kind", "robot", "task", "obstacle", "conflict", "move", "property",
        ];
        if expected.iter().any(|e| e == "\"=\"") {
            if let Some(k) = crate::diagnostics::did_you_mean(w, keywords) {
                let prev = &toks[idx - 1];
                d = d
                    .secondary(
                        Span::new(file, prev.l, prev.r),
                        "read as the name of a field",
                    )
                    .help(format!("did you mean `{k}`?"));
            }
        }
    }
    d
}

fn eof_diagnostic(file: FileId, text: &str, toks: &[T<'_>], expected: &[String]) -> Diagnostic {
    let start = text.trim_end().len();
    let wants = expected_list(expected);
    let mut d = Diagnostic::new(
        Code::E0004,
        format!("unexpected end of file, expected {wants}"),
    )
    .primary(Span::new(file, start, start), "the file ends here");
    if let Some(open) = unclosed_brace(toks, toks.len()) {
        let o = &toks[open];
        d = d.secondary(Span::new(file, o.l, o.r), "this `{` is not closed");
        d.help("close every `{` with a `}`")
    } else {
        d.help("check for an unclosed `(` or `[`, or a declaration cut short")
    }
}
