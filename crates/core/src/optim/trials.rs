//! The trial runner: several starts of one plan of phases, every trial reported, the best
//! kept. Every family trains through it: the NARX networks (one-step, then free-run
//! horizons), the state models (window horizons, then whole records) and the grey-box fit.

use super::{
    null_as_infinity, run_validated, Algorithm, Control, EpochRecord, LeastSquares, StopReason,
    StopRules, WeightDecay,
};
use crate::error::{CoreError, Result};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// One phase of a trial: what it trained on, every epoch, why it stopped, how long it took.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Phase {
    /// What the phase trained on: `one-step`, `horizon N`, `full`, `grey-box`, ...
    pub label: String,
    /// Epoch 0 (the starting point) and every epoch after it.
    pub record: Vec<EpochRecord>,
    /// Why the phase stopped.
    pub stop: StopReason,
    /// Wall-clock seconds of the phase.
    pub time_s: f64,
}

/// A phase as a model file of format version 1 stored it: no stop reason and no time
/// (the phases before the last; the last one's stop reason stood in the trial).
#[derive(Deserialize)]
struct PhaseRepr {
    label: String,
    record: Vec<EpochRecord>,
    stop: Option<StopReason>,
    time_s: Option<f64>,
}

impl<'de> Deserialize<'de> for Phase {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let p = PhaseRepr::deserialize(d)?;
        let time_s = p
            .time_s
            .unwrap_or_else(|| p.record.last().map_or(0.0, |e| e.time_s));
        Ok(Phase {
            label: p.label,
            // Version 1 ran every phase before the last to its epoch limit or a stop rule
            // it did not record; `epochs` is the honest reading of "it ran out".
            stop: p.stop.unwrap_or(StopReason::Epochs),
            record: p.record,
            time_s,
        })
    }
}

/// One trial's account.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrialReport {
    /// Seed of the trial's initial weights.
    pub seed: u64,
    /// Every phase in the order run; the last is the one the kept parameters come from.
    pub phases: Vec<Phase>,
    /// Training MSE of the last phase's problem (unregularised) at the kept parameters.
    pub mse: f64,
    /// Validation MSE at the kept parameters, when validation data were given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub val_mse: Option<f64>,
    /// Wall-clock seconds of the trial (its own phases, not those shared by all trials).
    pub wall_time_s: f64,
    /// Bayesian regularisation: the effective number of parameters at the end.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub effective_params: Option<f64>,
}

impl TrialReport {
    /// The last phase, whose parameters the trial kept.
    pub fn last(&self) -> Option<&Phase> {
        self.phases.last()
    }

    /// Why the last phase stopped.
    pub fn stop(&self) -> StopReason {
        self.last().map_or(StopReason::Epochs, |p| p.stop)
    }

    /// The epochs of the last phase.
    pub fn record(&self) -> &[EpochRecord] {
        self.last().map_or(&[], |p| &p.record)
    }

    /// Epochs of the last phase.
    pub fn epochs(&self) -> usize {
        self.last()
            .and_then(|p| p.record.last())
            .map_or(0, |e| e.epoch)
    }
}

/// A trial as version 1 stored it (the last phase as `stop` and `record`, the earlier ones
/// in `phases`) or as version 2 does (every phase in `phases`).
#[derive(Deserialize)]
struct TrialRepr {
    seed: u64,
    #[serde(default)]
    stop: Option<StopReason>,
    #[serde(deserialize_with = "null_as_infinity")]
    mse: f64,
    #[serde(default)]
    val_mse: Option<f64>,
    wall_time_s: f64,
    #[serde(default)]
    effective_params: Option<f64>,
    #[serde(default)]
    record: Option<Vec<EpochRecord>>,
    #[serde(default)]
    phases: Vec<Phase>,
}

