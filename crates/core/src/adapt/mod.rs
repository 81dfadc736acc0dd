//! Online adaptation: a trained model follows a plant that changes in service (a payload
//! swap changes the inertia, temperature the friction), sample by sample as on the device.
//!
//! Three methods ([`Method`]), each an [`Adapter`] that is given one sample at a time:
//! - [`Rls`]: recursive least squares with forgetting on what is linear in its parameters,
//!   a network's output layer (all of a linear model);
//! - [`Ekf`]: an extended Kalman filter on a state model's state and chosen parameters (the
//!   physics and hybrid models' physical parameters);
//! - [`LmWindow`]: Levenberg-Marquardt on a sliding window, as the thesis suggests
//!   (chapter 6), for comparison.
//!
//! Every adapter predicts sample `n` from the data before it, then learns from it, and can
//! look `k` samples ahead with its present parameters.

mod ekf;
mod rls;
mod window;

pub use ekf::{Ekf, EkfDesign, QUIET};
pub use rls::Rls;
pub use window::LmWindow;

use crate::dataset::Dataset;
use crate::error::{CoreError, Result};
use crate::gimbal::hybrid::HybridSetup;
use crate::gimbal::linear::OUTPUT;
use crate::gimbal::{FitParam, Hybrid};
use crate::model::Model;
use crate::ssm::{Scratch, StateModel};
use serde::{Deserialize, Serialize};

/// Whether a state has diverged: not finite, or past what a simulation counts as bounded.
fn diverged(state: &[f64]) -> bool {
    !crate::ssm::bounded(state)
}

/// Makes the `n x n` row-major `p` exactly symmetric (the mean of each pair), as a
/// covariance update's rounding leaves it not quite.
fn symmetrise(p: &mut [f64], n: usize) {
    for i in 0..n {
        for j in 0..i {
            let m = 0.5 * (p[i * n + j] + p[j * n + i]);
            p[i * n + j] = m;
            p[j * n + i] = m;
        }
    }
}

/// A state model's prediction `inputs.len()` samples past its present state `x` (the state
/// of the next sample), stepping with each input but the last: [`Adapter::ahead`] of the
/// physics and hybrid adapters.
fn state_ahead(
    model: &Hybrid,
    setup: &HybridSetup,
    params: &[f64],
    x: &[f64],
    inputs: &[&[f64]],
) -> Vec<f64> {
    let mut x = x.to_vec();
    let mut next = vec![0.0; x.len()];
    let mut scratch = Scratch::default();
    for u in &inputs[..inputs.len().saturating_sub(1)] {
        model.step(setup, params, &x, u, &mut next, None, &mut scratch);
        std::mem::swap(&mut x, &mut next);
    }
    vec![x[OUTPUT]]
}

/// How the model adapts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Recursive least squares on a network's output layer.
    Rls,
    /// Extended Kalman filter on a physics or hybrid model's state and physical parameters.
    Ekf,
    /// Levenberg-Marquardt on a sliding window.
    LmWindow,
}

impl Method {
    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Method::Rls => "rls",
            Method::Ekf => "ekf",
            Method::LmWindow => "lm-window",
        }
    }
}

/// Settings of an adaptation run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdaptSettings {
    /// The method.
    pub method: Method,
    /// Forgetting factor in (0, 1]: information older than `1 / (1 - forgetting)` samples
    /// fades (rls, ekf: on the parameters' covariance).
    pub forgetting: f64,
    /// The physical parameters a physics or hybrid model adapts (ekf, lm-window).
    pub params: Vec<FitParam>,
    /// Standard deviation of the measurement noise in the output's units (ekf); `None`
    /// estimates it from the model's error over the first [`AdaptSettings::window`].
    pub noise: Option<f64>,
    /// Samples of the sliding window (lm-window) and of the noise estimate (ekf).
    pub window: usize,
    /// Samples between two window fits (lm-window).
    pub every: usize,
    /// LM iterations per window fit (lm-window).
    pub iterations: usize,
}

impl Default for AdaptSettings {
    fn default() -> Self {
        AdaptSettings {
            method: Method::Ekf,
            forgetting: 0.9995,
            params: vec![FitParam::Inertia],
            noise: None,
            window: 2500,
            every: 250,
            iterations: 3,
        }
    }
}

