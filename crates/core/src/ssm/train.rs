//! Training the state models: Levenberg-Marquardt on the free-run simulation error
//! ([`super::Simulation`]), through the same loop, stop rules, validation and weight decay
//! as the networks ([`crate::optim::run_validated`]).

use super::{NeuralSs, NeuralSsSpec, SimRecord, Simulation, StateModel};
use crate::dataset::{check_records, Dataset};
use crate::error::{CoreError, Result};
use crate::narx::{self, StructureKind, TrainMode, TrainSettings};
use crate::net::{Activation, Topology};
use crate::optim::{
    check_trials, run_trials, Algorithm, Damping, LeastSquares, LmSettings, Observer, Phase,
    PhasePlan, Plan, Prior, StopRules, Trained,
};
use crate::rng::seeded;
use crate::scaling::fit_channels;
use serde::{Deserialize, Serialize};

/// The stop rules both families start with: 100 epochs a phase, no gradient floor (the
/// simulation error's gradient is small in physical units without being converged).
pub(crate) fn default_stop() -> StopRules {
    StopRules {
        epochs: 100,
        min_grad: 0.0,
        ..StopRules::default()
    }
}

/// Marquardt's scale-invariant damping: the sensitivities of a lightly damped simulation
/// span many decades (see [`Damping::Diagonal`]).
pub(crate) fn default_lm() -> LmSettings {
    LmSettings {
        damping: Damping::Diagonal,
        ..LmSettings::default()
    }
}

/// How to train a neural state-space model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NeuralSsSettings {
    /// Number of states, at least 1.
    pub states: usize,
    /// Past samples the encoder reads; at least `states`.
    pub encoder_lags: usize,
    /// Hidden layer sizes of the state network `f(x, u)` (tanh, linear output).
    pub hidden: Vec<usize>,
    /// Hidden layer sizes of the output network `g(x)`; empty for a linear output map.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub output_hidden: Vec<usize>,
    /// Window lengths (samples) trained in turn (multiple shooting, every window started
    /// by the encoder) before the whole records.
    pub horizons: Vec<usize>,
    /// Samples at each record's start that are not scored (the initialisation window);
    /// the encoder reads its lags from them.
    pub skip: usize,
    /// Where the linear part starts.
    #[serde(default)]
    pub linear_start: LinearStartKind,
    /// Levenberg-Marquardt settings (by default with Marquardt's diagonal damping).
    pub lm: LmSettings,
    /// When to stop each phase; the goal is an MSE of scaled outputs.
    pub stop: StopRules,
    /// `SSE + lambda |p|^2` on every parameter; non-negative, 0 for none.
    pub weight_decay: f64,
    /// Number of trials, each from its own network initialisation (1 to 10000); the best is kept.
    pub trials: usize,
    /// Seed of the first trial's network initialisation; trial `i` uses `seed + i`.
    pub seed: u64,
}

impl Default for NeuralSsSettings {
    fn default() -> Self {
        NeuralSsSettings {
            states: 3,
            encoder_lags: 3,
            hidden: vec![8],
            output_hidden: Vec::new(),
            horizons: vec![200, 1000],
            skip: 0,
            linear_start: LinearStartKind::default(),
            lm: default_lm(),
            stop: default_stop(),
            weight_decay: 0.0,
            trials: 1,
            seed: 1,
        }
    }
}

/// Where the neural state-space model's linear part and encoder start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LinearStartKind {
    /// A balanced realisation (ERA) of a long ARX model's impulse response, with its exact
    /// encoder: no iteration, well-conditioned coordinates (see `ssm/subspace.rs`).
    #[default]
    Subspace,
    /// An output-error model of order `states` in observer canonical form (ARX, then the
    /// simulation error by Levenberg-Marquardt).
    OutputError,
}

/// ARX lags and Hankel rows of the subspace start: 20 lags resolve the twin's and the
/// benchmarks' dynamics; 300 rows see 120 ms of the twin's response, which is rank-revealing
/// for its few states, at an SVD of 300 x 600 per input.
const REALISATION: super::subspace::RealisationSettings = super::subspace::RealisationSettings {
    arx_lags: 20,
    hankel: 300,
};

/// Checks a weight decay: a non-negative number.
pub(crate) fn check_decay(lambda: f64) -> Result<()> {
    if lambda >= 0.0 && lambda.is_finite() {
        Ok(())
    } else {
        Err(CoreError::setting(
            "regularization",
            "weight decay must be a non-negative number",
        ))
    }
}

pub(crate) fn check_horizons(horizons: &[usize]) -> Result<()> {
    match horizons.iter().find(|&&h| h == 0) {
        Some(h) => Err(CoreError::setting(
            "horizons",
            format!("a horizon of {h} samples"),
        )),
        None => Ok(()),
    }
}

