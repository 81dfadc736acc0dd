//! Least-squares problems as the optimisers see them.

use crate::error::{CoreError, Result};
use crate::net::{self, Topology};
use crate::structure::Structure;
use rayon::prelude::*;

/// Sequential visitor: `(params, output gradient, error)`; it may update `params`.
pub type SampleVisitor<'a> = dyn FnMut(&mut [f64], &[f64], f64) + 'a;

/// Scaled channels of one record: `(inputs, outputs)`, each a list of channels.
pub type ScaledRecord = (Vec<Vec<f64>>, Vec<Vec<f64>>);

/// A sum-of-squares objective `sum e^2` with `e = target - output(params)`.
pub trait LeastSquares: Sync {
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

/// Series-parallel regression: a fixed regressor matrix (scaled, one row per sample) and
/// scaled targets. Every structure trains this way in one-step mode.
pub struct SeriesParallel {
    topology: Topology,
    /// Row-major `rows x n_regressors`.
    x: Vec<f64>,
    /// Row-major `rows x n_outputs`.
    t: Vec<f64>,
    rows: usize,
}

/// Samples per parallel chunk. Fixed, so that the reduction order and thus every result is
/// the same for any number of threads.
const CHUNK_ROWS: usize = 2048;
/// Rows per Jacobian block inside a chunk: small enough to stay in L1.
const BLOCK_ROWS: usize = 32;

impl SeriesParallel {
    /// Builds the regressors of every record in `records` (scaled inputs and outputs per
    /// channel); rows start at each record's `max_lag`, so no regressor crosses a record
    /// boundary.
    pub fn new(
        structure: &Structure,
        topology: Topology,
        records: &[ScaledRecord],
    ) -> Result<Self> {
        let lag = structure.max_lag();
        let n_reg = structure.n_regressors();
        let n_out = structure.n_outputs();
        let rows: usize = records
            .iter()
            .map(|(u, _)| u[0].len().saturating_sub(lag))
            .sum();
        if rows == 0 {
            return Err(CoreError::InvalidData(format!(
                "no sample has a full regressor: the delays need more than {lag} samples per record"
            )));
        }
        let mut x = Vec::with_capacity(rows * n_reg);
        let mut t = Vec::with_capacity(rows * n_out);
        let mut reg = vec![0.0; n_reg];
        for (u, y) in records {
            let u_refs: Vec<&[f64]> = u.iter().map(|c| &c[..]).collect();
            let y_refs: Vec<&[f64]> = y.iter().map(|c| &c[..]).collect();
            for n in lag..u[0].len() {
                structure.regressor(&u_refs, &y_refs, n, &mut reg);
                x.extend_from_slice(&reg);
                t.extend(y.iter().map(|c| c[n]));
            }
        }
        Ok(SeriesParallel {
            topology,
            x,
            t,
            rows,
        })
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    fn n_chunks(&self) -> usize {
        self.rows.div_ceil(CHUNK_ROWS)
    }

    fn chunk_rows(&self, c: usize) -> std::ops::Range<usize> {
        c * CHUNK_ROWS..((c + 1) * CHUNK_ROWS).min(self.rows)
    }

    fn row_x(&self, r: usize) -> &[f64] {
        let n = self.topology.n_inputs();
        &self.x[r * n..(r + 1) * n]
    }

    fn row_t(&self, r: usize) -> &[f64] {
        let n = self.topology.n_outputs();
        &self.t[r * n..(r + 1) * n]
    }

    fn chunk_sse(&self, params: &[f64], c: usize, acts: &mut [f64]) -> f64 {
        let topo = &self.topology;
        let out_at = topo.n_neurons() - topo.n_outputs();
        let mut sse = 0.0;
        for r in self.chunk_rows(c) {
            net::forward(topo, params, self.row_x(r), acts);
            for (k, &t) in self.row_t(r).iter().enumerate() {
                let e = t - acts[out_at + k];
                sse += e * e;
            }
        }
        sse
    }

    /// One chunk's contribution: `(sse, upper triangle of J^T J, J^T e)`.
    fn chunk_normal(&self, params: &[f64], c: usize) -> (f64, Vec<f64>, Vec<f64>) {
        let topo = &self.topology;
        let p = topo.n_params();
        let n_out = topo.n_outputs();
        let out_at = topo.n_neurons() - n_out;
        let mut acts = vec![0.0; topo.n_neurons()];
        let mut delta = vec![0.0; topo.n_neurons()];
        let mut row = vec![0.0; p];
        // Jacobian block stored column by column, so J^T J entries are contiguous dots.
        let mut block = vec![0.0; p * BLOCK_ROWS];
        let mut errs = [0.0; BLOCK_ROWS];
        let mut jtj = vec![0.0; p * p];
        let mut jte = vec![0.0; p];
        let mut sse = 0.0;
        let mut filled = 0;
        let flush =
            |block: &[f64], errs: &[f64], filled: usize, jtj: &mut [f64], jte: &mut [f64]| {
                for i in 0..p {
                    let ci = &block[i * BLOCK_ROWS..i * BLOCK_ROWS + filled];
                    jte[i] += net::dot(ci, &errs[..filled]);
                    for j in i..p {
                        let cj = &block[j * BLOCK_ROWS..j * BLOCK_ROWS + filled];
                        jtj[i * p + j] += net::dot(ci, cj);
                    }
                }
            };
        for r in self.chunk_rows(c) {
            let x = self.row_x(r);
            net::forward(topo, params, x, &mut acts);
            for (k, &t) in self.row_t(r).iter().enumerate() {
                let e = t - acts[out_at + k];
                sse += e * e;
                net::output_gradient(topo, params, x, &acts, k, &mut delta, &mut row);
                for (i, &g) in row.iter().enumerate() {
                    block[i * BLOCK_ROWS + filled] = g;
                }
                errs[filled] = e;
                filled += 1;
                if filled == BLOCK_ROWS {
                    flush(&block, &errs, filled, &mut jtj, &mut jte);
                    filled = 0;
                }
            }
        }
        if filled > 0 {
            flush(&block, &errs, filled, &mut jtj, &mut jte);
        }
        (sse, jtj, jte)
    }
}

impl LeastSquares for SeriesParallel {
    fn n_params(&self) -> usize {
        self.topology.n_params()
    }

