//! The equations as a state model: one sample's step (exact zero-order hold where affine,
//! Runge-Kutta otherwise), its sensitivities, and the network term.

use super::compile::{compile, Compiled, Term};
use super::Equations;
use crate::dataset::Dataset;
use crate::error::{CoreError, Result};
use crate::expm::{expm_derivatives, expm_rows};
use crate::net::{self, Topology};
use crate::prediction::Prediction;
use crate::scaling::MinMax;
use crate::ssm::{self, Scratch, SimRecord, StateModel};
use serde::{Deserialize, Serialize};

/// The network of the term `T`: `T = scale (net(z) - net(z_anchor))`, `z` the scaled features.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NetworkPart {
    /// From the scaled features to one output.
    pub topology: Topology,
    /// Min-max scaling of each feature.
    pub feature_scaling: Vec<MinMax>,
    /// The features (physical units) where the term is zero: the start state, no input.
    pub anchor: Vec<f64>,
}

/// The stored form of an [`EquationModel`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EquationModelSpec {
    /// The equations; their parameter values are the base the free ones move from.
    pub equations: Equations,
    /// The network of the term, if the model has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub network: Option<NetworkPart>,
    /// Per free parameter (in file order) its log ratio to the base (bounded below by zero)
    /// or its offset; then the network's weights.
    pub params: Vec<f64>,
}

/// A model from equations, optionally with a network term. Deserialising re-parses the
/// equations and re-checks every size.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "EquationModelSpec", into = "EquationModelSpec")]
pub struct EquationModel {
    // Boxed: a model from equations is larger than any other family's.
    spec: Box<EquationModelSpec>,
    compiled: Box<Compiled>,
    /// Indices of the free parameters.
    free: Vec<usize>,
    /// Per parameter, its column among the free ones.
    free_col: Vec<Option<usize>>,
}

impl PartialEq for EquationModel {
    fn eq(&self, other: &Self) -> bool {
        self.spec == other.spec
    }
}

impl TryFrom<EquationModelSpec> for EquationModel {
    type Error = CoreError;
    fn try_from(spec: EquationModelSpec) -> Result<Self> {
        EquationModel::new(spec)
    }
}

impl From<EquationModel> for EquationModelSpec {
    fn from(m: EquationModel) -> Self {
        *m.spec
    }
}

/// An [`EquationModel`] at one sample rate ([`EquationModel::discretised`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Discretised {
    /// Every parameter's value, in file order.
    pub values: Vec<f64>,
    /// Where the equations are affine: `Phi` (`nx x nx`) and `Gamma` (`nx x (nu + 2)`,
    /// columns `[u, T, 1]`), row-major: `x+ = Phi x + Gamma [u, T, 1]`.
    pub zoh: Option<(Vec<f64>, Vec<f64>)>,
    /// The network's output at its anchor, which the term is measured from.
    pub anchor: f64,
    /// The network's weights.
    pub weights: Vec<f64>,
}

/// What one parameter vector gives at one sample rate.
pub struct EquationSetup {
    /// The variable vector with the parameters' values filled in.
    vars: Vec<f64>,
    /// Per free parameter, `d value / d trained parameter`.
    chain: Vec<f64>,
    /// Runge-Kutta step.
    h: f64,
    zoh: Option<Zoh>,
    /// `net(z_anchor)` and its gradient with respect to the network's weights.
    anchor: f64,
    d_anchor: Vec<f64>,
}

/// The exact discretisation of affine equations: `x+ = Phi x + Gamma [u, T, 1]`.
struct Zoh {
    phi: Vec<f64>,
    gamma: Vec<f64>,
    /// Per free parameter (with respect to the trained parameter).
    d_phi: Vec<Vec<f64>>,
    d_gamma: Vec<Vec<f64>>,
}