impl AdaptSettings {
    /// Refuses settings no adaptation can run with; errors name the field.
    pub fn check(&self) -> Result<()> {
        let bad = |f: &str, why: &str| Err(CoreError::setting(f, why.to_string()));
        if !(self.forgetting > 0.0 && self.forgetting <= 1.0) {
            return bad("forgetting", "must be in (0, 1]");
        }
        if self.noise.is_some_and(|s| !(s.is_finite() && s > 0.0)) {
            return bad("noise", "must be a positive number");
        }
        if self.window < 10 {
            return bad("window", "must be at least 10 samples");
        }
        if self.every == 0 || self.iterations == 0 {
            return bad(
                "every",
                "window fits need a period and iterations of at least 1",
            );
        }
        if matches!(self.method, Method::Ekf | Method::LmWindow) && self.params.is_empty() {
            return bad("params", "name at least one physical parameter to adapt");
        }
        Ok(())
    }
}

/// A model that learns while it runs.
pub trait Adapter {
    /// The first sample it predicts (a network needs its delays filled).
    fn first(&self) -> usize;
    /// Gives sample `n`: returns the prediction of `y(n)` from the samples before it (and
    /// `u(n)`), then learns from `y(n)`. Samples must come in order, from 0.
    fn update(&mut self, u: &[f64], y: &[f64]) -> Vec<f64>;
    /// After [`Adapter::update`] of sample `n`: the prediction of `y(n + k)` for
    /// `k = inputs.len()` with the present parameters, from the data up to `n` and the
    /// inputs `u(n + 1) ..= u(n + k)`, one slice of channels per sample.
    fn ahead(&self, inputs: &[&[f64]]) -> Vec<f64>;
    /// Names of the parameters [`Adapter::values`] reports.
    fn names(&self) -> Vec<String>;
    /// The present values of the tracked parameters (physical units for physical ones).
    fn values(&self) -> Vec<f64>;
    /// The model with the present parameters.
    fn model(&self) -> Result<Model>;
    /// How many times a guard acted (a state reset after divergence, a step refused).
    fn guard_events(&self) -> usize;
}

/// The adapter `settings.method` builds for `model` at sample rate `fs`, for a record
/// `calibration` (the start of the data) the noise estimate may read.
pub fn adapter(
    model: &Model,
    settings: &AdaptSettings,
    fs: f64,
    calibration: &Dataset,
) -> Result<Box<dyn Adapter>> {
    settings.check()?;
    let refuse = |why: String| Err(CoreError::setting("method", why));
    match (settings.method, model) {
        (Method::Rls, Model::Neural(m)) => Ok(Box::new(Rls::new(m, settings.forgetting)?)),
        (Method::LmWindow, Model::Neural(m)) => Ok(Box::new(LmWindow::neural(m, settings)?)),
        (Method::Ekf, Model::Physics(_) | Model::Hybrid(_)) => {
            let noise = match settings.noise {
                Some(s) => s,
                None => noise_estimate(model, calibration, settings.window)?,
            };
            Ok(Box::new(ekf(model, settings, fs, noise)?))
        }
        (Method::LmWindow, Model::Physics(_) | Model::Hybrid(_)) => {
            let hybrid = adaptable(model, &settings.params)?;
            let physics = matches!(model, Model::Physics(_));
            Ok(Box::new(LmWindow::hybrid(hybrid, settings, fs, physics)?))
        }
        (Method::Rls, _) => refuse(format!(
            "rls adapts a network's output layer (ff, ftdnn, narx, narx-sp), not a {} model; use ekf or lm-window",
            family(model)
        )),
        (Method::Ekf, Model::Neural(_)) => refuse(
            "ekf adapts a physics or hybrid model's physical parameters; use rls or lm-window for a network".into(),
        ),
        _ => refuse(format!("a {} model does not adapt yet", family(model))),
    }
}

/// The EKF of a physics or hybrid `model` at `fs` with measurement noise `noise` (standard
/// deviation in the output's units), adapting `settings.params`.
pub fn ekf(model: &Model, settings: &AdaptSettings, fs: f64, noise: f64) -> Result<Ekf> {
    settings.check()?;
    if !matches!(model, Model::Physics(_) | Model::Hybrid(_)) {
        return Err(CoreError::setting(
            "method",
            "ekf adapts a physics or hybrid model's physical parameters",
        ));
    }
    if !(noise.is_finite() && noise > 0.0) {
        return Err(CoreError::setting("noise", "must be a positive number"));
    }
    let physics = matches!(model, Model::Physics(_));
    Ekf::new(
        adaptable(model, &settings.params)?,
        settings,
        fs,
        noise,
        physics,
    )
}

fn family(model: &Model) -> &'static str {
    match model {
        Model::Neural(_) => "network",
        Model::Physics(_) => "physics",
        Model::Hybrid(_) => "hybrid",
        Model::NeuralSs(_) => "neural-ss",
        Model::Equations(_) => "equations",
    }
}

