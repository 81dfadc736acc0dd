//! Sine-based kinds: appended single sines, the same with a multi-frequency tail, and the
//! multi-frequency wave (multisine).

use super::{positive, sample_count, seconds_to_samples, sine_freqs, total_samples};
use crate::error::{CoreError, Result};
use crate::rng::Rng;
use rand::RngExt;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Appended single sines (thesis 3.3.1): piece `k` is `A sin(2 pi f_k t)` with `t` restarting
/// at 0 in each piece, so every piece starts at zero.
///
/// Defaults: the thesis's "5 Hz sine" data set, `freqs = [5]`, `amplitude = 0.5` V, 1.4 s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Sines {
    /// Frequencies (Hz) of the pieces, in order; each in `(0, fs/2)`. The thesis allowed six.
    pub freqs: Vec<f64>,
    /// Amplitude `A` (V), positive.
    pub amplitude: f64,
    /// Length of each piece in samples. Give this or `seconds_per_sine`, not both.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub samples_per_sine: Option<usize>,
    /// Length of each piece (s); with neither length given, 1.4 s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seconds_per_sine: Option<f64>,
}

impl Default for Sines {
    fn default() -> Self {
        Sines {
            freqs: vec![5.0],
            amplitude: 0.5,
            samples_per_sine: None,
            seconds_per_sine: None,
        }
    }
}

impl Sines {
    /// Piece length when neither length is given (s): the thesis's 5 Hz data set.
    pub const DEFAULT_SECONDS_PER_SINE: f64 = 1.4;

    /// Samples per piece.
    fn plan(&self, fs: f64) -> Result<usize> {
        let m = piece_len(
            self.samples_per_sine,
            self.seconds_per_sine,
            Self::DEFAULT_SECONDS_PER_SINE,
            fs,
        )?;
        sine_freqs("freqs", &self.freqs, fs)?;
        positive("amplitude", self.amplitude)?;
        total_samples("freqs", &vec![m; self.freqs.len()])?;
        Ok(m)
    }

    pub(super) fn samples(&self, fs: f64) -> Result<usize> {
        self.plan(fs).map(|m| m * self.freqs.len())
    }

    pub(super) fn generate(&self, fs: f64) -> Result<Vec<f64>> {
        let m = self.plan(fs)?;
        Ok(appended(&self.freqs, self.amplitude, m, fs))
    }
}

/// Appended single sines followed by a multi-frequency wave (thesis 3.3.3): the
/// [`Sines`] pieces, then `sum_k B sin(2 pi g_k t)` for `tail_duration` seconds, `t` again
/// from 0.
///
/// Defaults: the thesis's "single & multiple" data set at 2500 Hz (12 s, 30 000 samples):
/// 0.5 V sines at 10, 20, 30, 40, 50 Hz for 2 s each, then 0.5 V each at 5, 15, 25, 35, 45,
/// 55 Hz for 2 s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SinesMulti {
    /// Frequencies (Hz) of the single pieces, each in `(0, fs/2)`.
    pub freqs: Vec<f64>,
    /// Amplitude `A` of the single pieces (V), positive.
    pub amplitude: f64,
    /// Length of each single piece in samples. Give this or `seconds_per_sine`, not both.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub samples_per_sine: Option<usize>,
    /// Length of each single piece (s); with neither length given, 2 s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seconds_per_sine: Option<f64>,
    /// Frequencies (Hz) summed in the tail, each in `(0, fs/2)`.
    pub tail_freqs: Vec<f64>,
    /// Amplitude `B` of each tail component (V), positive.
    pub tail_amplitude: f64,
    /// Length of the tail (s), positive.
    pub tail_duration: f64,
}

impl Default for SinesMulti {
    fn default() -> Self {
        SinesMulti {
            freqs: vec![10.0, 20.0, 30.0, 40.0, 50.0],
            amplitude: 0.5,
            samples_per_sine: None,
            seconds_per_sine: None,
            tail_freqs: vec![5.0, 15.0, 25.0, 35.0, 45.0, 55.0],
            tail_amplitude: 0.5,
            tail_duration: 2.0,
        }
    }
}

impl SinesMulti {
    /// Piece length when neither length is given (s): the thesis's data set.
    pub const DEFAULT_SECONDS_PER_SINE: f64 = 2.0;

    /// (samples per piece, tail samples).
    fn plan(&self, fs: f64) -> Result<(usize, usize)> {
        let m = piece_len(
            self.samples_per_sine,
            self.seconds_per_sine,
            Self::DEFAULT_SECONDS_PER_SINE,
            fs,
        )?;
        sine_freqs("freqs", &self.freqs, fs)?;
        positive("amplitude", self.amplitude)?;
        sine_freqs("tail_freqs", &self.tail_freqs, fs)?;
        positive("tail_amplitude", self.tail_amplitude)?;
        let tail = seconds_to_samples("tail_duration", self.tail_duration, fs)?;
        let mut pieces = vec![m; self.freqs.len()];
        pieces.push(tail);
        total_samples("tail_duration", &pieces)?;
        Ok((m, tail))
    }

