//! The neural state-space model, in scaled units (inputs and outputs min-max scaled):
//! `x(n+1) = A x(n) + B u(n) + b + f(x(n), u(n))`, `y(n) = C x(n) + g(x(n))`, where `f` and
//! the optional `g` are networks whose output weights start at zero. This is the issue's `x + Ts f_c(x, u)` with
//! `f_c = ((A - I) x + B u + b + f) / Ts`: a linear path and a network residual, as SUBNET.
//!
//! An encoder estimates the state at a window's start from the `lags` outputs and inputs
//! before it: `x(s) = E [y(s-1..s-lags), u(s-1..s-lags)] + e`. It is linear, and exact for
//! the linear part: started from an output-error model in observer canonical form, whose
//! state is a fixed linear function of the past `order` samples, model and encoder begin
//! exactly at that linear model.

use super::subspace::LinearStart;
use super::{Scratch, StateModel};
use crate::dataset::Dataset;
use crate::error::{CoreError, Result};
use crate::net::{self, Topology};
use crate::prediction::{Mode, Prediction};
use crate::scaling::scale_all;
use crate::scaling::MinMax;
use serde::{Deserialize, Serialize};

/// A neural state-space model. Deserialising re-checks every size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "NeuralSsSpec", into = "NeuralSsSpec")]
pub struct NeuralSs {
    spec: NeuralSsSpec,
    layout: Layout,
}

/// The stored form of a [`NeuralSs`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NeuralSsSpec {
    /// Number of states `x`, at least 1.
    pub n_states: usize,
    /// Past samples of each output and input the encoder reads.
    pub encoder_lags: usize,
    /// Network from `[x, u]` (scaled) to the state increment.
    pub topology: Topology,
    /// Network from `x` to an output correction (a static output nonlinearity); none for a
    /// linear output map.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output_topology: Option<Topology>,
    /// Min-max scaling of each input channel to [-1, 1].
    pub input_scaling: Vec<MinMax>,
    /// Min-max scaling of each output channel to [-1, 1].
    pub output_scaling: Vec<MinMax>,
    /// `A, B, b, C, E, e` (row-major), then the state network's weights, then the output
    /// network's.
    pub params: Vec<f64>,
}

/// A [`NeuralSs`]'s parameters by block, as its inference reads them (matrices row-major).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeuralSsParts<'a> {
    /// `A`, states by states.
    pub a: &'a [f64],
    /// `B`, states by inputs.
    pub b: &'a [f64],
    /// `b`, one per state.
    pub bias: &'a [f64],
    /// `C`, outputs by states.
    pub c: &'a [f64],
    /// The encoder `E`, states by `lags (outputs + inputs)`: a row reads lags `1..=lags` of
    /// each output channel, then of each input channel.
    pub e: &'a [f64],
    /// The encoder's `e`, one per state.
    pub e_bias: &'a [f64],
    /// The state network's weights, laid out as [`Topology`]'s.
    pub state_net: &'a [f64],
    /// The output network's weights; empty without one.
    pub output_net: &'a [f64],
}

/// Where each block starts in the parameter vector.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Layout {
    nx: usize,
    nu: usize,
    ny: usize,
    lags: usize,
    a: usize,
    b: usize,
    bias: usize,
    c: usize,
    e: usize,
    e_bias: usize,
    net: usize,
    out_net: usize,
    len: usize,
}

impl Layout {
    fn new(nx: usize, nu: usize, ny: usize, lags: usize, nets: [usize; 2]) -> Self {
        let a = 0;
        let b = a + nx * nx;
        let bias = b + nx * nu;
        let c = bias + nx;
        let e = c + ny * nx;
        let e_bias = e + nx * lags * (ny + nu);
        let net = e_bias + nx;
        Layout {
            nx,
            nu,
            ny,
            lags,
            a,
            b,
            bias,
            c,
            e,
            e_bias,
            net,
            out_net: net + nets[0],
            len: net + nets[0] + nets[1],
        }
    }

    /// Encoder inputs: `lags` past values of each output, then of each input.
    fn encoder_width(&self) -> usize {
        self.lags * (self.ny + self.nu)
    }
}

impl TryFrom<NeuralSsSpec> for NeuralSs {
    type Error = CoreError;
    fn try_from(spec: NeuralSsSpec) -> Result<Self> {
        NeuralSs::new(spec)
    }
}

