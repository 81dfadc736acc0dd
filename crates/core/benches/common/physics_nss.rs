//! A neural state-space model built from a linear start, shared by the MPC bench and its
//! tests: the thesis's physics model discretised at the loop's rate as the linear part (in
//! scaled units), a tanh residual network on the states and the input, and an output
//! network, both with seeded weights whose outputs are scaled by `residual`. A short
//! training on the twin's records gives no model good enough to close a loop on (its free
//! run drifts off the lightly damped pivot mode), so this stands for a trained one: it has
//! the size of one and every term a trained one has.

use sysid_core::gimbal::{GimbalParams, Hybrid};
use sysid_core::net::{Activation, Topology};
use sysid_core::rng::seeded;
use sysid_core::scaling::MinMax;
use sysid_core::ssm::{NeuralSs, NeuralSsSpec};

/// States of the physics model: current, angle, rate, gyro and its derivative.
const NX: usize = 5;
/// Hidden tanh units of the state network, and of the output network.
const HIDDEN: usize = 10;
const OUTPUT_HIDDEN: usize = 3;

/// The model at `fs`, its networks drawn from `seed`, their output weights times
/// `residual` (their output biases zero, so that a small residual keeps the rest near the
/// physics model's; the output network's hidden biases too).
pub fn physics_nss(fs: f64, residual: f64, seed: u64) -> NeuralSs {
    let physics = Hybrid::physics_only(GimbalParams::thesis_computed(), Vec::new())
        .unwrap()
        .discretised(fs)
        .unwrap()
        .model;
    // Volts and rad/s scaled to [-1, 1] over +-2 V and +-0.5 rad/s: `u = u_s / gain`, so
    // `B_s = B / gain`; `y_s = gain y`, so `C_s = gain C`.
    let (su, sy) = (
        MinMax {
            min: -2.0,
            max: 2.0,
        },
        MinMax {
            min: -0.5,
            max: 0.5,
        },
    );
    let topology = Topology::new(
        NX + 1,
        &[HIDDEN],
        NX,
        &[Activation::Tanh, Activation::Linear],
    )
    .unwrap();
    let output_topology = Topology::new(
        NX,
        &[OUTPUT_HIDDEN],
        1,
        &[Activation::Tanh, Activation::Linear],
    )
    .unwrap();
    let mut params: Vec<f64> = physics.phi.to_vec();
    params.extend((0..NX).map(|k| physics.gamma[2 * k] / su.gain()));
    // The bias torque's column of Gamma is the constant `b`.
    params.extend((0..NX).map(|k| physics.gamma[2 * k + 1]));
    params.extend((0..NX).map(|k| if k == 3 { sy.gain() } else { 0.0 }));
    // The encoder (one lag of the output and the input) is not used by the controller.
    params.extend([0.0; NX * 2 + NX]);
    for (topo, inputs, hidden, outputs, seed) in [
        (&topology, NX + 1, HIDDEN, NX, seed),
        (&output_topology, NX, OUTPUT_HIDDEN, 1, seed + 1),
    ] {
        let mut w = topo.init_params(&mut seeded(seed));
        let n = w.len();
        let last = &mut w[n - (hidden + 1) * outputs..];
        let (weights, biases) = last.split_at_mut(hidden * outputs);
        weights.iter_mut().for_each(|v| *v *= residual);
        biases.fill(0.0);
        if outputs == 1 {
            // No hidden biases either: the output network adds nothing at zero state, where
            // a constant would read as a gyro offset no state explains.
            w[inputs * hidden..(inputs + 1) * hidden].fill(0.0);
        }
        params.extend(w);
    }
    NeuralSs::new(NeuralSsSpec {
        n_states: NX,
        encoder_lags: 1,
        topology,
        output_topology: Some(output_topology),
        input_scaling: vec![su],
        output_scaling: vec![sy],
        params,
    })
    .unwrap()
}
