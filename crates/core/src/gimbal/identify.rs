//! Classical identification of the gimbal's linear parameters (thesis ch. 5): the spring
//! constant Ks from a static torque-angle test, the inertia J from the ringing period of a step
//! response, the damping c from its logarithmic decrement and the torque constant K from its
//! steady-state angle.
//!
//! Everything is in SI (rad, s, N m, A, V); the thesis worked in in-lb ([`super::IN_LB`]).
//! The model behind the formulas is `J theta'' + c theta' + Ks theta = K i`.

use super::datasets;
use super::sim::TorqueTest;
use super::twin::TwinParams;
use super::GimbalParams;
use crate::error::{positive, CoreError, Result};
use serde::Serialize;
use std::f64::consts::TAU;

/// Fewest samples after the step that can hold a ringing worth measuring.
const MIN_SAMPLES: usize = 16;

/// A line through applied torque against angle, `torque = -spring * angle + bias`, as the
/// thesis plotted it (Fig. 5.4: `y = -203.71 x - 0.5321`, R^2 = 0.9997, in-lb).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SpringFit {
    /// Ks (N m/rad): minus the slope, since the pivot's torque opposes the deflection.
    pub spring: f64,
    /// Torque at zero angle (N m): static imbalance or pivot offset (thesis: -0.53 in-lb).
    pub bias: f64,
    /// Coefficient of determination of the line, `1 - SSE/SST`.
    pub r2: f64,
}

/// The decaying oscillation of a step response about its final value.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Ringing {
    /// Damped period Td (s): twice the least-squares spacing of successive extrema.
    pub period: f64,
    /// The value the oscillation decays to, in the signal's unit.
    pub final_value: f64,
    /// Overshoots (time s, value), one period apart: the extrema on the side of the first.
    pub peaks: Vec<(f64, f64)>,
    /// The extrema between the peaks, on the other side of the final value.
    pub troughs: Vec<(f64, f64)>,
}

impl Ringing {
    /// Heights of the peaks above (or depths below) the final value, in the signal's unit.
    pub fn amplitudes(&self) -> Vec<f64> {
        self.peaks
            .iter()
            .map(|&(_, v)| (v - self.final_value).abs())
            .collect()
    }
}

/// Damping found from the decay of successive peaks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Damping {
    /// Logarithmic decrement per period, `delta = ln(x_k / x_(k+1))`.
    pub log_decrement: f64,
    /// Damping ratio `zeta = delta / sqrt(4 pi^2 + delta^2)`.
    pub ratio: f64,
    /// Viscous damping `c = 2 zeta sqrt(Ks J)` (N m s/rad).
    pub coefficient: f64,
}

/// What was measured on the gimbal: its angle, or only its rate (to be integrated).
#[derive(Debug, Clone, Copy)]
pub enum Motion<'a> {
    /// Angle (rad).
    Angle(&'a [f64]),
    /// Angular rate (rad/s), integrated by the trapezoid rule from zero.
    Rate(&'a [f64]),
}

/// Constants [`identify_step`] takes as known rather than measuring them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepOptions {
    /// Ks (N m/rad): from [`spring_from_torque_angle`], or given.
    pub spring: f64,
    /// Kc (V/A): with a large amplifier gain the current is `VIN / Kc`.
    pub current_scale: f64,
}

impl Default for StepOptions {
    /// The thesis's Ks (203 in-lb/rad) and Kc (1 V/A).
    fn default() -> Self {
        let p = GimbalParams::thesis_computed();
        StepOptions {
            spring: p.spring,
            current_scale: p.current_scale,
        }
    }
}

/// A step in the input voltage, as [`detect_step`] finds it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepInput {
    /// Index of the first sample at the new level.
    pub index: usize,
    /// Time of that sample (s).
    pub time: f64,
    /// Mean level before the step (V).
    pub before: f64,
    /// Height of the step, mean after minus mean before (V).
    pub volts: f64,
}

