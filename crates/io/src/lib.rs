//! File formats of gimbal-sysid: measured data from delimited text, Excel and MATLAB files
//! into a [`Dataset`], and tables written back atomically with floats that round-trip exactly.
//!
//! Errors name the file and, where a cell is at fault, its line and column counted from 1.
//! No input makes these functions panic.

#![deny(missing_docs)]

mod atomic;
mod c_export;
mod delimited;
mod equations_file;
mod error;
mod excel;
mod mat;
mod model_file;
mod plant_file;
mod select;
mod table;
mod units;

pub use atomic::{atomic_write, sha256_file};
pub use c_export::{c_files, write_c, COptions, F32Bound, Precision};
pub use equations_file::{
    parse_equations, read_equations, template, template_text, EQUATIONS_FORMAT, EQUATIONS_VERSION,
    TEMPLATES,
};
pub use error::{IoError, Place, RowKind};
pub use model_file::{ModelFile, FORMAT, FORMAT_VERSION};
pub use plant_file::{
    parse_plant, plant_toml, read_plant_file, shown, Change, ChangeValue, Key, Kind, Shown, KEYS,
};
pub use select::{ColumnSel, FsSource, Loaded, ReadOptions, ASSUMED_FS};

use atomic::{sha256_hex, Hashing};
use std::io::Read;
use std::path::Path;
use sysid_core::{Dataset, Source};

/// The lower-case extension of `path`, for choosing a format.
fn extension(path: &Path) -> String {
    path.extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default()
}

/// Reads a data set, choosing the format by extension: spreadsheets (.xlsx, also .xlsm,
/// .xlsb, .xls, .ods), MATLAB level-5 .mat, and delimited text for anything else.
pub fn read_dataset(path: &Path, opts: &ReadOptions) -> Result<Loaded, IoError> {
    let spreadsheet = matches!(
        extension(path).as_str(),
        "xlsx" | "xlsm" | "xlsb" | "xls" | "ods"
    );
    if !spreadsheet {
        no_sheet(path, opts)?;
    }
    // Hashed as it is read, so that a model's provenance names the content it was trained on
    // without reading the file after training.
    let read = || std::fs::read(path).map_err(|e| IoError::open(path, e));
    let (mut loaded, sha256) = if spreadsheet {
        let bytes = read()?;
        (
            read_spreadsheet_from(&bytes, path, opts)?,
            sha256_hex(&bytes),
        )
    } else if extension(path) == "mat" {
        let bytes = read()?;
        (read_mat_from(&bytes, path, opts)?, sha256_hex(&bytes))
    } else {
        let file = std::fs::File::open(path).map_err(|e| IoError::open(path, e))?;
        let mut hashing = Hashing::new(file);
        (
            read_delimited_from(&mut hashing, path, opts)?,
            hashing.hex(),
        )
    };
    loaded.dataset = loaded.dataset.with_source(Source {
        file: path.display().to_string(),
        sha256,
        range: None,
    });
    Ok(loaded)
}

/// Reads the bytes of a data file as [`read_dataset`] reads the file `file` (the format by
/// its extension), for a file not yet on disk such as an upload. The data set has no
/// [`Source`].
pub fn read_dataset_from(bytes: &[u8], file: &Path, opts: &ReadOptions) -> Result<Loaded, IoError> {
    match extension(file).as_str() {
        "xlsx" | "xlsm" | "xlsb" | "xls" | "ods" => read_spreadsheet_from(bytes, file, opts),
        "mat" => read_mat_from(bytes, file, opts),
        _ => read_delimited_from(bytes, file, opts),
    }
}

/// Reads delimited text as [`read_dataset`] reads a file that is not a spreadsheet or .mat:
/// comma, semicolon, tab or whitespace separated, `#` and `%` lines are comments. `file`
/// names the source in errors and names the data set, which has no [`Source`] (the caller
/// knows where the text came from).
pub fn read_delimited_from(
    reader: impl Read,
    file: &Path,
    opts: &ReadOptions,
) -> Result<Loaded, IoError> {
    no_sheet(file, opts)?;
    delimited::read_grid(reader, file)?.into_loaded(opts)
}

