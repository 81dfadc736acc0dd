//! Model validation beyond a fit figure: residual analysis (is what the model leaves over
//! noise?) and k-step-ahead prediction curves (how fast does the prediction degrade?).
//!
//! **Residual tests** (Ljung, *System Identification*, 2nd ed., sec. 16.6; MATLAB `resid`).
//! A model that captured the system leaves residuals e(n) that are white and independent of
//! past inputs. With both sequences mean-removed and N residuals,
//!
//! - autocorrelation `r_ee(k) = (1/N) sum_t e(t-k) e(t) / var(e)`, k = 1..=M;
//! - cross-correlation `r_ue(k) = (1/N) sum_t u(t-k) e(t) / (std(u) std(e))`, k = -M..=M.
//!   Positive k: a past input still shows in the residual (unmodelled dynamics); negative k:
//!   the residual predicts future inputs (feedback in the data).
//!
//! Sums run over the overlapping samples and divide by N (the biased estimate, as `resid`),
//! which keeps every correlation matrix positive semi-definite.
//!
//! **Bands.** If e is white, each `r_ee(k)` is asymptotically normal with variance 1/N; if e
//! is white and independent of u, so is each `r_ue(k)`, whatever the input's colour. The
//! 99 % band is therefore `±z_0.995 / sqrt(N) = ±2.576 / sqrt(N)` for both.
//!
//! **Verdict.** Lags outside the band are reported, but the pass/fail rule is a portmanteau
//! test at the 1 % level, because counting exceedances over many lags either flags white
//! noise by chance or needs an ad-hoc allowance:
//!
//! - whiteness: Ljung-Box `Q = N (N + 2) sum_k r_ee(k)^2 / (N - k)`, chi-square with M degrees
//!   of freedom under whiteness;
//! - independence: Ljung's `S = N r^T R_uu^-1 r`, with r the 2M + 1 cross-correlations and
//!   `R_uu` the input's autocorrelation (Toeplitz) matrix, chi-square with 2M + 1 degrees of
//!   freedom when e is white and independent of u. The weighting matters: for a coloured
//!   input neighbouring cross-correlations are correlated, and a plain sum of squares would
//!   be miscalibrated.
//!
//! A test passes when its statistic is at most the chi-square 99 % quantile
//! ([`chi_square_99`]). Both tests assume the residual is white: for the residuals of a
//! simulation (an output-error model) whiteness fails unless the noise is white at the
//! output, and the independence test is the one that judges the model.

use crate::dataset::Dataset;
use crate::error::{CoreError, Result};
use crate::metrics::Metrics;
use crate::model::Model;
use crate::prediction::Mode;
use serde::{Deserialize, Serialize};

/// Two-sided 99 % normal quantile z_0.995: the half-width of the correlation bands times
/// sqrt(N).
pub const Z_995: f64 = 2.575_829_303_548_901;
/// One-sided 99 % normal quantile z_0.99, for the chi-square quantile.
const Z_99: f64 = 2.326_347_874_040_841;

/// The residual tests of one residual sequence against one input.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResidualTests {
    /// N, the number of residuals tested.
    pub samples: usize,
    /// M, the largest lag.
    pub max_lag: usize,
    /// Half-width of the 99 % band of every correlation, 2.576 / sqrt(N).
    pub band: f64,
    /// `r_ee(k)` for k = 1..=M (entry i is lag i + 1).
    pub autocorr: Vec<f64>,
    /// `r_ue(k)` for k = -M..=M (entry i is lag i - M).
    pub crosscorr: Vec<f64>,
    /// Lags k whose `|r_ee(k)|` exceeds the band.
    pub autocorr_outside: Vec<usize>,
    /// Lags k whose `|r_ue(k)|` exceeds the band.
    pub crosscorr_outside: Vec<isize>,
    /// Ljung-Box Q of the autocorrelations.
    pub ljung_box_q: f64,
    /// Chi-square 99 % quantile with M degrees of freedom: Q's limit.
    pub ljung_box_limit: f64,
    /// Ljung's S of the cross-correlations.
    pub cross_s: f64,
    /// Chi-square 99 % quantile with 2M + 1 degrees of freedom: S's limit.
    pub cross_limit: f64,
    /// Q <= its limit: the residual is white at the 1 % level.
    pub whiteness_pass: bool,
    /// S <= its limit: the residual is independent of the input at the 1 % level.
    pub independence_pass: bool,
}

