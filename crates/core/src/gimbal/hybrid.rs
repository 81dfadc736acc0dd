//! The hybrid model: the thesis's traditional linear model with a network torque inside
//! its torque balance,
//! `J domega/dt = K I - Ks theta - c omega + bias + T_nn(I, theta, omega, u)`.
//!
//! Each sample is integrated exactly for the linear part with the network torque held over
//! the sample (exponential Euler): `x(n+1) = Phi x(n) + Gamma [u, 1] + gamma_T T_nn(n)`,
//! where `gamma_T` is the zero-order-hold response to a unit torque. With the network's
//! output weights at zero this is, bit for bit, the physics model's own simulation.
//!
//! Without a network it is the physics model with free parameters: the grey-box fit
//! trains exactly that, through the same simulation-error problem.
//!
//! The network torque is anchored at rest: `T_nn = s (net(z) - net(z_rest))`, so the rest
//! state (angle `bias / Ks`, all else zero, no input) stays an equilibrium and a record
//! that starts at rest starts the model at rest. The free physical parameters are stored
//! as logarithms of their ratio to the starting values, so weight decay on the whole
//! vector is a prior towards the starting physics and towards a zero network.

use super::fit_param::FitParam;
use super::linear::{check_gimbal_record, rest_state, Discrete, N_STATES, OUTPUT};
use super::GimbalParams;
use crate::dataset::Dataset;
use crate::error::{CoreError, Result};
use crate::net::{self, Topology};
use crate::prediction::Prediction;
use crate::scaling::MinMax;
use crate::ssm::{self, Scratch, SimRecord, StateModel};
use serde::{Deserialize, Serialize};

/// A quantity the network torque may see. The gyro states are a sensor, not a cause of
/// torque, so they are not offered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Feature {
    /// Coil current (A).
    Current,
    /// Gimbal angle (rad).
    Angle,
    /// Gimbal rate (rad/s).
    Rate,
    /// Input voltage (V).
    Input,
}

impl Feature {
    /// Every feature, in state order with the input last.
    pub const ALL: [Feature; 4] = [
        Feature::Current,
        Feature::Angle,
        Feature::Rate,
        Feature::Input,
    ];

    /// Torques of mechanical origin (stops, friction, cable) depend on angle and rate:
    /// the default. With the current or the input, the network can also imitate the motor's
    /// `K I`, and the torque constant is no longer identified.
    pub const MECHANICAL: [Feature; 2] = [Feature::Angle, Feature::Rate];

    /// The kebab-case name used in settings, files and messages.
    pub fn name(self) -> &'static str {
        match self {
            Feature::Current => "current",
            Feature::Angle => "angle",
            Feature::Rate => "rate",
            Feature::Input => "input",
        }
    }

    /// The state this feature reads, or `None` for the input.
    pub fn state(self) -> Option<usize> {
        match self {
            Feature::Current => Some(0),
            Feature::Angle => Some(1),
            Feature::Rate => Some(2),
            Feature::Input => None,
        }
    }

    pub(crate) fn value(self, x: &[f64], u: f64) -> f64 {
        self.state().map_or(u, |k| x[k])
    }
}

impl std::str::FromStr for Feature {
    type Err = CoreError;
    fn from_str(s: &str) -> Result<Self> {
        let s = s.trim().to_ascii_lowercase();
        Feature::ALL
            .into_iter()
            .find(|f| f.name() == s)
            .ok_or_else(|| {
                CoreError::setting(
                    "features",
                    format!(
                        "unknown feature `{s}`; choose from {}",
                        Feature::ALL.map(Feature::name).join(", ")
                    ),
                )
            })
    }
}

/// A hybrid model. Deserialising re-checks every size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "HybridSpec", into = "HybridSpec")]
pub struct Hybrid {
    spec: HybridSpec,
}

/// The stored form of a [`Hybrid`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HybridSpec {
    /// The physical parameters the training started from; the free ones move by a factor
    /// `exp(params[i])`, the bias (which may have either sign) by adding `params[i]` N m.
    pub physics: GimbalParams,
    /// The physical parameters trained, in the order of the first `params`.
    pub free: Vec<FitParam>,
    /// What the network sees, in order.
    pub features: Vec<Feature>,
    /// Network from the scaled features to one (scaled) torque; `None` for the physics
    /// model alone (the grey-box fit).
    #[serde(default)]
    pub topology: Option<Topology>,
    /// Min-max scaling of each feature.
    pub feature_scaling: Vec<MinMax>,
    /// Torque of one unit of network output (N m).
    pub torque_scale: f64,
    /// Log ratios of the free physical parameters (the bias: its offset), then the
    /// network's weights.
    pub params: Vec<f64>,
}

