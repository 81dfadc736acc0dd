//! Step function (thesis 3.3.6).

use super::{finite, seconds_to_samples};
use crate::error::{CoreError, Result};
use serde::{Deserialize, Serialize};

/// `initial` for `t < step_time`, then `initial + amplitude`: the step starts at sample
/// `round(step_time * fs)`, as the MATLAB tool.
///
/// Defaults: the thesis's step data set, 0 V until 1 s, then 0.5 V, 12 s in all.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Step {
    /// Height of the step (V); any finite value, negative steps down.
    pub amplitude: f64,
    /// Time before the step (s), in `[0, duration]`.
    pub step_time: f64,
    /// Total length (s), positive.
    pub duration: f64,
    /// Level before the step (V).
    pub initial: f64,
}

impl Default for Step {
    fn default() -> Self {
        Step {
            amplitude: 0.5,
            step_time: 1.0,
            duration: 12.0,
            initial: 0.0,
        }
    }
}

impl Step {
    /// (total samples, samples before the step).
    fn plan(&self, fs: f64) -> Result<(usize, usize)> {
        finite("amplitude", self.amplitude)?;
        finite("initial", self.initial)?;
        let n = seconds_to_samples("duration", self.duration, fs)?;
        let tb = finite("step_time", self.step_time)?;
        if tb < 0.0 || tb > self.duration {
            return Err(CoreError::setting(
                "step_time",
                format!("{tb} s is outside [0, duration = {} s]", self.duration),
            ));
        }
        // tb <= duration, so this is at most n.
        let before = ((tb * fs).round() as usize).min(n);
        Ok((n, before))
    }

    pub(super) fn samples(&self, fs: f64) -> Result<usize> {
        self.plan(fs).map(|(n, _)| n)
    }

    pub(super) fn generate(&self, fs: f64) -> Result<Vec<f64>> {
        let (n, before) = self.plan(fs)?;
        let mut x = vec![self.initial; n];
        let after = self.initial + self.amplitude;
        x[before..].iter_mut().for_each(|v| *v = after);
        Ok(x)
    }
}
