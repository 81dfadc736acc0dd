//! A trained NARX-family network ([`NeuralModel`]): its structure, weights and scaling,
//! and how it predicts one step, K steps or free run.

use super::structure::{Structure, StructureKind};
use crate::dataset::Dataset;
use crate::error::{CoreError, Result};
use crate::metrics::Metrics;
use crate::net::{self, Topology};
use crate::prediction::{Mode, Prediction};
use crate::scaling::{scale_all, MinMax};
use serde::{Deserialize, Serialize};

/// Scaled outputs beyond this many times the training range mean the simulation has left
/// any region the model knows: it is reported as diverged.
const DIVERGENCE_LIMIT: f64 = 1e3;

/// A neural model of a (MIMO) system. Deserialising re-checks every size, so a corrupt
/// model file is refused instead of producing wrong numbers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "NeuralModelSpec", into = "NeuralModelSpec")]
pub struct NeuralModel {
    structure: Structure,
    topology: Topology,
    params: Vec<f64>,
    input_scaling: Vec<MinMax>,
    output_scaling: Vec<MinMax>,
}

/// The stored form of a [`NeuralModel`].
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct NeuralModelSpec {
    /// Kind, lags and channel counts that build the regressor.
    pub structure: Structure,
    /// Network from the regressor (scaled) to the scaled outputs.
    pub topology: Topology,
    /// Network weights, in the layout of [`crate::net`].
    pub params: Vec<f64>,
    /// Min-max scaling of each input channel to [-1, 1], fitted on the training data.
    pub input_scaling: Vec<MinMax>,
    /// Min-max scaling of each output channel to [-1, 1], fitted on the training data.
    pub output_scaling: Vec<MinMax>,
}

impl TryFrom<NeuralModelSpec> for NeuralModel {
    type Error = CoreError;
    fn try_from(s: NeuralModelSpec) -> Result<Self> {
        NeuralModel::new(
            s.structure,
            s.topology,
            s.params,
            s.input_scaling,
            s.output_scaling,
        )
    }
}

impl From<NeuralModel> for NeuralModelSpec {
    fn from(m: NeuralModel) -> Self {
        NeuralModelSpec {
            structure: m.structure,
            topology: m.topology,
            params: m.params,
            input_scaling: m.input_scaling,
            output_scaling: m.output_scaling,
        }
    }
}

impl NeuralModel {
    /// Checks that the network fits the structure's regressors and outputs, that there is one
    /// finite weight per parameter and one finite scaling per channel; errors name the field.
    pub fn new(
        structure: Structure,
        topology: Topology,
        params: Vec<f64>,
        input_scaling: Vec<MinMax>,
        output_scaling: Vec<MinMax>,
    ) -> Result<Self> {
        let bad = |f: &str, why: String| Err(CoreError::setting(f, why));
        if topology.n_inputs() != structure.n_regressors() {
            return bad(
                "topology",
                format!(
                    "network has {} inputs but the structure gives {} regressors",
                    topology.n_inputs(),
                    structure.n_regressors()
                ),
            );
        }
        if topology.n_outputs() != structure.n_outputs() {
            return bad(
                "topology",
                "network outputs differ from the structure's outputs".into(),
            );
        }
        if params.len() != topology.n_params() {
            return bad(
                "params",
                format!(
                    "{} parameters for a network that has {}",
                    params.len(),
                    topology.n_params()
                ),
            );
        }
        if params.iter().any(|p| !p.is_finite()) {
            return bad("params", "a weight is not finite".into());
        }
        if input_scaling.len() != structure.n_inputs()
            || output_scaling.len() != structure.n_outputs()
        {
            return bad(
                "scaling",
                "one min-max scaling per input and output channel is needed".into(),
            );
        }
        if !input_scaling
            .iter()
            .chain(&output_scaling)
            .all(MinMax::is_finite)
        {
            return bad(
                "scaling",
                "a scaling range is not finite or has min > max".into(),
            );
        }
        Ok(NeuralModel {
            structure,
            topology,
            params,
            input_scaling,
            output_scaling,
        })
    }

    /// Kind, lags and channel counts.
    pub fn structure(&self) -> &Structure {
        &self.structure
    }
    /// The network's layer sizes and activations.
    pub fn topology(&self) -> &Topology {
        &self.topology
    }
    /// The network weights.
    pub fn params(&self) -> &[f64] {
        &self.params
    }
    /// Min-max scaling of each input channel.
    pub fn input_scaling(&self) -> &[MinMax] {
        &self.input_scaling
    }
    /// Min-max scaling of each output channel.
    pub fn output_scaling(&self) -> &[MinMax] {
        &self.output_scaling
    }

