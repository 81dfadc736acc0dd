//! The digital twin in motion: continuous-time dynamics driven by a zero-order-held input,
//! stepped a sample at a time, then the sensor chain (noise, bias drift, ADC, delay) at the
//! samples.
//!
//! Sample `n` is taken at `t = n / fs` before `u(n)` acts, so `y(n)` depends on
//! `u(0..n)` exclusive: the plant is strictly proper, as a real loop samples it.
//!
//! Two integrators share the state. By default the step is exponential: while the supply does
//! not clip and the stops are not touched, every equation but the Dahl and cable laws is
//! linear, so its transition over a step is exact (`exp(A h)`, as in the traditional model's
//! discretisation); the Dahl and cable torques enter it as a forcing interpolated linearly
//! over the step (ETD2RK, second order), and their own states follow their closed-form
//! solution along the angle's path. Neither the 7.3e4 1/s current loop nor the Dahl
//! relaxation then limits the step. A step where the supply may clip or a stop may be
//! reached is integrated instead by classic RK4, with sub-steps sized from the fastest
//! dynamics; a set `substeps` uses RK4 everywhere, which is the reference the exponential
//! step is checked against. RK4 sub-steps never straddle a sample, so the held input is
//! smooth within each one and RK4 keeps its fourth order wherever the enabled
//! nonlinearities are smooth.

use super::twin::{Sensor, TwinParams, EXACT_RATE, FALLBACK_FINER, FALLBACK_LEAVES};
use crate::error::{CoreError, Result};
use crate::expm::expm;
use crate::rng::{gaussian, seeded, Rng};
use faer::Mat;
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
    /// Mode deflection rate `q'` (rad/s).
    pub mode_rate: f64,
    /// Gyro filter output (rad/s) and its derivative (rad/s^2).
    pub gyro: f64,
    /// Gyro filter output derivative (rad/s^2).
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
    /// Exponential steps by depth, each half as long as the one before. A sample is `pieces`
    /// steps of `levels[0]`; a step that does not apply is halved, down to the last level, where
    /// RK4 takes over. Empty when `substeps` is set: RK4 over whole samples.
    levels: Vec<Exact>,
    pieces: usize,
    /// Steps of the last level per sample (1 with `levels` empty).
    leaves: usize,
    /// RK4 sub-step length (s) and count per RK4-integrated step.
    h: f64,
    substeps: usize,
    /// Steps integrated by RK4 so far.
    rk4_steps: usize,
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
        let c = Coef::new(params);
        let rk4 = params.substeps_for(fs);
        let (levels, pieces, leaves, substeps) = if params.substeps == 0 {
            let pieces = ((EXACT_RATE / fs).ceil() as usize).next_power_of_two();
            let leaves = pieces.max(FALLBACK_LEAVES);
            let levels = (pieces.trailing_zeros()..=leaves.trailing_zeros())
                .map(|d| Exact::new(&c, 1.0 / (fs * (1u64 << d) as f64)))
                .collect();
            (
                levels,
                pieces,
                leaves,
                (FALLBACK_FINER * rk4).div_ceil(leaves),
            )
        } else {
            (Vec::new(), 1, 1, rk4)
        };
        let rest = State {
            angle: params.gimbal.rest_angle(),
            ..State::default()
        };
        Ok(Twin {
            c,
            x: rest.to_array(),
            levels,
            pieces,
            leaves,
            h: 1.0 / (fs * (leaves * substeps) as f64),
            substeps,
            rk4_steps: 0,
        })
    }

    /// RK4 sub-steps per sample where RK4 is used.
    pub fn substeps(&self) -> usize {
        self.leaves * self.substeps
    }

    /// The same gimbal with `params` from now on (a payload swap, a warm bearing): the state
    /// and an applied external torque carry over, the dynamics are `params`'.
    pub fn change(&mut self, params: &TwinParams, fs: f64) -> Result<()> {
        let mut next = Twin::new(params, fs)?;
        next.x = self.x;
        next.c.external = self.c.external;
        // The RK4 count is kept in the new twin's leaves, so the share stays a share.
        next.rk4_steps = self.rk4_steps * next.leaves / self.leaves.max(1);
        *self = next;
        Ok(())
    }

    /// The share of the `samples` stepped so far that RK4 integrated: 1 with `substeps` set,
    /// else where the supply may clip or a stop may be reached.
    pub fn rk4_share(&self, samples: usize) -> f64 {
        self.rk4_steps as f64 / (samples * self.leaves).max(1) as f64
    }

    /// The twin's continuous state after the samples stepped so far.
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
        if self.levels.is_empty() {
            return self.rk4(u);
        }
        for _ in 0..self.pieces {
            self.advance(u, 0);
        }
    }

    /// One exponential step of `levels[d]`, or its two halves where it does not apply.
    fn advance(&mut self, u: f64, d: usize) {
        if let Some(x) = self.levels[d].step(&self.c, &self.x, u) {
            self.x = x;
        } else if d + 1 < self.levels.len() {
            self.advance(u, d + 1);
            self.advance(u, d + 1);
        } else {
            self.rk4(u);
        }
    }

    fn rk4(&mut self, u: f64) {
        self.rk4_steps += 1;
        self.x = self.c.rk4(self.x, u, self.h, self.substeps);
    }
}

