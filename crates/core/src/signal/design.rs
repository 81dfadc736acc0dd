//! Excitation designed to fit a safety envelope: a broadband signal scaled so that the
//! predicted angle stays inside `max_angle`, and the input inside the device's |u| and slew
//! limits, while its power in the band is as large as its shape allows.
//!
//! Two shapes. A random-phase multisine on the record's own frequency grid (every line a whole
//! number of periods), its phases optimised for a low crest factor of the *predicted angle*,
//! the quantity the envelope limits: a lower angle peak per unit of input power lets the whole
//! signal be scaled up. Or log-spaced random holds. Either way the scale is found by bisection
//! on the predictor itself (the nonlinear twin, or a model), so the envelope holds for the
//! signal written, not for a linear approximation of it.
//!
//! The optimisation needs the small-signal angle response at each line: the caller gives it
//! (the plant's linear core, exactly), or it is estimated from the predictor on three periods
//! of a flat multisine already scaled to the envelope, from the last period's sample-to-sample
//! angle steps, which a rate model's integration drift does not touch.

use crate::error::{positive, CoreError, Result};
use crate::signal::{seconds_to_samples, HoldSpacing, RandomSteps};
use faer::c64;
use rand::RngExt;
use realfft::RealFftPlanner;
use serde::Serialize;
use std::f64::consts::{PI, TAU};

/// How the signal is built before it is scaled to the envelope.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Shape {
    /// A random-phase multisine, crest factor of the predicted angle optimised.
    Multisine,
    /// Random levels held log-uniform times between `1 / (2 hi)` and `1 / (2 lo)`.
    Holds,
}

/// The multisine's amplitude at each line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Spectrum {
    /// The same input amplitude on every line.
    Flat,
    /// Flat, except that a line whose angle response is above the band's lowest line's (a
    /// resonance) is lowered until its angle is no larger than that line's: a lightly damped
    /// mode then no longer sets the scale of the whole signal.
    Limited,
}

/// What to design.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DesignSpec {
    /// The band `(lo, hi)` (Hz) to put the power in.
    pub band: (f64, f64),
    /// Length (s).
    pub duration: f64,
    /// Multisine or holds.
    pub shape: Shape,
    /// Used by [`Shape::Multisine`].
    pub spectrum: Spectrum,
    /// The largest |angle| (rad) the predicted run may reach.
    pub max_angle: f64,
    /// The largest |u| (V).
    pub u_max: f64,
    /// The largest slew (V/s), from 0 V before the first sample; infinite for none.
    pub slew_max: f64,
    /// Raised-cosine fade in and out (s), so the record starts and ends at 0 V.
    pub fade: f64,
    /// Phase-optimisation sweeps (multisine).
    pub iterations: usize,
    /// Seed of the phases or the holds.
    pub seed: u64,
}

/// The limit that stopped the scaling.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Bound {
    /// The predicted angle reached the envelope.
    Angle,
    /// The peak input reached the |u| limit first.
    Input,
    /// A sample-to-sample step reached the slew limit first.
    Slew,
}

/// A designed signal and what the predictor says of it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Design {
    /// The input (V), `round(duration fs)` samples.
    #[serde(skip)]
    pub u: Vec<f64>,
    /// The limit that set the scale.
    pub bound: Bound,
    /// The predicted peak |angle| (rad).
    pub peak_angle: f64,
    /// The sample where the peak angle occurs.
    pub peak_angle_sample: usize,
    /// Mean power (V^2) of the input in the band.
    pub band_power: f64,
    /// Mean power (V^2) of the input.
    pub power: f64,
    /// Peak |u| (V).
    pub peak_u: f64,
    /// Crest factor of the input, `peak / rms`.
    pub crest_factor: f64,
    /// The largest slew (V/s), from 0 V before the first sample.
    pub slew: f64,
    /// Excited lines (multisine), else 0.
    pub lines: usize,
}

/// Bisection steps on the scale: 2^-40 of the upper bound.
const BISECTIONS: usize = 40;

/// Clipping level of each phase-optimisation sweep, as a share of the present peak.
const CLIP: f64 = 0.85;

/// The multisine's lines for `n` samples at `fs`: the bins `k` with `lo <= k fs / n <= hi`,
/// `0 < k < n / 2`, and their frequencies (Hz).
pub fn lines(n: usize, fs: f64, (lo, hi): (f64, f64)) -> (Vec<usize>, Vec<f64>) {
    let df = fs / n as f64;
    let ks: Vec<usize> = (1..n.div_ceil(2))
        .filter(|&k| {
            let f = k as f64 * df;
            f >= lo * (1.0 - 1e-12) && f <= hi * (1.0 + 1e-12)
        })
        .collect();
    let f = ks.iter().map(|&k| k as f64 * df).collect();
    (ks, f)
}

