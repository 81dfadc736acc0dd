//! The gimbal plant: physical parameters, the nonlinear digital twin and the thesis's
//! data sets measured on it.

pub mod datasets;
pub mod fit;
pub mod identify;
pub mod linear;
pub mod params;
pub mod sim;
pub mod twin;

pub use linear::PhysicsModel;
pub use params::{GimbalParams, IN_LB};
pub use sim::{simulate, torque_angle_test, State, Twin, TwinRun};
pub use twin::{Adc, Cable, Dahl, Sensor, Stops, StructuralMode, Supply, TwinParams};
