//! The thesis's traditional model (Fig. 5.3/5.10): the linear block diagram as a
//! continuous state-space system, discretised exactly (zero-order hold) at the sample rate.
//!
//! States `x = [I, theta, omega, g, g']`: coil current (A), angle (rad), rate (rad/s), gyro
//! output (rad/s) and its derivative. Inputs `[VIN (V), 1]`: the constant second input
//! carries the bias torque. Output: the gyro rate `g`.

use super::GimbalParams;
use crate::dataset::Dataset;
use crate::error::{CoreError, Result};
use crate::expm::{expm_derivatives, expm_rows};
use crate::prediction::Prediction;
use serde::{Deserialize, Serialize};

/// Number of states of `x = [I, theta, omega, g, g']`.
pub const N_STATES: usize = 5;
/// The state the model outputs: the gyro rate `g`.
pub const OUTPUT: usize = 3;

/// Continuous-time `(A, B)`, row-major `5 x 5` and `5 x 2`.
pub fn continuous(p: &GimbalParams) -> ([f64; 25], [f64; 10]) {
    let (l, j) = (p.inductance, p.inertia);
    let wn2 = p.gyro_wn * p.gyro_wn;
    #[rustfmt::skip]
    let a = [
        -(p.resistance + p.amp_gain * p.current_scale) / l, 0.0, -p.back_emf / l, 0.0, 0.0,
        0.0, 0.0, 1.0, 0.0, 0.0,
        p.torque_constant / j, -p.spring / j, -p.damping / j, 0.0, 0.0,
        0.0, 0.0, 0.0, 0.0, 1.0,
        0.0, 0.0, wn2, -wn2, -p.gyro_wn / p.gyro_q,
    ];
    #[rustfmt::skip]
    let b = [
        p.amp_gain / l, 0.0,
        0.0, 0.0,
        0.0, p.bias_torque / j,
        0.0, 0.0,
        0.0, 0.0,
    ];
    (a, b)
}

/// The exact zero-order-hold discretisation at `fs`: `x(n+1) = Phi x(n) + Gamma [u(n), 1]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Discrete {
    /// `Phi = e^(A Ts)`, row-major `5 x 5`.
    pub phi: [f64; 25],
    /// `Gamma`, row-major `5 x 2`: the responses over one sample to `VIN` and to the constant
    /// input.
    pub gamma: [f64; 10],
}

/// `[[A, B], [0, 0]] Ts`, the matrix whose exponential holds `Phi` and `Gamma`, row-major
/// `7 x 7`.
fn augmented((a, b): &([f64; 25], [f64; 10]), ts: f64) -> Vec<f64> {
    let n = N_STATES + 2;
    (0..n * n)
        .map(|ik| {
            let (i, k) = (ik / n, ik % n);
            match (i < N_STATES, k < N_STATES) {
                (true, true) => a[i * N_STATES + k] * ts,
                (true, false) => b[i * 2 + (k - N_STATES)] * ts,
                _ => 0.0,
            }
        })
        .collect()
}

impl Discrete {
    /// `exp([[A, B], [0, 0]] Ts)` holds `Phi` and `Gamma` in its top rows.
    pub fn new(p: &GimbalParams, fs: f64) -> Self {
        Self::from_exp(&expm_rows(
            &augmented(&continuous(p), 1.0 / fs),
            N_STATES + 2,
        ))
    }

    /// The discretisation and its exact derivatives along the directions `d_ab` (each a
    /// derivative of `(A, B)`): the derivative of `exp(M)` along `dM` is the top-right block
    /// of Van Loan's `exp([[M, dM], [0, M]])` ([`expm_derivatives`]).
    pub fn with_derivatives(
        p: &GimbalParams,
        fs: f64,
        d_ab: &[([f64; 25], [f64; 10])],
    ) -> (Self, Vec<Self>) {
        let ts = 1.0 / fs;
        let m = augmented(&continuous(p), ts);
        let dms: Vec<Vec<f64>> = d_ab.iter().map(|d| augmented(d, ts)).collect();
        let derivatives = expm_derivatives(&m, &dms, N_STATES + 2)
            .iter()
            .map(|e| Self::from_exp(e))
            .collect();
        (Self::new(p, fs), derivatives)
    }

