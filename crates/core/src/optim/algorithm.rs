//! The optimisers, one step at a time; the loop in [`super::run`] owns stopping.

use super::problem::LeastSquares;
use super::StopReason;
use crate::error::{CoreError, Result};
use crate::kernels::{self, Level};
use faer::linalg::solvers::Solve;
use faer::{Mat, Side};
use serde::{Deserialize, Serialize};

/// Levenberg-Marquardt settings, with MATLAB `trainlm` defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LmSettings {
    /// Initial damping mu.
    pub mu: f64,
    /// Factor on mu after an accepted step, in (0, 1).
    pub mu_dec: f64,
    /// Factor on mu after a rejected step, above 1.
    pub mu_inc: f64,
    /// The run stops ([`StopReason::MuMax`]) once mu exceeds this.
    pub mu_max: f64,
    /// The matrix mu multiplies; [`Damping::Identity`] when absent from a file.
    #[serde(default)]
    pub damping: Damping,
}

/// The matrix that mu multiplies in `(J^T J + mu D) dx = J^T e`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Damping {
    /// `D = I`, as MATLAB `trainlm`.
    #[default]
    Identity,
    /// `D = diag(J^T J)`, as Marquardt and MINPACK: invariant to the scale of each
    /// parameter. Simulation-error problems need it: near the unit circle, sensitivities
    /// grow so large that `mu I` stays negligible up to any sensible `mu_max`, and no step
    /// ever shrinks enough to be accepted.
    Diagonal,
}

impl Default for LmSettings {
    fn default() -> Self {
        LmSettings {
            mu: 1e-3,
            mu_dec: 0.1,
            mu_inc: 10.0,
            mu_max: 1e10,
            damping: Damping::Identity,
        }
    }
}

/// Gradient descent with momentum (MATLAB `traingdm` batch, `learngdm` sequential).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GdmSettings {
    /// Learning rate applied to the gradient of the mean squared error (batch) or of one
    /// squared error (sequential).
    pub lr: f64,
    /// Momentum constant in [0, 1).
    pub momentum: f64,
    /// Update after every sample (online) instead of once per epoch.
    pub sequential: bool,
}

impl Default for GdmSettings {
    fn default() -> Self {
        GdmSettings {
            lr: 0.01,
            momentum: 0.9,
            sequential: false,
        }
    }
}

/// Resilient backpropagation, with MATLAB `trainrp` defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RpropSettings {
    /// Initial step size of every parameter.
    pub delta0: f64,
    /// Factor on a step size while the gradient keeps its sign, above 1.
    pub inc: f64,
    /// Factor on a step size when the gradient changes sign, in (0, 1).
    pub dec: f64,
    /// Upper limit of every step size.
    pub delta_max: f64,
}

impl Default for RpropSettings {
    fn default() -> Self {
        RpropSettings {
            delta0: 0.07,
            inc: 1.2,
            dec: 0.5,
            delta_max: 50.0,
        }
    }
}

/// A training algorithm and its settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "name", rename_all = "kebab-case")]
pub enum Algorithm {
    /// Levenberg-Marquardt (MATLAB `trainlm`).
    Lm(LmSettings),
    /// Gradient descent with momentum (MATLAB `traingdm`, `learngdm`).
    Gdm(GdmSettings),
    /// Resilient backpropagation (MATLAB `trainrp`).
    Rprop(RpropSettings),
}

impl Algorithm {
    /// Checks the settings; errors name the field.
    pub fn check(&self) -> Result<()> {
        let positive = |field: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(CoreError::setting(
                    field,
                    format!("must be a positive number, got {v}"),
                ))
            }
        };
        match *self {
            Algorithm::Lm(s) => {
                positive("mu", s.mu)?;
                positive("mu-max", s.mu_max)?;
                if !(s.mu_dec > 0.0 && s.mu_dec < 1.0) {
                    return Err(CoreError::setting("mu-dec", "must lie in (0, 1)"));
                }
                if !(s.mu_inc > 1.0 && s.mu_inc.is_finite()) {
                    return Err(CoreError::setting("mu-inc", "must be above 1"));
                }
            }
            Algorithm::Gdm(s) => {
                positive("lr", s.lr)?;
                if !(0.0..1.0).contains(&s.momentum) {
                    return Err(CoreError::setting("momentum", "must lie in [0, 1)"));
                }
            }
            Algorithm::Rprop(s) => {
                positive("delta0", s.delta0)?;
                positive("delta-max", s.delta_max)?;
                if !(s.dec > 0.0 && s.dec < 1.0 && s.inc > 1.0 && s.inc.is_finite()) {
                    return Err(CoreError::setting("rprop", "need 0 < dec < 1 < inc"));
                }
            }
        }
        Ok(())
    }

    pub(super) fn start(&self, problem: &dyn LeastSquares, params: &[f64]) -> Optimizer {
        let p = problem.n_params();
        let mut opt = Optimizer {
            algorithm: *self,
            mu: match self {
                Algorithm::Lm(s) => s.mu,
                _ => 0.0,
            },
            sse: 0.0,
            jtj: vec![0.0; p * p],
            jte: vec![0.0; p],
            memory: vec![0.0; p],
            steps: match self {
                Algorithm::Rprop(s) => vec![s.delta0; p],
                _ => Vec::new(),
            },
        };
        opt.evaluate(problem, params);
        opt
    }
}

