//! Numbers and words as every stage writes them in messages and reports: numbers
//! without trailing zeros, counts with their plural. A leaf: it uses no other module.

/// A number without trailing zeros.
pub fn fmt_num(x: f64) -> String {
    if x.abs() >= 1e12 {
        return format!("{x:e}");
    }
    let s = format!("{x:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.to_string() }
}

/// A length in metres to the millimetre, zeros kept: `0.350`.
pub fn fmt_len(x: f64) -> String {
    format!("{x:.3}")
}

/// `n` and `word`, plural unless `n` is 1: "1 tick", "3 ticks", "0 robots". Words
/// whose plural is not `word + s` pass it with a `|`: `count(2, "property|properties")`.
pub fn count(n: u64, word: &str) -> String {
    let (one, many) = match word.split_once('|') {
        Some((a, b)) => (a.to_string(), b.to_string()),
        None => (word.to_string(), format!("{word}s")),
    };
    format!("{n} {}", if n == 1 { one } else { many })
}

/// The tail of a summary line that counts warnings: nothing for none, else
/// `", 1 warning"`, `", 3 warnings"`.
pub fn plural_warnings(n: usize) -> String {
    match n {
        0 => String::new(),
        1 => ", 1 warning".into(),
        n => format!(", {n} warnings"),
    }
}