impl EquationModel {
    /// Parses the equations and checks the network and parameter sizes.
    pub fn new(spec: EquationModelSpec) -> Result<Self> {
        let compiled = compile(&spec.equations)?;
        let params = &spec.equations.parameters;
        let free: Vec<usize> = (0..params.len()).filter(|&i| params[i].free).collect();
        let mut free_col = vec![None; params.len()];
        for (c, &i) in free.iter().enumerate() {
            free_col[i] = Some(c);
        }
        let bad = |f: &str, why: String| Err(CoreError::setting(f, why));
        let n_net = match (&spec.network, &spec.equations.network) {
            (Some(n), Some(term)) => {
                let nf = term.features.len();
                if n.topology.n_inputs() != nf || n.topology.n_outputs() != 1 {
                    return bad(
                        "network",
                        format!("the network maps the {nf} features to one output"),
                    );
                }
                if n.feature_scaling.len() != nf || !n.feature_scaling.iter().all(MinMax::is_finite)
                {
                    return bad("network", "one finite scaling per feature is needed".into());
                }
                if n.anchor.len() != nf || n.anchor.iter().any(|v| !v.is_finite()) {
                    return bad(
                        "network",
                        "one finite anchor value per feature is needed".into(),
                    );
                }
                n.topology.n_params()
            }
            (Some(_), None) => return bad(
                "network",
                "the equations have no network term (a `[network]` section) for a network to enter"
                    .into(),
            ),
            (None, _) => 0,
        };
        let n = free.len() + n_net;
        if spec.params.len() != n {
            return bad(
                "params",
                format!("{} parameters for a model that has {n}", spec.params.len()),
            );
        }
        if spec.params.iter().any(|p| !p.is_finite()) {
            return bad("params", "a parameter is not finite".into());
        }
        let model = EquationModel {
            spec: Box::new(spec),
            compiled: Box::new(compiled),
            free,
            free_col,
        };
        if model.values(&model.spec.params).is_none() {
            return bad("params", "a parameter lies outside its bounds".into());
        }
        Ok(model)
    }

    /// The equations alone (no network), every free parameter at its file value.
    pub fn physics_only(equations: Equations) -> Result<Self> {
        let n_free = equations.parameters.iter().filter(|p| p.free).count();
        EquationModel::new(EquationModelSpec {
            equations,
            network: None,
            params: vec![0.0; n_free],
        })
    }

    /// The stored form.
    pub fn spec(&self) -> &EquationModelSpec {
        &self.spec
    }

    /// The trained vector: free parameters (log ratios or offsets), then network weights.
    pub fn params(&self) -> &[f64] {
        &self.spec.params
    }

    /// Number of free parameters.
    pub fn n_free(&self) -> usize {
        self.free.len()
    }

    /// The same model with other parameters (as training produces).
    pub fn with_params(&self, params: Vec<f64>) -> Result<Self> {
        EquationModel::new(EquationModelSpec {
            params,
            ..(*self.spec).clone()
        })
    }

    /// The same model with a network (or none) and its parameters.
    pub fn with_network(&self, network: Option<NetworkPart>, params: Vec<f64>) -> Result<Self> {
        EquationModel::new(EquationModelSpec {
            network,
            params,
            equations: self.spec.equations.clone(),
        })
    }

    /// The equations with the parameters' present values: what a fit found.
    pub fn equations(&self) -> Equations {
        let mut eq = self.spec.equations.clone();
        let values = self
            .values(&self.spec.params)
            .expect("checked to lie within the bounds");
        for (p, v) in eq.parameters.iter_mut().zip(values) {
            p.value = v;
        }
        eq
    }

    /// The model as it steps at `fs`, for runtimes outside this crate (the C export):
    /// the parameters' values, the exact discretisation `(Phi, Gamma)` (`Gamma`'s columns
    /// `[u, T, 1]`) where the equations are affine, and the network term's anchor output.
    /// `None` where the trained parameters leave their bounds.
    pub fn discretised(&self, fs: f64) -> Option<Discretised> {
        let setup = self.setup(&self.spec.params, fs, false)?;
        let c = &self.compiled;
        Some(Discretised {
            values: setup.vars[c.first_param()..c.first_output()].to_vec(),
            zoh: setup.zoh.map(|z| (z.phi, z.gamma)),
            anchor: setup.anchor,
            weights: self.spec.params[self.n_free()..].to_vec(),
        })
    }

    /// The same model with its present values as the base (the trained offsets zero).
    pub fn rebased(&self) -> Result<Self> {
        let mut params = self.spec.params.clone();
        params[..self.n_free()].fill(0.0);
        EquationModel::new(EquationModelSpec {
            equations: self.equations(),
            network: self.spec.network.clone(),
            params,
        })
    }