/// Solves `a x = b` for a symmetric positive definite row-major `p x p` matrix by Cholesky
/// (faer's under the fused kernels, [`kernels::cholesky_solve`] under the portable ones);
/// `None` when `a` is not positive definite.
fn solve_spd(a: &[f64], b: &[f64], p: usize) -> Option<Vec<f64>> {
    if kernels::level() != Level::Fma {
        return kernels::cholesky_solve(a, b, p);
    }
    let llt = Mat::<f64>::from_fn(p, p, |i, j| a[i * p + j])
        .llt(Side::Lower)
        .ok()?;
    let mut x = Mat::<f64>::from_fn(p, 1, |i, _| b[i]);
    llt.solve_in_place(&mut x);
    Some((0..p).map(|i| x[(i, 0)]).collect())
}

/// An optimiser's state between epochs; `sse`, `jtj` and `jte` belong to the current
/// parameters.
pub(super) struct Optimizer {
    algorithm: Algorithm,
    mu: f64,
    sse: f64,
    jtj: Vec<f64>,
    jte: Vec<f64>,
    /// Previous update (momentum) or previous gradient (Rprop).
    memory: Vec<f64>,
    /// Rprop step sizes.
    steps: Vec<f64>,
}

impl Optimizer {
    fn evaluate(&mut self, problem: &dyn LeastSquares, params: &[f64]) {
        self.sse = problem.normal_equations(params, &mut self.jtj, &mut self.jte);
    }

    pub fn sse(&self) -> f64 {
        self.sse
    }

    /// Norm of the gradient of the sum of squared errors, `2 |J^T e|`.
    pub fn grad_norm(&self) -> f64 {
        2.0 * self.jte.iter().map(|g| g * g).sum::<f64>().sqrt()
    }

    pub fn mu(&self) -> Option<f64> {
        matches!(self.algorithm, Algorithm::Lm(_)).then_some(self.mu)
    }

    /// One epoch. Returns a stop reason when the algorithm cannot go on.
    pub fn step(
        &mut self,
        problem: &dyn LeastSquares,
        params: &mut [f64],
    ) -> Result<Option<StopReason>> {
        match self.algorithm {
            Algorithm::Lm(s) => return Ok(self.lm_step(s, problem, params)),
            Algorithm::Gdm(s) if s.sequential => {
                let (lr, mc) = (s.lr, s.momentum);
                let memory = &mut self.memory;
                // d(e^2)/dw = -2 e dy/dw; the update follows the negative gradient.
                problem.for_each_sample(params, &mut |w, grad, e| {
                    for ((wi, mi), gi) in w.iter_mut().zip(memory.iter_mut()).zip(grad) {
                        *mi = mc * *mi + (1.0 - mc) * lr * 2.0 * e * gi;
                        *wi += *mi;
                    }
                })?;
            }
            Algorithm::Gdm(s) => {
                let scale = 2.0 / problem.n_residuals() as f64;
                for ((wi, mi), gi) in params.iter_mut().zip(&mut self.memory).zip(&self.jte) {
                    *mi = s.momentum * *mi + (1.0 - s.momentum) * s.lr * scale * gi;
                    *wi += *mi;
                }
            }
            Algorithm::Rprop(s) => {
                for (((wi, prev), step), &g) in params
                    .iter_mut()
                    .zip(&mut self.memory)
                    .zip(&mut self.steps)
                    .zip(&self.jte)
                {
                    // `g` is the descent direction (J^T e); only its sign is used.
                    let agreement = *prev * g;
                    if agreement > 0.0 {
                        *step = (*step * s.inc).min(s.delta_max);
                    } else if agreement < 0.0 {
                        *step *= s.dec;
                    }
                    *wi += step.copysign(g) * (g != 0.0) as u8 as f64;
                    *prev = g;
                }
            }
        }
        self.evaluate(problem, params);
        Ok((!self.sse.is_finite()).then_some(StopReason::NonFinite))
    }

    /// MATLAB `trainlm`: try `(J^T J + mu D) dx = J^T e` (`D` per [`Damping`]); accept the
    /// first step that lowers the error and divide mu by 10, else multiply mu by 10 and
    /// retry, up to `mu_max`. A failed Cholesky counts as a rejected step.
    fn lm_step(
        &mut self,
        s: LmSettings,
        problem: &dyn LeastSquares,
        params: &mut [f64],
    ) -> Option<StopReason> {
        let p = params.len();
        let mut trial = vec![0.0; p];
        let damping: Vec<f64> = match s.damping {
            Damping::Identity => vec![1.0; p],
            // A parameter the data do not touch still gets a positive weight.
            Damping::Diagonal => (0..p)
                .map(|i| self.jtj[i * p + i].max(f64::MIN_POSITIVE))
                .collect(),
        };
        loop {
            let mut a = self.jtj.clone();
            for (i, d) in damping.iter().enumerate() {
                a[i * p + i] += self.mu * d;
            }
            if let Some(dx) = solve_spd(&a, &self.jte, p) {
                for ((t, w), d) in trial.iter_mut().zip(params.iter()).zip(&dx) {
                    *t = w + d;
                }
                let sse = problem.sse(&trial);
                if sse.is_finite() && sse < self.sse {
                    params.copy_from_slice(&trial);
                    self.mu = (self.mu * s.mu_dec).max(1e-20);
                    self.evaluate(problem, params);
                    return None;
                }
            }
            self.mu *= s.mu_inc;
            if self.mu > s.mu_max {
                return Some(StopReason::MuMax);
            }
        }
    }
}
