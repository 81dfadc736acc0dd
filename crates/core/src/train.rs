//! One door for every model family: [`Settings`] checked once into [`Checked`], then
//! [`fit`] with an [`Observer`] (progress and cancel), and one [`Outcome`]: the model and
//! one [`Provenance`] record (settings, data, every trial with a record per phase).
//!
//! ```
//! use sysid_core::narx::{StructureKind, TrainSettings};
//! use sysid_core::optim::Control;
//! use sysid_core::train::{fit, Settings};
//! use sysid_core::{testsystem, Dataset};
//!
//! // A held random input and the built-in test system's response to it.
//! let u: Vec<f64> = (0..2000).map(|n| ((n / 7) as f64 * 2.4).sin()).collect();
//! let y = testsystem::simulate(&u);
//! let data = Dataset::siso("demo", 1000.0, u, y)?;
//! let mut narx = TrainSettings::thesis(StructureKind::NarxSp, 3, vec![0, 1, 2], vec![1, 2]);
//! narx.stop.epochs = 20;
//! let checked = Settings::Narx(narx).check(data.n_inputs(), data.n_outputs())?;
//! let outcome = fit(&checked, &[&data], &[], &mut |_| Control::Continue)?;
//! let trial = &outcome.provenance.trials[outcome.provenance.best];
//! assert!(trial.mse < 1e-3);
//! println!("{} epochs, {}", trial.epochs(), trial.stop().describe());
//! # Ok::<(), sysid_core::CoreError>(())
//! ```

use crate::dataset::{DataRef, Dataset};
use crate::equations::{self, CheckedEquations, EquationSettings, Equations};
use crate::error::{CoreError, Result};
use crate::gimbal::greybox::{self, CheckedGreyBox, FitSettings};
use crate::gimbal::{fit_hybrid, CheckedHybrid, GimbalParams, Hybrid, HybridSettings, HybridStart};
use crate::kernels::{self, KernelVariant};
use crate::model::Model;
use crate::narx::{self, CheckedSettings, TrainSettings};
use crate::optim::{Observer, TrialReport};
use crate::ssm::{self, CheckedNeuralSs, NeuralSsSettings};
use serde::{Deserialize, Serialize};

/// How to train a model of any family, as the user gave it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "family", rename_all = "kebab-case")]
pub enum Settings {
    /// A NARX-family network (ff, ftdnn, narx, narx-sp), one-step or free-run.
    Narx(TrainSettings),
    /// The gimbal's physics model with its free parameters fitted (grey box).
    GreyBox {
        /// The physical parameters the fit starts from.
        start: GimbalParams,
        /// What to fit and when to stop.
        settings: FitSettings,
    },
    /// The hybrid physics + network model.
    Hybrid {
        /// The physical parameters given as the start (before the grey-box fit); when
        /// continuing a model, its physics.
        start: GimbalParams,
        /// The hybrid model continued, if training continues one.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        from: Option<Box<Hybrid>>,
        /// How to train it.
        settings: HybridSettings,
    },
    /// The neural state-space model.
    NeuralSs(NeuralSsSettings),
    /// A model from equations: its free parameters, and a network where it has a term.
    Equations {
        /// The equations, their parameter values the start.
        equations: Equations,
        /// How to fit them.
        settings: EquationSettings,
    },
}

impl Settings {
    /// Checks every setting once against the data's channel counts; errors name the field.
    pub fn check(&self, n_inputs: usize, n_outputs: usize) -> Result<Checked> {
        let gimbal = || {
            if (n_inputs, n_outputs) == (1, 1) {
                Ok(())
            } else {
                Err(CoreError::InvalidData(format!(
                    "the data have {n_inputs} input(s) and {n_outputs} output(s); the gimbal model has one input (V) and one output (rad/s)"
                )))
            }
        };
        let family = match self {
            Settings::Narx(s) => Family::Narx(s.check(n_inputs, n_outputs)?),
            Settings::GreyBox { start, settings } => {
                gimbal()?;
                Family::GreyBox(settings.check(start)?)
            }
            Settings::Hybrid {
                start,
                from,
                settings,
            } => {
                gimbal()?;
                let start = match from {
                    Some(model) => HybridStart::Model((**model).clone()),
                    None => HybridStart::Physics(*start),
                };
                Family::Hybrid(settings.check(start)?)
            }
            Settings::NeuralSs(s) => Family::NeuralSs(s.check(n_inputs, n_outputs)?),
            Settings::Equations {
                equations,
                settings,
            } => {
                let (ni, no) = (equations.inputs.len(), equations.outputs.len());
                if (n_inputs, n_outputs) != (ni, no) {
                    return Err(CoreError::InvalidData(format!(
                        "the data have {n_inputs} input(s) and {n_outputs} output(s); the equations `{}` have {ni} and {no}",
                        equations.name
                    )));
                }
                Family::Equations(settings.check(equations)?)
            }
        };
        // NARX settings resolve an automatic choice (the free-run start): keep what ran.
        let settings = match &family {
            Family::Narx(c) => Settings::Narx(c.settings().clone()),
            _ => self.clone(),
        };
        Ok(Checked { settings, family })
    }

