//! The optimisers, one step at a time; the loop in [`super::run`] owns stopping.

use super::problem::LeastSquares;
use super::StopReason;
use crate::error::{CoreError, Result};
use crate::kernels::Cholesky;
use serde::{Deserialize, Serialize};

/// MINPACK's default initial radius, as a multiple of the scaled parameters' length.
const TR_FACTOR: f64 = 100.0;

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
    /// The matrix mu multiplies; [`Damping::Identity`] when absent from a file. Under
    /// [`LmStrategy::TrustRegion`], the scaling of the step's length.
    #[serde(default)]
    pub damping: Damping,
    /// How mu moves; [`LmStrategy::Schedule`] when absent from a file.
    #[serde(default)]
    pub strategy: LmStrategy,
}

/// How Levenberg-Marquardt chooses mu from epoch to epoch.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LmStrategy {
    /// MATLAB `trainlm`: mu divided by `mu_dec` after an accepted step, multiplied by
    /// `mu_inc` after a rejected one.
    #[default]
    Schedule,
    /// Moré's trust region (MINPACK `lmder`): the step's scaled length is held within a
    /// radius that grows or shrinks with how well the quadratic model predicted the
    /// decrease, and mu is the one whose step has that length. `mu`, `mu_dec`, `mu_inc`
    /// and `mu_max` are not used; the run stops ([`StopReason::MuMax`]) when the radius
    /// shrinks to rounding without an accepted step.
    TrustRegion,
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
            strategy: LmStrategy::Schedule,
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
            spare_jtj: Vec::new(),
            spare_jte: Vec::new(),
            memory: vec![0.0; p],
            steps: match self {
                Algorithm::Rprop(s) => vec![s.delta0; p],
                _ => Vec::new(),
            },
            scale: Vec::new(),
            radius: 0.0,
        };
        opt.evaluate(problem, params);
        opt
    }
}

/// The Cholesky factor of `J^T J` (row-major `p x p`) with `damping` added to its
/// diagonal; `None` when that is not positive definite. Both LM strategies damp through it.
fn damped(jtj: &[f64], p: usize, damping: impl Iterator<Item = f64>) -> Option<Cholesky> {
    let mut a = jtj.to_vec();
    for (i, v) in damping.enumerate() {
        a[i * p + i] += v;
    }
    Cholesky::factor(&a, p)
}

/// `|D x|` for the diagonal `d`.
fn scaled_norm(x: &[f64], d: &[f64]) -> f64 {
    x.iter()
        .zip(d)
        .map(|(x, d)| (x * d) * (x * d))
        .sum::<f64>()
        .sqrt()
}

