//! A linear state-space start for the neural state-space model from data, without iterative
//! optimisation: a long ARX model (least squares), its impulse response, and the
//! eigensystem realisation algorithm (Ho-Kalman / ERA) on the Hankel matrix of that response.
//!
//! Why not the output-error start alone: on a lightly damped plant sampled fast the OE fit in
//! canonical form is badly conditioned (its poles sit within 1e-4 of the unit circle and
//! depend on its coefficients through a polynomial), and Levenberg-Marquardt stalls far from
//! the optimum. The SVD of the Hankel matrix gives a balanced realisation, whose states are
//! equally controllable and observable, so the network then trains in well-scaled
//! coordinates. The encoder is exact for the realisation: the state at a window's start is the
//! least-squares state behind the window's past outputs, propagated to its end.

use super::SimRecord;
use crate::error::{CoreError, Result};
use faer::linalg::solvers::Solve;
use faer::{Mat, Side};

/// A linear model `x(n+1) = A x(n) + B u(n) + b`, `y = C x`, one output, and the encoder
/// `x(s) = E [y(s-1..s-L), u_c(s-1..s-L)] + e` (row-major, as [`super::NeuralSs`] stores them).
#[derive(Debug, Clone)]
pub struct LinearStart {
    pub a: Vec<f64>,
    pub b: Vec<f64>,
    pub bias: Vec<f64>,
    pub c: Vec<f64>,
    pub e: Vec<f64>,
    pub e_bias: Vec<f64>,
}

/// ARX lags and Hankel size of the realisation.
#[derive(Debug, Clone, Copy)]
pub struct RealisationSettings {
    /// Lags of the ARX model whose impulse response is realised.
    pub arx_lags: usize,
    /// Rows (and block columns) of the Hankel matrix: the impulse response is used up to
    /// twice this many samples.
    pub hankel: usize,
}

/// Least-squares ARX `y(n) = sum a_i y(n-i) + sum b_ci u_c(n-i) + d` over every record
/// (scaled units, one output); returns `(a, b per input, d)`.
fn arx(records: &[SimRecord], lags: usize) -> Result<(Vec<f64>, Vec<Vec<f64>>, f64)> {
    let nu = records[0].u.len();
    let m = lags * (1 + nu) + 1;
    let mut xtx = Mat::<f64>::zeros(m, m);
    let mut xty = Mat::<f64>::zeros(m, 1);
    let mut row = vec![0.0; m];
    let mut rows = 0usize;
    for r in records {
        let (y, len) = (&r.y[0], r.y[0].len());
        for n in lags..len {
            for i in 0..lags {
                row[i] = y[n - 1 - i];
                for (c, u) in r.u.iter().enumerate() {
                    row[lags * (1 + c) + i] = u[n - 1 - i];
                }
            }
            row[m - 1] = 1.0;
            for i in 0..m {
                for k in 0..=i {
                    xtx[(i, k)] += row[i] * row[k];
                }
                xty[(i, 0)] += row[i] * y[n];
            }
            rows += 1;
        }
    }
    if rows < m {
        return Err(CoreError::InvalidData(format!(
            "{rows} samples are too few for an ARX model of {lags} lags ({m} coefficients)"
        )));
    }
    for i in 0..m {
        for k in 0..i {
            xtx[(k, i)] = xtx[(i, k)];
        }
        // A relative ridge of 1e-10 keeps the solve defined for an input that excites
        // fewer directions than there are lags; it moves no coefficient of a rich record.
        xtx[(i, i)] += 1e-10 * xtx[(i, i)].max(1e-300);
    }
    let llt = xtx
        .llt(Side::Lower)
        .map_err(|_| CoreError::Numerical("the ARX normal equations are singular".into()))?;
    let theta = llt.solve(&xty);
    let a = (0..lags).map(|i| theta[(i, 0)]).collect();
    let b = (0..nu)
        .map(|c| (0..lags).map(|i| theta[(lags * (1 + c) + i, 0)]).collect())
        .collect();
    Ok((a, b, theta[(m - 1, 0)]))
}

/// Impulse responses `h[k][j]` (k = 1..=len) of the ARX model to each input `j`.
fn impulse_responses(a: &[f64], b: &[Vec<f64>], len: usize) -> Vec<Vec<f64>> {
    let m = b.len();
    let mut h = vec![vec![0.0; m]; len + 1];
    for j in 0..m {
        let mut y = vec![0.0; len + 1];
        for n in 1..=len {
            let mut v = 0.0;
            for (i, ai) in a.iter().enumerate() {
                if n > i + 1 {
                    v += ai * y[n - 1 - i];
                }
            }
            // The impulse at time 0 reaches lag i + 1 at time n = i + 1.
            if let Some(bi) = b[j].get(n - 1) {
                v += bi;
            }
            y[n] = v;
            h[n][j] = v;
        }
    }
    h
}

