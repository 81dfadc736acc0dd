//! The digital twin in motion: continuous-time dynamics driven by a zero-order-held input,
//! integrated by classic RK4 with a fixed number of sub-steps per sample, then the sensor
//! chain (noise, bias drift, ADC, delay) at the samples.
//!
//! Sample `n` is taken at `t = n / fs` before `u(n)` acts, so `y(n)` depends on
//! `u(0..n)` exclusive: the plant is strictly proper, as a real loop samples it. Sub-steps
//! never straddle a sample, so the held input is smooth within each one and RK4 keeps its
//! fourth order wherever the enabled nonlinearities are smooth.

use super::twin::TwinParams;
use crate::error::{CoreError, Result};
use crate::rng::{gaussian, seeded};
use serde::{Deserialize, Serialize};

/// The continuous state, SI.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct State {
    /// Coil current `I` (A).
    pub current: f64,
    /// Gimbal angle `theta` (rad).
    pub angle: f64,
    /// Gimbal rate `omega` (rad/s).
    pub rate: f64,
    /// Dahl friction torque (N m).
    pub friction: f64,
    /// Cable hysteresis torque (N m).
    pub cable: f64,
    /// Mode deflection `q` (rad) and its rate (rad/s).
    pub mode: f64,
    pub mode_rate: f64,
    /// Gyro filter output (rad/s) and its derivative (rad/s^2).
    pub gyro: f64,
    pub gyro_rate: f64,
}

const N: usize = 9;
type X = [f64; N];

impl State {
    fn to_array(self) -> X {
        [
            self.current,
            self.angle,
            self.rate,
            self.friction,
            self.cable,
            self.mode,
            self.mode_rate,
            self.gyro,
            self.gyro_rate,
        ]
    }

    fn from_array(x: X) -> Self {
        State {
            current: x[0],
            angle: x[1],
            rate: x[2],
            friction: x[3],
            cable: x[4],
            mode: x[5],
            mode_rate: x[6],
            gyro: x[7],
            gyro_rate: x[8],
        }
    }
}

/// A validated twin with its state: step it sample by sample, or call [`simulate`].
#[derive(Debug, Clone)]
pub struct Twin {
    p: TwinParams,
    x: X,
    /// Sub-step length (s) and count per sample.
    h: f64,
    substeps: usize,
}

impl Twin {
    /// A twin at rest (the bias torque balanced by the spring at `bias/Ks`, everything else
    /// zero) for sampling at `fs` Hz.
    pub fn new(params: &TwinParams, fs: f64) -> Result<Twin> {
        params.validate()?;
        if !(fs.is_finite() && fs > 0.0) {
            return Err(CoreError::setting(
                "fs",
                format!("must be positive, got {fs}"),
            ));
        }
        let substeps = params.substeps_for(fs);
        let rest = State {
            angle: params.gimbal.rest_angle(),
            ..State::default()
        };
        Ok(Twin {
            p: params.clone(),
            x: rest.to_array(),
            h: 1.0 / (fs * substeps as f64),
            substeps,
        })
    }

    /// RK4 sub-steps per sample in use.
    pub fn substeps(&self) -> usize {
        self.substeps
    }

    pub fn state(&self) -> State {
        State::from_array(self.x)
    }

    /// Replaces the state, e.g. to start a free oscillation away from rest.
    pub fn set_state(&mut self, s: State) {
        self.x = s.to_array();
    }