    /// The same model with other weights (as training produces).
    pub fn with_params(&self, params: Vec<f64>) -> Result<Self> {
        NeuralModel::new(
            self.structure.clone(),
            self.topology.clone(),
            params,
            self.input_scaling.clone(),
            self.output_scaling.clone(),
        )
    }

    /// Free run for narx (a simulator), one-step prediction for the other structures.
    pub fn default_mode(&self) -> Mode {
        match self.structure.kind() {
            StructureKind::Narx => Mode::FreeRun,
            _ => Mode::OneStep,
        }
    }

    /// Checks that `ds` fits this model: channel counts and enough samples for the lags.
    pub fn check_data(&self, ds: &Dataset, start: usize) -> Result<()> {
        if ds.n_inputs() != self.structure.n_inputs()
            || ds.n_outputs() != self.structure.n_outputs()
        {
            return Err(CoreError::InvalidData(format!(
                "`{}` has {} input(s) and {} output(s); the model expects {} and {}",
                ds.name(),
                ds.n_inputs(),
                ds.n_outputs(),
                self.structure.n_inputs(),
                self.structure.n_outputs()
            )));
        }
        if ds.len() <= start {
            return Err(CoreError::InvalidData(format!(
                "`{}` has {} samples; the model's delays and initialisation window need more than {start}",
                ds.name(),
                ds.len()
            )));
        }
        Ok(())
    }

    /// Runs the model over `ds` in `mode`. The first `max(init, max_lag)` samples take the
    /// measured outputs: they are the initial state and are not predicted.
    pub fn predict(&self, ds: &Dataset, mode: Mode, init: usize) -> Result<Prediction> {
        let first = init.max(self.structure.max_lag());
        self.check_data(ds, first)?;
        let u: Vec<Vec<f64>> =
            scale_all(ds.inputs().iter().map(|c| &c.data[..]), &self.input_scaling);
        let y: Vec<Vec<f64>> = scale_all(
            ds.outputs().iter().map(|c| &c.data[..]),
            &self.output_scaling,
        );
        let horizon = match mode {
            Mode::OneStep => 1,
            Mode::KStep(k) => k,
            Mode::FreeRun => usize::MAX,
        };
        let (scaled, diverged) = self.run(&u, &y, first, horizon);
        let end = diverged.unwrap_or(ds.len());
        let predicted = scaled.iter().map(|ch| &ch[first..end]);
        let prediction = Prediction::unscaled(ds, first, predicted, &self.output_scaling);
        match diverged {
            Some(sample) => Err(prediction.diverged_at(sample)),
            None => Ok(prediction),
        }
    }

    /// Predicts each sample `n >= first` from the measured outputs up to `n - horizon` and
    /// the model's own outputs after that (horizon 1: one-step; unbounded: free run). Also
    /// returns the first sample a simulation could not predict (it left [`DIVERGENCE_LIMIT`]);
    /// the channels hold predictions up to it.
    fn run(
        &self,
        u: &[Vec<f64>],
        y: &[Vec<f64>],
        first: usize,
        horizon: usize,
    ) -> (Vec<Vec<f64>>, Option<usize>) {
        let s = &self.structure;
        let len = u[0].len();
        let n_out = s.n_outputs();
        let mut out: Vec<Vec<f64>> = y.to_vec();
        let mut reg = vec![0.0; s.n_regressors()];
        let mut acts = vec![0.0; self.topology.n_neurons()];
        let out_at = self.topology.n_neurons() - n_out;
        let has_feedback = s.kind().has_output_feedback() && !s.output_lags().is_empty();
        if horizon == 1 || !has_feedback {
            for n in first..len {
                s.regressor(u, y, n, &mut reg);
                net::forward(&self.topology, &self.params, &reg, &mut acts);
                for (k, ch) in out.iter_mut().enumerate() {
                    ch[n] = acts[out_at + k];
                }
            }
            return (out, None);
        }
        if horizon >= len {
            // Free run: the record itself is the delay line.
            for n in first..len {
                s.regressor(u, &out, n, &mut reg);
                net::forward(&self.topology, &self.params, &reg, &mut acts);
                for (k, ch) in out.iter_mut().enumerate() {
                    if !known(acts[out_at + k]) {
                        return (out, Some(n));
                    }
                    ch[n] = acts[out_at + k];
                }
            }
            return (out, None);
        }
        // K steps: a local record holding measured history, then simulated values.
        let lag = s.max_lag();
        let mut local: Vec<Vec<f64>> = vec![vec![0.0; lag + horizon]; n_out];
        for n in first..len {
            let origin = (n + 1).saturating_sub(horizon).max(first);
            let base = origin - lag;
            for (loc, meas) in local.iter_mut().zip(y) {
                loc[..lag].copy_from_slice(&meas[base..origin]);
            }
            let u_shift: Vec<&[f64]> = u.iter().map(|c| &c[base..]).collect();
            for m in origin..=n {
                let i = m - base;
                s.regressor(&u_shift, &local, i, &mut reg);
                net::forward(&self.topology, &self.params, &reg, &mut acts);
                for (k, loc) in local.iter_mut().enumerate() {
                    if !known(acts[out_at + k]) {
                        return (out, Some(n));
                    }
                    loc[i] = acts[out_at + k];
                }
            }
            for (k, ch) in out.iter_mut().enumerate() {
                ch[n] = local[k][n - base];
            }
        }
        (out, None)
    }

