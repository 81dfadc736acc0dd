//! The rate loop's controller, designed on a model and judged in closed loop on the twin.
//!
//! A model is linearised at rest ([`Plant::of`]): the physics model is linear already, the
//! hybrid by its exact Jacobians ([`crate::gimbal::Hybrid::linearised`]), a network by its
//! Jacobian at the rest its free run settles at ([`narx_plant`]). The loop is the one
//! the electronics close at the sample rate: `u(n) = C(e(n))` with `e = r - y`, held over the
//! sample, so the loop gain is `L(z) = C(z) G(z)` with `G` the zero-order-hold model (its
//! one-sample delay from input to gyro is inside `G`).
//!
//! [`design`] places a PI controller `C(z) = Kp (1 + wi Ts z / (z - 1))` (a backward-Euler
//! integrator) at a crossover with a phase margin, or searches the highest crossover that
//! keeps both margins; [`margins`] reads the margins off any loop gain.

mod simulate;

pub use simulate::{closed_loop, measured_margins, LoopRun, LoopSpec};

use crate::error::{CoreError, Result};
use crate::gimbal::linear::{Discrete, N_STATES, OUTPUT};
use crate::model::Model;
use crate::narx::NeuralModel;
use crate::net;
use faer::c64;
use faer::linalg::solvers::SolveCore;
use faer::{Conj, Mat};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// A SISO discrete model from the amplifier input (V) to the gyro rate (rad/s):
/// `x+ = A x + b u`, `y = c x + d u`, in deviations from the model's rest.
#[derive(Debug, Clone, PartialEq)]
pub struct Plant {
    /// Row-major `n x n`.
    pub a: Vec<f64>,
    /// The input's column.
    pub b: Vec<f64>,
    /// The output's row.
    pub c: Vec<f64>,
    /// The feedthrough (a network that reads `u(n)` for `y(n)`).
    pub d: f64,
    /// Sample rate (Hz).
    pub fs: f64,
}

impl Plant {
    /// `model` linearised at rest at `fs`: physics, hybrid (its exact Jacobians) and the
    /// networks ([`narx_plant`]: by the network's Jacobian at its rest with zero input).
    pub fn of(model: &Model, fs: f64) -> Result<Plant> {
        let gimbal = |a: [f64; 25], b: [f64; N_STATES]| Plant {
            a: a.to_vec(),
            b: b.to_vec(),
            c: (0..N_STATES)
                .map(|k| f64::from(u8::from(k == OUTPUT)))
                .collect(),
            d: 0.0,
            fs,
        };
        match model {
            Model::Physics(m) => {
                let d = Discrete::new(m.params(), fs);
                Ok(gimbal(d.phi, std::array::from_fn(|k| d.gamma[k * 2])))
            }
            Model::Hybrid(h) => {
                let (a, b) = h.linearised(fs).ok_or_else(|| {
                    CoreError::setting("model", "its physical parameters are unphysical")
                })?;
                Ok(gimbal(a, b))
            }
            Model::Neural(m) => narx_plant(m, fs),
            Model::NeuralSs(_) => Err(CoreError::setting(
                "model",
                "a neural state-space model is not linearised yet; design on a physics, hybrid or network model",
            )),
        }
    }

    fn n(&self) -> usize {
        self.b.len()
    }