    pub(super) fn samples(&self, fs: f64) -> Result<usize> {
        self.plan(fs).map(|(m, tail)| m * self.freqs.len() + tail)
    }

    pub(super) fn generate(&self, fs: f64) -> Result<Vec<f64>> {
        let (m, tail) = self.plan(fs)?;
        let mut x = appended(&self.freqs, self.amplitude, m, fs);
        let phases = vec![0.0; self.tail_freqs.len()];
        x.extend(sum_of_sines(
            &self.tail_freqs,
            &phases,
            self.tail_amplitude,
            tail,
            fs,
        ));
        Ok(x)
    }
}

/// Phases of the multisine components.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Phase {
    /// All components `sin(2 pi f t)`, as the thesis; peaks add up (high crest factor).
    #[default]
    Zero,
    /// Independent phases uniform in `[0, 2 pi)` drawn from the seed.
    Random,
    /// Schroeder phases `phi_k = -pi k (k-1) / K`, `k = 1..=K`: a low crest factor for
    /// harmonically spaced frequencies, so more power fits under the same peak voltage.
    Schroeder,
}

/// Multi-frequency wave (thesis 3.3.2): `sum_k A sin(2 pi f_k t + phi_k)`.
///
/// Defaults: the thesis's "multiple frequency" data set, 0.5 V each at 5, 15, 20, 30, 40,
/// 50 Hz (our reading of a garbled formula), 1 s, zero phases, no normalisation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Multisine {
    /// Component frequencies (Hz), each in `(0, fs/2)`.
    pub freqs: Vec<f64>,
    /// Amplitude `A` of each component (V), positive.
    pub amplitude: f64,
    /// Length (s), positive.
    pub duration: f64,
    /// Component phases.
    pub phase: Phase,
    /// When set, the signal is scaled so that `max |x| = peak` (V), which overrides the
    /// level set by `amplitude`: the way to compare phase choices at equal peak voltage.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak: Option<f64>,
}

impl Default for Multisine {
    fn default() -> Self {
        Multisine {
            freqs: vec![5.0, 15.0, 20.0, 30.0, 40.0, 50.0],
            amplitude: 0.5,
            duration: 1.0,
            phase: Phase::Zero,
            peak: None,
        }
    }
}

impl Multisine {
    fn plan(&self, fs: f64) -> Result<usize> {
        sine_freqs("freqs", &self.freqs, fs)?;
        positive("amplitude", self.amplitude)?;
        if let Some(p) = self.peak {
            positive("peak", p)?;
        }
        seconds_to_samples("duration", self.duration, fs)
    }

    pub(super) fn samples(&self, fs: f64) -> Result<usize> {
        self.plan(fs)
    }

    pub(super) fn generate(&self, fs: f64, rng: &mut Rng) -> Result<Vec<f64>> {
        let n = self.plan(fs)?;
        let k = self.freqs.len();
        let phases: Vec<f64> = match self.phase {
            Phase::Zero => vec![0.0; k],
            Phase::Random => (0..k).map(|_| 2.0 * PI * rng.random::<f64>()).collect(),
            Phase::Schroeder => (1..=k)
                .map(|i| -PI * (i * (i - 1)) as f64 / k as f64)
                .collect(),
        };
        let mut x = sum_of_sines(&self.freqs, &phases, self.amplitude, n, fs);
        if let Some(peak) = self.peak {
            let max = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            if max == 0.0 {
                return Err(CoreError::setting(
                    "peak",
                    "the signal is all zeros and cannot be scaled to a peak",
                ));
            }
            let g = peak / max;
            x.iter_mut().for_each(|v| *v *= g);
        }
        Ok(x)
    }
}

/// Piece length in samples from exactly one of `samples` / `seconds`, or `default_s` seconds.
fn piece_len(
    samples: Option<usize>,
    seconds: Option<f64>,
    default_s: f64,
    fs: f64,
) -> Result<usize> {
    match (samples, seconds) {
        (Some(_), Some(_)) => Err(CoreError::setting(
            "samples_per_sine",
            "give either `samples_per_sine` or `seconds_per_sine`, not both",
        )),
        (Some(m), None) => sample_count("samples_per_sine", m),
        (None, Some(s)) => seconds_to_samples("seconds_per_sine", s, fs),
        (None, None) => seconds_to_samples("seconds_per_sine", default_s, fs),
    }
}

/// `A sin(2 pi f_k t)` for `m` samples per frequency, one piece after another.
fn appended(freqs: &[f64], a: f64, m: usize, fs: f64) -> Vec<f64> {
    let mut x = Vec::with_capacity(freqs.len() * m);
    for &f in freqs {
        x.extend(sum_of_sines(&[f], &[0.0], a, m, fs));
    }
    x
}

/// `sum_k a sin(2 pi f_k n / fs + phi_k)` for `n = 0..len`.
fn sum_of_sines(freqs: &[f64], phases: &[f64], a: f64, len: usize, fs: f64) -> Vec<f64> {
    (0..len)
        .map(|n| {
            let t = n as f64 / fs;
            freqs
                .iter()
                .zip(phases)
                .map(|(&f, &phi)| a * (2.0 * PI * f * t + phi).sin())
                .sum()
        })
        .collect()
}