impl DesignSpec {
    /// Checks the settings; the error names the field.
    fn check(&self, fs: f64) -> Result<usize> {
        let (lo, hi) = self.band;
        positive("band", lo)?;
        if !(hi.is_finite() && hi > lo) {
            return Err(CoreError::setting(
                "band",
                format!("{lo}:{hi} Hz: the upper edge must be finite and above the lower"),
            ));
        }
        if hi >= fs / 2.0 {
            return Err(CoreError::setting(
                "band",
                format!("{hi} Hz is not below the Nyquist frequency {} Hz", fs / 2.0),
            ));
        }
        positive("max_angle", self.max_angle)?;
        positive("u_max", self.u_max)?;
        if self.slew_max.is_nan() || self.slew_max <= 0.0 {
            return Err(CoreError::setting(
                "slew_max",
                format!("must be positive, got {}", self.slew_max),
            ));
        }
        let n = seconds_to_samples("duration", self.duration, fs)?;
        if lo * self.duration < 1.0 {
            return Err(CoreError::setting(
                "band",
                format!(
                    "{lo} Hz is below one period in {} s; lengthen the record or raise the band's lower edge",
                    self.duration
                ),
            ));
        }
        if !(self.fade.is_finite() && self.fade >= 0.0 && 2.0 * self.fade < self.duration) {
            return Err(CoreError::setting(
                "fade",
                format!(
                    "{} s: must be at least 0 and under half the duration",
                    self.fade
                ),
            ));
        }
        if self.shape == Shape::Multisine && lines(n, fs, self.band).0.is_empty() {
            return Err(CoreError::setting(
                "band",
                format!(
                    "holds no line of a {} s record (spacing {} Hz)",
                    self.duration,
                    1.0 / self.duration
                ),
            ));
        }
        Ok(n)
    }
}

/// Designs the signal at `fs` Hz. `angle` predicts the angle (rad) for an input; `response`
/// is the small-signal angle response (rad/V) at the frequencies of [`lines`], estimated
/// from `angle` when `None`.
pub fn design(
    spec: &DesignSpec,
    fs: f64,
    response: Option<&[c64]>,
    angle: &mut dyn FnMut(&[f64]) -> Result<Vec<f64>>,
) -> Result<Design> {
    let n = spec.check(fs)?;
    let mut rng = crate::rng::seeded(spec.seed);
    let (shape, n_lines) = match spec.shape {
        Shape::Holds => {
            let (lo, hi) = spec.band;
            let holds = RandomSteps {
                min: -1.0,
                max: 1.0,
                min_hold: (0.5 / hi).max(1.0 / fs),
                max_hold: (0.5 / lo).min(spec.duration),
                hold_spacing: HoldSpacing::Log,
                duration: spec.duration,
            }
            .generate(fs, &mut rng)?;
            (holds, 0)
        }
        Shape::Multisine => {
            let (bins, freqs) = lines(n, fs, spec.band);
            let phases: Vec<f64> = bins.iter().map(|_| TAU * rng.random::<f64>()).collect();
            let g = match response {
                Some(g) if g.len() == bins.len() => g.to_vec(),
                Some(g) => {
                    return Err(CoreError::setting(
                        "response",
                        format!("{} values for {} lines", g.len(), bins.len()),
                    ))
                }
                None => {
                    // Probed at the level a flat design reaches, in its periodic form.
                    let flat = multisine(n, &bins, &vec![1.0; bins.len()], &phases);
                    let shape = faded(flat.clone(), spec.fade, fs);
                    let level = scale_to_envelope(spec, fs, shape, angle)?.peak_u;
                    let probe: Vec<f64> = flat.iter().map(|v| v * level).collect();
                    estimate_response(&probe, n, &bins, angle)?
                }
            };
            let amplitude = amplitudes(spec.spectrum, &g);
            if let Some(k) = (0..g.len()).find(|&k| !(g[k].norm() > 0.0 && g[k].norm().is_finite()))
            {
                return Err(CoreError::Numerical(format!(
                    "the angle response at {} Hz is {}: the predictor does not respond there",
                    freqs[k], g[k]
                )));
            }
            let psi = angle_phases(n, &bins, &amplitude, &g, phases, spec.iterations);
            let input_phases: Vec<f64> = psi.iter().zip(&g).map(|(p, g)| p - g.arg()).collect();
            (multisine(n, &bins, &amplitude, &input_phases), bins.len())
        }
    };
    let mut d = scale_to_envelope(spec, fs, faded(shape, spec.fade, fs), angle)?;
    d.lines = n_lines;
    Ok(d)
}