impl Coef {
    /// `n` classic RK4 steps of `h` from `x` with `u` held.
    fn rk4(&self, mut x: X, u: f64, h: f64, n: usize) -> X {
        for _ in 0..n {
            let k1 = self.deriv(&x, u);
            let k2 = self.deriv(&axpy(&x, 0.5 * h, &k1), u);
            let k3 = self.deriv(&axpy(&x, 0.5 * h, &k2), u);
            let k4 = self.deriv(&axpy(&x, h, &k3), u);
            x = std::array::from_fn(|i| x[i] + h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]));
            // The exact flows never leave these bounds; clamping guards RK4 against a rate
            // far above the one the sub-steps were sized for.
            if self.friction {
                x[3] = x[3].clamp(-self.coulomb, self.coulomb);
            }
            if self.cable {
                x[4] = x[4].clamp(-self.hysteresis, self.hysteresis);
            }
        }
        x
    }
}

/// The states the exponential step treats as linear, indices into [`X`]: all but the Dahl
/// and cable torques.
const LIN: [usize; 7] = [0, 1, 2, 5, 6, 7, 8];
const M: usize = LIN.len();

/// Largest amplifier command, as a share of the supply, at which a step is taken as unclipped
/// from its two ends. Within the step the command moves from its start value by the current's
/// exponential transient (monotone) towards a quasi-static value that drifts with the back-EMF
/// by `G Kc Ke / (R + G Kc) dω` (~1.6 V per rad/s, 1e-2 V over a sample at the thesis's
/// accelerations), so it cannot pass either end by more than that drift: far under the 1%
/// (0.28 V at 28 V) left here.
const CLIP_MARGIN: f64 = 0.99;

/// The exponential step of length `h`: the exact transition of the linear dynamics and their
/// responses to the held input and to a torque, held or rising linearly over the step.
#[derive(Debug, Clone)]
struct Exact {
    h: f64,
    /// `exp(A h)` on [`LIN`], row-major.
    phi: [f64; M * M],
    /// `h phi1(A h) b`: the response to a volt of input held over the step.
    input: [f64; M],
    /// `h phi1(A h) e` and `h phi2(A h) e`: the responses to a newton-metre of torque, held
    /// and rising linearly from 0 over the step.
    held: [f64; M],
    ramp: [f64; M],
}

