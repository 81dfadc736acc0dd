//! The rate loop closed on the twin at its sample rate, and its margins measured there.

use super::{margins_of, ControllerState, Margins};
use crate::error::{CoreError, Result};
use crate::gimbal::{Player, TwinParams};
use crate::rng::seeded;
use faer::c64;
use rand::RngExt;
use std::f64::consts::TAU;

/// What closes the loop: each sample, from the command and the gyro's reading, the
/// amplifier input to hold over the sample.
pub trait Regulator {
    /// The sample rate it runs at (Hz).
    fn fs(&self) -> f64;
    /// The output for this sample's command `r` and measurement `y`.
    fn control(&mut self, r: f64, y: f64) -> f64;
}

impl Regulator for ControllerState {
    fn fs(&self) -> f64 {
        self.controller().fs()
    }
    fn control(&mut self, r: f64, y: f64) -> f64 {
        self.step(r - y)
    }
}

/// What the closed loop runs with. `base_rate`, `command` and `injection` are per sample
/// (an empty one is zero); the run is as long as the longest.
#[derive(Debug, Clone)]
pub struct LoopSpec<'a> {
    /// The plant the loop is judged on.
    pub twin: &'a TwinParams,
    /// The base's inertial rate (rad/s).
    pub base_rate: &'a [f64],
    /// The commanded inertial rate (rad/s).
    pub command: &'a [f64],
    /// A signal added to the controller's output (V): an excitation for measuring the loop.
    pub injection: &'a [f64],
    /// Seed of the twin's sensor noise.
    pub seed: u64,
}

/// A closed-loop run.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopRun {
    /// The measured gyro rate (rad/s).
    pub y: Vec<f64>,
    /// The true inertial rate (rad/s).
    pub inertial_rate: Vec<f64>,
    /// The controller's output (V).
    pub control: Vec<f64>,
    /// The amplifier's input, the controller's output plus the injection (V).
    pub input: Vec<f64>,
    /// RMS of the true inertial rate less the command (rad/s).
    pub rate_error_rms: f64,
    /// Line-of-sight jitter: RMS of the inertial angle about its straight-line trend (rad).
    pub jitter_rad: f64,
    /// Share of the samples whose input is past what the amplifier passes unclipped.
    pub saturation_share: f64,
}

