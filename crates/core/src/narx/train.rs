//! Training a NARX-family network: settings checked once, then per trial a one-step fit
//! and, in free-run mode, the simulation error over growing horizons.

use super::free_run::FreeRun;
use super::model::NeuralModel;
use super::one_step::SeriesParallel;
use super::structure::{Structure, StructureKind};
use super::ScaledRecord;
use crate::dataset::Dataset;
use crate::error::{CoreError, Result};
use crate::net::{Activation, Topology};
use crate::optim::{
    run, run_validated, Algorithm, Control, EpochRecord, LeastSquares, LmSettings, Phase, Progress,
    RunOutcome, StopReason, StopRules, TrialReport, WeightDecay,
};
use crate::rng::seeded;
use crate::scaling::{fit_channels, scale_all};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Which error training minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TrainMode {
    /// Series-parallel: the one-step prediction error, measured outputs fed in.
    #[default]
    OneStep,
    /// Parallel: the free-run simulation error, own outputs fed back (narx, narx-sp), with
    /// the exact recurrent Jacobian; each trial starts from a one-step fit.
    FreeRun,
}

/// Everything needed to train a neural model, as the user gave it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainSettings {
    pub structure: StructureKind,
    pub input_lags: Vec<usize>,
    pub output_lags: Vec<usize>,
    pub hidden: Vec<usize>,
    /// One per layer (hidden layers and the output layer); empty means tanh hidden layers
    /// and a linear output, as the thesis.
    pub activations: Vec<Activation>,
    pub algorithm: Algorithm,
    pub stop: StopRules,
    /// Independent starts from fresh initial weights; the best (lowest training MSE) is kept.
    pub trials: usize,
    /// Trial `i` draws its initial weights from seed `seed + i`.
    pub seed: u64,
    #[serde(default)]
    pub mode: TrainMode,
    /// Free-run mode: simulation horizons (samples) trained in turn, each on windows that
    /// start from measured outputs, before the full records; empty for the full records only.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub horizons: Vec<usize>,
    /// Weight decay lambda: training minimises `SSE + lambda |w|^2` (scaled units); 0 for none.
    #[serde(default)]
    pub weight_decay: f64,
    /// Bayesian regularisation (MATLAB `trainbr`): the decay re-estimated every epoch from
    /// the evidence; the effective number of parameters is reported. Excludes `weight_decay`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub bayesian: bool,
    /// Free-run mode: where each trial's simulation-error training starts.
    #[serde(default)]
    pub start: FreeRunStart,
    /// Free-run mode: the records start at rest, so each full-record simulation starts from
    /// the mean of its first `max_lag` outputs ([`Dataset::rest_start`]), not from each
    /// noisy sample.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub rest_start: bool,
}

/// Starting point of free-run training.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FreeRunStart {
    /// The trial's one-step (series-parallel) fit.
    #[default]
    OneStep,
    /// A linear output-error model with the same lags (fitted once: ARX, then OE), embedded
    /// in the network's near-linear region with the other units' output weights at zero. A
    /// one-step fit of a lightly damped plant sampled fast is often a poor simulator; the OE
    /// model is the best linear simulator, and training then only adds the nonlinearity.
    /// Needs one tanh or logsig hidden layer, at least one unit per output, linear output.
    Linear,
    /// `Linear` where the network can carry a linear model, else `OneStep`; checking the
    /// settings resolves it.
    Auto,
}

impl TrainSettings {
    /// The thesis's setting for a structure: one tanh hidden layer, linear output, trainlm.
    pub fn thesis(
        structure: StructureKind,
        hidden: usize,
        input_lags: Vec<usize>,
        output_lags: Vec<usize>,
    ) -> Self {
        TrainSettings {
            structure,
            input_lags,
            output_lags,
            hidden: vec![hidden],
            activations: Vec::new(),
            algorithm: Algorithm::Lm(LmSettings::default()),
            stop: StopRules::default(),
            trials: 1,
            seed: 1,
            mode: TrainMode::OneStep,
            horizons: Vec::new(),
            weight_decay: 0.0,
            bayesian: false,
            start: FreeRunStart::OneStep,
            rest_start: false,
        }
    }

