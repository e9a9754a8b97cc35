//! Source files and spans.
//!
//! Every file the compiler reads (the main file, its imports, the embedded standard
//! library) gets a [`FileId`] in one [`Sources`] map, and every syntax node carries a
//! [`Span`] into it. Diagnostics resolve spans to lines and columns through this map.

use std::ops::Range;
use std::path::{Path, PathBuf};

use codespan_reporting::files::{self, Files, SimpleFile};

/// Index of a file in [`Sources`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct FileId(pub u32);

/// A byte range in one source file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct Span {
    pub file: FileId,
    pub start: u32,
    pub end: u32,
}

impl Span {
    pub fn new(file: FileId, start: usize, end: usize) -> Span {
        Span {
            file,
            start: start as u32,
            end: end as u32,
        }
    }

    /// The smallest span covering both (they must be in the same file).
    pub fn to(self, other: Span) -> Span {
        debug_assert_eq!(self.file, other.file);
        Span {
            file: self.file,
            start: self.start.min(other.start),
            end: self.end.max(other.end),
        }
    }

    pub fn range(self) -> Range<usize> {
        self.start as usize..self.end as usize
    }
}

/// Where a file came from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Origin {
    /// A file on disk (canonical path where it could be resolved).
    Disk(PathBuf),
    /// A library embedded in the binary (`import std.NAME;`).
    Std(String),
    /// Text handed over directly (tests, generated cells).
    Memory,
}

/// All source files of one compilation.
#[derive(Default)]
pub struct Sources {
    files: Vec<SimpleFile<String, String>>,
    origins: Vec<Origin>,
}

impl Sources {
    pub fn new() -> Sources {
        Sources::default()
    }

    pub fn add(
        &mut self,
        name: impl Into<String>,
        text: impl Into<String>,
        origin: Origin,
    ) -> FileId {
        let id = FileId(self.files.len() as u32);
        self.files.push(SimpleFile::new(name.into(), text.into()));
        self.origins.push(origin);
        id
    }

    /// Every file, in the order added.
    pub fn ids(&self) -> impl Iterator<Item = FileId> + use<> {
        (0..self.files.len() as u32).map(FileId)
    }

    pub fn text(&self, id: FileId) -> &str {
        self.files[id.0 as usize].source()
    }

    pub fn name(&self, id: FileId) -> &str {
        self.files[id.0 as usize].name()
    }

    pub fn origin(&self, id: FileId) -> &Origin {
        &self.origins[id.0 as usize]
    }

    /// The directory that relative imports of this file resolve against.
    pub fn dir(&self, id: FileId) -> Option<&Path> {
        match self.origin(id) {
            Origin::Disk(p) => p.parent(),
            _ => None,
        }
    }

    /// Find a file already loaded from this origin.
    pub fn find(&self, origin: &Origin) -> Option<FileId> {
        self.origins
            .iter()
            .position(|o| o == origin)
            .map(|i| FileId(i as u32))
    }

    /// 1-based line and column (in characters) of a byte offset.
    pub fn line_col(&self, id: FileId, offset: u32) -> (usize, usize) {
        let file = &self.files[id.0 as usize];
        let text = file.source();
        let offset = (offset as usize).min(text.len());
        let line_start = text[..offset].rfind('\n').map_or(0, |i| i + 1);
        let line = text[..line_start].bytes().filter(|&b| b == b'\n').count() + 1;
        let column = text[line_start..offset].chars().count() + 1;
        (line, column)
    }

    /// The source text of a span.
    pub fn snippet(&self, span: Span) -> &str {
        self.text(span.file).get(span.range()).unwrap_or("")
    }
}

impl<'a> Files<'a> for Sources {
    type FileId = FileId;
    type Name = &'a str;
    type Source = &'a str;

    fn name(&'a self, id: FileId) -> Result<&'a str, files::Error> {
        self.files
            .get(id.0 as usize)
            .map(|f| f.name().as_str())
            .ok_or(files::Error::FileMissing)
    }

    fn source(&'a self, id: FileId) -> Result<&'a str, files::Error> {
        self.files
            .get(id.0 as usize)
            .map(|f| f.source().as_str())
            .ok_or(files::Error::FileMissing)
    }

    fn line_index(&'a self, id: FileId, byte_index: usize) -> Result<usize, files::Error> {
        self.files
            .get(id.0 as usize)
            .ok_or(files::Error::FileMissing)?
            .line_index((), byte_index)
    }

    fn line_range(&'a self, id: FileId, line_index: usize) -> Result<Range<usize>, files::Error> {
        self.files
            .get(id.0 as usize)
            .ok_or(files::Error::FileMissing)?
            .line_range((), line_index)
    }
}
