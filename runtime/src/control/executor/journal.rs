//! The executor's journal: JSON Lines, a header line and then one record per applied
//! event (`"dir":"in"`) or sent command or cycle message (`"dir":"out"`), numbered by
//! `seq` from 0. This module writes and reads the lines; the files are the caller's
//! (`cellc serve --journal`, `cellc learn`).
//!
//! ```text
//! {"type":"journal","version":1,"protocol":1,"cell":"underbody","cell_hash":"…","seed":0}
//! {"seq":0,"dir":"out","msg":{"type":"command","id":0,"robot":"R00","to":"t0"}}
//! {"seq":1,"dir":"in","msg":{"type":"arrived","robot":"R00","at":"t0","time":0.9}}
//! ```
//!
//! A command carries no cell time: it starts at the time of the latest event applied
//! before it (0 at the start). Readers ignore unknown fields. A reader stops at the
//! last whole line: a cut-off last line (a crash in the middle of a write) is ignored
//! and reported in [`Journal::cut_off`].

use super::protocol::{Event, Outgoing, PROTOCOL};
use crate::model::spec::CellSpec;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::fmt;

/// The journal format's version.
pub const VERSION: u64 = 1;

/// The first line of a journal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Always `"journal"`.
    #[serde(rename = "type")]
    pub kind: String,
    pub version: u64,
    pub protocol: u64,
    /// The cell's name.
    pub cell: String,
    /// [`CellSpec::structure_digest`] of the cell.
    pub cell_hash: String,
    /// The executor's `--seed`.
    pub seed: u64,
}

impl Header {
    pub fn new(spec: &CellSpec, seed: u64) -> Header {
        Header {
            kind: "journal".into(),
            version: VERSION,
            protocol: PROTOCOL,
            cell: spec.name.clone(),
            cell_hash: spec.structure_digest(),
            seed,
        }
    }

    pub fn to_line(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// What a record holds.
#[derive(Clone, Debug, PartialEq)]
pub enum Logged {
    /// An applied event (or `reject`), `"dir":"in"`.
    In(Event),
    /// A command or cycle message as sent, `"dir":"out"`.
    Out(Outgoing),
    /// What a connection asked that is not an event: an operator's action, or a
    /// refusal for want of a permission or a token, `"dir":"op"`.
    Op(OpRecord),
    /// A record of a kind this version does not know (kept, not interpreted).
    Other(Value),
}

/// An operator's action or a refused request, as journaled (`"dir":"op"`):
/// `{"type":"pause","role":"operator","by":"127.0.0.1:50310 (connection 3)"}`, with
/// `"refused":"why"` when it was not applied. Tokens are never journaled.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OpRecord {
    /// What was asked: `pause`, `resume`, `stop`, `reload`, `choose`, `hello`, or an
    /// event's type.
    #[serde(rename = "type")]
    pub kind: String,
    /// The role of the connection (`none` before an accepted hello).
    pub role: String,
    /// The connection: its peer address and number.
    pub by: String,
    /// Why it was refused; absent when it was applied.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refused: Option<String>,
}

/// One record after the header.
#[derive(Clone, Debug, PartialEq)]
pub struct Record {
    pub seq: u64,
    pub msg: Logged,
}

impl Record {
    /// The JSON line of the record (without the newline).
    pub fn to_line(&self) -> String {
        // Written by hand for the documented key order (`seq`, `dir`, `msg`; the message
        // with its `type` first, as serde writes an internally tagged enum).
        let (dir, msg) = match &self.msg {
            Logged::In(e) => ("in", e.to_line()),
            Logged::Out(o) => ("out", o.to_line()),
            Logged::Op(o) => ("op", serde_json::to_string(o).unwrap_or_default()),
            Logged::Other(v) => return v.to_string(),
        };
        format!("{{\"seq\":{},\"dir\":\"{dir}\",\"msg\":{msg}}}", self.seq)
    }
}

/// A journal as read.
#[derive(Clone, Debug, PartialEq)]
pub struct Journal {
    pub header: Header,
    pub records: Vec<Record>,
    /// Bytes at the end that were not a whole line (ignored), if any.
    pub cut_off: Option<usize>,
    /// Length in bytes of the whole lines read (where an appending writer must go on,
    /// after cutting off the rest).
    pub valid_len: usize,
}

/// Why a journal cannot be used.
#[derive(Clone, Debug, PartialEq)]
pub struct JournalError(pub String);

impl fmt::Display for JournalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for JournalError {}

/// A record line as read: the envelope, and the message as raw JSON text.
#[derive(Deserialize)]
struct Raw<'a> {
    seq: Option<u64>,
    #[serde(borrow)]
    dir: Option<std::borrow::Cow<'a, str>>,
    #[serde(borrow)]
    msg: Option<&'a serde_json::value::RawValue>,
}

