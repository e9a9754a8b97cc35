//! The journal file of `cellc serve --journal`: created with its header, or resumed
//! and cut back to its last whole line, then appended to and synced after every batch.

use std::fs::File;
use std::io::Write;
use std::path::Path;

use cell_runtime::control::executor::Executor;
use cell_runtime::control::executor::journal::{self, Record};

/// The journal file, appended to and synced after every batch.
pub(crate) struct JournalFile {
    file: File,
}

impl JournalFile {
    pub(crate) fn append(&mut self, records: &[Record]) -> std::io::Result<()> {
        if records.is_empty() {
            return Ok(());
        }
        let mut text = String::new();
        for r in records {
            text.push_str(&r.to_line());
            text.push('\n');
        }
        self.file.write_all(text.as_bytes())?;
        self.file.sync_data()
    }
}

/// Open the journal for appending: a new file gets the header; a resumed one is cut
/// back to its last whole line.
pub(crate) fn open_journal(
    p: &Path,
    exec: &Executor,
    old: Option<&journal::Journal>,
) -> std::io::Result<JournalFile> {
    match old {
        Some(j) => {
            let file = std::fs::OpenOptions::new().append(true).open(p)?;
            if j.cut_off.is_some() {
                file.set_len(j.valid_len as u64)?;
                file.sync_data()?;
            }
            Ok(JournalFile { file })
        }
        None => {
            let mut file = File::create(p)?;
            file.write_all((exec.header().to_line() + "\n").as_bytes())?;
            file.sync_all()?;
            Ok(JournalFile { file })
        }
    }
}
