//! A small built-in nonlinear system with a known answer, for the demo and the tests:
//!
//! `y(n) = 0.5 y(n-1) - 0.2 y(n-2) + tanh(u(n-1)) + 0.1 u(n-2)^2`, from rest.
//!
//! Stable (poles of the linear part have modulus sqrt(0.2)), with a saturating and an even
//! nonlinearity, so a linear model cannot fit it and a 2+2-delay NARX can.

use crate::rng::{gaussian, seeded};

/// The noise-free response to `u`, starting at rest.
pub fn simulate(u: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; u.len()];
    for n in 2..u.len() {
        y[n] = 0.5 * y[n - 1] - 0.2 * y[n - 2] + u[n - 1].tanh() + 0.1 * u[n - 2] * u[n - 2];
    }
    y
}

/// `y` plus white Gaussian measurement noise of standard deviation `std`, drawn from `seed`.
pub fn add_noise(y: &[f64], std: f64, seed: u64) -> Vec<f64> {
    let mut rng = seeded(seed);
    y.iter().map(|v| v + std * gaussian(&mut rng)).collect()
}
