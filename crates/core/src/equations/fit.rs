//! Fitting a model from equations: its free parameters by the grey-box fit, then, where the
//! equations have a network term and the settings a network, the network with them, on the
//! free-run simulation error (the same problem and trial runner as every state model).

use super::model::{EquationModel, NetworkPart};
use super::Equations;
use crate::dataset::{check_records, Dataset};
use crate::error::{CoreError, Result};
use crate::net::Topology;
use crate::optim::{check_trials, Algorithm, LmSettings, Observer, StopRules, Trained};
use crate::scaling::MinMax;
use crate::ssm::train::{
    check_decay, check_horizons, default_lm, default_stop, fit_state, hidden_activations,
    residual_network, Schedule, Trainable,
};
use crate::ssm::{run, SimRecord, StateModel};
use serde::{Deserialize, Serialize};

/// How to fit a model from equations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EquationSettings {
    /// Hidden layer sizes of the network of the equations' network term (tanh, linear
    /// output); empty for the equations alone.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub hidden: Vec<usize>,
    /// With a network: fit the free parameters alone first, then add the network.
    pub greybox_first: bool,
    /// Levenberg-Marquardt settings, for every phase.
    pub lm: LmSettings,
    /// When to stop each phase; the goal is an MSE in the outputs' units squared.
    pub stop: StopRules,
    /// `SSE + lambda |p|^2`: a prior towards the starting parameters and a zero network.
    pub weight_decay: f64,
    /// Lengths (samples) of the records' first parts trained in turn before the whole
    /// records: a growing horizon.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub horizons: Vec<usize>,
    /// Number of trials, each from its own network initialisation (1 to 10000).
    pub trials: usize,
    /// Seed of the first trial's network initialisation; trial `i` uses `seed + i`.
    pub seed: u64,
    /// Samples at the start of each record that are simulated but not scored.
    pub init: usize,
}

impl Default for EquationSettings {
    fn default() -> Self {
        EquationSettings {
            hidden: Vec::new(),
            greybox_first: true,
            lm: default_lm(),
            stop: default_stop(),
            weight_decay: 0.0,
            horizons: Vec::new(),
            trials: 1,
            seed: 1,
            init: 0,
        }
    }
}

/// Settings that passed [`EquationSettings::check`], with the model they start from.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedEquations {
    settings: EquationSettings,
    start: EquationModel,
    topology: Option<Topology>,
}

impl CheckedEquations {
    /// The settings as given.
    pub fn settings(&self) -> &EquationSettings {
        &self.settings
    }

    /// The equations alone at their starting values.
    pub fn start(&self) -> &EquationModel {
        &self.start
    }
}

impl EquationSettings {
    /// Parses and checks the equations and the settings once; errors name the field.
    pub fn check(&self, equations: &Equations) -> Result<CheckedEquations> {
        check_trials(self.trials)?;
        self.stop.check()?;
        check_horizons(&self.horizons)?;
        check_decay(self.weight_decay)?;
        Algorithm::Lm(self.lm).check()?;
        let start = EquationModel::physics_only(equations.clone())?;
        let topology = match (&equations.network, self.hidden.is_empty()) {
            (_, true) => None,
            (None, false) => {
                return Err(CoreError::setting(
                    "hidden",
                    format!(
                        "the equations `{}` have no network term (a `[network]` section) for a network to enter",
                        equations.name
                    ),
                ))
            }
            (Some(term), false) => Some(Topology::new(
                term.features.len(),
                &self.hidden,
                1,
                &hidden_activations(&self.hidden),
            )?),
        };
        if topology.is_none() && start.n_free() == 0 {
            return Err(CoreError::setting(
                "free",
                "nothing to fit: mark a parameter `free = true`, or add a network",
            ));
        }
        Ok(CheckedEquations {
            settings: self.clone(),
            start,
            topology,
        })
    }
}

