//! What to read from a table: column choice, time column and sample rate, shared by every
//! format so that text, Excel and MATLAB files follow the same rules.

use crate::error::{IoError, Place, RowKind};
use std::fmt;
use std::path::Path;
use sysid_core::{Channel, CoreError, Dataset};

/// The sample rate of the thesis's measurements, assumed when a file does not say.
pub const ASSUMED_FS: f64 = 2500.0;

/// A column (or a MATLAB variable) chosen by header name or by number counted from 1, as a
/// spreadsheet counts.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ColumnSel {
    /// By header (or MATLAB variable) name, or the whole heading; exact first, then ignoring
    /// ASCII case.
    Name(String),
    /// By position, counted from 1.
    Number(usize),
}

impl ColumnSel {
    /// All digits is a number, anything else a name, so `--inputs 1` and `--inputs u` both work.
    pub fn parse(text: &str) -> Self {
        let t = text.trim();
        if !t.is_empty() && t.bytes().all(|b| b.is_ascii_digit()) {
            // A number too big for usize is out of range anyway.
            ColumnSel::Number(t.parse().unwrap_or(usize::MAX))
        } else {
            ColumnSel::Name(t.to_string())
        }
    }
}

impl fmt::Display for ColumnSel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ColumnSel::Name(n) => write!(f, "`{n}`"),
            ColumnSel::Number(n) => write!(f, "column {n}"),
        }
    }
}

/// How to read a file; the default reads the thesis's layout.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReadOptions {
    /// Input columns; empty picks them by name (`u`, `u1`, ...) or takes the first column.
    pub inputs: Vec<ColumnSel>,
    /// Output columns; empty picks them by name (`y`, `y1`, ...) or takes the next column.
    pub outputs: Vec<ColumnSel>,
    /// Time column; `None` looks for a header named `t` or `time`.
    pub time: Option<ColumnSel>,
    /// Sample rate in Hz; checked against the time column when both exist.
    pub fs: Option<f64>,
    /// Excel sheet; `None` reads the first.
    pub sheet: Option<String>,
}

/// Where the sample rate of a [`Loaded`] data set came from, so callers can warn about guesses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FsSource {
    /// Computed from the time column's median step.
    TimeColumn,
    /// Given by the caller ([`ReadOptions::fs`]).
    Given,
    /// Neither: [`ASSUMED_FS`] was taken.
    Assumed,
}

/// A data set read from a file, with what was inferred along the way.
#[derive(Debug, Clone, PartialEq)]
pub struct Loaded {
    /// The data set, named after the file stem.
    pub dataset: Dataset,
    /// Where its sample rate came from.
    pub fs_source: FsSource,
    /// Choices made without being asked (default columns, assumed rate), for the user to see.
    pub notes: Vec<String>,
}

/// A column heading split into name and unit: `u [V]` and `u (V)` give `u` and `V`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Heading {
    /// The heading as written.
    pub raw: String,
    /// The name, without the unit.
    pub name: String,
    /// The unit, empty when none is given.
    pub unit: String,
}

impl Heading {
    /// Splits a trailing `[unit]` or `(unit)` off the name; without one the whole heading is
    /// the name.
    pub fn parse(raw: &str) -> Self {
        let raw = raw.trim();
        for (open, close) in [('[', ']'), ('(', ')')] {
            if let Some(body) = raw.strip_suffix(close) {
                if let Some(at) = body.rfind(open) {
                    let name = body[..at].trim();
                    if !name.is_empty() {
                        return Heading {
                            raw: raw.into(),
                            name: name.into(),
                            unit: body[at + 1..].trim().into(),
                        };
                    }
                }
            }
        }
        Heading {
            raw: raw.into(),
            name: raw.into(),
            unit: String::new(),
        }
    }

    fn is_time(&self) -> bool {
        let n = self.name.to_ascii_lowercase();
        matches!(n.as_str(), "t" | "time" | "t_s" | "time_s")
    }

    fn is_input(&self) -> bool {
        self.name.starts_with(['u', 'U'])
    }

    fn is_output(&self) -> bool {
        let n = self.name.to_ascii_lowercase();
        n.starts_with('y') && !n.starts_with("y_true") && !n.starts_with("ytrue")
    }
}

/// Column indices (0-based) picked from a table.
#[derive(Debug)]
pub(crate) struct Chosen {
    /// The time column, when there is one.
    pub time: Option<usize>,
    /// The input columns.
    pub inputs: Vec<usize>,
    /// The output columns.
    pub outputs: Vec<usize>,
    /// Columns chosen by default, for the user to see.
    pub notes: Vec<String>,
}