/// Runs the whiteness and independence tests (see the module documentation) on `residuals`
/// and the `input` samples aligned with them, for lags up to `max_lag`.
pub fn residual_tests(residuals: &[f64], input: &[f64], max_lag: usize) -> Result<ResidualTests> {
    let n = residuals.len();
    if n == 0 {
        return Err(CoreError::InvalidData(
            "there are no residuals to test".into(),
        ));
    }
    if input.len() != n {
        return Err(CoreError::InvalidData(format!(
            "{n} residuals but {} input samples; they must be aligned",
            input.len()
        )));
    }
    if max_lag == 0 || max_lag >= n {
        return Err(CoreError::setting(
            "lags",
            format!(
                "must be between 1 and the number of residuals less one ({}), got {max_lag}",
                n.saturating_sub(1)
            ),
        ));
    }
    let e = standardise(residuals, "residual")?;
    let u = standardise(input, "input")?;
    let nf = n as f64;
    let band = Z_995 / nf.sqrt();
    let m = max_lag as isize;

    let autocorr: Vec<f64> = (1..=m).map(|k| corr(&e, &e, k)).collect();
    let crosscorr: Vec<f64> = (-m..=m).map(|k| corr(&u, &e, k)).collect();
    let autocorr_outside = (1..=max_lag)
        .filter(|&k| autocorr[k - 1].abs() > band)
        .collect();
    let crosscorr_outside = (-m..=m)
        .filter(|&k| crosscorr[(k + m) as usize].abs() > band)
        .collect();

    let ljung_box_q = nf
        * (nf + 2.0)
        * autocorr
            .iter()
            .enumerate()
            .map(|(i, r)| r * r / (nf - (i + 1) as f64))
            .sum::<f64>();
    let ljung_box_limit = chi_square_99(max_lag);

    // R_uu(i, j) = r_uu(i - j) over the 2M + 1 cross-correlation lags.
    let size = 2 * max_lag + 1;
    let r_uu: Vec<f64> = (0..size as isize).map(|k| corr(&u, &u, k)).collect();
    let mut mat = vec![0.0; size * size];
    for i in 0..size {
        for j in 0..size {
            mat[i * size + j] = r_uu[i.abs_diff(j)];
        }
    }
    let cross_s = nf
        * inverse_quadratic_form(&mut mat, size, &crosscorr).ok_or_else(|| {
            CoreError::Numerical(format!(
                "the input's autocorrelation over {size} lags is singular: the input does \
                 not vary enough to test independence at {max_lag} lags"
            ))
        })?;
    let cross_limit = chi_square_99(size);

    Ok(ResidualTests {
        samples: n,
        max_lag,
        band,
        autocorr,
        crosscorr,
        autocorr_outside,
        crosscorr_outside,
        ljung_box_q,
        ljung_box_limit,
        cross_s,
        cross_limit,
        whiteness_pass: ljung_box_q <= ljung_box_limit,
        independence_pass: cross_s <= cross_limit,
    })
}

/// The chi-square distribution's 99 % quantile with `dof` degrees of freedom, by the
/// Wilson-Hilferty approximation: (X / dof)^(1/3) is close to normal with mean
/// 1 - 2 / (9 dof) and variance 2 / (9 dof). Relative error under 1 % at one degree of
/// freedom and under 0.2 % from ten on, which is ample for a verdict.
pub fn chi_square_99(dof: usize) -> f64 {
    let v = dof as f64;
    let a = 2.0 / (9.0 * v);
    v * (1.0 - a + Z_99 * a.sqrt()).powi(3)
}

/// The residuals of `model` on `ds` in `mode`, per output, over the scored samples (from the
/// returned first index: align inputs as `&input[first..]`).
///
/// One-step residuals are the prediction errors whose whiteness judges a predictor; free-run
/// residuals are the simulation errors of an output-error model (a physics model predicts the
/// same in every mode). K-step residuals overlap, so even a right model's are correlated up
/// to lag K - 1 and fail whiteness.
pub fn residuals(
    model: &Model,
    ds: &Dataset,
    mode: Mode,
    init: usize,
) -> Result<(usize, Vec<Vec<f64>>)> {
    let pred = model.predict(ds, mode, init)?;
    Ok((pred.first, pred.residuals(ds)))
}

