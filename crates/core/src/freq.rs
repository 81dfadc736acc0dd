//! Frequency responses: the empirical transfer function of a record (Welch's H1 estimate) and
//! the exact response of the discretised physics model, so data, networks and physics can be
//! compared on one Bode diagram.
//!
//! Phases are unwrapped along the frequencies in the order given (pass them increasing), so a
//! resonance shows as a 180 degree drop rather than a jump back by 360.

use crate::error::{positive, CoreError, Result};
use crate::gimbal::linear::{Discrete, N_STATES, OUTPUT};
use crate::gimbal::GimbalParams;
use faer::linalg::solvers::Solve;
use faer::{c64, Mat};
use realfft::RealFftPlanner;
use serde::Serialize;
use std::f64::consts::TAU;

/// A frequency response: gain and phase of output over input at each frequency.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrequencyResponse {
    /// Frequency of each point (Hz).
    pub freq_hz: Vec<f64>,
    /// `20 log10 |H|`; `-inf` where the output has no energy.
    pub magnitude_db: Vec<f64>,
    /// Phase of `H` (degrees), unwrapped along the frequencies.
    pub phase_deg: Vec<f64>,
    /// For an estimate from data, the magnitude-squared coherence `|Suy|^2 / (Suu Syy)` in
    /// [0, 1]: near 1 where the output is explained linearly by the input. `None` for an exact
    /// response.
    pub coherence: Option<Vec<f64>>,
}

/// A bin whose input power is below this fraction of the strongest bin's holds no input energy
/// (only rounding or window leakage), so its ratio would be noise over noise: it is dropped.
const NO_ENERGY: f64 = 1e-12;

/// The fewest samples in a segment: two frequency bins above DC.
const MIN_SEGMENT: usize = 4;

/// The H1 estimate `H = Suy / Suu` of the response from `u` to `y` (sampled at `fs` Hz), with
/// its coherence.
///
/// Welch averaging: Hann-windowed segments of `segment` samples (clamped to the record) with
/// 50 % overlap, each with its mean removed so that an offset does not leak into the lowest
/// bins; samples after the last whole segment are not used. Frequencies are the bins
/// `k fs / segment` for `k = 1..=segment / 2`: the DC bin is left out, and so is every bin
/// where the input has no energy. A single segment (a record no longer than `segment`) gives
/// coherence 1 everywhere, which then says nothing.
pub fn empirical_tf(u: &[f64], y: &[f64], fs: f64, segment: usize) -> Result<FrequencyResponse> {
    let n = u.len();
    if n == 0 {
        return Err(CoreError::InvalidData(
            "no samples to estimate a frequency response from".into(),
        ));
    }
    if y.len() != n {
        return Err(CoreError::InvalidData(format!(
            "{n} input samples but {} output samples; they must be aligned",
            y.len()
        )));
    }
    positive("fs", fs)?;
    if segment < MIN_SEGMENT {
        return Err(CoreError::setting(
            "segment",
            format!("must be at least {MIN_SEGMENT} samples, got {segment}"),
        ));
    }
    if n < MIN_SEGMENT {
        return Err(CoreError::InvalidData(format!(
            "{n} samples are too few for a frequency response; at least {MIN_SEGMENT} are needed"
        )));
    }
    for (what, x) in [("input", u), ("output", y)] {
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(CoreError::InvalidData(format!(
                "{what} sample {i} is not finite ({})",
                x[i]
            )));
        }
    }

    let seg = segment.min(n);
    let fft = RealFftPlanner::<f64>::new().plan_fft_forward(seg);
    let window: Vec<f64> = (0..seg)
        .map(|i| 0.5 - 0.5 * (TAU * i as f64 / seg as f64).cos())
        .collect();
    let bins = seg / 2 + 1;
    let mut suu = vec![0.0; bins];
    let mut syy = vec![0.0; bins];
    let mut suy = vec![c64::new(0.0, 0.0); bins];
    let mut buf = fft.make_input_vec();
    let mut scratch = fft.make_scratch_vec();
    let (mut fu, mut fy) = (fft.make_output_vec(), fft.make_output_vec());
    let mut spectrum = |x: &[f64], out: &mut [c64]| {
        let mean = x.iter().sum::<f64>() / seg as f64;
        for ((b, v), w) in buf.iter_mut().zip(x).zip(&window) {
            *b = (v - mean) * w;
        }
        fft.process_with_scratch(&mut buf, out, &mut scratch)
            .expect("buffers come from the plan, so their lengths match");
    };
    for start in (0..welch_segments(n, seg)).map(|i| i * (seg / 2)) {
        spectrum(&u[start..start + seg], &mut fu);
        spectrum(&y[start..start + seg], &mut fy);
        for k in 0..bins {
            suu[k] += fu[k].norm_sqr();
            syy[k] += fy[k].norm_sqr();
            suy[k] += fu[k].conj() * fy[k];
        }
    }

    let peak = suu[1..].iter().fold(0.0_f64, |m, &p| m.max(p));
    let kept: Vec<usize> = (1..bins).filter(|&k| suu[k] > peak * NO_ENERGY).collect();
    if peak == 0.0 || kept.is_empty() {
        return Err(CoreError::InvalidData(
            "the input is constant: it has no energy at any frequency".into(),
        ));
    }
    let h: Vec<c64> = kept.iter().map(|&k| suy[k] / suu[k]).collect();
    let coherence = kept
        .iter()
        .map(|&k| {
            if syy[k] > 0.0 {
                (suy[k].norm_sqr() / (suu[k] * syy[k])).min(1.0)
            } else {
                0.0
            }
        })
        .collect();
    Ok(FrequencyResponse {
        freq_hz: kept.iter().map(|&k| k as f64 * fs / seg as f64).collect(),
        magnitude_db: h.iter().map(|z| 20.0 * z.norm().log10()).collect(),
        phase_deg: unwrapped_deg(&h),
        coherence: Some(coherence),
    })
}

