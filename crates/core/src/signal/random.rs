//! Random-level kinds (thesis 3.3.5 and the MATLAB tool's cases 5-7): uniform random levels
//! held for a fixed or a random time, optionally in segments with their own limits.
//!
//! Draws follow `create_i.m`: per hold, first the hold time `min_hold + (max_hold -
//! min_hold) u`, rounded to whole samples, then the level `min + (max - min) u`, with `u`
//! uniform in `[0, 1)`.

use super::{limits, positive, seconds_to_samples, total_samples};
use crate::error::{CoreError, Result};
use crate::rng::Rng;
use rand::RngExt;
use serde::{Deserialize, Serialize};

/// Most segments of [`RandomSegments`], as the thesis tool.
pub const MAX_SEGMENTS: usize = 4;

/// Random levels uniform in `[min, max]`, each held `hold` seconds (the MATLAB tool's
/// "N-samples constant random signal"); the last hold is cut at `duration`.
///
/// Defaults: +-0.5 V, 0.05 s holds, 2 s (the thesis gives no values for this kind).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RandomHold {
    /// Lowest level (V).
    pub min: f64,
    /// Highest level (V), at least `min`.
    pub max: f64,
    /// Time each level is held (s); at least one sample.
    pub hold: f64,
    /// Total length (s), positive.
    pub duration: f64,
}

impl Default for RandomHold {
    fn default() -> Self {
        RandomHold {
            min: -0.5,
            max: 0.5,
            hold: 0.05,
            duration: 2.0,
        }
    }
}

impl RandomHold {
    /// (total samples, hold samples).
    fn plan(&self, fs: f64) -> Result<(usize, usize)> {
        limits("min", self.min, "max", self.max)?;
        let hold = seconds_to_samples("hold", self.hold, fs)?;
        let n = seconds_to_samples("duration", self.duration, fs)?;
        Ok((n, hold))
    }

    pub(super) fn samples(&self, fs: f64) -> Result<usize> {
        self.plan(fs).map(|(n, _)| n)
    }

    pub(super) fn generate(&self, fs: f64, rng: &mut Rng) -> Result<Vec<f64>> {
        let (n, hold) = self.plan(fs)?;
        let mut x = Vec::with_capacity(n);
        while x.len() < n {
            let level = draw(rng, self.min, self.max);
            let len = hold.min(n - x.len());
            x.extend(std::iter::repeat_n(level, len));
        }
        Ok(x)
    }
}

/// Random levels uniform in `[min, max]`, each held a random time in `[min_hold, max_hold]`
/// seconds (the MATLAB tool's "RSLC"); the last hold is cut at `duration`. Hold times are
/// uniform (as the MATLAB tool) or log-uniform, which spreads the energy evenly over the
/// decades between `1/max_hold` and `1/min_hold` (a broadband identification signal).
///
/// Defaults: +-0.5 V, uniform holds 0.01-0.1 s (the thesis's ARARI holds), 2 s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RandomSteps {
    /// Lowest level (V).
    pub min: f64,
    /// Highest level (V), at least `min`.
    pub max: f64,
    /// Shortest hold (s); at least one sample.
    pub min_hold: f64,
    /// Longest hold (s), at least `min_hold`.
    pub max_hold: f64,
    /// How hold times are drawn between `min_hold` and `max_hold`.
    pub hold_spacing: HoldSpacing,
    /// Total length (s), positive.
    pub duration: f64,
}

/// Distribution of random hold times.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HoldSpacing {
    /// Uniform in `[min_hold, max_hold]`, as the MATLAB tool.
    #[default]
    Uniform,
    /// Log-uniform: `min_hold (max_hold / min_hold)^u`.
    Log,
}

impl Default for RandomSteps {
    fn default() -> Self {
        RandomSteps {
            min: -0.5,
            max: 0.5,
            min_hold: 0.01,
            max_hold: 0.1,
            hold_spacing: HoldSpacing::Uniform,
            duration: 2.0,
        }
    }
}

impl RandomSteps {
    fn plan(&self, fs: f64) -> Result<usize> {
        limits("min", self.min, "max", self.max)?;
        holds(self.min_hold, self.max_hold, fs)?;
        seconds_to_samples("duration", self.duration, fs)
    }

    pub(super) fn samples(&self, fs: f64) -> Result<usize> {
        self.plan(fs)
    }

    pub(super) fn generate(&self, fs: f64, rng: &mut Rng) -> Result<Vec<f64>> {
        let n = self.plan(fs)?;
        let mut x = Vec::with_capacity(n);
        let holds = (self.min_hold, self.max_hold);
        let levels = (self.min, self.max);
        random_steps(&mut x, n, levels, holds, self.hold_spacing, fs, rng);
        Ok(x)
    }
}