/// One horizon of [`kstep_curve`]: metrics per output, or the sample where the prediction's
/// simulation diverged.
pub type HorizonScores = std::result::Result<Vec<Metrics>, usize>;

/// Metrics per output for each horizon in `ks`, from one step up to the free-run limit: the
/// entries are k = 1 (added when absent) and every other k in increasing order, as
/// [`Mode::OneStep`] and [`Mode::KStep`], then [`Mode::FreeRun`]. A horizon at least as long
/// as the record equals free run. A horizon whose simulation diverges is reported as such,
/// so the shorter ones still tell how far the model can be trusted.
pub fn kstep_curve(
    model: &Model,
    ds: &Dataset,
    ks: &[usize],
    init: usize,
) -> Result<Vec<(Mode, HorizonScores)>> {
    if ks.contains(&0) {
        return Err(CoreError::setting(
            "horizons",
            "a prediction horizon is at least 1 step",
        ));
    }
    let mut ks = ks.to_vec();
    ks.push(1);
    ks.sort_unstable();
    ks.dedup();
    ks.into_iter()
        .map(|k| {
            if k == 1 {
                Mode::OneStep
            } else {
                Mode::KStep(k)
            }
        })
        .chain([Mode::FreeRun])
        .map(|mode| match model.evaluate(ds, mode, init) {
            Ok(m) => Ok((mode, Ok(m))),
            Err(CoreError::Diverged { sample, .. }) => Ok((mode, Err(sample))),
            Err(e) => Err(e),
        })
        .collect()
}

/// A mean-removed copy with unit mean square, so a correlation is a plain product sum over
/// N. A constant or non-finite sequence has no correlations and is refused.
fn standardise(x: &[f64], what: &str) -> Result<Vec<f64>> {
    if x.iter().any(|v| !v.is_finite()) {
        return Err(CoreError::InvalidData(format!(
            "the {what} sequence holds a non-finite value"
        )));
    }
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
    if var <= (mean * 1e-12).powi(2) {
        return Err(CoreError::InvalidData(format!(
            "the {what} sequence is constant, so its correlations are undefined"
        )));
    }
    let sd = var.sqrt();
    Ok(x.iter().map(|v| (v - mean) / sd).collect())
}

/// `(1/N) sum_t a(t-k) b(t)` over the overlapping samples (none from lag N on).
fn corr(a: &[f64], b: &[f64], k: isize) -> f64 {
    let lag = k.unsigned_abs();
    let s: f64 = if lag >= a.len() {
        0.0
    } else if k >= 0 {
        a.iter().zip(&b[lag..]).map(|(x, y)| x * y).sum()
    } else {
        a[lag..].iter().zip(b).map(|(x, y)| x * y).sum()
    };
    s / a.len() as f64
}

/// `r^T M^-1 r` for the symmetric `m`-by-`m` matrix `mat` (row-major, overwritten by its
/// Cholesky factor L): with M = L L^T it is |L^-1 r|^2. None when M is not numerically
/// positive definite.
fn inverse_quadratic_form(mat: &mut [f64], m: usize, r: &[f64]) -> Option<f64> {
    let scale = (0..m).map(|i| mat[i * m + i]).fold(0.0, f64::max);
    for j in 0..m {
        let d = mat[j * m + j] - (0..j).map(|k| mat[j * m + k].powi(2)).sum::<f64>();
        if d <= 1e-10 * scale {
            return None;
        }
        let d = d.sqrt();
        mat[j * m + j] = d;
        for i in j + 1..m {
            let s: f64 = (0..j).map(|k| mat[i * m + k] * mat[j * m + k]).sum();
            mat[i * m + j] = (mat[i * m + j] - s) / d;
        }
    }
    let mut z: Vec<f64> = Vec::with_capacity(m);
    for (i, ri) in r.iter().enumerate() {
        let s: f64 = z
            .iter()
            .enumerate()
            .map(|(k, zk)| mat[i * m + k] * zk)
            .sum();
        z.push((ri - s) / mat[i * m + i]);
    }
    Some(z.iter().map(|v| v * v).sum())
}
