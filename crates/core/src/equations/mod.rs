//! Grey-box models written as equations: a continuous-time model
//! `dx/dt = f(x, u, T; p)`, `y = h(x; p)`, `x(0) = x0(p)`, its right-hand sides given as text
//! and parsed by `exmex`, which also differentiates them symbolically, so the sensitivities
//! training uses are exact.
//!
//! `T` is an optional network term: where the equations name it, a network of chosen states
//! and inputs adds its output (a torque, a force, a flow), anchored to zero at the start
//! state, held over each sample as the built-in hybrid's torque is. Without a network the
//! model is a grey-box model whose free parameters [`fit`] fits.
//!
//! Each sample is integrated exactly where the equations are affine in the states, inputs
//! and `T` (zero-order hold, as the built-in gimbal model: the gimbal template reproduces
//! it to rounding); otherwise by `substeps` classical Runge-Kutta steps, differentiated
//! exactly (the sensitivities are those of the integrator, not of the ODE).
//!
//! Free parameters bounded below by zero are trained as logarithms of their ratio to the
//! starting value, the others as offsets; a step that leaves a parameter's bounds is refused.

mod compile;
mod fit;
mod model;

pub use fit::{fit, CheckedEquations, EquationSettings};
pub use model::{Discretised, EquationModel, EquationModelSpec, NetworkPart};

use serde::{Deserialize, Serialize};

/// A model as its file writes it: quantities, parameters and equations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Equations {
    /// The file's format name, read and checked by the file reader; never stored in a model.
    #[serde(default, skip_serializing)]
    pub format: Option<String>,
    /// The file's layout version, read and checked by the file reader; never stored.
    #[serde(default, skip_serializing)]
    pub format_version: Option<u32>,
    /// What the model is, for tables and messages.
    pub name: String,
    /// A longer description (where the equations come from).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// Runge-Kutta steps per sample where the equations are not affine (1 to 1000).
    #[serde(default = "one")]
    pub substeps: usize,
    /// Inputs, in the data's input column order.
    #[serde(rename = "input")]
    pub inputs: Vec<Quantity>,
    /// Parameters: their values are the start of a fit (or the model, where none is free).
    #[serde(rename = "parameter", default)]
    pub parameters: Vec<Parameter>,
    /// States with their derivatives and start values.
    #[serde(rename = "state")]
    pub states: Vec<State>,
    /// Outputs, in the data's output column order.
    #[serde(rename = "output")]
    pub outputs: Vec<Output>,
    /// Where a network's output enters the equations, if one may.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub network: Option<NetworkTerm>,
}

fn one() -> usize {
    1
}

fn zero_text() -> String {
    "0".into()
}

fn unit_scale() -> f64 {
    1.0
}

/// A named quantity with its unit (an input).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Quantity {
    /// The name the equations use.
    pub name: String,
    /// Its unit, for tables (SI is assumed, nothing is converted).
    #[serde(default)]
    pub unit: String,
}

/// A parameter: its value, bounds and whether a fit moves it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Parameter {
    /// The name the equations use.
    pub name: String,
    /// Its unit, for tables.
    #[serde(default)]
    pub unit: String,
    /// Its value: the start of a fit.
    pub value: f64,
    /// Lower bound; a free parameter bounded by zero or more is fitted as a logarithm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min: Option<f64>,
    /// Upper bound.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<f64>,
    /// Whether a fit moves it.
    #[serde(default)]
    pub free: bool,
}

impl Parameter {
    /// Whether it is fitted as the logarithm of its ratio to the start (positive bounds).
    pub fn is_log(&self) -> bool {
        self.min.is_some_and(|m| m >= 0.0)
    }

    /// Whether `v` lies within the bounds.
    pub fn admits(&self, v: f64) -> bool {
        v.is_finite() && self.min.is_none_or(|m| v >= m) && self.max.is_none_or(|m| v <= m)
    }
}

/// A state: its derivative and its value at the start of a record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct State {
    /// The name the equations use.
    pub name: String,
    /// Its unit, for tables.
    #[serde(default)]
    pub unit: String,
    /// `dx/dt` in terms of states, inputs, parameters and the network term.
    pub derivative: String,
    /// The value at a record's first sample, in terms of parameters.
    #[serde(default = "zero_text")]
    pub start: String,
}

/// An output and its equation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Output {
    /// The output's name.
    pub name: String,
    /// Its unit, for tables.
    #[serde(default)]
    pub unit: String,
    /// The output in terms of states and parameters.
    pub equation: String,
}

/// The network term: its name in the equations, what it sees, and its unit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkTerm {
    /// The name the equations use for the network's output.
    pub name: String,
    /// Its unit, for tables.
    #[serde(default)]
    pub unit: String,
    /// The states and inputs the network sees, by name.
    pub features: Vec<String>,
    /// The term of one unit of network output: about the size the term may reach.
    #[serde(default = "unit_scale")]
    pub scale: f64,
}