/// Runs the loop: at each sample the gyro is read, the regulator's output for the command
/// and the reading (plus the injection) is held over the sample.
pub fn closed_loop(spec: &LoopSpec, regulator: &mut dyn Regulator) -> Result<LoopRun> {
    let fs = regulator.fs();
    let n = spec
        .base_rate
        .len()
        .max(spec.command.len())
        .max(spec.injection.len());
    if n == 0 {
        return Err(CoreError::setting(
            "duration",
            "the loop needs at least one sample",
        ));
    }
    let at = |v: &[f64], i: usize| v.get(i).copied().unwrap_or(0.0);
    let mut player = Player::new(spec.twin, fs, spec.seed)?;
    let limit = spec.twin.unclipped_input().unwrap_or(f64::INFINITY);
    let mut run = LoopRun {
        y: Vec::with_capacity(n),
        inertial_rate: Vec::with_capacity(n),
        control: Vec::with_capacity(n),
        input: Vec::with_capacity(n),
        rate_error_rms: 0.0,
        jitter_rad: 0.0,
        saturation_share: 0.0,
    };
    let (mut sse, mut saturated) = (0.0, 0usize);
    for i in 0..n {
        let r = player.read_on(at(spec.base_rate, i))?;
        let v = regulator.control(at(spec.command, i), r.y);
        let u = v + at(spec.injection, i);
        if !u.is_finite() {
            return Err(CoreError::Numerical(format!(
                "the loop diverged at sample {i}: the controller's output is {u}"
            )));
        }
        saturated += usize::from(u.abs() > limit);
        player.hold(u);
        sse += (r.inertial_rate - at(spec.command, i)).powi(2);
        run.y.push(r.y);
        run.inertial_rate.push(r.inertial_rate);
        run.control.push(v);
        run.input.push(u);
    }
    run.rate_error_rms = (sse / n as f64).sqrt();
    run.saturation_share = saturated as f64 / n as f64;
    let los = line_of_sight(&run.inertial_rate, fs);
    run.jitter_rad = (los.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
    Ok(run)
}

/// The line of sight's inertial angle (rad) from the inertial `rate` sampled at `fs`, about
/// its least-squares straight line (a steady drift is no jitter): the running integral by
/// the rectangle rule (the rate held over each sample, as the twin holds the base's).
pub fn line_of_sight(rate: &[f64], fs: f64) -> Vec<f64> {
    let angle: Vec<f64> = rate
        .iter()
        .scan(0.0, |angle, &w| {
            *angle += w / fs;
            Some(*angle)
        })
        .collect();
    let n = angle.len() as f64;
    let t_mean = (n - 1.0) / 2.0;
    let x_mean = angle.iter().sum::<f64>() / n;
    let (mut stt, mut stx) = (0.0, 0.0);
    for (i, &v) in angle.iter().enumerate() {
        let dt = i as f64 - t_mean;
        stt += dt * dt;
        stx += dt * (v - x_mean);
    }
    let slope = if stt > 0.0 { stx / stt } else { 0.0 };
    angle
        .iter()
        .enumerate()
        .map(|(i, &v)| v - x_mean - slope * (i as f64 - t_mean))
        .collect()
}

/// Seconds the loop settles before it is measured, and seconds it is measured over (their
/// inverse is the frequency resolution).
const SETTLE_S: f64 = 1.0;
const MEASURE_S: f64 = 4.0;
/// RMS of the injected excitation (V): well above the gyro's noise in the loop's response,
/// well inside the amplifier's unclipped range.
const INJECTION_RMS: f64 = 0.1;

/// The loop's margins measured on the twin: a multisine injected at the plant's input, its
/// lines spread around the predicted gain crossover `near.0` and, where there is one, the
/// phase crossover `near.1` (Hz); at each line `L = -V / U`, `V` the controller's output and
/// `U` the amplifier's input (the command is zero), over whole periods after a settling
/// second; the crossings interpolated between lines. `regulator` starts at rest; for a
/// nonlinear one (the model predictive controller) this is its loop gain at the
/// injection's amplitude. A loop that saturates the amplifier meanwhile (an unstable one),
/// or whose gain does not cross 1 among the lines, has no margins to measure: an error says
/// so.
pub fn measured_margins(
    twin: &TwinParams,
    regulator: &mut dyn Regulator,
    near: (f64, Option<f64>),
    seed: u64,
) -> Result<Margins> {
    let fs = regulator.fs();
    let df = 1.0 / MEASURE_S;
    let nyquist = 0.5 * fs;
    let spread = |centre: f64, lo: f64, hi: f64, count: usize| {
        (0..count).map(move |i| centre * lo * (hi / lo).powf(i as f64 / (count - 1) as f64))
    };
    let mut lines: Vec<f64> = spread(near.0, 0.4, 2.5, 30)
        .chain(near.1.into_iter().flat_map(|f| spread(f, 0.6, 1.6, 20)))
        .map(|f| ((f / df).round().max(1.0)) * df)
        .filter(|&f| f < 0.95 * nyquist)
        .collect();
    lines.sort_by(f64::total_cmp);
    lines.dedup();
    let settle = (SETTLE_S * fs).round() as usize;
    let measure = (MEASURE_S * fs).round() as usize;
    let injection = multisine(&lines, INJECTION_RMS, seed, settle + measure, fs);
    let run = closed_loop(
        &LoopSpec {
            twin,
            base_rate: &[],
            command: &[],
            injection: &injection,
            seed,
        },
        regulator,
    )?;
    if run.saturation_share > 0.0 {
        return Err(CoreError::Numerical(format!(
            "the loop saturated the amplifier in {:.1} % of the measurement: it is unstable on this plant, or too close to be measured",
            100.0 * run.saturation_share
        )));
    }
    let l: Vec<c64> = lines
        .iter()
        .map(|&f| -line(&run.control[settle..], f, fs) / line(&run.input[settle..], f, fs))
        .collect();
    let m = margins_of(&lines, &l);
    if !m.crossover_hz.is_finite() {
        return Err(CoreError::Numerical(format!(
            "the loop gain measured on the plant does not cross 1 between {:.2} and {:.2} Hz, where the design put its crossover",
            lines[0],
            lines[lines.len() - 1]
        )));
    }
    Ok(m)
}

/// `n` samples at `fs` of a multisine of `rms` over `lines` (Hz), each line of the same
/// amplitude at a phase drawn from `seed`.
pub(crate) fn multisine(lines: &[f64], rms: f64, seed: u64, n: usize, fs: f64) -> Vec<f64> {
    let mut rng = seeded(seed);
    let amplitude = rms * (2.0 / lines.len() as f64).sqrt();
    let phases: Vec<f64> = lines.iter().map(|_| rng.random_range(0.0..TAU)).collect();
    (0..n)
        .map(|i| {
            let t = i as f64 / fs;
            lines
                .iter()
                .zip(&phases)
                .map(|(f, p)| amplitude * (TAU * f * t + p).sin())
                .sum()
        })
        .collect()
}

/// The Fourier coefficient of `x` (sampled at `fs`) at `f` Hz: over whole periods of a
/// multisine's line, the line alone.
pub(crate) fn line(x: &[f64], f: f64, fs: f64) -> c64 {
    x.iter()
        .enumerate()
        .fold(c64::new(0.0, 0.0), |acc, (i, &v)| {
            acc + c64::from_polar(v, -TAU * f * i as f64 / fs)
        })
}
