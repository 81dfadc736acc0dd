//! The generic optimiser: Levenberg-Marquardt (MATLAB `trainlm` and Marquardt's scaled
//! damping) and the thesis's other trainers, the loop that owns stopping and observing, and
//! the trial runner. It knows a least-squares problem ([`LeastSquares`]) and nothing about
//! networks or plants.

mod algorithm;
pub(crate) mod normal;
mod problem;
mod trials;

pub use algorithm::{Algorithm, Damping, GdmSettings, LmSettings, LmStrategy, RpropSettings};
pub use problem::{LeastSquares, SampleVisitor, WeightDecay};
pub use trials::{
    check_trials, run_trials, Observer, Phase, PhasePlan, Plan, Prior, Progress, Trained,
    TrialReport,
};

use crate::error::{CoreError, Result};
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// Why a training run stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StopReason {
    /// The epoch limit was reached.
    Epochs,
    /// The MSE reached the goal.
    Goal,
    /// The gradient norm fell below the minimum.
    MinGrad,
    /// Levenberg-Marquardt's mu exceeded its maximum: no step lowers the error.
    MuMax,
    /// The time limit ran out.
    Time,
    /// The validation error did not improve for `max_fail` epochs.
    Validation,
    /// The observer asked to stop.
    Cancelled,
    /// The error became NaN or infinite.
    NonFinite,
}

impl StopReason {
    /// The MATLAB-style message for the reason, for training reports.
    pub fn describe(self) -> &'static str {
        match self {
            StopReason::Epochs => "maximum epoch reached",
            StopReason::Goal => "performance goal met",
            StopReason::MinGrad => "minimum gradient reached",
            StopReason::MuMax => "maximum mu reached",
            StopReason::Time => "maximum time elapsed",
            StopReason::Validation => "validation stop",
            StopReason::Cancelled => "cancelled",
            StopReason::NonFinite => "error became non-finite",
        }
    }
}

/// When to stop (MATLAB names: `epochs`, `time`, `goal`, `min_grad`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StopRules {
    /// Maximum number of epochs (parameter updates) per run, i.e. per phase of a trial.
    pub epochs: usize,
    /// Wall-clock limit per trial, seconds; `None` for none.
    pub time_limit_s: Option<f64>,
    /// Stop once the training MSE (scaled targets) is at or below this.
    pub goal: f64,
    /// Stop once the gradient norm `2 |J^T e|` is below this.
    pub min_grad: f64,
    /// With validation data: stop after this many epochs in a row without a new best
    /// validation error, and keep the best-validation weights (MATLAB `max_fail`).
    #[serde(default = "default_max_fail")]
    pub max_fail: usize,
}

fn default_max_fail() -> usize {
    6
}

impl Default for StopRules {
    fn default() -> Self {
        StopRules {
            epochs: 200,
            time_limit_s: None,
            goal: 0.0,
            min_grad: 1e-7,
            max_fail: default_max_fail(),
        }
    }
}

impl StopRules {
    /// Refuses rules that cannot stop a sensible run: no epoch at all, more than 1e8, a
    /// non-positive time limit, a negative or non-finite goal or gradient floor, or a
    /// `max_fail` of 0 (validation would stop before its first epoch). Every family checks
    /// its rules with this.
    pub fn check(&self) -> Result<()> {
        let refuse = |field: &str, reason: String| Err(CoreError::setting(field, reason));
        if !(1..=100_000_000).contains(&self.epochs) {
            return refuse(
                "epochs",
                format!("must be between 1 and 1e8, got {}", self.epochs),
            );
        }
        if let Some(t) = self.time_limit_s.filter(|t| !(t.is_finite() && *t > 0.0)) {
            return refuse(
                "time-limit",
                format!("must be a positive number of seconds, got {t}"),
            );
        }
        if !(self.goal >= 0.0 && self.goal.is_finite()) {
            return refuse(
                "goal",
                format!("must be a non-negative MSE, got {}", self.goal),
            );
        }
        if !(self.min_grad >= 0.0 && self.min_grad.is_finite()) {
            return refuse(
                "min-grad",
                format!("must be non-negative, got {}", self.min_grad),
            );
        }
        if self.max_fail == 0 {
            return refuse(
                "max-fail",
                "must be at least 1 (epochs without a new best validation error)".into(),
            );
        }
        Ok(())
    }
}

