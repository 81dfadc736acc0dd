//! What a model gives back on a record: the [`Mode`] it is run in and its [`Prediction`].
//! Every family predicts through these, so evaluation treats them alike.

use crate::dataset::Dataset;
use crate::error::{CoreError, Result};
use crate::metrics::Metrics;
use crate::scaling::MinMax;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// How a model is run against a record.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// One-step-ahead prediction: measured past outputs are fed in.
    OneStep,
    /// K-step-ahead prediction: y(n) predicted from measured outputs up to n - K.
    KStep(usize),
    /// Free-run simulation: only the model's own outputs are fed back.
    FreeRun,
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Mode::OneStep => f.write_str("one-step"),
            Mode::KStep(k) => write!(f, "k-step:{k}"),
            Mode::FreeRun => f.write_str("free-run"),
        }
    }
}

impl FromStr for Mode {
    type Err = CoreError;
    fn from_str(s: &str) -> Result<Self> {
        let s = s.trim().to_ascii_lowercase();
        match s.as_str() {
            "one-step" | "onestep" | "1-step" => Ok(Mode::OneStep),
            "free-run" | "freerun" | "simulation" | "sim" => Ok(Mode::FreeRun),
            _ => match s.strip_prefix("k-step:") {
                Some(k) => match k.parse::<usize>() {
                    Ok(0) | Err(_) => Err(CoreError::setting(
                        "mode",
                        format!("`{s}`: K must be a whole number of steps, at least 1"),
                    )),
                    Ok(1) => Ok(Mode::OneStep),
                    Ok(k) => Ok(Mode::KStep(k)),
                },
                None => Err(CoreError::setting(
                    "mode",
                    format!("unknown mode `{s}`; choose one-step, k-step:K or free-run"),
                )),
            },
        }
    }
}

/// A model's outputs over a record. Samples before `first` are not predictions (they hold
/// the measured values that set the model's initial state).
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// One channel per model output, in physical units, as long as the record.
    pub outputs: Vec<Vec<f64>>,
    /// First predicted sample; metrics and residuals are scored from here on.
    pub first: usize,
}

impl Prediction {
    /// The prediction of scaled outputs `predicted` (each channel from `first` on): the
    /// measured values of `ds` before `first` (themselves, not a scaling round trip), then
    /// the predictions unscaled.
    pub(crate) fn unscaled<'a>(
        ds: &Dataset,
        first: usize,
        predicted: impl Iterator<Item = &'a [f64]>,
        scaling: &[MinMax],
    ) -> Self {
        let outputs = predicted
            .zip(scaling)
            .zip(ds.outputs())
            .map(|((ch, s), meas)| {
                let mut out = meas.data[..first].to_vec();
                out.extend(ch.iter().map(|&v| s.invert(v)));
                out
            })
            .collect();
        Prediction { outputs, first }
    }

    /// The error of a simulation that could not predict `sample`: this prediction, cut there.
    pub(crate) fn diverged_at(mut self, sample: usize) -> CoreError {
        for ch in &mut self.outputs {
            ch.truncate(sample);
        }
        CoreError::Diverged {
            sample,
            partial: Box::new(self),
        }
    }

    /// Metrics per output channel against the record `ds` it was made on, over the scored
    /// samples.
    pub fn metrics(&self, ds: &Dataset) -> Vec<Metrics> {
        ds.outputs()
            .iter()
            .zip(&self.outputs)
            .map(|(meas, out)| Metrics::compute(&meas.data[self.first..], &out[self.first..]))
            .collect()
    }

    /// Measured minus predicted, per output channel of `ds`, over the scored samples.
    pub fn residuals(&self, ds: &Dataset) -> Vec<Vec<f64>> {
        ds.outputs()
            .iter()
            .zip(&self.outputs)
            .map(|(meas, out)| {
                meas.data[self.first..]
                    .iter()
                    .zip(&out[self.first..])
                    .map(|(y, yhat)| y - yhat)
                    .collect()
            })
            .collect()
    }
}