impl Exact {
    fn new(c: &Coef, h: f64) -> Exact {
        let (a, b, e) = c.linear_part();
        // exp([[A, b, e], [0, 0, 0]] h) holds exp(A h), h phi1(A h) b and h phi1(A h) e in its
        // top rows; exp([[A, e, 0], [0, 0, 1/h], [0, 0, 0]] h), the forcing e t/h, holds
        // h phi2(A h) e = int_0^h exp(A (h - s)) e s/h ds in its last column.
        let held = expm(&Mat::from_fn(M + 2, M + 2, |i, k| match (i < M, k) {
            (true, k) if k < M => a[i][k] * h,
            (true, M) => b[i] * h,
            (true, _) => e[i] * h,
            _ => 0.0,
        }));
        let ramp = expm(&Mat::from_fn(M + 2, M + 2, |i, k| match (i < M, k) {
            (true, k) if k < M => a[i][k] * h,
            (true, M) => e[i] * h,
            (false, _) if i == M && k == M + 1 => 1.0,
            _ => 0.0,
        }));
        Exact {
            h,
            phi: std::array::from_fn(|n| held[(n / M, n % M)]),
            input: std::array::from_fn(|i| held[(i, M)]),
            held: std::array::from_fn(|i| held[(i, M + 1)]),
            ramp: std::array::from_fn(|i| ramp[(i, M + 1)]),
        }
    }

    /// One step from `x` with `u` held, or `None` where it does not apply: the supply may clip
    /// or a stop may be reached within it.
    fn step(&self, c: &Coef, x: &X, u: f64) -> Option<X> {
        if !c.linear_at(x, u, self.h) {
            return None;
        }
        let t0 = c.hysteresis_torque(x);
        let lin = LIN.map(|k| x[k]);
        // Predictor: the hysteresis torque held at its start value.
        let mut a = *x;
        for (r, &k) in LIN.iter().enumerate() {
            let row = &self.phi[r * M..(r + 1) * M];
            a[k] = row.iter().zip(&lin).map(|(p, v)| p * v).sum::<f64>()
                + self.input[r] * u
                + self.held[r] * (c.bias + c.external + t0);
        }
        c.follow_angle(x, &mut a, self.h);
        // Corrector: the torque linear from its start to its predicted end value.
        let rise = c.hysteresis_torque(&a) - t0;
        let mut x1 = a;
        for (r, &k) in LIN.iter().enumerate() {
            x1[k] += self.ramp[r] * rise;
        }
        c.follow_angle(x, &mut x1, self.h);
        c.linear_at(&x1, u, self.h).then_some(x1)
    }
}

impl Coef {
    /// The dynamics on [`LIN`] without the supply's clip and the stops: `x' = A x + b u + e T`,
    /// `T` the torque outside `A` (bias, external, Dahl, cable).
    fn linear_part(&self) -> ([[f64; M]; M], [f64; M], [f64; M]) {
        let c = self;
        let (i, th, om, q, qd, g, gd) = (0, 1, 2, 3, 4, 5, 6);
        let mut a = [[0.0; M]; M];
        a[i][i] = -(c.resistance + c.amp_gain * c.current_scale) * c.inv_inductance;
        a[i][om] = -c.back_emf * c.inv_inductance;
        a[th][om] = 1.0;
        a[om][i] = c.torque_constant * c.inv_inertia;
        a[om][th] = -c.spring * c.inv_inertia;
        a[om][om] = -c.damping * c.inv_inertia;
        let mut e = [0.0; M];
        e[om] = c.inv_inertia;
        if c.mode {
            // q'' = -omega' - 2 zeta wm q' - wm^2 q, and the gyro senses omega + q'.
            a[qd] = a[om].map(|v| -v);
            a[qd][qd] = -c.mode_2zw;
            a[qd][q] = -c.mode_w2;
            a[q][qd] = 1.0;
            e[qd] = -c.inv_inertia;
            a[gd][qd] = c.gyro_w2;
        }
        a[g][gd] = 1.0;
        a[gd][om] = c.gyro_w2;
        a[gd][g] = -c.gyro_w2;
        a[gd][gd] = -c.gyro_w_q;
        let mut b = [0.0; M];
        b[i] = c.amp_gain * c.inv_inductance;
        (a, b, e)
    }

    /// Whether a step of `h` from `x` stays linear at its end: the amplifier command inside
    /// the supply (see [`CLIP_MARGIN`]) and the angle clear of the stops by more than `|omega| h`
    /// (with the rate nearly linear over a step, the angle between its ends stays within
    /// `|omega| h / 2` of the nearer end).
    fn linear_at(&self, x: &X, u: f64, h: f64) -> bool {
        (self.amp_gain * (u - self.current_scale * x[0])).abs() <= CLIP_MARGIN * self.supply
            && (!self.stops || x[1].abs() + x[2].abs() * h < self.stop_angle)
    }

