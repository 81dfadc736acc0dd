//! Measured or simulated input/output records.

use crate::error::{CoreError, Result};
use serde::{Deserialize, Serialize};
use std::ops::Range;

/// One signal: samples with a name and a unit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Channel {
    /// Channel name, e.g. `u` or `y1`.
    pub name: String,
    /// Unit as text, e.g. "V" or "rad/s"; empty when unknown.
    pub unit: String,
    /// The samples, one per sample instant.
    pub data: Vec<f64>,
}

impl Channel {
    /// A channel from its name, unit and samples (not checked here: [`Dataset::new`] checks).
    pub fn new(name: impl Into<String>, unit: impl Into<String>, data: Vec<f64>) -> Self {
        Channel {
            name: name.into(),
            unit: unit.into(),
            data,
        }
    }
}

/// An input/output record sampled uniformly at `fs` Hz. Built only through [`Dataset::new`],
/// so every instance has at least one input and one output, equal lengths and finite samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dataset {
    name: String,
    fs: f64,
    inputs: Vec<Channel>,
    outputs: Vec<Channel>,
    /// Where the samples were read from, when they were read from a file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    source: Option<Source>,
}

/// The file a data set was read from: its path, the SHA-256 of its bytes (hashed as they
/// were read) and the part of it used.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Source {
    /// The path as given.
    pub file: String,
    /// SHA-256 of the file's bytes, lower-case hex.
    pub sha256: String,
    /// The half-open sample range used, if not the whole file.
    pub range: Option<(usize, usize)>,
}

/// A training or validation record as a model's provenance names it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DataRef {
    /// The file it was read from (its path as given), or the record's name when it was not
    /// read from a file (a twin simulation, arrays).
    pub file: String,
    /// SHA-256 of the file's bytes; absent when not read from a file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sha256: Option<String>,
    /// The half-open sample range used, if not the whole file.
    pub range: Option<(usize, usize)>,
    /// Samples used.
    pub samples: usize,
    /// Sample rate, Hz.
    pub fs: f64,
}

impl DataRef {
    /// The reference of `ds`: its source file where it has one, else its name.
    pub fn of(ds: &Dataset) -> Self {
        DataRef {
            file: ds
                .source
                .as_ref()
                .map_or_else(|| ds.name.clone(), |s| s.file.clone()),
            sha256: ds.source.as_ref().map(|s| s.sha256.clone()),
            range: ds.source.as_ref().and_then(|s| s.range),
            samples: ds.len(),
            fs: ds.fs,
        }
    }
}

impl Dataset {
    /// Checks and builds a data set.
    pub fn new(
        name: impl Into<String>,
        fs: f64,
        inputs: Vec<Channel>,
        outputs: Vec<Channel>,
    ) -> Result<Self> {
        if !(fs.is_finite() && fs > 0.0) {
            return Err(CoreError::setting(
                "fs",
                format!("sample rate must be a positive number of Hz, got {fs}"),
            ));
        }
        if inputs.is_empty() || outputs.is_empty() {
            return Err(CoreError::InvalidData(
                "a data set needs at least one input and one output channel".into(),
            ));
        }
        let len = inputs[0].data.len();
        for ch in inputs.iter().chain(&outputs) {
            if ch.data.len() != len {
                return Err(CoreError::InvalidData(format!(
                    "channel `{}` has {} samples but `{}` has {len}",
                    ch.name,
                    ch.data.len(),
                    inputs[0].name
                )));
            }
            if let Some(i) = ch.data.iter().position(|v| !v.is_finite()) {
                return Err(CoreError::InvalidData(format!(
                    "channel `{}` sample {i} is {} (not finite)",
                    ch.name, ch.data[i]
                )));
            }
        }
        if len == 0 {
            return Err(CoreError::InvalidData("the data set has no samples".into()));
        }
        Ok(Dataset {
            name: name.into(),
            fs,
            inputs,
            outputs,
            source: None,
        })
    }

    /// A single-input single-output data set with unnamed units.
    pub fn siso(name: impl Into<String>, fs: f64, u: Vec<f64>, y: Vec<f64>) -> Result<Self> {
        Dataset::new(
            name,
            fs,
            vec![Channel::new("u", "", u)],
            vec![Channel::new("y", "", y)],
        )
    }

