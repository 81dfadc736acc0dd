//! Numerical core of gimbal-sysid: excitation signals, data sets, neural model structures,
//! training (Levenberg-Marquardt and the thesis's other trainers) and evaluation.
//!
//! Conventions, stated once:
//! - **Units**: SI inside (V, A, rad, rad/s, s, Hz). Sample time `ts = 1 / fs`.
//! - **Lag ordering**: regressors list lags in increasing order, `u(n), u(n-1), ...` then
//!   `y(n-1), y(n-2), ...`; input lag 0 is allowed, output lags start at 1.
//! - **Scaling**: each input and output channel is mapped to [-1, 1] by min-max scaling fitted
//!   on the training data (MATLAB `mapminmax`); networks see and produce scaled values only.
//! - **Seeds**: every random draw comes from [`rng::seeded`], a ChaCha8 generator whose stream
//!   is fixed by the seed on every platform.
//! - **No I/O** and no printing here; the `sysid-io` crate and the CLI do that.

#![deny(missing_docs)]

pub mod adapt;
pub mod control;
pub mod dataset;
pub mod equations;
pub mod error;
pub mod expm;
pub mod freq;
pub mod gimbal;
pub mod kernels;
pub mod metrics;
pub mod model;
pub mod narx;
pub mod net;
pub mod optim;
pub mod prediction;
pub mod rng;
pub mod scaling;
pub mod signal;
pub mod ssm;
pub mod stability;
pub mod testsystem;
pub mod train;
pub mod validate;

pub use dataset::{Channel, DataRef, Dataset, Source};
pub use error::{CoreError, Result};
pub use freq::{empirical_tf, physics_response, FrequencyResponse};
pub use metrics::Metrics;
pub use model::Model;
pub use narx::{NeuralModel, Structure, StructureKind};
pub use net::{Activation, Topology};
pub use prediction::{Mode, Prediction};