    /// The Dahl and cable torques acting on the gimbal at `x` (N m).
    fn hysteresis_torque(&self, x: &X) -> f64 {
        let mut t = 0.0;
        if self.friction {
            t -= x[3];
        }
        if self.cable {
            t -= x[4];
        }
        t
    }

    /// Sets the Dahl and cable torques of `x1` to where the angle's path from `x0` (over `h`)
    /// takes them. Both laws are rate-independent, `dT/dtheta` a function of `T` and the
    /// direction alone, so along a leg of one direction they have closed forms. Where the rate
    /// changes sign the path has two legs, split where a rate linear over the step vanishes:
    /// at `t* = h w0 / (w0 - w1)`, after the angle moved `w0 t* / 2`.
    fn follow_angle(&self, x0: &X, x1: &mut X, h: f64) {
        if !(self.friction || self.cable) {
            return;
        }
        let (w0, w1) = (x0[2], x1[2]);
        let moved = x1[1] - x0[1];
        let legs = if w0 * w1 < 0.0 {
            let out = 0.5 * w0 * w0 * h / (w0 - w1);
            [out, moved - out]
        } else {
            [moved, 0.0]
        };
        if self.friction {
            x1[3] = legs.iter().fold(x0[3], |t, &d| self.dahl_along(t, d));
        }
        if self.cable {
            x1[4] = legs.iter().fold(x0[4], |t, &d| self.cable_along(t, d));
        }
    }

    /// The Dahl torque after the angle moves `d` (rad) one way from torque `t`. With
    /// `dir = sgn d` and `w = 1 - dir t / Tc`, `dt/dtheta = s (1 - t sgn(omega)/Tc)^i` reads
    /// `dw/da = -(s/Tc) w^i` over the travel `a = |d|`: `w = w0 exp(-s a/Tc)` for `i = 1`, else
    /// `w^(1-i) = w0^(1-i) + (i - 1) s a/Tc`, floored at 0 where `i < 1` reaches it (the
    /// derivative's base is floored there too).
    fn dahl_along(&self, t: f64, d: f64) -> f64 {
        if d == 0.0 {
            return t;
        }
        let dir = d.signum();
        let w0 = (1.0 - dir * t * self.inv_coulomb).max(0.0);
        let travel = self.dahl_stiffness * self.inv_coulomb * d.abs();
        let w = if self.dahl_exponent == 1.0 {
            w0 * (-travel).exp()
        } else {
            let p = 1.0 - self.dahl_exponent;
            (w0.powf(p) - p * travel).max(0.0).powf(1.0 / p)
        };
        dir * self.coulomb * (1.0 - w)
    }

    /// The cable torque after the angle moves `d` (rad) one way from torque `t`. With
    /// `dir = sgn d` and `g = dir t`, `dh/dtheta = k - k/(2H) (sgn(omega) h + |h|)` reads
    /// `dg/da = k` while `g < 0` (unloading, elastic), then `dg/da = k - (k/H) g`, so
    /// `g = H - (H - g0) exp(-k a/H)` over the travel `a` left.
    fn cable_along(&self, t: f64, d: f64) -> f64 {
        if d == 0.0 {
            return t;
        }
        let dir = d.signum();
        let (g, k) = (dir * t, self.cable_stiffness);
        let g = if g + k * d.abs() <= 0.0 {
            g + k * d.abs()
        } else {
            let travel = d.abs() + g.min(0.0) / k;
            let h = self.hysteresis;
            h - (h - g.max(0.0)) * (-k * travel / h).exp()
        };
        dir * g
    }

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
    /// True gimbal rate relative to the base `omega` (rad/s).
    pub rate: Vec<f64>,
    /// True gimbal angle relative to the base (rad).
    pub angle: Vec<f64>,
    /// Coil current (A).
    pub current: Vec<f64>,
    /// True inertial rate (rad/s): `rate` plus the base's.
    pub inertial_rate: Vec<f64>,
    /// RK4 sub-steps per sample where RK4 is used.
    pub substeps: usize,
    /// The share of the run RK4 integrated (see [`Twin::rk4_share`]).
    pub rk4_share: f64,
}