/// A network with hidden weights by Nguyen-Widrow (seeded) and output layer zero.
pub(crate) fn residual_network(topology: &Topology, seed: u64) -> Vec<f64> {
    let mut w = topology.init_params(&mut seeded(seed));
    let sizes = topology.sizes();
    let last = (sizes[sizes.len() - 2] + 1) * sizes[sizes.len() - 1];
    let n = w.len();
    w[n - last..].fill(0.0);
    w
}

/// A model whose parameters training replaces.
pub(crate) trait Trainable: StateModel + Sized {
    fn with_params(&self, params: Vec<f64>) -> Result<Self>;
}

impl Trainable for NeuralSs {
    fn with_params(&self, params: Vec<f64>) -> Result<Self> {
        NeuralSs::with_params(self, params)
    }
}

/// The phases every trial of a state model runs: one per horizon (`label` with `{h}` for
/// it), then the whole records (`whole`), each record's first `skip` samples unscored.
pub(crate) struct Schedule<'s> {
    pub(crate) horizons: &'s [usize],
    pub(crate) label: &'static str,
    pub(crate) whole: &'static str,
    pub(crate) skip: usize,
    pub(crate) lm: &'s LmSettings,
    pub(crate) stop: &'s StopRules,
    pub(crate) weight_decay: f64,
}

/// Trains each `(seed, parameters)` start of `template`'s structure through the schedule
/// (after the phases `before`, run once for all) and keeps the best trial.
pub(crate) fn fit_state<M: Trainable>(
    template: &M,
    starts: Vec<(u64, Vec<f64>)>,
    schedule: &Schedule<'_>,
    data: (&[SimRecord], &[SimRecord]),
    before: Vec<Phase>,
    observer: &mut Observer<'_>,
) -> Result<Trained<M>> {
    let (records, val_records) = data;
    let windows: Vec<(String, Simulation<'_, M>)> = schedule
        .horizons
        .iter()
        .map(|&h| {
            (
                schedule.label.replace("{h}", &h.to_string()),
                Simulation::windows(template, records, schedule.skip, h),
            )
        })
        .collect();
    let full = Simulation::full(template, records, schedule.skip);
    let val =
        (!val_records.is_empty()).then(|| Simulation::full(template, val_records, schedule.skip));
    let mut phases: Vec<PhasePlan<'_>> = windows
        .iter()
        .map(|(label, problem)| PhasePlan {
            epochs: None,
            label: label.clone(),
            problem,
            // Validation judges the whole-record phase only: a window phase is a step on
            // the way.
            validation: None,
        })
        .collect();
    phases.push(PhasePlan {
        epochs: None,
        label: schedule.whole.into(),
        problem: &full,
        validation: val.as_ref().map(|v| v as &dyn LeastSquares),
    });
    let plan = Plan {
        before,
        phases,
        algorithm: Algorithm::Lm(*schedule.lm),
        stop: *schedule.stop,
        prior: Prior::Decay(schedule.weight_decay),
        prior_centre: None,
    };
    let out = run_trials(&plan, starts, observer)?;
    Ok(Trained {
        model: template.with_params(out.model)?,
        trials: out.trials,
        best: out.best,
    })
}

pub(crate) fn hidden_activations(hidden: &[usize]) -> Vec<Activation> {
    let mut a = vec![Activation::Tanh; hidden.len()];
    a.push(Activation::Linear);
    a
}

impl NeuralSsSettings {
    /// Checks every setting once, for `n_inputs` inputs and `n_outputs` outputs (one: the
    /// model is trained on one output); errors name the field.
    pub fn check(&self, n_inputs: usize, n_outputs: usize) -> Result<CheckedNeuralSs> {
        if n_outputs != 1 {
            return Err(CoreError::setting(
                "structure",
                format!(
                    "the data have {n_outputs} outputs; the neural state-space model is trained on one output (train one per output)"
                ),
            ));
        }
        check_trials(self.trials)?;
        self.stop.check()?;
        if self.states == 0 {
            return Err(CoreError::setting(
                "states",
                "the model needs at least one state",
            ));
        }
        if self.encoder_lags < self.states {
            return Err(CoreError::setting(
                "encoder-lags",
                format!(
                    "need at least one lag per state ({}), got {}",
                    self.states, self.encoder_lags
                ),
            ));
        }
        check_horizons(&self.horizons)?;
        check_decay(self.weight_decay)?;
        Algorithm::Lm(self.lm).check()?;
        let topology = Topology::new(
            self.states + n_inputs,
            &self.hidden,
            self.states,
            &hidden_activations(&self.hidden),
        )?;
        let output_topology = (!self.output_hidden.is_empty())
            .then(|| {
                Topology::new(
                    self.states,
                    &self.output_hidden,
                    1,
                    &hidden_activations(&self.output_hidden),
                )
            })
            .transpose()?;
        Ok(CheckedNeuralSs {
            settings: self.clone(),
            topology,
            output_topology,
        })
    }
}

/// Settings that passed [`NeuralSsSettings::check`]; [`fit`] takes only this.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedNeuralSs {
    settings: NeuralSsSettings,
    /// `f(x, u)`: the states and inputs in, the states out.
    topology: Topology,
    output_topology: Option<Topology>,
}

