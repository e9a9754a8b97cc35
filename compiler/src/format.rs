//! `cellc fmt`: the canonical layout of a `.cell` file.
//!
//! The formatter works on the token stream, not on the syntax tree: it re-emits every
//! token exactly as written (numbers keep their spelling, strings their escapes) and
//! every comment, and only chooses the white space between them. So it cannot change
//! what a file means, and [`format`] checks it anyway: the output is lexed again and
//! must hold the same tokens and comments in the same order, or nothing is returned.
//!
//! The layout, like gofmt's, keeps a few choices of the writer and decides the rest:
//! - two spaces per block level; one statement (field, declaration, import) per line;
//! - a declaration block (`robot R { ... }`) written on one line stays on one line
//!   when it holds no comment and fits in [`WIDTH`] columns; otherwise one field per
//!   line;
//! - a line break inside a statement (a long property, a set with a comment) is kept,
//!   the next line indented one level deeper than the line that opened the innermost
//!   bracket; a closing bracket that starts a line lines up with that line;
//! - blank lines between statements are kept, at most one in a row, none after `{` or
//!   before `}`;
//! - a comment on its own line stays on its own line, indented with the code; a comment
//!   after code stays after it, one space away;
//! - spaces: around `=`, `:`, `->`, `<->`, comparisons, `&`, `|`; after `,` and inside
//!   `[ ]`; none inside sets `{a, b}` and parentheses, none around `.` and `/`, none
//!   after `-` and `!`, none before a call's `(` (`done(t)`).
//!
//! A file with a lexical or syntax error is not formatted (its diagnostics are
//! returned): a layout guessed around an error could move text across it.

use crate::diagnostics::Diagnostic;
use crate::source::FileId;
use crate::syntax::lexer::{self, Tok};

/// Lines longer than this are not joined into one-line blocks.
pub const WIDTH: usize = 100;

const INDENT: &str = "  ";

/// Why a text could not be formatted.
#[derive(Debug)]
pub enum FormatError {
    /// Lexical or syntax errors (the file is left as it is).
    Syntax(Vec<Diagnostic>),
    /// The formatter's own output did not hold the same tokens and comments: a bug.
    Internal(String),
}

#[derive(Clone, Debug, PartialEq)]
struct Comment<'s> {
    text: &'s str,
    /// Line breaks between the previous token or comment and this comment.
    newlines: usize,
    line: bool,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Role {
    Plain,
    /// `{` / `}` of a declaration's block.
    Block,
    /// `{` / `}` of a set value.
    Set,
    /// `(` of `done(t)`, `at(R, l)`.
    Call,
}

struct T<'s> {
    tok: Tok<'s>,
    text: &'s str,
    /// Line breaks between the previous token (or comment) and this token.
    newlines: usize,
    comments: Vec<Comment<'s>>,
    role: Role,
    /// For an opening `{`, the index of its `}`.
    close: Option<usize>,
}

/// Format one file's text. `file` only labels the diagnostics.
pub fn format(file: FileId, text: &str) -> Result<String, FormatError> {
    let (_, diags) = crate::syntax::parse(file, text);
    if diags.iter().any(|d| d.is_error()) {
        return Err(FormatError::Syntax(diags));
    }
    let (toks, trailing) = tokens(file, text).map_err(FormatError::Internal)?;
    let out = Printer::new(&toks).print(&trailing);
    // The guarantee: the same tokens and comments, in the same order.
    let (again, again_trailing) = tokens(file, &out).map_err(FormatError::Internal)?;
    let same = toks.len() == again.len()
        && toks.iter().zip(&again).all(|(a, b)| {
            a.text == b.text
                && a.comments.len() == b.comments.len()
                && a.comments
                    .iter()
                    .zip(&b.comments)
                    .all(|(x, y)| x.text == y.text)
        })
        && trailing
            .iter()
            .map(|c| c.text)
            .eq(again_trailing.iter().map(|c| c.text));
    if !same {
        return Err(FormatError::Internal(
            "the formatted text does not hold the same tokens and comments".into(),
        ));
    }
    Ok(out)
}

