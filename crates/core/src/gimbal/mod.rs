//! The gimbal: its physical parameters, the nonlinear digital twin and the thesis's data
//! sets measured on it, the traditional linear model with its classical identification and
//! grey-box fit, and the hybrid physics + network model.

pub mod base_motion;
pub mod datasets;
mod fit_param;
pub mod greybox;
pub mod hybrid;
mod hybrid_fit;
pub mod identify;
pub mod linear;
pub mod params;
pub mod sim;
pub mod twin;

pub use fit_param::FitParam;
pub use greybox::{CheckedGreyBox, FitSettings};
pub use hybrid::{Discretised, Feature, Hybrid, HybridSpec};
pub use hybrid_fit::{fit as fit_hybrid, CheckedHybrid, HybridSettings, HybridStart};
pub use linear::PhysicsModel;
pub use params::{GimbalParams, IN_LB};
pub use sim::{
    simulate, simulate_changing, simulate_moving, torque_angle_test, Player, Reading, State,
    TorqueReadings, TorqueTest, Twin, TwinRun,
};
pub use twin::{Adc, Cable, Dahl, Sensor, Stops, StructuralMode, Supply, TwinParams};