/// How many half-overlapping segments [`empirical_tf`] averages over a record of `len`
/// samples with segments of `segment` (clamped to the record).
fn welch_segments(len: usize, segment: usize) -> usize {
    let seg = segment.min(len);
    if seg < 2 {
        return usize::from(len > 0);
    }
    (len - seg) / (seg / 2) + 1
}

/// The exact response of the traditional model, discretised by zero-order hold at `fs`, from
/// the input voltage to the gyro rate: `H(e^{jwT}) = C (e^{jwT} I - Phi)^-1 Gamma_u`, at each
/// of `freq_hz`. Frequencies at or above Nyquist alias, as the sampled model does. A frequency
/// on a pole (a singular solve) gives non-finite values, which plot as a gap.
pub fn physics_response(params: &GimbalParams, fs: f64, freq_hz: &[f64]) -> FrequencyResponse {
    FrequencyResponse::exact(
        freq_hz.to_vec(),
        &state_response(params, fs, freq_hz, OUTPUT),
    )
}

impl FrequencyResponse {
    /// The exact response `h` at `freq_hz` (increasing), in dB and unwrapped degrees.
    pub fn exact(freq_hz: Vec<f64>, h: &[c64]) -> Self {
        FrequencyResponse {
            freq_hz,
            magnitude_db: h.iter().map(|z| 20.0 * z.norm().log10()).collect(),
            phase_deg: unwrapped_deg(h),
            coherence: None,
        }
    }
}

/// The complex response from the input voltage to state `state` of the traditional model
/// (`x = [I, theta, omega, g, g']`, see [`crate::gimbal::linear`]), discretised by zero-order
/// hold at `fs`, at each of `freq_hz`.
pub fn state_response(params: &GimbalParams, fs: f64, freq_hz: &[f64], state: usize) -> Vec<c64> {
    let d = Discrete::new(params, fs);
    freq_hz
        .iter()
        .map(|&f| {
            let z = c64::from_polar(1.0, TAU * f / fs);
            let a = Mat::<c64>::from_fn(N_STATES, N_STATES, |i, k| {
                let eye = if i == k { z } else { c64::new(0.0, 0.0) };
                eye - c64::new(d.phi[i * N_STATES + k], 0.0)
            });
            let mut x = Mat::<c64>::from_fn(N_STATES, 1, |i, _| c64::new(d.gamma[i * 2], 0.0));
            a.partial_piv_lu().solve_in_place(x.as_mut());
            x[(state, 0)]
        })
        .collect()
}