impl<'de> Deserialize<'de> for TrialReport {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let t = TrialRepr::deserialize(d)?;
        let mut phases = t.phases;
        if let Some(record) = t.record {
            phases.push(Phase {
                label: "final".into(),
                stop: t.stop.unwrap_or(StopReason::Epochs),
                time_s: record.last().map_or(0.0, |e| e.time_s),
                record,
            });
        }
        Ok(TrialReport {
            seed: t.seed,
            phases,
            mse: t.mse,
            val_mse: t.val_mse,
            wall_time_s: t.wall_time_s,
            effective_params: t.effective_params,
        })
    }
}

/// Progress as the observer sees it, after every epoch.
#[derive(Debug, Clone, Copy)]
pub struct Progress<'a> {
    /// The trial, from 0.
    pub trial: usize,
    /// Trials in all.
    pub trials: usize,
    /// The epoch limit of a phase.
    pub epochs: usize,
    /// The phase's label.
    pub phase: &'a str,
    /// The epoch just done (epoch 0 is the starting point).
    pub epoch: &'a EpochRecord,
}

/// What training reports to and asks of its caller: it sees every epoch and may cancel.
/// Trials run in parallel, so it is called from several threads in turn (never at once).
pub type Observer<'a> = dyn FnMut(&Progress) -> Control + Send + 'a;

/// The regularisation every phase trains with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Prior {
    /// `SSE + lambda |p|^2`; 0 for none.
    Decay(f64),
    /// Bayesian regularisation (MATLAB `trainbr`), lambda re-estimated every epoch.
    Bayesian,
}

impl Prior {
    fn on<'a>(self, problem: &'a dyn LeastSquares, centre: Option<&'a [f64]>) -> WeightDecay<'a> {
        let prior = match self {
            Prior::Decay(lambda) => WeightDecay::fixed(problem, lambda),
            Prior::Bayesian => WeightDecay::bayesian(problem),
        };
        match centre {
            Some(c) => prior.centred(c),
            None => prior,
        }
    }
}

/// One phase of a plan: a problem, and the validation problem that judges it (if any).
pub struct PhasePlan<'a> {
    /// Its label in the trial's account.
    pub label: String,
    /// What the phase minimises.
    pub problem: &'a dyn LeastSquares,
    /// Early stopping: its MSE is watched every epoch and the best parameters kept.
    pub validation: Option<&'a dyn LeastSquares>,
    /// This phase's epoch limit, where it differs from the plan's `stop.epochs`.
    pub epochs: Option<usize>,
}

/// What every trial runs: `before` (phases done once, before the trials, and reported in
/// each), then `phases` in turn, each from the last one's parameters.
pub struct Plan<'a> {
    /// Phases shared by every trial (a linear or grey-box start), already run.
    pub before: Vec<Phase>,
    /// The phases of a trial, in order; the last one's problem scores the trial.
    pub phases: Vec<PhasePlan<'a>>,
    /// The optimiser of every phase.
    pub algorithm: Algorithm,
    /// The stop rules of every phase.
    pub stop: StopRules,
    /// The regularisation of every phase.
    pub prior: Prior,
    /// Where the prior is centred (an embedded start, the same for every trial); zero
    /// when None.
    pub prior_centre: Option<Vec<f64>>,
}

/// A trained model and every trial's account: what each family's `fit` returns, and what
/// [`run_trials`] returns with the kept parameters as the model.
#[derive(Debug, Clone, PartialEq)]
pub struct Trained<M> {
    /// The model of the kept trial.
    pub model: M,
    /// Every trial run.
    pub trials: Vec<TrialReport>,
    /// Index of the kept trial.
    pub best: usize,
}

/// Checks a number of trials: at least 1, at most 10000.
pub fn check_trials(trials: usize) -> Result<()> {
    if trials == 0 || trials > 10_000 {
        return Err(CoreError::setting("trials", "must be between 1 and 10000"));
    }
    Ok(())
}