    /// `Phi` and `Gamma` from the top rows of a row-major `7 x 7` exponential.
    fn from_exp(e: &[f64]) -> Self {
        let n = N_STATES + 2;
        let mut phi = [0.0; 25];
        let mut gamma = [0.0; 10];
        for i in 0..N_STATES {
            phi[i * N_STATES..(i + 1) * N_STATES].copy_from_slice(&e[i * n..i * n + N_STATES]);
            gamma[i * 2] = e[i * n + N_STATES];
            gamma[i * 2 + 1] = e[i * n + N_STATES + 1];
        }
        Discrete { phi, gamma }
    }

    /// `Phi x + Gamma [u, c]`. The model's constant input `c` is 1 (it carries the bias
    /// torque); `u = c = 0` gives `Phi x` alone.
    pub fn step(&self, x: &[f64; N_STATES], u: f64, c: f64) -> [f64; N_STATES] {
        let mut next = [0.0; N_STATES];
        for (i, nx) in next.iter_mut().enumerate() {
            let row = &self.phi[i * N_STATES..(i + 1) * N_STATES];
            *nx = row.iter().zip(x).map(|(a, b)| a * b).sum::<f64>()
                + self.gamma[i * 2] * u
                + self.gamma[i * 2 + 1] * c;
        }
        next
    }

    /// Simulates from `x0`, returning every state after each sample's update is applied to
    /// the sample before it: `states[n]` is the state at sample `n`.
    pub fn simulate(&self, x0: [f64; N_STATES], u: &[f64]) -> Vec<[f64; N_STATES]> {
        let mut x = x0;
        let mut out = Vec::with_capacity(u.len());
        for &un in u {
            out.push(x);
            x = self.step(&x, un, 1.0);
        }
        out
    }
}

/// Rest with zero input: the bias torque holds the angle at `bias / Ks`, all else zero.
pub fn rest_state(p: &GimbalParams) -> [f64; N_STATES] {
    [0.0, p.bias_torque / p.spring, 0.0, 0.0, 0.0]
}

/// Checks that `ds` is a gimbal record (one input, one output) with samples to score after
/// `init`.
pub(crate) fn check_gimbal_record(ds: &Dataset, init: usize) -> Result<()> {
    if ds.n_inputs() != 1 || ds.n_outputs() != 1 {
        return Err(CoreError::InvalidData(format!(
            "`{}` has {} input(s) and {} output(s); the gimbal model has one of each",
            ds.name(),
            ds.n_inputs(),
            ds.n_outputs()
        )));
    }
    if init >= ds.len() {
        return Err(CoreError::InvalidData(format!(
            "`{}` has {} samples; the initialisation window of {init} leaves none to score",
            ds.name(),
            ds.len()
        )));
    }
    Ok(())
}

/// The traditional model as a model like any other: an output-error model, so its
/// prediction at every horizon is its simulation from rest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "GimbalParams", into = "GimbalParams")]
pub struct PhysicsModel {
    params: GimbalParams,
}

impl TryFrom<GimbalParams> for PhysicsModel {
    type Error = CoreError;
    fn try_from(params: GimbalParams) -> Result<Self> {
        PhysicsModel::new(params)
    }
}

impl From<PhysicsModel> for GimbalParams {
    fn from(m: PhysicsModel) -> Self {
        m.params
    }
}

impl PhysicsModel {
    /// Checks that every parameter is physical: positive, except the bias torque (any sign).
    pub fn new(params: GimbalParams) -> Result<Self> {
        params.validate()?;
        Ok(PhysicsModel { params })
    }

    /// The physical parameters.
    pub fn params(&self) -> &GimbalParams {
        &self.params
    }

    /// Simulates the gyro output from rest; the first `init` samples are not scored.
    pub fn predict(&self, ds: &Dataset, init: usize) -> Result<Prediction> {
        check_gimbal_record(ds, init)?;
        let states = Discrete::new(&self.params, ds.fs())
            .simulate(rest_state(&self.params), &ds.inputs()[0].data);
        let mut y: Vec<f64> = states.iter().map(|x| x[OUTPUT]).collect();
        y[..init].copy_from_slice(&ds.outputs()[0].data[..init]);
        Ok(Prediction {
            outputs: vec![y],
            first: init,
        })
    }
}
