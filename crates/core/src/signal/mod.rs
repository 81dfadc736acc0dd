//! Excitation signals: the eight kinds of the thesis's `create_i.m` plus a PRBS.
//!
//! A [`SignalSpec`] is plain data (serde, tag `kind`, kebab-case), so a signal can be stored
//! next to the data it excited and regenerated bit for bit from `(spec, fs, seed)`.
//! Sample `n` lies at `t = n / fs`, `n = 0..N`; a duration `T` gives `N = round(T * fs)` samples.
//! Deviations from the MATLAB tool, on purpose: no leading zero sample, time starts at 0, the
//! multi-frequency wave has exactly `round(T * fs)` samples, and a random hold cut by a segment
//! end does not leave zeros in the next segment.

mod chirp;
pub mod design;
mod flags;
mod prbs;
mod random;
mod sines;
mod step;

pub use chirp::Chirp;
pub use flags::{parse_segments, FlagValue, Parameter, WORDS};
pub use prbs::Prbs;
pub use random::{HoldSpacing, RandomHold, RandomSegments, RandomSteps, Segment};
pub use sines::{Multisine, Phase, Sines, SinesMulti};
pub use step::Step;

use crate::error::{positive, CoreError, Result};
use crate::rng::seeded;
use serde::{Deserialize, Serialize};

/// Longest signal accepted (samples): keeps a typo in a duration from allocating gigabytes.
pub const MAX_SAMPLES: usize = 100_000_000;

/// The names accepted by [`SignalSpec::default_for`], in thesis order, PRBS last.
pub const KINDS: [&str; 9] = [
    "sines",
    "sines-multi",
    "multisine",
    "chirp",
    "random-hold",
    "random-steps",
    "random-segments",
    "step",
    "prbs",
];

/// One excitation signal with all its parameters; see each variant's type for fields,
/// units and defaults (the thesis's data sets at 2500 Hz).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum SignalSpec {
    /// Appended single sines.
    Sines(Sines),
    /// Appended single sines, then a multi-frequency wave.
    SinesMulti(SinesMulti),
    /// A sum of sines (the multi-frequency wave).
    Multisine(Multisine),
    /// A linear swept-frequency cosine.
    Chirp(Chirp),
    /// Random levels, each held a fixed time.
    RandomHold(RandomHold),
    /// Random levels, each held a random time.
    RandomSteps(RandomSteps),
    /// Segments of random levels held random times, each segment with its own limits (ARARI).
    RandomSegments(RandomSegments),
    /// A step.
    Step(Step),
    /// A maximum-length pseudo-random binary sequence.
    Prbs(Prbs),
}

impl SignalSpec {
    /// The spec of kind `kind` (a name of [`KINDS`]) with its default parameters, for callers
    /// such as the CLI that start from defaults and override some fields.
    pub fn default_for(kind: &str) -> Result<SignalSpec> {
        Ok(match kind {
            "sines" => SignalSpec::Sines(Sines::default()),
            "sines-multi" => SignalSpec::SinesMulti(SinesMulti::default()),
            "multisine" => SignalSpec::Multisine(Multisine::default()),
            "chirp" => SignalSpec::Chirp(Chirp::default()),
            "random-hold" => SignalSpec::RandomHold(RandomHold::default()),
            "random-steps" => SignalSpec::RandomSteps(RandomSteps::default()),
            "random-segments" => SignalSpec::RandomSegments(RandomSegments::default()),
            "step" => SignalSpec::Step(Step::default()),
            "prbs" => SignalSpec::Prbs(Prbs::default()),
            _ => {
                return Err(CoreError::setting(
                    "kind",
                    format!(
                        "unknown signal kind `{kind}`; expected one of {}",
                        KINDS.join(", ")
                    ),
                ))
            }
        })
    }

