//! Training the state models: Levenberg-Marquardt on the free-run simulation error
//! ([`super::Simulation`]), through the same loop, stop rules, validation and weight decay
//! as the networks ([`crate::train::run_validated`]).

use super::{
    Feature, Hybrid, HybridSpec, NeuralSs, NeuralSsSpec, SimRecord, Simulation, StateModel,
};
use crate::dataset::Dataset;
use crate::error::{CoreError, Result};
use crate::net::{Activation, Topology};
use crate::plant::fit::{self, FitParam, FitSettings};
use crate::plant::linear::{rest_state, Discrete};
use crate::plant::GimbalParams;
use crate::rng::seeded;
use crate::scaling::{fit_channels, MinMax};
use crate::structure::StructureKind;
use crate::train::{
    self, Algorithm, Control, Damping, EpochRecord, LeastSquares, LmSettings, Phase, Progress,
    StopRules, TrainMode, TrainSettings, TrialReport, WeightDecay,
};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// The stop rules both families start with: 100 epochs a phase, no gradient floor (the
/// simulation error's gradient is small in physical units without being converged).
fn default_stop() -> StopRules {
    StopRules {
        epochs: 100,
        min_grad: 0.0,
        ..StopRules::default()
    }
}

/// Marquardt's scale-invariant damping: the sensitivities of a lightly damped simulation
/// span many decades (see [`Damping::Diagonal`]).
fn default_lm() -> LmSettings {
    LmSettings {
        damping: Damping::Diagonal,
        ..LmSettings::default()
    }
}

/// How to train a hybrid model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HybridSettings {
    /// Hidden layer sizes of the torque network (tanh, linear output).
    pub hidden: Vec<usize>,
    /// What the torque network sees.
    pub features: Vec<Feature>,
    /// Physical parameters trained with the network (neither the spring nor the bias).
    pub free: Vec<FitParam>,
    /// Fit `free` by the grey-box fit of issue 3 first, then add the network.
    pub greybox_first: bool,
    pub lm: LmSettings,
    pub stop: StopRules,
    /// `SSE + lambda |p|^2`: a prior towards the starting physics and a zero network.
    pub weight_decay: f64,
    /// Lengths (samples) of the records' first parts trained in turn, from rest, before
    /// the whole records: a growing horizon.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub horizons: Vec<usize>,
    pub trials: usize,
    pub seed: u64,
}

