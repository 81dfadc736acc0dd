//! Excel workbooks: read with calamine (any format it knows), written as .xlsx with
//! rust_xlsxwriter, which stores floats as shortest round-trip text.

use crate::error::{IoError, RowKind};
use crate::extension;
use crate::table::{Cell, Grid};
use calamine::{open_workbook_auto_from_rs, open_workbook_from_rs, Data, Reader, Sheets};
use rust_xlsxwriter::Workbook;
use std::io::{Cursor, Read, Seek};
use std::path::Path;

/// Reads sheet `sheet` (default: the first) of the workbook in `bytes` as a grid; the format
/// is chosen by the extension of `path` (which names the file in errors), else detected. Row
/// numbers are the sheet's; column numbers count from the first used column, so a table may
/// sit anywhere on the sheet.
pub(crate) fn read_grid(bytes: &[u8], path: &Path, sheet: Option<&str>) -> Result<Grid, IoError> {
    let excel = |reason: String| IoError::Excel {
        file: path.to_path_buf(),
        reason,
    };
    // A parser of a zip of XML meets hostile input; a panic in it must not end the program.
    let range = std::panic::catch_unwind(|| {
        let mut book = open(Cursor::new(bytes), &extension(path)).map_err(|e| e.to_string())?;
        let names = book.sheet_names();
        let name = match sheet {
            Some(s) if names.iter().any(|n| n == s) => s.to_string(),
            Some(s) => {
                return Err(format!(
                    "no sheet named `{s}`; sheets: {}",
                    names.join(", ")
                ))
            }
            None => names.first().ok_or("the workbook has no sheets")?.clone(),
        };
        book.worksheet_range(&name).map_err(|e| e.to_string())
    })
    .map_err(|_| excel("the file is corrupt (the reader failed)".into()))?
    .map_err(excel)?;

    let first_row = range.start().map_or(0, |(r, _)| r as usize);
    let mut grid = Grid::new(path.to_path_buf(), RowKind::Row, false);
    for (i, row) in range.rows().enumerate() {
        let mut cells: Vec<Cell> = row.iter().map(cell).collect();
        while cells.last() == Some(&Cell::Text(String::new())) {
            cells.pop();
        }
        let comment = matches!(cells.first(), Some(Cell::Text(s)) if s.starts_with(['#', '%']));
        if !cells.is_empty() && !comment {
            grid.push_row(first_row + i + 1, cells);
        }
    }
    Ok(grid)
}

/// Opens a workbook of the format that `ext` names, as calamine's `open_workbook_auto` does
/// for a path: by extension, else the first format that reads it.
fn open<RS: Read + Seek + Clone>(data: RS, ext: &str) -> Result<Sheets<RS>, calamine::Error> {
    use calamine::Error;
    Ok(match ext {
        "xls" | "xla" => Sheets::Xls(open_workbook_from_rs(data).map_err(Error::Xls)?),
        "xlsx" | "xlsm" | "xlam" => Sheets::Xlsx(open_workbook_from_rs(data).map_err(Error::Xlsx)?),
        "xlsb" => Sheets::Xlsb(open_workbook_from_rs(data).map_err(Error::Xlsb)?),
        "ods" => Sheets::Ods(open_workbook_from_rs(data).map_err(Error::Ods)?),
        _ => open_workbook_auto_from_rs(data)?,
    })
}

fn cell(data: &Data) -> Cell {
    match data {
        Data::Int(i) => Cell::Num(*i as f64),
        Data::Float(f) => Cell::Num(*f),
        // Excel stores times as day numbers; a time column in seconds is plain numbers.
        Data::DateTime(d) => Cell::Num(d.as_f64()),
        Data::String(s) | Data::DateTimeIso(s) | Data::DurationIso(s) => Cell::Text(s.clone()),
        Data::Bool(b) => Cell::Text(b.to_string()),
        Data::Error(e) => Cell::Text(e.to_string()),
        Data::Empty => Cell::Text(String::new()),
    }
}

/// The sheet limits of Excel: rows (with the header) and columns.
const MAX_ROWS: usize = 1_048_576;
const MAX_COLUMNS: usize = 16_384;

/// An .xlsx file holding one sheet: a header row, then the columns.
pub(crate) fn xlsx_bytes(path: &Path, columns: &[(&str, &[f64])]) -> Result<Vec<u8>, IoError> {
    let excel = |reason: String| IoError::Excel {
        file: path.to_path_buf(),
        reason,
    };
    let rows = columns.first().map_or(0, |(_, c)| c.len());
    if rows >= MAX_ROWS || columns.len() > MAX_COLUMNS {
        return Err(excel(format!(
            "{rows} rows by {} columns do not fit on a sheet ({} rows by {MAX_COLUMNS} columns)",
            columns.len(),
            MAX_ROWS - 1
        )));
    }
    let mut book = Workbook::new();
    let sheet = book.add_worksheet();
    for (j, (name, data)) in columns.iter().enumerate() {
        // The casts are lossless: the sizes were checked against the sheet limits above.
        let col = j as u16;
        sheet
            .write_string(0, col, *name)
            .map_err(|e| excel(e.to_string()))?;
        for (i, v) in data.iter().enumerate() {
            sheet
                .write_number(i as u32 + 1, col, *v)
                .map_err(|e| excel(e.to_string()))?;
        }
    }
    book.save_to_buffer().map_err(|e| excel(e.to_string()))
}
