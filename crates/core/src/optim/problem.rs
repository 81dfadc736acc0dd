//! Least-squares problems as the optimisers see them, and weight decay on any of them.

use crate::error::{CoreError, Result};
use std::sync::Mutex;

/// Sequential visitor: `(params, output gradient, error)`; it may update `params`.
pub type SampleVisitor<'a> = dyn FnMut(&mut [f64], &[f64], f64) + 'a;

/// A sum-of-squares objective `sum e^2` with `e = target - output(params)`.
pub trait LeastSquares: Sync {
    /// Number of parameters the optimiser moves.
    fn n_params(&self) -> usize;
    /// Number of residuals (samples times outputs); the MSE divides by it.
    fn n_residuals(&self) -> usize;
    /// Sum of squared errors at `params`.
    fn sse(&self, params: &[f64]) -> f64;
    /// Sum of squared errors, `J^T J` (full, row-major `n_params^2`) and `J^T e`, where
    /// `J = d output / d params`. Overwrites `jtj` and `jte`.
    fn normal_equations(&self, params: &[f64], jtj: &mut [f64], jte: &mut [f64]) -> f64;
    /// Sequential (online) access, for problems with independent samples: for each
    /// residual in order, computes the output gradient and error at the current `params`
    /// and calls `visit(params, gradient, error)`, which may update `params` in place.
    /// Problems whose samples are coupled (free-run simulation) return an error.
    fn for_each_sample(&self, _params: &mut [f64], _visit: &mut SampleVisitor) -> Result<()> {
        Err(CoreError::setting(
            "algorithm",
            "sequential training needs a problem with independent samples (series-parallel)",
        ))
    }
}

/// Weight decay: `SSE + lambda |w|^2` on any problem (a Gaussian prior on the weights), so
/// Levenberg-Marquardt sees `J^T J + lambda I` and `J^T e - lambda w`.
///
/// With a fixed lambda this is plain decay. Bayesian regularisation (MacKay 1992, as
/// Foresee and Hagan 1997 and MATLAB `trainbr`) re-estimates `lambda = alpha / beta` every
/// time LM evaluates the normal equations at an accepted point: the effective number of
/// parameters is `gamma = p - lambda tr((J^T J + lambda I)^-1)` (at the previous lambda),
/// then `beta = (N - gamma) / (2 SSE)`, `alpha = gamma / (2 |w|^2)`. As `trainbr`, it
/// starts from `gamma = p`.
pub struct WeightDecay<'a> {
    inner: &'a dyn LeastSquares,
    /// The point the prior pulls towards; zero when None.
    centre: Option<&'a [f64]>,
    state: Mutex<Prior>,
}

struct Prior {
    lambda: f64,
    bayesian: bool,
    /// Effective number of parameters of the last estimate (Bayesian only).
    gamma: Option<f64>,
}

impl<'a> WeightDecay<'a> {
    /// Fixed decay `lambda` (0: the inner problem unchanged).
    pub fn fixed(inner: &'a dyn LeastSquares, lambda: f64) -> Self {
        Self::with(inner, lambda, false)
    }

    /// Bayesian regularisation: lambda from the evidence, re-estimated at every epoch.
    pub fn bayesian(inner: &'a dyn LeastSquares) -> Self {
        Self::with(inner, 0.0, true)
    }

    fn with(inner: &'a dyn LeastSquares, lambda: f64, bayesian: bool) -> Self {
        WeightDecay {
            inner,
            centre: None,
            state: Mutex::new(Prior {
                lambda,
                bayesian,
                gamma: None,
            }),
        }
    }

    /// Centres the prior on `centre` instead of zero: `lambda |w - centre|^2`. A network
    /// started from an embedded model is pulled towards that model, not through zero:
    /// its near-linear units carry output weights of 1e5 that a zero-centred prior would
    /// charge, and the start would be lost.
    pub fn centred(mut self, centre: &'a [f64]) -> Self {
        self.centre = Some(centre);
        self
    }

    /// `w - centre`, element by element.
    fn offsets<'p>(&'p self, params: &'p [f64]) -> impl Iterator<Item = f64> + 'p {
        let centre = self.centre.unwrap_or_default();
        params
            .iter()
            .enumerate()
            .map(move |(i, w)| w - centre.get(i).copied().unwrap_or(0.0))
    }

    fn prior(&self) -> std::sync::MutexGuard<'_, Prior> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The current decay lambda (for Bayesian regularisation, the latest estimate).
    pub fn lambda(&self) -> f64 {
        self.prior().lambda
    }

    /// Bayesian regularisation's effective number of parameters, once estimated.
    pub fn effective_params(&self) -> Option<f64> {
        self.prior().gamma
    }
}

/// `tr(A^-1)` of a symmetric positive definite `A` (row-major), or None if it is not.
fn trace_of_inverse(a: &[f64], p: usize) -> Option<f64> {
    use faer::linalg::solvers::Solve;
    let llt = faer::Mat::<f64>::from_fn(p, p, |i, j| a[i * p + j])
        .llt(faer::Side::Lower)
        .ok()?;
    let inv = llt.solve(faer::Mat::<f64>::identity(p, p));
    Some((0..p).map(|i| inv[(i, i)]).sum())
}

impl LeastSquares for WeightDecay<'_> {
    fn n_params(&self) -> usize {
        self.inner.n_params()
    }

    fn n_residuals(&self) -> usize {
        self.inner.n_residuals()
    }

    fn sse(&self, params: &[f64]) -> f64 {
        self.inner.sse(params) + self.lambda() * self.offsets(params).map(|d| d * d).sum::<f64>()
    }

    fn normal_equations(&self, params: &[f64], jtj: &mut [f64], jte: &mut [f64]) -> f64 {
        let p = params.len();
        let sse = self.inner.normal_equations(params, jtj, jte);
        let norm2: f64 = self.offsets(params).map(|d| d * d).sum();
        let mut prior = self.prior();
        if prior.bayesian && sse.is_finite() {
            let n = self.inner.n_residuals() as f64;
            let gamma = match prior.gamma {
                None => Some(p as f64),
                Some(_) => {
                    let mut a = jtj.to_vec();
                    (0..p).for_each(|i| a[i * p + i] += prior.lambda);
                    trace_of_inverse(&a, p).map(|t| p as f64 - prior.lambda * t)
                }
            };
            // gamma in [0, min(p, N - 1)], so that both alpha and beta stay finite.
            if let Some(g) = gamma.map(|g| g.clamp(0.0, (p as f64).min(n - 1.0))) {
                if sse > 0.0 && norm2 > 0.0 {
                    prior.lambda = g * sse / ((n - g) * norm2);
                }
                prior.gamma = Some(g);
            }
        }
        let lambda = prior.lambda;
        for (i, d) in self.offsets(params).enumerate() {
            jtj[i * p + i] += lambda;
            jte[i] -= lambda * d;
        }
        sse + lambda * norm2
    }

    /// Sequential training sees the data term only; settings refuse decay with it.
    fn for_each_sample(&self, params: &mut [f64], visit: &mut SampleVisitor) -> Result<()> {
        self.inner.for_each_sample(params, visit)
    }
}