impl HybridSetup {
    /// The state at rest with zero input, where the network's torque is anchored at zero.
    pub fn rest(&self) -> &[f64; N_STATES] {
        &self.rest
    }
}

impl TryFrom<HybridSpec> for Hybrid {
    type Error = CoreError;
    fn try_from(spec: HybridSpec) -> Result<Self> {
        Hybrid::new(spec)
    }
}

impl From<Hybrid> for HybridSpec {
    fn from(h: Hybrid) -> Self {
        h.spec
    }
}

/// A [`Hybrid`] discretised at a sample rate ([`Hybrid::discretised`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Discretised {
    /// The physics model with the trained parameters.
    pub model: Discrete,
    /// The state after one sample of a unit torque from the zero state.
    pub torque: [f64; N_STATES],
    /// The rest state.
    pub rest: [f64; N_STATES],
    /// The network's output at rest, which the torque is measured from.
    pub anchor: f64,
    /// The network's weights.
    pub weights: Vec<f64>,
}

/// What one parameter vector gives at one sample rate.
pub struct HybridSetup {
    model: Discrete,
    /// `gamma_T`: the state after one sample of a unit torque from the zero state.
    torque: [f64; N_STATES],
    /// Per free physical parameter, derivatives (with respect to its log ratio) of `model`
    /// and `torque`.
    d_model: Vec<Discrete>,
    d_torque: Vec<[f64; N_STATES]>,
    rest: [f64; N_STATES],
    /// Per free physical parameter, the derivative of the rest state.
    d_rest: Vec<[f64; N_STATES]>,
    /// `net(z_rest)` and its gradient with respect to the network's weights.
    anchor: f64,
    d_anchor: Vec<f64>,
}

impl Hybrid {
    /// Checks the sizes and that the physics is physical. With a network, the spring and
    /// the bias set the rest angle the network is anchored at, so they cannot be free.
    pub fn new(spec: HybridSpec) -> Result<Self> {
        spec.physics.validate()?;
        let bad = |f: &str, why: String| Err(CoreError::setting(f, why));
        let mut sorted = spec.free.clone();
        sorted.sort_by_key(|f| FitParam::ALL.iter().position(|a| a == f));
        sorted.dedup();
        if sorted.len() != spec.free.len() {
            return bad("free", "a parameter is named twice".into());
        }
        match &spec.topology {
            Some(topology) => {
                if let Some(f) = spec
                    .free
                    .iter()
                    .find(|f| matches!(f, FitParam::Spring | FitParam::Bias))
                {
                    return bad(
                        "free",
                        format!(
                            "`{}` sets the rest angle the network torque is anchored at; fix it (the torque-angle test gives it)",
                            f.name()
                        ),
                    );
                }
                if spec.features.is_empty() {
                    return bad(
                        "features",
                        "the network torque needs at least one feature".into(),
                    );
                }
                if topology.n_inputs() != spec.features.len() || topology.n_outputs() != 1 {
                    return bad(
                        "topology",
                        format!(
                            "the network maps the {} features to one torque",
                            spec.features.len()
                        ),
                    );
                }
            }
            None if !spec.features.is_empty() => {
                return bad("features", "features need a network to read them".into());
            }
            None => {}
        }
        if spec.feature_scaling.len() != spec.features.len()
            || !spec.feature_scaling.iter().all(MinMax::is_finite)
        {
            return bad(
                "feature_scaling",
                "one finite min-max scaling per feature is needed".into(),
            );
        }
        if !(spec.torque_scale.is_finite() && spec.torque_scale > 0.0) {
            return bad("torque_scale", "must be a positive number".into());
        }
        let n = spec.free.len() + spec.topology.as_ref().map_or(0, Topology::n_params);
        if spec.params.len() != n {
            return bad(
                "params",
                format!("{} parameters for a model that has {n}", spec.params.len()),
            );
        }
        if spec.params.iter().any(|p| !p.is_finite()) {
            return bad("params", "a parameter is not finite".into());
        }
        let h = Hybrid { spec };
        h.physics_at(&h.spec.params).validate()?;
        Ok(h)
    }