/// One segment of [`RandomSegments`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    /// Length (s), positive.
    pub duration: f64,
    /// Lowest level in this segment (V).
    pub min: f64,
    /// Highest level in this segment (V), at least `min`.
    pub max: f64,
}

/// The thesis's ARARI signal: 1 to 4 segments one after another, each with its own length
/// and level limits, random levels held random times in `[min_hold, max_hold]` (shared by
/// all segments, as the MATLAB tool). A hold is cut at its segment's end and the next
/// segment starts with a fresh draw.
///
/// Defaults: the thesis's random data set, four 2 s segments with limits +-0.5, +-0.33,
/// +-0.4 and [-0.5, 0.167] V (our reading of a garbled formula), holds 0.01-0.1 s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RandomSegments {
    /// The segments, in time order; 1 to 4.
    pub segments: Vec<Segment>,
    /// Shortest hold (s); at least one sample.
    pub min_hold: f64,
    /// Longest hold (s), at least `min_hold`.
    pub max_hold: f64,
}

impl Default for RandomSegments {
    fn default() -> Self {
        let seg = |min, max| Segment {
            duration: 2.0,
            min,
            max,
        };
        RandomSegments {
            segments: vec![
                seg(-0.5, 0.5),
                seg(-0.33, 0.33),
                seg(-0.4, 0.4),
                seg(-0.5, 0.167),
            ],
            min_hold: 0.01,
            max_hold: 0.1,
        }
    }
}

impl RandomSegments {
    /// Samples per segment.
    fn plan(&self, fs: f64) -> Result<Vec<usize>> {
        let k = self.segments.len();
        if !(1..=MAX_SEGMENTS).contains(&k) {
            return Err(CoreError::setting(
                "segments",
                format!("needs 1 to {MAX_SEGMENTS} segments, got {k}"),
            ));
        }
        holds(self.min_hold, self.max_hold, fs)?;
        let mut lens = Vec::with_capacity(k);
        for (i, s) in self.segments.iter().enumerate() {
            let name = |f: &str| format!("segments[{i}].{f}");
            limits(&name("min"), s.min, &name("max"), s.max)?;
            lens.push(seconds_to_samples(&name("duration"), s.duration, fs)?);
        }
        total_samples("segments", &lens)?;
        Ok(lens)
    }

    pub(super) fn samples(&self, fs: f64) -> Result<usize> {
        self.plan(fs).map(|lens| lens.iter().sum())
    }

    pub(super) fn generate(&self, fs: f64, rng: &mut Rng) -> Result<Vec<f64>> {
        let lens = self.plan(fs)?;
        let mut x = Vec::with_capacity(lens.iter().sum());
        let holds = (self.min_hold, self.max_hold);
        for (s, &len) in self.segments.iter().zip(&lens) {
            random_steps(
                &mut x,
                len,
                (s.min, s.max),
                holds,
                HoldSpacing::Uniform,
                fs,
                rng,
            );
        }
        Ok(x)
    }
}

/// Checks `min_hold` (at least one sample) and `max_hold >= min_hold`.
fn holds(min_hold: f64, max_hold: f64, fs: f64) -> Result<()> {
    seconds_to_samples("min_hold", min_hold, fs)?;
    positive("max_hold", max_hold)?;
    if min_hold > max_hold {
        return Err(CoreError::setting(
            "min_hold",
            format!("{min_hold} s is above `max_hold` = {max_hold} s"),
        ));
    }
    Ok(())
}

/// Appends `len` samples of random levels in `levels` held random times in `holds` (s).
fn random_steps(
    x: &mut Vec<f64>,
    len: usize,
    levels: (f64, f64),
    holds: (f64, f64),
    spacing: HoldSpacing,
    fs: f64,
    rng: &mut Rng,
) {
    let end = x.len() + len;
    while x.len() < end {
        let seconds = match spacing {
            HoldSpacing::Uniform => draw(rng, holds.0, holds.1),
            HoldSpacing::Log => holds.0 * (holds.1 / holds.0).powf(rng.random::<f64>()),
        };
        // At least one sample, so the loop ends even if rounding went below `min_hold`.
        let hold = ((seconds * fs).round() as usize).max(1);
        let level = draw(rng, levels.0, levels.1);
        x.extend(std::iter::repeat_n(level, hold.min(end - x.len())));
    }
}

/// `lo + (hi - lo) u`, `u` uniform in `[0, 1)`: never panics, unlike an empty range draw.
fn draw(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}
