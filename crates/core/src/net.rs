//! Multilayer perceptrons: layers of any size, an activation per layer, biases.
//!
//! Parameters live in one flat vector (the optimisers' view): layer by layer, the weight
//! matrix row by row (`W[j][i]` connects input `i` to neuron `j`), then the layer's biases.
//! This is the numerical core that training calls millions of times, so it is hand-written
//! over slices with caller-provided workspaces rather than built on a general matrix type.

use crate::error::{CoreError, Result};
use crate::rng::Rng;
use rand::RngExt;
use serde::{Deserialize, Serialize};
use std::str::FromStr;

mod fastmath;

/// Transfer function of a layer (MATLAB names: `purelin`, `logsig`, `tansig`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Activation {
    /// Identity, `f(x) = x` (MATLAB `purelin`).
    Linear,
    /// Logistic sigmoid, `f(x) = 1 / (1 + e^-x)` in (0, 1) (MATLAB `logsig`).
    Logsig,
    /// Hyperbolic tangent, in (-1, 1) (MATLAB `tansig`).
    Tanh,
}

impl Activation {
    /// The activation `f(x)`; `logsig` and `tanh` are branch-free and within a few ulp of exact.
    #[inline(always)]
    pub fn apply(self, x: f64) -> f64 {
        match self {
            Activation::Linear => x,
            Activation::Logsig => fastmath::logistic(x),
            Activation::Tanh => fastmath::tanh(x),
        }
    }

    /// Derivative expressed through the activation's output `a = f(x)`, which is what
    /// backpropagation has at hand.
    #[inline(always)]
    pub fn derivative_from_output(self, a: f64) -> f64 {
        match self {
            Activation::Linear => 1.0,
            Activation::Logsig => a * (1.0 - a),
            Activation::Tanh => 1.0 - a * a,
        }
    }

    /// Applies the activation to every value; the match is outside the loop so that it
    /// vectorises.
    #[inline(always)]
    pub(crate) fn apply_all(self, v: &mut [f64]) {
        match self {
            Activation::Linear => {}
            Activation::Logsig => v.iter_mut().for_each(|v| *v = fastmath::logistic(*v)),
            Activation::Tanh => v.iter_mut().for_each(|v| *v = fastmath::tanh(*v)),
        }
    }

    /// The canonical name, as [`FromStr`] parses it back.
    pub fn name(self) -> &'static str {
        match self {
            Activation::Linear => "linear",
            Activation::Logsig => "logsig",
            Activation::Tanh => "tanh",
        }
    }
}

impl FromStr for Activation {
    type Err = CoreError;
    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "linear" | "purelin" | "lin" => Ok(Activation::Linear),
            "logsig" | "sigmoid" | "logistic" => Ok(Activation::Logsig),
            "tanh" | "tansig" => Ok(Activation::Tanh),
            other => Err(CoreError::setting(
                "activation",
                format!("unknown activation `{other}`; choose linear, logsig or tanh"),
            )),
        }
    }
}

/// The shape of a network: layer sizes and activations, without weights. Deserialising
/// re-checks it, so a corrupt model file cannot produce an inconsistent topology.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "TopologySpec", into = "TopologySpec")]
pub struct Topology {
    /// `[inputs, hidden..., outputs]`.
    sizes: Vec<usize>,
    /// One per layer after the input: `sizes.len() - 1` entries.
    activations: Vec<Activation>,
    /// Where each layer's outputs start in the activation workspace.
    act_offsets: Vec<usize>,
    /// Where each layer's weights start in the parameter vector.
    param_offsets: Vec<usize>,
}

/// The stored form of a [`Topology`].
#[derive(Debug, Clone, Serialize, Deserialize)]
struct TopologySpec {
    sizes: Vec<usize>,
    activations: Vec<Activation>,
}

impl TryFrom<TopologySpec> for Topology {
    type Error = CoreError;
    fn try_from(spec: TopologySpec) -> Result<Self> {
        if spec.sizes.len() < 2 {
            return Err(CoreError::setting(
                "sizes",
                "a network needs an input and an output size",
            ));
        }
        let n = spec.sizes.len();
        Topology::new(
            spec.sizes[0],
            &spec.sizes[1..n - 1],
            spec.sizes[n - 1],
            &spec.activations,
        )
    }
}

impl From<Topology> for TopologySpec {
    fn from(t: Topology) -> Self {
        TopologySpec {
            sizes: t.sizes,
            activations: t.activations,
        }
    }
}