    /// The physics model alone, its `free` parameters (in [`FitParam::ALL`] order) at
    /// `physics`: the state model the grey-box fit trains.
    pub fn physics_only(physics: GimbalParams, free: Vec<FitParam>) -> Result<Self> {
        Hybrid::new(HybridSpec {
            physics,
            params: vec![0.0; free.len()],
            free,
            features: Vec::new(),
            topology: None,
            feature_scaling: Vec::new(),
            torque_scale: 1.0,
        })
    }

    /// The stored form: starting physics, free parameters, features, network and parameters.
    pub fn spec(&self) -> &HybridSpec {
        &self.spec
    }

    /// The trained vector: log ratios of the free physical parameters (the bias: its offset in
    /// N m), then the network's weights.
    pub fn params(&self) -> &[f64] {
        &self.spec.params
    }

    /// The same model with other parameters (as training produces).
    pub fn with_params(&self, params: Vec<f64>) -> Result<Self> {
        Hybrid::new(HybridSpec {
            params,
            ..self.spec.clone()
        })
    }

    /// The same model with its present physics as the base: the log ratios start at zero
    /// again (and weight decay pulls towards these values).
    pub fn rebased(&self) -> Result<Self> {
        let mut params = self.spec.params.clone();
        params[..self.n_free()].fill(0.0);
        Hybrid::new(HybridSpec {
            physics: self.physics(),
            params,
            ..self.spec.clone()
        })
    }

    /// The physical parameters the model holds now.
    pub fn physics(&self) -> GimbalParams {
        self.physics_at(&self.spec.params)
    }

    fn physics_at(&self, params: &[f64]) -> GimbalParams {
        let mut p = self.spec.physics;
        for (&f, &t) in self.spec.free.iter().zip(params) {
            let slot = f.slot(&mut p);
            if f.is_log() {
                *slot *= t.exp();
            } else {
                *slot += t;
            }
        }
        p
    }

    fn n_free(&self) -> usize {
        self.spec.free.len()
    }

    /// The model as it steps at `fs`, for runtimes outside this crate (the C export): one
    /// sample is `x+ = Phi x + Gamma [u, 1] + torque T`, `T = torque_scale (net(z) - anchor)`
    /// with `z` the scaled features of `x` and `u`; it starts at `rest`. `None` where the
    /// trained physical parameters are unphysical.
    pub fn discretised(&self, fs: f64) -> Option<Discretised> {
        let s = self.setup(&self.spec.params, fs, false)?;
        Some(Discretised {
            model: s.model,
            torque: s.torque,
            rest: s.rest,
            anchor: s.anchor,
            weights: self.spec.params[self.n_free()..].to_vec(),
        })
    }

    /// Scaled features of state `x` and input `u`.
    fn features(&self, x: &[f64], u: f64, z: &mut [f64]) {
        for ((z, f), s) in z
            .iter_mut()
            .zip(&self.spec.features)
            .zip(&self.spec.feature_scaling)
        {
            *z = s.apply(f.value(x, u));
        }
    }

    /// The free physical parameters' columns of `F_p` (`fp`, `N_STATES x np`, row-major):
    /// `dPhi x + dGamma [u, 1] + d(gamma_T) T` for the network torque `torque` held over the
    /// sample.
    fn physics_rows(
        &self,
        setup: &HybridSetup,
        x: &[f64; N_STATES],
        u: f64,
        torque: f64,
        np: usize,
        fp: &mut [f64],
    ) {
        for k in 0..N_STATES {
            let row = &mut fp[k * np..(k + 1) * np];
            for (i, dm) in setup.d_model.iter().enumerate() {
                let lin = dm.phi[k * N_STATES..(k + 1) * N_STATES]
                    .iter()
                    .zip(x)
                    .map(|(a, b)| a * b)
                    .sum::<f64>()
                    + dm.gamma[k * 2] * u
                    + dm.gamma[k * 2 + 1];
                row[i] = lin + setup.d_torque.get(i).map_or(0.0, |dg| dg[k] * torque);
            }
        }
    }

    /// Simulates from rest; the first `init` samples take the measured values and are not
    /// scored, as for the physics model.
    pub fn predict(&self, ds: &Dataset, init: usize) -> Result<Prediction> {
        check_gimbal_record(ds, init)?;
        ssm::predict_whole(self, &self.spec.params, ds, init)
    }