/// The model as a hybrid whose free parameters are `params`, at log ratio 0 (offset 0 for
/// the bias) from its present physics: the parameters adaptation moves come first.
fn adaptable(model: &Model, params: &[FitParam]) -> Result<Hybrid> {
    let (physics, base) = match model {
        Model::Physics(m) => (*m.params(), None),
        Model::Hybrid(h) => (h.physics(), Some(h)),
        _ => unreachable!("only physics and hybrid models reach here"),
    };
    let Some(h) = base else {
        return Hybrid::physics_only(physics, params.to_vec());
    };
    let weights = &h.params()[h.spec().free.len()..];
    let mut spec = h.spec().clone();
    spec.physics = physics;
    spec.free = params.to_vec();
    spec.params = std::iter::repeat_n(0.0, params.len())
        .chain(weights.iter().copied())
        .collect();
    Hybrid::new(spec).map_err(|e| CoreError::setting("params", e.to_string()))
}

/// The RMS of the frozen model's error over the first `window` samples of `ds`: the noise a
/// filter should expect from the measurement and the model's own mismatch together.
pub fn noise_estimate(model: &Model, ds: &Dataset, window: usize) -> Result<f64> {
    let part = ds.slice(0..window.min(ds.len()))?;
    let m = model.evaluate(&part, model.default_mode(), 0)?;
    let rms = m[0].mse.sqrt();
    if rms.is_finite() && rms > 0.0 {
        Ok(rms)
    } else {
        Err(CoreError::setting(
            "noise",
            format!("the model's error over the first {window} samples is {rms}: give --noise"),
        ))
    }
}

/// What an adaptation run gives: per sample the one-step and k-step predictions, and the
/// parameters every `stride` samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Adaptation {
    /// One-step predictions per output channel; samples before `first` hold the measurement.
    pub one_step: Vec<Vec<f64>>,
    /// With a horizon `k`, the `k`-step predictions per output channel, each made `k`
    /// samples before with the parameters of then; samples before `first + k` hold the
    /// measurement.
    pub ahead: Option<(usize, Vec<Vec<f64>>)>,
    /// The first predicted sample.
    pub first: usize,
    /// The tracked parameters' names.
    pub names: Vec<String>,
    /// `(sample, values)` every `stride` samples from sample 0, and after the last.
    pub trajectory: Vec<(usize, Vec<f64>)>,
    /// How many times a guard acted.
    pub guard_events: usize,
}

/// Runs `adapter` over `ds` sample by sample. With `horizon`, also the predictions that
/// many samples ahead; `stride` is the period of the parameter trajectory.
pub fn run(
    adapter: &mut dyn Adapter,
    ds: &Dataset,
    horizon: Option<usize>,
    stride: usize,
) -> Adaptation {
    let n = ds.len();
    let inputs: Vec<Vec<f64>> = (0..n)
        .map(|i| ds.inputs().iter().map(|c| c.data[i]).collect())
        .collect();
    let outputs: Vec<Vec<f64>> = ds.outputs().iter().map(|c| c.data.to_vec()).collect();
    let mut one_step = outputs.clone();
    let mut ahead = horizon.map(|k| (k.max(1), outputs.clone()));
    let first = adapter.first();
    let mut trajectory = Vec::new();
    let mut y = vec![0.0; outputs.len()];
    for i in 0..n {
        if i % stride.max(1) == 0 {
            trajectory.push((i, adapter.values()));
        }
        y.iter_mut().zip(&outputs).for_each(|(v, ch)| *v = ch[i]);
        let predicted = adapter.update(&inputs[i], &y);
        if i < first {
            continue;
        }
        for (ch, v) in one_step.iter_mut().zip(predicted) {
            ch[i] = v;
        }
        if let Some((k, channels)) = &mut ahead {
            if i + *k < n {
                let next: Vec<&[f64]> = inputs[i + 1..=i + *k].iter().map(|u| &u[..]).collect();
                for (ch, v) in channels.iter_mut().zip(adapter.ahead(&next)) {
                    ch[i + *k] = v;
                }
            }
        }
    }
    trajectory.push((n, adapter.values()));
    Adaptation {
        one_step,
        ahead,
        first,
        names: adapter.names(),
        trajectory,
        guard_events: adapter.guard_events(),
    }
}

/// The RMS of `predicted - measured` over consecutive windows of `window` samples from
/// sample `from`, as `(window start, rms)`; a last, shorter window is dropped.
pub fn window_rms(
    measured: &[f64],
    predicted: &[f64],
    from: usize,
    window: usize,
) -> Vec<(usize, f64)> {
    let window = window.max(1);
    let end = measured.len().min(predicted.len());
    (from..end)
        .step_by(window)
        .filter(|s| s + window <= end)
        .map(|s| {
            let sse: f64 = (s..s + window)
                .map(|i| (predicted[i] - measured[i]).powi(2))
                .sum();
            (s, (sse / window as f64).sqrt())
        })
        .collect()
}