/// Upper bound on neurons in one layer, far beyond any sensible identification network;
/// it keeps absurd settings from exhausting memory.
const MAX_LAYER_SIZE: usize = 10_000;

impl Topology {
    /// Checks and builds a topology. `hidden` lists the hidden layer sizes.
    pub fn new(
        n_inputs: usize,
        hidden: &[usize],
        n_outputs: usize,
        activations: &[Activation],
    ) -> Result<Self> {
        if n_inputs == 0 {
            return Err(CoreError::setting(
                "inputs",
                "the network has no inputs (give at least one delay or input channel)",
            ));
        }
        if n_outputs == 0 {
            return Err(CoreError::setting(
                "outputs",
                "the network needs at least one output",
            ));
        }
        if let Some(pos) = hidden.iter().position(|&h| h == 0) {
            return Err(CoreError::setting(
                "hidden",
                format!(
                    "hidden layer {} has 0 neurons; every layer needs at least one",
                    pos + 1
                ),
            ));
        }
        if let Some(&h) = hidden.iter().find(|&&h| h > MAX_LAYER_SIZE) {
            return Err(CoreError::setting(
                "hidden",
                format!("{h} neurons in one layer is beyond the limit of {MAX_LAYER_SIZE}"),
            ));
        }
        if activations.len() != hidden.len() + 1 {
            return Err(CoreError::setting(
                "activations",
                format!(
                    "{} activations given for {} layers (hidden layers plus the output layer)",
                    activations.len(),
                    hidden.len() + 1
                ),
            ));
        }
        let mut sizes = Vec::with_capacity(hidden.len() + 2);
        sizes.push(n_inputs);
        sizes.extend_from_slice(hidden);
        sizes.push(n_outputs);
        let (mut act_offsets, mut param_offsets) = (Vec::new(), Vec::new());
        let (mut a, mut p) = (0, 0);
        for w in sizes.windows(2) {
            act_offsets.push(a);
            param_offsets.push(p);
            a += w[1];
            p += (w[0] + 1) * w[1];
        }
        Ok(Topology {
            sizes,
            activations: activations.to_vec(),
            act_offsets,
            param_offsets,
        })
    }

    /// Layer sizes `[inputs, hidden..., outputs]`.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }
    /// The activation of each layer after the input, `sizes().len() - 1` of them.
    pub fn activations(&self) -> &[Activation] {
        &self.activations
    }
    /// Number of network inputs (regressor length).
    pub fn n_inputs(&self) -> usize {
        self.sizes[0]
    }
    /// Number of network outputs.
    pub fn n_outputs(&self) -> usize {
        *self
            .sizes
            .last()
            .expect("a topology has at least two sizes")
    }
    /// Number of layers with weights: the hidden layers plus the output layer.
    pub fn n_layers(&self) -> usize {
        self.activations.len()
    }

    /// Number of trainable parameters (weights and biases).
    pub fn n_params(&self) -> usize {
        self.sizes.windows(2).map(|w| (w[0] + 1) * w[1]).sum()
    }

    /// Total neurons, the size of the activation workspace.
    pub fn n_neurons(&self) -> usize {
        self.sizes[1..].iter().sum()
    }

    /// Nguyen-Widrow initialisation of layer 1 (MATLAB `initnw` for inputs already in
    /// [-1, 1]) and uniform [-1, 1] for the other layers.
    pub fn init_params(&self, rng: &mut Rng) -> Vec<f64> {
        let mut params = Vec::with_capacity(self.n_params());
        for (layer, w) in self.sizes.windows(2).enumerate() {
            let (n_in, n_out) = (w[0], w[1]);
            let start = params.len();
            params.extend((0..(n_in + 1) * n_out).map(|_| rng.random_range(-1.0..=1.0)));
            if layer == 0 && self.activations[0] != Activation::Linear {
                nguyen_widrow(&mut params[start..], n_in, n_out, self.activations[0], rng);
            }
        }
        params
    }
}

/// Gain of the hidden units that carry an embedded linear model: small enough that they
/// work in their linear region (the cubic term of tanh is 3e-11 relative at |z| = 1, which
/// matters: near the unit circle a 3e-7 error doubled a simulation error), large
/// enough to keep the output weights (1/EMBED_GAIN) well scaled.
const EMBED_GAIN: f64 = 1e-5;

