//! The extended Kalman filter on a physics or hybrid model: the state `z = [x, theta]` holds
//! the model's five states and the log ratios (the bias: its offset) of the physical
//! parameters it adapts, which walk at random (fading memory on their covariance).
//!
//! One sample: the measurement `y(n) = x_OUTPUT(n) + v` corrects the prior, then the model
//! steps to `x(n+1) = F(x(n), u(n); theta)` with the Jacobian `A = [[F_x, F_theta], [0, I]]`
//! its state model gives, `P = A P A^T + Q`. `Q` on the states is an unmodelled torque
//! (white, held over each sample) through the torque's column of the discretisation.
//!
//! Guards, so that an input that does not excite the plant neither winds the covariance up
//! nor lets it blow up: forgetting follows the information, it applies only after a
//! measurement that told about a parameter (removed a share of its variance) at least
//! [`QUIET`] times what forgetting discards (`1 - lambda`), so a quiet spell keeps what was
//! learnt; the
//! parameters' variances are capped at their prior (a variance past its cap scales its row
//! and column down, which keeps `P` positive semi-definite);
//! the update is in Joseph form and `P` is kept symmetric; a parameter stays within a
//! factor [`RANGE`] of its start; a step to unphysical parameters is refused; a state that
//! diverges is reset to rest with the prior covariance. Each counts as a guard event.

use super::{AdaptSettings, Adapter};
use crate::error::{CoreError, Result};
use crate::gimbal::hybrid::HybridSetup;
use crate::gimbal::linear::{Discrete, N_STATES, OUTPUT};
use crate::gimbal::{FitParam, GimbalParams, Hybrid, PhysicsModel};
use crate::model::Model;
use crate::ssm::{Scratch, StateModel};

/// A physical parameter stays within this factor of its start (the bias: within this many
/// times the torque of one ampere).
const RANGE: f64 = 4.0;
/// Prior standard deviation of a log ratio: 10 %.
const PRIOR_LOG: f64 = 0.1;
/// Cap on a log ratio's standard deviation: its prior, so that a quiet spell cannot wind it up.
const CAP_LOG: f64 = 0.1;
/// Unmodelled torque's standard deviation per sample, as a share of the measurement noise
/// it would cause in the rate over one sample.
const PROCESS_SHARE: f64 = 0.1;
/// A measurement that removes less than this share of what forgetting discards from a
/// parameter's variance counts as quiet: no forgetting after it. At rest the share is
/// about 1e-5 of what broadband excitation gives, so the threshold is not critical.
pub const QUIET: f64 = 0.01;
/// The discretisation (a matrix exponential and its derivatives, most of an update's cost)
/// is recomputed once a parameter has moved this far (in log ratio; for the bias, in
/// shares of the torque of one ampere) from where it was last computed: 0.01 %, far below
/// what the estimates resolve.
const RELINEARISE: f64 = 1e-4;
/// The rate state, which the unmodelled torque's size is set by.
const RATE: usize = 2;
/// An [`Ekf`]'s parts ([`Ekf::design`]): the model in adaptation form (its free parameters,
/// first in its parameters, are the adapted ones) and the filter's constants.
pub struct EkfDesign<'a> {
    /// The model; the filter starts at its parameters.
    pub model: &'a Hybrid,
    /// Sample rate (Hz).
    pub fs: f64,
    /// Process noise on the states, row-major `5 x 5`.
    pub q: &'a [f64],
    /// The covariance of `[x, theta]` at the start, row-major.
    pub p0: &'a [f64],
    /// Measurement noise variance.
    pub r: f64,
    /// Forgetting factor.
    pub forgetting: f64,
    /// Per adapted parameter: how far it moves before the discretisation is recomputed,
    /// its bound and the cap on its variance.
    pub tolerance: &'a [f64],
    /// See `tolerance`.
    pub bound: &'a [f64],
    /// See `tolerance`.
    pub cap: &'a [f64],
}

/// The filter; see the module documentation.
pub struct Ekf {
    model: Hybrid,
    /// The source was a physics model (so [`Adapter::model`] gives one back).
    physics_source: bool,
    params: Vec<f64>,
    /// Number of adapted parameters: `params[..nc]`.
    nc: usize,
    fs: f64,
    setup: HybridSetup,
    /// The adapted parameters `setup` was computed at.
    setup_at: Vec<f64>,
    /// How far each may move before the setup is recomputed.
    tolerance: Vec<f64>,
    /// The prior state `x(n | n-1)`.
    x: Vec<f64>,
    /// Covariance of `[x, theta]`, row-major.
    p: Vec<f64>,
    p0: Vec<f64>,
    /// Process noise on the states, row-major `5 x 5`.
    q: Vec<f64>,
    r: f64,
    forgetting: f64,
    /// Whether the last measurement was informative enough to forget by.
    informative: bool,
    /// Per adapted parameter: its bound and the cap on its variance.
    bound: Vec<f64>,
    cap: Vec<f64>,
    guard_events: usize,
    fx: Vec<f64>,
    fp: Vec<f64>,
    scratch: Scratch,
}