/// The phases of `h` in degrees, unwrapped: each moved by whole turns to within half a
/// turn of the finite one before.
pub fn unwrapped_deg(h: &[c64]) -> Vec<f64> {
    let mut phase: Vec<f64> = h.iter().map(|z| z.arg().to_degrees()).collect();
    unwrap_deg(&mut phase);
    phase
}

/// Moves each phase (degrees) by whole turns to within half a turn of the one before; a
/// non-finite value is a gap that does not reset the unwrapping.
fn unwrap_deg(phase: &mut [f64]) {
    let mut last: Option<f64> = None;
    for p in phase.iter_mut().filter(|p| p.is_finite()) {
        if let Some(l) = last {
            *p += 360.0 * ((l - *p) / 360.0).round();
        }
        last = Some(*p);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{gaussian, seeded};

    fn deg_diff(a: f64, b: f64) -> f64 {
        let d = (a - b).rem_euclid(360.0);
        d.min(360.0 - d)
    }

    #[test]
    fn welch_estimate_matches_a_first_order_filter() {
        // y(n) = a y(n-1) + b u(n): H(z) = b / (1 - a z^-1), measured with output noise.
        let (a, b, fs) = (0.9, 0.5, 1000.0);
        let mut rng = seeded(7);
        let u: Vec<f64> = (0..1 << 16).map(|_| gaussian(&mut rng)).collect();
        let mut y = vec![0.0; u.len()];
        for n in 0..u.len() {
            y[n] = b * u[n] + if n > 0 { a * y[n - 1] } else { 0.0 };
        }
        let meas: Vec<f64> = y.iter().map(|v| v + 0.01 * gaussian(&mut rng)).collect();
        let r = empirical_tf(&u, &meas, fs, 1024).unwrap();
        assert_eq!(r.freq_hz.len(), 512);
        assert!((r.freq_hz[0] - fs / 1024.0).abs() < 1e-12);
        let coherence = r.coherence.as_ref().unwrap();
        let mut checked = 0;
        for (i, &f) in r.freq_hz.iter().enumerate() {
            if coherence[i] < 0.95 {
                continue;
            }
            let h = c64::new(b, 0.0) / (1.0 - a * c64::from_polar(1.0, -TAU * f / fs));
            let db = 20.0 * h.norm().log10();
            assert!(
                (r.magnitude_db[i] - db).abs() < 0.1,
                "{f} Hz: {} dB, expected {db}",
                r.magnitude_db[i]
            );
            let ph = h.arg().to_degrees();
            assert!(
                deg_diff(r.phase_deg[i], ph) < 1.0,
                "{f} Hz: {} deg, expected {ph}",
                r.phase_deg[i]
            );
            checked += 1;
        }
        assert!(checked > 400, "only {checked} bins with high coherence");
    }

    #[test]
    fn bins_without_input_energy_are_dropped() {
        // Two on-bin sines: the Hann window spreads each over its bin and the two beside it.
        let seg = 64;
        let u: Vec<f64> = (0..seg * 8)
            .map(|n| {
                let t = n as f64 / seg as f64;
                (TAU * 8.0 * t).sin() + 0.5 * (TAU * 16.0 * t).cos()
            })
            .collect();
        let y: Vec<f64> = u.iter().map(|v| 2.0 * v).collect();
        let r = empirical_tf(&u, &y, seg as f64, seg).unwrap();
        assert_eq!(r.freq_hz, [7.0, 8.0, 9.0, 15.0, 16.0, 17.0]);
        for (m, p) in r.magnitude_db.iter().zip(&r.phase_deg) {
            assert!((m - 20.0 * 2f64.log10()).abs() < 1e-9 && p.abs() < 1e-6);
        }
    }

    #[test]
    fn phases_unwrap_across_gaps() {
        let mut wrapped = [170.0, -170.0, f64::NAN, 150.0, -40.0];
        unwrap_deg(&mut wrapped);
        assert_eq!(wrapped[..2], [170.0, 190.0]);
        assert!(wrapped[2].is_nan());
        assert_eq!(wrapped[3..], [150.0, 320.0]);
        assert_eq!(welch_segments(100, 1000), 1);
        assert_eq!(welch_segments(8192, 1024), 15);
    }

    #[test]
    fn bad_input_is_refused_with_a_reason() {
        let u = [1.0, -1.0, 0.5, 0.2, -0.3];
        let err = |u: &[f64], y: &[f64], fs, seg| empirical_tf(u, y, fs, seg).unwrap_err();
        assert!(err(&[], &[], 1.0, 8).to_string().contains("no samples"));
        assert!(err(&u, &u[..4], 1.0, 8).to_string().contains("aligned"));
        assert!(err(&u[..3], &u[..3], 1.0, 8)
            .to_string()
            .contains("too few"));
        assert!(err(&u, &u, 0.0, 8).to_string().contains("`fs`"));
        assert!(err(&u, &u, 1.0, 2).to_string().contains("`segment`"));
        let bad = [1.0, f64::NAN, 0.5, 0.2, -0.3];
        assert!(err(&u, &bad, 1.0, 8)
            .to_string()
            .contains("output sample 1"));
        assert!(err(&[2.0; 5], &u, 1.0, 8).to_string().contains("constant"));
    }

    #[test]
    fn physics_response_at_low_frequency_is_the_static_gain_differentiated() {
        // Far below the resonance the angle follows the static gain, so the rate is
        // j w times it: the gain grows with w and the rate leads the voltage by 90 degrees.
        let p = GimbalParams::thesis_computed();
        let f = 0.01;
        let r = physics_response(&p, 2500.0, &[f]);
        let expected = 20.0 * (TAU * f * p.static_angle_gain()).log10();
        assert!((r.magnitude_db[0] - expected).abs() < 0.01, "{r:?}");
        assert!((r.phase_deg[0] - 90.0).abs() < 0.1, "{r:?}");
    }

    #[test]
    fn physics_response_matches_a_simulated_sine() {
        let p = GimbalParams::thesis_computed();
        let (fs, f, amp) = (2500.0, 3.0, 0.5);
        let r = physics_response(&p, fs, &[f]);
        // 200 s lets the lightly damped transient (time constant about 18 s) die out; the
        // last 3 s hold exactly 9 periods, over which sine and cosine are orthogonal.
        let n = (200.0 * fs) as usize;
        let u: Vec<f64> = (0..n)
            .map(|i| amp * (TAU * f * i as f64 / fs).sin())
            .collect();
        let rest = crate::gimbal::linear::rest_state(&p);
        let states = Discrete::new(&p, fs).simulate(rest, &u);
        let tail = (3.0 * fs) as usize;
        let (mut s, mut c) = (0.0, 0.0);
        for (i, x) in states.iter().enumerate().skip(n - tail) {
            let w = TAU * f * i as f64 / fs;
            s += x[OUTPUT] * w.sin();
            c += x[OUTPUT] * w.cos();
        }
        let (s, c) = (2.0 * s / tail as f64, 2.0 * c / tail as f64);
        let gain = s.hypot(c) / amp;
        let phase = c.atan2(s).to_degrees();
        let expected_gain = 10f64.powf(r.magnitude_db[0] / 20.0);
        assert!(
            (gain / expected_gain - 1.0).abs() < 0.01,
            "gain {gain}, response {expected_gain}"
        );
        assert!(
            deg_diff(phase, r.phase_deg[0]) < 1.0,
            "phase {phase}, response {}",
            r.phase_deg[0]
        );
    }

    #[test]
    fn physics_phase_is_unwrapped_through_the_resonance() {
        let p = GimbalParams::thesis_computed();
        let freqs: Vec<f64> = (0..200).map(|i| 0.1 * 1.03f64.powi(i)).collect();
        let r = physics_response(&p, 2500.0, &freqs);
        for w in r.phase_deg.windows(2) {
            assert!((w[1] - w[0]).abs() < 180.0, "{w:?}");
        }
        // +90 below the resonance, -90 just above it (before the gyro and coil lags).
        assert!((r.phase_deg[0] - 90.0).abs() < 1.0);
        let above = freqs.iter().position(|&f| f > 5.0).unwrap();
        assert!(
            (r.phase_deg[above] + 90.0).abs() < 10.0,
            "{}",
            r.phase_deg[above]
        );
    }
}