    /// The spectral radius of the state Jacobian along the simulation from rest over `ds`,
    /// at every `stride`-th sample. See [`crate::stability`].
    pub(crate) fn recursion_moduli(&self, ds: &Dataset, stride: usize) -> Vec<(usize, f64)> {
        let record = SimRecord::of(ds);
        ssm::recursion_moduli(self, &self.spec.params, &record, (0, ds.len()), stride)
    }
}

impl StateModel for Hybrid {
    type Setup = HybridSetup;

    fn n_states(&self) -> usize {
        N_STATES
    }
    fn n_inputs(&self) -> usize {
        1
    }
    fn n_outputs(&self) -> usize {
        1
    }
    fn n_params(&self) -> usize {
        self.spec.params.len()
    }
    fn history(&self) -> Option<usize> {
        None
    }

    fn setup(&self, params: &[f64], fs: f64, sensitivities: bool) -> Option<HybridSetup> {
        let p = self.physics_at(params);
        p.validate().ok()?;
        let free = &self.spec.free;
        // d(value)/d(parameter): the value itself for a log ratio, 1 for the bias offset.
        let chain = |i: usize| {
            if free[i].is_log() {
                free[i].get(&p)
            } else {
                1.0
            }
        };
        let scaled = |i: usize, m: Discrete| Discrete {
            phi: m.phi.map(|v| v * chain(i)),
            gamma: m.gamma.map(|v| v * chain(i)),
        };
        let derivatives: Vec<_> = if sensitivities {
            free.iter().map(|f| f.derivative(&p)).collect()
        } else {
            Vec::new()
        };
        let d_ab: Vec<_> = derivatives.iter().map(|(d, _)| *d).collect();
        let (model, d_model) = if sensitivities {
            let (model, d_model) = Discrete::with_derivatives(&p, fs, &d_ab);
            let d_model = d_model
                .into_iter()
                .enumerate()
                .map(|(i, m)| scaled(i, m))
                .collect();
            (model, d_model)
        } else {
            (Discrete::new(&p, fs), Vec::new())
        };
        let d_rest = derivatives
            .iter()
            .enumerate()
            .map(|(i, (_, dx0))| dx0.map(|v| v * chain(i)))
            .collect();
        let rest = rest_state(&p);
        let mut setup = HybridSetup {
            model,
            torque: [0.0; N_STATES],
            d_model,
            d_torque: Vec::new(),
            rest,
            d_rest,
            anchor: 0.0,
            d_anchor: Vec::new(),
        };
        let Some(topo) = &self.spec.topology else {
            return Some(setup);
        };
        // With a unit bias, the bias column of Gamma is the response to a unit torque.
        let unit = GimbalParams {
            bias_torque: 1.0,
            ..p
        };
        let unit_model = if sensitivities {
            // Derivatives at the unit bias: the bias enters B's derivatives.
            let d_ab: Vec<_> = free.iter().map(|f| f.derivative(&unit).0).collect();
            let (unit_model, d_unit) = Discrete::with_derivatives(&unit, fs, &d_ab);
            setup.d_torque = d_unit
                .into_iter()
                .enumerate()
                .map(|(i, m)| std::array::from_fn(|k| m.gamma[k * 2 + 1] * chain(i)))
                .collect();
            unit_model
        } else {
            Discrete::new(&unit, fs)
        };
        setup.torque = std::array::from_fn(|k| unit_model.gamma[k * 2 + 1]);
        let mut z = vec![0.0; self.spec.features.len()];
        self.features(&rest, 0.0, &mut z);
        (setup.anchor, setup.d_anchor) =
            net::output_at(topo, &params[self.n_free()..], &z, sensitivities);
        Some(setup)
    }

    fn initial(
        &self,
        setup: &HybridSetup,
        params: &[f64],
        _u: &[Vec<f64>],
        _y: &[Vec<f64>],
        _start: usize,
        x0: &mut [f64],
        dx0: Option<&mut [f64]>,
    ) {
        x0.copy_from_slice(&setup.rest);
        // The rest angle moves with the spring and the bias (free only without a network).
        if let Some(d) = dx0 {
            let np = params.len();
            d.fill(0.0);
            for (i, dr) in setup.d_rest.iter().enumerate() {
                for (k, v) in dr.iter().enumerate() {
                    d[k * np + i] = *v;
                }
            }
        }
    }