impl Ekf {
    /// `model` in adaptation form (the adapted parameters first, at their start), at `fs`,
    /// with measurement noise `noise` (standard deviation in the output's units);
    /// `physics_source` when it stands for a physics model.
    pub fn new(
        model: Hybrid,
        settings: &AdaptSettings,
        fs: f64,
        noise: f64,
        physics_source: bool,
    ) -> Result<Self> {
        let params = model.params().to_vec();
        let nc = model.spec().free.len();
        let setup = model
            .setup(&params, fs, true)
            .ok_or_else(|| CoreError::setting("model", "its physical parameters are unphysical"))?;
        let physics = model.physics();
        // Per parameter: (prior sd, cap sd, bound) in its own coordinate.
        let amp = physics.torque_constant;
        let scales: Vec<(f64, f64, f64)> = model
            .spec()
            .free
            .iter()
            .map(|f| match f {
                FitParam::Bias => (PRIOR_LOG * amp, CAP_LOG * amp, RANGE * amp),
                _ => (PRIOR_LOG, CAP_LOG, RANGE.ln()),
            })
            .collect();
        let nz = N_STATES + nc;
        let mut p0 = vec![0.0; nz * nz];
        for (i, (prior, _, _)) in scales.iter().enumerate() {
            p0[(N_STATES + i) * nz + N_STATES + i] = prior * prior;
        }
        // The torque's column: the state after one sample of a unit torque.
        let unit = Discrete::new(
            &GimbalParams {
                bias_torque: 1.0,
                ..physics
            },
            fs,
        );
        let gamma: Vec<f64> = (0..N_STATES).map(|k| unit.gamma[k * 2 + 1]).collect();
        let sd_torque = PROCESS_SHARE * noise / gamma[RATE].abs().max(f64::MIN_POSITIVE);
        let q = (0..N_STATES * N_STATES)
            .map(|i| sd_torque * sd_torque * gamma[i / N_STATES] * gamma[i % N_STATES])
            .collect();
        let mut x = vec![0.0; N_STATES];
        model.initial(&setup, &params, &[], &[], 0, &mut x, None);
        Ok(Ekf {
            physics_source,
            setup_at: params[..nc].to_vec(),
            tolerance: scales
                .iter()
                .map(|s| RELINEARISE * s.0 / PRIOR_LOG)
                .collect(),
            nc,
            fs,
            setup,
            x,
            p: p0.clone(),
            p0,
            q,
            r: noise * noise,
            forgetting: settings.forgetting,
            informative: false,
            bound: scales.iter().map(|s| s.2).collect(),
            cap: scales.iter().map(|s| s.1 * s.1).collect(),
            guard_events: 0,
            fx: vec![0.0; N_STATES * N_STATES],
            fp: vec![0.0; N_STATES * params.len()],
            scratch: Scratch::default(),
            params,
            model,
        })
    }

