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
    /// A line of a text file.
    Line,
    /// A row of a spreadsheet.
    Row,
    /// An element of a MATLAB vector.
    Element,
}

/// A position in a file: row (1-based) and, when known, column (1-based) and its header name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Place {
    /// Whether `row` counts lines, rows or elements.
    pub kind: RowKind,
    /// Line, row or element number, counted from 1.
    pub row: usize,
    /// Column number, counted from 1, when known.
    pub column: Option<usize>,
    /// The column's header, when it has one (for MATLAB, the variable name).
    pub header: Option<String>,
}

/// A column as a message names it: `column 2 (`u`)`, or a variable's name.
fn column_name(column: Option<usize>, header: Option<&str>) -> String {
    match (column, header) {
        (Some(c), Some(h)) => format!("column {c} (`{h}`)"),
        (Some(c), None) => format!("column {c}"),
        (None, Some(h)) => format!("variable `{h}`"),
        (None, None) => "the time data".into(),
    }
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
    /// A model that cannot be exported as asked.
    #[error("export: {0}")]
    Export(String),
    /// The file could not be opened or read.
    #[error("cannot read {}: {source}", file.display())]
    Open {
        /// The file at fault.
        file: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The file (or sheet) has no data rows: nothing, or only a header.
    #[error("{}: the file holds no data rows", file.display())]
    Empty {
        /// The file at fault.
        file: PathBuf,
    },
    /// A data cell is not a number.
    #[error("{}: {place}: {} is not a number", file.display(), quoted_cell(text))]
    NotNumeric {
        /// The file at fault.
        file: PathBuf,
        /// Where the cell is.
        place: Place,
        /// The cell's text; empty for a gap in a sheet.
        text: String,
    },
    /// A data cell or MATLAB element is a number but infinite or NaN.
    #[error("{}: {place}: `{text}` is not a finite number", file.display())]
    NotFinite {
        /// The file at fault.
        file: PathBuf,
        /// Where the cell is.
        place: Place,
        /// The cell's text, or the value of a MATLAB element.
        text: String,
    },
    /// A data row has a different number of fields from the header (or the first data row).
    #[error("{}: {place}: expected {expected} fields, found {found}", file.display())]
    Ragged {
        /// The file at fault.
        file: PathBuf,
        /// The row at fault.
        place: Place,
        /// Fields in the header, or in the first data row without one.
        expected: usize,
        /// Fields in this row.
        found: usize,
    },
    /// The column taken as time does not increase: most of its steps are zero or negative.
    #[error(
        "{}: {}: not a time column: its values do not increase (median step {median}); \
         name the time column with --time, or give --fs for a file without one",
        file.display(),
        column_name(*column, header.as_deref())
    )]
    NotTime {
        /// The file at fault.
        file: PathBuf,
        /// The column taken as time (1-based), when a table's.
        column: Option<usize>,
        /// Its header, where the file has one.
        header: Option<String>,
        /// Its median step.
        median: f64,
    },
    /// A time step is not positive or is off the median step by more than 1e-3 (relative).
    #[error(
        "{}: {place}: the time column is not uniformly sampled and increasing: \
         step {step} found where {expected} was expected",
        file.display()
    )]
    NonUniformTime {
        /// The file at fault.
        file: PathBuf,
        /// The sample that ends the odd step.
        place: Place,
        /// The odd step, in seconds.
        step: f64,
        /// The median step, in seconds.
        expected: f64,
    },
    /// The sample rate given differs from the time column's by more than 1e-6 (relative).
    #[error(
        "{}: the time column gives a sample rate of {from_time} Hz but {given} Hz was given",
        file.display()
    )]
    FsMismatch {
        /// The file at fault.
        file: PathBuf,
        /// Rate from the time column, in Hz.
        from_time: f64,
        /// Rate given by the caller, in Hz.
        given: f64,
    },
    /// A column selected by name matches no header.
    #[error("{}: no column named `{name}`; {}", file.display(), available_list(available))]
    UnknownColumn {
        /// The file at fault.
        file: PathBuf,
        /// The name asked for.
        name: String,
        /// The file's headers, empty when it has no header row.
        available: Vec<String>,
    },
    /// A column selected by number is 0 or past the last column.
    #[error(
        "{}: there is no column {number}: columns are numbered 1 to {count}",
        file.display()
    )]
    ColumnOutOfRange {
        /// The file at fault.
        file: PathBuf,
        /// The number asked for, counted from 1.
        number: usize,
        /// Columns in the file.
        count: usize,
    },
    /// No column is left for the input or the output once the others are taken.
    #[error(
        "{}: needs an input and an output column but only {found} data column(s) remain",
        file.display()
    )]
    TooFewColumns {
        /// The file at fault.
        file: PathBuf,
        /// Columns other than the time column.
        found: usize,
    },
    /// The directory to write into does not exist.
    #[error("cannot write {}: directory {} does not exist", file.display(), dir.display())]
    NoDirectory {
        /// The file at fault.
        file: PathBuf,
        /// The missing directory.
        dir: PathBuf,
    },
    /// Writing the file failed; the target is left as it was.
    #[error("cannot write {}: {source}", file.display())]
    Write {
        /// The file at fault.
        file: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// Columns to be written differ in length.
    #[error(
        "cannot write {}: column `{column}` has {len} values but `{first}` has {first_len}",
        file.display()
    )]
    UnequalColumns {
        /// The file at fault.
        file: PathBuf,
        /// The first column whose length differs from the first column's.
        column: String,
        /// Its length.
        len: usize,
        /// The first column's name.
        first: String,
        /// The first column's length.
        first_len: usize,
    },
    /// A workbook could not be read or written: unreadable or corrupt, no such sheet, or too
    /// big for a sheet.
    #[error("{}: Excel: {reason}", file.display())]
    Excel {
        /// The file at fault.
        file: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A MATLAB file is unreadable or unsupported (v7.3/HDF5), or a variable is not a real
    /// vector.
    #[error("{}: MATLAB file: {reason}", file.display())]
    Mat {
        /// The file at fault.
        file: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A MATLAB variable selected by name does not exist.
    #[error("{}: no variable named `{name}`; {}", file.display(), available_list(available))]
    UnknownVariable {
        /// The file at fault.
        file: PathBuf,
        /// The name asked for.
        name: String,
        /// The variables the file holds.
        available: Vec<String>,
    },
    /// The columns read do not form a valid data set or parameter set.
    #[error("{}: {source}", file.display())]
    Data {
        /// The file at fault.
        file: PathBuf,
        /// The core library's reason.
        source: CoreError,
    },
    /// A plant file is not valid TOML, or has an unknown key or a value of the wrong type or unit.
    #[error("{}: plant file: {}{reason}", file.display(), key.as_ref().map_or(String::new(), |k| format!("`{k}`: ")))]
    PlantFile {
        /// The file at fault.
        file: PathBuf,
        /// The dotted key at fault, when one is.
        key: Option<String>,
        /// What is wrong.
        reason: String,
    },
    /// An equations file that is not valid TOML or not the equations layout.
    #[error("{}: {reason}", file.display())]
    EquationsFile {
        /// The file at fault.
        file: PathBuf,
        /// What is wrong, with the line where the TOML reader knows it.
        reason: String,
    },
    /// Two columns with one name, so that a choice by name would take both.
    #[error("{}: {reason}", file.display())]
    ColumnClash {
        /// The file at fault.
        file: PathBuf,
        /// Which columns clash, and how.
        reason: String,
    },
    /// A table to write whose extension names a format the writer does not write (`.xls`,
    /// `.png`): refused before anything is written, rather than text under a wrong name.
    #[error(
        "cannot write {}: `.{extension}` is not a table format written here; use .csv (also \
         .txt or .dat, comma-separated) or .xlsx",
        file.display()
    )]
    UnknownTableFormat {
        /// The file asked for.
        file: PathBuf,
        /// Its extension, lower case.
        extension: String,
    },
    /// A reading option that does not apply to the file (a sheet of a CSV file): refused
    /// rather than ignored.
    #[error("{}: `{option}` does not apply: {reason}", file.display())]
    NotApplicable {
        /// The file at fault.
        file: PathBuf,
        /// The option, as [`ReadOptions`](crate::ReadOptions) names it.
        option: &'static str,
        /// Why it does not apply.
        reason: &'static str,
    },
    /// Not a model file this program reads (bad JSON, wrong `format` tag, no version, bad
    /// content), or a model that could not be encoded for saving.
    #[error("{}: not a gimbal-sysid model file: {reason}", file.display())]
    NotAModel {
        /// The file at fault.
        file: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A model file of a newer layout version than [`FORMAT_VERSION`](crate::FORMAT_VERSION).
    #[error(
        "{}: model format version {found} is newer than this program reads (up to {supported}); \
         upgrade gimbal-sysid", file.display()
    )]
    FutureModel {
        /// The file at fault.
        file: PathBuf,
        /// The file's `format_version`.
        found: u64,
        /// The newest version this program reads.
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
