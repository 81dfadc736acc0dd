//! Any trained model ([`Model`]): every family answers the same questions
//! ([`Model::predict`], [`Model::evaluate`]), so the CLI and studies treat them alike.

use crate::dataset::Dataset;
use crate::equations::EquationModel;
use crate::error::Result;
use crate::gimbal::{Hybrid, PhysicsModel};
use crate::metrics::Metrics;
use crate::narx::NeuralModel;
use crate::prediction::{Mode, Prediction};
use crate::ssm::NeuralSs;
use serde::{Deserialize, Serialize};

/// Any model the program can train, store and evaluate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "family", rename_all = "kebab-case")]
pub enum Model {
    /// A NARX-family network (ff, ftdnn, narx, narx-sp).
    Neural(NeuralModel),
    /// The gimbal's traditional (physics) model.
    Physics(PhysicsModel),
    /// The physics model with a network torque in its torque balance.
    Hybrid(Hybrid),
    /// A neural state-space model with an encoder of its initial state.
    NeuralSs(NeuralSs),
    /// A model from equations, optionally with a network term.
    Equations(EquationModel),
}

impl Model {
    /// Runs the model over `ds`; see [`NeuralModel::predict`]. Physics and hybrid models are
    /// output-error models: their prediction at every horizon is their simulation from rest.
    pub fn predict(&self, ds: &Dataset, mode: Mode, init: usize) -> Result<Prediction> {
        match self {
            Model::Neural(m) => m.predict(ds, mode, init),
            Model::Physics(m) => m.predict(ds, init),
            Model::Hybrid(m) => m.predict(ds, init),
            Model::NeuralSs(m) => m.predict(ds, mode, init),
            Model::Equations(m) => m.predict(ds, init),
        }
    }

    /// Metrics per output channel over the scored samples.
    pub fn evaluate(&self, ds: &Dataset, mode: Mode, init: usize) -> Result<Vec<Metrics>> {
        Ok(self.predict(ds, mode, init)?.metrics(ds))
    }

    /// Samples at the start of a record that set the model's state and are not predicted:
    /// `max(init, longest lag)` for a network, `max(init, encoder lags)` for a neural
    /// state-space model, `init` for the models that start from rest.
    pub fn state_samples(&self, init: usize) -> usize {
        match self {
            Model::Neural(m) => init.max(m.structure().max_lag()),
            Model::NeuralSs(m) => init.max(m.history_len()),
            Model::Physics(_) | Model::Hybrid(_) | Model::Equations(_) => init,
        }
    }

    /// `ds` as the model starts on a record at rest: the outputs of its state samples
    /// (`state_samples(init)`, at least one) replaced by their mean, so that a free run does
    /// not start from noisy samples, which a lightly damped model rings with.
    pub fn at_rest(&self, ds: &Dataset, init: usize) -> Dataset {
        ds.rest_start(self.state_samples(init))
    }

    /// The spectral radius of the model's linearised recursion along its free run over `ds`
    /// (as [`Model::predict`] starts it), at every `stride`-th sample: `(sample, radius)`;
    /// `None` for a network without output feedback, which has no recursion. See
    /// [`crate::stability`].
    pub(crate) fn recursion_moduli(
        &self,
        ds: &Dataset,
        init: usize,
        stride: usize,
    ) -> Result<Option<Vec<(usize, f64)>>> {
        Ok(Some(match self {
            Model::Neural(m) => return m.recursion_moduli(ds, init, stride),
            Model::Physics(m) => {
                Hybrid::physics_only(*m.params(), Vec::new())?.recursion_moduli(ds, stride)
            }
            Model::Hybrid(m) => m.recursion_moduli(ds, stride),
            Model::NeuralSs(m) => m.recursion_moduli(ds, init, stride),
            Model::Equations(m) => m.recursion_moduli(ds, stride),
        }))
    }

    /// Whether the model starts from its own start state and simulates at every horizon (an
    /// output-error model: the physics, hybrid and equation models).
    pub fn starts_at_rest(&self) -> bool {
        matches!(
            self,
            Model::Physics(_) | Model::Hybrid(_) | Model::Equations(_)
        )
    }

    /// The mode the model is meant to run in: narx, physics and state models simulate, the
    /// other networks predict one step ahead.
    pub fn default_mode(&self) -> Mode {
        match self {
            Model::Neural(m) => m.default_mode(),
            Model::Physics(_) | Model::Hybrid(_) | Model::NeuralSs(_) | Model::Equations(_) => {
                Mode::FreeRun
            }
        }
    }
}

impl From<NeuralModel> for Model {
    fn from(m: NeuralModel) -> Self {
        Model::Neural(m)
    }
}