    /// The largest pole modulus of this plant in the loop with `pi` (the command at zero),
    /// but for a pole at `z = 1`. With the integrator's state `q(n) = sum_{k<n} e(k) / fs`
    /// and `e = -y`, the controller gives `u = (Ki q - K c x) / (1 + K d)`, `K = Kp + Ki/fs`;
    /// then `x+ = A x + b u`, `q+ = q - (c x + d u) / fs`. A gimbal held by a spring has no
    /// rate at DC, so its zero at `z = 1` cancels the integrator's pole and leaves a
    /// closed-loop pole at 1: the line of sight held by its rate alone keeps whatever angle
    /// offset it has (there is no reference angle), which is no instability. Every other
    /// pole counts.
    pub fn closed_loop_radius(&self, pi: Pi) -> f64 {
        let n = self.n();
        let k = pi.kp + pi.ki / pi.fs;
        let div = 1.0 + k * self.d;
        // u = ux . x + uq q.
        let ux: Vec<f64> = self.c.iter().map(|c| -k * c / div).collect();
        let uq = pi.ki / div;
        let m = Mat::<f64>::from_fn(n + 1, n + 1, |i, j| match (i < n, j < n) {
            (true, true) => self.a[i * n + j] + self.b[i] * ux[j],
            (true, false) => self.b[i] * uq,
            (false, true) => -(self.c[j] + self.d * ux[j]) / pi.fs,
            (false, false) => 1.0 - self.d * uq / pi.fs,
        });
        m.eigenvalues().map_or(f64::NAN, |ev| {
            ev.iter()
                .filter(|z| (**z - c64::new(1.0, 0.0)).norm() > 1e-6)
                .map(|z| z.norm())
                .fold(0.0, f64::max)
        })
    }

    /// `G(e^(j 2 pi f / fs))`.
    pub fn response(&self, f_hz: f64) -> c64 {
        let n = self.n();
        let z = c64::from_polar(1.0, TAU * f_hz / self.fs);
        let m = Mat::<c64>::from_fn(n, n, |i, k| {
            let eye = if i == k { z } else { c64::new(0.0, 0.0) };
            eye - c64::new(self.a[i * n + k], 0.0)
        });
        let mut x = Mat::<c64>::from_fn(n, 1, |i, _| c64::new(self.b[i], 0.0));
        m.partial_piv_lu()
            .solve_in_place_with_conj(Conj::No, x.as_mut());
        (0..n).fold(c64::new(self.d, 0.0), |acc, i| acc + x[(i, 0)] * self.c[i])
    }
}

/// Samples of zero input a network's free run is given to settle at its rest.
const SETTLE: usize = 50_000;

/// A network (SISO) linearised at its rest with zero input: the free run from zero settles
/// there, then `y(n) = sum a_l u(n-l) + sum c_m y(n-m)` with the network's exact
/// derivatives in each regressor (physical units), as a state model whose states are the
/// past outputs and inputs.
pub fn narx_plant(m: &NeuralModel, fs: f64) -> Result<Plant> {
    let s = m.structure();
    if s.n_inputs() != 1 || s.n_outputs() != 1 {
        return Err(CoreError::setting(
            "model",
            "the rate loop needs a model of one input and one output",
        ));
    }
    let (su, sy) = (m.input_scaling()[0], m.output_scaling()[0]);
    let lag = s.max_lag();
    // The rest: the free run with zero input.
    let u0 = su.apply(0.0);
    let topo = m.topology();
    let mut reg = vec![0.0; s.n_regressors()];
    let mut acts = vec![0.0; topo.n_neurons()];
    let u_line = vec![u0; lag + 1];
    let mut y_line = vec![sy.apply(0.0); lag + 1];
    let (mut last, mut before) = (f64::NAN, f64::NAN);
    for _ in 0..SETTLE {
        y_line.rotate_left(1);
        s.regressor(&[&u_line[..]], &[&y_line[..]], lag, &mut reg);
        net::forward(topo, m.params(), &reg, &mut acts);
        (before, last) = (last, acts[topo.n_neurons() - 1]);
        y_line[lag] = last;
    }
    if !((last - before).abs() < 1e-9 && last.is_finite()) {
        return Err(CoreError::setting(
            "model",
            "the network's free run with zero input settles nowhere: it has no rest to linearise at",
        ));
    }
    let mut delta = vec![0.0; topo.n_neurons()];
    let mut d_net = vec![0.0; topo.n_params()];
    net::output_gradient(topo, m.params(), &reg, &acts, 0, &mut delta, &mut d_net);
    let mut g = vec![0.0; reg.len()];
    net::input_gradient(topo, m.params(), &delta, &mut g);
    let (u_lags, y_lags) = (s.input_lags(), s.output_lags());
    let ly = y_lags.iter().copied().max().unwrap_or(0);
    let lu = u_lags.iter().copied().max().unwrap_or(0);
    // States: y(n-1) .. y(n-ly), then u(n-1) .. u(n-lu).
    let n = ly + lu;
    let mut c = vec![0.0; n];
    let mut d = 0.0;
    for (&l, gl) in u_lags.iter().zip(&g) {
        let a = gl * su.gain() / sy.gain();
        if l == 0 {
            d += a;
        } else {
            c[ly + l - 1] += a;
        }
    }
    for (&l, gl) in y_lags.iter().zip(&g[u_lags.len()..]) {
        c[l - 1] += gl;
    }
    let mut a = vec![0.0; n * n];
    let mut b = vec![0.0; n];
    if ly > 0 {
        a[..n].copy_from_slice(&c);
        b[0] = d;
        for i in 1..ly {
            a[i * n + i - 1] = 1.0;
        }
    }
    if lu > 0 {
        b[ly] = 1.0;
        for i in ly + 1..n {
            a[i * n + i - 1] = 1.0;
        }
    }
    if n == 0 {
        return Err(CoreError::setting(
            "model",
            "a network without lags has no dynamics to control",
        ));
    }
    Ok(Plant { a, b, c, d, fs })
}