impl Default for HybridSettings {
    fn default() -> Self {
        HybridSettings {
            hidden: vec![8],
            features: Feature::MECHANICAL.to_vec(),
            free: vec![
                FitParam::Inertia,
                FitParam::Damping,
                FitParam::TorqueConstant,
            ],
            greybox_first: true,
            lm: default_lm(),
            stop: default_stop(),
            weight_decay: 0.0,
            horizons: Vec::new(),
            trials: 1,
            seed: 1,
        }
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

fn check_records(data: &[&Dataset], n_inputs: usize, n_outputs: usize) -> Result<()> {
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

/// Training records for the hybrid (at least one) and validation records (any number),
/// each with one input and one output.
fn check_gimbal_records(data: &[&Dataset], validation: &[&Dataset]) -> Result<()> {
    check_records(data, 1, 1)?;
    if validation.is_empty() {
        Ok(())
    } else {
        check_records(validation, 1, 1)
    }
}

fn check_horizons(horizons: &[usize]) -> Result<()> {
    match horizons.iter().find(|&&h| h == 0) {
        Some(h) => Err(CoreError::setting(
            "horizons",
            format!("a horizon of {h} samples"),
        )),
        None => Ok(()),
    }
}

fn check_trials(trials: usize) -> Result<()> {
    if trials == 0 {
        return Err(CoreError::setting("trials", "at least one trial is needed"));
    }
    Ok(())
}

/// A network with hidden weights by Nguyen-Widrow (seeded) and output layer zero.
fn residual_network(topology: &Topology, seed: u64) -> Vec<f64> {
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
fn run_phases<M: StateModel>(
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
        let out = train::run_validated(&decayed, val, params, &Algorithm::Lm(*lm), stop, observe)?;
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
fn best_trial(trials: &[TrialReport]) -> usize {
    let score = |t: &TrialReport| t.val_mse.unwrap_or(t.mse);
    (0..trials.len())
        .min_by(|&a, &b| score(&trials[a]).total_cmp(&score(&trials[b])))
        .unwrap_or(0)
}

/// Trains a hybrid model on records that start at rest (one input in V, one rate output in
/// rad/s). `start` holds the physical parameters (the thesis's or a plant file's); the
/// free ones are fitted first when `greybox_first`.
pub fn train_hybrid(
    start: &GimbalParams,
    data: &[&Dataset],
    validation: &[&Dataset],
    s: &HybridSettings,
    observer: &mut dyn FnMut(&Progress) -> Control,
) -> Result<SsOutcome<Hybrid>> {
    check_gimbal_records(data, validation)?;
    check_trials(s.trials)?;
    let topology = Topology::new(
        s.features.len(),
        &s.hidden,
        1,
        &hidden_activations(&s.hidden),
    )?;
    let mut earlier = Vec::new();
    let physics = if s.greybox_first && !s.free.is_empty() {
        let fitted = fit::fit(
            start,
            data,
            &FitSettings {
                free: s.free.clone(),
                lm: s.lm,
                stop: s.stop,
                init: 0,
            },
        )?;
        earlier.push(Phase {
            label: "grey-box".into(),
            record: fitted.record,
        });
        fitted.params
    } else {
        *start
    };
    // Feature ranges and the torque unit from the physics model's own simulation.
    let mut ranges = vec![Vec::new(); s.features.len()];
    let mut torque_scale: f64 = 0.0;
    for ds in data {
        let u = &ds.inputs()[0].data;
        let states = Discrete::new(&physics, ds.fs()).simulate(rest_state(&physics), u);
        for (x, &un) in states.iter().zip(u) {
            for (r, f) in ranges.iter_mut().zip(&s.features) {
                r.push(f.value(x, un));
            }
            torque_scale = torque_scale.max((physics.torque_constant * x[0]).abs());
        }
    }
    let feature_scaling: Vec<MinMax> = ranges.iter().map(MinMax::fit).collect();
    let torque_scale = if torque_scale > 0.0 {
        torque_scale
    } else {
        1.0
    };
    let starts = (0..s.trials)
        .map(|trial| {
            let seed = s.seed.wrapping_add(trial as u64);
            let mut params = vec![0.0; s.free.len()];
            params.extend(residual_network(&topology, seed));
            let model = Hybrid::new(HybridSpec {
                physics,
                free: s.free.clone(),
                features: s.features.clone(),
                topology: topology.clone(),
                feature_scaling: feature_scaling.clone(),
                torque_scale,
                params,
            })?;
            Ok((seed, model))
        })
        .collect::<Result<Vec<_>>>()?;
    run_hybrid(starts, earlier, data, validation, s, observer)
}

/// Trains `model` further on `data`, physics and network together: a model trained on
/// small signals can so learn what large ones add (the stops) without a new start.
pub fn continue_hybrid(
    model: &Hybrid,
    data: &[&Dataset],
    validation: &[&Dataset],
    s: &HybridSettings,
    observer: &mut dyn FnMut(&Progress) -> Control,
) -> Result<SsOutcome<Hybrid>> {
    check_gimbal_records(data, validation)?;
    run_hybrid(
        vec![(s.seed, model.rebased()?)],
        Vec::new(),
        data,
        validation,
        s,
        observer,
    )
}

/// Trains each starting model on the whole records and keeps the best.
fn run_hybrid(
    starts: Vec<(u64, Hybrid)>,
    earlier: Vec<Phase>,
    data: &[&Dataset],
    validation: &[&Dataset],
    s: &HybridSettings,
    observer: &mut dyn FnMut(&Progress) -> Control,
) -> Result<SsOutcome<Hybrid>> {
    check_horizons(&s.horizons)?;
    let records: Vec<SimRecord> = data.iter().map(|d| SimRecord::of(d)).collect();
    let val_records: Vec<SimRecord> = validation.iter().map(|d| SimRecord::of(d)).collect();
    let schedule = Schedule {
        horizons: &s.horizons,
        label: "first {h} samples",
        skip: 0,
        lm: &s.lm,
        stop: &s.stop,
        weight_decay: s.weight_decay,
    };
    run_trials(starts, &schedule, &records, &val_records, earlier, observer)
}

/// A model whose parameters training replaces.
trait Trainable: StateModel + Sized {
    fn params(&self) -> &[f64];
    fn with_params(&self, params: Vec<f64>) -> Result<Self>;
}

impl Trainable for Hybrid {
    fn params(&self) -> &[f64] {
        Hybrid::params(self)
    }
    fn with_params(&self, params: Vec<f64>) -> Result<Self> {
        Hybrid::with_params(self, params)
    }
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
struct Schedule<'s> {
    horizons: &'s [usize],
    label: &'static str,
    skip: usize,
    lm: &'s LmSettings,
    stop: &'s StopRules,
    weight_decay: f64,
}

/// Trains each `(seed, starting model)` through the schedule and keeps the trial with the
/// lowest validation (else training) MSE.
fn run_trials<M: Trainable>(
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

fn hidden_activations(hidden: &[usize]) -> Vec<Activation> {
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
            let fitted = train::train(&checked, data, &mut |p| observer(p))?;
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
