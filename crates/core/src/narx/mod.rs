//! The NARX family of the thesis: the structures (FF, FTDNN, NARX, NARX-SP), the trained
//! network model, its one-step (series-parallel) and free-run (RTRL) least-squares problems,
//! and its training.

mod free_run;
mod model;
pub(crate) mod one_step;
pub mod structure;
mod train;

pub use free_run::FreeRun;
pub use model::{NeuralModel, NeuralModelSpec};
pub use one_step::SeriesParallel;
pub use structure::{parse_lags, Structure, StructureKind};
pub use train::*;

/// Scaled channels of one record: `(inputs, outputs)`, each a list of channels.
pub type ScaledRecord = (Vec<Vec<f64>>, Vec<Vec<f64>>);