/// `sum_k a_k cos(2 pi k n / len + phi_k)`, normalised to a peak of 1.
fn multisine(len: usize, bins: &[usize], a: &[f64], phases: &[f64]) -> Vec<f64> {
    let mut spectrum = vec![c64::new(0.0, 0.0); len / 2 + 1];
    for ((&k, &a), &p) in bins.iter().zip(a).zip(phases) {
        spectrum[k] = c64::from_polar(a, p);
    }
    let x = inverse(spectrum, len);
    let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    x.into_iter().map(|v| v / peak).collect()
}

fn inverse(mut spectrum: Vec<c64>, len: usize) -> Vec<f64> {
    let ifft = RealFftPlanner::<f64>::new().plan_fft_inverse(len);
    let mut x = vec![0.0; len];
    ifft.process(&mut spectrum, &mut x)
        .expect("the buffers have the planned lengths");
    x
}

fn forward(x: &[f64]) -> Vec<c64> {
    let fft = RealFftPlanner::<f64>::new().plan_fft_forward(x.len());
    let mut input = x.to_vec();
    let mut spectrum = fft.make_output_vec();
    fft.process(&mut input, &mut spectrum)
        .expect("the buffers have the planned lengths");
    spectrum
}

/// The line amplitudes of `spectrum` for angle responses `g`.
fn amplitudes(spectrum: Spectrum, g: &[c64]) -> Vec<f64> {
    match spectrum {
        Spectrum::Flat => vec![1.0; g.len()],
        Spectrum::Limited => {
            let reference = g[0].norm();
            g.iter().map(|g| (reference / g.norm()).min(1.0)).collect()
        }
    }
}

/// Phases of the angle's lines that give it a low crest factor: clip the angle's peaks, keep
/// the clipped signal's phases and the lines' own magnitudes, repeat (the clipping algorithm
/// of Van der Ouderaa, Schoukens and Renneboog, 1988), keeping the best sweep.
fn angle_phases(
    len: usize,
    bins: &[usize],
    a: &[f64],
    g: &[c64],
    mut psi: Vec<f64>,
    iterations: usize,
) -> Vec<f64> {
    let magnitude: Vec<f64> = a.iter().zip(g).map(|(a, g)| a * g.norm()).collect();
    let mut best = (f64::INFINITY, psi.clone());
    for _ in 0..=iterations {
        let theta = multisine(len, bins, &magnitude, &psi);
        let rms = (theta.iter().map(|v| v * v).sum::<f64>() / len as f64).sqrt();
        // Normalised to a peak of 1, so the crest factor is 1 / rms.
        if 1.0 / rms < best.0 {
            best = (1.0 / rms, psi.clone());
        }
        let clipped: Vec<f64> = theta.iter().map(|v| v.clamp(-CLIP, CLIP)).collect();
        let spectrum = forward(&clipped);
        psi = bins.iter().map(|&k| spectrum[k].arg()).collect();
    }
    best.1
}

/// The angle response (rad/V) at `bins` of a `len`-sample period, estimated from `angle` on
/// three periods of `probe` (one period, `len` samples; the first faded in) less its
/// response to no input, from the last period's sample-to-sample angle steps: `Theta_k = D_k / (1 - e^{-j w_k})`, so a constant drift of
/// the angle (a rate model's offset, integrated) falls on DC alone.
pub fn estimate_response(
    probe: &[f64],
    len: usize,
    bins: &[usize],
    angle: &mut dyn FnMut(&[f64]) -> Result<Vec<f64>>,
) -> Result<Vec<c64>> {
    // Faded in over the first period, so that the start rings the predictor's modes little.
    let three: Vec<f64> = probe
        .iter()
        .cycle()
        .take(3 * len)
        .enumerate()
        .map(|(n, v)| v * 0.5 * (1.0 - (PI * (n as f64 / len as f64).min(1.0)).cos()))
        .collect();
    // Less the response to no input: the settling from the predictor's own start (the
    // twin's bias torque rings its lightly damped mode for a minute) is no part of the
    // response to the probe.
    let free = angle(&vec![0.0; 3 * len])?;
    let theta: Vec<f64> = angle(&three)?
        .iter()
        .zip(&free)
        .map(|(a, f)| a - f)
        .collect();
    let steps: Vec<f64> = (2 * len..3 * len)
        .map(|n| theta[n] - theta[n - 1])
        .collect();
    let d = forward(&steps);
    let u = forward(&three[2 * len..]);
    Ok(bins
        .iter()
        .map(|&k| {
            let w = TAU * k as f64 / len as f64;
            d[k] / (u[k] * (c64::new(1.0, 0.0) - c64::from_polar(1.0, -w)))
        })
        .collect())
}

