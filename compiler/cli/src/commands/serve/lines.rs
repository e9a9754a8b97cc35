//! The lines of the protocol as `cellc serve` and `cellc twin` read them: whole lines
//! in batches, an over-long one refused, and the executor's log line.

use std::io::{BufRead, BufReader, Read};

use codespan_reporting::term::termcolor::WriteColor;

/// A line longer than this is refused (and the rest of it skipped).
pub const MAX_LINE: usize = 1 << 20;

/// Read the lines that are available together: one line (blocking), then every whole
/// line already buffered. `None` at the end of the input. Lines are returned without
/// their newline; bytes that are not UTF-8 are replaced (and then fail to parse or
/// name nothing known). A line over [`MAX_LINE`] bytes becomes a short placeholder
/// that the core refuses as not JSON.
pub fn read_batch<R: Read>(rd: &mut BufReader<R>) -> std::io::Result<Option<Vec<String>>> {
    let mut batch = Vec::new();
    loop {
        let mut buf = Vec::new();
        let n = rd
            .by_ref()
            .take(MAX_LINE as u64 + 1)
            .read_until(b'\n', &mut buf)?;
        if n == 0 {
            return Ok(if batch.is_empty() { None } else { Some(batch) });
        }
        if buf.len() > MAX_LINE && buf.last() != Some(&b'\n') {
            // Skip the rest of the over-long line.
            let mut rest = Vec::new();
            rd.read_until(b'\n', &mut rest)?;
            batch.push(format!("<a line of more than {MAX_LINE} bytes>"));
        } else {
            while matches!(buf.last(), Some(b'\n' | b'\r')) {
                buf.pop();
            }
            if !buf.is_empty() {
                batch.push(String::from_utf8_lossy(&buf).into_owned());
            }
        }
        if !rd.buffer().contains(&b'\n') {
            if batch.is_empty() {
                continue;
            }
            return Ok(Some(batch));
        }
    }
}

/// A line of the executor's log on standard error.
pub(crate) fn log(stderr: &mut dyn WriteColor, msg: &str) {
    let _ = writeln!(stderr, "serve: {msg}");
    let _ = stderr.flush();
}