    /// The serde tag of this kind, e.g. `"sines-multi"`.
    pub fn kind_name(&self) -> &'static str {
        match self {
            SignalSpec::Sines(_) => KINDS[0],
            SignalSpec::SinesMulti(_) => KINDS[1],
            SignalSpec::Multisine(_) => KINDS[2],
            SignalSpec::Chirp(_) => KINDS[3],
            SignalSpec::RandomHold(_) => KINDS[4],
            SignalSpec::RandomSteps(_) => KINDS[5],
            SignalSpec::RandomSegments(_) => KINDS[6],
            SignalSpec::Step(_) => KINDS[7],
            SignalSpec::Prbs(_) => KINDS[8],
        }
    }

    /// Checks every parameter against the sampling frequency `fs` (Hz); the error names the
    /// offending field.
    pub fn validate(&self, fs: f64) -> Result<()> {
        self.samples(fs).map(|_| ())
    }

    /// The number of samples [`SignalSpec::generate`] gives at `fs` Hz, after the checks of
    /// [`SignalSpec::validate`]: cheap, so that a caller can refuse a long signal before it
    /// is made.
    pub fn samples(&self, fs: f64) -> Result<usize> {
        check_fs(fs)?;
        match self {
            SignalSpec::Sines(s) => s.samples(fs),
            SignalSpec::SinesMulti(s) => s.samples(fs),
            SignalSpec::Multisine(s) => s.samples(fs),
            SignalSpec::Chirp(s) => s.samples(fs),
            SignalSpec::RandomHold(s) => s.samples(fs),
            SignalSpec::RandomSteps(s) => s.samples(fs),
            SignalSpec::RandomSegments(s) => s.samples(fs),
            SignalSpec::Step(s) => s.samples(fs),
            SignalSpec::Prbs(s) => s.samples(fs),
        }
    }

    /// The samples at `fs` Hz. Every random draw comes from `seed`, so equal inputs give
    /// identical output; deterministic kinds ignore the seed.
    pub fn generate(&self, fs: f64, seed: u64) -> Result<Vec<f64>> {
        check_fs(fs)?;
        let mut rng = seeded(seed);
        // Each kind validates its settings before it allocates anything.
        let x = match self {
            SignalSpec::Sines(s) => s.generate(fs)?,
            SignalSpec::SinesMulti(s) => s.generate(fs)?,
            SignalSpec::Multisine(s) => s.generate(fs, &mut rng)?,
            SignalSpec::Chirp(s) => s.generate(fs)?,
            SignalSpec::RandomHold(s) => s.generate(fs, &mut rng)?,
            SignalSpec::RandomSteps(s) => s.generate(fs, &mut rng)?,
            SignalSpec::RandomSegments(s) => s.generate(fs, &mut rng)?,
            SignalSpec::Step(s) => s.generate(fs)?,
            SignalSpec::Prbs(s) => s.generate(fs, &mut rng)?,
        };
        // Finite settings can still overflow (e.g. a sum of huge amplitudes).
        if x.iter().any(|v| !v.is_finite()) {
            return Err(CoreError::Numerical(format!(
                "{} signal has non-finite samples; reduce the amplitudes",
                self.kind_name()
            )));
        }
        Ok(x)
    }
}

fn check_fs(fs: f64) -> Result<()> {
    if fs.is_finite() && fs > 0.0 {
        Ok(())
    } else {
        Err(CoreError::setting(
            "fs",
            format!("must be finite and positive, got {fs}"),
        ))
    }
}

/// `v` if finite.
fn finite(field: &str, v: f64) -> Result<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(CoreError::setting(
            field,
            format!("must be finite, got {v}"),
        ))
    }
}

/// `n` if within `1..=MAX_SAMPLES`.
fn sample_count(field: &str, n: usize) -> Result<usize> {
    if n == 0 {
        Err(CoreError::setting(field, "gives zero samples"))
    } else if n > MAX_SAMPLES {
        Err(CoreError::setting(
            field,
            format!("gives {n} samples, more than the limit {MAX_SAMPLES}"),
        ))
    } else {
        Ok(n)
    }
}

/// Number of samples in `seconds` at `fs`: `round(seconds * fs)`, at least 1 and at most
/// [`MAX_SAMPLES`].
fn seconds_to_samples(field: &str, seconds: f64, fs: f64) -> Result<usize> {
    let s = positive(field, seconds)?;
    let n = (s * fs).round();
    if n > MAX_SAMPLES as f64 {
        return Err(CoreError::setting(
            field,
            format!("{s} s at {fs} Hz exceeds the limit of {MAX_SAMPLES} samples"),
        ));
    }
    // In range, so the cast is exact.
    sample_count(field, n as usize).map_err(|_| {
        CoreError::setting(
            field,
            format!("{s} s at {fs} Hz is shorter than one sample"),
        )
    })
}

/// Sum of piece lengths, rejected above [`MAX_SAMPLES`] (each piece is already at most that,
/// so the sum cannot overflow for fewer than ~10^11 pieces).
fn total_samples(field: &str, pieces: &[usize]) -> Result<usize> {
    let n = pieces.iter().try_fold(0usize, |acc, &p| acc.checked_add(p));
    sample_count(field, n.unwrap_or(usize::MAX))
}

/// `f` if it is a usable sine frequency: `0 < f < fs/2` (a zero-phase sine at exactly fs/2
/// samples to all zeros, so Nyquist itself is excluded).
fn sine_freq(field: &str, f: f64, fs: f64) -> Result<f64> {
    if !(f.is_finite() && f > 0.0) {
        return Err(CoreError::setting(
            field,
            format!("must be finite and positive, got {f} Hz"),
        ));
    }
    if f >= fs / 2.0 {
        return Err(CoreError::setting(
            field,
            format!("{f} Hz is not below the Nyquist frequency {} Hz", fs / 2.0),
        ));
    }
    Ok(f)
}

/// Checks a non-empty frequency list with [`sine_freq`], naming elements `field[i]`.
fn sine_freqs(field: &str, freqs: &[f64], fs: f64) -> Result<()> {
    if freqs.is_empty() {
        return Err(CoreError::setting(field, "needs at least one frequency"));
    }
    for (i, &f) in freqs.iter().enumerate() {
        sine_freq(&format!("{field}[{i}]"), f, fs)?;
    }
    Ok(())
}

/// Checks amplitude limits `min <= max`, both finite.
fn limits(min_field: &str, min: f64, max_field: &str, max: f64) -> Result<()> {
    finite(min_field, min)?;
    finite(max_field, max)?;
    if min > max {
        return Err(CoreError::setting(
            min_field,
            format!("{min} is above `{max_field}` = {max}"),
        ));
    }
    Ok(())
}
