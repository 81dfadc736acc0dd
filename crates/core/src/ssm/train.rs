//! Training the state models: Levenberg-Marquardt on the free-run simulation error
//! ([`super::Simulation`]), through the same loop, stop rules, validation and weight decay
//! as the networks ([`crate::optim::run_validated`]).

use super::{NeuralSs, NeuralSsSpec, SimRecord, Simulation, StateModel};
use crate::dataset::Dataset;
use crate::error::{CoreError, Result};
use crate::narx::{self, StructureKind, TrainMode, TrainSettings};
use crate::net::{Activation, Topology};
use crate::optim::{
    run_validated, Algorithm, Control, Damping, EpochRecord, LeastSquares, LmSettings, Phase,
    Progress, StopRules, TrialReport, WeightDecay,
};
use crate::rng::seeded;
use crate::scaling::fit_channels;
use serde::{Deserialize, Serialize};
use std::time::Instant;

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
    pub states: usize,
    /// Past samples the encoder reads; at least `states`.
    pub encoder_lags: usize,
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
    pub lm: LmSettings,
    pub stop: StopRules,
    pub weight_decay: f64,
    pub trials: usize,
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

/// A trained state model and every trial's account (MSE in the model's units: (rad/s)^2
/// for the hybrid, scaled outputs for the neural model).
#[derive(Debug, Clone, PartialEq)]
pub struct SsOutcome<M> {
    pub model: M,
    pub trials: Vec<TrialReport>,
    pub best: usize,
}

