//! Finite-difference references shared by the Jacobian tests.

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
