//! A grid of cells read from text or a spreadsheet, turned into a data set. Cells are kept
//! as numbers, with the text of any cell that is not a finite number beside them, so that
//! notes or labels in ignored columns do no harm and a million-row file costs 8 bytes a cell.

use crate::error::{IoError, Place, RowKind};
use crate::select::{channel, choose, finish, Heading, Loaded, Picked, ReadOptions, TimeData};
use std::collections::HashMap;
use std::path::PathBuf;

/// One cell as the source gives it.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Cell {
    /// A number as a spreadsheet stores it.
    Num(f64),
    /// Text, read as a number where it parses as one.
    Text(String),
}

/// The non-empty rows of a source, each with its line (or row) number counted from 1.
pub(crate) struct Grid {
    /// The source, for messages.
    pub file: PathBuf,
    /// Whether rows are lines (text) or rows (sheets), for messages.
    pub kind: RowKind,
    /// Read `1,5` as 1.5: set when the separator is not a comma.
    decimal_comma: bool,
    /// Line (or row) number of each row.
    lines: Vec<usize>,
    /// Where each row starts in `values`; it ends where the next starts.
    starts: Vec<usize>,
    /// Every cell as a number; NaN where the cell is not a finite number.
    values: Vec<f64>,
    /// The text of every cell that is not a finite number, by its index in `values`.
    texts: HashMap<usize, String>,
}

impl Grid {
    /// An empty grid; `decimal_comma` reads `1,5` as 1.5.
    pub fn new(file: PathBuf, kind: RowKind, decimal_comma: bool) -> Self {
        Grid {
            file,
            kind,
            decimal_comma,
            lines: Vec::new(),
            starts: Vec::new(),
            values: Vec::new(),
            texts: HashMap::new(),
        }
    }

    /// Appends a row numbered `line`; text that is not a finite number is kept for messages.
    pub fn push_row(&mut self, line: usize, cells: impl IntoIterator<Item = Cell>) {
        self.lines.push(line);
        self.starts.push(self.values.len());
        for cell in cells {
            let (value, text) = match cell {
                Cell::Num(v) => (v, None),
                Cell::Text(s) => match self.parse(&s) {
                    Some(v) => (v, (!v.is_finite()).then_some(s)),
                    None => (f64::NAN, Some(s)),
                },
            };
            if !value.is_finite() {
                let text = text.unwrap_or_else(|| value.to_string());
                self.texts.insert(self.values.len(), text);
            }
            self.values.push(value);
        }
    }

    fn n_rows(&self) -> usize {
        self.lines.len()
    }

    /// The cells of row `r` as indices into `values`.
    fn row(&self, r: usize) -> std::ops::Range<usize> {
        let end = self.starts.get(r + 1).copied().unwrap_or(self.values.len());
        self.starts[r]..end
    }

    /// The text of cell `i` as the source gave it (for a number, its shortest form).
    fn text(&self, i: usize) -> String {
        self.texts
            .get(&i)
            .cloned()
            .unwrap_or_else(|| self.values[i].to_string())
    }

    /// Detects a header, checks the shape and reads the chosen columns.
    pub fn into_loaded(self, opts: &ReadOptions) -> Result<Loaded, IoError> {
        let file = &self.file;
        if self.n_rows() == 0 {
            return Err(IoError::Empty { file: file.clone() });
        }
        let has_header = self
            .row(0)
            .any(|i| self.texts.get(&i).is_some_and(|t| self.parse(t).is_none()));
        let headings: Option<Vec<Heading>> =
            has_header.then(|| self.row(0).map(|i| Heading::parse(&self.text(i))).collect());
        let data = usize::from(has_header)..self.n_rows();
        if data.is_empty() {
            return Err(IoError::Empty { file: file.clone() });
        }
        let width = headings
            .as_ref()
            .map_or(self.row(data.start).len(), Vec::len);
        for r in data.clone() {
            let found = self.row(r).len();
            if found != width {
                return Err(IoError::Ragged {
                    file: file.clone(),
                    place: self.place(self.lines[r], None, None),
                    expected: width,
                    found,
                });
            }
        }

        let h = headings.as_deref();
        let chosen = choose(file, h, width, opts)?;
        let column = |j: usize| self.column(data.clone(), h, j);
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
            lines: self.lines[data].to_vec(),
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

    /// Column `j` of the rows `data` as finite numbers; the first bad cell is reported with
    /// its place.
    fn column(
        &self,
        data: std::ops::Range<usize>,
        h: Option<&[Heading]>,
        j: usize,
    ) -> Result<Vec<f64>, IoError> {
        data.map(|r| {
            let i = self.starts[r] + j;
            let v = self.values[i];
            if v.is_finite() {
                return Ok(v);
            }
            let text = self.text(i);
            let place = self.place(self.lines[r], Some(j), h);
            let file = self.file.clone();
            Err(match self.parse(&text) {
                Some(_) => IoError::NotFinite { file, place, text },
                None => IoError::NotNumeric { file, place, text },
            })
        })
        .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_numbers_compact_and_the_text_of_everything_else() {
        let mut g = Grid::new("f.csv".into(), RowKind::Line, true);
        g.push_row(3, ["1,5", "note", "NaN", "2"].map(|s| Cell::Text(s.into())));
        g.push_row(4, [Cell::Num(f64::INFINITY), Cell::Num(7.0)]);
        assert_eq!(g.n_rows(), 2);
        assert_eq!(g.row(0), 0..4);
        assert_eq!(g.row(1), 4..6);
        assert_eq!(g.values[0], 1.5);
        assert_eq!(g.values[3], 2.0);
        // Only the cells that are not finite numbers keep their text.
        assert_eq!(g.texts.len(), 3);
        assert_eq!(g.text(1), "note");
        assert_eq!(g.text(2), "NaN");
        assert_eq!(g.text(4), "inf");
        assert_eq!(g.text(5), "7");
        assert!(matches!(
            g.column(0..1, None, 1),
            Err(IoError::NotNumeric { .. })
        ));
        assert!(matches!(
            g.column(0..1, None, 2),
            Err(IoError::NotFinite { .. })
        ));
        assert!(matches!(
            g.column(1..2, None, 0),
            Err(IoError::NotFinite { .. })
        ));
        assert_eq!(g.column(0..1, None, 3).unwrap(), [2.0]);
    }
}