    /// Checks every setting against the data's channel counts; errors name the field.
    pub fn check(&self, n_inputs: usize, n_outputs: usize) -> Result<CheckedSettings> {
        let structure = Structure::new(
            self.structure,
            self.input_lags.clone(),
            self.output_lags.clone(),
            n_inputs,
            n_outputs,
        )?;
        let activations = if self.activations.is_empty() {
            let mut a = vec![Activation::Tanh; self.hidden.len()];
            a.push(Activation::Linear);
            a
        } else {
            self.activations.clone()
        };
        let topology = Topology::new(
            structure.n_regressors(),
            &self.hidden,
            n_outputs,
            &activations,
        )?;
        self.algorithm.check()?;
        if self.trials == 0 || self.trials > 10_000 {
            return Err(CoreError::setting("trials", "must be between 1 and 10000"));
        }
        if self.stop.epochs > 100_000_000 {
            return Err(CoreError::setting(
                "epochs",
                "more than 1e8 epochs is not a sensible limit",
            ));
        }
        if let Some(t) = self.stop.time_limit_s {
            if !(t.is_finite() && t > 0.0) {
                return Err(CoreError::setting(
                    "time-limit",
                    "must be a positive number of seconds",
                ));
            }
        }
        if !(self.weight_decay >= 0.0 && self.weight_decay.is_finite()) {
            return Err(CoreError::setting(
                "regularization",
                "weight decay must be a non-negative number",
            ));
        }
        if self.bayesian && self.weight_decay > 0.0 {
            return Err(CoreError::setting(
                "regularization",
                "choose either a fixed weight decay or Bayesian regularisation",
            ));
        }
        let regularised = self.bayesian || self.weight_decay > 0.0;
        if regularised && matches!(self.algorithm, Algorithm::Gdm(g) if g.sequential) {
            return Err(CoreError::setting(
                "regularization",
                "sequential gradient descent (gdm-seq) sees one sample at a time and cannot weigh a prior; use lm, gdm or rprop",
            ));
        }
        if !(self.stop.goal >= 0.0 && self.stop.goal.is_finite()) {
            return Err(CoreError::setting("goal", "must be a non-negative MSE"));
        }
        if !(self.stop.min_grad >= 0.0 && self.stop.min_grad.is_finite()) {
            return Err(CoreError::setting("min-grad", "must be non-negative"));
        }
        let mut settings = self.clone();
        settings.start = match self.start {
            FreeRunStart::Linear if !topology.can_embed_linear() => {
                return Err(CoreError::setting(
                    "start",
                    "a linear start needs one tanh or logsig hidden layer with at least one unit per output and a linear output layer",
                ));
            }
            FreeRunStart::Auto if topology.can_embed_linear() => FreeRunStart::Linear,
            FreeRunStart::Auto => FreeRunStart::OneStep,
            start => start,
        };
        Ok(CheckedSettings {
            settings,
            structure,
            topology,
        })
    }
}

/// Settings that passed [`TrainSettings::check`]; training takes only this.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedSettings {
    settings: TrainSettings,
    structure: Structure,
    topology: Topology,
}

impl CheckedSettings {
    pub fn settings(&self) -> &TrainSettings {
        &self.settings
    }
    pub fn structure(&self) -> &Structure {
        &self.structure
    }
    pub fn topology(&self) -> &Topology {
        &self.topology
    }
}

/// The result of training: the best model and every trial's report.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainOutcome {
    pub model: NeuralModel,
    pub trials: Vec<TrialReport>,
    /// Index of the kept trial.
    pub best: usize,
}

/// Trains on one or more records in the settings' mode. Min-max scaling is fitted on all
/// records together; no regressor or simulation crosses a record boundary.
pub fn train(
    checked: &CheckedSettings,
    data: &[&Dataset],
    observer: &mut dyn FnMut(&Progress) -> Control,
) -> Result<TrainOutcome> {
    train_validated(checked, data, &[], observer)
}

