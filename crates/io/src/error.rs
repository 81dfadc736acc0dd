//! The error type of file input and output.
//!
//! Every message names the file, and where a cell is at fault its line (or spreadsheet row)
//! and column, both counted from 1 as an editor or spreadsheet shows them, so that a user can
//! go straight to the spot.

use std::fmt;
use std::path::{Path, PathBuf};
use sysid_core::CoreError;
use thiserror::Error;

/// What a row of a source is called in messages: text has lines, a sheet has rows and a
/// MATLAB vector has elements.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowKind {
    Line,
    Row,
    Element,
}

/// A position in a file: row (1-based) and, when known, column (1-based) and its header name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Place {
    pub kind: RowKind,
    pub row: usize,
    pub column: Option<usize>,
    pub header: Option<String>,
}

impl fmt::Display for Place {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let word = match self.kind {
            RowKind::Line => "line",
            RowKind::Row => "row",
            RowKind::Element => "element",
        };
        write!(f, "{word} {}", self.row)?;
        if let Some(c) = self.column {
            write!(f, ", column {c}")?;
        }
        if let Some(h) = &self.header {
            write!(f, " (`{h}`)")?;
        }
        Ok(())
    }
}

/// Everything that can go wrong reading or writing a file.
#[derive(Debug, Error)]
pub enum IoError {
    #[error("cannot read {}: {source}", file.display())]
    Open {
        file: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: the file holds no data rows", file.display())]
    Empty { file: PathBuf },
    #[error("{}: {place}: {} is not a number", file.display(), quoted_cell(text))]
    NotNumeric {
        file: PathBuf,
        place: Place,
        text: String,
    },
    #[error("{}: {place}: `{text}` is not a finite number", file.display())]
    NotFinite {
        file: PathBuf,
        place: Place,
        text: String,
    },
    #[error("{}: {place}: expected {expected} fields, found {found}", file.display())]
    Ragged {
        file: PathBuf,
        place: Place,
        expected: usize,
        found: usize,
    },
    #[error(
        "{}: {place}: the time column is not uniformly sampled and increasing: \
         step {step} found where {expected} was expected",
        file.display()
    )]
    NonUniformTime {
        file: PathBuf,
        place: Place,
        step: f64,
        expected: f64,
    },
    #[error(
        "{}: the time column gives a sample rate of {from_time} Hz but {given} Hz was given",
        file.display()
    )]
    FsMismatch {
        file: PathBuf,
        from_time: f64,
        given: f64,
    },
    #[error("{}: no column named `{name}`; {}", file.display(), available_list(available))]
    UnknownColumn {
        file: PathBuf,
        name: String,
        available: Vec<String>,
    },
    #[error(
        "{}: there is no column {number}: columns are numbered 1 to {count}",
        file.display()
    )]
    ColumnOutOfRange {
        file: PathBuf,
        number: usize,
        count: usize,
    },
    #[error(
        "{}: needs an input and an output column but only {found} data column(s) remain",
        file.display()
    )]
    TooFewColumns { file: PathBuf, found: usize },
    #[error("cannot write {}: directory {} does not exist", file.display(), dir.display())]
    NoDirectory { file: PathBuf, dir: PathBuf },
    #[error("cannot write {}: {source}", file.display())]
    Write {
        file: PathBuf,
        source: std::io::Error,
    },
    #[error(
        "cannot write {}: column `{column}` has {len} values but `{first}` has {first_len}",
        file.display()
    )]
    UnequalColumns {
        file: PathBuf,
        column: String,
        len: usize,
        first: String,
        first_len: usize,
    },
    #[error("{}: Excel: {reason}", file.display())]
    Excel { file: PathBuf, reason: String },
    #[error("{}: MATLAB file: {reason}", file.display())]
    Mat { file: PathBuf, reason: String },
    #[error("{}: no variable named `{name}`; {}", file.display(), available_list(available))]
    UnknownVariable {
        file: PathBuf,
        name: String,
        available: Vec<String>,
    },
    #[error("{}: {source}", file.display())]
    Data { file: PathBuf, source: CoreError },
    #[error("{}: plant file: {}{reason}", file.display(), key.as_ref().map_or(String::new(), |k| format!("`{k}`: ")))]
    PlantFile {
        file: PathBuf,
        key: Option<String>,
        reason: String,
    },
    #[error("{}: not a gimbal-sysid model file: {reason}", file.display())]
    NotAModel { file: PathBuf, reason: String },
    #[error(
        "{}: model format version {found} is newer than this program reads (up to {supported}); \
         upgrade gimbal-sysid", file.display()
    )]
    FutureModel {
        file: PathBuf,
        found: u64,
        supported: u32,
    },
}

/// A cell's text for a message; an empty cell (a gap in a sheet) is said so.
fn quoted_cell(text: &str) -> String {
    if text.is_empty() {
        "an empty cell".into()
    } else {
        format!("`{text}`")
    }
}

fn available_list(names: &[String]) -> String {
    if names.is_empty() {
        "the file has no names (no header row): select columns by number".into()
    } else {
        let quoted: Vec<String> = names.iter().map(|n| format!("`{n}`")).collect();
        format!("available: {}", quoted.join(", "))
    }
}

impl IoError {
    pub(crate) fn open(file: &Path, source: std::io::Error) -> Self {
        IoError::Open {
            file: file.to_path_buf(),
            source,
        }
    }

    pub(crate) fn write(file: &Path, source: std::io::Error) -> Self {
        IoError::Write {
            file: file.to_path_buf(),
            source,
        }
    }

    pub(crate) fn data(file: &Path, source: CoreError) -> Self {
        IoError::Data {
            file: file.to_path_buf(),
            source,
        }
    }
}