/// An optimiser's state between epochs; `sse`, `jtj` and `jte` belong to the current
/// parameters.
pub(super) struct Optimizer {
    algorithm: Algorithm,
    mu: f64,
    sse: f64,
    jtj: Vec<f64>,
    jte: Vec<f64>,
    /// Where LM evaluates an accepted step's normal equations before they replace `jtj`
    /// and `jte`; empty before the first.
    spare_jtj: Vec<f64>,
    spare_jte: Vec<f64>,
    /// Previous update (momentum) or previous gradient (Rprop).
    memory: Vec<f64>,
    /// Rprop step sizes.
    steps: Vec<f64>,
    /// The trust region's scaling `D` (its running maximum); empty before its first step.
    scale: Vec<f64>,
    /// The trust region's radius; 0 before the first step.
    radius: f64,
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
            Algorithm::Lm(s) if s.strategy == LmStrategy::TrustRegion => {
                return Ok(self.trust_region_step(s, problem, params))
            }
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
            if let Some(dx) = damped(&self.jtj, p, damping.iter().map(|d| self.mu * d))
                .map(|c| c.solve(&self.jte))
            {
                for ((t, w), d) in trial.iter_mut().zip(params.iter()).zip(&dx) {
                    *t = w + d;
                }
                let sse = problem.sse(&trial);
                if sse.is_finite() && sse < self.sse {
                    // A point whose error is finite but whose Jacobian is not (a stiff
                    // simulation's sensitivities overflow before its states do) cannot be
                    // stepped from: refuse it as a step that raised the error. Its normal
                    // equations go to spare buffers, kept only where they are finite.
                    self.spare_jtj.resize(p * p, 0.0);
                    self.spare_jte.resize(p, 0.0);
                    let sse =
                        problem.normal_equations(&trial, &mut self.spare_jtj, &mut self.spare_jte);
                    if sse.is_finite() {
                        std::mem::swap(&mut self.jtj, &mut self.spare_jtj);
                        std::mem::swap(&mut self.jte, &mut self.spare_jte);
                        self.sse = sse;
                        params.copy_from_slice(&trial);
                        self.mu = (self.mu * s.mu_dec).max(1e-20);
                        return None;
                    }
                }
            }
            self.mu *= s.mu_inc;
            if self.mu > s.mu_max {
                return Some(StopReason::MuMax);
            }
        }
    }

    /// Moré's trust-region step (MINPACK `lmder`, on the normal equations): find mu so
    /// that the step `(J^T J + mu D^2) dx = J^T e` has `|D dx|` within 10 % of the radius
    /// (Newton on `|D dx(mu)| - radius`, at most 10 factorisations), then compare the
    /// actual decrease with the quadratic model's. A ratio below 1e-4 rejects the step and
    /// shrinks the radius; above 0.75 the radius doubles. `D` is the running maximum of
    /// the Jacobian's column norms ([`Damping::Diagonal`]) or `I` ([`Damping::Identity`]).
    fn trust_region_step(
        &mut self,
        s: LmSettings,
        problem: &dyn LeastSquares,
        params: &mut [f64],
    ) -> Option<StopReason> {
        let p = params.len();
        self.scale.resize(p, 0.0);
        for (i, d) in self.scale.iter_mut().enumerate() {
            let column = match s.damping {
                Damping::Identity => 1.0,
                Damping::Diagonal => self.jtj[i * p + i].sqrt(),
            };
            *d = d.max(if column > 0.0 { column } else { 1.0 });
        }
        let d = self.scale.clone();
        let first = self.radius == 0.0;
        if first {
            self.radius = match TR_FACTOR * scaled_norm(params, &d) {
                r if r > 0.0 => r,
                _ => TR_FACTOR,
            };
            self.mu = 0.0;
        }
        let mut trial = vec![0.0; p];
        let fnorm = self.sse.sqrt();
        loop {
            let Some((dx, mu)) = self.constrained_step(&d, self.radius) else {
                return Some(StopReason::MuMax);
            };
            self.mu = mu;
            let dnorm = scaled_norm(&dx, &d);
            if first {
                self.radius = self.radius.min(dnorm);
            }
            // The model's decrease: |J dx|^2 + 2 mu |D dx|^2 (relative to the SSE).
            let jdx2: f64 = (0..p)
                .map(|i| dx[i] * (0..p).map(|j| self.jtj[i * p + j] * dx[j]).sum::<f64>())
                .sum();
            let predicted = (jdx2 + 2.0 * mu * dnorm * dnorm) / self.sse;
            let directional = -(jdx2 + mu * dnorm * dnorm) / self.sse;
            for ((t, w), x) in trial.iter_mut().zip(params.iter()).zip(&dx) {
                *t = w + x;
            }
            let sse = problem.sse(&trial);
            let actual = if sse.is_finite() && 0.1 * sse.sqrt() < fnorm {
                1.0 - sse / self.sse
            } else {
                -1.0
            };
            let ratio = if predicted > 0.0 {
                actual / predicted
            } else {
                0.0
            };
            if ratio <= 0.25 {
                let mut shrink = if actual >= 0.0 {
                    0.5
                } else {
                    0.5 * directional / (directional + 0.5 * actual)
                };
                if 0.1 * sse.sqrt() >= fnorm || !sse.is_finite() || shrink < 0.1 {
                    shrink = 0.1;
                }
                self.radius = shrink * self.radius.min(dnorm / 0.1);
                // The next search starts from a mu that fits the smaller radius.
                self.mu = mu / shrink;
            } else if mu == 0.0 || ratio >= 0.75 {
                self.radius = dnorm / 0.5;
                self.mu = 0.5 * mu;
            }
            if ratio >= 1e-4 && sse < self.sse {
                params.copy_from_slice(&trial);
                self.evaluate(problem, params);
                return None;
            }
            if self.radius <= f64::EPSILON * scaled_norm(params, &d)
                || (predicted <= f64::EPSILON && actual.abs() <= f64::EPSILON)
            {
                return Some(StopReason::MuMax);
            }
        }
    }

    /// Moré's `lmpar` on the normal equations: the step and its mu for which `|D dx|` lies
    /// within 10 % of `radius` (or mu = 0 when the Gauss-Newton step is shorter). `None`
    /// when no factorisation succeeds.
    fn constrained_step(&self, d: &[f64], radius: f64) -> Option<(Vec<f64>, f64)> {
        let g = &self.jte;
        let solve = |mu: f64| damped(&self.jtj, d.len(), d.iter().map(|d| mu * d * d));
        // d|D dx|/dmu = -(D^2 dx)^T (A + mu D^2)^-1 (D^2 dx) / |D dx|.
        let slope = |c: &Cholesky, dx: &[f64], dn: f64| {
            let w: Vec<f64> = dx.iter().zip(d).map(|(x, d)| x * d * d).collect();
            let z = c.solve(&w);
            w.iter().zip(&z).map(|(a, b)| a * b).sum::<f64>() / dn
        };
        let mut lower = 0.0;
        if let Some(c) = solve(0.0) {
            let dx = c.solve(g);
            let dn = scaled_norm(&dx, d);
            if dn <= 1.1 * radius {
                return Some((dx, 0.0));
            }
            lower = (dn - radius) / slope(&c, &dx, dn);
        }
        let gnorm = g
            .iter()
            .zip(d)
            .map(|(g, d)| (g / d) * (g / d))
            .sum::<f64>()
            .sqrt();
        let mut upper = gnorm / radius;
        if upper == 0.0 {
            upper = f64::MIN_POSITIVE / radius.min(0.1);
        }
        let mut mu = if self.mu > 0.0 {
            self.mu
        } else {
            gnorm / radius
        };
        // Not `clamp`: with rounding the bounds may cross, and a NaN must not panic.
        mu = mu.max(lower).min(upper);
        let mut best = None;
        for _ in 0..10 {
            if mu.is_nan() || mu <= 0.0 {
                mu = (0.001 * upper).max((lower * upper).sqrt());
            }
            let Some(c) = solve(mu) else {
                // Not positive definite at this mu: more damping.
                lower = mu;
                mu = (10.0 * mu).min(upper).max(0.001 * upper);
                continue;
            };
            let dx = c.solve(g);
            let dn = scaled_norm(&dx, d);
            let fp = dn - radius;
            best = Some((dx.clone(), mu));
            if fp.abs() <= 0.1 * radius {
                break;
            }
            let correction = (fp / radius) * dn * dn / (slope(&c, &dx, dn) * dn);
            if fp > 0.0 {
                lower = lower.max(mu);
            } else {
                upper = upper.min(mu);
            }
            mu = (mu + correction).max(lower);
            if mu >= upper {
                mu = 0.5 * (lower + upper);
            }
        }
        best
    }
}
