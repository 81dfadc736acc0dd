//! Min-max scaling to [-1, 1], as MATLAB's `mapminmax`.

use crate::dataset::{Channel, Dataset};
use serde::{Deserialize, Serialize};

/// The scaling of every input and every output channel, each fitted over all `data`
/// together (which share their channel counts; none for no data).
pub(crate) fn fit_channels(data: &[&Dataset]) -> (Vec<MinMax>, Vec<MinMax>) {
    let fit = |pick: fn(&Dataset) -> &[Channel]| -> Vec<MinMax> {
        let count = data.first().map_or(0, |d| pick(d).len());
        (0..count)
            .map(|c| MinMax::fit(data.iter().flat_map(|d| pick(d)[c].data.iter())))
            .collect()
    };
    (fit(Dataset::inputs), fit(Dataset::outputs))
}

/// Maps `[min, max]` of the training data onto [-1, 1]. A constant channel (`min == max`)
/// is only shifted, to 0, as scaling it would divide by zero.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MinMax {
    /// Smallest value of the fitted data, mapped to -1 (to 0 for a constant channel).
    pub min: f64,
    /// Largest value of the fitted data, mapped to 1 (to 0 for a constant channel).
    pub max: f64,
}

impl MinMax {
    /// Fits the scaling to the samples of `data` (which must be finite and non-empty).
    pub fn fit<'a>(data: impl IntoIterator<Item = &'a f64>) -> Self {
        let (min, max) = data
            .into_iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        MinMax { min, max }
    }

    /// The factor from a physical value less [`MinMax::center`] to a scaled one.
    pub fn gain(&self) -> f64 {
        if self.max > self.min {
            2.0 / (self.max - self.min)
        } else {
            1.0
        }
    }

    /// The physical value that scales to 0.
    pub fn center(&self) -> f64 {
        0.5 * (self.max + self.min)
    }

    /// Physical value to scaled value.
    #[inline]
    pub fn apply(&self, x: f64) -> f64 {
        (x - self.center()) * self.gain()
    }

    /// Scaled value to physical value.
    #[inline]
    pub fn invert(&self, s: f64) -> f64 {
        s / self.gain() + self.center()
    }

    /// Factor from a scaled error to a physical one.
    pub fn unit(&self) -> f64 {
        1.0 / self.gain()
    }

    /// Whether `min` and `max` are finite and ordered, as a scaling fitted to finite data is.
    pub fn is_finite(&self) -> bool {
        self.min.is_finite() && self.max.is_finite() && self.min <= self.max
    }
}

/// Scales every channel with its scaling.
pub(crate) fn scale_all<'a>(
    channels: impl Iterator<Item = &'a [f64]>,
    scaling: &[MinMax],
) -> Vec<Vec<f64>> {
    channels
        .zip(scaling)
        .map(|(ch, s)| ch.iter().map(|&v| s.apply(v)).collect())
        .collect()
}