pub(crate) fn check_records(data: &[&Dataset], n_inputs: usize, n_outputs: usize) -> Result<()> {
    if data.is_empty() {
        return Err(CoreError::InvalidData("no training data given".into()));
    }
    for ds in data {
        if ds.n_inputs() != n_inputs || ds.n_outputs() != n_outputs {
            return Err(CoreError::InvalidData(format!(
                "`{}` has {} input(s) and {} output(s); the model has {n_inputs} and {n_outputs}",
                ds.name(),
                ds.n_inputs(),
                ds.n_outputs()
            )));
        }
    }
    Ok(())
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

pub(crate) fn check_trials(trials: usize) -> Result<()> {
    if trials == 0 {
        return Err(CoreError::setting("trials", "at least one trial is needed"));
    }
    Ok(())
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

/// Runs the phases of one trial in turn, each from the previous one's parameters, and
/// returns the final parameters and the trial's report.
#[allow(clippy::too_many_arguments)]
pub(crate) fn run_phases<M: StateModel>(
    phases: Vec<(String, Simulation<'_, M>)>,
    validation: Option<&Simulation<'_, M>>,
    mut params: Vec<f64>,
    settings: (&LmSettings, &StopRules, f64),
    earlier: Vec<Phase>,
    seed: u64,
    observe: &mut dyn FnMut(&EpochRecord) -> Control,
) -> Result<(Vec<f64>, TrialReport)> {
    let (lm, stop, lambda) = settings;
    let started = Instant::now();
    let mut done = earlier;
    let mut last = None;
    let n_phases = phases.len();
    for (k, (label, problem)) in phases.into_iter().enumerate() {
        let decayed = WeightDecay::fixed(&problem, lambda);
        let val = validation.map(|v| v as &dyn LeastSquares);
        // Validation judges the whole-record phase only: a window phase is a step on the way.
        let val = if k + 1 == n_phases { val } else { None };
        let out = run_validated(&decayed, val, params, &Algorithm::Lm(*lm), stop, observe)?;
        params = out.params;
        if k + 1 < n_phases {
            done.push(Phase {
                label,
                record: out.record,
            });
        } else {
            last = Some((
                out.record,
                out.stop,
                problem.sse(&params) / problem.n_residuals() as f64,
            ));
        }
    }
    let (record, stop_reason, mse) = last.expect("the whole-record phase always runs");
    let report = TrialReport {
        seed,
        stop: stop_reason,
        mse,
        val_mse: validation.map(|v| v.sse(&params) / v.n_residuals() as f64),
        wall_time_s: started.elapsed().as_secs_f64(),
        effective_params: None,
        record,
        phases: done,
    };
    Ok((params, report))
}

/// Keeps the trial with the lowest validation MSE (or training MSE without validation).
pub(crate) fn best_trial(trials: &[TrialReport]) -> usize {
    let score = |t: &TrialReport| t.val_mse.unwrap_or(t.mse);
    (0..trials.len())
        .min_by(|&a, &b| score(&trials[a]).total_cmp(&score(&trials[b])))
        .unwrap_or(0)
}

/// A model whose parameters training replaces.
pub(crate) trait Trainable: StateModel + Sized {
    fn params(&self) -> &[f64];
    fn with_params(&self, params: Vec<f64>) -> Result<Self>;
}

impl Trainable for NeuralSs {
    fn params(&self) -> &[f64] {
        NeuralSs::params(self)
    }
    fn with_params(&self, params: Vec<f64>) -> Result<Self> {
        NeuralSs::with_params(self, params)
    }
}

/// The phases every trial runs: one per horizon (`label` with `{h}` for it), then the
/// whole records, each record's first `skip` samples unscored.
pub(crate) struct Schedule<'s> {
    pub(crate) horizons: &'s [usize],
    pub(crate) label: &'static str,
    pub(crate) skip: usize,
    pub(crate) lm: &'s LmSettings,
    pub(crate) stop: &'s StopRules,
    pub(crate) weight_decay: f64,
}

/// Trains each `(seed, starting model)` through the schedule and keeps the trial with the
/// lowest validation (else training) MSE.
pub(crate) fn run_trials<M: Trainable>(
    starts: Vec<(u64, M)>,
    schedule: &Schedule<'_>,
    records: &[SimRecord],
    val_records: &[SimRecord],
    earlier: Vec<Phase>,
    observer: &mut dyn FnMut(&Progress) -> Control,
) -> Result<SsOutcome<M>> {
    let n = starts.len();
    let mut trials = Vec::with_capacity(n);
    let mut kept = Vec::with_capacity(n);
    for (trial, (seed, model)) in starts.into_iter().enumerate() {
        let mut phases: Vec<(String, Simulation<'_, M>)> = schedule
            .horizons
            .iter()
            .map(|&h| {
                (
                    schedule.label.replace("{h}", &h.to_string()),
                    Simulation::windows(&model, records, schedule.skip, h),
                )
            })
            .collect();
        phases.push((
            "whole records".into(),
            Simulation::full(&model, records, schedule.skip),
        ));
        let val =
            (!val_records.is_empty()).then(|| Simulation::full(&model, val_records, schedule.skip));
        let mut observe = |e: &EpochRecord| {
            observer(&Progress {
                trial,
                trials: n,
                epochs: schedule.stop.epochs,
                epoch: e,
            })
        };
        let (params, report) = run_phases(
            phases,
            val.as_ref(),
            model.params().to_vec(),
            (schedule.lm, schedule.stop, schedule.weight_decay),
            earlier.clone(),
            seed,
            &mut observe,
        )?;
        kept.push(model.with_params(params)?);
        trials.push(report);
    }
    let best = best_trial(&trials);
    Ok(SsOutcome {
        model: kept.swap_remove(best),
        trials,
        best,
    })
}

pub(crate) fn hidden_activations(hidden: &[usize]) -> Vec<Activation> {
    let mut a = vec![Activation::Tanh; hidden.len()];
    a.push(Activation::Linear);
    a
}

/// Trains a neural state-space model (one output; any number of inputs): its linear part
/// and encoder start as `s.linear_start` says (a balanced realisation, or an output-error
/// model in observer canonical form), the networks at zero output; then everything trains
/// on windows of each horizon, then on the whole records.
pub fn train_neural_ss(
    data: &[&Dataset],
    validation: &[&Dataset],
    s: &NeuralSsSettings,
    observer: &mut dyn FnMut(&Progress) -> Control,
) -> Result<SsOutcome<NeuralSs>> {
    let nu = data.first().map_or(1, |d| d.n_inputs());
    check_records(data, nu, 1).map_err(|e| match data.first() {
        Some(d) if d.n_outputs() != 1 => CoreError::setting(
            "structure",
            format!(
                "`{}` has {} outputs; the neural state-space model is trained on one output (train one per output)",
                d.name(),
                d.n_outputs()
            ),
        ),
        _ => e,
    })?;
    if !validation.is_empty() {
        check_records(validation, nu, 1)?;
    }
    check_trials(s.trials)?;
    if s.states == 0 {
        return Err(CoreError::setting(
            "states",
            "the model needs at least one state",
        ));
    }
    if s.encoder_lags < s.states {
        return Err(CoreError::setting(
            "encoder-lags",
            format!(
                "need at least one lag per state ({}), got {}",
                s.states, s.encoder_lags
            ),
        ));
    }
    check_horizons(&s.horizons)?;
    let first = s.encoder_lags.max(s.skip);
    if let Some(d) = data.iter().find(|d| d.len() <= first + s.states) {
        return Err(CoreError::InvalidData(format!(
            "`{}` has {} samples; the encoder's {} lags and the initialisation window need more",
            d.name(),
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
            let checked = oe.check(nu, 1)?;
            let fitted = narx::train(&checked, data, &mut |p| observer(p))?;
            let w = fitted.model.params();
            let k = s.states;
            let coefficients = (
                w[nu * k..(nu + 1) * k].to_vec(),
                (0..nu)
                    .map(|c| w[c * k..(c + 1) * k].to_vec())
                    .collect::<Vec<_>>(),
                w[(nu + 1) * k],
            );
            let t = &fitted.trials[fitted.best];
            let mut phases = t.phases.clone();
            phases.push(Phase {
                label: "linear free-run".into(),
                record: t.record.clone(),
            });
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
    let topology = Topology::new(
        s.states + nu,
        &s.hidden,
        s.states,
        &hidden_activations(&s.hidden),
    )?;
    let output_topology = (!s.output_hidden.is_empty())
        .then(|| {
            Topology::new(
                s.states,
                &s.output_hidden,
                1,
                &hidden_activations(&s.output_hidden),
            )
        })
        .transpose()?;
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
            params.extend(residual_network(&topology, seed));
            if let Some(t) = &output_topology {
                params.extend(residual_network(t, seed.wrapping_add(1 << 32)));
            }
            template.write_linear(&linear, &mut params)?;
            Ok((seed, template.with_params(params)?))
        })
        .collect::<Result<Vec<_>>>()?;
    let schedule = Schedule {
        horizons: &s.horizons,
        label: "horizon {h}",
        skip: s.skip,
        lm: &s.lm,
        stop: &s.stop,
        weight_decay: s.weight_decay,
    };
    run_trials(starts, &schedule, &records, &val_records, earlier, observer)
}