/// What the twin's sensors read at one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// Measured gyro rate (rad/s), as `TwinRun::y`.
    pub y: f64,
    /// Noise-free gyro output (rad/s), as `TwinRun::y_true`.
    pub y_true: f64,
    /// True gimbal rate relative to the base (rad/s).
    pub rate: f64,
    /// True gimbal angle relative to the base (rad).
    pub angle: f64,
    /// Coil current (A).
    pub current: f64,
    /// True inertial rate (rad/s): the relative rate plus the base's; what the line of
    /// sight turns at.
    pub inertial_rate: f64,
}

/// The gyro's response to the base's rate. The twin's own gyro state senses the rate
/// relative to the base; the gyro is linear and feeds nothing back, so the two responses
/// add up to its reading of the inertial rate. The base rate is held over each sample, so
/// this 2-state filter is discretised exactly by zero-order hold.
#[derive(Debug, Clone)]
struct BaseGyro {
    /// `exp(A Ts)` (2 x 2) and the response to a held rad/s, for `[g, g']`.
    phi: [f64; 4],
    gamma: [f64; 2],
    x: [f64; 2],
    /// The base rate (rad/s) held over the last sample.
    rate: f64,
}

impl BaseGyro {
    fn new(wn: f64, q: f64, fs: f64) -> BaseGyro {
        let h = 1.0 / fs;
        // g'' = wn^2 (rate - g) - (wn / q) g'.
        let e = expm(&Mat::from_fn(3, 3, |i, k| match (i, k) {
            (0, 1) => h,
            (1, 0) => -wn * wn * h,
            (1, 1) => -wn / q * h,
            (1, 2) => wn * wn * h,
            _ => 0.0,
        }));
        BaseGyro {
            phi: [e[(0, 0)], e[(0, 1)], e[(1, 0)], e[(1, 1)]],
            gamma: [e[(0, 2)], e[(1, 2)]],
            x: [0.0; 2],
            rate: 0.0,
        }
    }

    fn step(&mut self) {
        let [g, gd] = self.x;
        self.x = [
            self.phi[0] * g + self.phi[1] * gd + self.gamma[0] * self.rate,
            self.phi[2] * g + self.phi[3] * gd + self.gamma[1] * self.rate,
        ];
    }
}

/// The twin played one sample at a time, as a device plays its input: [`simulate`] is this
/// over a whole record, so a sample-by-sample player (the virtual gimbal) records exactly
/// what a simulation computes.
pub struct Player {
    fs: f64,
    twin: Twin,
    rng: Rng,
    sensor: Sensor,
    adc: Option<(f64, f64)>,
    drift_step: f64,
    bias: f64,
    played: usize,
    /// The previous sample's gyro readings, for a one-sample sensor delay.
    delayed: Option<(f64, f64)>,
    /// Once the base has moved: the gyro's response to its rate.
    base: Option<BaseGyro>,
    /// The gyro's natural frequency and quality factor, for [`BaseGyro`].
    gyro: (f64, f64),
    /// Whether the structural mode is on (it is not modelled on a moving base).
    mode: bool,
}

impl Player {
    /// The twin at rest, its noise and drift streams fixed by `seed`.
    pub fn new(params: &TwinParams, fs: f64, seed: u64) -> Result<Player> {
        let s = params.sensor;
        Ok(Player {
            fs,
            twin: Twin::new(params, fs)?,
            rng: seeded(seed),
            sensor: s,
            adc: params
                .adc
                .enabled
                .then_some((params.adc.lsb, params.adc.full_scale)),
            drift_step: s.bias_drift * (1.0 / fs).sqrt(),
            bias: 0.0,
            played: 0,
            delayed: None,
            base: None,
            gyro: (params.gimbal.gyro_wn, params.gimbal.gyro_q),
            mode: params.mode.enabled,
        })
    }

    /// Reads the sensors at the present sample, then holds `u` (V) over the sample period:
    /// the gimbal on a still base.
    pub fn play(&mut self, u: f64) -> Reading {
        let r = self.read();
        self.hold(u);
        r
    }