/// A discrete PI controller: `u(n) = Kp e(n) + Ki Ts sum_{k <= n} e(k)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pi {
    /// Proportional gain (V per rad/s).
    pub kp: f64,
    /// Integral gain (V per rad).
    pub ki: f64,
    /// Sample rate (Hz) it runs at.
    pub fs: f64,
}

impl Pi {
    /// `C(e^(j 2 pi f / fs))`.
    pub fn response(&self, f_hz: f64) -> c64 {
        let z = c64::from_polar(1.0, TAU * f_hz / self.fs);
        let integrator = z / (z - c64::new(1.0, 0.0)) * (1.0 / self.fs);
        c64::new(self.kp, 0.0) + integrator * self.ki
    }
}

/// The PI controller running: its integrator.
#[derive(Debug, Clone)]
pub struct PiState {
    pi: Pi,
    sum: f64,
}

impl PiState {
    /// At rest.
    pub fn new(pi: Pi) -> Self {
        PiState { pi, sum: 0.0 }
    }

    /// The output for the error `e` of this sample.
    pub fn step(&mut self, e: f64) -> f64 {
        self.sum += e / self.pi.fs;
        self.pi.kp * e + self.pi.ki * self.sum
    }
}

/// What a loop gain's stability margins are.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Margins {
    /// The (highest) gain crossover, `|L| = 1` (Hz).
    pub crossover_hz: f64,
    /// `180 + arg L` there (degrees), the least over all gain crossovers.
    pub phase_margin_deg: f64,
    /// `-20 log10 |L|` where `arg L = -180` (dB), the least over those crossings; infinite
    /// where the phase never crosses below the Nyquist frequency.
    pub gain_margin_db: f64,
    /// Where that phase crossing is (Hz); `None` without one.
    pub phase_crossover_hz: Option<f64>,
}

/// The margins of the loop gain `l` (complex, of the frequency in Hz) over a log grid of
/// `points` from `lo` to `hi` Hz, crossings interpolated linearly in log frequency.
pub fn margins(l: &dyn Fn(f64) -> c64, lo: f64, hi: f64, points: usize) -> Margins {
    let f: Vec<f64> = (0..points)
        .map(|i| lo * (hi / lo).powf(i as f64 / (points - 1) as f64))
        .collect();
    let values: Vec<c64> = f.iter().map(|&f| l(f)).collect();
    margins_of(&f, &values)
}

