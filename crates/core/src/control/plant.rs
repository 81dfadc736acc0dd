//! What a controller is designed on: a model linearised at rest ([`Plant`]), or its
//! simulated frequency response ([`FrequencyData`]).

use super::controller::Controller;
use super::simulate::{line, multisine};
use crate::dataset::Dataset;
use crate::error::{CoreError, Result};
use crate::gimbal::Hybrid;
use crate::model::Model;
use crate::narx::NeuralModel;
use crate::net;
use crate::prediction::Mode;
use crate::ssm::{Scratch, StateModel};
use faer::c64;
use faer::linalg::solvers::SolveCore;
use faer::{Conj, Mat};
use std::f64::consts::{PI, TAU};

/// What a controller is designed on.
pub trait DesignPlant {
    /// The loop's sample rate (Hz).
    fn fs(&self) -> f64;
    /// `G(e^(j 2 pi f / fs))`, from the amplifier input (V) to the gyro rate (rad/s).
    fn response(&self, f_hz: f64) -> c64;
    /// The largest modulus of the closed loop's poles with `controller`, but for one at
    /// `z = 1` ([`Plant::closed_loop_radius`]); `None` where the plant is known by its
    /// response only.
    fn closed_loop_radius(&self, controller: &Controller) -> Option<f64>;
}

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
    /// `model` linearised at rest with zero input at `fs`: the physics model and the hybrid
    /// by their exact Jacobians, a neural state-space model by its exact Jacobians at the
    /// fixed point of its state equation, a network by its Jacobian at the rest its free run
    /// settles at ([`narx_plant`]).
    pub fn of(model: &Model, fs: f64) -> Result<Plant> {
        let hybrid = |h: &Hybrid| {
            let setup = h.setup(h.params(), fs, false).ok_or_else(|| {
                CoreError::setting("model", "its physical parameters are unphysical")
            })?;
            let rest = *setup.rest();
            Ok(state_plant(
                h,
                &setup,
                h.params(),
                &rest,
                0.0,
                (1.0, 1.0),
                fs,
            ))
        };
        match model {
            Model::Physics(m) => hybrid(&Hybrid::physics_only(*m.params(), Vec::new())?),
            Model::Hybrid(h) => hybrid(h),
            Model::Neural(m) => narx_plant(m, fs),
            Model::Equations(_) => Err(equations_not_yet()),
            Model::NeuralSs(m) => {
                if m.n_inputs() != 1 || m.n_outputs() != 1 {
                    return Err(one_in_one_out());
                }
                let spec = m.spec();
                let (su, sy) = (spec.input_scaling[0], spec.output_scaling[0]);
                let u0 = su.apply(0.0);
                let rest = fixed_point(m, m.params(), u0)?;
                Ok(state_plant(
                    m,
                    &(),
                    m.params(),
                    &rest,
                    u0,
                    (su.gain(), sy.unit()),
                    fs,
                ))
            }
        }
    }

    fn n(&self) -> usize {
        self.b.len()
    }
}

impl DesignPlant for Plant {
    fn fs(&self) -> f64 {
        self.fs
    }

