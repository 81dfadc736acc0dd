//! The gimbal plant: physical parameters, the nonlinear digital twin and the thesis's
//! traditional linear model.

pub mod identify;
pub mod params;

pub use params::{GimbalParams, IN_LB};