/// The balanced realisation of order `nx` of an ARX model fitted to `records`, and its
/// encoder over `lags` past samples.
pub fn realise(
    records: &[SimRecord],
    nx: usize,
    lags: usize,
    s: RealisationSettings,
) -> Result<LinearStart> {
    let nu = records[0].u.len();
    let r = s.hankel.max(nx + 1);
    let (a_arx, b_arx, d) = arx(records, s.arx_lags.max(nx))?;
    let h = impulse_responses(&a_arx, &b_arx, 2 * r + 1);
    let hankel = |shift: usize| {
        Mat::<f64>::from_fn(r, r * nu, |i, col| h[i + col / nu + 1 + shift][col % nu])
    };
    let (h0, h1) = (hankel(0), hankel(1));
    let svd = h0
        .thin_svd()
        .map_err(|_| CoreError::Numerical("the SVD of the Hankel matrix failed".into()))?;
    let sv = svd.S().column_vector();
    if sv[nx - 1].is_nan() || sv[nx - 1] <= 1e-12 * sv[0] {
        return Err(CoreError::setting(
            "states",
            format!("the data's impulse response has fewer than {nx} significant states"),
        ));
    }
    let (u1, v1) = (svd.U(), svd.V());
    let sqrt: Vec<f64> = (0..nx).map(|k| sv[k].sqrt()).collect();
    // O = U1 S^(1/2), K = S^(1/2) V1^T, A = S^(-1/2) U1^T H1 V1 S^(-1/2).
    let u1t_h1_v1 = u1.get(.., ..nx).transpose() * &h1 * v1.get(.., ..nx);
    let a = Mat::<f64>::from_fn(nx, nx, |i, k| u1t_h1_v1[(i, k)] / (sqrt[i] * sqrt[k]));
    let c = Mat::<f64>::from_fn(1, nx, |_, k| u1[(0, k)] * sqrt[k]);
    // The offset: the ARX model's constant term only sets the output at rest,
    // `y_rest = d / (1 - sum a)`; a constant state offset `x_rest` with `C x_rest = y_rest`
    // (the shortest) and `b = (I - A) x_rest` reproduce it whatever the realisation. (Realising
    // the constant as an input would also realise the ARX model's cancelling pole-zero pairs.)
    // An integrating model (sum a = 1) has no rest output: no offset then.
    let y_rest = Some(d / (1.0 - a_arx.iter().sum::<f64>()))
        .filter(|v| v.is_finite())
        .unwrap_or(0.0);
    let c_norm2: f64 = (0..nx).map(|k| c[(0, k)] * c[(0, k)]).sum();
    let x_rest: Vec<f64> = (0..nx).map(|k| c[(0, k)] * y_rest / c_norm2).collect();
    let bm = Mat::<f64>::from_fn(nx, nu + 1, |i, j| {
        if j < nu {
            sqrt[i] * v1[(j, i)]
        } else {
            x_rest[i] - (0..nx).map(|k| a[(i, k)] * x_rest[k]).sum::<f64>()
        }
    });
    let (e, e_bias) = encoder(&a, &bm, &c, lags)?;
    Ok(LinearStart {
        a: row_major(&a),
        b: (0..nx)
            .flat_map(|i| (0..nu).map(move |j| (i, j)))
            .map(|(i, j)| bm[(i, j)])
            .collect(),
        bias: (0..nx).map(|i| bm[(i, nu)]).collect(),
        c: row_major(&c),
        e,
        e_bias,
    })
}

fn row_major(m: &Mat<f64>) -> Vec<f64> {
    (0..m.nrows())
        .flat_map(|i| (0..m.ncols()).map(move |k| (i, k)))
        .map(|(i, k)| m[(i, k)])
        .collect()
}

