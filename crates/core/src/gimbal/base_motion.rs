//! Base motion for the twin ([`super::simulate_moving`]): the inertial rate of the airframe
//! the gimbal is mounted on.
//!
//! [`helicopter`] is a built-in spectrum: the main rotor's harmonics, the tail rotor's blade
//! passage and the airframe's broadband low-frequency motion. The thesis gives no numbers;
//! these are plausible for a light four-bladed helicopter and are stated at each constant,
//! so that a user with a measured spectrum replaces them with a base-motion file.

use crate::error::{CoreError, Result};
use crate::rng::seeded;
use rand::RngExt;
use std::f64::consts::TAU;

/// Main rotor speed (Hz): 330 rpm.
pub const MAIN_ROTOR_HZ: f64 = 5.5;
/// Main rotor blades: the blade-passage (4/rev) vibration dominates the airframe's.
pub const MAIN_BLADES: f64 = 4.0;
/// Tail rotor blade-passage frequency (Hz).
pub const TAIL_PASSAGE_HZ: f64 = 80.0;
/// Amplitudes (rad/s) of the 1/rev (imbalance), 4/rev, 8/rev and tail-rotor lines.
pub const LINES: [(f64, f64); 4] = [
    (MAIN_ROTOR_HZ, 2e-3),
    (MAIN_ROTOR_HZ * MAIN_BLADES, 5e-3),
    (2.0 * MAIN_ROTOR_HZ * MAIN_BLADES, 2e-3),
    (TAIL_PASSAGE_HZ, 1e-3),
];
/// The airframe's broadband motion (gusts, the pilot's corrections): a random-phase
/// multisine with lines every 0.1 Hz over this band (Hz) ...
pub const BROADBAND_HZ: (f64, f64) = (0.2, 10.0);
/// ... and this RMS rate (rad/s) in all.
pub const BROADBAND_RMS: f64 = 0.01;

/// `duration` s of the built-in helicopter base rate (rad/s) at `fs` Hz, the broadband
/// phases and the lines' phases drawn from `seed`.
pub fn helicopter(duration: f64, fs: f64, seed: u64) -> Result<Vec<f64>> {
    if !(duration.is_finite() && duration > 0.0 && fs.is_finite() && fs > 0.0) {
        return Err(CoreError::setting(
            "base-motion",
            format!("needs a positive duration and rate, got {duration} s at {fs} Hz"),
        ));
    }
    let mut rng = seeded(seed);
    let (lo, hi) = BROADBAND_HZ;
    let count = ((hi - lo) / 0.1).round() as usize + 1;
    // Each of `count` sines of amplitude a has RMS a / sqrt 2.
    let a = BROADBAND_RMS * (2.0 / count as f64).sqrt();
    let mut sines: Vec<(f64, f64, f64)> = (0..count)
        .map(|k| (lo + 0.1 * k as f64, a, rng.random_range(0.0..TAU)))
        .collect();
    sines.extend(
        LINES
            .iter()
            .map(|&(f, amp)| (f, amp, rng.random_range(0.0..TAU))),
    );
    let n = (duration * fs).round() as usize;
    Ok((0..n)
        .map(|i| {
            let t = i as f64 / fs;
            sines
                .iter()
                .map(|(f, amp, phase)| amp * (TAU * f * t + phase).sin())
                .sum()
        })
        .collect())
}