impl Topology {
    /// The linear model with this network's inputs and outputs: no hidden layer, linear
    /// output.
    pub fn linear_counterpart(&self) -> Topology {
        let (n_in, n_out) = (self.sizes[0], self.n_outputs());
        Topology::new(n_in, &[], n_out, &[Activation::Linear])
            .expect("sizes of a valid topology make a valid linear one")
    }

    /// `(slope, offset)` of the hidden activation at 0 when this network can carry its
    /// [`Self::linear_counterpart`]: one tanh or logsig hidden layer with at least one unit
    /// per output, and a linear output.
    fn linear_carrier(&self) -> Option<(f64, f64)> {
        let carrier = match self.activations[..] {
            [Activation::Tanh, Activation::Linear] => (1.0, 0.0),
            [Activation::Logsig, Activation::Linear] => (0.25, 0.5),
            _ => return None,
        };
        (self.sizes[1] >= self.n_outputs()).then_some(carrier)
    }

    /// Whether [`Self::embed_linear`] applies to this network.
    pub fn can_embed_linear(&self) -> bool {
        self.linear_carrier().is_some()
    }

    /// Writes a linear model `y_k = W_k x + b_k` (parameters of [`Self::linear_counterpart`])
    /// into `params` of this network: hidden unit `k` carries output `k` in its near-linear
    /// region, and every other hidden unit keeps its weights into the layer but gets output
    /// weight 0. The network then starts within about 1e-10 of the linear model and training
    /// can add the nonlinearity. Returns false, leaving `params` alone, when the network
    /// cannot carry it ([`Self::can_embed_linear`]) or the lengths do not fit.
    pub fn embed_linear(&self, linear: &[f64], params: &mut [f64]) -> bool {
        let (n_in, n_out) = (self.sizes[0], self.n_outputs());
        let Some((slope, offset)) = self.linear_carrier() else {
            return false;
        };
        let hidden = self.sizes[1];
        if linear.len() != (n_in + 1) * n_out || params.len() != self.n_params() {
            return false;
        }
        let (w1, rest) = params.split_at_mut(n_in * hidden);
        let (b1, layer2) = rest.split_at_mut(hidden);
        let (w2, b2) = layer2.split_at_mut(hidden * n_out);
        let (lin_w, lin_b) = linear.split_at(n_in * n_out);
        for k in 0..n_out {
            for (w, c) in w1[k * n_in..(k + 1) * n_in]
                .iter_mut()
                .zip(&lin_w[k * n_in..(k + 1) * n_in])
            {
                *w = EMBED_GAIN * c;
            }
            b1[k] = EMBED_GAIN * lin_b[k];
            let row = &mut w2[k * hidden..(k + 1) * hidden];
            row.fill(0.0);
            // f(g z) ~ offset + slope g z, so y = (f(g z) - offset) / (slope g).
            row[k] = 1.0 / (slope * EMBED_GAIN);
            b2[k] = -offset / (slope * EMBED_GAIN);
        }
        true
    }
}

/// Rescales uniformly drawn layer-1 parameters as `initnw` does: weight rows of length
/// `beta = 0.7 H^(1/N)` with random directions, biases spread evenly over [-beta, beta], both
/// stretched to the activation's active input region.
fn nguyen_widrow(layer: &mut [f64], n_in: usize, n_out: usize, act: Activation, rng: &mut Rng) {
    let beta = 0.7 * (n_out as f64).powf(1.0 / n_in as f64);
    // Active input region: tanh and logsig move most on [-2, 2] and [-4, 4].
    let (half_width, center) = match act {
        Activation::Logsig => (4.0, 0.0),
        _ => (2.0, 0.0),
    };
    let (weights, biases) = layer.split_at_mut(n_in * n_out);
    for (j, row) in weights.chunks_exact_mut(n_in).enumerate() {
        let mut norm = row.iter().map(|w| w * w).sum::<f64>().sqrt();
        while norm == 0.0 {
            row.iter_mut()
                .for_each(|w| *w = rng.random_range(-1.0..=1.0));
            norm = row.iter().map(|w| w * w).sum::<f64>().sqrt();
        }
        let sign = if row[0] >= 0.0 { 1.0 } else { -1.0 };
        row.iter_mut().for_each(|w| *w *= beta / norm * half_width);
        let spread = if n_out == 1 {
            0.0
        } else {
            -1.0 + 2.0 * j as f64 / (n_out - 1) as f64
        };
        biases[j] = beta * spread * sign * half_width + center;
    }
}