    /// The spectral radius of the Jacobian of the free-run recursion (the delay line of the
    /// fed-back outputs) along the free run over `ds` from `max(init, max_lag)`, at every
    /// `stride`-th sample up to any divergence; `None` for a structure without output
    /// feedback, which has no recursion. See [`crate::stability`].
    pub(crate) fn recursion_moduli(
        &self,
        ds: &Dataset,
        init: usize,
        stride: usize,
    ) -> Result<Option<Vec<(usize, f64)>>> {
        let s = &self.structure;
        let lags = s.output_lags();
        let Some(&depth) = lags.last().filter(|_| s.kind().has_output_feedback()) else {
            return Ok(None);
        };
        let first = init.max(s.max_lag());
        self.check_data(ds, first)?;
        let u = scale_all(ds.inputs().iter().map(|c| &c.data[..]), &self.input_scaling);
        let y = scale_all(
            ds.outputs().iter().map(|c| &c.data[..]),
            &self.output_scaling,
        );
        let (out, diverged) = self.run(&u, &y, first, usize::MAX);
        // The state z(n) = [y_c(n-1) .. y_c(n-depth)] per channel c; z(n+1) takes the new
        // outputs on top and shifts the rest down.
        let ny = s.n_outputs();
        let dim = ny * depth;
        let inputs_part = s.input_lags().len() * s.n_inputs();
        let mut reg = vec![0.0; s.n_regressors()];
        let mut acts = vec![0.0; self.topology.n_neurons()];
        let mut delta = vec![0.0; self.topology.n_neurons()];
        let mut row = vec![0.0; self.params.len()];
        let mut dx = vec![0.0; s.n_regressors()];
        let mut jac = vec![0.0; dim * dim];
        let mut moduli = Vec::new();
        for n in (first..diverged.unwrap_or(ds.len())).step_by(stride) {
            s.regressor(&u, &out, n, &mut reg);
            net::forward(&self.topology, &self.params, &reg, &mut acts);
            jac.fill(0.0);
            for k in 0..ny {
                net::output_gradient(
                    &self.topology,
                    &self.params,
                    &reg,
                    &acts,
                    k,
                    &mut delta,
                    &mut row,
                );
                net::input_gradient(&self.topology, &self.params, &delta, &mut dx);
                let new_row = &mut jac[k * depth * dim..(k * depth + 1) * dim];
                for c in 0..ny {
                    for (j, &lag) in lags.iter().enumerate() {
                        new_row[c * depth + lag - 1] = dx[inputs_part + c * lags.len() + j];
                    }
                }
                for l in 1..depth {
                    jac[(k * depth + l) * dim + k * depth + l - 1] = 1.0;
                }
            }
            moduli.push((n, crate::stability::spectral_radius(dim, &jac)));
        }
        Ok(Some(moduli))
    }

    /// Metrics per output channel over the scored samples (from `max(init, max_lag)`).
    pub fn evaluate(&self, ds: &Dataset, mode: Mode, init: usize) -> Result<Vec<Metrics>> {
        Ok(self.predict(ds, mode, init)?.metrics(ds))
    }
}

/// Whether a simulated (scaled) output is still inside the region the model knows.
fn known(v: f64) -> bool {
    v.is_finite() && v.abs() < DIVERGENCE_LIMIT
}