/// [`train`] with early stopping on `validation` records (scaled like the training data):
/// each phase stops after `max_fail` epochs without a new best validation error and keeps
/// its best-validation weights, and the trial with the lowest validation error is kept.
pub fn train_validated(
    checked: &CheckedSettings,
    data: &[&Dataset],
    validation: &[&Dataset],
    observer: &mut dyn FnMut(&Progress) -> Control,
) -> Result<TrainOutcome> {
    let s = &checked.settings;
    let structure = &checked.structure;
    if data.is_empty() {
        return Err(CoreError::InvalidData("no training data given".into()));
    }
    for ds in data.iter().chain(validation) {
        if ds.n_inputs() != structure.n_inputs() || ds.n_outputs() != structure.n_outputs() {
            return Err(CoreError::InvalidData(format!(
                "`{}` has {} input(s) and {} output(s); the first record has {} and {}",
                ds.name(),
                ds.n_inputs(),
                ds.n_outputs(),
                structure.n_inputs(),
                structure.n_outputs()
            )));
        }
        if ds.len() <= structure.max_lag() {
            return Err(CoreError::InvalidData(format!(
                "`{}` has {} samples, but delays up to {} need at least {}",
                ds.name(),
                ds.len(),
                structure.max_lag(),
                structure.max_lag() + 1
            )));
        }
    }
    let (input_scaling, output_scaling) = fit_channels(data);
    let scale = |sets: &[&Dataset]| -> Vec<ScaledRecord> {
        sets.iter()
            .map(|ds| {
                (
                    scale_all(ds.inputs().iter().map(|c| &c.data[..]), &input_scaling),
                    scale_all(ds.outputs().iter().map(|c| &c.data[..]), &output_scaling),
                )
            })
            .collect()
    };
    let records = scale(data);
    let problem = SeriesParallel::new(structure, checked.topology.clone(), &records)?;
    let val_records = scale(validation);
    // The full-record simulations, from rest if asked.
    let simulate_from = |sets: &[&Dataset]| -> Vec<ScaledRecord> {
        if s.rest_start {
            let rested: Vec<Dataset> = sets
                .iter()
                .map(|d| d.rest_start(structure.max_lag()))
                .collect();
            scale(&rested.iter().collect::<Vec<_>>())
        } else {
            scale(sets)
        }
    };
    let val_one_step = (!validation.is_empty())
        .then(|| SeriesParallel::new(structure, checked.topology.clone(), &val_records))
        .transpose()?;
    let val_free_run = (!validation.is_empty() && s.mode == TrainMode::FreeRun)
        .then(|| {
            FreeRun::new(
                structure,
                checked.topology.clone(),
                simulate_from(validation),
            )
        })
        .transpose()?;
    let simulated = (s.mode == TrainMode::FreeRun).then(|| simulate_from(data));
    let free_run = match &simulated {
        None => None,
        Some(simulated) => {
            let staged = s
                .horizons
                .iter()
                .map(|&h| {
                    Ok((
                        format!("horizon {h}"),
                        FreeRun::windows(structure, checked.topology.clone(), &records, h)?,
                    ))
                })
                .collect::<Result<Vec<_>>>()?;
            Some((
                staged,
                FreeRun::new(structure, checked.topology.clone(), simulated.clone())?,
            ))
        }
    };
    let linear_start = match (simulated, s.start) {
        (Some(simulated), FreeRunStart::Linear) => Some(fit_linear_oe(
            structure,
            &checked.topology,
            &records,
            simulated,
            s,
            &mut |e| {
                observer(&Progress {
                    trial: 0,
                    trials: s.trials,
                    epochs: s.stop.epochs,
                    epoch: e,
                })
            },
        )?),
        _ => None,
    };
    let regularised = |inner| {
        if s.bayesian {
            WeightDecay::bayesian(inner)
        } else {
            WeightDecay::fixed(inner, s.weight_decay)
        }
    };
    let mut trials = Vec::with_capacity(s.trials);
    let mut best: Option<(usize, f64, Vec<f64>)> = None;
    for trial in 0..s.trials {
        let seed = s.seed.wrapping_add(trial as u64);
        let mut init = checked.topology.init_params(&mut seeded(seed));
        let started = Instant::now();
        let mut observe = |e: &EpochRecord| {
            observer(&Progress {
                trial,
                trials: s.trials,
                epochs: s.stop.epochs,
                epoch: e,
            })
        };
        let val = val_one_step.as_ref().map(|v| v as &dyn LeastSquares);
        let sp = regularised(&problem);
        let (mut outcome, mut phases, mut label) = match &linear_start {
            Some((linear, linear_phases)) => {
                checked.topology.embed_linear(linear, &mut init);
                let outcome = RunOutcome {
                    params: init,
                    record: Vec::new(),
                    stop: StopReason::Epochs,
                };
                (outcome, linear_phases.clone(), None)
            }
            None => (
                run_validated(&sp, val, init, &s.algorithm, &s.stop, &mut observe)?,
                Vec::new(),
                Some("one-step".to_string()),
            ),
        };
        let mut effective_params = sp.effective_params();
        if let Some((staged, full)) = &free_run {
            for (next, fr) in staged
                .iter()
                .map(|(l, p)| (l.clone(), p))
                .chain([("full".to_string(), full)])
            {
                if outcome.stop == StopReason::Cancelled {
                    break;
                }
                let val = val_free_run.as_ref().map(|v| v as &dyn LeastSquares);
                let phase_problem = regularised(fr);
                let fitted = run_validated(
                    &phase_problem,
                    val,
                    outcome.params.clone(),
                    &s.algorithm,
                    &s.stop,
                    &mut observe,
                )?;
                effective_params = phase_problem.effective_params();
                let done = std::mem::replace(&mut outcome, fitted);
                if let Some(label) = label.replace(next) {
                    phases.push(Phase {
                        label,
                        record: done.record,
                    });
                }
            }
        }
        let problem: &dyn LeastSquares = free_run.as_ref().map_or(&problem, |(_, f)| f);
        // The kept weights may be an earlier epoch's (validation), so score them afresh.
        let mse = problem.sse(&outcome.params) / problem.n_residuals() as f64;
        let val: Option<&dyn LeastSquares> = match (&val_free_run, &val_one_step) {
            (Some(v), _) => Some(v),
            (None, Some(v)) => Some(v),
            _ => None,
        };
        let val_mse = val.map(|v| v.sse(&outcome.params) / v.n_residuals() as f64);
        let rank = val_mse.unwrap_or(mse);
        if rank.is_finite() && best.as_ref().is_none_or(|(_, b, _)| rank < *b) {
            best = Some((trial, rank, outcome.params));
        }
        let cancelled = outcome.stop == StopReason::Cancelled;
        trials.push(TrialReport {
            seed,
            stop: outcome.stop,
            mse,
            val_mse,
            wall_time_s: started.elapsed().as_secs_f64(),
            effective_params,
            record: outcome.record,
            phases,
        });
        if cancelled {
            break;
        }
    }
    let (best, _, params) = best
        .ok_or_else(|| CoreError::Numerical("every trial ended with a non-finite error".into()))?;
    let model = NeuralModel::new(
        structure.clone(),
        checked.topology.clone(),
        params,
        input_scaling,
        output_scaling,
    )?;
    Ok(TrainOutcome {
        model,
        trials,
        best,
    })
}

/// The linear output-error model behind [`FreeRunStart::Linear`]: an ARX fit (one-step) on
/// `records`, then LM on its simulation error over `simulated` (the same records, from rest
/// if asked). Returns its parameters and the two phases' records.
fn fit_linear_oe(
    structure: &Structure,
    network: &Topology,
    records: &[ScaledRecord],
    simulated: Vec<ScaledRecord>,
    s: &TrainSettings,
    observe: &mut dyn FnMut(&EpochRecord) -> Control,
) -> Result<(Vec<f64>, Vec<Phase>)> {
    let linear = network.linear_counterpart();
    let arx = SeriesParallel::new(structure, linear.clone(), records)?;
    let oe = FreeRun::new(structure, linear.clone(), simulated)?;
    let start = vec![0.0; linear.n_params()];
    let one_step = run(&arx, start, &s.algorithm, &s.stop, observe)?;
    let free = run(&oe, one_step.params, &s.algorithm, &s.stop, observe)?;
    let phases = vec![
        Phase {
            label: "linear one-step".into(),
            record: one_step.record,
        },
        Phase {
            label: "linear free-run".into(),
            record: free.record,
        },
    ];
    Ok((free.params, phases))
}