    /// [`Player::play`] on a base turning at `base_rate` (rad/s, inertial) from this sample
    /// on, held over the sample. The spring, damping, friction, cable and stops act on the
    /// angle and rate relative to the base, the motor between base and gimbal, and the
    /// gyro senses the inertial rate. A step in the base rate leaves the inertial rate
    /// (the gimbal's momentum) as it was: the relative rate steps the other way. A base
    /// that never moves plays as [`Player::play`], bit for bit.
    pub fn play_on(&mut self, u: f64, base_rate: f64) -> Result<Reading> {
        let r = self.read_on(base_rate)?;
        self.hold(u);
        Ok(r)
    }

    /// The first half of [`Player::play_on`]: the base turns at `base_rate` from now on and
    /// the sensors are read, so that a controller can choose this sample's input from them
    /// before [`Player::hold`]. A zero base rate on a base that never moved reads as
    /// [`Player::play`] does.
    pub fn read_on(&mut self, base_rate: f64) -> Result<Reading> {
        if !base_rate.is_finite() {
            return Err(CoreError::InvalidData(format!(
                "base rate at sample {} is not finite ({base_rate})",
                self.played
            )));
        }
        if self.base.is_none() && base_rate == 0.0 {
            return Ok(self.read());
        }
        if self.mode {
            return Err(CoreError::setting(
                "mode.enabled",
                "the structural mode is not modelled on a moving base; turn it off",
            ));
        }
        let (wn, q) = self.gyro;
        let fs = self.fs;
        let base = self.base.get_or_insert_with(|| BaseGyro::new(wn, q, fs));
        let jump = base_rate - base.rate;
        base.rate = base_rate;
        if jump != 0.0 {
            let mut x = self.twin.state();
            x.rate -= jump;
            self.twin.set_state(x);
        }
        Ok(self.read())
    }

    /// Holds `u` (V) over the present sample period: the second half of a play.
    pub fn hold(&mut self, u: f64) {
        self.twin.step(u);
        if let Some(b) = &mut self.base {
            b.step();
        }
        self.played += 1;
    }

    /// The sensors at the present sample (drawing its noise).
    fn read(&mut self) -> Reading {
        let x = self.twin.state();
        let (base_gyro, base_rate) = self.base.as_ref().map_or((0.0, 0.0), |b| (b.x[0], b.rate));
        let sensed = x.gyro + base_gyro;
        let s = &self.sensor;
        if s.bias_drift > 0.0 && self.played > 0 {
            self.bias += self.drift_step * gaussian(&mut self.rng);
        }
        let mut y = sensed + self.bias;
        if s.noise_std > 0.0 {
            y += s.noise_std * gaussian(&mut self.rng);
        }
        if let Some((lsb, full_scale)) = self.adc {
            y = ((y / lsb).round() * lsb).clamp(-full_scale, full_scale);
        }
        let (mut y, mut y_true) = (y, sensed);
        if s.delay_samples == 1 {
            // The sensor reports the previous sample's reading (the first one twice).
            let now = (y, y_true);
            (y, y_true) = self.delayed.replace(now).unwrap_or(now);
        }
        Reading {
            y,
            y_true,
            rate: x.rate,
            angle: x.angle,
            current: x.current,
            inertial_rate: x.rate + base_rate,
        }
    }

    /// The twin's sub-steps per sample where RK4 is used.
    pub fn substeps(&self) -> usize {
        self.twin.substeps()
    }

    /// The gimbal and its sensors with `params` from the next sample on; the state, the
    /// noise streams, the drift and the sensor's delay line carry over.
    pub fn change(&mut self, params: &TwinParams) -> Result<()> {
        self.twin.change(params, self.fs)?;
        let s = params.sensor;
        self.sensor = s;
        self.adc = params
            .adc
            .enabled
            .then_some((params.adc.lsb, params.adc.full_scale));
        self.drift_step = s.bias_drift * (1.0 / self.fs).sqrt();
        self.mode = params.mode.enabled;
        let gyro = (params.gimbal.gyro_wn, params.gimbal.gyro_q);
        if gyro != self.gyro {
            self.gyro = gyro;
            if let Some(b) = &mut self.base {
                let fresh = BaseGyro::new(gyro.0, gyro.1, self.fs);
                (b.phi, b.gamma) = (fresh.phi, fresh.gamma);
            }
        }
        Ok(())
    }

