//! Training a NARX-family network: settings checked once, then per trial a one-step fit
//! and, in free-run mode, the simulation error over growing horizons.

use super::free_run::FreeRun;
use super::model::NeuralModel;
use super::one_step::SeriesParallel;
use super::structure::{Structure, StructureKind};
use super::ScaledRecord;
use crate::dataset::{check_records, Dataset};
use crate::error::{CoreError, Result};
use crate::net::{Activation, Topology};
use crate::optim::{
    check_trials, run_trials, Algorithm, LeastSquares, LmSettings, Observer, Phase, PhasePlan,
    Plan, Prior, StopRules, Trained,
};
use crate::rng::seeded;
use crate::scaling::{fit_channels, scale_all, MinMax};
use serde::{Deserialize, Serialize};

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
    /// Which of the thesis's four structures.
    pub structure: StructureKind,
    /// Input lags in samples (0 is `u(n)`); sorted and deduplicated when checked.
    pub input_lags: Vec<usize>,
    /// Output lags in samples, from 1; empty for `ff` and `ftdnn`.
    pub output_lags: Vec<usize>,
    /// Hidden layer sizes; empty for a linear network.
    pub hidden: Vec<usize>,
    /// One per layer (hidden layers and the output layer); empty means tanh hidden layers
    /// and a linear output, as the thesis.
    pub activations: Vec<Activation>,
    /// The training algorithm and its settings.
    pub algorithm: Algorithm,
    /// When to stop each trial (each phase in free-run mode); the goal is a scaled MSE.
    pub stop: StopRules,
    /// Independent starts from fresh initial weights; the best (lowest training MSE) is kept.
    pub trials: usize,
    /// Trial `i` draws its initial weights from seed `seed + i`.
    pub seed: u64,
    /// Which error training minimises; one-step when absent from a file.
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
    /// Free-run mode with the one-step start: that phase's epoch limit (`stop.epochs` when
    /// absent). The one-step fit converges in far fewer epochs than the simulation error,
    /// and on long records its epochs cost as much.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_epochs: Option<usize>,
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
            start_epochs: None,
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
        check_trials(self.trials)?;
        self.stop.check()?;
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
        if let Some(n) = self.start_epochs {
            if self.mode != TrainMode::FreeRun || settings.start != FreeRunStart::OneStep {
                return Err(CoreError::setting(
                    "start-epochs",
                    "limits the one-step start of free-run training; give it with --mode free-run --start one-step",
                ));
            }
            if !(1..=100_000_000).contains(&n) {
                return Err(CoreError::setting(
                    "start-epochs",
                    format!("must be between 1 and 1e8, got {n}"),
                ));
            }
        }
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
    /// The settings as given.
    pub fn settings(&self) -> &TrainSettings {
        &self.settings
    }
    /// The checked structure (lags sorted and deduplicated, channel counts).
    pub fn structure(&self) -> &Structure {
        &self.structure
    }
    /// The network shape: the regressor in, one output per output channel.
    pub fn topology(&self) -> &Topology {
        &self.topology
    }
}

/// Trains on one or more records in the settings' mode, with early stopping on
/// `validation` records (scaled like the training data; none for none): each phase stops
/// after `max_fail` epochs without a new best validation error and keeps its best weights,
/// and the trial with the lowest validation error is kept. Min-max scaling is fitted on all
/// training records together; no regressor or simulation crosses a record boundary.
pub fn fit(
    checked: &CheckedSettings,
    data: &[&Dataset],
    validation: &[&Dataset],
    observer: &mut Observer<'_>,
) -> Result<Trained<NeuralModel>> {
    let s = &checked.settings;
    let structure = &checked.structure;
    check_records(
        data,
        validation,
        structure.n_inputs(),
        structure.n_outputs(),
    )?;
    if let Some(ds) = data
        .iter()
        .chain(validation)
        .find(|d| d.len() <= structure.max_lag())
    {
        return Err(CoreError::InvalidData(format!(
            "`{}` has {} samples, but delays up to {} need at least {}",
            ds.origin(),
            ds.len(),
            structure.max_lag(),
            structure.max_lag() + 1
        )));
    }
    let (input_scaling, output_scaling) = fit_channels(data);
    let topology = &checked.topology;
    let problems = Problems::new(checked, data, validation, (&input_scaling, &output_scaling))?;
    let linear = match (&problems.full, s.start) {
        (Some((_, simulated)), FreeRunStart::Linear) => Some(fit_linear_oe(
            structure,
            topology,
            &problems.records,
            simulated.clone(),
            s,
            observer,
        )?),
        _ => None,
    };
    let phases = problems.phases(linear.is_none(), s.start_epochs);
    let (before, embedded) = match linear {
        Some((params, phases)) => (phases, Some(params)),
        None => (Vec::new(), None),
    };
    // The prior of a linear start is centred on the linear model in an otherwise zero
    // network, so that it pulls towards the linear model, not towards no model.
    let prior_centre = embedded.as_ref().map(|linear| {
        let mut centre = vec![0.0; topology.n_params()];
        topology.embed_linear(linear, &mut centre);
        centre
    });
    let plan = Plan {
        before,
        phases,
        algorithm: s.algorithm,
        stop: s.stop,
        prior: if s.bayesian {
            Prior::Bayesian
        } else {
            Prior::Decay(s.weight_decay)
        },
        prior_centre,
    };
    let starts = (0..s.trials as u64)
        .map(|trial| {
            let seed = s.seed.wrapping_add(trial);
            let mut init = topology.init_params(&mut seeded(seed));
            if let Some(linear) = &embedded {
                topology.embed_linear(linear, &mut init);
            }
            (seed, init)
        })
        .collect();
    let out = run_trials(&plan, starts, observer)?;
    let model = NeuralModel::new(
        structure.clone(),
        topology.clone(),
        out.model,
        input_scaling,
        output_scaling,
    )?;
    Ok(Trained {
        model,
        trials: out.trials,
        best: out.best,
    })
}