/// `x` with a raised-cosine fade of `seconds` at both ends.
fn faded(mut x: Vec<f64>, seconds: f64, fs: f64) -> Vec<f64> {
    let m = ((seconds * fs).round() as usize).min(x.len() / 2);
    let len = x.len();
    for i in 0..m {
        let w = 0.5 * (1.0 - (PI * i as f64 / m as f64).cos());
        x[i] *= w;
        x[len - 1 - i] *= w;
    }
    x
}

/// The largest |u| step from 0 V on, times `fs` (V/s): the slew a device at rest sees.
pub fn slew(x: &[f64], fs: f64) -> f64 {
    let mut prev = 0.0;
    x.iter().fold(0.0f64, |m, &v| {
        let s = (v - prev).abs();
        prev = v;
        m.max(s)
    }) * fs
}

/// The largest |value| and its index (0 and 0 for an empty slice).
pub fn peak(x: &[f64]) -> (usize, f64) {
    x.iter()
        .map(|v| v.abs())
        .enumerate()
        .fold((0, 0.0), |b, (n, a)| if a > b.1 { (n, a) } else { b })
}

/// `shape` scaled as far as the envelope and the limits allow, by bisection on the
/// predicted angle: every scale tried below the result kept the angle inside.
fn scale_to_envelope(
    spec: &DesignSpec,
    fs: f64,
    shape: Vec<f64>,
    angle: &mut dyn FnMut(&[f64]) -> Result<Vec<f64>>,
) -> Result<Design> {
    let top = peak(&shape).1;
    let shape: Vec<f64> = shape.iter().map(|v| v / top).collect();
    let unit_slew = slew(&shape, fs);
    let (hi, limit) = if spec.u_max * unit_slew > spec.slew_max {
        (spec.slew_max / unit_slew, Bound::Slew)
    } else {
        (spec.u_max, Bound::Input)
    };
    let scaled = |s: f64| shape.iter().map(|v| v * s).collect::<Vec<f64>>();
    let rest = peak(&angle(&scaled(0.0))?);
    let at_rest = rest.1;
    // A predictor that fails at a scale (a model that diverges) has left the envelope there.
    let mut inside = |s: f64| {
        let p = angle(&scaled(s)).map(|a| peak(&a));
        p.ok().filter(|&(_, a)| a <= spec.max_angle)
    };

    if at_rest > spec.max_angle {
        return Err(CoreError::setting(
            "max_angle",
            format!(
                "{} rad: the predictor rests at {at_rest} rad with no input, already outside",
                spec.max_angle
            ),
        ));
    }
    let (scale, bound, (sample, peak_angle)) = match inside(hi) {
        Some(p) => (hi, limit, p),
        None => {
            let (mut lo, mut up) = (0.0, hi);
            let mut at_lo = rest;
            for _ in 0..BISECTIONS {
                let mid = 0.5 * (lo + up);
                match inside(mid) {
                    Some(p) => (lo, at_lo) = (mid, p),
                    None => up = mid,
                }
            }
            (lo, Bound::Angle, at_lo)
        }
    };
    let u = scaled(scale);
    let len = u.len();
    let spectrum = forward(&u);
    let (lo, hi) = spec.band;
    let df = fs / len as f64;
    // One-sided periodogram: `2 |X_k|^2 / N^2` per bin, the DC and Nyquist bins once.
    let bin_power = |k: usize| {
        let w = if k == 0 || 2 * k == len { 1.0 } else { 2.0 };
        w * spectrum[k].norm_sqr() / (len * len) as f64
    };
    let band_power = (1..spectrum.len())
        .filter(|&k| (lo..=hi).contains(&(k as f64 * df)))
        .map(bin_power)
        .sum();
    let power = u.iter().map(|v| v * v).sum::<f64>() / len as f64;
    let peak_u = peak(&u).1;
    Ok(Design {
        bound,
        peak_angle,
        peak_angle_sample: sample,
        band_power,
        power,
        peak_u,
        crest_factor: peak_u / power.sqrt(),
        slew: slew(&u, fs),
        lines: 0,
        u,
    })
}