    #[inline(always)]
    fn step(
        &self,
        setup: &HybridSetup,
        params: &[f64],
        x: &[f64],
        u: &[f64],
        next: &mut [f64],
        jac: Option<(&mut [f64], &mut [f64])>,
        scratch: &mut Scratch,
    ) {
        let x: &[f64; N_STATES] = x.try_into().expect("five states");
        let linear = setup.model.step(x, u[0], 1.0);
        let Some(topo) = &self.spec.topology else {
            next.copy_from_slice(&linear);
            if let Some((fx, fp)) = jac {
                fx.copy_from_slice(&setup.model.phi);
                self.physics_rows(setup, x, u[0], 0.0, params.len(), fp);
            }
            return;
        };
        let nf = self.n_free();
        let weights = &params[nf..];
        let scale = self.spec.torque_scale;
        let mut z = [0.0; Feature::ALL.len()];
        let z = &mut z[..self.spec.features.len()];
        self.features(x, u[0], z);
        let n_grad = if jac.is_some() { topo.n_params() } else { 0 };
        let [acts, delta, d_net, _] = scratch.take([topo.n_neurons(), topo.n_neurons(), n_grad, 0]);
        net::forward(topo, weights, z, acts);
        let torque = scale * (acts[topo.n_neurons() - 1] - setup.anchor);
        for k in 0..N_STATES {
            next[k] = linear[k] + setup.torque[k] * torque;
        }
        let Some((fx, fp)) = jac else {
            return;
        };
        let np = params.len();
        net::output_gradient(topo, weights, z, acts, 0, delta, d_net);
        let mut dz = [0.0; Feature::ALL.len()];
        let dz = &mut dz[..z.len()];
        net::input_gradient(topo, weights, delta, dz);
        // F_x = Phi + gamma_T dT/dx, through the features that read a state.
        fx.copy_from_slice(&setup.model.phi);
        let s = &self.spec.feature_scaling;
        for (f, feature) in self.spec.features.iter().enumerate() {
            let Some(state) = feature.state() else {
                continue;
            };
            let dt_dx = scale * dz[f] / s[f].unit();
            for k in 0..N_STATES {
                fx[k * N_STATES + state] += setup.torque[k] * dt_dx;
            }
        }
        self.physics_rows(setup, x, u[0], torque, np, fp);
        for k in 0..N_STATES {
            let row = &mut fp[k * np..(k + 1) * np];
            let g = setup.torque[k] * scale;
            for ((r, &dn), &da) in row[nf..].iter_mut().zip(d_net.iter()).zip(&setup.d_anchor) {
                *r = g * (dn - da);
            }
        }
    }

    /// `F_u = gamma_u + gamma_T dT/du`, through the feature that reads the input.
    fn input_jacobian(
        &self,
        setup: &HybridSetup,
        params: &[f64],
        x: &[f64],
        u: &[f64],
        fu: &mut [f64],
        scratch: &mut Scratch,
    ) {
        for (k, f) in fu.iter_mut().enumerate() {
            *f = setup.model.gamma[k * 2];
        }
        let (Some(topo), Some(f)) = (
            &self.spec.topology,
            self.spec.features.iter().position(|f| f.state().is_none()),
        ) else {
            return;
        };
        let weights = &params[self.n_free()..];
        let mut z = [0.0; Feature::ALL.len()];
        let z = &mut z[..self.spec.features.len()];
        self.features(x, u[0], z);
        let n = topo.n_neurons();
        let [acts, delta, d_net, dz] = scratch.take([n, n, topo.n_params(), z.len()]);
        net::forward(topo, weights, z, acts);
        net::output_gradient(topo, weights, z, acts, 0, delta, d_net);
        net::input_gradient(topo, weights, delta, dz);
        let dt_du = self.spec.torque_scale * dz[f] * self.spec.feature_scaling[f].gain();
        for (fk, tk) in fu.iter_mut().zip(&setup.torque) {
            *fk += tk * dt_du;
        }
    }

    #[inline]
    fn output(
        &self,
        _setup: &HybridSetup,
        _params: &[f64],
        x: &[f64],
        y: &mut [f64],
        jac: Option<(&mut [f64], &mut [f64])>,
        _scratch: &mut Scratch,
    ) {
        y[0] = x[OUTPUT];
        if let Some((hx, hp)) = jac {
            hx.fill(0.0);
            hx[OUTPUT] = 1.0;
            hp.fill(0.0);
        }
    }
}