    /// What the filter is made of, for runtimes outside this crate (the C export).
    pub fn design(&self) -> EkfDesign<'_> {
        EkfDesign {
            model: &self.model,
            fs: self.fs,
            q: &self.q,
            p0: &self.p0,
            r: self.r,
            forgetting: self.forgetting,
            tolerance: &self.tolerance,
            bound: &self.bound,
            cap: &self.cap,
        }
    }

    fn nz(&self) -> usize {
        N_STATES + self.nc
    }

    /// Corrects the prior with `y`: Joseph form for the scalar measurement of the output
    /// state.
    fn correct(&mut self, y: f64) {
        let nz = self.nz();
        let p = &mut self.p;
        let s = p[OUTPUT * nz + OUTPUT] + self.r;
        let k: Vec<f64> = (0..nz).map(|i| p[i * nz + OUTPUT] / s).collect();
        let row: Vec<f64> = (0..nz).map(|j| p[OUTPUT * nz + j]).collect();
        let innovation = y - self.x[OUTPUT];
        // The share of each parameter's variance this measurement removes.
        self.informative = (N_STATES..nz)
            .any(|d| row[d] * row[d] / (s * p[d * nz + d]) > QUIET * (1.0 - self.forgetting));
        for i in 0..nz {
            for j in 0..nz {
                p[i * nz + j] += -k[i] * row[j] - row[i] * k[j] + s * k[i] * k[j];
            }
        }
        super::symmetrise(p, nz);
        for (xi, ki) in self.x.iter_mut().zip(&k) {
            *xi += ki * innovation;
        }
        let before = self.params[..self.nc].to_vec();
        for (i, t) in self.params[..self.nc].iter_mut().enumerate() {
            *t = (*t + k[N_STATES + i] * innovation).clamp(-self.bound[i], self.bound[i]);
        }
        let moved = self.params[..self.nc]
            .iter()
            .zip(&self.setup_at)
            .zip(&self.tolerance)
            .any(|((t, s), tol)| (t - s).abs() > *tol);
        if !moved {
            return;
        }
        match self.model.setup(&self.params, self.fs, true) {
            Some(setup) => {
                self.setup = setup;
                self.setup_at.copy_from_slice(&self.params[..self.nc]);
            }
            None => {
                self.params[..self.nc].copy_from_slice(&before);
                self.guard_events += 1;
            }
        }
    }

    /// Steps the state with `u` and propagates the covariance.
    fn propagate(&mut self, u: f64) {
        let (nz, nc, np) = (self.nz(), self.nc, self.params.len());
        let mut next = vec![0.0; N_STATES];
        self.model.step(
            &self.setup,
            &self.params,
            &self.x,
            &[u],
            &mut next,
            Some((&mut self.fx, &mut self.fp)),
            &mut self.scratch,
        );
        if super::diverged(&next) {
            self.model
                .initial(&self.setup, &self.params, &[], &[], 0, &mut self.x, None);
            self.p.copy_from_slice(&self.p0);
            self.guard_events += 1;
            return;
        }
        self.x = next;
        // A = [[F_x, F_theta], [0, I]].
        let mut a = vec![0.0; nz * nz];
        for i in 0..N_STATES {
            a[i * nz..i * nz + N_STATES].copy_from_slice(&self.fx[i * N_STATES..][..N_STATES]);
            a[i * nz + N_STATES..(i + 1) * nz].copy_from_slice(&self.fp[i * np..][..nc]);
        }
        for i in N_STATES..nz {
            a[i * nz + i] = 1.0;
        }
        let ap = multiply(&a, &self.p, nz, false);
        self.p = multiply(&ap, &a, nz, true);
        for i in 0..N_STATES {
            for j in 0..N_STATES {
                self.p[i * nz + j] += self.q[i * N_STATES + j];
            }
        }
        if self.informative {
            for i in N_STATES..nz {
                for j in N_STATES..nz {
                    self.p[i * nz + j] /= self.forgetting;
                }
            }
        }
        for (i, &cap) in self.cap.iter().enumerate() {
            let d = N_STATES + i;
            let v = self.p[d * nz + d];
            if v > cap {
                let s = (cap / v).sqrt();
                for j in 0..nz {
                    self.p[d * nz + j] *= s;
                    self.p[j * nz + d] *= s;
                }
            }
        }
        super::symmetrise(&mut self.p, nz);
    }

    fn adapted(&self) -> Result<Hybrid> {
        self.model.with_params(self.params.clone())
    }
}

/// `a b` (or `a b^T`) of square row-major matrices of size `n`.
fn multiply(a: &[f64], b: &[f64], n: usize, transpose_b: bool) -> Vec<f64> {
    let mut c = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            c[i * n + j] = (0..n)
                .map(|k| {
                    a[i * n + k]
                        * if transpose_b {
                            b[j * n + k]
                        } else {
                            b[k * n + j]
                        }
                })
                .sum();
        }
    }
    c
}

impl Adapter for Ekf {
    fn first(&self) -> usize {
        0
    }

    fn update(&mut self, u: &[f64], y: &[f64]) -> Vec<f64> {
        let predicted = self.x[OUTPUT];
        self.correct(y[0]);
        self.propagate(u[0]);
        vec![predicted]
    }

    fn ahead(&self, inputs: &[&[f64]]) -> Vec<f64> {
        super::state_ahead(&self.model, &self.setup, &self.params, &self.x, inputs)
    }

    fn names(&self) -> Vec<String> {
        self.model
            .spec()
            .free
            .iter()
            .map(|f| f.name().to_string())
            .collect()
    }

    fn values(&self) -> Vec<f64> {
        let physics = self.adapted().map_or(self.model.physics(), |h| h.physics());
        self.model
            .spec()
            .free
            .iter()
            .map(|f| f.get(&physics))
            .collect()
    }

    fn model(&self) -> Result<Model> {
        let h = self.adapted()?;
        Ok(if self.physics_source {
            Model::Physics(PhysicsModel::new(h.physics())?)
        } else {
            Model::Hybrid(h)
        })
    }

    fn guard_events(&self) -> usize {
        self.guard_events
    }
}