    /// The share of the samples played so far that RK4 integrated.
    pub fn rk4_share(&self) -> f64 {
        self.twin.rk4_share(self.played)
    }
}

/// Simulates the twin from rest with the input `u` (V) sampled at `fs` Hz and held between
/// samples. `seed` fixes the noise and drift streams (drawn per sample: white, then drift).
pub fn simulate(params: &TwinParams, u: &[f64], fs: f64, seed: u64) -> Result<TwinRun> {
    simulate_changing(params, &[], u, fs, seed)
}

/// [`simulate`] of a gimbal whose parameters change during the run: `changes` holds, in
/// order of sample, the sample from which each new parameter set holds. Before the first
/// change the run is [`simulate`]'s, bit for bit.
pub fn simulate_changing(
    params: &TwinParams,
    changes: &[(usize, TwinParams)],
    u: &[f64],
    fs: f64,
    seed: u64,
) -> Result<TwinRun> {
    simulate_moving(params, changes, u, &[], fs, seed)
}

/// [`simulate_changing`] on a moving base: `base_rate` (rad/s, inertial, held over each
/// sample; see [`Player::play_on`]) as long as `u`, or empty for a still base.
pub fn simulate_moving(
    params: &TwinParams,
    changes: &[(usize, TwinParams)],
    u: &[f64],
    base_rate: &[f64],
    fs: f64,
    seed: u64,
) -> Result<TwinRun> {
    if let Some(n) = u.iter().position(|v| !v.is_finite()) {
        return Err(CoreError::InvalidData(format!(
            "input sample {n} is not finite ({})",
            u[n]
        )));
    }
    if !base_rate.is_empty() && base_rate.len() != u.len() {
        return Err(CoreError::InvalidData(format!(
            "the base motion has {} samples and the input {}; they must match",
            base_rate.len(),
            u.len()
        )));
    }
    let mut player = Player::new(params, fs, seed)?;
    let len = u.len();
    let mut run = TwinRun {
        y: Vec::with_capacity(len),
        y_true: Vec::with_capacity(len),
        rate: Vec::with_capacity(len),
        angle: Vec::with_capacity(len),
        current: Vec::with_capacity(len),
        inertial_rate: Vec::with_capacity(len),
        substeps: player.substeps(),
        rk4_share: 0.0,
    };
    let mut pending = changes.iter().peekable();
    for (n, &un) in u.iter().enumerate() {
        while let Some((_, p)) = pending.next_if(|(at, _)| *at <= n) {
            player.change(p)?;
        }
        let r = match base_rate.get(n) {
            Some(&b) => player.play_on(un, b)?,
            None => player.play(un),
        };
        run.y.push(r.y);
        run.y_true.push(r.y_true);
        run.rate.push(r.rate);
        run.angle.push(r.angle);
        run.current.push(r.current);
        run.inertial_rate.push(r.inertial_rate);
    }
    run.rk4_share = player.rk4_share();
    if run.y.iter().any(|v| !v.is_finite()) {
        return Err(CoreError::Numerical(
            "the twin's output is not finite; raise `substeps`".into(),
        ));
    }
    Ok(run)
}

/// The thesis's static test (Fig. 5.4) as a lab runs it on the twin: hanging weights
/// applied one after the other at zero input, each angle read once settled, with reading
/// noise. The default is `plant torque-test`'s: 0 to 0.4 N m up, down and to -0.4 N m, ramps
/// and holds of 2 s, readings of 2e-4 rad (0.011 degrees), which gives the thesis's R^2 of
/// 0.9997.
#[derive(Debug, Clone, PartialEq)]
pub struct TorqueTest {
    /// The weights' torques (N m), in the order they are applied.
    pub torques: Vec<f64>,
    /// Seconds each torque is ramped to (raised cosine).
    pub ramp: f64,
    /// Seconds each torque is held; the angle is the mean of the last quarter of the hold.
    pub hold: f64,
    /// Standard deviation of each angle reading (rad).
    pub angle_noise: f64,
    /// Seed of the reading noise.
    pub seed: u64,
}