/// What the observer tells the loop after each epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    /// Go on with the next epoch.
    Continue,
    /// Stop now ([`StopReason::Cancelled`]).
    Cancel,
}

/// One line of the training record.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    /// Epoch number; 0 is the initial point, before any step.
    pub epoch: usize,
    /// Training MSE on scaled targets.
    #[serde(deserialize_with = "null_as_infinity")]
    pub mse: f64,
    /// Levenberg-Marquardt's mu after the epoch; absent for other algorithms.
    pub mu: Option<f64>,
    /// Norm of the gradient of the training sum of squared errors, `2 |J^T e|`.
    #[serde(deserialize_with = "null_as_infinity")]
    pub grad_norm: f64,
    /// Validation MSE on scaled targets, when validation data were given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub val_mse: Option<f64>,
    /// Seconds since the trial started.
    pub time_s: f64,
}

/// JSON has no infinity: serde_json writes a non-finite error (a diverged trial) as null,
/// which reads back as infinity.
pub(crate) fn null_as_infinity<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> std::result::Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::INFINITY))
}

/// The loop's result for one set of initial weights.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOutcome {
    /// Final parameters: the best-validation ones when validation data were given, else the
    /// last ones (the last finite ones if the error diverged).
    pub params: Vec<f64>,
    /// One entry per epoch, starting with epoch 0.
    pub record: Vec<EpochRecord>,
    /// The rule that ended the run.
    pub stop: StopReason,
}

/// Runs `algorithm` on `problem` from `params` until a stop rule fires. `observer` sees
/// every epoch (epoch 0 is the initial point) and may cancel.
pub fn run(
    problem: &dyn LeastSquares,
    params: Vec<f64>,
    algorithm: &Algorithm,
    rules: &StopRules,
    observer: &mut dyn FnMut(&EpochRecord) -> Control,
) -> Result<RunOutcome> {
    run_validated(problem, None, params, algorithm, rules, observer)
}

/// [`run`] with early stopping on `validation` (the same kind of problem on other data):
/// its MSE is recorded every epoch, training stops after `max_fail` epochs without a new
/// best, and the best-validation weights are returned, whatever stopped the run.
pub fn run_validated(
    problem: &dyn LeastSquares,
    validation: Option<&dyn LeastSquares>,
    mut params: Vec<f64>,
    algorithm: &Algorithm,
    rules: &StopRules,
    observer: &mut dyn FnMut(&EpochRecord) -> Control,
) -> Result<RunOutcome> {
    let start = Instant::now();
    let mut best_val: Option<(f64, Vec<f64>)> = None;
    let mut fails = 0;
    let n = problem.n_residuals() as f64;
    let time_limit = rules.time_limit_s.map(Duration::from_secs_f64);
    let mut opt = algorithm.start(problem, &params);
    let mut record = Vec::with_capacity(rules.epochs + 1);
    let mut epoch = 0;
    let stop = loop {
        let val_mse = validation.map(|v| v.sse(&params) / v.n_residuals() as f64);
        let entry = EpochRecord {
            epoch,
            mse: opt.sse() / n,
            mu: opt.mu(),
            grad_norm: opt.grad_norm(),
            val_mse,
            time_s: start.elapsed().as_secs_f64(),
        };
        record.push(entry);
        if !entry.mse.is_finite() {
            break StopReason::NonFinite;
        }
        if let Some(v) = val_mse {
            if best_val.as_ref().is_none_or(|(b, _)| v < *b) {
                best_val = Some((v, params.clone()));
                fails = 0;
            } else {
                fails += 1;
                if fails >= rules.max_fail {
                    break StopReason::Validation;
                }
            }
        }
        if observer(&entry) == Control::Cancel {
            break StopReason::Cancelled;
        }
        if entry.mse <= rules.goal {
            break StopReason::Goal;
        }
        if epoch >= rules.epochs {
            break StopReason::Epochs;
        }
        if time_limit.is_some_and(|t| start.elapsed() >= t) {
            break StopReason::Time;
        }
        if entry.grad_norm < rules.min_grad {
            break StopReason::MinGrad;
        }
        let before = params.clone();
        if let Some(reason) = opt.step(problem, &mut params)? {
            if reason == StopReason::NonFinite {
                // Keep the last finite weights.
                params = before;
            }
            break reason;
        }
        epoch += 1;
    };
    if let Some((_, best)) = best_val {
        params = best;
    }
    Ok(RunOutcome {
        params,
        record,
        stop,
    })
}