/// The tokens of `text` with the comments and line breaks before each, and the
/// comments after the last token.
#[allow(clippy::type_complexity)]
fn tokens<'s>(file: FileId, text: &'s str) -> Result<(Vec<T<'s>>, Vec<Comment<'s>>), String> {
    let mut diags = Vec::new();
    let lexed = lexer::lex(file, text, &mut diags);
    if !diags.is_empty() {
        return Err("the text has lexical errors".into());
    }
    let mut out: Vec<T<'s>> = Vec::with_capacity(lexed.len());
    let mut pos = 0;
    for (l, tok, r) in lexed {
        let (comments, newlines) = gap(&text[pos..l])?;
        out.push(T {
            tok,
            text: &text[l..r],
            newlines,
            comments,
            role: Role::Plain,
            close: None,
        });
        pos = r;
    }
    let (trailing, _) = gap(&text[pos..])?;
    roles(&mut out);
    Ok((out, trailing))
}

/// The comments in the text between two tokens, and the line breaks after the last.
fn gap(s: &str) -> Result<(Vec<Comment<'_>>, usize), String> {
    let mut comments = Vec::new();
    let mut newlines = 0;
    let mut i = 0;
    let b = s.as_bytes();
    while i < b.len() {
        match b[i] {
            b'\n' => {
                newlines += 1;
                i += 1;
            }
            b' ' | b'\t' | b'\r' | b'\x0c' => i += 1,
            b'/' if b.get(i + 1) == Some(&b'/') => {
                let end = s[i..].find('\n').map_or(s.len(), |e| i + e);
                comments.push(Comment {
                    text: s[i..end].trim_end(),
                    newlines,
                    line: true,
                });
                newlines = 0;
                i = end;
            }
            b'/' if b.get(i + 1) == Some(&b'*') => {
                let end = s[i + 2..]
                    .find("*/")
                    .map(|e| i + 2 + e + 2)
                    .ok_or("unterminated comment")?;
                comments.push(Comment {
                    text: &s[i..end],
                    newlines,
                    line: false,
                });
                newlines = 0;
                i = end;
            }
            _ => return Err("unexpected text between tokens".into()),
        }
    }
    Ok((comments, newlines))
}

/// Tell declaration blocks from sets, and calls from other parentheses.
fn roles(toks: &mut [T<'_>]) {
    let mut open: Vec<usize> = Vec::new();
    let mut brackets = 0usize;
    for i in 0..toks.len() {
        let prev = if i > 0 { Some(&toks[i - 1].tok) } else { None };
        match toks[i].tok {
            Tok::LBrace => {
                toks[i].role = if prev == Some(&Tok::Eq) {
                    Role::Set
                } else {
                    Role::Block
                };
                open.push(i);
            }
            Tok::RBrace => {
                if let Some(o) = open.pop() {
                    toks[i].role = toks[o].role;
                    toks[o].close = Some(i);
                }
            }
            Tok::LParen => {
                let call =
                    matches!(prev, Some(Tok::Ident(_))) || (brackets > 0 && prev == Some(&Tok::At));
                if call {
                    toks[i].role = Role::Call;
                }
            }
            Tok::LBracket => brackets += 1,
            Tok::RBracket => brackets = brackets.saturating_sub(1),
            _ => {}
        }
    }
}

/// Whether one space separates `a` and `b` when they share a line.
fn space(a: &T<'_>, b: &T<'_>) -> bool {
    use Tok::*;
    match (&a.tok, &b.tok) {
        (_, Semi | Comma | RParen | Dot | Slash) => false,
        (Dot | Slash | LParen | Bang | Minus, _) => false,
        (_, RBracket) | (LBracket, _) => true,
        (LBrace, RBrace) if a.role == Role::Block => false,
        (LBrace, _) if a.role == Role::Set => false,
        (_, RBrace) if b.role == Role::Set => false,
        (_, LParen) => b.role != Role::Call,
        _ => true,
    }
}

struct Printer<'a, 's> {
    toks: &'a [T<'s>],
    out: String,
    /// Open expanded blocks.
    depth: usize,
    /// Open brackets (`(`, `[`, set `{`): the indent of the line that opened each.
    brackets: Vec<usize>,
    /// The indent of the current line.
    line_indent: usize,
    at_line_start: bool,
    /// The next token must start a line (after a statement, a block's `{` or `}`, a
    /// line comment).
    break_next: bool,
    /// Between statements (the last token ended one, or opened or closed a block).
    between: bool,
    /// The last line written opened a block (no blank line after it).
    after_open: bool,
    /// Inside a one-line block: the index of its `}`.
    one_line: Option<usize>,
}