impl From<NeuralSs> for NeuralSsSpec {
    fn from(m: NeuralSs) -> Self {
        m.spec
    }
}

impl NeuralSs {
    /// Checks every size against `n_states`, the scalings and the networks, and that the
    /// parameters are finite; errors name the field.
    pub fn new(spec: NeuralSsSpec) -> Result<Self> {
        let bad = |f: &str, why: String| Err(CoreError::setting(f, why));
        let (nx, nu, ny) = (
            spec.n_states,
            spec.input_scaling.len(),
            spec.output_scaling.len(),
        );
        if nx == 0 {
            return bad("states", "the model needs at least one state".into());
        }
        if spec.encoder_lags == 0 {
            return bad(
                "encoder-lags",
                "the encoder needs at least one past sample".into(),
            );
        }
        if nu == 0 || ny == 0 {
            return bad(
                "scaling",
                "one min-max scaling per input and output channel is needed".into(),
            );
        }
        if spec.topology.n_inputs() != nx + nu || spec.topology.n_outputs() != nx {
            return bad(
                "topology",
                format!(
                    "the network maps {} states and inputs to {nx} state increments",
                    nx + nu
                ),
            );
        }
        if !spec
            .input_scaling
            .iter()
            .chain(&spec.output_scaling)
            .all(MinMax::is_finite)
        {
            return bad(
                "scaling",
                "a scaling range is not finite or has min > max".into(),
            );
        }
        if let Some(t) = &spec.output_topology {
            if t.n_inputs() != nx || t.n_outputs() != ny {
                return bad(
                    "output_topology",
                    format!("the output network maps {nx} states to {ny} outputs"),
                );
            }
        }
        let layout = Layout::new(
            nx,
            nu,
            ny,
            spec.encoder_lags,
            [
                spec.topology.n_params(),
                spec.output_topology.as_ref().map_or(0, Topology::n_params),
            ],
        );
        if spec.params.len() != layout.len {
            return bad(
                "params",
                format!(
                    "{} parameters for a model that has {}",
                    spec.params.len(),
                    layout.len
                ),
            );
        }
        if spec.params.iter().any(|p| !p.is_finite()) {
            return bad("params", "a parameter is not finite".into());
        }
        Ok(NeuralSs { spec, layout })
    }

    /// Parameters before the network's: `A, B, b, C, E, e`.
    pub fn linear_len(nx: usize, nu: usize, ny: usize, lags: usize) -> usize {
        Layout::new(nx, nu, ny, lags, [0, 0]).len
    }

    /// The stored form: sizes, networks, scalings and parameters.
    pub fn spec(&self) -> &NeuralSsSpec {
        &self.spec
    }

    /// The trained vector, laid out as [`NeuralSsSpec::params`].
    pub fn params(&self) -> &[f64] {
        &self.spec.params
    }