    fn response(&self, f_hz: f64) -> c64 {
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

    /// With the controller `xc+ = Ac xc + Bc e`, `u = Cc xc + Dc e` and `e = -y` (the
    /// command at zero): `u = (Cc xc - Dc c x) / (1 + Dc d)`, `x+ = A x + b u`,
    /// `xc+ = Ac xc - Bc (c x + d u)`. A gimbal held by a spring has no rate at DC, so its
    /// zero at `z = 1` cancels an integrator's pole and leaves a closed-loop pole at 1: the
    /// line of sight held by its rate alone keeps whatever angle offset it has (there is no
    /// reference angle), which is no instability. Every other pole counts.
    fn closed_loop_radius(&self, controller: &Controller) -> Option<f64> {
        let (ac, bc, cc, dc) = controller.state_space();
        let (n, nc) = (self.n(), bc.len());
        let div = 1.0 + dc * self.d;
        // u = ux . x + uc . xc.
        let ux: Vec<f64> = self.c.iter().map(|c| -dc * c / div).collect();
        let uc: Vec<f64> = cc.iter().map(|c| c / div).collect();
        let m = Mat::<f64>::from_fn(n + nc, n + nc, |i, j| match (i < n, j < n) {
            (true, true) => self.a[i * n + j] + self.b[i] * ux[j],
            (true, false) => self.b[i] * uc[j - n],
            (false, true) => -bc[i - n] * (self.c[j] + self.d * ux[j]),
            (false, false) => ac[(i - n) * nc + j - n] - bc[i - n] * self.d * uc[j - n],
        });
        Some(m.eigenvalues().map_or(f64::NAN, |ev| {
            ev.iter()
                .filter(|z| (**z - c64::new(1.0, 0.0)).norm() > 1e-6)
                .map(|z| z.norm())
                .fold(0.0, f64::max)
        }))
    }
}

fn one_in_one_out() -> CoreError {
    CoreError::setting(
        "model",
        "the rate loop needs a model of one input and one output",
    )
}

/// A state model linearised at state `x` and input `u` (its own units): `A = F_x`,
/// `b = F_u`, `c = h_x`, rescaled by `(input gain, output unit)` to volts in and rad/s out.
fn state_plant<M: StateModel>(
    m: &M,
    setup: &M::Setup,
    params: &[f64],
    x: &[f64],
    u: f64,
    (in_gain, out_unit): (f64, f64),
    fs: f64,
) -> Plant {
    let (nx, np) = (m.n_states(), params.len());
    let mut scratch = Scratch::default();
    let (mut next, mut a, mut fp, mut b) = (
        vec![0.0; nx],
        vec![0.0; nx * nx],
        vec![0.0; nx * np],
        vec![0.0; nx],
    );
    m.step(
        setup,
        params,
        x,
        &[u],
        &mut next,
        Some((&mut a, &mut fp)),
        &mut scratch,
    );
    m.input_jacobian(setup, params, x, &[u], &mut b, &mut scratch);
    let (mut y, mut c, mut hp) = ([0.0], vec![0.0; nx], vec![0.0; np]);
    m.output(
        setup,
        params,
        x,
        &mut y,
        Some((&mut c, &mut hp)),
        &mut scratch,
    );
    b.iter_mut().for_each(|v| *v *= in_gain);
    c.iter_mut().for_each(|v| *v *= out_unit);
    Plant {
        a,
        b,
        c,
        d: 0.0,
        fs,
    }
}

/// The state where `x = F(x, u)`, by Newton's method from zero, each step halved until
/// the residual falls (with poles near 1, `F_x - I` is nearly singular and a full step
/// overshoots).
pub(super) fn fixed_point<M: StateModel<Setup = ()>>(
    m: &M,
    params: &[f64],
    u: f64,
) -> Result<Vec<f64>> {
    let (nx, np) = (m.n_states(), params.len());
    let mut scratch = Scratch::default();
    let (mut fx, mut fp) = (vec![0.0; nx * nx], vec![0.0; nx * np]);
    let mut residual = |x: &[f64], jac: Option<(&mut [f64], &mut [f64])>| {
        let mut next = vec![0.0; nx];
        m.step(&(), params, x, &[u], &mut next, jac, &mut scratch);
        let r: Vec<f64> = next.iter().zip(x).map(|(n, x)| n - x).collect();
        // The Euclidean norm: the Newton step descends it (not the largest entry).
        let norm = r.iter().map(|v| v * v).sum::<f64>().sqrt();
        (r, norm)
    };
    let mut x = vec![0.0; nx];
    let mut least = f64::INFINITY;
    for _ in 0..200 {
        let (r, norm) = residual(&x, Some((&mut fx, &mut fp)));
        least = least.min(norm);
        let scale = x.iter().fold(1.0, |s: f64, v| s.max(v.abs()));
        if !norm.is_finite() {
            break;
        }
        if norm <= 1e-13 * scale {
            return Ok(x);
        }
        // (F_x - I) dx = -(F(x) - x).
        let j = Mat::<f64>::from_fn(nx, nx, |i, k| fx[i * nx + k] - f64::from(u8::from(i == k)));
        let mut dx = Mat::<f64>::from_fn(nx, 1, |i, _| -r[i]);
        j.partial_piv_lu()
            .solve_in_place_with_conj(Conj::No, dx.as_mut());
        let mut t = 1.0;
        let moved = loop {
            let trial: Vec<f64> = (0..nx).map(|i| x[i] + t * dx[(i, 0)]).collect();
            if residual(&trial, None).1 < norm {
                break Some(trial);
            }
            t *= 0.5;
            if t < 1e-9 {
                break None;
            }
        };
        match moved {
            Some(next) => x = next,
            None => break,
        }
    }
    Err(CoreError::setting(
        "model",
        format!("its state equation with zero input has no rest that Newton's method finds (it stalls where x and F(x) still differ by {least:.1e}, in scaled units): there is no rest to linearise or control about"),
    ))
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
        return Err(one_in_one_out());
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

/// A model known by its simulated frequency response: its free run's answer to a small
/// multisine about rest, less its free run at rest, at the multisine's lines. Between lines
/// the response is interpolated in log frequency (magnitude in dB and unwrapped phase);
/// outside them it is held at the end lines'. The lines are 0.125 Hz apart at least: a
/// resonance narrower than that (the gimbal's spring mode at 1.8 Hz is 0.02 Hz wide, far
/// below any crossover) is seen only where a line falls on it; and where `|G|` is 70 dB or
/// more below its peak (above 300 Hz on the gimbal), what is left of the start-up
/// transient leaks into the lines by some tenths of a dB.
#[derive(Debug, Clone, PartialEq)]
pub struct FrequencyData {
    /// The lines (Hz), ascending.
    pub freq_hz: Vec<f64>,
    /// `G` at each line.
    pub response: Vec<c64>,
    /// The loop's sample rate (Hz).
    pub fs: f64,
    /// `ln |G|` and the unwrapped phase (degrees) at each line.
    log_mag: Vec<f64>,
    phase_deg: Vec<f64>,
}

/// One period of the multisine (s): every line is a whole number of cycles in it, and its
/// inverse is the resolution.
const RESPONSE_PERIOD_S: f64 = 8.0;
/// Periods played before the last is read, the first with the amplitude ramped in: the
/// gimbal's spring mode decays with a time constant of about 17 s, and what is left of its
/// start-up transient leaks into the lines near it.
const RESPONSE_PERIODS: usize = 9;
/// Multisine lines, log-spaced from the resolution to just below Nyquist.
const RESPONSE_LINES: usize = 600;

impl FrequencyData {
    /// `model`'s response at `fs` to a multisine of `rms` volts (seeded phases).
    pub fn simulated(model: &Model, fs: f64, rms: f64, seed: u64) -> Result<FrequencyData> {
        if !(rms.is_finite() && rms > 0.0) {
            return Err(CoreError::setting(
                "response-amplitude",
                "must be a positive number of volts",
            ));
        }
        let df = 1.0 / RESPONSE_PERIOD_S;
        let (lo, hi) = (df, 0.49 * fs);
        let mut lines: Vec<f64> = (0..RESPONSE_LINES)
            .map(|i| lo * (hi / lo).powf(i as f64 / (RESPONSE_LINES - 1) as f64))
            .map(|f| (f / df).round().max(1.0) * df)
            .collect();
        lines.dedup();
        let period = (RESPONSE_PERIOD_S * fs).round() as usize;
        let one = multisine(&lines, rms, seed, period, fs);
        let n = period * RESPONSE_PERIODS;
        let settle = n - period;
        let u: Vec<f64> = (0..n)
            .map(|i| {
                let ramp = (i as f64 / period as f64).min(1.0);
                one[i % period] * 0.5 * (1.0 - (PI * ramp).cos())
            })
            .collect();
        let free = |u: Vec<f64>| -> Result<Vec<f64>> {
            let ds = Dataset::siso("multisine", fs, u, vec![0.0; n])?;
            Ok(model.predict(&ds, Mode::FreeRun, 0)?.outputs.swap_remove(0))
        };
        let (with, without) = (free(u.clone())?, free(vec![0.0; n])?);
        let dy: Vec<f64> = with.iter().zip(&without).map(|(a, b)| a - b).collect();
        if dy.iter().any(|v| !v.is_finite()) {
            return Err(CoreError::Numerical(
                "the model's free run diverged under the multisine: it has no frequency response to design on".into(),
            ));
        }
        let response: Vec<c64> = lines
            .iter()
            .map(|&f| line(&dy[settle..], f, fs) / line(&u[settle..], f, fs))
            .collect();
        let log_mag = response.iter().map(|g| g.norm().ln()).collect();
        let phase_deg = crate::freq::unwrapped_deg(&response);
        Ok(FrequencyData {
            freq_hz: lines,
            response,
            fs,
            log_mag,
            phase_deg,
        })
    }
}

impl DesignPlant for FrequencyData {
    fn fs(&self) -> f64 {
        self.fs
    }

    fn response(&self, f_hz: f64) -> c64 {
        let f = &self.freq_hz;
        let last = f.len() - 1;
        let (i, t) = if f_hz <= f[0] {
            (0, 0.0)
        } else if f_hz >= f[last] {
            (last - 1, 1.0)
        } else {
            let i = f.partition_point(|&v| v <= f_hz) - 1;
            (i, (f_hz / f[i]).ln() / (f[i + 1] / f[i]).ln())
        };
        let at = |v: &[f64]| v[i] + t * (v[i + 1] - v[i]);
        c64::from_polar(at(&self.log_mag).exp(), at(&self.phase_deg).to_radians())
    }

    fn closed_loop_radius(&self, _controller: &Controller) -> Option<f64> {
        None
    }
}

/// Control design from a model from equations needs its equilibrium under a chosen input,
/// which the equations do not name yet.
pub(crate) fn equations_not_yet() -> CoreError {
    CoreError::setting(
        "model",
        "control design does not take a model from equations yet: fit the built-in physics or hybrid model for it",
    )
}