/// Every parameter the thesis identified from its 0.5 V step, and what they rest on.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepIdentification {
    /// The step found in the input.
    pub step: StepInput,
    /// Coil current during the step, `step volts / Kc` (A).
    pub current: f64,
    /// True when the angle was integrated from a rate signal.
    pub angle_from_rate: bool,
    /// Mean angle before the step (rad).
    pub initial_angle: f64,
    /// Final value of the ringing (rad).
    pub final_angle: f64,
    /// Steady-state angle change, final minus initial (rad).
    pub steady_angle: f64,
    /// Ks used (N m/rad).
    pub spring: f64,
    /// The oscillation after the step; its `period` is the damped period Td (s).
    pub ringing: Ringing,
    /// J (kg m^2) from the damped period corrected by zeta, `Ks Td^2 (1 - zeta^2) / (4 pi^2)`.
    pub inertia: f64,
    /// J (kg m^2) by the thesis's formula `Ks T^2 / (4 pi^2)`, taking Td for the natural period.
    pub inertia_undamped: f64,
    /// Damping from a least-squares fit over all peaks (with [`Self::inertia`]).
    pub damping: Damping,
    /// Damping from the first two peaks only, as the thesis measured it.
    pub damping_two_peaks: Damping,
    /// K (N m/A), `Ks * steady_angle / current`.
    pub torque_constant: f64,
}

impl StepIdentification {
    /// The physics model these tests give: Ks and the bias torque from `spring_fit` (else
    /// Ks as used and the thesis's bias), J from the period, the electrical and gyro values
    /// the thesis's. The steady angle measured `K i = Ks theta` with `i = volts / Kc`; the
    /// model's current loop carries `volts G / (R + G Kc)`, so K is rescaled to give the same
    /// steady angle in it. The log decrement measured the total damping; the model adds the
    /// back-EMF damping of its current loop itself, so its `damping` is the viscous rest.
    pub fn physics(&self, spring_fit: Option<&SpringFit>) -> Result<GimbalParams> {
        let thesis = GimbalParams::thesis_computed();
        let current_scale = self.step.volts / self.current;
        let mut p = GimbalParams {
            current_scale,
            spring: self.spring,
            inertia: self.inertia,
            bias_torque: spring_fit.map_or(thesis.bias_torque, |f| f.bias),
            ..thesis
        };
        p.torque_constant = self.torque_constant / (current_scale * p.current_gain());
        p.damping = self.damping.coefficient - p.back_emf_damping();
        if p.damping < 0.0 {
            return Err(data(format!(
                "the measured damping {} N m s/rad is below the model's back-EMF damping {} \
                 N m s/rad: no viscous damping is left",
                self.damping.coefficient,
                p.back_emf_damping()
            )));
        }
        p.validate()?;
        Ok(p)
    }
}

/// The physics a lab identifies on the plant `params` (issue 20): the default
/// [`TorqueTest`] for Ks and the bias, then the thesis's 0.5 V step set as `datasets --seed
/// seed` writes it (its angle) for J, c and K, through [`StepIdentification::physics`]. The
/// same as `plant torque-test`, then `physics identify --step step.csv --torque-angle ta.csv`.
/// This, not the plant's own parameters, is where a model of the twin starts: lab values
/// with the lab's errors.
pub fn lab_physics(params: &TwinParams, seed: u64) -> Result<GimbalParams> {
    let readings = TorqueTest::default().run(params)?;
    let spring = spring_from_torque_angle(&readings.angles, &readings.reaction)?;
    let k = datasets::set_index("step").ok_or_else(|| data("no step set"))?;
    let step = datasets::thesis_set(params, seed, k)?;
    let u = &step.u;
    let t: Vec<f64> = (0..u.len()).map(|i| i as f64 / datasets::FS).collect();
    let opts = StepOptions {
        spring: spring.spring,
        ..StepOptions::default()
    };
    identify_step(&t, u, Motion::Angle(&step.run.angle), &opts)?.physics(Some(&spring))
}

fn data(msg: impl Into<String>) -> CoreError {
    CoreError::InvalidData(msg.into())
}