/// The exact encoder of `x(n+1) = A x + B [u; 1]`, `y = C x` over `lags` past samples: the
/// least-squares state `x(s - L)` behind the outputs `y(s-L..s-1)`, given the inputs,
/// propagated to `x(s)`. Returns `E` (row-major, columns: `y` lags 1..L, then each input's
/// lags 1..L) and `e` (the constant input's share).
fn encoder(a: &Mat<f64>, b: &Mat<f64>, c: &Mat<f64>, lags: usize) -> Result<(Vec<f64>, Vec<f64>)> {
    let nx = a.nrows();
    let m = b.ncols();
    let nu = m - 1;
    // powers[i] = A^i, i = 0..=L.
    let mut powers = vec![Mat::<f64>::identity(nx, nx)];
    for i in 0..lags {
        powers.push(a * &powers[i]);
    }
    // O_L (L x nx): row t is C A^t. T (L x L m): y(t) gets the Markov block C A^(t-1-j) B
    // from input time j < t.
    let observed: Vec<Mat<f64>> = powers[..lags].iter().map(|p| c * p).collect();
    let markov: Vec<Mat<f64>> = observed.iter().map(|ca| ca * b).collect();
    let o = Mat::<f64>::from_fn(lags, nx, |t, k| observed[t][(0, k)]);
    let toeplitz = Mat::<f64>::from_fn(lags, lags * m, |t, col| {
        let j = col / m;
        if j < t {
            markov[t - 1 - j][(0, col % m)]
        } else {
            0.0
        }
    });
    // Left inverse of O_L by its normal equations (nx x nx, well conditioned for a balanced
    // realisation seen over at least nx samples).
    let oto = o.transpose() * &o;
    let llt = oto.llt(Side::Lower).map_err(|_| {
        CoreError::setting(
            "encoder-lags",
            "the encoder's past window does not observe every state; give more lags",
        )
    })?;
    let pinv = llt.solve(o.transpose());
    // x(s) = A^L pinv (Y - T U) + sum_j A^(L-1-j) B u(j): coefficients on Y and on U.
    let al_pinv = &powers[lags] * &pinv;
    let mut on_u = -(&al_pinv * &toeplitz);
    for j in 0..lags {
        let g = &powers[lags - 1 - j] * b;
        for i in 0..nx {
            for q in 0..m {
                on_u[(i, j * m + q)] += g[(i, q)];
            }
        }
    }
    // Time index t = 0..L-1 is lag L - t; the layout lists lags 1..L.
    let width = lags * (1 + nu);
    let mut e = vec![0.0; nx * width];
    let mut e_bias = vec![0.0; nx];
    for i in 0..nx {
        for t in 0..lags {
            let lag = lags - t;
            e[i * width + (lag - 1)] = al_pinv[(i, t)];
            for q in 0..nu {
                e[i * width + lags * (1 + q) + (lag - 1)] = on_u[(i, t * m + q)];
            }
            e_bias[i] += on_u[(i, t * m + nu)];
        }
    }
    Ok((e, e_bias))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::seeded;
    use rand::RngExt;

    /// The realisation of noise-free data from a second-order ARX system with an offset,
    /// started by its own encoder anywhere, reproduces the data to rounding.
    #[test]
    fn realisation_and_encoder_reproduce_a_linear_system() {
        let mut rng = seeded(2);
        let n = 3000;
        let u: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut y = vec![0.0; n];
        for k in 2..n {
            y[k] = 1.9 * y[k - 1] - 0.95 * y[k - 2] + 0.02 * u[k - 1] + 0.01 * u[k - 2] + 0.003;
        }
        let records = [SimRecord {
            u: vec![u.clone()],
            y: vec![y.clone()],
            fs: 1.0,
        }];
        let lags = 4;
        let s = realise(
            &records,
            2,
            lags,
            RealisationSettings {
                arx_lags: 4,
                hankel: 50,
            },
        )
        .unwrap();
        let width = lags * 2;
        for start in [lags, 500, 1700] {
            let mut x: Vec<f64> = (0..2)
                .map(|i| {
                    let past: Vec<f64> = (1..=lags)
                        .map(|m| y[start - m])
                        .chain((1..=lags).map(|m| u[start - m]))
                        .collect();
                    s.e_bias[i]
                        + (0..width)
                            .map(|k| s.e[i * width + k] * past[k])
                            .sum::<f64>()
                })
                .collect();
            let mut worst: f64 = 0.0;
            for k in start..start + 300 {
                let out: f64 = (0..2).map(|i| s.c[i] * x[i]).sum();
                worst = worst.max((out - y[k]).abs());
                x = (0..2)
                    .map(|i| s.a[i * 2] * x[0] + s.a[i * 2 + 1] * x[1] + s.b[i] * u[k] + s.bias[i])
                    .collect();
            }
            assert!(worst < 1e-8, "start {start}: worst error {worst:e}");
        }
    }
}