impl Default for TorqueTest {
    fn default() -> Self {
        TorqueTest {
            torques: vec![
                0.0, 0.1, 0.2, 0.3, 0.4, 0.3, 0.2, 0.1, 0.0, -0.1, -0.2, -0.3, -0.4,
            ],
            ramp: 2.0,
            hold: 2.0,
            angle_noise: 2e-4,
            seed: 1,
        }
    }
}

/// What a [`TorqueTest`] reads, one entry per weight.
#[derive(Debug, Clone, PartialEq)]
pub struct TorqueReadings {
    /// The weights' torques (N m).
    pub applied: Vec<f64>,
    /// The pivot's reaction, minus the applied torque (N m), as the thesis plotted it and
    /// [`super::identify::spring_from_torque_angle`] fits it.
    pub reaction: Vec<f64>,
    /// The angles as read (rad).
    pub angles: Vec<f64>,
}

impl TorqueTest {
    /// Runs the test on the twin `params` at its sample rate; the limits are
    /// [`torque_angle_test`]'s, and a line needs at least three weights.
    pub fn run(&self, params: &TwinParams) -> Result<TorqueReadings> {
        if self.torques.len() < 3 {
            return Err(CoreError::setting(
                "torques",
                format!(
                    "{} torques; a line through torque and angle needs at least 3",
                    self.torques.len()
                ),
            ));
        }
        if !(self.angle_noise.is_finite() && self.angle_noise >= 0.0) {
            return Err(CoreError::setting(
                "angle_noise",
                format!(
                    "must be a non-negative number of radians, got {}",
                    self.angle_noise
                ),
            ));
        }
        let fs = params.sample_rate;
        let settled = torque_angle_test(params, &self.torques, fs, self.ramp, self.hold)?;
        let mut rng = seeded(self.seed);
        Ok(TorqueReadings {
            applied: self.torques.clone(),
            reaction: self.torques.iter().map(|t| -t).collect(),
            angles: settled
                .iter()
                .map(|v| v + self.angle_noise * gaussian(&mut rng))
                .collect(),
        })
    }
}

/// The longest ramp or hold of [`torque_angle_test`] (s): a lab's weight stays on for
/// seconds, and beyond this a typo is the likely cause.
const MAX_TORQUE_HOLD: f64 = 600.0;

/// The thesis's static test on the twin: torques (N m) applied one after the other with zero
/// input voltage, each reached by a raised-cosine ramp of `ramp` s (slow against the 0.56 s
/// period, so the gimbal hardly rings) and held `hold` s; returns the mean true angle (rad)
/// over the last quarter of each hold. A torque that would hold the gimbal at 90 % of its
/// stops or beyond is refused before anything runs.
pub fn torque_angle_test(
    params: &TwinParams,
    torques: &[f64],
    fs: f64,
    ramp: f64,
    hold: f64,
) -> Result<Vec<f64>> {
    let mut twin = Twin::new(params, fs)?;
    let g = &params.gimbal;
    for &t in torques {
        if !t.is_finite() {
            return Err(CoreError::setting(
                "torques",
                format!("{t} is not a number"),
            ));
        }
        let angle = (g.bias_torque + t) / g.spring;
        if params.stops.enabled && angle.abs() >= 0.9 * params.stops.angle {
            return Err(CoreError::setting(
                "torques",
                format!(
                    "{t} N m deflects the gimbal to {angle:.4} rad, beyond 90 % of its stops at \
                     {} rad",
                    params.stops.angle
                ),
            ));
        }
    }
    for (field, v) in [("ramp", ramp), ("hold", hold)] {
        if !(v.is_finite() && (0.0..=MAX_TORQUE_HOLD).contains(&v)) {
            return Err(CoreError::setting(
                field,
                format!("must be 0 to {MAX_TORQUE_HOLD} s, got {v}"),
            ));
        }
    }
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
