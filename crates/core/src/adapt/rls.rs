//! Recursive least squares on a network's output layer, and the delay lines a network
//! adapts with (shared with the sliding window's LM).
//!
//! With a linear output layer, `y_k = w_k . phi + b_k` is linear in the output weights for
//! the last hidden layer's outputs `phi` (the scaled regressor itself for a linear model),
//! so RLS with forgetting `lambda` is the exact least-squares fit of the recent past:
//! `g = P phi / (lambda + phi^T P phi)`, `w_k += g e_k`, `P = (P - g phi^T P) / lambda`, one
//! `P` shared by the outputs (they see the same `phi`). The regressors read the measured
//! outputs (series-parallel), as the device does.
//!
//! Guard against wind-up when the input does not excite: `P` forgets (divides by `lambda`)
//! only while its trace is below its start's, so unexcited directions cannot grow without
//! bound; `P` is kept symmetric, and weights that turn non-finite are refused and `P` reset.

use super::Adapter;
use crate::error::{CoreError, Result};
use crate::model::Model;
use crate::narx::NeuralModel;
use crate::net::{self, Activation};

/// Prior variance of an output weight (scaled units).
const PRIOR: f64 = 1.0;

/// The delay lines of a network that adapts: scaled inputs and measured outputs, the last
/// `max_lag + 1` samples of each channel, the newest last.
#[derive(Debug, Clone)]
pub(super) struct History {
    u: Vec<Vec<f64>>,
    y: Vec<Vec<f64>>,
    /// Samples given so far.
    seen: usize,
}

impl History {
    pub(super) fn new(m: &NeuralModel) -> Self {
        let len = m.structure().max_lag() + 1;
        let s = m.structure();
        History {
            u: vec![vec![0.0; len]; s.n_inputs()],
            y: vec![vec![0.0; len]; s.n_outputs()],
            seen: 0,
        }
    }

    /// Shifts the lines and writes the scaled input `u(n)`; the output slot of `n` is
    /// filled by [`History::measured`].
    pub(super) fn push_input(&mut self, m: &NeuralModel, u: &[f64]) {
        for ((line, &v), s) in self.u.iter_mut().zip(u).zip(m.input_scaling()) {
            line.rotate_left(1);
            *line.last_mut().expect("at least one slot") = s.apply(v);
        }
        for line in &mut self.y {
            line.rotate_left(1);
        }
        self.seen += 1;
    }

    /// Writes the scaled measured outputs `y(n)`.
    pub(super) fn measured(&mut self, m: &NeuralModel, y: &[f64]) {
        for ((line, &v), s) in self.y.iter_mut().zip(y).zip(m.output_scaling()) {
            *line.last_mut().expect("at least one slot") = s.apply(v);
        }
    }

    /// Whether the lines hold a full regressor for the newest sample.
    pub(super) fn full(&self, m: &NeuralModel) -> bool {
        self.seen > m.structure().max_lag()
    }

    /// The regressor of the newest sample.
    pub(super) fn regressor(&self, m: &NeuralModel, out: &mut [f64]) {
        m.structure()
            .regressor(&self.u, &self.y, self.u[0].len() - 1, out);
    }

    /// The scaled prediction of the newest sample with `params`.
    pub(super) fn predict(&self, m: &NeuralModel, params: &[f64]) -> Vec<f64> {
        let topo = m.topology();
        let mut reg = vec![0.0; m.structure().n_regressors()];
        let mut acts = vec![0.0; topo.n_neurons()];
        self.regressor(m, &mut reg);
        net::forward(topo, params, &reg, &mut acts);
        acts[topo.n_neurons() - topo.n_outputs()..].to_vec()
    }

    /// The scaled prediction `inputs.len()` samples past the newest, with `params`, feeding
    /// the network's own outputs back.
    pub(super) fn ahead(&self, m: &NeuralModel, params: &[f64], inputs: &[&[f64]]) -> Vec<f64> {
        let now = self.u[0].len() - 1;
        let mut u = self.u.clone();
        for (c, (line, s)) in u.iter_mut().zip(m.input_scaling()).enumerate() {
            line.extend(inputs.iter().map(|sample| s.apply(sample[c])));
        }
        let mut y = self.y.clone();
        y.iter_mut()
            .for_each(|line| line.resize(now + 1 + inputs.len(), 0.0));
        let topo = m.topology();
        let mut reg = vec![0.0; m.structure().n_regressors()];
        let mut acts = vec![0.0; topo.n_neurons()];
        let out_at = topo.n_neurons() - topo.n_outputs();
        for i in now + 1..=now + inputs.len() {
            m.structure().regressor(&u, &y, i, &mut reg);
            net::forward(topo, params, &reg, &mut acts);
            for (k, line) in y.iter_mut().enumerate() {
                line[i] = acts[out_at + k];
            }
        }
        y.iter().map(|line| line[now + inputs.len()]).collect()
    }
}

/// Scaled outputs back to physical ones.
pub(super) fn unscaled(m: &NeuralModel, scaled: &[f64]) -> Vec<f64> {
    scaled
        .iter()
        .zip(m.output_scaling())
        .map(|(&v, s)| s.invert(v))
        .collect()
}

/// RLS on the output layer; see the module documentation.
pub struct Rls {
    model: NeuralModel,
    params: Vec<f64>,
    history: History,
    /// Where the output layer's weights start in `params`.
    layer: usize,
    /// Its inputs: the last hidden layer's size (the regressor's for a linear model).
    n_in: usize,
    /// `n_in + 1` square, row-major.
    p: Vec<f64>,
    start_trace: f64,
    forgetting: f64,
    reg: Vec<f64>,
    acts: Vec<f64>,
    guard_events: usize,
}