    /// The same data set, read from `source`.
    pub fn with_source(mut self, source: Source) -> Self {
        self.source = Some(source);
        self
    }

    /// The file the samples were read from, if any.
    pub fn source(&self) -> Option<&Source> {
        self.source.as_ref()
    }

    /// The samples of its file it holds, half-open, where it was read from a file.
    fn file_samples(&self) -> Option<(usize, usize)> {
        self.source
            .as_ref()
            .map(|s| s.range.unwrap_or((0, self.len())))
    }

    /// What messages call the record: the file it was read from, else its name.
    pub fn origin(&self) -> &str {
        self.source.as_ref().map_or(&self.name, |s| &s.file)
    }

    /// The data set's name (for data read from a file, the file stem).
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Sample rate in Hz.
    pub fn fs(&self) -> f64 {
        self.fs
    }
    /// Number of samples, at least 1.
    pub fn len(&self) -> usize {
        self.inputs[0].data.len()
    }
    /// Always false: a data set holds at least one sample.
    pub fn is_empty(&self) -> bool {
        false
    }
    /// The input channels, at least one.
    pub fn inputs(&self) -> &[Channel] {
        &self.inputs
    }
    /// The output channels, at least one.
    pub fn outputs(&self) -> &[Channel] {
        &self.outputs
    }
    /// Number of input channels.
    pub fn n_inputs(&self) -> usize {
        self.inputs.len()
    }
    /// Number of output channels.
    pub fn n_outputs(&self) -> usize {
        self.outputs.len()
    }

    /// The samples `range` (0-based, half-open) as a new data set.
    pub fn slice(&self, range: Range<usize>) -> Result<Self> {
        if range.start >= range.end || range.end > self.len() {
            return Err(CoreError::setting(
                "range",
                format!(
                    "{}:{} is not a non-empty range inside the {} samples of `{}`",
                    range.start,
                    range.end,
                    self.len(),
                    self.name
                ),
            ));
        }
        let cut = |chs: &[Channel]| {
            chs.iter()
                .map(|c| {
                    Channel::new(
                        c.name.clone(),
                        c.unit.clone(),
                        c.data[range.clone()].to_vec(),
                    )
                })
                .collect()
        };
        let mut part = Dataset::new(
            format!("{}[{}:{}]", self.name, range.start, range.end),
            self.fs,
            cut(&self.inputs),
            cut(&self.outputs),
        )?;
        // The range is kept in the file's samples, whatever was cut before.
        part.source = self.source.clone().map(|s| {
            let offset = s.range.map_or(0, |r| r.0);
            Source {
                range: Some((offset + range.start, offset + range.end)),
                ..s
            }
        });
        Ok(part)
    }

    /// The same data with the first `n` samples of every output replaced by their mean: the
    /// initial state of a record that starts at rest. A free run seeded from noisy measured
    /// samples starts with a spurious velocity (at 2500 Hz, 1e-3 of noise between two
    /// samples is 2.5 units/s of slope) that a lightly damped model rings with for seconds.
    pub fn rest_start(&self, n: usize) -> Dataset {
        let mut out = self.clone();
        let n = n.min(self.len());
        if n > 0 {
            for c in &mut out.outputs {
                let mean = c.data[..n].iter().sum::<f64>() / n as f64;
                c.data[..n].fill(mean);
            }
        }
        out
    }

    /// The same data with the first `n` samples of every output moved by `sigmas` times that
    /// output's standard deviation: a perturbed initial window.
    pub(crate) fn offset_start(&self, n: usize, sigmas: f64) -> Dataset {
        let mut out = self.clone();
        let n = n.min(self.len());
        for c in &mut out.outputs {
            let len = c.data.len() as f64;
            let mean = c.data.iter().sum::<f64>() / len;
            let var = c.data.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / len;
            let offset = sigmas * var.sqrt();
            c.data[..n].iter_mut().for_each(|v| *v += offset);
        }
        out
    }
}