/// Every least-squares problem of a NARX training, built once for all trials.
struct Problems {
    /// The training records, scaled.
    records: Vec<ScaledRecord>,
    one_step: SeriesParallel,
    val_one_step: Option<SeriesParallel>,
    /// Free-run mode: the windows of each horizon, labelled.
    staged: Vec<(String, FreeRun)>,
    /// Free-run mode: the whole records, and those records as the simulation starts them
    /// (from rest if asked).
    full: Option<(FreeRun, Vec<ScaledRecord>)>,
    val_free_run: Option<FreeRun>,
}

impl Problems {
    fn new(
        checked: &CheckedSettings,
        data: &[&Dataset],
        validation: &[&Dataset],
        (inputs, outputs): (&[MinMax], &[MinMax]),
    ) -> Result<Self> {
        let (s, structure, topology) = (&checked.settings, &checked.structure, &checked.topology);
        let scale = |sets: &[&Dataset]| -> Vec<ScaledRecord> {
            sets.iter()
                .map(|ds| {
                    (
                        scale_all(ds.inputs().iter().map(|c| &c.data[..]), inputs),
                        scale_all(ds.outputs().iter().map(|c| &c.data[..]), outputs),
                    )
                })
                .collect()
        };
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
        let records = scale(data);
        let free_run = s.mode == TrainMode::FreeRun;
        let validated = !validation.is_empty();
        let staged = if free_run {
            s.horizons
                .iter()
                .map(|&h| {
                    let windows = FreeRun::windows(structure, topology.clone(), &records, h)?;
                    Ok((format!("horizon {h}"), windows))
                })
                .collect::<Result<Vec<_>>>()?
        } else {
            Vec::new()
        };
        let full = free_run
            .then(|| {
                let simulated = simulate_from(data);
                FreeRun::new(structure, topology.clone(), simulated.clone()).map(|p| (p, simulated))
            })
            .transpose()?;
        Ok(Problems {
            one_step: SeriesParallel::new(structure, topology.clone(), &records)?,
            val_one_step: validated
                .then(|| SeriesParallel::new(structure, topology.clone(), &scale(validation)))
                .transpose()?,
            val_free_run: (validated && free_run)
                .then(|| FreeRun::new(structure, topology.clone(), simulate_from(validation)))
                .transpose()?,
            records,
            staged,
            full,
        })
    }

    /// A trial's phases: the one-step fit (unless a linear start replaces it), then in
    /// free-run mode each horizon and the whole records.
    fn phases(&self, one_step: bool, start_epochs: Option<usize>) -> Vec<PhasePlan<'_>> {
        let val_free_run = self.val_free_run.as_ref().map(|v| v as &dyn LeastSquares);
        let phase = |label: &str, problem, validation| PhasePlan {
            label: label.into(),
            problem,
            validation,
            epochs: None,
        };
        let mut phases = Vec::new();
        if one_step {
            let val = self.val_one_step.as_ref().map(|v| v as &dyn LeastSquares);
            phases.push(PhasePlan {
                epochs: start_epochs,
                ..phase("one-step", &self.one_step, val)
            });
        }
        for (label, p) in &self.staged {
            phases.push(phase(label, p, val_free_run));
        }
        if let Some((full, _)) = &self.full {
            phases.push(phase("full", full, val_free_run));
        }
        phases
    }
}

/// The linear output-error model behind [`FreeRunStart::Linear`]: an ARX fit (one-step) on
/// `records`, then LM on its simulation error over `simulated` (the same records, from rest
/// if asked). Returns its parameters and the two phases.
fn fit_linear_oe(
    structure: &Structure,
    network: &Topology,
    records: &[ScaledRecord],
    simulated: Vec<ScaledRecord>,
    s: &TrainSettings,
    observer: &mut Observer<'_>,
) -> Result<(Vec<f64>, Vec<Phase>)> {
    let linear = network.linear_counterpart();
    let arx = SeriesParallel::new(structure, linear.clone(), records)?;
    let oe = FreeRun::new(structure, linear.clone(), simulated)?;
    let phase = |label: &str, problem| PhasePlan {
        label: label.into(),
        problem,
        validation: None,
        epochs: None,
    };
    let plan = Plan {
        before: Vec::new(),
        phases: vec![
            phase("linear one-step", &arx),
            phase("linear free-run", &oe),
        ],
        algorithm: s.algorithm,
        stop: s.stop,
        prior: Prior::Decay(0.0),
        prior_centre: None,
    };
    let mut out = run_trials(&plan, vec![(0, vec![0.0; linear.n_params()])], observer)?;
    Ok((out.model, out.trials.remove(0).phases))
}