impl Rls {
    /// RLS with forgetting factor `forgetting` on `m`'s output layer, which must be linear.
    pub fn new(m: &NeuralModel, forgetting: f64) -> Result<Self> {
        let topo = m.topology();
        if topo.activations().last() != Some(&Activation::Linear) {
            return Err(CoreError::setting(
                "method",
                "rls needs a linear output layer (the thesis's purelin), which this network has not",
            ));
        }
        let sizes = topo.sizes();
        let n_in = sizes[sizes.len() - 2];
        let ny = topo.n_outputs();
        let dim = n_in + 1;
        let p: Vec<f64> = (0..dim * dim)
            .map(|i| if i % (dim + 1) == 0 { PRIOR } else { 0.0 })
            .collect();
        Ok(Rls {
            layer: topo.n_params() - dim * ny,
            n_in,
            start_trace: PRIOR * dim as f64,
            p,
            forgetting,
            reg: vec![0.0; m.structure().n_regressors()],
            acts: vec![0.0; topo.n_neurons()],
            history: History::new(m),
            params: m.params().to_vec(),
            model: m.clone(),
            guard_events: 0,
        })
    }

    /// The output layer's input for the newest sample: `[phi, 1]`.
    fn features(&mut self) -> Vec<f64> {
        let topo = self.model.topology();
        self.history.regressor(&self.model, &mut self.reg);
        net::forward(topo, &self.params, &self.reg, &mut self.acts);
        let ny = topo.n_outputs();
        let hidden_end = topo.n_neurons() - ny;
        let phi = if topo.n_layers() == 1 {
            &self.reg[..]
        } else {
            &self.acts[hidden_end - self.n_in..hidden_end]
        };
        phi.iter().copied().chain([1.0]).collect()
    }

    fn learn(&mut self, phi: &[f64], errors: &[f64]) {
        let dim = phi.len();
        let p = &mut self.p;
        let pphi: Vec<f64> = (0..dim)
            .map(|i| (0..dim).map(|j| p[i * dim + j] * phi[j]).sum())
            .collect();
        let denom = self.forgetting + phi.iter().zip(&pphi).map(|(a, b)| a * b).sum::<f64>();
        let gain: Vec<f64> = pphi.iter().map(|v| v / denom).collect();
        let trace: f64 = (0..dim).map(|i| p[i * dim + i]).sum();
        let fade = if trace < self.start_trace {
            self.forgetting
        } else {
            1.0
        };
        for i in 0..dim {
            for j in 0..dim {
                p[i * dim + j] = (p[i * dim + j] - gain[i] * pphi[j]) / fade;
            }
        }
        super::symmetrise(p, dim);
        let before = self.params.clone();
        for (k, e) in errors.iter().enumerate() {
            let w = &mut self.params[self.layer + k * self.n_in..][..self.n_in];
            w.iter_mut().zip(&gain).for_each(|(w, g)| *w += g * e);
            let ny = errors.len();
            self.params[self.layer + ny * self.n_in + k] += gain[self.n_in] * e;
        }
        if self.params.iter().any(|w| !w.is_finite()) || p.iter().any(|v| !v.is_finite()) {
            self.params = before;
            for (i, v) in p.iter_mut().enumerate() {
                *v = if i % (dim + 1) == 0 { PRIOR } else { 0.0 };
            }
            self.guard_events += 1;
        }
    }
}

impl Adapter for Rls {
    fn first(&self) -> usize {
        self.model.structure().max_lag()
    }

    fn update(&mut self, u: &[f64], y: &[f64]) -> Vec<f64> {
        self.history.push_input(&self.model, u);
        if !self.history.full(&self.model) {
            self.history.measured(&self.model, y);
            return y.to_vec();
        }
        let phi = self.features();
        let ny = y.len();
        let predicted: Vec<f64> = self.acts[self.acts.len() - ny..].to_vec();
        self.history.measured(&self.model, y);
        let errors: Vec<f64> = y
            .iter()
            .zip(self.model.output_scaling())
            .zip(&predicted)
            .map(|((&v, s), p)| s.apply(v) - p)
            .collect();
        self.learn(&phi, &errors);
        unscaled(&self.model, &predicted)
    }

    fn ahead(&self, inputs: &[&[f64]]) -> Vec<f64> {
        unscaled(
            &self.model,
            &self.history.ahead(&self.model, &self.params, inputs),
        )
    }

    fn names(&self) -> Vec<String> {
        let ny = self.model.topology().n_outputs();
        (0..ny)
            .flat_map(|k| {
                (0..self.n_in)
                    .map(move |i| format!("w{}_{}", k + 1, i + 1))
                    .chain([format!("b{}", k + 1)])
            })
            .collect()
    }

    fn values(&self) -> Vec<f64> {
        let ny = self.model.topology().n_outputs();
        let layer = &self.params[self.layer..];
        (0..ny)
            .flat_map(|k| {
                layer[k * self.n_in..(k + 1) * self.n_in]
                    .iter()
                    .copied()
                    .chain([layer[ny * self.n_in + k]])
            })
            .collect()
    }

    fn model(&self) -> Result<Model> {
        Ok(Model::Neural(self.model.with_params(self.params.clone())?))
    }

    fn guard_events(&self) -> usize {
        self.guard_events
    }
}
