//! Training the hybrid model: the grey-box fit first, then the network torque with the free
//! physical parameters, on the free-run simulation error of records that start at rest.

use super::fit_param::FitParam;
use super::greybox::{self, FitSettings};
use super::hybrid::{Feature, Hybrid, HybridSpec};
use super::linear::{rest_state, Discrete};
use super::GimbalParams;
use crate::dataset::{check_records, Dataset};
use crate::error::Result;
use crate::net::Topology;
use crate::optim::{check_trials, Algorithm, LmSettings, Observer, StopRules, Trained};
use crate::scaling::MinMax;
use crate::ssm::train::{
    check_decay, check_horizons, default_lm, default_stop, fit_state, hidden_activations,
    residual_network, Schedule, Trainable,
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
    /// Levenberg-Marquardt settings, for the grey-box fit and the network training alike.
    pub lm: LmSettings,
    /// When to stop each phase; the goal is an MSE in (rad/s)^2.
    pub stop: StopRules,
    /// `SSE + lambda |p|^2`: a prior towards the starting physics and a zero network.
    pub weight_decay: f64,
    /// Lengths (samples) of the records' first parts trained in turn, from rest, before
    /// the whole records: a growing horizon.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub horizons: Vec<usize>,
    /// Number of trials, each from its own network initialisation (1 to 10000); the best is kept.
    pub trials: usize,
    /// Seed of the first trial's network initialisation; trial `i` uses `seed + i`.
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

/// Where a hybrid's training starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HybridStart {
    /// Physical parameters (the thesis's, a plant file's or a fit's), the free ones fitted
    /// first by the grey-box fit when the settings ask; the network starts at zero output.
    Physics(GimbalParams),
    /// A trained hybrid, trained further (physics and network together, its structure
    /// kept): a model trained on small signals can so learn what large ones add.
    Model(Hybrid),
}

impl HybridSettings {
    /// Checks the settings once for training from `start`; errors name the field. From a
    /// model, the model's own structure (features, network, free parameters) is kept.
    pub fn check(&self, start: HybridStart) -> Result<CheckedHybrid> {
        check_trials(self.trials)?;
        self.stop.check()?;
        check_horizons(&self.horizons)?;
        check_decay(self.weight_decay)?;
        Algorithm::Lm(self.lm).check()?;
        let start = match start {
            HybridStart::Model(model) => CheckedStart::Model(model.rebased()?),
            HybridStart::Physics(physics) => {
                physics.validate()?;
                let topology = Topology::new(
                    self.features.len(),
                    &self.hidden,
                    1,
                    &hidden_activations(&self.hidden),
                )?;
                // The structure's own checks (features, free parameters), on a stand-in.
                Hybrid::new(HybridSpec {
                    physics,
                    free: self.free.clone(),
                    features: self.features.clone(),
                    feature_scaling: vec![MinMax::fit(&[-1.0, 1.0]); self.features.len()],
                    torque_scale: 1.0,
                    params: vec![0.0; self.free.len() + topology.n_params()],
                    topology: Some(topology.clone()),
                })?;
                CheckedStart::Physics { physics, topology }
            }
        };
        Ok(CheckedHybrid {
            settings: self.clone(),
            start,
        })
    }
}

/// Settings that passed [`HybridSettings::check`], with their start.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedHybrid {
    settings: HybridSettings,
    start: CheckedStart,
}

#[derive(Debug, Clone, PartialEq)]
enum CheckedStart {
    Physics {
        physics: GimbalParams,
        topology: Topology,
    },
    /// Rebased: its physics is the base, its log ratios zero.
    Model(Hybrid),
}

impl CheckedHybrid {
    /// The settings as given.
    pub fn settings(&self) -> &HybridSettings {
        &self.settings
    }
}

/// Trains a hybrid model on records that start at rest (one input in V, one rate output in
/// rad/s): from physics, the grey-box fit of the free parameters first (when
/// `greybox_first`), then the network with them; from a model, both together. Early
/// stopping on `validation` (none for none). MSE in (rad/s)^2.
pub fn fit(
    checked: &CheckedHybrid,
    data: &[&Dataset],
    validation: &[&Dataset],
    observer: &mut Observer<'_>,
) -> Result<Trained<Hybrid>> {
    check_records(data, validation, 1, 1)?;
    let s = &checked.settings;
    let (template, starts, before) = match &checked.start {
        CheckedStart::Model(model) => (
            model.clone(),
            vec![(s.seed, model.params().to_vec())],
            Vec::new(),
        ),
        CheckedStart::Physics { physics, topology } => {
            let (physics, before) = if s.greybox_first && !s.free.is_empty() {
                let greybox = FitSettings {
                    free: s.free.clone(),
                    lm: s.lm,
                    stop: s.stop,
                    init: 0,
                }
                .check(physics)?;
                let mut fitted = greybox::fit(&greybox, data, &[], observer)?;
                let phases = fitted.trials.swap_remove(fitted.best).phases;
                (*fitted.model.params(), phases)
            } else {
                (*physics, Vec::new())
            };
            let template = from_physics(physics, topology, s, data)?;
            let starts = (0..s.trials as u64)
                .map(|trial| {
                    let seed = s.seed.wrapping_add(trial);
                    let mut params = vec![0.0; s.free.len()];
                    params.extend(residual_network(topology, seed));
                    (seed, params)
                })
                .collect();
            (template, starts, before)
        }
    };
    let records: Vec<SimRecord> = data.iter().map(|d| SimRecord::of(d)).collect();
    let val_records: Vec<SimRecord> = validation.iter().map(|d| SimRecord::of(d)).collect();
    let schedule = Schedule {
        horizons: &s.horizons,
        label: "first {h} samples",
        whole: "whole records",
        skip: 0,
        lm: &s.lm,
        stop: &s.stop,
        weight_decay: s.weight_decay,
    };
    fit_state(
        &template,
        starts,
        &schedule,
        (&records, &val_records),
        before,
        observer,
    )
}

/// The hybrid of `physics` and a network of `topology` (its weights zero), with the feature
/// ranges and the torque unit from the physics model's own simulation of `data`.
fn from_physics(
    physics: GimbalParams,
    topology: &Topology,
    s: &HybridSettings,
    data: &[&Dataset],
) -> Result<Hybrid> {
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
    Hybrid::new(HybridSpec {
        physics,
        free: s.free.clone(),
        features: s.features.clone(),
        topology: Some(topology.clone()),
        feature_scaling: ranges.iter().map(MinMax::fit).collect(),
        torque_scale: if torque_scale > 0.0 {
            torque_scale
        } else {
            1.0
        },
        params: vec![0.0; s.free.len() + topology.n_params()],
    })
}

impl Trainable for Hybrid {
    fn with_params(&self, params: Vec<f64>) -> Result<Self> {
        Hybrid::with_params(self, params)
    }
}
