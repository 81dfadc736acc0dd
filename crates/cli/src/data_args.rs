//! Flags that pick a data file and the part of it to use, shared by `train` and `eval`.

use anyhow::{Context, Result};
use clap::Args;
use std::borrow::Cow;
use std::path::{Path, PathBuf};
use sysid_core::dataset::parse_range;
use sysid_core::{Dataset, Model};
use sysid_io::{read_dataset, ColumnSel, ReadOptions};

#[derive(Args, Debug, Clone)]
pub struct DataArgs {
    /// Data file: delimited text (CSV, semicolon, tab or whitespace separated; header
    /// optional), Excel .xlsx or MATLAB v5 .mat. Without a header, column 1 is the input and
    /// column 2 the output (the thesis layout).
    #[arg(long, required = true, value_name = "FILE")]
    pub data: Vec<PathBuf>,
    /// Input columns (or .mat variables), by header name or by number counted from 1;
    /// comma-separated. Default: columns named u, u1, u2, ... else the first column.
    #[arg(long, value_delimiter = ',', value_name = "COLS")]
    pub inputs: Vec<String>,
    /// Output columns, as --inputs. Default: columns named y, y1, ... (not y_true), else the
    /// second column.
    #[arg(long, value_delimiter = ',', value_name = "COLS")]
    pub outputs: Vec<String>,
    /// Time column (s) from which the sample rate is inferred and checked for uniformity.
    /// Default: a column named t or time.
    #[arg(long, value_name = "COL")]
    pub time: Option<String>,
    /// Sample rate (Hz) when the file has no time column (default 2500 Hz, the thesis's rate,
    /// with a note); checked against the time column when both exist.
    #[arg(long, value_name = "HZ", allow_negative_numbers = true, value_parser = hertz)]
    pub fs: Option<f64>,
    /// Samples to use, 0-based half-open START:END (either side may be empty), e.g.
    /// 40650:105712.
    #[arg(long, value_name = "START:END", allow_hyphen_values = true)]
    pub range: Option<String>,
    /// Excel sheet name (default: the first sheet).
    #[arg(long, value_name = "NAME")]
    pub sheet: Option<String>,
}

/// One loaded record and the file it came from (its part and hash are in the data set's
/// source).
#[derive(Clone)]
pub struct Record {
    pub path: PathBuf,
    pub dataset: Dataset,
}

impl DataArgs {
    fn options(&self) -> ReadOptions {
        let sel = |v: &[String]| v.iter().map(|s| ColumnSel::parse(s)).collect();
        ReadOptions {
            inputs: sel(&self.inputs),
            outputs: sel(&self.outputs),
            time: self.time.as_deref().map(ColumnSel::parse),
            fs: self.fs,
            sheet: self.sheet.clone(),
        }
    }

    /// Loads every `--data` file, applying the range; notes (assumed rate, default columns)
    /// go to stderr.
    pub fn load(&self) -> Result<Vec<Record>> {
        self.data.iter().map(|p| self.load_one(p)).collect()
    }

    /// A validation record: `START:END` of the first `--data` file, or a file read with the
    /// same column flags (whole, as `--range` selects the training part).
    pub fn load_validation(&self, text: &str) -> Result<Record> {
        let is_range = text.contains(':') && text.chars().all(|c| c.is_ascii_digit() || c == ':');
        if is_range {
            self.load_part(&self.data[0], Some(text), "--validation")
        } else {
            self.load_part(Path::new(text), None, "--validation")
        }
    }

    fn load_one(&self, path: &Path) -> Result<Record> {
        self.load_part(path, self.range.as_deref(), "--range")
    }

    /// `path` read with these column flags and `range` (given by `flag`), its notes printed.
    pub fn load_part(&self, path: &Path, range: Option<&str>, flag: &str) -> Result<Record> {
        let (record, notes) = self.read_part(path, range, flag)?;
        for note in &notes {
            eprintln!("note: {}: {note}", path.display());
        }
        Ok(record)
    }

    /// `path` read with these column flags and `range` (given by `flag`), and the choices
    /// made without being asked (default columns, an assumed rate).
    pub fn read_part(
        &self,
        path: &Path,
        range: Option<&str>,
        flag: &str,
    ) -> Result<(Record, Vec<String>)> {
        let loaded = read_dataset(path, &self.options())?;
        if let Some(ch) = loaded
            .dataset
            .inputs()
            .iter()
            .find(|i| loaded.dataset.outputs().iter().any(|o| o.name == i.name))
        {
            anyhow::bail!(
                "{}: column `{}` is chosen as an input and as an output; a column serves one role",
                path.display(),
                ch.name
            );
        }
        let dataset = match range {
            None => loaded.dataset,
            Some(text) => {
                let r = parse_range(text, loaded.dataset.len())
                    .with_context(|| format!("{}: {flag}", path.display()))?;
                loaded.dataset.slice(r)?
            }
        };
        Ok((
            Record {
                path: path.to_path_buf(),
                dataset,
            },
            loaded.notes,
        ))
    }
}

/// Fails early, before any work, when `path` could not be written (its directory is
/// missing) or is one of the command's `inputs`: writing it would destroy the data.
pub fn check_output_path(path: &Path, inputs: &[&Path]) -> Result<()> {
    if let Ok(out) = path.canonicalize() {
        if let Some(input) = inputs
            .iter()
            .find(|i| i.canonicalize().is_ok_and(|i| i == out))
        {
            anyhow::bail!(
                "cannot write {}: it is the input {}, which writing would destroy; choose another output",
                path.display(),
                input.display()
            );
        }
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => return Ok(()),
    };
    anyhow::ensure!(
        dir.is_dir(),
        "cannot write {}: directory {} does not exist",
        path.display(),
        dir.display()
    );
    Ok(())
}

/// A rate or frequency flag (`--fs`, `--max-freq`): a positive, finite number of Hz.
pub fn hertz(text: &str) -> std::result::Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(fs) if fs.is_finite() && fs > 0.0 => Ok(fs),
        _ => Err("must be a positive, finite number of Hz".into()),
    }
}

/// How a saved model starts on a record, for `eval` and `validate`.
#[derive(Args, Debug, Clone)]
pub struct StartArgs {
    /// Initialisation window (samples): its measured outputs set the model's delay states
    /// and it is neither tested nor scored. The model's longest lag is always used this way.
    #[arg(
        long,
        default_value_t = 0,
        value_name = "SAMPLES",
        allow_negative_numbers = true
    )]
    pub init: usize,
    /// The record starts at rest (as the twin's data sets): the model's initial state is the
    /// mean of the measured outputs over the initialisation window (at least the longest
    /// lag), not each noisy sample, which a lightly damped model would ring with.
    #[arg(long)]
    pub rest_start: bool,
}

impl StartArgs {
    /// `ds` as `model` should start on it: with its state samples at rest if asked.
    pub fn prepare<'a>(&self, model: &Model, ds: &'a Dataset) -> Cow<'a, Dataset> {
        if self.rest_start {
            Cow::Owned(model.at_rest(ds, self.init))
        } else {
            Cow::Borrowed(ds)
        }
    }
}