    /// The unit of the training MSE the trials report: scaled outputs for the networks,
    /// (rad/s)^2 for the gimbal's physics and hybrid models, the outputs' own units squared
    /// for equations.
    pub fn mse_unit(&self) -> &'static str {
        match self {
            Settings::Narx(_) | Settings::NeuralSs(_) => "scaled",
            Settings::GreyBox { .. } | Settings::Hybrid { .. } => "(rad/s)^2",
            Settings::Equations { .. } => "output units^2",
        }
    }
}

/// Settings that passed [`Settings::check`]; [`fit`] takes only this.
#[derive(Debug, Clone, PartialEq)]
pub struct Checked {
    settings: Settings,
    family: Family,
}

#[derive(Debug, Clone, PartialEq)]
enum Family {
    Narx(CheckedSettings),
    GreyBox(CheckedGreyBox),
    Hybrid(CheckedHybrid),
    NeuralSs(CheckedNeuralSs),
    Equations(CheckedEquations),
}

impl Checked {
    /// The settings as checked (an automatic choice resolved to the one that runs).
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// The NARX family's checked form (structure and network), if these are NARX settings.
    pub fn narx(&self) -> Option<&CheckedSettings> {
        match &self.family {
            Family::Narx(c) => Some(c),
            _ => None,
        }
    }
}

/// How a model was made: its settings, its data and every trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// The settings as checked.
    pub settings: Settings,
    /// The training records.
    pub data: Vec<DataRef>,
    /// The validation records (early stopping), if any.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub validation: Vec<DataRef>,
    /// Every trial, each with a record per phase.
    pub trials: Vec<TrialReport>,
    /// Index of the trial whose parameters the model holds.
    pub best: usize,
    /// The arithmetic kernels that trained it ([`crate::kernels`]); absent in files
    /// written before they were recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kernels: Option<KernelVariant>,
}

impl Provenance {
    /// The kept trial.
    pub fn kept(&self) -> Option<&TrialReport> {
        self.trials.get(self.best)
    }
}

/// A trained model and how it was made.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// The model of the kept trial.
    pub model: Model,
    /// Its settings, data and trials.
    pub provenance: Provenance,
}

/// Trains a model of the checked settings' family on `data`, with early stopping on
/// `validation` (none for none). `observer` sees every epoch of every phase of every trial
/// and may cancel: training then stops at once and returns what it has.
pub fn fit(
    checked: &Checked,
    data: &[&Dataset],
    validation: &[&Dataset],
    observer: &mut Observer<'_>,
) -> Result<Outcome> {
    fn wrap<M>(
        t: crate::optim::Trained<M>,
        to: fn(M) -> Model,
    ) -> (Model, Vec<TrialReport>, usize) {
        (to(t.model), t.trials, t.best)
    }
    let (model, trials, best) = match &checked.family {
        Family::Narx(c) => wrap(narx::fit(c, data, validation, observer)?, Model::Neural),
        Family::GreyBox(c) => wrap(greybox::fit(c, data, validation, observer)?, Model::Physics),
        Family::Hybrid(c) => wrap(fit_hybrid(c, data, validation, observer)?, Model::Hybrid),
        Family::NeuralSs(c) => wrap(ssm::fit(c, data, validation, observer)?, Model::NeuralSs),
        Family::Equations(c) => wrap(
            equations::fit(c, data, validation, observer)?,
            Model::Equations,
        ),
    };
    let refs = |sets: &[&Dataset]| sets.iter().map(|d| DataRef::of(d)).collect();
    Ok(Outcome {
        model,
        provenance: Provenance {
            settings: checked.settings.clone(),
            data: refs(data),
            validation: refs(validation),
            trials,
            best,
            kernels: Some(kernels::variant()),
        },
    })
}
