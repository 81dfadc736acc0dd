//! The seven data sets of the thesis (THESIS.md section 2), excited by their signals and
//! measured on the twin at 2500 Hz.
//!
//! Details the thesis leaves open are fixed here: the multi-frequency wave's frequencies
//! (5, 15, 20, 30, 40, 50 Hz, our reading) and the random set's holds (10-100 ms) are the
//! defaults of [`Multisine`] and [`RandomSegments`]. Seeds: set `k` (0-based, in the order of
//! [`NAMES`]) draws its signal from `seed * 1000 + 10 k` and its noise from that plus 1, so
//! every set is reproducible from `--seed` alone and no two share a stream.
//!
//! Note: the random set's holds pump the lightly damped resonance; on the default twin its
//! peak angle over 30 seeds ranged 0.06-0.19 rad, so for most seeds it touches the 0.1 rad
//! stops, while the other six stay clear.

use super::sim::{simulate, TwinRun};
use super::twin::TwinParams;
use crate::error::{CoreError, Result};
use crate::signal::{Chirp, Multisine, RandomSegments, SignalSpec, Sines, SinesMulti, Step};
use rayon::prelude::*;

/// Sample rate of every thesis data set (Hz).
pub const FS: f64 = 2500.0;

/// File stems of the sets, in the thesis's order.
pub const NAMES: [&str; 7] = [
    "sine5",
    "sine35",
    "multifreq",
    "sines_multi",
    "chirp",
    "random",
    "step",
];

/// The excitation of set `name` (one of [`NAMES`]).
pub fn spec(name: &str) -> Option<SignalSpec> {
    Some(match name {
        "sine5" => SignalSpec::Sines(Sines::default()),
        "sine35" => SignalSpec::Sines(Sines {
            freqs: vec![35.0],
            seconds_per_sine: Some(12.0),
            ..Sines::default()
        }),
        "multifreq" => SignalSpec::Multisine(Multisine::default()),
        "sines_multi" => SignalSpec::SinesMulti(SinesMulti::default()),
        "chirp" => SignalSpec::Chirp(Chirp::default()),
        "random" => SignalSpec::RandomSegments(RandomSegments::default()),
        "step" => SignalSpec::Step(Step::default()),
        _ => return None,
    })
}

/// One generated set.
#[derive(Debug, Clone)]
pub struct ThesisSet {
    /// The set's file stem, one of [`NAMES`].
    pub name: &'static str,
    /// Input voltage (V).
    pub u: Vec<f64>,
    /// The twin's response to `u`.
    pub run: TwinRun,
}

/// The seed of set `k`'s signal; its noise uses this plus 1.
pub fn set_seed(seed: u64, k: usize) -> u64 {
    seed.wrapping_mul(1000).wrapping_add(10 * k as u64)
}

/// All seven sets on the twin `params` at [`FS`], simulated in parallel (each set has its
/// own seeds, so the result does not depend on the thread count).
pub fn thesis_sets(params: &TwinParams, seed: u64) -> Result<Vec<ThesisSet>> {
    (0..NAMES.len())
        .into_par_iter()
        .map(|k| thesis_set(params, seed, k))
        .collect()
}

/// Set `k` of [`NAMES`] on the twin `params` at [`FS`], as [`thesis_sets`] makes it.
pub fn thesis_set(params: &TwinParams, seed: u64, k: usize) -> Result<ThesisSet> {
    let name = *NAMES
        .get(k)
        .ok_or_else(|| CoreError::setting("set", format!("{k}: there are {} sets", NAMES.len())))?;
    let s = set_seed(seed, k);
    // Every name of NAMES has a spec.
    let u = spec(name).map_or(Ok(Vec::new()), |sp| sp.generate(FS, s))?;
    let run = simulate(params, &u, FS, s.wrapping_add(1))?;
    Ok(ThesisSet { name, u, run })
}

/// Index of set `name` in [`NAMES`].
pub fn set_index(name: &str) -> Option<usize> {
    NAMES.iter().position(|n| *n == name)
}