    /// Every parameter's value at the trained vector `params`; `None` outside the bounds.
    fn values(&self, params: &[f64]) -> Option<Vec<f64>> {
        let parameters = &self.spec.equations.parameters;
        let mut values: Vec<f64> = parameters.iter().map(|p| p.value).collect();
        for (&i, &t) in self.free.iter().zip(params) {
            let p = &parameters[i];
            values[i] = if p.is_log() {
                p.value * t.exp()
            } else {
                p.value + t
            };
            if !p.admits(values[i]) {
                return None;
            }
        }
        Some(values)
    }

    /// Number of inputs, outputs and the record's channel names, checked against `ds`.
    fn check_record(&self, ds: &Dataset, init: usize) -> Result<()> {
        let eq = &self.spec.equations;
        if ds.n_inputs() != eq.inputs.len() || ds.n_outputs() != eq.outputs.len() {
            return Err(CoreError::InvalidData(format!(
                "`{}` has {} input(s) and {} output(s); the model `{}` has {} and {}",
                ds.origin(),
                ds.n_inputs(),
                ds.n_outputs(),
                eq.name,
                eq.inputs.len(),
                eq.outputs.len()
            )));
        }
        if init >= ds.len() {
            return Err(CoreError::InvalidData(format!(
                "`{}` has {} samples; the initialisation window of {init} leaves none to score",
                ds.origin(),
                ds.len()
            )));
        }
        Ok(())
    }

    /// Simulates from the start state; the first `init` samples take the measured values
    /// and are not scored.
    pub fn predict(&self, ds: &Dataset, init: usize) -> Result<Prediction> {
        self.check_record(ds, init)?;
        ssm::predict_whole(self, &self.spec.params, ds, init)
    }

    /// The spectral radius of the state Jacobian along the simulation over `ds`, at every
    /// `stride`-th sample. See [`crate::stability`].
    pub(crate) fn recursion_moduli(&self, ds: &Dataset, stride: usize) -> Vec<(usize, f64)> {
        let record = SimRecord::of(ds);
        ssm::recursion_moduli(self, &self.spec.params, &record, (0, ds.len()), stride)
    }

    /// The start state at the base values with zero inputs and outputs (the network's
    /// anchor is read there).
    pub(crate) fn base_start(&self) -> Vec<f64> {
        let values: Vec<f64> = self
            .spec
            .equations
            .parameters
            .iter()
            .map(|p| p.value)
            .collect();
        let vars = self.variables(&values);
        self.compiled
            .starts
            .iter()
            .map(|t| t.value.eval(&vars))
            .collect()
    }

    /// The variable vector with the parameters' `values` and every state, input, term and
    /// measured output zero.
    fn variables(&self, values: &[f64]) -> Vec<f64> {
        let c = &self.compiled;
        let mut vars = vec![0.0; c.first_output() + c.outputs.len()];
        vars[c.first_param()..c.first_output()].copy_from_slice(values);
        vars
    }

    /// Whether a start value reads the record (an input or a measured output at its first
    /// sample), so that a runtime must start the model from data.
    pub fn starts_from_data(&self) -> bool {
        let c = &self.compiled;
        let data =
            |s: usize| (c.n_states..c.n_states + c.n_inputs).contains(&s) || s >= c.first_output();
        c.starts
            .iter()
            .any(|t| t.partials.iter().any(|(s, _)| data(*s)))
    }

    /// The values the network's features read at state `x` and inputs `u`.
    pub(crate) fn feature_values(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
        let nx = self.compiled.n_states;
        for (o, &slot) in out.iter_mut().zip(&self.compiled.features) {
            *o = if slot < nx { x[slot] } else { u[slot - nx] };
        }
    }

    /// Column of the trained vector a parameter slot's derivative goes to, if free.
    #[inline]
    fn param_col(&self, slot: usize) -> Option<usize> {
        self.free_col
            .get(slot - self.compiled.first_param())
            .copied()
            .flatten()
    }

    /// `f` at `vars` into `rates`, and with `jac` its Jacobian (`nx x m`, row-major) with
    /// respect to `[x, u, T, free parameters]`.
    #[inline]
    fn rates(
        &self,
        setup: &EquationSetup,
        vars: &[f64],
        rates: &mut [f64],
        jac: Option<&mut [f64]>,
    ) {
        let c = &self.compiled;
        for (r, d) in rates.iter_mut().zip(&c.derivatives) {
            *r = d.value.eval(vars);
        }
        let Some(jac) = jac else {
            return;
        };
        jac.fill(0.0);
        let m = c.first_param() + self.n_free();
        for (i, d) in c.derivatives.iter().enumerate() {
            self.jacobian_row(setup, d, vars, &mut jac[i * m..(i + 1) * m]);
        }
    }

