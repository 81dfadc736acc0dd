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
    c: Coef,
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
            c: Coef::new(params),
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

    /// Applies a constant external torque (N m) from now on: the thesis's hanging weights of
    /// the static torque-angle test.
    pub fn set_external_torque(&mut self, torque: f64) {
        self.c.external = torque;
    }

    /// Advances one sample period with the input `u` (V) held.
    pub fn step(&mut self, u: f64) {
        let (c, h) = (&self.c, self.h);
        let mut x = self.x;
        for _ in 0..self.substeps {
            let k1 = c.deriv(&x, u);
            let k2 = c.deriv(&axpy(&x, 0.5 * h, &k1), u);
            let k3 = c.deriv(&axpy(&x, 0.5 * h, &k2), u);
            let k4 = c.deriv(&axpy(&x, h, &k3), u);
            x = std::array::from_fn(|i| x[i] + h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]));
            // The exact flows never leave these bounds; clamping guards RK4 against a rate
            // far above the one the sub-steps were sized for.
            if c.friction {
                x[3] = x[3].clamp(-c.coulomb, c.coulomb);
            }
            if c.cable {
                x[4] = x[4].clamp(-c.hysteresis, c.hysteresis);
            }
        }
        self.x = x;
    }
}

impl Coef {
    /// The state derivative at input `u` (V).
    fn deriv(&self, x: &X, u: f64) -> X {
        let c = self;
        let [i, theta, omega, z, hc, q, qd, gy, gyd] = *x;
        let va = (c.amp_gain * (u - c.current_scale * i)).clamp(-c.supply, c.supply);
        let di = (va - c.resistance * i - c.back_emf * omega) * c.inv_inductance;
        let mut torque =
            c.torque_constant * i - c.spring * theta + c.bias + c.external - c.damping * omega;
        let mut dz = 0.0;
        if c.friction {
            dz = dahl(c.dahl_stiffness, c.inv_coulomb, c.dahl_exponent, z, omega);
            torque -= z;
        }
        let mut dh = 0.0;
        if c.cable {
            dh = c.cable_stiffness * omega - c.cable_decay * (omega.abs() * hc + omega * hc.abs());
            torque -= hc;
        }
        if c.stops {
            if theta > c.stop_angle {
                torque -=
                    (c.stop_stiffness * (theta - c.stop_angle) + c.stop_damping * omega).max(0.0);
            } else if theta < -c.stop_angle {
                torque +=
                    (c.stop_stiffness * (-c.stop_angle - theta) - c.stop_damping * omega).max(0.0);
            }
        }
        let alpha = torque * c.inv_inertia;
        let (mut dq, mut dqd, mut sensed) = (0.0, 0.0, omega);
        if c.mode {
            dq = qd;
            dqd = -alpha - c.mode_2zw * qd - c.mode_w2 * q;
            sensed += qd;
        }
        let dgyd = c.gyro_w2 * (sensed - gy) - c.gyro_w_q * gyd;
        [di, omega, alpha, dz, dh, dq, dqd, gyd, dgyd]
    }
}

/// The parameters as the derivative uses them: reciprocals and products formed once, a
/// disabled supply as an infinite one.
#[derive(Debug, Clone)]
struct Coef {
    /// Applied external torque (N m), zero but in a static test.
    external: f64,
    amp_gain: f64,
    current_scale: f64,
    supply: f64,
    resistance: f64,
    back_emf: f64,
    inv_inductance: f64,
    torque_constant: f64,
    spring: f64,
    bias: f64,
    damping: f64,
    inv_inertia: f64,
    friction: bool,
    coulomb: f64,
    inv_coulomb: f64,
    dahl_stiffness: f64,
    dahl_exponent: f64,
    cable: bool,
    cable_stiffness: f64,
    cable_decay: f64,
    hysteresis: f64,
    stops: bool,
    stop_angle: f64,
    stop_stiffness: f64,
    stop_damping: f64,
    mode: bool,
    mode_2zw: f64,
    mode_w2: f64,
    gyro_w2: f64,
    gyro_w_q: f64,
}

