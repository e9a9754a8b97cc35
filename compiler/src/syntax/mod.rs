//! Lexing and parsing: text to [`ast::File`], with syntax diagnostics.

pub mod ast;
pub mod lexer;

#[allow(clippy::all, clippy::pedantic, unused_qualifications, unused_parens)]
mod grammar {
    include!(concat!(env!("OUT_DIR"), "/syntax/grammar.rs"));
}

use std::convert::Infallible;

use lalrpop_util::{ErrorRecovery, ParseError};

use crate::diagnostics::{Code, Diagnostic};
use crate::source::{FileId, Span};
use lexer::Tok;

/// Parse one file. Returns the tree (absent only when the parser could not recover at
/// all) and every lexical and syntax diagnostic.
pub fn parse(file: FileId, text: &str) -> (Option<ast::File>, Vec<Diagnostic>) {
    let mut diags = Vec::new();
    let tokens = lexer::lex(file, text, &mut diags);
    let mut recovered: Vec<ErrorRecovery<usize, Tok<'_>, Infallible>> = Vec::new();
    let result = grammar::FileParser::new().parse(
        file,
        &mut recovered,
        tokens.iter().cloned().map(Ok::<_, Infallible>),
    );
    let mut errors: Vec<(ParseError<usize, Tok<'_>, Infallible>, usize)> = recovered
        .into_iter()
        .map(|r| {
            let skipped_to = r.dropped_tokens.last().map_or(0, |t| t.2);
            (r.error, skipped_to)
        })
        .collect();
    let tree = match result {
        Ok(tree) => Some(tree),
        Err(e) => {
            errors.push((e, 0));
            None
        }
    };
    // Suppress cascades: an error within two tokens of where the previous recovery
    // stopped skipping is almost always a consequence of that recovery.
    let token_index = |offset: usize| tokens.partition_point(|t| t.0 < offset);
    let mut last_resume: Option<usize> = None;
    for (error, skipped_to) in errors {
        let at = error_offset(&error, text.len());
        let idx = token_index(at);
        if let Some(resume) = last_resume {
            if idx <= resume + 2 && idx >= resume {
                last_resume = Some(token_index(skipped_to.max(at)));
                continue;
            }
        }
        last_resume = Some(token_index(skipped_to.max(at)));
        diags.push(syntax_diagnostic(file, text, error));
    }
    (tree, diags)
}

fn error_offset(e: &ParseError<usize, Tok<'_>, Infallible>, eof: usize) -> usize {
    match e {
        ParseError::UnrecognizedToken { token, .. } | ParseError::ExtraToken { token } => token.0,
        ParseError::InvalidToken { location } | ParseError::UnrecognizedEof { location, .. } => {
            (*location).min(eof)
        }
        ParseError::User { error } => match *error {},
    }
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

fn expected_list(expected: &[String]) -> String {
    let mut names: Vec<String> = expected.iter().map(|e| expected_name(e)).collect();
    names.dedup();
    match names.len() {
        0 => "something else".to_string(),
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

fn syntax_diagnostic(
    file: FileId,
    text: &str,
    e: ParseError<usize, Tok<'_>, Infallible>,
) -> Diagnostic {
    match e {
        ParseError::UnrecognizedToken {
            token: (l, tok, r),
            expected,
        } => {
            let span = Span::new(file, l, r);
            let wants = expected_list(&expected);
            let mut d = Diagnostic::new(Code::E0003, format!("expected {wants}, found {tok}"))
                .primary(span, format!("expected {wants} here"));
            let wants_name = expected.iter().any(|e| e == "IDENT");
            if wants_name && tok.is_reserved_word() {
                d = d.help(format!(
                    "`{}` is a reserved word and cannot be used as a name; choose another name",
                    tok.text()
                ));
            } else if expected.iter().any(|e| e == "\";\"") {
                d = d.help("each field and declaration ends with `;`");
            }
            d
        }
        ParseError::ExtraToken { token: (l, tok, r) } => {
            Diagnostic::new(Code::E0003, format!("unexpected {tok}"))
                .primary(Span::new(file, l, r), "nothing may follow here")
                .help("a file holds imports, then either one `cell` or only `kind` declarations")
        }
        ParseError::InvalidToken { location } => Diagnostic::new(Code::E0001, "invalid token")
            .primary(
                Span::new(file, location, location + 1),
                "not part of the cell language",
            ),
        ParseError::UnrecognizedEof { location, expected } => {
            let at = location.min(text.len());
            let start = text[..at].trim_end().len();
            let wants = expected_list(&expected);
            Diagnostic::new(
                Code::E0004,
                format!("unexpected end of file, expected {wants}"),
            )
            .primary(Span::new(file, start, at.max(start)), "the file ends here")
            .help("check for an unclosed `{`, `(` or `[`")
        }
        ParseError::User { error } => match error {},
    }
}
