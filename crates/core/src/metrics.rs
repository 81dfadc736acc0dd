//! Goodness-of-fit figures, with the thesis's definitions where it gives them.

use serde::{Deserialize, Serialize};

/// Fit of a model output against a target over the scored samples.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Mean squared error.
    pub mse: f64,
    /// Root of the MSE (the thesis's RMSD).
    pub rmse: f64,
    /// RMSE / RMS(target) * 100 (thesis GUI).
    pub error_pct: f64,
    /// Squared Pearson correlation of target and output: the thesis's R^2.
    pub r2: f64,
    /// Coefficient of determination, 1 - SSE/SST.
    pub r2_det: f64,
    /// 100 * (1 - ||y - yhat|| / ||y - mean(y)||), as MATLAB `compare`.
    pub fit_pct: f64,
    /// Number of scored samples.
    pub samples: usize,
}

impl Metrics {
    /// Computes every figure. `target` and `output` have equal, non-zero length. Figures that
    /// are undefined for the data (R^2 of a constant target) are NaN.
    pub fn compute(target: &[f64], output: &[f64]) -> Metrics {
        assert_eq!(
            target.len(),
            output.len(),
            "target and output lengths differ"
        );
        let n = target.len() as f64;
        let mean_t = target.iter().sum::<f64>() / n;
        let mean_o = output.iter().sum::<f64>() / n;
        let (mut sse, mut sst, mut soo, mut sto, mut stt) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (&t, &o) in target.iter().zip(output) {
            let e = t - o;
            sse += e * e;
            let (dt, d_o) = (t - mean_t, o - mean_o);
            sst += dt * dt;
            soo += d_o * d_o;
            sto += dt * d_o;
            stt += t * t;
        }
        let mse = sse / n;
        let rmse = mse.sqrt();
        let rms_target = (stt / n).sqrt();
        let r = sto / (sst * soo).sqrt();
        Metrics {
            mse,
            rmse,
            error_pct: rmse / rms_target * 100.0,
            r2: r * r,
            r2_det: 1.0 - sse / sst,
            fit_pct: 100.0 * (1.0 - (sse / sst).sqrt()),
            samples: target.len(),
        }
    }
}
