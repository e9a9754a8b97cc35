//! The lexer: `logos` turns text into spanned tokens for the lalrpop parser.
//!
//! Lexical errors do not stop the lexer: a bad character or an unterminated string is
//! reported as a diagnostic and skipped, so that the parser still sees the rest of the
//! file and one run reports as much as it can.

use std::fmt;

use logos::{FilterResult, Logos};

use crate::diagnostics::{Code, Diagnostic};
use crate::source::{FileId, Span};

/// What went wrong inside a token (logos' error type).
#[derive(Clone, Debug, Default, PartialEq)]
pub enum LexError {
    #[default]
    BadChar,
    UnterminatedComment,
    UnterminatedString,
    BadEscape,
}

#[derive(Logos, Clone, Debug, PartialEq)]
#[logos(error = LexError)]
#[logos(skip r"[ \t\r\n\f]+")]
#[logos(skip(r"//[^\n]*", allow_greedy = true))]
pub enum Tok<'s> {
    #[token("/*", block_comment)]
    BlockComment,

    #[token("import")]
    Import,
    #[token("cell")]
    Cell,
    #[token("kind")]
    Kind,
    #[token("robot")]
    Robot,
    #[token("task")]
    Task,
    #[token("obstacle")]
    Obstacle,
    #[token("conflict")]
    Conflict,
    #[token("move")]
    Move,
    #[token("property")]
    Property,
    #[token("at")]
    At,
    #[token("true")]
    True,
    #[token("false")]
    False,
    #[token("P", priority = 3)]
    P,
    #[token("R", priority = 3)]
    R,
    #[token("F", priority = 3)]
    F,
    #[token("G", priority = 3)]
    G,
    #[token("U", priority = 3)]
    U,
    #[token("X", priority = 3)]
    X,

    #[regex("[A-Za-z_][A-Za-z0-9_]*", |lex| lex.slice())]
    Ident(&'s str),
    #[regex(r"[0-9]+(\.[0-9]+)?([eE][+-]?[0-9]+)?", |lex| lex.slice())]
    Number(&'s str),
    /// A string literal with its escapes already resolved.
    #[regex(r#""([^"\\\n]|\\[^\n])*"?"#, string)]
    Str(String),

    #[token("{")]
    LBrace,
    #[token("}")]
    RBrace,
    #[token("(")]
    LParen,
    #[token(")")]
    RParen,
    #[token("[")]
    LBracket,
    #[token("]")]
    RBracket,
    #[token(",")]
    Comma,
    #[token(";")]
    Semi,
    #[token(":")]
    Colon,
    #[token(".")]
    Dot,
    #[token("=")]
    Eq,
    #[token("-")]
    Minus,
    #[token("->")]
    Arrow,
    #[token("<->")]
    BiArrow,
    #[token("!")]
    Bang,
    #[token("&")]
    Amp,
    #[token("|")]
    Pipe,
    #[token("<")]
    Lt,
    #[token("<=")]
    Le,
    #[token(">")]
    Gt,
    #[token(">=")]
    Ge,
    #[token("=?")]
    Query,
    #[token("/")]
    Slash,
    #[token("%")]
    Percent,
}

fn block_comment<'s>(lex: &mut logos::Lexer<'s, Tok<'s>>) -> FilterResult<(), LexError> {
    match lex.remainder().find("*/") {
        Some(end) => {
            lex.bump(end + 2);
            FilterResult::Skip
        }
        None => {
            lex.bump(lex.remainder().len());
            FilterResult::Error(LexError::UnterminatedComment)
        }
    }
}

fn string<'s>(lex: &mut logos::Lexer<'s, Tok<'s>>) -> Result<String, LexError> {
    let s = lex.slice();
    let body = &s[1..];
    let mut out = String::new();
    let mut chars = body.chars();
    while let Some(c) = chars.next() {
        match c {
            '"' => return Ok(out),
            '\\' => match chars.next() {
                Some('"') => out.push('"'),
                Some('\\') => out.push('\\'),
                _ => return Err(LexError::BadEscape),
            },
            c => out.push(c),
        }
    }
    Err(LexError::UnterminatedString)
}

impl fmt::Display for Tok<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Tok::Ident(s) => write!(f, "identifier `{s}`"),
            Tok::Number(s) => write!(f, "number `{s}`"),
            Tok::Str(s) => write!(f, "string {s:?}"),
            Tok::BlockComment => write!(f, "comment"),
            other => write!(f, "`{}`", other.text()),
        }
    }
}