/// [`margins`] of a loop gain known at frequencies `f` (ascending).
pub fn margins_of(f: &[f64], l: &[c64]) -> Margins {
    let mag: Vec<f64> = l.iter().map(|v| 20.0 * v.norm().log10()).collect();
    let mut phase: Vec<f64> = l.iter().map(|v| v.arg().to_degrees()).collect();
    for i in 1..phase.len() {
        phase[i] += 360.0 * ((phase[i - 1] - phase[i]) / 360.0).round();
    }
    let at = |i: usize, t: f64, v: &[f64]| v[i] + t * (v[i + 1] - v[i]);
    let log_f = |i: usize, t: f64| (f[i].ln() + t * (f[i + 1].ln() - f[i].ln())).exp();
    let (mut crossover, mut pm) = (f64::NAN, f64::INFINITY);
    let (mut gm, mut phase_crossover) = (f64::INFINITY, None);
    for i in 0..f.len() - 1 {
        if (mag[i] > 0.0) != (mag[i + 1] > 0.0) {
            let t = mag[i] / (mag[i] - mag[i + 1]);
            let margin = (at(i, t, &phase) + 180.0).rem_euclid(360.0);
            let margin = if margin > 180.0 {
                margin - 360.0
            } else {
                margin
            };
            pm = pm.min(margin);
            crossover = log_f(i, t);
        }
        // arg L crossing -180 (mod 360) where |L| < 1.
        let (a, b) = (phase[i] + 180.0, phase[i + 1] + 180.0);
        let k = (a / 360.0).floor();
        let (a, b) = (a - 360.0 * k, b - 360.0 * k);
        if (a > 0.0) != (b > 0.0) || (b >= 360.0) {
            let edge = if b >= 360.0 { 360.0 } else { 0.0 };
            let t = (a - edge) / (a - b);
            let g = -at(i, t, &mag);
            if g > 0.0 && g < gm {
                gm = g;
                phase_crossover = Some(log_f(i, t));
            }
        }
    }
    Margins {
        crossover_hz: crossover,
        phase_margin_deg: pm,
        gain_margin_db: gm,
        phase_crossover_hz: phase_crossover,
    }
}

/// What the design is asked for.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DesignSpec {
    /// The crossover (Hz); `None` searches the highest that keeps both margins.
    pub crossover_hz: Option<f64>,
    /// Phase margin (degrees).
    pub phase_margin_deg: f64,
    /// Gain margin (dB).
    pub gain_margin_db: f64,
}

impl Default for DesignSpec {
    fn default() -> Self {
        DesignSpec {
            crossover_hz: None,
            phase_margin_deg: 45.0,
            gain_margin_db: 6.0,
        }
    }
}

/// A designed controller and what the model predicts of its loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Design {
    /// The controller.
    pub pi: Pi,
    /// The largest modulus of the closed loop's poles on the model, but for the one at
    /// `z = 1` ([`Plant::closed_loop_radius`]): below 1 where the loop is stable (margins
    /// alone do not say so where the gain stays above 1 to Nyquist).
    pub pole_radius: f64,
    /// The loop's margins on the model.
    pub margins: Margins,
    /// Where the closed loop `|T| = |L / (1 + L)|` first falls 3 dB below its low-frequency
    /// value (Hz).
    pub bandwidth_hz: f64,
    /// `(f, |S| dB)`: the disturbance rejection `S = 1 / (1 + L)` at the base motion's
    /// frequencies of interest.
    pub rejection_db: Vec<(f64, f64)>,
}

/// The frequencies `Design::rejection_db` reports: the helicopter's lines and broadband.
const REJECTION_HZ: [f64; 6] = [1.0, 5.5, 10.0, 22.0, 44.0, 80.0];

/// The grid the margins are read over (Hz, and points).
fn grid(fs: f64) -> (f64, f64, usize) {
    (0.05, 0.499 * fs, 4000)
}

/// The PI controller with crossover `fc` and phase margin `pm` on `plant`, or `None` where
/// the plant's phase at `fc` leaves no room for the integrator's lag.
fn place(plant: &Plant, fc: f64, pm: f64) -> Option<Pi> {
    let g = plant.response(fc);
    let want = (-180.0 + pm).to_radians();
    let phase_of = |wi: f64| {
        let pi = Pi {
            kp: 1.0,
            ki: wi,
            fs: plant.fs,
        };
        (g * pi.response(fc)).arg()
    };
    // The integrator only lags: arg L falls from arg(G Kp) as wi grows.
    let unwrap = |v: f64| {
        let mut v = v;
        while v > want + std::f64::consts::PI {
            v -= TAU;
        }
        while v < want - std::f64::consts::PI {
            v += TAU;
        }
        v
    };
    if unwrap(phase_of(0.0)) < want {
        return None;
    }
    let (mut lo, mut hi) = (0.0, TAU * fc * 10.0);
    if unwrap(phase_of(hi)) > want {
        lo = hi;
    } else {
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if unwrap(phase_of(mid)) > want {
                lo = mid;
            } else {
                hi = mid;
            }
        }
    }
    let unit = Pi {
        kp: 1.0,
        ki: lo,
        fs: plant.fs,
    };
    let kp = 1.0 / (g * unit.response(fc)).norm();
    Some(Pi {
        kp,
        ki: kp * lo,
        fs: plant.fs,
    })
}