    /// One term's derivatives at `vars` into `row` (`[x, u, T, free parameters]`).
    #[inline]
    fn jacobian_row(&self, setup: &EquationSetup, term: &Term, vars: &[f64], row: &mut [f64]) {
        let dynamic = self.compiled.first_param();
        for (slot, d) in &term.partials {
            if *slot < dynamic {
                row[*slot] = d.eval(vars);
            } else if let Some(col) = self.param_col(*slot) {
                row[dynamic + col] = d.eval(vars) * setup.chain[col];
            }
        }
    }

    /// One sample from `vars` (`x`, `u` and `T` filled in) into `next`; with `d`, the
    /// derivatives of `next` (`nx x m`, row-major) with respect to `[x, u, T, free]`.
    fn propagate(
        &self,
        setup: &EquationSetup,
        vars: &mut [f64],
        next: &mut [f64],
        d: Option<&mut [f64]>,
        scratch: &mut Scratch,
    ) {
        let c = &self.compiled;
        let (nx, nu, dynamic) = (c.n_states, c.n_inputs, c.first_param());
        let m = dynamic + self.n_free();
        if let Some(z) = &setup.zoh {
            // Gamma's columns: inputs, T, the constant 1 (T's column is zero without a term).
            let nd = nu + 2;
            let held = |k: usize| match k {
                k if k < nu => vars[nx + k],
                k if k == nu => {
                    if c.has_term {
                        vars[nx + nu]
                    } else {
                        0.0
                    }
                }
                _ => 1.0,
            };
            let affine = |phi: &[f64], gamma: &[f64], i: usize| {
                let lin: f64 = (0..nx).map(|k| phi[i * nx + k] * vars[k]).sum();
                lin + (0..nd).map(|k| gamma[i * nd + k] * held(k)).sum::<f64>()
            };
            for (i, n) in next.iter_mut().enumerate() {
                *n = affine(&z.phi, &z.gamma, i);
            }
            if let Some(d) = d {
                for i in 0..nx {
                    let row = &mut d[i * m..(i + 1) * m];
                    row[..nx].copy_from_slice(&z.phi[i * nx..(i + 1) * nx]);
                    row[nx..nx + nu].copy_from_slice(&z.gamma[i * nd..i * nd + nu]);
                    if c.has_term {
                        row[nx + nu] = z.gamma[i * nd + nu];
                    }
                    for (j, (dp, dg)) in z.d_phi.iter().zip(&z.d_gamma).enumerate() {
                        row[dynamic + j] = affine(dp, dg, i);
                    }
                }
            }
            return;
        }
        // Classical Runge-Kutta over `substeps`, its derivatives carried stage by stage:
        // `dk = f_x dx_stage + f_direct`.
        let sens = d.is_some();
        let md = if sens { nx * m } else { 0 };
        let [x, xs, ks, dx, dxs, dks, jac] = scratch.take([nx, nx, 4 * nx, md, md, 4 * md, md]);
        x.copy_from_slice(&vars[..nx]);
        for i in (0..nx).filter(|_| sens) {
            dx[i * m + i] = 1.0;
        }
        const STAGE: [f64; 4] = [0.0, 0.5, 0.5, 1.0];
        const WEIGHT: [f64; 4] = [1.0, 2.0, 2.0, 1.0];
        let h = setup.h;
        for _ in 0..self.spec.equations.substeps {
            for s in 0..4 {
                let a = STAGE[s] * h;
                for i in 0..nx {
                    xs[i] = if s == 0 {
                        x[i]
                    } else {
                        x[i] + a * ks[(s - 1) * nx + i]
                    };
                }
                vars[..nx].copy_from_slice(xs);
                self.rates(
                    setup,
                    vars,
                    &mut ks[s * nx..(s + 1) * nx],
                    sens.then_some(&mut jac[..]),
                );
                if !sens {
                    continue;
                }
                for v in 0..md {
                    dxs[v] = if s == 0 {
                        dx[v]
                    } else {
                        dx[v] + a * dks[(s - 1) * md + v]
                    };
                }
                let dk = &mut dks[s * md..(s + 1) * md];
                for i in 0..nx {
                    let out = &mut dk[i * m..(i + 1) * m];
                    out.copy_from_slice(&jac[i * m..(i + 1) * m]);
                    out[..nx].fill(0.0);
                    for k in 0..nx {
                        let a = jac[i * m + k];
                        if a != 0.0 {
                            for (o, &v) in out.iter_mut().zip(&dxs[k * m..(k + 1) * m]) {
                                *o += a * v;
                            }
                        }
                    }
                }
            }
            for i in 0..nx {
                x[i] += h / 6.0 * (0..4).map(|s| WEIGHT[s] * ks[s * nx + i]).sum::<f64>();
            }
            for v in 0..md {
                dx[v] += h / 6.0 * (0..4).map(|s| WEIGHT[s] * dks[s * md + v]).sum::<f64>();
            }
        }
        next.copy_from_slice(x);
        if let Some(d) = d {
            d.copy_from_slice(dx);
        }
    }

