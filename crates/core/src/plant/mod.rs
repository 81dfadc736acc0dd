//! The gimbal plant: physical parameters, the nonlinear digital twin and the thesis's
//! traditional linear model.

pub mod fit;
pub mod identify;
pub mod linear;
pub mod params;

pub use linear::PhysicsModel;
pub use params::{GimbalParams, IN_LB};