/// Read a journal from its bytes, up to its last whole line.
pub fn read(bytes: &[u8]) -> Result<Journal, JournalError> {
    let err = |m: String| Err(JournalError(m));
    let valid_len = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    let cut_off = (valid_len < bytes.len()).then(|| bytes.len() - valid_len);
    let Ok(text) = std::str::from_utf8(&bytes[..valid_len]) else {
        return err("the journal is not UTF-8 text".into());
    };
    let mut lines = text.lines().enumerate();
    let Some((_, first)) = lines.next() else {
        return err("the journal has no header line".into());
    };
    let header: Header = match serde_json::from_str(first) {
        Ok(h) => h,
        Err(e) => return err(format!("line 1 is not a journal header: {e}")),
    };
    if header.kind != "journal" {
        return err(format!("line 1 is of type `{}`, not a journal header", header.kind));
    }
    if header.version != VERSION {
        return err(format!(
            "journal version {} (this reader knows version {VERSION})",
            header.version
        ));
    }
    let mut records = Vec::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let n = i + 1;
        // One pass over the line: the envelope is parsed in place and the message,
        // kept as raw text, straight into its type (a restart replays every record).
        let raw: Raw = match serde_json::from_str(line) {
            Ok(r) => r,
            Err(e) => {
                return err(match serde_json::from_str::<Value>(line) {
                    Err(e) => format!("line {n} is not JSON: {e}"),
                    Ok(_) => format!("line {n} is not a record: {e}"),
                });
            }
        };
        let Some(seq) = raw.seq else {
            return err(format!("line {n} has no `seq`"));
        };
        let other = || Logged::Other(serde_json::from_str(line).unwrap_or(Value::Null));
        let logged = match (raw.dir.as_deref(), raw.msg) {
            (Some("in"), Some(m)) => match serde_json::from_str::<Event>(m.get()) {
                Ok(e) => Logged::In(e),
                Err(e) => return err(format!("line {n}: not an event: {e}")),
            },
            (Some("in"), None) => return err(format!("line {n}: an `in` record needs a `msg`")),
            (Some("out"), Some(m)) => match serde_json::from_str::<Outgoing>(m.get()) {
                Ok(o) => Logged::Out(o),
                Err(_) => other(),
            },
            (Some("op"), Some(m)) => match serde_json::from_str::<OpRecord>(m.get()) {
                Ok(o) => Logged::Op(o),
                Err(_) => other(),
            },
            _ => other(),
        };
        records.push(Record { seq, msg: logged });
    }
    Ok(Journal { header, records, cut_off, valid_len })
}

impl Journal {
    /// The index of the first record of the cell in effect at the end of the journal:
    /// 0, or the record after the last `switched` to another structure (a reload that
    /// changed robots or tasks; the records before it are of the cell before).
    pub fn current_start(&self) -> usize {
        let mut structure = self.header.cell_hash.as_str();
        let mut start = 0;
        for (i, r) in self.records.iter().enumerate() {
            if let Logged::Out(Outgoing::Switched { structure: s, .. }) = &r.msg {
                if s != structure {
                    structure = s;
                    start = i + 1;
                }
            }
        }
        start
    }