    /// The network term at `(x, u)`; with `grad`, also `dT/dz` (per feature, physical
    /// units) into `dz` and `dT/dw` (less the anchor's) into `dw`.
    fn term(
        &self,
        setup: &EquationSetup,
        params: &[f64],
        x: &[f64],
        u: &[f64],
        grad: Option<(&mut [f64], &mut [f64])>,
        scratch: &mut Scratch,
    ) -> f64 {
        let (Some(n), Some(t)) = (&self.spec.network, &self.spec.equations.network) else {
            return 0.0;
        };
        let topo = &n.topology;
        let weights = &params[self.n_free()..];
        let nf = n.feature_scaling.len();
        let n_grad = if grad.is_some() { topo.n_params() } else { 0 };
        let [z, acts, delta, d_net] =
            scratch.take([nf, topo.n_neurons(), topo.n_neurons(), n_grad]);
        self.feature_values(x, u, z);
        for (v, s) in z.iter_mut().zip(&n.feature_scaling) {
            *v = s.apply(*v);
        }
        net::forward(topo, weights, z, acts);
        let value = t.scale * (acts[topo.n_neurons() - 1] - setup.anchor);
        if let Some((dz, dw)) = grad {
            net::output_gradient(topo, weights, z, acts, 0, delta, d_net);
            net::input_gradient(topo, weights, delta, dz);
            for (g, s) in dz.iter_mut().zip(&n.feature_scaling) {
                *g *= t.scale * s.gain();
            }
            for ((w, &dn), &da) in dw.iter_mut().zip(d_net.iter()).zip(&setup.d_anchor) {
                *w = t.scale * (dn - da);
            }
        }
        value
    }

    /// `next` and, with `jac`, `F_x`, `F_p` and `F_u` of one sample, the network term held.
    #[allow(clippy::too_many_arguments)]
    fn sample(
        &self,
        setup: &EquationSetup,
        params: &[f64],
        x: &[f64],
        u: &[f64],
        next: &mut [f64],
        jac: Option<(&mut [f64], &mut [f64], &mut [f64])>,
        scratch: &mut Scratch,
    ) {
        let c = &self.compiled;
        let (nx, nu, dynamic) = (c.n_states, c.n_inputs, c.first_param());
        let m = dynamic + self.n_free();
        let sens = if jac.is_some() { 1 } else { 0 };
        let (nf, n_net) = (c.features.len(), params.len() - self.n_free());
        let ([vars, d, dz, dw], inner) =
            scratch.take_nested([setup.vars.len(), sens * nx * m, sens * nf, sens * n_net]);
        vars.copy_from_slice(&setup.vars);
        vars[..nx].copy_from_slice(x);
        vars[nx..nx + nu].copy_from_slice(u);
        let Some((fx, fp, fu)) = jac else {
            if c.has_term {
                vars[nx + nu] = self.term(setup, params, x, u, None, inner);
            }
            self.propagate(setup, vars, next, None, inner);
            return;
        };
        if c.has_term {
            vars[nx + nu] = self.term(setup, params, x, u, Some((&mut *dz, &mut *dw)), inner);
        }
        self.propagate(setup, vars, next, Some(&mut *d), inner);
        let np = params.len();
        for i in 0..nx {
            let row = &d[i * m..(i + 1) * m];
            fx[i * nx..(i + 1) * nx].copy_from_slice(&row[..nx]);
            fu[i * nu..(i + 1) * nu].copy_from_slice(&row[nx..nx + nu]);
            let out = &mut fp[i * np..(i + 1) * np];
            out[..self.n_free()].copy_from_slice(&row[dynamic..]);
            if !c.has_term {
                continue;
            }
            // Through the held term: d next / dT times dT/d(x, u, w).
            let g = row[nx + nu];
            for (o, &w) in out[self.n_free()..].iter_mut().zip(dw.iter()) {
                *o = g * w;
            }
            for (&slot, &dzf) in c.features.iter().zip(dz.iter()) {
                if slot < nx {
                    fx[i * nx + slot] += g * dzf;
                } else {
                    fu[i * nu + slot - nx] += g * dzf;
                }
            }
        }
    }
}

