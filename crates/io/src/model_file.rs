//! Model files: versioned JSON holding a model, how it was trained and on what.
//!
//! Floats are written with serde_json's `float_roundtrip`, so a loaded model has the very
//! weights that were saved and predicts bit for bit the same.

use crate::{atomic_write, IoError};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use sysid_core::gimbal::greybox::FitSettings;
use sysid_core::gimbal::GimbalParams;
use sysid_core::gimbal::HybridSettings;
use sysid_core::narx::TrainSettings;
use sysid_core::optim::{EpochRecord, StopReason, TrialReport};
use sysid_core::ssm::NeuralSsSettings;
use sysid_core::Model;

/// The value of the `format` key, which tells a model file from any other JSON.
pub const FORMAT: &str = "gimbal-sysid-model";
/// Current layout version; readers accept this and older ones.
pub const FORMAT_VERSION: u32 = 1;

/// A training record's provenance: which file, which part, which content.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DataRef {
    /// The data file's path, as it was given.
    pub file: String,
    /// SHA-256 of the whole file's bytes, lower-case hex (see [`sha256_file`](crate::sha256_file)).
    pub sha256: String,
    /// The half-open sample range used, if not the whole file.
    pub range: Option<(usize, usize)>,
    /// Samples used.
    pub samples: usize,
    /// Sample rate in Hz.
    pub fs: f64,
}

/// How the model was trained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Training {
    /// Training settings shared by every trial.
    pub settings: TrainSettings,
    /// The data trained on.
    pub data: Vec<DataRef>,
    /// One report per trial, each from its own seed.
    pub trials: Vec<TrialReport>,
    /// Index of the trial whose weights the model holds.
    pub best: usize,
}

/// How a physics model was fitted (`gimbal-sysid physics fit`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhysicsFit {
    /// The parameters the fit started from.
    pub start: GimbalParams,
    /// The fit's settings.
    pub settings: FitSettings,
    /// The data fitted.
    pub data: Vec<DataRef>,
    /// Why the fit stopped.
    pub stop: StopReason,
    /// The record of each iteration.
    pub record: Vec<EpochRecord>,
}

/// Settings of a state model's training, by family.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "family", rename_all = "kebab-case")]
pub enum StateSettings {
    /// The hybrid model: the physics model with a network torque.
    Hybrid {
        /// The physical parameters given as the start (before the grey-box fit).
        start: GimbalParams,
        /// Training settings of the hybrid model.
        settings: HybridSettings,
    },
    /// A neural state-space model.
    NeuralSs(NeuralSsSettings),
}

/// How a hybrid or neural state-space model was trained (`train --structure hybrid|neural-ss`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateTraining {
    /// The family and its settings.
    pub settings: StateSettings,
    /// The data trained on.
    pub data: Vec<DataRef>,
    /// One report per trial.
    pub trials: Vec<TrialReport>,
    /// Index of the trial whose parameters the model holds.
    pub best: usize,
}

/// Everything a model file holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelFile {
    /// Always [`FORMAT`].
    pub format: String,
    /// The layout version, at most [`FORMAT_VERSION`] for a readable file.
    pub format_version: u32,
    /// Version of gimbal-sysid that wrote the file.
    pub program_version: String,
    /// The model itself.
    pub model: Model,
    /// Training record of a network (`train`); `None` for other models.
    pub training: Option<Training>,
    /// Fit record of a physics model, absent otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub physics_fit: Option<PhysicsFit>,
    /// Training record of a hybrid or neural state-space model, absent otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_training: Option<StateTraining>,
}

impl ModelFile {
    /// A file for `model` stamped with this program's version.
    pub fn new(model: impl Into<Model>, training: Option<Training>) -> Self {
        ModelFile {
            format: FORMAT.into(),
            format_version: FORMAT_VERSION,
            program_version: env!("CARGO_PKG_VERSION").into(),
            model: model.into(),
            training,
            physics_fit: None,
            state_training: None,
        }
    }

    /// Writes the file atomically (a failed save leaves any earlier file intact).
    pub fn save(&self, path: &Path) -> Result<(), IoError> {
        let json = serde_json::to_vec_pretty(self).map_err(|e| IoError::NotAModel {
            file: path.to_path_buf(),
            reason: format!("cannot encode: {e}"),
        })?;
        atomic_write(path, |w| w.write_all(&json))
    }

    /// Reads and checks a model file: its format tag, its version, then every size in it.
    pub fn load(path: &Path) -> Result<Self, IoError> {
        let text = std::fs::read_to_string(path).map_err(|source| IoError::Open {
            file: path.to_path_buf(),
            source,
        })?;
        let bad = |reason: String| IoError::NotAModel {
            file: PathBuf::from(path),
            reason,
        };
        let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
            bad(format!(
                "invalid JSON at line {}, column {}: {e}",
                e.line(),
                e.column()
            ))
        })?;
        if value.get("format").and_then(|f| f.as_str()) != Some(FORMAT) {
            return Err(bad(format!("the `format` key is not \"{FORMAT}\"")));
        }
        let version = value
            .get("format_version")
            .and_then(|v| v.as_u64())
            .ok_or_else(|| bad("no `format_version` number".into()))?;
        if version > u64::from(FORMAT_VERSION) {
            return Err(IoError::FutureModel {
                file: path.to_path_buf(),
                found: version,
                supported: FORMAT_VERSION,
            });
        }
        // Parsed from the text, not the `Value`, to keep float_roundtrip's exact digits.
        serde_json::from_str(&text).map_err(|e| bad(e.to_string()))
    }
}