    /// The parameters by block (for the C export).
    pub fn parts(&self) -> NeuralSsParts<'_> {
        let (l, p) = (self.layout, &self.spec.params[..]);
        NeuralSsParts {
            a: &p[l.a..l.b],
            b: &p[l.b..l.bias],
            bias: &p[l.bias..l.c],
            c: &p[l.c..l.e],
            e: &p[l.e..l.e_bias],
            e_bias: &p[l.e_bias..l.net],
            state_net: &p[l.net..l.out_net],
            output_net: &p[l.out_net..],
        }
    }

    /// The same model with other parameters (as training produces); errors as [`NeuralSs::new`].
    pub fn with_params(&self, params: Vec<f64>) -> Result<Self> {
        NeuralSs::new(NeuralSsSpec {
            params,
            ..self.spec.clone()
        })
    }

    /// The linear part and exact encoder of the SISO or MISO output-error model
    /// `y(n) = sum_i a_i y(n-i) + sum_{c,i} b_{c,i} u_c(n-i) + d` (`i = 1..=order`), in
    /// observer canonical form with `order` states: `x_1 = y`,
    /// `x_j(n+1) = a_j x_1(n) + x_{j+1}(n) + sum_c b_{c,j} u_c(n)`. The state `x_j(n)` is
    /// `sum_{i>=j} a_i y(n+j-1-i) + b_i u(n+j-1-i)`, plus `d` for `j = 1`: the encoder.
    pub(crate) fn canonical(&self, a: &[f64], b: &[Vec<f64>], d: f64) -> Result<LinearStart> {
        let l = self.layout;
        if l.ny != 1 || a.len() != l.nx || b.len() != l.nu || b.iter().any(|c| c.len() != l.nx) {
            return Err(CoreError::setting(
                "states",
                "the linear start needs one output and as many states as the model's order",
            ));
        }
        if l.lags < l.nx {
            return Err(CoreError::setting(
                "encoder-lags",
                format!("the encoder needs at least {} lags, one per state", l.nx),
            ));
        }
        let w = l.encoder_width();
        let mut start = LinearStart {
            a: vec![0.0; l.nx * l.nx],
            b: vec![0.0; l.nx * l.nu],
            bias: vec![0.0; l.nx],
            c: vec![0.0; l.nx],
            e: vec![0.0; l.nx * w],
            e_bias: vec![0.0; l.nx],
        };
        for j in 0..l.nx {
            start.a[j * l.nx] = a[j];
            if j + 1 < l.nx {
                start.a[j * l.nx + j + 1] = 1.0;
            }
            for (c, bc) in b.iter().enumerate() {
                start.b[j * l.nu + c] = bc[j];
            }
            // Lag m (1-based) of y and u_c carries a_{m+j} and b_{c, m+j} (0-based j).
            for m in 1..=l.nx - j {
                start.e[j * w + (m - 1)] = a[m + j - 1];
                for (c, bc) in b.iter().enumerate() {
                    start.e[j * w + l.lags * (1 + c) + (m - 1)] = bc[m + j - 1];
                }
            }
        }
        start.bias[0] = d;
        start.e_bias[0] = d;
        start.c[0] = 1.0;
        Ok(start)
    }

    /// Writes the `NeuralSs::canonical` start into `A, B, b, C, E, e` of `params`; the
    /// networks' weights are left as they are.
    pub fn write_canonical(
        &self,
        a: &[f64],
        b: &[Vec<f64>],
        d: f64,
        params: &mut [f64],
    ) -> Result<()> {
        self.write_linear(&self.canonical(a, b, d)?, params)
    }

    /// Writes the linear part and encoder of a realisation ([`super::subspace::realise`])
    /// into `A, B, b, C, E, e` of `params`; the networks' weights are left as they are.
    pub(crate) fn write_linear(&self, start: &LinearStart, params: &mut [f64]) -> Result<()> {
        let l = self.layout;
        let sizes = [
            (start.a.len(), l.nx * l.nx),
            (start.b.len(), l.nx * l.nu),
            (start.bias.len(), l.nx),
            (start.c.len(), l.ny * l.nx),
            (start.e.len(), l.nx * l.encoder_width()),
            (start.e_bias.len(), l.nx),
        ];
        if sizes.iter().any(|(got, want)| got != want) {
            return Err(CoreError::setting(
                "states",
                "the linear start does not match the model's sizes",
            ));
        }
        for (at, block) in [
            (l.a, &start.a),
            (l.b, &start.b),
            (l.bias, &start.bias),
            (l.c, &start.c),
            (l.e, &start.e),
            (l.e_bias, &start.e_bias),
        ] {
            params[at..at + block.len()].copy_from_slice(block);
        }
        Ok(())
    }

    /// Scaled copies of a record's channels.
    pub(crate) fn scaled(&self, ds: &Dataset) -> super::SimRecord {
        super::SimRecord {
            u: scale_all(
                ds.inputs().iter().map(|c| &c.data[..]),
                &self.spec.input_scaling,
            ),
            y: scale_all(
                ds.outputs().iter().map(|c| &c.data[..]),
                &self.spec.output_scaling,
            ),
            fs: ds.fs(),
        }
    }

    /// Samples at a record's start that only feed the encoder.
    pub fn history_len(&self) -> usize {
        self.spec.encoder_lags
    }

    /// Runs the model over `ds`. Free run: the encoder sets the state at
    /// `first = max(init, lags)`, then the model simulates to the end. K steps: each sample
    /// `n` is simulated from the encoder's state at `n - K + 1` (one step: the encoder acts
    /// as an observer at every sample).
    pub fn predict(&self, ds: &Dataset, mode: Mode, init: usize) -> Result<Prediction> {
        let l = self.layout;
        if ds.n_inputs() != l.nu || ds.n_outputs() != l.ny {
            return Err(CoreError::InvalidData(format!(
                "`{}` has {} input(s) and {} output(s); the model expects {} and {}",
                ds.name(),
                ds.n_inputs(),
                ds.n_outputs(),
                l.nu,
                l.ny
            )));
        }
        let first = init.max(l.lags);
        if ds.len() <= first {
            return Err(CoreError::InvalidData(format!(
                "`{}` has {} samples; the encoder's {} lags and the initialisation window need more than {first}",
                ds.name(),
                ds.len(),
                l.lags
            )));
        }
        let record = self.scaled(ds);
        let (scaled, diverged) = match mode {
            Mode::FreeRun => {
                match super::simulate(self, &self.spec.params, &record, first, ds.len()) {
                    Ok(out) => (out, None),
                    Err(d) => (d.outputs, Some(d.sample)),
                }
            }
            Mode::OneStep | Mode::KStep(_) => {
                let k = if let Mode::KStep(k) = mode { k } else { 1 };
                let mut out = vec![Vec::with_capacity(ds.len() - first); l.ny];
                let mut diverged = None;
                for n in first..ds.len() {
                    let origin = (n + 1).saturating_sub(k).max(first);
                    let Ok(sim) = super::simulate(self, &self.spec.params, &record, origin, n + 1)
                    else {
                        diverged = Some(n);
                        break;
                    };
                    for (o, s) in out.iter_mut().zip(sim) {
                        o.push(s[n - origin]);
                    }
                }
                (out, diverged)
            }
        };
        let predicted = scaled.iter().map(|ch| &ch[..]);
        let prediction = Prediction::unscaled(ds, first, predicted, &self.spec.output_scaling);
        match diverged {
            Some(sample) => Err(prediction.diverged_at(sample)),
            None => Ok(prediction),
        }
    }

    /// The spectral radius of the state Jacobian along the free run over `ds` from
    /// `max(init, lags)`, at every `stride`-th sample. See [`crate::stability`].
    pub(crate) fn recursion_moduli(
        &self,
        ds: &Dataset,
        init: usize,
        stride: usize,
    ) -> Vec<(usize, f64)> {
        let first = init.max(self.layout.lags).min(ds.len());
        let record = self.scaled(ds);
        super::recursion_moduli(self, &self.spec.params, &record, (first, ds.len()), stride)
    }
}