/// The loop's figures for `pi` on `plant`.
pub fn predict(plant: &Plant, pi: Pi) -> Design {
    let l = |f: f64| pi.response(f) * plant.response(f);
    let (lo, hi, n) = grid(plant.fs);
    let margins = margins(&l, lo, hi, n);
    let closed = |f: f64| {
        let lf = l(f);
        (lf / (lf + c64::new(1.0, 0.0))).norm()
    };
    let low = closed(lo);
    let mut bandwidth = hi;
    for i in 0..n {
        let f = lo * (hi / lo).powf(i as f64 / (n - 1) as f64);
        if closed(f) < low / 2f64.sqrt() {
            bandwidth = f;
            break;
        }
    }
    let rejection_db = REJECTION_HZ
        .iter()
        .map(|&f| (f, -20.0 * (l(f) + c64::new(1.0, 0.0)).norm().log10()))
        .collect();
    Design {
        pi,
        pole_radius: plant.closed_loop_radius(pi),
        margins,
        bandwidth_hz: bandwidth,
        rejection_db,
    }
}

/// Designs the PI controller on `plant` for `spec`.
pub fn design(plant: &Plant, spec: &DesignSpec) -> Result<Design> {
    if !(spec.phase_margin_deg > 0.0 && spec.phase_margin_deg < 90.0) {
        return Err(CoreError::setting(
            "phase-margin",
            "must lie in (0, 90) degrees",
        ));
    }
    if !(spec.gain_margin_db.is_finite() && spec.gain_margin_db > 0.0) {
        return Err(CoreError::setting(
            "gain-margin",
            "must be a positive number of dB",
        ));
    }
    let nyquist = 0.5 * plant.fs;
    if let Some(fc) = spec.crossover_hz {
        if !(fc > 0.0 && fc < nyquist) {
            return Err(CoreError::setting(
                "crossover",
                format!("must lie between 0 and the Nyquist frequency {nyquist} Hz"),
            ));
        }
        let pi = place(plant, fc, spec.phase_margin_deg).ok_or_else(|| {
            CoreError::setting(
                "crossover",
                format!(
                    "at {fc} Hz the plant's phase leaves no room for a {} degree margin with a PI controller; choose a lower crossover",
                    spec.phase_margin_deg
                ),
            )
        })?;
        let d = predict(plant, pi);
        if d.pole_radius.is_nan() || d.pole_radius >= 1.0 {
            return Err(CoreError::setting(
                "crossover",
                format!(
                    "a PI controller crossing at {fc} Hz makes the loop unstable on this model (a closed-loop pole of modulus {:.4}); choose a lower crossover",
                    d.pole_radius
                ),
            ));
        }
        return Ok(d);
    }
    // The highest crossover on a log grid whose loop keeps both margins.
    let mut best = None;
    for i in 0..400 {
        let fc = 0.5 * (nyquist / 0.5).powf(i as f64 / 399.0);
        let Some(pi) = place(plant, fc, spec.phase_margin_deg) else {
            continue;
        };
        let d = predict(plant, pi);
        let ok = d.pole_radius < 1.0
            && d.margins.crossover_hz.is_finite()
            && d.margins.phase_margin_deg >= spec.phase_margin_deg - 0.5
            && d.margins.gain_margin_db >= spec.gain_margin_db;
        if ok {
            best = Some(d);
        }
    }
    best.ok_or_else(|| {
        CoreError::setting(
            "crossover",
            "no crossover keeps both margins with a PI controller on this model",
        )
    })
}