impl StateModel for EquationModel {
    type Setup = EquationSetup;

    fn n_states(&self) -> usize {
        self.compiled.n_states
    }
    fn n_inputs(&self) -> usize {
        self.compiled.n_inputs
    }
    fn n_outputs(&self) -> usize {
        self.compiled.outputs.len()
    }
    fn n_params(&self) -> usize {
        self.spec.params.len()
    }
    fn history(&self) -> Option<usize> {
        None
    }

    fn setup(&self, params: &[f64], fs: f64, sensitivities: bool) -> Option<EquationSetup> {
        let c = &self.compiled;
        let values = self.values(params)?;
        let chain: Vec<f64> = self
            .free
            .iter()
            .map(|&i| {
                if self.spec.equations.parameters[i].is_log() {
                    values[i]
                } else {
                    1.0
                }
            })
            .collect();
        let ts = 1.0 / fs;
        let mut setup = EquationSetup {
            vars: self.variables(&values),
            chain,
            h: ts / self.spec.equations.substeps as f64,
            zoh: None,
            anchor: 0.0,
            d_anchor: Vec::new(),
        };
        if let Some(rows) = &c.affine {
            setup.zoh = Some(self.zoh(&setup, rows, ts, sensitivities)?);
        }
        if let Some(n) = &self.spec.network {
            let z: Vec<f64> = n
                .anchor
                .iter()
                .zip(&n.feature_scaling)
                .map(|(&v, s)| s.apply(v))
                .collect();
            (setup.anchor, setup.d_anchor) =
                net::output_at(&n.topology, &params[self.n_free()..], &z, sensitivities);
        }
        Some(setup)
    }

    fn initial(
        &self,
        setup: &EquationSetup,
        params: &[f64],
        u: &[Vec<f64>],
        y: &[Vec<f64>],
        start: usize,
        x0: &mut [f64],
        dx0: Option<&mut [f64]>,
    ) {
        let c = &self.compiled;
        let starts = &c.starts;
        // The record's inputs and measured outputs at its first sample.
        let mut vars = setup.vars.clone();
        for (k, ch) in u.iter().enumerate() {
            vars[c.n_states + k] = ch.get(start).copied().unwrap_or(0.0);
        }
        for (k, ch) in y.iter().enumerate() {
            vars[c.first_output() + k] = ch.get(start).copied().unwrap_or(0.0);
        }
        for (x, t) in x0.iter_mut().zip(starts) {
            *x = t.value.eval(&vars);
        }
        if let Some(d) = dx0 {
            let np = params.len();
            d.fill(0.0);
            let dynamic = self.compiled.first_param();
            let mut row = vec![0.0; dynamic + self.n_free()];
            for (i, t) in starts.iter().enumerate() {
                row.fill(0.0);
                self.jacobian_row(setup, t, &vars, &mut row);
                d[i * np..i * np + self.n_free()].copy_from_slice(&row[dynamic..]);
            }
        }
    }

    fn step(
        &self,
        setup: &EquationSetup,
        params: &[f64],
        x: &[f64],
        u: &[f64],
        next: &mut [f64],
        jac: Option<(&mut [f64], &mut [f64])>,
        scratch: &mut Scratch,
    ) {
        match jac {
            None => self.sample(setup, params, x, u, next, None, scratch),
            Some((fx, fp)) => {
                let ([fu], inner) = scratch.take_nested([self.n_states() * self.n_inputs()]);
                self.sample(setup, params, x, u, next, Some((fx, fp, fu)), inner);
            }
        }
    }

