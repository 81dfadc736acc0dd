//! Free-run (parallel) training: least squares on the simulation error of a NARX network,
//! with the exact Jacobian through the recurrence (forward sensitivities, RTRL).
//!
//! The simulated output `s(n) = f(x(n), w)` feeds back through the output lags, so
//! `ds(n)/dw = df/dw + sum_lags df/ds(n - lag) ds(n - lag)/dw`. Each record starts from its
//! measured outputs for the first `max_lag` samples (their sensitivities are zero) and is
//! simulated to its end; no sequence crosses a record boundary.

use super::structure::Structure;
use super::ScaledRecord;
use crate::error::{CoreError, Result};
use crate::kernels::{self, Kernel, MulAdd};
use crate::net::{self, Topology};
use crate::optim::normal::{fold_rows, mirror_lower};
use crate::optim::LeastSquares;
use rayon::prelude::*;

/// A scaled simulated output beyond this bound means the simulation diverged; the error is
/// then infinite, so Levenberg-Marquardt rejects the step.
const DIVERGED: f64 = 1e3;

/// Jacobian rows gathered before they are folded into `J^T J` by one matrix product.
const BLOCK: usize = 256;

/// Free-run (parallel) training problem: the simulation error of a NARX network over scaled
/// records, each started from its first `max_lag` measured outputs.
pub struct FreeRun {
    structure: Structure,
    topology: Topology,
    records: Vec<ScaledRecord>,
}

/// What one record contributes: SSE, J^T J (full) and J^T e.
type Normal = (f64, Vec<f64>, Vec<f64>);

impl FreeRun {
    /// The problem over whole `records`. Errors if the structure has no output feedback (only
    /// NARX and NARX-SP simulate) or if no record is longer than the longest lag.
    pub fn new(
        structure: &Structure,
        topology: Topology,
        records: Vec<ScaledRecord>,
    ) -> Result<Self> {
        if !structure.kind().has_output_feedback() {
            return Err(CoreError::setting(
                "mode",
                "free-run training needs output feedback (narx or narx-sp)",
            ));
        }
        let lag = structure.max_lag();
        if records.iter().all(|(u, _)| u[0].len() <= lag) {
            return Err(CoreError::InvalidData(format!(
                "no record is longer than the {lag} samples the delays need"
            )));
        }
        Ok(FreeRun {
            structure: structure.clone(),
            topology,
            records,
        })
    }

    /// The same problem on windows of `horizon` simulated samples: each window starts from
    /// the measured outputs of the `max_lag` samples before it (truncated simulation), so a
    /// short horizon is an easy, nearly one-step problem and a long one the full free run.
    pub fn windows(
        structure: &Structure,
        topology: Topology,
        records: &[ScaledRecord],
        horizon: usize,
    ) -> Result<Self> {
        if horizon == 0 {
            return Err(CoreError::setting(
                "horizons",
                "a horizon must be at least one sample",
            ));
        }
        let lag = structure.max_lag();
        let mut windows = Vec::new();
        for (u, y) in records {
            let len = u[0].len();
            let mut start = 0;
            while start + lag < len {
                let end = (start + lag + horizon).min(len);
                let cut = |chs: &[Vec<f64>]| chs.iter().map(|c| c[start..end].to_vec()).collect();
                windows.push((cut(u), cut(y)));
                start += horizon;
            }
        }
        FreeRun::new(structure, topology, windows)
    }