impl CheckedNeuralSs {
    /// The settings as given.
    pub fn settings(&self) -> &NeuralSsSettings {
        &self.settings
    }
}

/// Trains a neural state-space model (one output; any number of inputs): its linear part
/// and encoder start as `linear_start` says (a balanced realisation, or an output-error
/// model in observer canonical form), the networks at zero output; then everything trains
/// on windows of each horizon, then on the whole records, with early stopping on
/// `validation` (none for none).
pub fn fit(
    checked: &CheckedNeuralSs,
    data: &[&Dataset],
    validation: &[&Dataset],
    observer: &mut Observer<'_>,
) -> Result<Trained<NeuralSs>> {
    let s = &checked.settings;
    let nu = checked.topology.n_inputs() - s.states;
    check_records(data, validation, nu, 1)?;
    let first = s.encoder_lags.max(s.skip);
    if let Some(d) = data.iter().find(|d| d.len() <= first + s.states) {
        return Err(CoreError::InvalidData(format!(
            "`{}` has {} samples; the encoder's {} lags and the initialisation window need more",
            d.origin(),
            d.len(),
            first
        )));
    }
    // The linear start: an output-error model through the network trainer (no hidden
    // layer) in canonical form, or a balanced realisation of a long ARX model.
    let (scaling, oe, earlier) = match s.linear_start {
        LinearStartKind::OutputError => {
            let lags: Vec<usize> = (1..=s.states).collect();
            let mut oe = TrainSettings::thesis(StructureKind::Narx, 0, lags.clone(), lags);
            oe.hidden = Vec::new();
            oe.mode = TrainMode::FreeRun;
            oe.algorithm = Algorithm::Lm(s.lm);
            oe.stop = s.stop;
            let mut fitted = narx::fit(&oe.check(nu, 1)?, data, &[], observer)?;
            let w = fitted.model.params();
            let k = s.states;
            let coefficients = (
                w[nu * k..(nu + 1) * k].to_vec(),
                (0..nu)
                    .map(|c| w[c * k..(c + 1) * k].to_vec())
                    .collect::<Vec<_>>(),
                w[(nu + 1) * k],
            );
            let mut phases = fitted.trials.swap_remove(fitted.best).phases;
            phases
                .iter_mut()
                .for_each(|ph| ph.label = format!("linear OE: {}", ph.label));
            let scaling = (
                fitted.model.input_scaling().to_vec(),
                fitted.model.output_scaling().to_vec(),
            );
            (scaling, Some(coefficients), phases)
        }
        LinearStartKind::Subspace => (fit_channels(data), None, Vec::new()),
    };
    let (topology, output_topology) = (&checked.topology, &checked.output_topology);
    let shell = |params: Vec<f64>| {
        NeuralSs::new(NeuralSsSpec {
            n_states: s.states,
            encoder_lags: s.encoder_lags,
            topology: topology.clone(),
            output_topology: output_topology.clone(),
            input_scaling: scaling.0.clone(),
            output_scaling: scaling.1.clone(),
            params,
        })
    };
    let n_linear = NeuralSs::linear_len(s.states, nu, 1, s.encoder_lags);
    let n_output = output_topology.as_ref().map_or(0, Topology::n_params);
    let template = shell(vec![0.0; n_linear + topology.n_params() + n_output])?;
    let records: Vec<SimRecord> = data.iter().map(|d| template.scaled(d)).collect();
    let val_records: Vec<SimRecord> = validation.iter().map(|d| template.scaled(d)).collect();
    let linear = match &oe {
        Some((a, b, d)) => template.canonical(a, b, *d)?,
        None => super::subspace::realise(&records, s.states, s.encoder_lags, REALISATION)?,
    };
    let starts = (0..s.trials)
        .map(|trial| {
            let seed = s.seed.wrapping_add(trial as u64);
            let mut params = vec![0.0; n_linear];
            params.extend(residual_network(topology, seed));
            if let Some(t) = output_topology {
                params.extend(residual_network(t, seed.wrapping_add(1 << 32)));
            }
            template.write_linear(&linear, &mut params)?;
            Ok((seed, params))
        })
        .collect::<Result<Vec<_>>>()?;
    let schedule = Schedule {
        horizons: &s.horizons,
        label: "horizon {h}",
        whole: "whole records",
        skip: s.skip,
        lm: &s.lm,
        stop: &s.stop,
        weight_decay: s.weight_decay,
    };
    fit_state(
        &template,
        starts,
        &schedule,
        (&records, &val_records),
        earlier,
        observer,
    )
}
