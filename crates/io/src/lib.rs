//! File formats of gimbal-sysid: measured data from delimited text, Excel and MATLAB files
//! into a [`Dataset`], and tables written back atomically with floats that round-trip exactly.
//!
//! Errors name the file and, where a cell is at fault, its line and column counted from 1.
//! No input makes these functions panic.

#![deny(missing_docs)]

mod atomic;
mod delimited;
mod error;
mod excel;
mod mat;
mod model_file;
mod plant_file;
mod select;
mod table;
mod units;

pub use atomic::{atomic_write, sha256_file};
pub use error::{IoError, Place, RowKind};
pub use model_file::{ModelFile, FORMAT, FORMAT_VERSION};
pub use plant_file::{parse_plant, plant_toml, read_plant_file, shown, Key, Kind, Shown, KEYS};
pub use select::{ColumnSel, FsSource, Loaded, ReadOptions, ASSUMED_FS};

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
    if opts.sheet.is_some() && !spreadsheet {
        return Err(IoError::NotApplicable {
            file: path.to_path_buf(),
            option: "sheet",
            reason: "the file is not a spreadsheet (.xlsx, .xlsm, .xlsb, .xls, .ods)",
        });
    }
    // Hashed as it is read (a spreadsheet's reader opens the file itself, so it alone is
    // read a second time for its hash), so that a model's provenance names the content it
    // was trained on without reading the file after training.
    let (mut loaded, sha256) = if spreadsheet {
        let loaded = excel::read_grid(path, opts.sheet.as_deref())?.into_loaded(opts)?;
        (loaded, sha256_file(path)?)
    } else if extension(path) == "mat" {
        mat::read(path, opts)?
    } else {
        let (grid, sha256) = delimited::read_grid(path)?;
        (grid.into_loaded(opts)?, sha256)
    };
    loaded.dataset = loaded.dataset.with_source(Source {
        file: path.display().to_string(),
        sha256,
        range: None,
    });
    Ok(loaded)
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
