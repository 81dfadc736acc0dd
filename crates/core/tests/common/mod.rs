//! Helpers shared by the tests: finite-difference references for the Jacobian tests and
//! the grey-box fit through the training door. Each test binary uses a part of them.
#![allow(dead_code)]

/// `J^T J` (row-major) and `J^T e` from Jacobian columns (one per parameter) and residuals.
pub fn normal_from_columns(cols: &[Vec<f64>], e: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let p = cols.len();
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let jtj = (0..p * p)
        .map(|ij| dot(&cols[ij / p], &cols[ij % p]))
        .collect();
    let jte = cols.iter().map(|c| dot(c, e)).collect();
    (jtj, jte)
}

/// `|a - b| / |b|`.
pub fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
    (d / b.iter().map(|x| x * x).sum::<f64>()).sqrt()
}

/// The grey-box fit through the core's door: the fitted parameters and the fit's trial.
pub fn fit_greybox(
    start: &sysid_core::gimbal::GimbalParams,
    data: &[&sysid_core::Dataset],
    s: &sysid_core::gimbal::FitSettings,
) -> sysid_core::Result<(
    sysid_core::gimbal::GimbalParams,
    sysid_core::optim::TrialReport,
)> {
    let checked = s.check(start)?;
    let out = sysid_core::gimbal::greybox::fit(&checked, data, &[], &mut |_| {
        sysid_core::optim::Control::Continue
    })?;
    Ok((*out.model.params(), out.trials.into_iter().next().unwrap()))
}