    fn input_jacobian(
        &self,
        setup: &EquationSetup,
        params: &[f64],
        x: &[f64],
        u: &[f64],
        fu: &mut [f64],
        scratch: &mut Scratch,
    ) {
        let nx = self.n_states();
        let (mut next, mut fx, mut fp) = (
            vec![0.0; nx],
            vec![0.0; nx * nx],
            vec![0.0; nx * params.len()],
        );
        self.sample(
            setup,
            params,
            x,
            u,
            &mut next,
            Some((&mut fx, &mut fp, fu)),
            scratch,
        );
    }

    fn output(
        &self,
        setup: &EquationSetup,
        params: &[f64],
        x: &[f64],
        y: &mut [f64],
        jac: Option<(&mut [f64], &mut [f64])>,
        scratch: &mut Scratch,
    ) {
        let c = &self.compiled;
        let nx = c.n_states;
        let [vars] = scratch.take([setup.vars.len()]);
        vars.copy_from_slice(&setup.vars);
        vars[..nx].copy_from_slice(x);
        let vars = &*vars;
        for (v, t) in y.iter_mut().zip(&c.outputs) {
            *v = t.value.eval(vars);
        }
        let Some((hx, hp)) = jac else {
            return;
        };
        let np = params.len();
        let first_param = c.first_param();
        hx.fill(0.0);
        hp.fill(0.0);
        for (k, t) in c.outputs.iter().enumerate() {
            for (slot, d) in &t.partials {
                if *slot < nx {
                    hx[k * nx + slot] = d.eval(vars);
                } else if *slot >= first_param {
                    if let Some(col) = self.param_col(*slot) {
                        hp[k * np + col] = d.eval(vars) * setup.chain[col];
                    }
                }
            }
        }
    }
}

impl EquationModel {
    /// `exp([[A, B], [0, 0]] Ts)` with `B`'s columns `[u, T, 1]`, and its derivatives.
    fn zoh(
        &self,
        setup: &EquationSetup,
        rows: &[Vec<(usize, Term)>],
        ts: f64,
        sensitivities: bool,
    ) -> Option<Zoh> {
        let c = &self.compiled;
        let (nx, nu) = (c.n_states, c.n_inputs);
        let nd = nu + 2;
        let n = nx + nd;
        // A coefficient's slot (a state, an input or T) is its column of `[[A, B], [0, 0]]`.
        let vars = &setup.vars;
        let n_free = self.n_free();
        let mut m = vec![0.0; n * n];
        let mut dms = vec![vec![0.0; n * n]; if sensitivities { n_free } else { 0 }];
        for (i, row) in rows.iter().enumerate() {
            for (slot, coef) in row {
                m[i * n + *slot] = coef.value.eval(vars) * ts;
                for (s, d) in coef.partials.iter().filter(|_| sensitivities) {
                    if let Some(j) = self.param_col(*s) {
                        dms[j][i * n + *slot] = d.eval(vars) * setup.chain[j] * ts;
                    }
                }
            }
            // The constant column: f at zero states, inputs and T.
            let f = &c.derivatives[i];
            m[i * n + nx + nu + 1] = f.value.eval(vars) * ts;
            for (s, d) in f.partials.iter().filter(|_| sensitivities) {
                if *s >= c.first_param() {
                    if let Some(j) = self.param_col(*s) {
                        dms[j][i * n + nx + nu + 1] = d.eval(vars) * setup.chain[j] * ts;
                    }
                }
            }
        }
        if m.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let e = expm_rows(&m, n);
        let mut all = if sensitivities {
            expm_derivatives(&m, &dms, n)
        } else {
            Vec::new()
        };
        let split = |e: &[f64]| {
            let mut phi = vec![0.0; nx * nx];
            let mut gamma = vec![0.0; nx * nd];
            for i in 0..nx {
                phi[i * nx..(i + 1) * nx].copy_from_slice(&e[i * n..i * n + nx]);
                gamma[i * nd..(i + 1) * nd].copy_from_slice(&e[i * n + nx..(i + 1) * n]);
            }
            (phi, gamma)
        };
        let (phi, gamma) = split(&e);
        let (d_phi, d_gamma) = all.drain(..).map(|d| split(&d)).unzip();
        Some(Zoh {
            phi,
            gamma,
            d_phi,
            d_gamma,
        })
    }
}