impl<'a, 's> Printer<'a, 's> {
    fn new(toks: &'a [T<'s>]) -> Self {
        Printer {
            toks,
            out: String::new(),
            depth: 0,
            brackets: Vec::new(),
            line_indent: 0,
            at_line_start: true,
            break_next: false,
            between: true,
            after_open: true,
            one_line: None,
        }
    }

    fn column(&self) -> usize {
        self.out.len() - self.out.rfind('\n').map_or(0, |i| i + 1)
    }

    fn newline(&mut self) {
        while self.out.ends_with(' ') {
            self.out.pop();
        }
        if !self.out.is_empty() {
            self.out.push('\n');
        }
        self.at_line_start = true;
    }

    fn blank(&mut self) {
        if !self.out.is_empty() && !self.out.ends_with("\n\n") {
            self.out.push('\n');
        }
    }

    fn start_line(&mut self, indent: usize) {
        for _ in 0..indent {
            self.out.push_str(INDENT);
        }
        self.line_indent = indent;
        self.at_line_start = false;
    }

    /// The indent of a line that continues a statement.
    fn continuation(&self) -> usize {
        match self.brackets.last() {
            Some(&i) => i + 1,
            None => self.depth + 1,
        }
    }

    fn comment(&mut self, c: &Comment<'s>, first_of_file: bool) {
        if c.newlines > 0 || first_of_file {
            if !self.at_line_start {
                self.newline();
            }
            if c.newlines >= 2 && self.between && !self.after_open {
                self.blank();
            }
            let indent = if self.between {
                self.depth
            } else {
                self.continuation()
            };
            self.start_line(indent);
            self.out.push_str(c.text);
            self.break_next = false;
        } else {
            self.out.push(' ');
            self.out.push_str(c.text);
        }
        self.after_open = false;
        if c.line {
            self.newline();
            self.break_next = true;
        }
    }

    /// The width of tokens `from..=to` written on one line.
    fn flat_width(&self, from: usize, to: usize) -> usize {
        let mut w = 0;
        for k in from..=to {
            if k > from && space(&self.toks[k - 1], &self.toks[k]) {
                w += 1;
            }
            w += self.toks[k].text.len();
        }
        w
    }

    fn fits_one_line(&self, i: usize) -> bool {
        let Some(close) = self.toks[i].close else {
            return false;
        };
        // A cell's block holds declarations: one line only when empty.
        if i >= 2 && self.toks[i - 2].tok == Tok::Cell && close != i + 1 {
            return false;
        }
        let inner = &self.toks[i + 1..=close];
        if inner.iter().any(|t| {
            t.newlines > 0 || !t.comments.is_empty() || t.role == Role::Block && t.close.is_some()
        }) {
            return false;
        }
        self.column() - 1 + self.flat_width(i, close) <= WIDTH
    }

    fn print(mut self, trailing: &[Comment<'s>]) -> String {
        let toks = self.toks;
        for (i, t) in toks.iter().enumerate() {
            for c in &t.comments {
                let first = self.out.is_empty();
                self.comment(c, first);
            }
            let closing = matches!(t.tok, Tok::RParen | Tok::RBracket)
                || (t.tok == Tok::RBrace && t.role == Role::Set);
            let block_close = t.tok == Tok::RBrace && t.role == Role::Block;
            let in_one_line = self.one_line.is_some();
            if block_close && !in_one_line {
                self.depth = self.depth.saturating_sub(1);
            }
            // Line breaks the writer chose that are kept.
            let kept = t.newlines > 0
                && !matches!(t.tok, Tok::Semi | Tok::Comma)
                && (t.tok != Tok::LBrace || t.role != Role::Block)
                && !in_one_line;
            let structural = self.break_next || (block_close && !in_one_line);
            if self.out.is_empty() && i == 0 {
                self.start_line(0);
            } else if self.at_line_start || structural || kept {
                if !self.at_line_start {
                    self.newline();
                }
                let blank_ok = t.newlines >= 2 && self.between && !self.after_open && !block_close;
                if blank_ok {
                    self.blank();
                }
                let indent = if self.between || block_close {
                    self.depth
                } else if closing {
                    self.brackets.last().copied().unwrap_or(self.depth + 1)
                } else {
                    self.continuation()
                };
                self.start_line(indent);
            } else if i > 0 && space(&toks[i - 1], t) {
                self.out.push(' ');
            }
            self.out.push_str(t.text);
            self.break_next = false;
            self.after_open = false;
            self.between = false;

            match t.tok {
                Tok::LParen | Tok::LBracket => self.brackets.push(self.line_indent),
                Tok::LBrace if t.role == Role::Set => self.brackets.push(self.line_indent),
                Tok::RParen | Tok::RBracket => {
                    self.brackets.pop();
                }
                Tok::RBrace if t.role == Role::Set => {
                    self.brackets.pop();
                }
                Tok::LBrace => {
                    if !in_one_line && self.fits_one_line(i) {
                        self.one_line = t.close;
                    } else {
                        self.depth += 1;
                        self.between = true;
                        self.break_next = true;
                        self.after_open = true;
                    }
                }
                Tok::RBrace => {
                    if self.one_line == Some(i) {
                        self.one_line = None;
                    }
                    self.between = true;
                    self.break_next = true;
                }
                Tok::Semi if self.brackets.is_empty() && self.one_line.is_none() => {
                    self.between = true;
                    self.break_next = true;
                }
                _ => {}
            }
        }
        for c in trailing {
            let first = self.out.is_empty();
            self.comment(c, first);
        }
        self.newline();
        if self.out.is_empty() {
            return String::new();
        }
        while self.out.ends_with("\n\n") {
            self.out.pop();
        }
        self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fmt(s: &str) -> String {
        format(FileId(0), s).unwrap()
    }

    #[test]
    fn layout() {
        let src = "import std.robots;cell c{tick=1e2 ms;robot Rb:spot_welder{reach={a,b,};}\n\n\n  task a at(-1,0,0.5)m;task b{after={a};}\nproperty p=P>=0.5[F done(a)&at(Rb,home)];}";
        let want = "import std.robots;\ncell c {\n  tick = 1e2 ms;\n  robot Rb : spot_welder { reach = {a, b,}; }\n\n  task a at (-1, 0, 0.5) m;\n  task b { after = {a}; }\n  property p = P >= 0.5 [ F done(a) & at(Rb, home) ];\n}\n";
        assert_eq!(fmt(src), want);
        assert_eq!(fmt(want), want);
    }

    #[test]
    fn comments_stay() {
        let src = "// head\n\n/* b */ cell c { // after brace\n  // own line\n  tick = 1 s; // trailing\n  robot Rb { reach = {\n a, // in a set\n }; }\n}\n// tail\n";
        let out = fmt(src);
        assert_eq!(fmt(&out), out);
        for c in [
            "// head",
            "/* b */",
            "// after brace",
            "// own line",
            "// trailing",
            "// in a set",
            "// tail",
        ] {
            assert!(out.contains(c), "{c} lost in\n{out}");
        }
        assert!(
            out.contains("    reach = {\n      a, // in a set\n    };"),
            "{out}"
        );
    }

    #[test]
    fn broken_text_is_refused() {
        assert!(matches!(
            format(FileId(0), "cell c { tick = ; }"),
            Err(FormatError::Syntax(_))
        ));
        assert!(matches!(
            format(FileId(0), "cell c { /* }"),
            Err(FormatError::Syntax(_))
        ));
    }
}
