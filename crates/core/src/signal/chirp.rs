//! Linear swept-frequency cosine (thesis 3.3.4), as MATLAB `chirp(t, f0, t1, f1)`.

use super::{finite, positive, seconds_to_samples};
use crate::error::{CoreError, Result};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// `A cos(2 pi (f0 t + (f1 - f0) t^2 / (2 t1)))`: the instantaneous frequency
/// `f0 + (f1 - f0) t / t1` reaches `f1` at `t1` and keeps rising after it. With the thesis
/// defaults (DC to fs/2 at half the duration) the second half sweeps on to `fs` and so aliases
/// back down to DC, which the thesis kept on purpose.
///
/// Defaults: the thesis's chirp data set, `amplitude = 0.5` V, `duration = 1` s, `f0 = 0`,
/// `f1 = fs/2`, `t1 = duration/2`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Chirp {
    /// Amplitude `A` (V), positive.
    pub amplitude: f64,
    /// Length (s), positive.
    pub duration: f64,
    /// Frequency at `t = 0` (Hz), in `[0, fs/2]`.
    pub f0: f64,
    /// Frequency at `t = t1` (Hz), in `[0, fs/2]`; `None` means `fs/2`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub f1: Option<f64>,
    /// Time at which `f1` is reached (s), positive; `None` means `duration / 2`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub t1: Option<f64>,
}

impl Default for Chirp {
    fn default() -> Self {
        Chirp {
            amplitude: 0.5,
            duration: 1.0,
            f0: 0.0,
            f1: None,
            t1: None,
        }
    }
}

impl Chirp {
    /// (samples, f1, t1) with the defaults filled in.
    fn plan(&self, fs: f64) -> Result<(usize, f64, f64)> {
        positive("amplitude", self.amplitude)?;
        let n = seconds_to_samples("duration", self.duration, fs)?;
        band("f0", self.f0, fs)?;
        let f1 = band("f1", self.f1.unwrap_or(fs / 2.0), fs)?;
        let t1 = positive("t1", self.t1.unwrap_or(self.duration / 2.0))?;
        Ok((n, f1, t1))
    }

    pub(super) fn samples(&self, fs: f64) -> Result<usize> {
        self.plan(fs).map(|(n, _, _)| n)
    }

    pub(super) fn generate(&self, fs: f64) -> Result<Vec<f64>> {
        let (n, f1, t1) = self.plan(fs)?;
        let rate = (f1 - self.f0) / t1;
        Ok((0..n)
            .map(|i| {
                let t = i as f64 / fs;
                self.amplitude * (2.0 * PI * (self.f0 * t + rate * t * t / 2.0)).cos()
            })
            .collect())
    }
}

/// `f` if in `[0, fs/2]`: a chirp may start at DC and end at Nyquist.
fn band(field: &str, f: f64, fs: f64) -> Result<f64> {
    let f = finite(field, f)?;
    if f < 0.0 || f > fs / 2.0 {
        return Err(CoreError::setting(
            field,
            format!("{f} Hz is outside [0, {}] Hz (DC to Nyquist)", fs / 2.0),
        ));
    }
    Ok(f)
}