    /// The structure digest of the cell in effect at the end of the journal: the
    /// header's, or that of the last `switched` record.
    pub fn structure(&self) -> &str {
        self.records
            .iter()
            .rev()
            .find_map(|r| match &r.msg {
                Logged::Out(Outgoing::Switched { structure, .. }) => Some(structure.as_str()),
                _ => None,
            })
            .unwrap_or(&self.header.cell_hash)
    }

    /// Refuse a journal written for another cell: its name or structure digest (the
    /// one in effect at its end, after any reload it records) differs.
    pub fn check_cell(&self, spec: &CellSpec) -> Result<(), JournalError> {
        if self.header.cell != spec.name {
            return Err(JournalError(format!(
                "the journal was written for cell `{}`, not `{}`",
                self.header.cell, spec.name
            )));
        }
        let hash = spec.structure_digest();
        if self.structure() != hash {
            return Err(JournalError(format!(
                "the journal was written for another version of cell `{}` (its robots, reach \
                 sets, tasks or dependencies differ: digest {} here, {} in the journal{})",
                spec.name,
                hash,
                self.structure(),
                if self.structure() != self.header.cell_hash {
                    ", after the reload it records last"
                } else {
                    ""
                }
            )));
        }
        Ok(())
    }

    /// The sequence number the next record gets.
    pub fn next_seq(&self) -> u64 {
        self.records.last().map_or(0, |r| r.seq + 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> CellSpec {
        super::super::tests::cell()
    }

    #[test]
    fn roundtrip_and_cut_off_line() {
        let s = spec();
        let h = Header::new(&s, 7);
        let recs = vec![
            Record {
                seq: 0,
                msg: Logged::Out(Outgoing::Command { id: 0, robot: "A".into(), to: "t0".into() }),
            },
            Record {
                seq: 1,
                msg: Logged::In(Event::Arrived { robot: "A".into(), at: "t0".into(), time: 1.5 }),
            },
        ];
        let mut text = h.to_line() + "\n";
        for r in &recs {
            text += &r.to_line();
            text += "\n";
        }
        assert!(
            text.lines().nth(1).unwrap().starts_with(
                r#"{"seq":0,"dir":"out","msg":{"type":"command","id":0,"robot":"A","to":"t0"}}"#
            ),
            "{text}"
        );
        assert!(text.starts_with(r#"{"type":"journal","version":1,"protocol":1,"cell":"#));
        let j = read(text.as_bytes()).unwrap();
        assert_eq!(j.header, h);
        assert_eq!(j.records, recs);
        assert_eq!(j.cut_off, None);
        assert_eq!(j.next_seq(), 2);
        j.check_cell(&s).unwrap();
        let whole = text.len();
        text += "{\"seq\":2,\"dir\":\"in\",\"msg\":{\"type\":\"do";
        let j = read(text.as_bytes()).unwrap();
        assert_eq!(j.records, recs);
        assert_eq!(j.cut_off, Some(text.len() - whole));
        assert_eq!(j.valid_len, whole);
    }

    #[test]
    fn another_cell_is_refused() {
        let s = spec();
        let text = Header::new(&s, 0).to_line() + "\n";
        let j = read(text.as_bytes()).unwrap();
        let mut other = s.clone();
        other.name = "other".into();
        assert!(j.check_cell(&other).unwrap_err().0.contains("`conflicting`, not `other`"));
        let mut changed = s.clone();
        changed.tasks[1].after = vec![0];
        assert!(j.check_cell(&changed).unwrap_err().0.contains("another version"));
        assert!(read(b"").is_err());
        assert!(read(b"{\"type\":\"journal\"}\n").is_err());
        assert!(read(b"not json\n").is_err());
    }
}