    /// Simulates one record; with `normal`, also accumulates the normal equations. Returns
    /// `None` when the simulation diverges. Compiled as [`kernels::level`] says, as the
    /// series-parallel kernels are: the sensitivity and `J^T e` updates fuse their
    /// multiply-adds under FMA; unfused, they are element-wise, so AVX2 and the baseline
    /// differ only in vector width and give the same bits.
    fn record(&self, params: &[f64], record: &ScaledRecord, normal: bool) -> Option<Normal> {
        struct Record<'a> {
            run: &'a FreeRun,
            params: &'a [f64],
            record: &'a ScaledRecord,
            normal: bool,
        }
        impl Kernel for Record<'_> {
            type Output = Option<Normal>;
            #[inline(always)]
            fn body<M: MulAdd>(self) -> Option<Normal> {
                self.run
                    .record_impl::<M>(self.params, self.record, self.normal)
            }
        }
        kernels::run(Record {
            run: self,
            params,
            record,
            normal,
        })
    }

    #[inline(always)]
    fn record_impl<M: MulAdd>(
        &self,
        params: &[f64],
        (u, y): &ScaledRecord,
        normal: bool,
    ) -> Option<Normal> {
        let s = &self.structure;
        let topo = &self.topology;
        let (p, n_out) = (topo.n_params(), topo.n_outputs());
        let lags = s.output_lags();
        let first_y = s.input_lags().len() * s.n_inputs();
        let lag = s.max_lag();
        let len = u[0].len();
        let mut sim: Vec<Vec<f64>> = y.iter().map(|c| c[..lag.min(len)].to_vec()).collect();
        let mut reg = vec![0.0; s.n_regressors()];
        let mut acts = vec![0.0; topo.n_neurons()];
        let mut delta = vec![0.0; topo.n_neurons()];
        let mut row = vec![0.0; p];
        let mut dx = vec![0.0; s.n_regressors()];
        // Sensitivities of the last `span` samples' outputs, a ring indexed
        // [n % span][channel][param], so memory does not grow with the record.
        let span = lags.last().map_or(1, |l| l + 1);
        let mut ring = if normal {
            vec![0.0; span * n_out * p]
        } else {
            Vec::new()
        };
        let (mut jtj, mut jte) = if normal {
            (vec![0.0; p * p], vec![0.0; p])
        } else {
            (Vec::new(), Vec::new())
        };
        // This block's rows (column-major `p x BLOCK`): the newest is the one being built.
        let mut rows = vec![0.0; if normal { p * BLOCK } else { 0 }];
        let mut filled = 0;
        let out_at = topo.n_neurons() - n_out;
        let mut sse = 0.0;
        for n in lag..len {
            s.regressor(u, &sim, n, &mut reg);
            net::forward(topo, params, &reg, &mut acts);
            for k in 0..n_out {
                let out = acts[out_at + k];
                if !(out.is_finite() && out.abs() < DIVERGED) {
                    return None;
                }
                sim[k].push(out);
                let e = y[k][n] - out;
                sse += e * e;
                if !normal {
                    continue;
                }
                net::output_gradient(topo, params, &reg, &acts, k, &mut delta, &mut row);
                net::input_gradient(topo, params, &delta, &mut dx);
                let now = &mut rows[filled * p..(filled + 1) * p];
                now.copy_from_slice(&row);
                for (j, chunk) in dx[first_y..].chunks(lags.len()).enumerate() {
                    for (&l, &g) in lags.iter().zip(chunk) {
                        // Outputs before `lag` are measured: their sensitivity is zero.
                        if n - l >= lag && g != 0.0 {
                            let from = &ring[(((n - l) % span) * n_out + j) * p..][..p];
                            now.iter_mut()
                                .zip(from)
                                .for_each(|(a, b)| *a = M::mul_add(g, *b, *a));
                        }
                    }
                }
                for (g, &r) in jte.iter_mut().zip(now.iter()) {
                    *g = M::mul_add(r, e, *g);
                }
                ring[((n % span) * n_out + k) * p..][..p].copy_from_slice(now);
                filled += 1;
                if filled == BLOCK {
                    fold_rows(&mut jtj, &rows, p, filled);
                    filled = 0;
                }
            }
        }
        if normal {
            fold_rows(&mut jtj, &rows, p, filled);
            mirror_lower(&mut jtj, p);
        }
        Some((sse, jtj, jte))
    }

    fn all(&self, params: &[f64], normal: bool) -> Option<Vec<Normal>> {
        let lag = self.structure.max_lag();
        self.records
            .par_iter()
            .filter(|(u, _)| u[0].len() > lag)
            .map(|r| self.record(params, r, normal))
            .collect()
    }
}

impl LeastSquares for FreeRun {
    fn n_params(&self) -> usize {
        self.topology.n_params()
    }

    fn n_residuals(&self) -> usize {
        let lag = self.structure.max_lag();
        let n: usize = self
            .records
            .iter()
            .map(|(u, _)| u[0].len().saturating_sub(lag))
            .sum();
        n * self.topology.n_outputs()
    }

    fn sse(&self, params: &[f64]) -> f64 {
        self.all(params, false)
            .map_or(f64::INFINITY, |parts| parts.iter().map(|p| p.0).sum())
    }

    fn normal_equations(&self, params: &[f64], jtj: &mut [f64], jte: &mut [f64]) -> f64 {
        jtj.iter_mut().for_each(|v| *v = 0.0);
        jte.iter_mut().for_each(|v| *v = 0.0);
        let Some(parts) = self.all(params, true) else {
            return f64::INFINITY;
        };
        // Summed in record order: the same result for any number of threads.
        let mut sse = 0.0;
        for (s, a, b) in &parts {
            sse += s;
            jtj.iter_mut().zip(a).for_each(|(d, v)| *d += v);
            jte.iter_mut().zip(b).for_each(|(d, v)| *d += v);
        }
        sse
    }
}