impl StateModel for NeuralSs {
    type Setup = ();

    fn n_states(&self) -> usize {
        self.layout.nx
    }
    fn n_inputs(&self) -> usize {
        self.layout.nu
    }
    fn n_outputs(&self) -> usize {
        self.layout.ny
    }
    fn n_params(&self) -> usize {
        self.layout.len
    }
    fn history(&self) -> Option<usize> {
        Some(self.layout.lags)
    }
    fn setup(&self, _params: &[f64], _fs: f64, _sensitivities: bool) -> Option<()> {
        Some(())
    }

    fn initial(
        &self,
        _setup: &(),
        params: &[f64],
        u: &[Vec<f64>],
        y: &[Vec<f64>],
        start: usize,
        x0: &mut [f64],
        dx0: Option<&mut [f64]>,
    ) {
        let l = self.layout;
        let w = l.encoder_width();
        let past: Vec<f64> = y
            .iter()
            .chain(u)
            .flat_map(|ch| (1..=l.lags).map(move |m| ch[start - m]))
            .collect();
        for (j, x) in x0.iter_mut().enumerate() {
            let row = &params[l.e + j * w..l.e + (j + 1) * w];
            *x = params[l.e_bias + j] + net::dot(row, &past);
        }
        if let Some(d) = dx0 {
            d.fill(0.0);
            let np = l.len;
            for j in 0..l.nx {
                d[j * np + l.e + j * w..j * np + l.e + (j + 1) * w].copy_from_slice(&past);
                d[j * np + l.e_bias + j] = 1.0;
            }
        }
    }