/// Resolves the selections of `opts` against the `count` columns of a table, named by
/// `headings` when it has a header row.
pub(crate) fn choose(
    file: &Path,
    headings: Option<&[Heading]>,
    count: usize,
    opts: &ReadOptions,
) -> Result<Chosen, IoError> {
    let clash = |reason: String| IoError::ColumnClash {
        file: file.to_path_buf(),
        reason,
    };
    if let Some(h) = headings {
        for (j, b) in h.iter().enumerate() {
            let same = |a: &Heading| !b.name.is_empty() && a.name == b.name;
            if let Some(i) = h[..j].iter().position(same) {
                return Err(clash(format!(
                    "columns {} and {} are both named `{}`; rename one",
                    i + 1,
                    j + 1,
                    b.name
                )));
            }
        }
    }
    let resolve = |sel: &ColumnSel| resolve(file, headings, count, sel);
    let time = match &opts.time {
        Some(sel) => Some(resolve(sel)?),
        None => headings.and_then(|h| h.iter().position(Heading::is_time)),
    };
    let explicit_in = opts
        .inputs
        .iter()
        .map(resolve)
        .collect::<Result<Vec<_>, _>>()?;
    let explicit_out = opts
        .outputs
        .iter()
        .map(resolve)
        .collect::<Result<Vec<_>, _>>()?;
    let mut taken: Vec<usize> = time.into_iter().chain(explicit_in.clone()).collect();
    taken.extend(&explicit_out);
    let data_columns = count - usize::from(time.is_some());
    let mut notes = Vec::new();

    let mut pick = |explicit: Vec<usize>,
                    by_name: fn(&Heading) -> bool,
                    taken: &mut Vec<usize>,
                    role: &str|
     -> Result<Vec<usize>, IoError> {
        if !explicit.is_empty() {
            return Ok(explicit);
        }
        let named: Vec<usize> = headings
            .map(|h| (0..count).filter(|i| !taken.contains(i) && by_name(&h[*i])))
            .into_iter()
            .flatten()
            .collect();
        let picked = if named.is_empty() {
            let first = (0..count).find(|i| !taken.contains(i));
            vec![first.ok_or(IoError::TooFewColumns {
                file: file.to_path_buf(),
                found: data_columns,
            })?]
        } else {
            named
        };
        let list: Vec<String> = picked.iter().map(|&i| describe(headings, i)).collect();
        notes.push(format!("{role}: {} (chosen by default)", list.join(", ")));
        taken.extend(&picked);
        Ok(picked)
    };
    let inputs = pick(explicit_in, Heading::is_input, &mut taken, "inputs")?;
    let outputs = pick(explicit_out, Heading::is_output, &mut taken, "outputs")?;
    Ok(Chosen {
        time,
        inputs,
        outputs,
        notes,
    })
}

fn resolve(
    file: &Path,
    headings: Option<&[Heading]>,
    count: usize,
    sel: &ColumnSel,
) -> Result<usize, IoError> {
    match sel {
        ColumnSel::Number(n) if (1..=count).contains(n) => Ok(n - 1),
        ColumnSel::Number(n) => Err(IoError::ColumnOutOfRange {
            file: file.to_path_buf(),
            number: *n,
            count,
        }),
        ColumnSel::Name(name) => {
            let h = headings.unwrap_or_default();
            h.iter()
                .position(|h| h.name == *name || h.raw == *name)
                .or_else(|| h.iter().position(|h| h.name.eq_ignore_ascii_case(name)))
                .ok_or_else(|| IoError::UnknownColumn {
                    file: file.to_path_buf(),
                    name: name.clone(),
                    available: h.iter().map(|h| h.raw.clone()).collect(),
                })
        }
    }
}

fn describe(headings: Option<&[Heading]>, i: usize) -> String {
    match headings {
        Some(h) => format!("`{}` (column {})", h[i].raw, i + 1),
        None => format!("column {}", i + 1),
    }
}

/// Name and unit of column `i` as a channel: its heading, else `u`/`y` numbered when several.
pub(crate) fn channel(
    headings: Option<&[Heading]>,
    i: usize,
    role: char,
    k: usize,
    of: usize,
    data: Vec<f64>,
) -> Channel {
    match headings {
        Some(h) => Channel::new(h[i].name.clone(), h[i].unit.clone(), data),
        None if of == 1 => Channel::new(role.to_string(), "", data),
        None => Channel::new(format!("{role}{}", k + 1), "", data),
    }
}

