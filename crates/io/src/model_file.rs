//! Model files: versioned JSON holding a model and one provenance record (how it was
//! trained, on what, every trial).
//!
//! Floats are written with serde_json's `float_roundtrip`, so a loaded model has the very
//! weights that were saved and predicts bit for bit the same. Files of format version 1
//! (three optional records, one per kind of training) are read and converted.

use crate::{atomic_write, IoError};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use sysid_core::gimbal::greybox::FitSettings;
use sysid_core::gimbal::{GimbalParams, HybridSettings};
use sysid_core::narx::TrainSettings;
use sysid_core::optim::{EpochRecord, Phase, StopReason, TrialReport};
use sysid_core::ssm::NeuralSsSettings;
use sysid_core::train::{Provenance, Settings};
use sysid_core::{DataRef, Model};

/// The value of the `format` key, which tells a model file from any other JSON.
pub const FORMAT: &str = "gimbal-sysid-model";
/// Current layout version; readers accept this and older ones.
pub const FORMAT_VERSION: u32 = 2;

/// Everything a model file holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelFile {
    /// Always [`FORMAT`].
    pub format: String,
    /// The layout version the file was written in (see [`FORMAT_VERSION`]).
    pub format_version: u32,
    /// Version of gimbal-sysid that wrote the file.
    pub program_version: String,
    /// The model itself.
    pub model: Model,
    /// How the model was made; absent for a model that was not trained (a parameter set).
    pub provenance: Option<Provenance>,
}

/// The layout of format version 1: a record per kind of training.
#[derive(Deserialize)]
struct ModelFileV1 {
    program_version: String,
    model: Model,
    training: Option<TrainingV1>,
    #[serde(default)]
    physics_fit: Option<PhysicsFitV1>,
    #[serde(default)]
    state_training: Option<StateTrainingV1>,
}

#[derive(Deserialize)]
struct TrainingV1 {
    settings: TrainSettings,
    data: Vec<DataRef>,
    trials: Vec<TrialReport>,
    best: usize,
}

#[derive(Deserialize)]
struct PhysicsFitV1 {
    start: GimbalParams,
    settings: FitSettings,
    data: Vec<DataRef>,
    stop: StopReason,
    record: Vec<EpochRecord>,
}

#[derive(Deserialize)]
#[serde(tag = "family", rename_all = "kebab-case")]
enum StateSettingsV1 {
    Hybrid {
        start: GimbalParams,
        settings: HybridSettings,
    },
    NeuralSs(NeuralSsSettings),
}

#[derive(Deserialize)]
struct StateTrainingV1 {
    settings: StateSettingsV1,
    data: Vec<DataRef>,
    trials: Vec<TrialReport>,
    best: usize,
}

impl ModelFileV1 {
    /// The same file in the current layout: its one training record as the provenance.
    fn upgrade(self) -> ModelFile {
        let provenance = |settings, data, trials, best| Provenance {
            settings,
            data,
            validation: Vec::new(),
            trials,
            best,
            kernels: None,
        };
        let provenance = if let Some(t) = self.training {
            Some(provenance(
                Settings::Narx(t.settings),
                t.data,
                t.trials,
                t.best,
            ))
        } else if let Some(f) = self.physics_fit {
            // A fit was one run of LM: one trial of one phase, its MSE the last epoch's.
            let last = f.record.last().copied();
            let trial = TrialReport {
                seed: 0,
                mse: last.map_or(f64::INFINITY, |e| e.mse),
                val_mse: None,
                wall_time_s: last.map_or(0.0, |e| e.time_s),
                effective_params: None,
                phases: vec![Phase {
                    label: "grey-box".into(),
                    stop: f.stop,
                    time_s: last.map_or(0.0, |e| e.time_s),
                    record: f.record,
                }],
            };
            let settings = Settings::GreyBox {
                start: f.start,
                settings: f.settings,
            };
            Some(provenance(settings, f.data, vec![trial], 0))
        } else {
            self.state_training.map(|t| {
                let settings = match t.settings {
                    StateSettingsV1::Hybrid { start, settings } => Settings::Hybrid {
                        start,
                        from: None,
                        settings,
                    },
                    StateSettingsV1::NeuralSs(s) => Settings::NeuralSs(s),
                };
                provenance(settings, t.data, t.trials, t.best)
            })
        };
        ModelFile {
            format: FORMAT.into(),
            format_version: 1,
            program_version: self.program_version,
            model: self.model,
            provenance,
        }
    }
}

impl ModelFile {
    /// A file for `model` stamped with this program's version.
    pub fn new(model: impl Into<Model>, provenance: Option<Provenance>) -> Self {
        ModelFile {
            format: FORMAT.into(),
            format_version: FORMAT_VERSION,
            program_version: env!("CARGO_PKG_VERSION").into(),
            model: model.into(),
            provenance,
        }
    }

    /// Writes the file atomically (a failed save leaves any earlier file intact), as
    /// [`ModelFile::to_json`] gives it.
    pub fn save(&self, path: &Path) -> Result<(), IoError> {
        let json = self.to_json().map_err(|e| IoError::NotAModel {
            file: path.to_path_buf(),
            reason: format!("cannot encode: {e}"),
        })?;
        atomic_write(path, |w| w.write_all(json.as_bytes()))
    }

    /// The file as JSON, in the current layout whatever layout it was read from, so it is
    /// stamped [`FORMAT_VERSION`] (a file read from version 1 is saved as version 2).
    pub fn to_json(&self) -> serde_json::Result<String> {
        /// The fields of a [`ModelFile`], borrowed, with the version of the layout written.
        #[derive(Serialize)]
        struct Current<'a> {
            format: &'a str,
            format_version: u32,
            program_version: &'a str,
            model: &'a Model,
            provenance: &'a Option<Provenance>,
        }
        serde_json::to_string_pretty(&Current {
            format: &self.format,
            format_version: FORMAT_VERSION,
            program_version: &self.program_version,
            model: &self.model,
            provenance: &self.provenance,
        })
    }

    /// Reads and checks a model file: its format tag, its version, then every size in it.
    pub fn load(path: &Path) -> Result<Self, IoError> {
        let text = std::fs::read_to_string(path).map_err(|source| IoError::Open {
            file: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Reads and checks the text of a model file as [`ModelFile::load`] does; `path` names
    /// it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, IoError> {
        let bad = |reason: String| IoError::NotAModel {
            file: PathBuf::from(path),
            reason,
        };
        let value: serde_json::Value = serde_json::from_str(text).map_err(|e| {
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
        if version == 1 {
            let v1: ModelFileV1 = serde_json::from_str(text).map_err(|e| bad(e.to_string()))?;
            return Ok(v1.upgrade());
        }
        serde_json::from_str(text).map_err(|e| bad(e.to_string()))
    }
}
