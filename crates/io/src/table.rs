//! A grid of cells read from text or a spreadsheet, turned into a data set. Cells stay text
//! until a column is used, so that notes or labels in ignored columns do no harm.

use crate::error::{IoError, Place, RowKind};
use crate::select::{channel, choose, finish, Heading, Loaded, Picked, ReadOptions, TimeData};
use std::path::PathBuf;

/// One cell as the source gave it.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Cell {
    Num(f64),
    Text(String),
}

/// The non-empty rows of a source, each with its line (or row) number counted from 1.
pub(crate) struct Grid {
    pub file: PathBuf,
    pub kind: RowKind,
    pub rows: Vec<(usize, Vec<Cell>)>,
    /// Read `1,5` as 1.5: set when the separator is not a comma.
    pub decimal_comma: bool,
}

impl Grid {
    /// Detects a header, checks the shape and reads the chosen columns.
    pub fn into_loaded(self, opts: &ReadOptions) -> Result<Loaded, IoError> {
        let file = &self.file;
        let Some((_, first)) = self.rows.first() else {
            return Err(IoError::Empty { file: file.clone() });
        };
        let has_header = first
            .iter()
            .any(|c| matches!(c, Cell::Text(s) if self.parse(s).is_none()));
        let headings: Option<Vec<Heading>> = has_header.then(|| {
            first
                .iter()
                .map(|c| match c {
                    Cell::Text(s) => Heading::parse(s),
                    Cell::Num(v) => Heading::parse(&v.to_string()),
                })
                .collect()
        });
        let data = &self.rows[usize::from(has_header)..];
        if data.is_empty() {
            return Err(IoError::Empty { file: file.clone() });
        }
        let width = headings.as_ref().map_or(data[0].1.len(), Vec::len);
        for (line, cells) in data {
            if cells.len() != width {
                return Err(IoError::Ragged {
                    file: file.clone(),
                    place: self.place(*line, None, None),
                    expected: width,
                    found: cells.len(),
                });
            }
        }

        let h = headings.as_deref();
        let chosen = choose(file, h, width, opts)?;
        let column = |j: usize| self.column(data, h, j);
        let time = match chosen.time {
            Some(j) => Some(TimeData {
                values: column(j)?,
                column: Some(j + 1),
                header: h.map(|h| h[j].raw.clone()),
            }),
            None => None,
        };
        let channels = |cols: &[usize], role: char| {
            cols.iter()
                .enumerate()
                .map(|(k, &j)| Ok(channel(h, j, role, k, cols.len(), column(j)?)))
                .collect::<Result<Vec<_>, IoError>>()
        };
        let inputs = channels(&chosen.inputs, 'u')?;
        let outputs = channels(&chosen.outputs, 'y')?;
        let picked = Picked {
            kind: self.kind,
            lines: data.iter().map(|(line, _)| *line).collect(),
            time,
            inputs,
            outputs,
            notes: chosen.notes,
        };
        finish(file, picked, opts)
    }

    fn parse(&self, text: &str) -> Option<f64> {
        let t = text.trim();
        if self.decimal_comma && t.contains(',') {
            t.replace(',', ".").parse().ok()
        } else {
            t.parse().ok()
        }
    }

    fn place(&self, row: usize, column: Option<usize>, h: Option<&[Heading]>) -> Place {
        Place {
            kind: self.kind,
            row,
            column: column.map(|j| j + 1),
            header: column.and_then(|j| h.map(|h| h[j].raw.clone())),
        }
    }

    /// Column `j` as finite numbers; the first bad cell is reported with its place.
    fn column(
        &self,
        data: &[(usize, Vec<Cell>)],
        h: Option<&[Heading]>,
        j: usize,
    ) -> Result<Vec<f64>, IoError> {
        data.iter()
            .map(|(line, cells)| {
                let (value, text) = match &cells[j] {
                    Cell::Num(v) => (Some(*v), v.to_string()),
                    Cell::Text(s) => (self.parse(s), s.clone()),
                };
                let place = || self.place(*line, Some(j), h);
                match value {
                    Some(v) if v.is_finite() => Ok(v),
                    Some(_) => Err(IoError::NotFinite {
                        file: self.file.clone(),
                        place: place(),
                        text,
                    }),
                    None => Err(IoError::NotNumeric {
                        file: self.file.clone(),
                        place: place(),
                        text,
                    }),
                }
            })
            .collect()
    }
}