/// Parses a half-open index range `START:END` (either side may be empty: `:END`, `START:`).
pub fn parse_range(text: &str, len: usize) -> Result<Range<usize>> {
    let bad = |why: &str| CoreError::setting("range", format!("`{text}`: {why}"));
    let (a, b) = text
        .split_once(':')
        .ok_or_else(|| bad("expected START:END"))?;
    let parse = |s: &str, default: usize| -> Result<usize> {
        let s = s.trim();
        if s.is_empty() {
            Ok(default)
        } else {
            s.parse::<usize>()
                .map_err(|_| bad("START and END must be non-negative integers"))
        }
    };
    let (start, end) = (parse(a, 0)?, parse(b, len)?);
    if start >= end {
        return Err(bad("START must be below END"));
    }
    if end > len {
        return Err(bad(&format!("END is past the {len} samples of the data")));
    }
    Ok(start..end)
}

/// Checks the records of a training run: at least one training record, and every training
/// and validation record with `n_inputs` inputs and `n_outputs` outputs.
pub fn check_records(
    data: &[&Dataset],
    validation: &[&Dataset],
    n_inputs: usize,
    n_outputs: usize,
) -> Result<()> {
    if data.is_empty() {
        return Err(CoreError::InvalidData("no training data given".into()));
    }
    let first = data[0];
    match data
        .iter()
        .chain(validation)
        .find(|d| d.n_inputs() != n_inputs || d.n_outputs() != n_outputs)
    {
        Some(d) => {
            let (ni, no) = (d.n_inputs(), d.n_outputs());
            let expected = if (first.n_inputs(), first.n_outputs()) == (n_inputs, n_outputs) {
                first.origin()
            } else {
                "the model"
            };
            Err(CoreError::InvalidData(format!(
                "`{}` has {ni} input(s) and {no} output(s), but {expected} has {n_inputs} and {n_outputs}",
                d.origin()
            )))
        }
        None => Ok(()),
    }?;
    if let Some(d) = data.iter().chain(validation).find(|d| d.fs != first.fs) {
        return Err(CoreError::InvalidData(format!(
            "`{}` is sampled at {} Hz, but `{}` at {} Hz: the records of one training share one sample rate",
            d.origin(),
            d.fs,
            first.origin(),
            first.fs
        )));
    }
    // An output that never changes carries nothing to fit (and no scale to fit it in).
    for k in 0..n_outputs {
        let mut values = data.iter().flat_map(|d| d.outputs[k].data.iter());
        let first_value = values.next().copied().unwrap_or(0.0);
        if values.all(|&v| v == first_value) {
            return Err(CoreError::InvalidData(format!(
                "output `{}` of `{}` is constant ({first_value}) over all the training data: it carries nothing to fit",
                data[0].outputs[k].name,
                data[0].origin()
            )));
        }
    }
    // A validation error is a test only on samples training did not see.
    for (v, d) in validation
        .iter()
        .flat_map(|v| data.iter().map(move |d| (v, d)))
    {
        if let (Some((a, b)), Some((c, e))) = (v.file_samples(), d.file_samples()) {
            let same_file = match (&v.source, &d.source) {
                (Some(x), Some(y)) => x.file == y.file && x.sha256 == y.sha256,
                _ => false,
            };
            if same_file && a < e && c < b {
                return Err(CoreError::InvalidData(format!(
                    "the validation samples {a}:{b} of `{}` are also training samples ({c}:{e}): train on another part of the file",
                    v.origin()
                )));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rest_start_replaces_only_the_first_outputs_by_their_mean() {
        let ds = Dataset::siso(
            "r",
            1.0,
            vec![1.0, 2.0, 3.0, 4.0],
            vec![0.5, -1.5, 0.25, 0.75],
        )
        .unwrap();
        let rest = ds.rest_start(2);
        assert_eq!(rest.outputs()[0].data, [-0.5, -0.5, 0.25, 0.75]);
        assert_eq!(rest.inputs(), ds.inputs());
        assert_eq!(ds.rest_start(0), ds);
        assert_eq!(ds.rest_start(99).outputs()[0].data, [0.0; 4]);
    }
}