impl Coef {
    fn new(p: &TwinParams) -> Coef {
        let g = &p.gimbal;
        Coef {
            external: 0.0,
            amp_gain: g.amp_gain,
            current_scale: g.current_scale,
            supply: if p.supply.enabled {
                p.supply.voltage
            } else {
                f64::INFINITY
            },
            resistance: g.resistance,
            back_emf: g.back_emf,
            inv_inductance: 1.0 / g.inductance,
            torque_constant: g.torque_constant,
            spring: g.spring,
            bias: g.bias_torque,
            damping: g.damping,
            inv_inertia: 1.0 / g.inertia,
            friction: p.friction.enabled,
            coulomb: p.friction.coulomb_torque,
            inv_coulomb: 1.0 / p.friction.coulomb_torque,
            dahl_stiffness: p.friction.stiffness,
            dahl_exponent: p.friction.exponent,
            cable: p.cable.enabled,
            cable_stiffness: p.cable.stiffness,
            cable_decay: p.cable.stiffness / (2.0 * p.cable.hysteresis_torque),
            hysteresis: p.cable.hysteresis_torque,
            stops: p.stops.enabled,
            stop_angle: p.stops.angle,
            stop_stiffness: p.stops.stiffness,
            stop_damping: p.stops.damping,
            mode: p.mode.enabled,
            mode_2zw: 2.0 * p.mode.damping_ratio * p.mode.frequency,
            mode_w2: p.mode.frequency * p.mode.frequency,
            gyro_w2: g.gyro_wn * g.gyro_wn,
            gyro_w_q: g.gyro_wn / g.gyro_q,
        }
    }
}

/// `x + a y`.
fn axpy(x: &X, a: f64, y: &X) -> X {
    std::array::from_fn(|i| x[i] + a * y[i])
}

/// Dahl: `dT/dt = s omega (1 - T/Tc sgn(omega))^i` (N m/s) at torque `t` (N m) and rate
/// `omega` (rad/s); the base is kept non-negative, as the exact flow keeps `|T| <= Tc`.
pub fn dahl_rate(s: f64, tc: f64, exponent: f64, t: f64, omega: f64) -> f64 {
    dahl(s, 1.0 / tc, exponent, t, omega)
}

/// [`dahl_rate`] with `1/Tc` precomputed.
fn dahl(s: f64, inv_tc: f64, exponent: f64, t: f64, omega: f64) -> f64 {
    let base = (1.0 - t * inv_tc * omega.signum()).max(0.0);
    if exponent == 1.0 {
        s * omega * base
    } else {
        s * omega * base.powf(exponent)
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

/// The thesis's static test on the twin: torques (N m) applied one after the other with zero
/// input voltage, each reached by a raised-cosine ramp of `ramp` s (slow against the 0.56 s
/// period, so the gimbal hardly rings) and held `hold` s; returns the mean true angle (rad)
/// over the last quarter of each hold.
pub fn torque_angle_test(
    params: &TwinParams,
    torques: &[f64],
    fs: f64,
    ramp: f64,
    hold: f64,
) -> Result<Vec<f64>> {
    let mut twin = Twin::new(params, fs)?;
    let (n_ramp, n_hold) = ((ramp * fs).round() as usize, (hold * fs).round() as usize);
    if n_hold < 4 {
        return Err(CoreError::setting(
            "hold",
            "must span at least four samples",
        ));
    }
    let mut level = 0.0;
    let mut angles = Vec::with_capacity(torques.len());
    for &target in torques {
        for n in 0..n_ramp {
            let s = 0.5 - 0.5 * (std::f64::consts::PI * (n + 1) as f64 / n_ramp as f64).cos();
            twin.set_external_torque(level + (target - level) * s);
            twin.step(0.0);
        }
        twin.set_external_torque(target);
        level = target;
        let mut sum = 0.0;
        for n in 0..n_hold {
            twin.step(0.0);
            if n >= n_hold - n_hold / 4 {
                sum += twin.state().angle;
            }
        }
        angles.push(sum / (n_hold / 4) as f64);
    }
    Ok(angles)
}