/// Two series of equal length, at least `min` long, all finite.
fn check_pair(xn: &str, x: &[f64], yn: &str, y: &[f64], min: usize) -> Result<()> {
    if x.len() != y.len() {
        return Err(data(format!(
            "`{xn}` has {} values but `{yn}` has {}",
            x.len(),
            y.len()
        )));
    }
    if x.len() < min {
        return Err(data(format!(
            "{} values of `{xn}` and `{yn}`; at least {min} are needed",
            x.len()
        )));
    }
    for (name, s) in [(xn, x), (yn, y)] {
        if let Some(i) = s.iter().position(|v| !v.is_finite()) {
            return Err(data(format!("`{name}`[{i}] is {}", s[i])));
        }
    }
    Ok(())
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// Weighted least-squares line `y = slope x + intercept`; `None` when `x` is constant.
fn line(x: &[f64], y: &[f64], w: &[f64]) -> Option<(f64, f64)> {
    if x.iter().all(|&v| v == x[0]) {
        return None;
    }
    let sw: f64 = w.iter().sum();
    let mx = x.iter().zip(w).map(|(a, w)| a * w).sum::<f64>() / sw;
    let my = y.iter().zip(w).map(|(a, w)| a * w).sum::<f64>() / sw;
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for ((a, b), w) in x.iter().zip(y).zip(w) {
        sxx += w * (a - mx) * (a - mx);
        sxy += w * (a - mx) * (b - my);
    }
    let slope = sxy / sxx;
    slope.is_finite().then_some((slope, my - slope * mx))
}

/// Fits `torque = -Ks angle + bias` to a static test's (angle rad, applied torque N m) pairs.
pub fn spring_from_torque_angle(angles: &[f64], torques: &[f64]) -> Result<SpringFit> {
    check_pair("angles", angles, "torques", torques, 3)?;
    let ones = vec![1.0; angles.len()];
    let (slope, bias) = line(angles, torques, &ones)
        .ok_or_else(|| data("the angles are all equal: torque-angle data give no slope"))?;
    let mt = mean(torques);
    let sst: f64 = torques.iter().map(|t| (t - mt).powi(2)).sum();
    if sst == 0.0 {
        return Err(data(
            "the torques are all equal: torque-angle data give no spring",
        ));
    }
    let sse: f64 = angles
        .iter()
        .zip(torques)
        .map(|(a, t)| (t - slope * a - bias).powi(2))
        .sum();
    Ok(SpringFit {
        spring: -slope,
        bias,
        r2: 1.0 - sse / sst,
    })
}

/// Sensor noise std from second differences, which a smooth signal sampled fast hardly moves:
/// `median |x(n+1) - 2 x(n) + x(n-1)|` of white noise is `0.6745 sqrt(6) sigma`.
fn noise_std(x: &[f64]) -> f64 {
    let mut d2: Vec<f64> = x
        .windows(3)
        .map(|w| (w[2] - 2.0 * w[1] + w[0]).abs())
        .collect();
    d2.sort_by(f64::total_cmp);
    d2[d2.len() / 2] / (0.6745 * 6f64.sqrt())
}

/// Indices where `d` leaves the band `[-h, h]` on the side opposite to the last one, with the
/// new sign: zero crossings with hysteresis. The new side must hold for [`HOLD`] samples, so
/// that a lone noise spike near zero adds no crossing.
fn crossings(d: &[f64], h: f64) -> Vec<(usize, f64)> {
    let (mut state, mut run) = (0.0, 0);
    let mut out = Vec::new();
    for (i, &v) in d.iter().enumerate() {
        let side = if v > h {
            1.0
        } else if v < -h {
            -1.0
        } else {
            0.0
        };
        if side == 0.0 || side == state {
            run = 0;
            continue;
        }
        run += 1;
        if run == HOLD {
            if state != 0.0 {
                out.push((i + 1 - HOLD, side));
            }
            state = side;
            run = 0;
        }
    }
    out
}

/// Samples a crossing must hold its new side for.
const HOLD: usize = 3;

/// Least-squares parabola through `x` over `[lo, hi)`; its vertex (time, value) when it bends
/// the way `sign` asks (+1 a maximum) and lies inside the window.
fn vertex(t: &[f64], x: &[f64], lo: usize, hi: usize, sign: f64) -> Option<(f64, f64)> {
    let tc = 0.5 * (t[lo] + t[hi - 1]);
    let s = 0.5 * (t[hi - 1] - t[lo]);
    // Normal equations of x = a + b u + c u^2 in u = (t - tc) / s, in [-1, 1].
    let (mut m, mut r) = ([0.0; 5], [0.0; 3]);
    for (ti, xi) in t[lo..hi].iter().zip(&x[lo..hi]) {
        let u = (ti - tc) / s;
        let mut p = 1.0;
        for (k, mk) in m.iter_mut().enumerate() {
            *mk += p;
            if k < 3 {
                r[k] += p * xi;
            }
            p *= u;
        }
    }
    let a = [[m[0], m[1], m[2]], [m[1], m[2], m[3]], [m[2], m[3], m[4]]];
    let det = |a: &[[f64; 3]; 3]| {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    };
    let d = det(&a);
    let coef = |k: usize| {
        let mut ak = a;
        for (row, rv) in ak.iter_mut().zip(r) {
            row[k] = rv;
        }
        det(&ak) / d
    };
    let (c0, c1, c2) = (coef(0), coef(1), coef(2));
    let u = -c1 / (2.0 * c2);
    let ok = d != 0.0 && sign * c2 < 0.0 && u.abs() <= 1.0;
    ok.then(|| (tc + u * s, c0 - c1 * c1 / (4.0 * c2)))
        .filter(|(tv, v)| tv.is_finite() && v.is_finite())
}

/// The extremum of `x` in `[a, b)`, a maximum when `sign` is +1: the largest point of a
/// moving average (against noise) refined by a parabola through the raw samples within a
/// sixth of the bracket, re-centred once on its vertex.
fn extremum(t: &[f64], x: &[f64], a: usize, b: usize, sign: f64) -> (f64, f64) {
    let len = b - a;
    let w = (len / 40).max(1);
    let mut prefix = vec![0.0; len + 1];
    for i in 0..len {
        prefix[i + 1] = prefix[i] + x[a + i];
    }
    let smooth = |i: usize| {
        let (lo, hi) = (i.saturating_sub(w), (i + w + 1).min(len));
        (prefix[hi] - prefix[lo]) / (hi - lo) as f64
    };
    let k = (0..len)
        .max_by(|&i, &j| (sign * smooth(i)).total_cmp(&(sign * smooth(j))))
        .unwrap_or(0);
    let mut best = (t[a + k], smooth(k));
    let half = (len / 6).max(2);
    let mut centre = a + k;
    for _ in 0..2 {
        let (lo, hi) = (
            centre.saturating_sub(half).max(a),
            (centre + half + 1).min(b),
        );
        if hi - lo < 3 {
            break;
        }
        match vertex(t, x, lo, hi, sign) {
            Some(v) => best = v,
            None => break,
        }
        centre = lo + t[lo..hi].partition_point(|&ti| ti < best.0);
    }
    best
}

/// Measures the oscillation of a step response after time `from` (s, the step time) on the
/// sample times `t` (s, increasing).
///
/// The signal is detrended against the mean of its last quarter, zero crossings with a
/// hysteresis of five noise stds bracket each extremum, and `extremum`'s parabola places
/// it. The final value is then refined from each three successive extrema `e0, e1, e2`: a
/// damped sinusoid has `(e0 - f)(e2 - f) = (e1 - f)^2`, so `f = (e0 e2 - e1^2) / (e0 + e2 -
/// 2 e1)` (median over all triples), which is unbiased however slowly the ringing decays,
/// unlike a tail mean.
pub fn ringing(t: &[f64], x: &[f64], from: f64) -> Result<Ringing> {
    check_pair("t", t, "x", x, MIN_SAMPLES)?;
    if let Some(i) = t.windows(2).position(|w| w[1] <= w[0]) {
        return Err(data(format!(
            "the times do not increase at sample {}",
            i + 1
        )));
    }
    let start = t.partition_point(|&ti| ti < from);
    let (t, x) = (&t[start..], &x[start..]);
    if t.len() < MIN_SAMPLES {
        return Err(data(format!(
            "{} samples after t = {from} s; at least {MIN_SAMPLES} are needed to see a ringing",
            t.len()
        )));
    }
    if x.iter().all(|&v| v == x[0]) {
        return Err(data(format!("the signal is constant after t = {from} s")));
    }
    let tail = mean(&x[x.len() * 3 / 4..]);
    let d: Vec<f64> = x.iter().map(|v| v - tail).collect();
    let span = d.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let h = (5.0 * noise_std(x)).max(1e-3 * span);
    let extrema: Vec<(f64, f64)> = crossings(&d, h)
        .windows(2)
        .map(|c| extremum(t, x, c[0].0, c[1].0, c[0].1))
        .collect();
    if extrema.len() < 3 {
        return Err(data(format!(
            "no oscillation found after t = {from} s: {} extrema above the noise, at least 3 \
             (peak, trough, peak) are needed",
            extrema.len()
        )));
    }
    let index: Vec<f64> = (0..extrema.len()).map(|i| i as f64).collect();
    let times: Vec<f64> = extrema.iter().map(|e| e.0).collect();
    let ones = vec![1.0; extrema.len()];
    let half_period = line(&index, &times, &ones).map_or(f64::NAN, |(s, _)| s);
    let mut finals: Vec<f64> = extrema
        .windows(3)
        .filter_map(|e| {
            let (e0, e1, e2) = (e[0].1, e[1].1, e[2].1);
            let f = (e0 * e2 - e1 * e1) / (e0 + e2 - 2.0 * e1);
            f.is_finite().then_some(f)
        })
        .collect();
    finals.sort_by(f64::total_cmp);
    let final_value = finals.get(finals.len() / 2).copied().unwrap_or(tail);
    let period = 2.0 * half_period;
    if !(period.is_finite() && period > 0.0) {
        return Err(data(format!(
            "no regular oscillation found after t = {from} s"
        )));
    }
    let pick = |parity| extrema.iter().skip(parity).step_by(2).copied().collect();
    Ok(Ringing {
        period,
        final_value,
        peaks: pick(0),
        troughs: pick(1),
    })
}

/// J = Ks T^2 / (4 pi^2) (kg m^2), the thesis's formula: `T` (s) is taken as the undamped
/// period, which it is only without damping.
pub fn inertia_from_period(spring: f64, period: f64) -> Result<f64> {
    let (ks, tp) = (positive("spring", spring)?, positive("period", period)?);
    Ok(ks * tp * tp / (TAU * TAU))
}

/// J = Ks Td^2 (1 - zeta^2) / (4 pi^2) (kg m^2): the natural frequency is
/// `wd / sqrt(1 - zeta^2)` for the damped period `Td` (s) and damping ratio `zeta`.
pub fn inertia_from_damped_period(spring: f64, period: f64, ratio: f64) -> Result<f64> {
    if !(ratio.is_finite() && ratio.abs() < 1.0) {
        return Err(CoreError::setting(
            "ratio",
            format!("an oscillation needs |zeta| < 1, got {ratio}"),
        ));
    }
    Ok(inertia_from_period(spring, period)? * (1.0 - ratio * ratio))
}

/// The damping ratio of a log decrement per period.
fn ratio(delta: f64) -> f64 {
    delta / (TAU * TAU + delta * delta).sqrt()
}

fn damping(delta: f64, spring: f64, inertia: f64) -> Result<Damping> {
    let (ks, j) = (positive("spring", spring)?, positive("inertia", inertia)?);
    let ratio = ratio(delta);
    Ok(Damping {
        log_decrement: delta,
        ratio,
        coefficient: 2.0 * ratio * (ks * j).sqrt(),
    })
}

/// Damping from two successive peak amplitudes one period apart (above the final value, any
/// unit), with Ks (N m/rad) and J (kg m^2): the thesis's log decrement. Peaks that grow give
/// a negative coefficient.
///
/// The thesis's numbers (peaks 0.06463 and 0.06256, Ks 203, J 1.6125) give 0.187468 in-lb
/// s/rad with this exact `zeta`, its 0.18747 (the small-damping `zeta = delta / (2 pi)`
/// gives 0.187471, indistinguishable at its five digits). Its peaks read as positions in Fig.
/// 5.5, whose final value is about 0.034 rad; above that value the decrement is about twice
/// as large, which may be why its hand-tuned c grew to 0.85.
pub fn damping_from_decrement(
    peak1: f64,
    peak2: f64,
    spring: f64,
    inertia: f64,
) -> Result<Damping> {
    let (a, b) = (positive("peak1", peak1)?, positive("peak2", peak2)?);
    damping((a / b).ln(), spring, inertia)
}

/// Damping from all successive peak amplitudes (one period apart): the decrement is minus
/// the slope of `ln amplitude` against peak number, weighted by amplitude squared since
/// additive noise of std s gives `ln a` a std of `s / a`. Much less noisy than two peaks.
pub fn damping_from_peaks(amplitudes: &[f64], spring: f64, inertia: f64) -> Result<Damping> {
    damping(decrement_fit(amplitudes)?, spring, inertia)
}

fn decrement_fit(amplitudes: &[f64]) -> Result<f64> {
    if amplitudes.len() < 2 {
        return Err(data(format!(
            "{} peak amplitudes; at least 2 are needed for a decrement",
            amplitudes.len()
        )));
    }
    if let Some(a) = amplitudes.iter().find(|a| !(a.is_finite() && **a > 0.0)) {
        return Err(data(format!("peak amplitudes must be positive, got {a}")));
    }
    let k: Vec<f64> = (0..amplitudes.len()).map(|i| i as f64).collect();
    let ln: Vec<f64> = amplitudes.iter().map(|a| a.ln()).collect();
    let w: Vec<f64> = amplitudes.iter().map(|a| a * a).collect();
    let (slope, _) = line(&k, &ln, &w).ok_or_else(|| data("no decrement: one peak"))?;
    Ok(-slope)
}

/// K = Ks delta_angle / current (N m/A): at rest the motor torque balances the spring.
pub fn torque_constant_from_steady_state(
    spring: f64,
    delta_angle: f64,
    current: f64,
) -> Result<f64> {
    let ks = positive("spring", spring)?;
    if !(current.is_finite() && current != 0.0 && delta_angle.is_finite()) {
        return Err(data(format!(
            "a torque constant needs a finite angle and a non-zero current, got {delta_angle} rad \
             at {current} A"
        )));
    }
    Ok(ks * delta_angle / current)
}

/// The angle (rad, from zero) of a rate (rad/s) sampled at times `t` (s), by the trapezoid
/// rule. A rate bias becomes a drift, which the final value then includes.
pub fn angle_from_rate(t: &[f64], rate: &[f64]) -> Result<Vec<f64>> {
    check_pair("t", t, "rate", rate, 1)?;
    let mut angle = vec![0.0];
    for (r, tw) in rate.windows(2).zip(t.windows(2)) {
        let last = angle[angle.len() - 1];
        angle.push(last + 0.5 * (r[0] + r[1]) * (tw[1] - tw[0]));
    }
    Ok(angle)
}

/// The single step in a voltage `u` (V) sampled at `t` (s): the first sample more than half
/// way from `u[0]` to the farthest value. Both sides must hold their level within a tenth of
/// the step, so that a sine or a ramp is not taken for one.
pub fn detect_step(t: &[f64], u: &[f64]) -> Result<StepInput> {
    check_pair("t", t, "u", u, 2)?;
    let dev = u.iter().fold(0.0f64, |m, v| m.max((v - u[0]).abs()));
    if dev == 0.0 {
        return Err(data("the input is constant: no step in u"));
    }
    let index = u
        .iter()
        .position(|v| (v - u[0]).abs() > 0.5 * dev)
        .unwrap_or(0);
    let (before, after) = (mean(&u[..index]), mean(&u[index..]));
    let volts = after - before;
    let spread = |s: &[f64], m: f64| s.iter().fold(0.0f64, |a, v| a.max((v - m).abs()));
    let worst = spread(&u[..index], before).max(spread(&u[index..], after));
    if worst > 0.1 * volts.abs() {
        return Err(data(format!(
            "the input is not a single step: it strays {worst:.4} V from its level around a \
             {volts:.4} V jump at t = {} s",
            t[index]
        )));
    }
    Ok(StepInput {
        index,
        time: t[index],
        before,
        volts,
    })
}

/// Identifies J, c and K (and reports the period and steady angle) from a voltage step `u`
/// (V) and the motion it caused, sampled at `t` (s), with Ks and Kc from `opts`.
///
/// J uses the damping-corrected period ([`inertia_from_damped_period`]) and c the fit over
/// all peaks; the thesis's two-peak and undamped versions are reported beside them.
pub fn identify_step(
    t: &[f64],
    u: &[f64],
    motion: Motion<'_>,
    opts: &StepOptions,
) -> Result<StepIdentification> {
    let spring = positive("spring", opts.spring)?;
    let kc = positive("current_scale", opts.current_scale)?;
    let step = detect_step(t, u)?;
    let (angle, angle_from_rate) = match motion {
        Motion::Angle(a) => {
            check_pair("t", t, "angle", a, 2)?;
            (a.to_vec(), false)
        }
        Motion::Rate(r) => (angle_from_rate(t, r)?, true),
    };
    let ring = ringing(t, &angle, step.time)?;
    let amplitudes = ring.amplitudes();
    if amplitudes.len() < 2 {
        return Err(data(
            "no oscillation found: the ringing shows a single peak",
        ));
    }
    let delta = decrement_fit(&amplitudes)?;
    let inertia = inertia_from_damped_period(spring, ring.period, ratio(delta))?;
    let initial_angle = mean(&angle[..step.index]);
    let steady_angle = ring.final_value - initial_angle;
    let current = step.volts / kc;
    Ok(StepIdentification {
        step,
        current,
        angle_from_rate,
        initial_angle,
        final_angle: ring.final_value,
        steady_angle,
        spring,
        inertia_undamped: inertia_from_period(spring, ring.period)?,
        damping: damping(delta, spring, inertia)?,
        damping_two_peaks: damping_from_decrement(amplitudes[0], amplitudes[1], spring, inertia)?,
        torque_constant: torque_constant_from_steady_state(spring, steady_angle, current)?,
        inertia,
        ringing: ring,
    })
}