    #[inline]
    fn step(
        &self,
        _setup: &(),
        params: &[f64],
        x: &[f64],
        u: &[f64],
        next: &mut [f64],
        jac: Option<(&mut [f64], &mut [f64])>,
        scratch: &mut Scratch,
    ) {
        let l = self.layout;
        let topo = &self.spec.topology;
        let weights = &params[l.net..l.out_net];
        let width = l.nx + l.nu;
        let [z, acts, delta, dz] = scratch.take([width, topo.n_neurons(), topo.n_neurons(), width]);
        z[..l.nx].copy_from_slice(x);
        z[l.nx..].copy_from_slice(u);
        net::forward(topo, weights, z, acts);
        let out_at = topo.n_neurons() - l.nx;
        for (j, nj) in next.iter_mut().enumerate() {
            let a = &params[l.a + j * l.nx..l.a + (j + 1) * l.nx];
            let b = &params[l.b + j * l.nu..l.b + (j + 1) * l.nu];
            *nj = net::dot(a, x) + net::dot(b, u) + params[l.bias + j] + acts[out_at + j];
        }
        let Some((fx, fp)) = jac else {
            return;
        };
        let np = l.len;
        fx.copy_from_slice(&params[l.a..l.a + l.nx * l.nx]);
        fp.fill(0.0);
        for j in 0..l.nx {
            let row = &mut fp[j * np..(j + 1) * np];
            row[l.a + j * l.nx..l.a + (j + 1) * l.nx].copy_from_slice(x);
            row[l.b + j * l.nu..l.b + (j + 1) * l.nu].copy_from_slice(u);
            row[l.bias + j] = 1.0;
            net::output_gradient(topo, weights, z, acts, j, delta, &mut row[l.net..l.out_net]);
            net::input_gradient(topo, weights, delta, dz);
            for (f, &d) in fx[j * l.nx..(j + 1) * l.nx].iter_mut().zip(dz.iter()) {
                *f += d;
            }
        }
    }

    fn input_jacobian(
        &self,
        _setup: &(),
        params: &[f64],
        x: &[f64],
        u: &[f64],
        fu: &mut [f64],
        scratch: &mut Scratch,
    ) {
        let l = self.layout;
        let topo = &self.spec.topology;
        let weights = &params[l.net..l.out_net];
        let width = l.nx + l.nu;
        let n = topo.n_neurons();
        let [z, acts, delta, dz, d_net] = scratch.take([width, n, n, width, topo.n_params()]);
        z[..l.nx].copy_from_slice(x);
        z[l.nx..].copy_from_slice(u);
        net::forward(topo, weights, z, acts);
        fu.copy_from_slice(&params[l.b..l.b + l.nx * l.nu]);
        for j in 0..l.nx {
            net::output_gradient(topo, weights, z, acts, j, delta, d_net);
            net::input_gradient(topo, weights, delta, dz);
            for (f, &d) in fu[j * l.nu..(j + 1) * l.nu].iter_mut().zip(&dz[l.nx..]) {
                *f += d;
            }
        }
    }

    #[inline]
    fn output(
        &self,
        _setup: &(),
        params: &[f64],
        x: &[f64],
        y: &mut [f64],
        jac: Option<(&mut [f64], &mut [f64])>,
        scratch: &mut Scratch,
    ) {
        let l = self.layout;
        for (k, yk) in y.iter_mut().enumerate() {
            *yk = net::dot(&params[l.c + k * l.nx..l.c + (k + 1) * l.nx], x);
        }
        let output_net = self.spec.output_topology.as_ref();
        let neurons = output_net.map_or(0, Topology::n_neurons);
        let [acts, delta, dx, _] = scratch.take([neurons, neurons, l.nx, 0]);
        if let Some(t) = output_net {
            net::forward(t, &params[l.out_net..], x, acts);
            for (yk, a) in y.iter_mut().zip(&acts[neurons - l.ny..]) {
                *yk += a;
            }
        }
        let Some((hx, hp)) = jac else {
            return;
        };
        hx.copy_from_slice(&params[l.c..l.c + l.ny * l.nx]);
        hp.fill(0.0);
        for k in 0..l.ny {
            hp[k * l.len + l.c + k * l.nx..k * l.len + l.c + (k + 1) * l.nx].copy_from_slice(x);
        }
        if let Some(t) = output_net {
            for k in 0..l.ny {
                let row = &mut hp[k * l.len + l.out_net..(k + 1) * l.len];
                net::output_gradient(t, &params[l.out_net..], x, acts, k, delta, row);
                net::input_gradient(t, &params[l.out_net..], delta, dx);
                for (h, d) in hx[k * l.nx..(k + 1) * l.nx].iter_mut().zip(dx.iter()) {
                    *h += d;
                }
            }
        }
    }
}
