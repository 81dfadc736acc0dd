//! Trials: what each one reports, and the progress an observer sees.

use super::{null_as_infinity, EpochRecord, StopReason};
use serde::{Deserialize, Serialize};

/// One trial's account.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialReport {
    pub seed: u64,
    pub stop: StopReason,
    /// Training MSE on scaled targets at the kept weights.
    #[serde(deserialize_with = "null_as_infinity")]
    pub mse: f64,
    /// Validation MSE on scaled targets at the kept weights, when validation data were given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub val_mse: Option<f64>,
    pub wall_time_s: f64,
    /// Bayesian regularisation: the effective number of parameters at the end.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effective_params: Option<f64>,
    pub record: Vec<EpochRecord>,
    /// In free-run mode, the phases before the final one: the one-step fit, then one per
    /// horizon.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub phases: Vec<Phase>,
}

/// One phase of a staged training run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Phase {
    /// `one-step` or `horizon N`.
    pub label: String,
    pub record: Vec<EpochRecord>,
}

/// Progress as the observer sees it.
#[derive(Debug, Clone, Copy)]
pub struct Progress<'a> {
    pub trial: usize,
    pub trials: usize,
    pub epochs: usize,
    pub epoch: &'a EpochRecord,
}