impl Tok<'_> {
    /// The fixed text of a keyword or punctuation token.
    pub fn text(&self) -> &str {
        match self {
            Tok::Import => "import",
            Tok::Cell => "cell",
            Tok::Kind => "kind",
            Tok::Robot => "robot",
            Tok::Task => "task",
            Tok::Obstacle => "obstacle",
            Tok::Conflict => "conflict",
            Tok::Move => "move",
            Tok::Property => "property",
            Tok::At => "at",
            Tok::True => "true",
            Tok::False => "false",
            Tok::P => "P",
            Tok::R => "R",
            Tok::F => "F",
            Tok::G => "G",
            Tok::U => "U",
            Tok::X => "X",
            Tok::Ident(s) | Tok::Number(s) => s,
            Tok::Str(_) => "string",
            Tok::BlockComment => "/*",
            Tok::LBrace => "{",
            Tok::RBrace => "}",
            Tok::LParen => "(",
            Tok::RParen => ")",
            Tok::LBracket => "[",
            Tok::RBracket => "]",
            Tok::Comma => ",",
            Tok::Semi => ";",
            Tok::Colon => ":",
            Tok::Dot => ".",
            Tok::Eq => "=",
            Tok::Minus => "-",
            Tok::Arrow => "->",
            Tok::BiArrow => "<->",
            Tok::Bang => "!",
            Tok::Amp => "&",
            Tok::Pipe => "|",
            Tok::Lt => "<",
            Tok::Le => "<=",
            Tok::Gt => ">",
            Tok::Ge => ">=",
            Tok::Query => "=?",
            Tok::Slash => "/",
            Tok::Percent => "%",
        }
    }

    /// Whether this token starts an item (an import or a declaration).
    pub fn is_item_keyword(&self) -> bool {
        matches!(
            self,
            Tok::Import
                | Tok::Cell
                | Tok::Kind
                | Tok::Robot
                | Tok::Task
                | Tok::Obstacle
                | Tok::Conflict
                | Tok::Move
                | Tok::Property
        )
    }

    /// Whether this token is a reserved word (which cannot name anything).
    pub fn is_reserved_word(&self) -> bool {
        self.is_item_keyword()
            || matches!(
                self,
                Tok::At
                    | Tok::True
                    | Tok::False
                    | Tok::P
                    | Tok::R
                    | Tok::F
                    | Tok::G
                    | Tok::U
                    | Tok::X
            )
    }
}

/// One token with its byte offsets, as lalrpop's external lexer interface wants it.
pub type Spanned<'s> = (usize, Tok<'s>, usize);

/// Lex a whole file. Lexical errors become diagnostics; the bad text is skipped.
pub fn lex<'s>(file: FileId, text: &'s str, diags: &mut Vec<Diagnostic>) -> Vec<Spanned<'s>> {
    let mut out = Vec::with_capacity(text.len() / 4);
    let mut lexer = Tok::lexer(text);
    // Consecutive bad characters are reported once, as one span.
    let mut bad: Option<(usize, usize)> = None;
    while let Some(tok) = lexer.next() {
        let range = lexer.span();
        match tok {
            Ok(tok) => {
                flush_bad(file, text, &mut bad, diags);
                out.push((range.start, tok, range.end));
            }
            Err(LexError::BadChar) => match &mut bad {
                Some((_, end)) if *end == range.start => *end = range.end,
                _ => {
                    flush_bad(file, text, &mut bad, diags);
                    bad = Some((range.start, range.end));
                }
            },
            Err(e) => {
                flush_bad(file, text, &mut bad, diags);
                let span = Span::new(file, range.start, range.end);
                diags.push(match e {
                    LexError::UnterminatedComment => {
                        Diagnostic::new(Code::E0002, "unterminated block comment")
                            .primary(
                                Span::new(file, range.start, range.start + 2),
                                "this comment is never closed",
                            )
                            .help("close it with `*/`; block comments do not nest")
                    }
                    LexError::UnterminatedString => {
                        Diagnostic::new(Code::E0002, "unterminated string")
                            .primary(span, "this string has no closing quote")
                            .help("end the string with `\"` on the same line")
                    }
                    _ => Diagnostic::new(Code::E0001, "invalid escape in string")
                        .primary(span, "only `\\\"` and `\\\\` are escapes")
                        .help("write a backslash as `\\\\`"),
                });
            }
        }
    }
    flush_bad(file, text, &mut bad, diags);
    out
}

fn flush_bad(
    file: FileId,
    text: &str,
    bad: &mut Option<(usize, usize)>,
    diags: &mut Vec<Diagnostic>,
) {
    if let Some((start, end)) = bad.take() {
        let s = &text[start..end];
        let what = if s.chars().count() == 1 {
            format!("unexpected character `{}`", s.escape_debug())
        } else {
            format!("unexpected characters `{}`", s.escape_debug())
        };
        diags.push(
            Diagnostic::new(Code::E0001, what)
                .primary(Span::new(file, start, end), "not part of the cell language")
                .help("identifiers are letters, digits and `_`; see `cellc explain E0001`"),
        );
    }
}