/// Forward pass for one sample: writes every layer's outputs into `acts` (length
/// `n_neurons`, layer after layer); the network output is the last `n_outputs` entries.
/// Always inlined, so that inside the kernels' AVX2 copies its activations run on AVX2
/// vectors too.
#[inline(always)]
pub fn forward(topo: &Topology, params: &[f64], x: &[f64], acts: &mut [f64]) {
    for layer in 0..topo.n_layers() {
        let (n_in, n_out) = (topo.sizes[layer], topo.sizes[layer + 1]);
        let p = topo.param_offsets[layer];
        let weights = &params[p..p + n_in * n_out];
        let biases = &params[p + n_in * n_out..p + (n_in + 1) * n_out];
        let a = topo.act_offsets[layer];
        let (before, here) = acts.split_at_mut(a);
        let input = if layer == 0 { x } else { &before[a - n_in..] };
        let out = &mut here[..n_out];
        for ((o, row), &b) in out.iter_mut().zip(weights.chunks_exact(n_in)).zip(biases) {
            *o = b + dot(row, input);
        }
        // The activation over the whole layer at once vectorises (a tanh per unit is most of
        // a small network's forward pass); each value is the same as unit by unit.
        topo.activations[layer].apply_all(out);
    }
}

/// Jacobian of network output `k` with respect to every parameter, for one sample whose
/// forward pass left `acts`. `delta` is a workspace of `n_neurons`; `row` receives the
/// `n_params` derivatives.
#[inline]
pub fn output_gradient(
    topo: &Topology,
    params: &[f64],
    x: &[f64],
    acts: &[f64],
    k: usize,
    delta: &mut [f64],
    row: &mut [f64],
) {
    let sizes = &topo.sizes;
    let n_layers = topo.n_layers();
    let (a_off, p_off) = (&topo.act_offsets, &topo.param_offsets);
    // Output layer: only output k has a nonzero delta.
    let last = n_layers - 1;
    let n_last = sizes[last + 1];
    let d_last = &mut delta[a_off[last]..a_off[last] + n_last];
    d_last.iter_mut().for_each(|d| *d = 0.0);
    d_last[k] = topo.activations[last].derivative_from_output(acts[a_off[last] + k]);
    // Hidden layers, from the top down: delta_l = f'(a_l) * W_{l+1}^T delta_{l+1}.
    for layer in (0..last).rev() {
        let n_here = sizes[layer + 1];
        let n_next = sizes[layer + 2];
        let w_next = &params[p_off[layer + 1]..p_off[layer + 1] + n_here * n_next];
        let (lo, hi) = delta.split_at_mut(a_off[layer + 1]);
        let d_next = &hi[..n_next];
        let d_here = &mut lo[a_off[layer]..a_off[layer] + n_here];
        d_here.iter_mut().for_each(|d| *d = 0.0);
        for (m, &dm) in d_next.iter().enumerate() {
            if dm != 0.0 {
                let w_row = &w_next[m * n_here..(m + 1) * n_here];
                for (d, &w) in d_here.iter_mut().zip(w_row) {
                    *d += dm * w;
                }
            }
        }
        let act = topo.activations[layer];
        for (d, &a) in d_here
            .iter_mut()
            .zip(&acts[a_off[layer]..a_off[layer] + n_here])
        {
            *d *= act.derivative_from_output(a);
        }
    }
    // Parameter derivatives: dW_l[j][i] = delta_l[j] * input_l[i], db_l[j] = delta_l[j].
    for layer in 0..n_layers {
        let n_in = sizes[layer];
        let n_out = sizes[layer + 1];
        let input = if layer == 0 {
            x
        } else {
            &acts[a_off[layer - 1]..a_off[layer - 1] + n_in]
        };
        let d = &delta[a_off[layer]..a_off[layer] + n_out];
        let (w_part, b_part) =
            row[p_off[layer]..p_off[layer] + (n_in + 1) * n_out].split_at_mut(n_in * n_out);
        for (j, &dj) in d.iter().enumerate() {
            for (g, &xi) in w_part[j * n_in..(j + 1) * n_in].iter_mut().zip(input) {
                *g = dj * xi;
            }
        }
        b_part.copy_from_slice(d);
    }
}