    fn n_residuals(&self) -> usize {
        self.rows * self.topology.n_outputs()
    }

    fn sse(&self, params: &[f64]) -> f64 {
        let parts: Vec<f64> = (0..self.n_chunks())
            .into_par_iter()
            .map_init(
                || vec![0.0; self.topology.n_neurons()],
                |acts, c| self.chunk_sse(params, c, acts),
            )
            .collect();
        parts.iter().sum()
    }

    fn normal_equations(&self, params: &[f64], jtj: &mut [f64], jte: &mut [f64]) -> f64 {
        let p = self.n_params();
        let parts: Vec<(f64, Vec<f64>, Vec<f64>)> = (0..self.n_chunks())
            .into_par_iter()
            .map(|c| self.chunk_normal(params, c))
            .collect();
        jtj.iter_mut().for_each(|v| *v = 0.0);
        jte.iter_mut().for_each(|v| *v = 0.0);
        let mut sse = 0.0;
        // Reduced in chunk order: the same sums for any thread count.
        for (s, a, b) in &parts {
            sse += s;
            jtj.iter_mut().zip(a).for_each(|(d, v)| *d += v);
            jte.iter_mut().zip(b).for_each(|(d, v)| *d += v);
        }
        for i in 0..p {
            for j in 0..i {
                jtj[i * p + j] = jtj[j * p + i];
            }
        }
        sse
    }

    fn for_each_sample(&self, params: &mut [f64], visit: &mut SampleVisitor) -> Result<()> {
        let topo = &self.topology;
        let out_at = topo.n_neurons() - topo.n_outputs();
        let mut acts = vec![0.0; topo.n_neurons()];
        let mut delta = vec![0.0; topo.n_neurons()];
        let mut row = vec![0.0; topo.n_params()];
        for r in 0..self.rows {
            let x = self.row_x(r);
            for (k, &t) in self.row_t(r).iter().enumerate() {
                net::forward(topo, params, x, &mut acts);
                let e = t - acts[out_at + k];
                net::output_gradient(topo, params, x, &acts, k, &mut delta, &mut row);
                visit(params, &row, e);
            }
        }
        Ok(())
    }
}
