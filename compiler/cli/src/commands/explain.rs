//! `cellc explain`: what a diagnostic code means and how to fix it.

use std::io::Write;

use codespan_reporting::term::termcolor::WriteColor;

use crate::common::usage_error;
use cellc::diagnostics::{self, Code, Severity};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The code (E0001 … or W0302 …); `all` lists every code
    pub code: String,
}

pub fn run(a: &Args, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    let code = a.code.as_str();

    if code.eq_ignore_ascii_case("all") {
        for c in Code::ALL {
            let (title, _) = c.explain();
            let sev = match c.severity() {
                Severity::Error => "error",
                Severity::Warning => "warning",
            };
            let reserved = if c.is_reserved() { " (reserved)" } else { "" };
            let _ = writeln!(stdout, "{}  {sev:7}  {title}{reserved}", c.as_str());
        }
        return 0;
    }
    let Some(c) = Code::parse(code) else {
        let all: Vec<String> = Code::ALL.iter().map(|c| c.as_str()).collect();
        let mut msg = format!("no diagnostic code `{code}`");
        if let Some(s) =
            diagnostics::did_you_mean(&code.to_ascii_uppercase(), all.iter().map(String::as_str))
        {
            msg.push_str(&format!("; did you mean `{s}`?"));
        }
        msg.push_str(" (`cellc explain all` lists them)");
        return usage_error(stderr, &msg);
    };
    let (title, text) = c.explain();
    let _ = writeln!(stdout, "{}: {title}\n", c.as_str());
    let _ = writeln!(stdout, "{}", wrap(text, 80));
    0
}

fn wrap(text: &str, width: usize) -> String {
    let mut out = String::new();
    let mut line = String::new();
    for word in text.split_whitespace() {
        if !line.is_empty() && line.len() + 1 + word.len() > width {
            out.push_str(&line);
            out.push('\n');
            line.clear();
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    out.push_str(&line);
    out
}