/// The first output at `x` and, with `gradient`, its derivatives with respect to every
/// parameter (empty without): the value a residual term is anchored at.
pub fn output_at(topo: &Topology, params: &[f64], x: &[f64], gradient: bool) -> (f64, Vec<f64>) {
    let mut acts = vec![0.0; topo.n_neurons()];
    forward(topo, params, x, &mut acts);
    let value = acts[topo.n_neurons() - topo.n_outputs()];
    if !gradient {
        return (value, Vec::new());
    }
    let mut delta = vec![0.0; topo.n_neurons()];
    let mut row = vec![0.0; topo.n_params()];
    output_gradient(topo, params, x, &acts, 0, &mut delta, &mut row);
    (value, row)
}

/// Derivatives of the output whose deltas [`output_gradient`] just left in `delta` with
/// respect to the network inputs: `dx_i = sum_j W1[j][i] delta1[j]`. Free-run training needs
/// them to carry sensitivities through the fed-back outputs.
#[inline]
pub fn input_gradient(topo: &Topology, params: &[f64], delta: &[f64], dx: &mut [f64]) {
    let (n_in, n_first) = (topo.sizes[0], topo.sizes[1]);
    dx.iter_mut().for_each(|d| *d = 0.0);
    for (row, &dj) in params[..n_in * n_first]
        .chunks_exact(n_in)
        .zip(&delta[..n_first])
    {
        for (d, &w) in dx.iter_mut().zip(row) {
            *d += dj * w;
        }
    }
}

#[inline(always)]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::seeded;

    #[test]
    fn embedded_linear_model_is_reproduced_to_1e_9() {
        for act in [Activation::Tanh, Activation::Logsig] {
            let net = Topology::new(3, &[4], 2, &[act, Activation::Linear]).unwrap();
            let lin = Topology::new(3, &[], 2, &[Activation::Linear]).unwrap();
            let lin_params = [0.9, -0.4, 0.2, 0.1, 0.3, -0.7, 0.05, -0.02];
            let mut params = net.init_params(&mut seeded(3));
            assert!(net.embed_linear(&lin_params, &mut params));
            let (mut a, mut b) = (vec![0.0; net.n_neurons()], vec![0.0; lin.n_neurons()]);
            for x in [[1.0, -1.0, 0.5], [-0.3, 0.8, -0.9], [0.0, 0.0, 0.0]] {
                forward(&net, &params, &x, &mut a);
                forward(&lin, &lin_params, &x, &mut b);
                for (y, z) in a[4..].iter().zip(&b) {
                    assert!((y - z).abs() < 1e-9, "{act:?}: {y} vs {z}");
                }
            }
        }
        let deep = Topology::new(3, &[4, 4], 1, &[Activation::Tanh; 3]).unwrap();
        let mut p = deep.init_params(&mut seeded(1));
        assert!(!deep.embed_linear(&[0.0; 4], &mut p));
    }

    #[test]
    fn nguyen_widrow_sets_row_lengths_and_spreads_biases() {
        let (n_in, h) = (5, 4);
        let topo = Topology::new(n_in, &[h], 1, &[Activation::Tanh, Activation::Linear]).unwrap();
        let params = topo.init_params(&mut seeded(3));
        // tanh's active input region [-2, 2] doubles the textbook 0.7 H^(1/N).
        let beta = 0.7 * (h as f64).powf(1.0 / n_in as f64) * 2.0;
        let (w, rest) = params.split_at(n_in * h);
        for row in w.chunks(n_in) {
            let norm = row.iter().map(|v| v * v).sum::<f64>().sqrt();
            assert!((norm - beta).abs() < 1e-12);
        }
        let biases = &rest[..h];
        for (j, b) in biases.iter().enumerate() {
            let spread = -1.0 + 2.0 * j as f64 / (h - 1) as f64;
            assert!((b.abs() - beta * spread.abs()).abs() < 1e-12);
        }
        // The output layer stays uniform in [-1, 1].
        assert!(rest[h..].iter().all(|v| v.abs() <= 1.0));
        assert_eq!(params, topo.init_params(&mut seeded(3)));
        assert_ne!(params, topo.init_params(&mut seeded(4)));
    }

    #[test]
    fn topology_refuses_absurd_shapes() {
        let t = |hidden: &[usize], acts: &[Activation]| {
            Topology::new(3, hidden, 1, acts).unwrap_err().to_string()
        };
        assert!(t(&[0], &[Activation::Tanh, Activation::Linear]).contains("0 neurons"));
        assert!(t(&[2], &[Activation::Tanh]).contains("activations"));
        assert!(t(&[20_000], &[Activation::Tanh, Activation::Linear]).contains("limit"));
        assert!("relu"
            .parse::<Activation>()
            .unwrap_err()
            .to_string()
            .contains("activation"));
    }
}
