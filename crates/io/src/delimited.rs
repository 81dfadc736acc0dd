//! Delimited text: comma, semicolon, tab or whitespace separated, as lab tools and
//! spreadsheets export it, read leniently; CSV written so that floats read back bit for bit.

use crate::error::{IoError, RowKind};
use crate::table::{Cell, Grid};
use std::io::{BufRead, BufReader, Read, Write};
use std::path::Path;

/// How fields are separated on a line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Sep {
    Char(char),
    Whitespace,
}

/// Lines sampled to detect the separator.
const SAMPLE_LINES: usize = 20;

/// Reads the non-empty, non-comment lines of delimited text as a grid, streaming: only the
/// cells are kept, not the text. Lines starting with `#` or `%` (MATLAB) are comments; a
/// UTF-8 BOM and CRLF line ends are tolerated. `path` names the source in errors.
pub(crate) fn read_grid(reader: impl Read, path: &Path) -> Result<Grid, IoError> {
    let mut reader = BufReader::new(reader);
    let mut bytes = Vec::new();
    let mut number = 0;
    // The next data line with its number, or None at the end of the file.
    let mut next_line = || -> Result<Option<(usize, String)>, IoError> {
        loop {
            bytes.clear();
            if reader
                .read_until(b'\n', &mut bytes)
                .map_err(|e| IoError::open(path, e))?
                == 0
            {
                return Ok(None);
            }
            number += 1;
            // Invalid UTF-8 becomes U+FFFD and is then reported as a non-numeric cell.
            let text = String::from_utf8_lossy(&bytes);
            let text = if number == 1 {
                text.strip_prefix('\u{feff}').unwrap_or(&text)
            } else {
                &text
            };
            let line = text.trim_end_matches(['\n', '\r']);
            let trimmed = line.trim();
            if !(trimmed.is_empty() || trimmed.starts_with('#') || trimmed.starts_with('%')) {
                return Ok(Some((number, line.to_string())));
            }
        }
    };
    let mut sample = Vec::with_capacity(SAMPLE_LINES);
    while sample.len() < SAMPLE_LINES {
        match next_line()? {
            Some(line) => sample.push(line),
            None => break,
        }
    }
    let sep = detect(&sample.iter().map(|(_, l)| l.as_str()).collect::<Vec<_>>());
    let mut grid = Grid::new(path.to_path_buf(), RowKind::Line, sep != Sep::Char(','));
    let mut push = |(n, l): (usize, String)| {
        grid.push_row(n, split(&l, sep).into_iter().map(Cell::Text));
    };
    sample.into_iter().for_each(&mut push);
    while let Some(line) = next_line()? {
        push(line);
    }
    Ok(grid)
}

/// The separator that splits every sampled line into the same number (> 1) of fields,
/// preferring tab, then semicolon (so `1,5;2,5` is decimal commas), then comma; else the one
/// found on the first line, so a ragged line is reported rather than misread; else whitespace.
fn detect(lines: &[&str]) -> Sep {
    const CANDIDATES: [char; 3] = ['\t', ';', ','];
    let fields = |c: char| lines.iter().map(move |l| split(l, Sep::Char(c)).len());
    for c in CANDIDATES {
        let mut counts = fields(c);
        if let Some(first) = counts.next() {
            if first > 1 && counts.all(|n| n == first) {
                return Sep::Char(c);
            }
        }
    }
    CANDIDATES
        .into_iter()
        .find(|&c| fields(c).next().is_some_and(|n| n > 1))
        .map_or(Sep::Whitespace, Sep::Char)
}

/// Splits a line into trimmed fields; with a separator character, double quotes protect
/// separators inside a field and `""` stands for a quote, as in CSV.
fn split(line: &str, sep: Sep) -> Vec<String> {
    let Sep::Char(sep) = sep else {
        return line.split_whitespace().map(str::to_string).collect();
    };
    let mut fields = Vec::new();
    let mut field = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '"' if quoted && chars.peek() == Some(&'"') => {
                field.push('"');
                chars.next();
            }
            '"' => quoted = !quoted,
            c if c == sep && !quoted => fields.push(std::mem::take(&mut field).trim().into()),
            c => field.push(c),
        }
    }
    fields.push(field.trim().into());
    fields
}

/// Writes a header row and the columns as CSV; floats use the shortest text that parses back
/// to the same bits.
pub(crate) fn write_csv(w: &mut dyn Write, columns: &[(&str, &[f64])]) -> std::io::Result<()> {
    let mut out = csv::Writer::from_writer(w);
    out.write_record(columns.iter().map(|(name, _)| *name))?;
    let rows = columns.first().map_or(0, |(_, c)| c.len());
    for i in 0..rows {
        out.write_record(columns.iter().map(|(_, c)| format_f64(c[i])))?;
    }
    out.flush()
}

/// Shortest round-trip text of `v`, with an exponent for very large or small magnitudes
/// (Rust's `Debug`), and without the `.0` of whole numbers.
fn format_f64(v: f64) -> String {
    let s = format!("{v:?}");
    match s.strip_suffix(".0") {
        Some(whole) => whole.to_string(),
        None => s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detects_separators() {
        assert_eq!(detect(&["1,2", "3,4"]), Sep::Char(','));
        assert_eq!(detect(&["1;2", "3;4"]), Sep::Char(';'));
        assert_eq!(detect(&["1,5;2,5", "3,25;4"]), Sep::Char(';'));
        assert_eq!(detect(&["1\t2", "3\t4"]), Sep::Char('\t'));
        assert_eq!(detect(&["1  2", " 3 4"]), Sep::Whitespace);
        assert_eq!(detect(&["1,2", "3,4,5"]), Sep::Char(','));
    }

    #[test]
    fn splits_quoted_fields() {
        assert_eq!(
            split(r#""a, b" , "say ""hi""",3"#, Sep::Char(',')),
            ["a, b", r#"say "hi""#, "3"]
        );
        assert_eq!(split("  1 \t 2  ", Sep::Whitespace), ["1", "2"]);
    }

    #[test]
    fn formats_floats_shortest() {
        assert_eq!(format_f64(1.0), "1");
        assert_eq!(format_f64(-0.0), "-0");
        assert_eq!(format_f64(0.1), "0.1");
        assert_eq!(format_f64(1e-300), "1e-300");
        for v in [0.1 + 0.2, 1e300, f64::MIN_POSITIVE, 5e-324, -2.5e16] {
            assert_eq!(format_f64(v).parse::<f64>().unwrap().to_bits(), v.to_bits());
        }
    }
}