/// Runs `plan` from each `(seed, parameters)` start, the trials in parallel, and keeps the
/// trial with the lowest finite validation MSE (training MSE without validation), the
/// first of equals. Each trial's numbers do not depend on the others or on the threads, so
/// the result is that of running them one after another. A cancel ends every trial at its
/// next epoch; what they reached is kept.
pub fn run_trials(
    plan: &Plan<'_>,
    starts: Vec<(u64, Vec<f64>)>,
    observer: &mut Observer<'_>,
) -> Result<Trained<Vec<f64>>> {
    let Some(last) = plan.phases.last() else {
        return Err(CoreError::setting(
            "phases",
            "a plan needs at least one phase",
        ));
    };
    if let Some(p) = plan
        .phases
        .iter()
        .find(|p| p.problem.n_residuals() < p.problem.n_params())
    {
        return Err(CoreError::InvalidData(format!(
            "{}: {} scored samples for {} parameters do not determine a fit; give more data or fewer parameters",
            p.label,
            p.problem.n_residuals(),
            p.problem.n_params()
        )));
    }
    let n = starts.len();
    let observer = Mutex::new(observer);
    let cancelled = AtomicBool::new(false);
    let observe = |p: &Progress| {
        if cancelled.load(Ordering::Relaxed) {
            return Control::Cancel;
        }
        let mut observer = observer.lock().unwrap_or_else(|e| e.into_inner());
        let control = observer(p);
        if control == Control::Cancel {
            cancelled.store(true, Ordering::Relaxed);
        }
        control
    };
    let done: Vec<(Vec<f64>, TrialReport)> = starts
        .into_par_iter()
        .enumerate()
        .map(|(trial, (seed, params))| run_trial(plan, last, trial, n, seed, params, &observe))
        .collect::<Result<_>>()?;
    let mut best: Option<(usize, f64)> = None;
    for (trial, (_, report)) in done.iter().enumerate() {
        let rank = report.val_mse.unwrap_or(report.mse);
        if rank.is_finite() && best.is_none_or(|(_, b)| rank < b) {
            best = Some((trial, rank));
        }
    }
    let (best, _) = best
        .ok_or_else(|| CoreError::Numerical("every trial ended with a non-finite error".into()))?;
    let (mut kept, trials): (Vec<_>, Vec<_>) = done.into_iter().unzip();
    Ok(Trained {
        model: kept.swap_remove(best),
        trials,
        best,
    })
}

/// One trial: the plan's phases in turn from `params`, scored on the last phase.
fn run_trial(
    plan: &Plan<'_>,
    last: &PhasePlan<'_>,
    trial: usize,
    trials: usize,
    seed: u64,
    mut params: Vec<f64>,
    observe: &(dyn Fn(&Progress) -> Control + Sync),
) -> Result<(Vec<f64>, TrialReport)> {
    let started = Instant::now();
    let mut phases = plan.before.clone();
    let mut effective_params = None;
    for phase in &plan.phases {
        let problem = plan.prior.on(phase.problem, plan.prior_centre.as_deref());
        let phase_start = Instant::now();
        let stop = StopRules {
            epochs: phase.epochs.unwrap_or(plan.stop.epochs),
            ..plan.stop
        };
        let out = run_validated(
            &problem,
            phase.validation,
            params,
            &plan.algorithm,
            &stop,
            &mut |e| {
                observe(&Progress {
                    trial,
                    trials,
                    epochs: stop.epochs,
                    phase: &phase.label,
                    epoch: e,
                })
            },
        )?;
        effective_params = problem.effective_params();
        params = out.params;
        phases.push(Phase {
            label: phase.label.clone(),
            record: out.record,
            stop: out.stop,
            time_s: phase_start.elapsed().as_secs_f64(),
        });
        if out.stop == StopReason::Cancelled {
            break;
        }
    }
    // The kept parameters may be an earlier epoch's (validation): score them afresh.
    let mse = last.problem.sse(&params) / last.problem.n_residuals() as f64;
    let val_mse = last
        .validation
        .map(|v| v.sse(&params) / v.n_residuals() as f64);
    let report = TrialReport {
        seed,
        phases,
        mse,
        val_mse,
        wall_time_s: started.elapsed().as_secs_f64(),
        effective_params,
    };
    Ok((params, report))
}