    /// Advances one sample period with the input `u` (V) held.
    pub fn step(&mut self, u: f64) {
        let h = self.h;
        for _ in 0..self.substeps {
            let x = self.x;
            let k1 = self.deriv(&x, u);
            let k2 = self.deriv(&axpy(&x, 0.5 * h, &k1), u);
            let k3 = self.deriv(&axpy(&x, 0.5 * h, &k2), u);
            let k4 = self.deriv(&axpy(&x, h, &k3), u);
            for i in 0..N {
                self.x[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
            }
            // The exact flows never leave these bounds; clamping guards RK4 against a rate
            // far above the one the sub-steps were sized for.
            if self.p.friction.enabled {
                let tc = self.p.friction.coulomb_torque;
                self.x[3] = self.x[3].clamp(-tc, tc);
            }
            if self.p.cable.enabled {
                let hc = self.p.cable.hysteresis_torque;
                self.x[4] = self.x[4].clamp(-hc, hc);
            }
        }
    }

    /// The state derivative at input `u` (V).
    fn deriv(&self, x: &X, u: f64) -> X {
        let p = &self.p;
        let g = &p.gimbal;
        let [i, theta, omega, z, hc, q, qd, gy, gyd] = *x;
        let mut va = g.amp_gain * (u - g.current_scale * i);
        if p.supply.enabled {
            va = va.clamp(-p.supply.voltage, p.supply.voltage);
        }
        let di = (va - g.resistance * i - g.back_emf * omega) / g.inductance;
        let mut torque =
            g.torque_constant * i - g.spring * theta + g.bias_torque - g.damping * omega;
        let mut dz = 0.0;
        if p.friction.enabled {
            dz = dahl_rate(
                p.friction.stiffness,
                p.friction.coulomb_torque,
                p.friction.exponent,
                z,
                omega,
            );
            torque -= z;
        }
        let mut dh = 0.0;
        if p.cable.enabled {
            let (k, hmax) = (p.cable.stiffness, p.cable.hysteresis_torque);
            dh = k * omega - k / (2.0 * hmax) * (omega.abs() * hc + omega * hc.abs());
            torque -= hc;
        }
        if p.stops.enabled {
            torque += stop_torque(&p.stops, theta, omega);
        }
        let alpha = torque / g.inertia;
        let (mut dq, mut dqd, mut sensed) = (0.0, 0.0, omega);
        if p.mode.enabled {
            let wm = p.mode.frequency;
            dq = qd;
            dqd = -alpha - 2.0 * p.mode.damping_ratio * wm * qd - wm * wm * q;
            sensed += qd;
        }
        let wn = g.gyro_wn;
        let dgyd = wn * wn * (sensed - gy) - wn / g.gyro_q * gyd;
        [di, omega, alpha, dz, dh, dq, dqd, gyd, dgyd]
    }
}

/// `x + a y`.
fn axpy(x: &X, a: f64, y: &X) -> X {
    std::array::from_fn(|i| x[i] + a * y[i])
}

/// Dahl: `dT/dt = s omega (1 - T/Tc sgn(omega))^i` (N m/s) at torque `t` (N m) and rate
/// `omega` (rad/s); the base is kept non-negative, as the exact flow keeps `|T| <= Tc`.
pub fn dahl_rate(s: f64, tc: f64, exponent: f64, t: f64, omega: f64) -> f64 {
    let base = (1.0 - t / tc * omega.signum()).max(0.0);
    if exponent == 1.0 {
        s * omega * base
    } else {
        s * omega * base.powf(exponent)
    }
}

/// Torque of the travel stops (N m) at angle `theta` (rad) and rate `omega` (rad/s): a
/// spring-damper that only pushes back inside the stop.
fn stop_torque(s: &super::twin::Stops, theta: f64, omega: f64) -> f64 {
    if theta > s.angle {
        -(s.stiffness * (theta - s.angle) + s.damping * omega).max(0.0)
    } else if theta < -s.angle {
        (s.stiffness * (-s.angle - theta) - s.damping * omega).max(0.0)
    } else {
        0.0
    }
}

/// What one simulation gave, one value per input sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TwinRun {
    /// Measured gyro rate (rad/s): `y_true` with noise, drift, ADC and delay.
    pub y: Vec<f64>,
    /// Noise-free gyro output (rad/s), delayed as `y` but not quantised.
    pub y_true: Vec<f64>,
    /// True gimbal rate `omega` (rad/s).
    pub rate: Vec<f64>,
    /// True gimbal angle (rad).
    pub angle: Vec<f64>,
    /// Coil current (A).
    pub current: Vec<f64>,
    /// RK4 sub-steps per sample used.
    pub substeps: usize,
}

/// Simulates the twin from rest with the input `u` (V) sampled at `fs` Hz and held between
/// samples. `seed` fixes the noise and drift streams (drawn per sample: white, then drift).
pub fn simulate(params: &TwinParams, u: &[f64], fs: f64, seed: u64) -> Result<TwinRun> {
    if let Some(n) = u.iter().position(|v| !v.is_finite()) {
        return Err(CoreError::InvalidData(format!(
            "input sample {n} is not finite ({})",
            u[n]
        )));
    }
    let mut twin = Twin::new(params, fs)?;
    let len = u.len();
    let mut run = TwinRun {
        y: Vec::with_capacity(len),
        y_true: Vec::with_capacity(len),
        rate: Vec::with_capacity(len),
        angle: Vec::with_capacity(len),
        current: Vec::with_capacity(len),
        substeps: twin.substeps(),
    };
    let mut rng = seeded(seed);
    let s = &params.sensor;
    let drift_step = s.bias_drift * (1.0 / fs).sqrt();
    let mut bias = 0.0;
    for &un in u {
        let x = twin.state();
        if s.bias_drift > 0.0 && !run.y.is_empty() {
            bias += drift_step * gaussian(&mut rng);
        }
        let mut y = x.gyro + bias;
        if s.noise_std > 0.0 {
            y += s.noise_std * gaussian(&mut rng);
        }
        if params.adc.enabled {
            let a = &params.adc;
            y = ((y / a.lsb).round() * a.lsb).clamp(-a.full_scale, a.full_scale);
        }
        run.y.push(y);
        run.y_true.push(x.gyro);
        run.rate.push(x.rate);
        run.angle.push(x.angle);
        run.current.push(x.current);
        twin.step(un);
    }
    if s.delay_samples == 1 && len > 1 {
        for v in [&mut run.y, &mut run.y_true] {
            v.copy_within(0..len - 1, 1);
        }
    }
    if run.y.iter().any(|v| !v.is_finite()) {
        return Err(CoreError::Numerical(
            "the twin's output is not finite; raise `substeps`".into(),
        ));
    }
    Ok(run)
}
