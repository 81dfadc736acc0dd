//! Training the hybrid model: the grey-box fit first, then the network torque with the free
//! physical parameters, on the free-run simulation error of records that start at rest.

use super::greybox::{self as fit, FitParam, FitSettings};
use super::hybrid::{Feature, Hybrid, HybridSpec};
use super::linear::{rest_state, Discrete};
use super::GimbalParams;
use crate::dataset::Dataset;
use crate::error::Result;
use crate::net::Topology;
use crate::optim::{Control, LmSettings, Phase, Progress, StopRules};
use crate::scaling::MinMax;
use crate::ssm::train::{
    check_horizons, check_records, check_trials, default_lm, default_stop, hidden_activations,
    residual_network, run_trials, Schedule, SsOutcome, Trainable,
};
use crate::ssm::SimRecord;
use serde::{Deserialize, Serialize};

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

impl Trainable for Hybrid {
    fn params(&self) -> &[f64] {
        Hybrid::params(self)
    }
    fn with_params(&self, params: Vec<f64>) -> Result<Self> {
        Hybrid::with_params(self, params)
    }
}