/// Fits the model to `data` (the equations' inputs and outputs, in their order), with early
/// stopping on `validation` (none for none): the free parameters first (alone, or before the
/// network when `greybox_first`), then the network with them.
pub fn fit(
    checked: &CheckedEquations,
    data: &[&Dataset],
    validation: &[&Dataset],
    observer: &mut Observer<'_>,
) -> Result<Trained<EquationModel>> {
    let s = &checked.settings;
    let start = &checked.start;
    check_records(data, validation, start.n_inputs(), start.n_outputs())?;
    if let Some(ds) = data.iter().find(|d| d.len() <= s.init + start.n_params()) {
        return Err(CoreError::InvalidData(format!(
            "`{}` has {} samples: too few for the initialisation window of {} samples and {} parameters",
            ds.origin(),
            ds.len(),
            s.init,
            start.n_params()
        )));
    }
    let records: Vec<SimRecord> = data.iter().map(|d| SimRecord::of(d)).collect();
    let val_records: Vec<SimRecord> = validation.iter().map(|d| SimRecord::of(d)).collect();
    let schedule = |horizons, whole| Schedule {
        horizons,
        label: "first {h} samples",
        whole,
        skip: s.init,
        lm: &s.lm,
        stop: &s.stop,
        weight_decay: s.weight_decay,
    };
    let Some(topology) = &checked.topology else {
        let zero = vec![(0, vec![0.0; start.n_free()])];
        return fit_state(
            start,
            zero,
            &schedule(&s.horizons, "grey-box"),
            (&records, &val_records),
            Vec::new(),
            observer,
        );
    };
    let (physics, before) = if s.greybox_first && start.n_free() > 0 {
        let zero = vec![(0, vec![0.0; start.n_free()])];
        let mut fitted = fit_state(
            start,
            zero,
            &schedule(&[], "grey-box"),
            (&records, &[]),
            Vec::new(),
            observer,
        )?;
        let phases = fitted.trials.swap_remove(fitted.best).phases;
        (fitted.model.rebased()?, phases)
    } else {
        (start.clone(), Vec::new())
    };
    let network = NetworkPart {
        topology: topology.clone(),
        feature_scaling: feature_ranges(&physics, &records),
        anchor: anchor(&physics),
    };
    let n_free = physics.n_free();
    let template = physics.with_network(Some(network), vec![0.0; n_free + topology.n_params()])?;
    let starts = (0..s.trials as u64)
        .map(|trial| {
            let seed = s.seed.wrapping_add(trial);
            let mut params = vec![0.0; n_free];
            params.extend(residual_network(topology, seed));
            (seed, params)
        })
        .collect();
    fit_state(
        &template,
        starts,
        &schedule(&s.horizons, "whole records"),
        (&records, &val_records),
        before,
        observer,
    )
}

/// The features at the start state with zero inputs, where the network term is zero.
fn anchor(physics: &EquationModel) -> Vec<f64> {
    let x0 = physics.base_start();
    let u = vec![0.0; physics.n_inputs()];
    let mut z = vec![
        0.0;
        physics
            .spec()
            .equations
            .network
            .as_ref()
            .map_or(0, |t| t.features.len())
    ];
    physics.feature_values(&x0, &u, &mut z);
    z
}

/// Min-max ranges of the features along the equations' own simulation of the records (up
/// to a divergence), the anchor included.
fn feature_ranges(physics: &EquationModel, records: &[SimRecord]) -> Vec<MinMax> {
    let mut seen: Vec<Vec<f64>> = anchor(physics).into_iter().map(|v| vec![v]).collect();
    let mut z = vec![0.0; seen.len()];
    let mut u = vec![0.0; physics.n_inputs()];
    for r in records {
        // A divergence ends the record's contribution: what came before it counts.
        let _ = run(physics, physics.params(), r, 0, r.u[0].len(), |n, x, _| {
            for (uk, ch) in u.iter_mut().zip(&r.u) {
                *uk = ch[n];
            }
            physics.feature_values(x, &u, &mut z);
            if z.iter().all(|v| v.is_finite()) {
                for (s, v) in seen.iter_mut().zip(&z) {
                    s.push(*v);
                }
            }
        });
    }
    seen.iter().map(MinMax::fit).collect()
}

impl Trainable for EquationModel {
    fn with_params(&self, params: Vec<f64>) -> Result<Self> {
        EquationModel::with_params(self, params)
    }
}
