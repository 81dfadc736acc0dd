//! The matrix exponential and its derivatives, for exact zero-order-hold discretisations
//! (the gimbal's linear model, the twin's linear stretches, linear equation models).

use faer::Mat;

/// Matrix exponential by scaling and squaring with a Taylor series: the argument is scaled
/// below norm 1/2, where 20 terms are exact to rounding, then squared back. Written here
/// because faer has no matrix exponential; the matrices are 7 x 7 (14 x 14 for a
/// derivative). See [`expm_rows`].
pub(crate) fn expm(m: &Mat<f64>) -> Mat<f64> {
    let n = m.nrows();
    let rows: Vec<f64> = (0..n * n).map(|i| m[(i / n, i % n)]).collect();
    let e = expm_rows(&rows, n);
    Mat::from_fn(n, n, |i, k| e[i * n + k])
}

/// The matrix exponential of a row-major `n x n` matrix, in plain loops (every sum from `-0.0`, left to
/// right, no fused multiply-add) so that the EKF's C export, which discretises the gimbal
/// on the device as its parameters move, computes the same bits.
pub fn expm_rows(m: &[f64], n: usize) -> Vec<f64> {
    let norm = (0..n)
        .map(|k| (0..n).map(|i| m[i * n + k].abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let squarings = if norm > 0.5 {
        (norm / 0.5).log2().ceil() as i32
    } else {
        0
    };
    let scale = 0.5f64.powi(squarings);
    let scaled: Vec<f64> = m.iter().map(|v| v * scale).collect();
    let identity: Vec<f64> = (0..n * n)
        .map(|i| if i % (n + 1) == 0 { 1.0 } else { 0.0 })
        .collect();
    let mut term = identity.clone();
    let mut sum = identity;
    for k in 1..=20 {
        let inv = 1.0 / k as f64;
        term = product(&term, &scaled, n).iter().map(|v| v * inv).collect();
        sum.iter_mut().zip(&term).for_each(|(s, t)| *s += t);
    }
    for _ in 0..squarings {
        sum = product(&sum, &sum, n);
    }
    sum
}

/// `a b` of row-major `n x n` matrices, each entry one sum from `-0.0`, left to right.
fn product(a: &[f64], b: &[f64], n: usize) -> Vec<f64> {
    (0..n * n)
        .map(|ij| {
            let (i, j) = (ij / n, ij % n);
            (0..n).map(|k| a[i * n + k] * b[k * n + j]).sum()
        })
        .collect()
}

/// `a b + c d` of row-major `n x n` matrices, each entry one sum from `-0.0` over the terms
/// of `a b`, then those of `c d` (the order of the full block product it replaces).
fn product_sum(a: &[f64], b: &[f64], c: &[f64], d: &[f64], n: usize) -> Vec<f64> {
    (0..n * n)
        .map(|ij| {
            let (i, j) = (ij / n, ij % n);
            (0..n)
                .map(|k| a[i * n + k] * b[k * n + j])
                .chain((0..n).map(|k| c[i * n + k] * d[k * n + j]))
                .sum()
        })
        .collect()
}

/// The derivatives of `exp(m)` along each of `dms` (row-major `n x n`): the top-right
/// blocks of `exp([[m, dm], [0, m]])`, by [`expm_rows`]'s algorithm on the block matrices
/// without their zero block, and with the diagonal blocks (the same `exp(m)` series for
/// every direction) computed once. A product of two such blocks is
/// `[[A, B], [0, A]] [[C, D], [0, C]] = [[A C, A D + B C], [0, A C]]`; the scaling is the one
/// the largest block's norm needs, common to all. Hand-written: the EKF discretises the
/// gimbal at every parameter move, on the device too (in C, the same loops), and this is
/// most of its cost.
pub fn expm_derivatives(m: &[f64], dms: &[Vec<f64>], n: usize) -> Vec<Vec<f64>> {
    let column = |x: &[f64], k: usize| (0..n).map(|i| x[i * n + k].abs()).sum::<f64>();
    let norm = (0..n)
        .map(|k| {
            let widest = dms.iter().map(|d| column(d, k)).fold(0.0, f64::max);
            column(m, k) + widest
        })
        .fold(0.0, f64::max);
    let squarings = if norm > 0.5 {
        (norm / 0.5).log2().ceil() as i32
    } else {
        0
    };
    let scale = 0.5f64.powi(squarings);
    let scaled = |x: &[f64]| x.iter().map(|v| v * scale).collect::<Vec<f64>>();
    let ms = scaled(m);
    let dss: Vec<Vec<f64>> = dms.iter().map(|d| scaled(d)).collect();
    let zero = vec![0.0; n * n];
    let mut term: Vec<f64> = (0..n * n)
        .map(|i| if i % (n + 1) == 0 { 1.0 } else { 0.0 })
        .collect();
    let mut sum = term.clone();
    let mut d_term = vec![zero.clone(); dms.len()];
    let mut d_sum = vec![zero.clone(); dms.len()];
    for k in 1..=20 {
        let inv = 1.0 / k as f64;
        for ((dt, ds), dm) in d_term.iter_mut().zip(&mut d_sum).zip(&dss) {
            *dt = product_sum(&term, dm, dt, &ms, n)
                .iter()
                .map(|v| v * inv)
                .collect();
            ds.iter_mut().zip(dt.iter()).for_each(|(s, t)| *s += t);
        }
        term = product(&term, &ms, n).iter().map(|v| v * inv).collect();
        sum.iter_mut().zip(&term).for_each(|(s, t)| *s += t);
    }
    for _ in 0..squarings {
        for ds in &mut d_sum {
            *ds = product_sum(&sum, ds, ds, &sum, n);
        }
        sum = product(&sum, &sum, n);
    }
    d_sum
}