/// Reads the bytes of a spreadsheet as [`read_dataset`] reads a spreadsheet file: the format
/// by the extension of `file`, else detected; the sheet [`ReadOptions::sheet`], else the
/// first. `file` names the source in errors and names the data set, which has no
/// [`Source`].
pub fn read_spreadsheet_from(
    bytes: &[u8],
    file: &Path,
    opts: &ReadOptions,
) -> Result<Loaded, IoError> {
    excel::read_grid(bytes, file, opts.sheet.as_deref())?.into_loaded(opts)
}

/// Reads the bytes of a MATLAB level-5 .mat file as [`read_dataset`] reads a .mat file:
/// variables play the part of columns. `file` names the source in errors and names the data
/// set, which has no [`Source`].
pub fn read_mat_from(bytes: &[u8], file: &Path, opts: &ReadOptions) -> Result<Loaded, IoError> {
    no_sheet(file, opts)?;
    mat::read(bytes, file, opts)
}

/// Refuses [`ReadOptions::sheet`] for a source that is not a spreadsheet.
fn no_sheet(file: &Path, opts: &ReadOptions) -> Result<(), IoError> {
    match opts.sheet {
        Some(_) => Err(IoError::NotApplicable {
            file: file.to_path_buf(),
            option: "sheet",
            reason: "the file is not a spreadsheet (.xlsx, .xlsm, .xlsb, .xls, .ods)",
        }),
        None => Ok(()),
    }
}

/// Refuses a path [`write_table`] would not write: any extension but .xlsx and the
/// delimited-text ones (.csv, .txt, .dat, or none). Callers check it before their work.
pub fn check_table_path(path: &Path) -> Result<(), IoError> {
    match extension(path).as_str() {
        "xlsx" | "csv" | "txt" | "dat" | "" => Ok(()),
        other => Err(IoError::UnknownTableFormat {
            file: path.to_path_buf(),
            extension: other.to_string(),
        }),
    }
}

/// Writes named columns of equal length with a header row: .xlsx by extension, else CSV
/// (see [`check_table_path`]).
pub fn write_table(path: &Path, columns: &[(&str, &[f64])]) -> Result<(), IoError> {
    check_table_path(path)?;
    if let Some((first, data)) = columns.first() {
        if let Some((name, c)) = columns.iter().find(|(_, c)| c.len() != data.len()) {
            return Err(IoError::UnequalColumns {
                file: path.to_path_buf(),
                column: name.to_string(),
                len: c.len(),
                first: first.to_string(),
                first_len: data.len(),
            });
        }
    }
    if extension(path) == "xlsx" {
        let bytes = excel::xlsx_bytes(path, columns)?;
        atomic_write(path, |w| w.write_all(&bytes))
    } else {
        atomic_write(path, |w| delimited::write_csv(w, columns))
    }
}

/// Writes a data set as a table: `t` in seconds, then the inputs, then the outputs, headed
/// `name [unit]` where a unit is known, so that [`read_dataset`] reads names, units and rate
/// back (channels named `u*`/`y*` are found without being selected).
pub fn write_dataset(path: &Path, ds: &Dataset) -> Result<(), IoError> {
    let t: Vec<f64> = (0..ds.len()).map(|i| i as f64 / ds.fs()).collect();
    let channels: Vec<_> = ds.inputs().iter().chain(ds.outputs()).collect();
    let headers: Vec<String> = channels
        .iter()
        .map(|c| match c.unit.as_str() {
            "" => c.name.clone(),
            unit => format!("{} [{unit}]", c.name),
        })
        .collect();
    let mut columns: Vec<(&str, &[f64])> = vec![("t", &t)];
    columns.extend(
        headers
            .iter()
            .zip(&channels)
            .map(|(h, c)| (h.as_str(), &c.data[..])),
    );
    write_table(path, &columns)
}