/// The time samples of a table and where they came from, for messages.
pub(crate) struct TimeData {
    /// The time stamps, in seconds.
    pub values: Vec<f64>,
    /// The column (counted from 1) they came from, when a table's.
    pub column: Option<usize>,
    /// Their header or variable name, when known.
    pub header: Option<String>,
}

/// The columns read from a file, ready to become a [`Dataset`].
pub(crate) struct Picked {
    /// What a row is called in messages.
    pub kind: RowKind,
    /// The line (or row, or element) number of each sample, for messages.
    pub lines: Vec<usize>,
    /// The time stamps, when a time column was read.
    pub time: Option<TimeData>,
    /// The input channels.
    pub inputs: Vec<Channel>,
    /// The output channels.
    pub outputs: Vec<Channel>,
    /// Choices made by default, for the user to see.
    pub notes: Vec<String>,
}

/// Settles the sample rate and builds the data set, named after the file stem.
pub(crate) fn finish(file: &Path, picked: Picked, opts: &ReadOptions) -> Result<Loaded, IoError> {
    let mut notes = picked.notes;
    if let (Some(time), Some(first)) = (&picked.time, picked.inputs.first()) {
        if time.values.len() != first.data.len() {
            let why = format!(
                "the time `{}` has {} samples but `{}` has {}",
                time.header.as_deref().unwrap_or("t"),
                time.values.len(),
                first.name,
                first.data.len()
            );
            return Err(IoError::data(file, CoreError::InvalidData(why)));
        }
    }
    let from_time = match &picked.time {
        Some(time) => time_rate(file, picked.kind, &picked.lines, time)?,
        None => None,
    };
    if picked.time.is_some() && from_time.is_none() {
        notes.push("the time column has a single sample and gives no sample rate".into());
    }
    let (fs, fs_source) = match (from_time, opts.fs) {
        (Some(t), Some(given)) if (t - given).abs() > 1e-6 * given.abs() => {
            return Err(IoError::FsMismatch {
                file: file.to_path_buf(),
                from_time: t,
                given,
            })
        }
        (Some(t), _) => (t, FsSource::TimeColumn),
        (None, Some(given)) => (given, FsSource::Given),
        (None, None) => {
            notes.push(format!(
                "no time column and no sample rate given: assuming {ASSUMED_FS} Hz \
                 (the thesis's rate)"
            ));
            (ASSUMED_FS, FsSource::Assumed)
        }
    };
    let name = file
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let dataset = Dataset::new(name, fs, picked.inputs, picked.outputs)
        .map_err(|e| IoError::data(file, e))?;
    Ok(Loaded {
        dataset,
        fs_source,
        notes,
    })
}

/// The sample rate given by a time column: 1 / median step, after checking that every step is
/// positive and within 1e-3 (relative) of the median step, as identification assumes uniform
/// sampling. The median rather than the mean is the reference so that the message points at
/// the odd step itself: one gap shifts the mean and makes every step look wrong.
/// Rounded to 12 significant digits, more than time stamps carry, so that a file written at
/// 2500 Hz reads back as exactly 2500 Hz. `None` for a single sample.
fn time_rate(
    file: &Path,
    kind: RowKind,
    lines: &[usize],
    time: &TimeData,
) -> Result<Option<f64>, IoError> {
    let steps: Vec<f64> = time.values.windows(2).map(|w| w[1] - w[0]).collect();
    if steps.is_empty() {
        return Ok(None);
    }
    let mut sorted = steps.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    if median <= 0.0 {
        return Err(IoError::NotTime {
            file: file.to_path_buf(),
            column: time.column,
            header: time.header.clone(),
            median,
        });
    }
    if let Some(i) = steps
        .iter()
        .position(|&d| !(d > 0.0 && (d - median).abs() <= 1e-3 * median.abs()))
    {
        return Err(IoError::NonUniformTime {
            file: file.to_path_buf(),
            place: Place {
                kind,
                row: lines[i + 1],
                column: time.column,
                header: time.header.clone(),
            },
            step: steps[i],
            expected: median.abs(),
        });
    }
    let fs = 1.0 / median;
    let scale = 10f64.powi(11 - fs.log10().floor() as i32);
    let rounded = (fs * scale).round() / scale;
    Ok(Some(if rounded.is_finite() { rounded } else { fs }))
}
