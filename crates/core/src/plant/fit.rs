//! Grey-box fit of the traditional model: Levenberg-Marquardt on the simulation error.
//!
//! The thesis tuned J, Ks and c by trial and error; here any subset of the physical
//! parameters is fitted to measured rate data. Positive parameters are fitted as logarithms,
//! so every step keeps them physical and the steps are relative.
//!
//! Identifiability: from the input voltage to the rate, scaling J, Ks, c and K by the same
//! factor changes nothing (only K/J, Ks/J and c/J matter), and a constant bias torque moves
//! the angle but not the rate. So fit at most three of (J, Ks, c, K), with the fourth fixed
//! from a static test (the thesis's torque-angle fit gives Ks), and leave the bias to the
//! torque-angle fit. [`FitSettings::default`] does that.

use super::linear::{rest_state, Discrete};
use super::GimbalParams;
use crate::dataset::Dataset;
use crate::error::{CoreError, Result};
use crate::train::{
    self, Algorithm, Control, EpochRecord, LeastSquares, LmSettings, StopReason, StopRules,
};
use serde::{Deserialize, Serialize};
use std::str::FromStr;

/// A parameter the fit may move.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FitParam {
    Inertia,
    Spring,
    Damping,
    TorqueConstant,
    Bias,
    GyroWn,
    GyroQ,
}

impl FitParam {
    pub const ALL: [FitParam; 7] = [
        FitParam::Inertia,
        FitParam::Spring,
        FitParam::Damping,
        FitParam::TorqueConstant,
        FitParam::Bias,
        FitParam::GyroWn,
        FitParam::GyroQ,
    ];

    pub fn name(self) -> &'static str {
        match self {
            FitParam::Inertia => "inertia",
            FitParam::Spring => "spring",
            FitParam::Damping => "damping",
            FitParam::TorqueConstant => "torque-constant",
            FitParam::Bias => "bias",
            FitParam::GyroWn => "gyro-wn",
            FitParam::GyroQ => "gyro-q",
        }
    }

    fn get(self, p: &GimbalParams) -> f64 {
        match self {
            FitParam::Inertia => p.inertia,
            FitParam::Spring => p.spring,
            FitParam::Damping => p.damping,
            FitParam::TorqueConstant => p.torque_constant,
            FitParam::Bias => p.bias_torque,
            FitParam::GyroWn => p.gyro_wn,
            FitParam::GyroQ => p.gyro_q,
        }
    }

    fn slot(self, p: &mut GimbalParams) -> &mut f64 {
        match self {
            FitParam::Inertia => &mut p.inertia,
            FitParam::Spring => &mut p.spring,
            FitParam::Damping => &mut p.damping,
            FitParam::TorqueConstant => &mut p.torque_constant,
            FitParam::Bias => &mut p.bias_torque,
            FitParam::GyroWn => &mut p.gyro_wn,
            FitParam::GyroQ => &mut p.gyro_q,
        }
    }

    /// The bias may have either sign and is fitted as is (N m); the rest as logarithms.
    fn is_log(self) -> bool {
        self != FitParam::Bias
    }
}

impl FromStr for FitParam {
    type Err = CoreError;
    fn from_str(s: &str) -> Result<Self> {
        let s = s.trim().to_ascii_lowercase();
        let alias = match s.as_str() {
            "j" => "inertia",
            "ks" => "spring",
            "c" => "damping",
            "k" => "torque-constant",
            "wn" => "gyro-wn",
            "q" => "gyro-q",
            other => other,
        };
        FitParam::ALL
            .into_iter()
            .find(|p| p.name() == alias)
            .ok_or_else(|| {
                CoreError::setting(
                    "free",
                    format!(
                        "unknown parameter `{s}`; choose from {}",
                        FitParam::ALL.map(FitParam::name).join(", ")
                    ),
                )
            })
    }
}

/// What to fit and when to stop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitSettings {
    pub free: Vec<FitParam>,
    pub lm: LmSettings,
    pub stop: StopRules,
    /// Samples at the start of each record that are simulated but not scored.
    pub init: usize,
}

impl Default for FitSettings {
    /// J, c and K free; Ks and the bias fixed (see the module notes), and the gyro's wn and
    /// Q taken from its data sheet: a 100 Hz sensor barely shapes a rate signal whose energy
    /// lies near the 1.8 Hz resonance, so fitting them needs excitation well above 10 Hz.
    fn default() -> Self {
        FitSettings {
            free: vec![
                FitParam::Inertia,
                FitParam::Damping,
                FitParam::TorqueConstant,
            ],
            lm: LmSettings::default(),
            stop: StopRules {
                epochs: 100,
                min_grad: 0.0,
                ..StopRules::default()
            },
            init: 0,
        }
    }
}

/// The fitted parameters and the fit's record (MSE in (rad/s)^2 of the simulation error).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitOutcome {
    pub params: GimbalParams,
    pub record: Vec<EpochRecord>,
    pub stop: StopReason,
}

/// The simulation-error least-squares problem over one or more records.
struct GreyBox<'a> {
    base: GimbalParams,
    free: &'a [FitParam],
    records: Vec<&'a Dataset>,
    init: usize,
}

impl GreyBox<'_> {
    fn params(&self, theta: &[f64]) -> GimbalParams {
        let mut p = self.base;
        for (&f, &t) in self.free.iter().zip(theta) {
            *f.slot(&mut p) = if f.is_log() { t.exp() } else { t };
        }
        p
    }

    /// Residuals `measured - simulated` of every record, or `None` for unphysical values.
    fn residuals(&self, theta: &[f64]) -> Option<Vec<f64>> {
        let p = self.params(theta);
        p.validate().ok()?;
        let mut e = Vec::with_capacity(self.n_residuals());
        for ds in &self.records {
            let sim = Discrete::new(&p, ds.fs()).simulate(rest_state(&p), &ds.inputs()[0].data);
            let meas = &ds.outputs()[0].data;
            e.extend(
                sim[self.init..]
                    .iter()
                    .zip(&meas[self.init..])
                    .map(|(x, m)| m - x[3]),
            );
        }
        e.iter().all(|v| v.is_finite()).then_some(e)
    }
}

impl LeastSquares for GreyBox<'_> {
    fn n_params(&self) -> usize {
        self.free.len()
    }

    fn n_residuals(&self) -> usize {
        self.records.iter().map(|d| d.len() - self.init).sum()
    }

    fn sse(&self, theta: &[f64]) -> f64 {
        self.residuals(theta)
            .map_or(f64::INFINITY, |e| e.iter().map(|v| v * v).sum())
    }

    /// Jacobian by central differences of the exact discrete simulation: a handful of
    /// parameters costs `2 P + 1` simulations, far below a training epoch of a network.
    fn normal_equations(&self, theta: &[f64], jtj: &mut [f64], jte: &mut [f64]) -> f64 {
        let p = theta.len();
        let Some(e) = self.residuals(theta) else {
            return f64::INFINITY;
        };
        let mut cols = Vec::with_capacity(p);
        let mut t = theta.to_vec();
        for i in 0..p {
            let h = 1e-6
                * if self.free[i].is_log() {
                    1.0
                } else {
                    theta[i].abs().max(1e-3)
                };
            t[i] = theta[i] + h;
            let up = self.residuals(&t);
            t[i] = theta[i] - h;
            let down = self.residuals(&t);
            t[i] = theta[i];
            // d(output)/d(theta) = -d(residual)/d(theta).
            let col: Vec<f64> = match (up, down) {
                (Some(u), Some(d)) => u
                    .iter()
                    .zip(&d)
                    .map(|(a, b)| -(a - b) / (2.0 * h))
                    .collect(),
                _ => vec![0.0; e.len()],
            };
            cols.push(col);
        }
        for i in 0..p {
            jte[i] = cols[i].iter().zip(&e).map(|(a, b)| a * b).sum();
            for j in 0..p {
                jtj[i * p + j] = cols[i].iter().zip(&cols[j]).map(|(a, b)| a * b).sum();
            }
        }
        e.iter().map(|v| v * v).sum()
    }
}

/// Fits `settings.free` of `start` to the rate records `data` (one input in V, one output in
/// rad/s, each starting at rest).
pub fn fit(start: &GimbalParams, data: &[&Dataset], settings: &FitSettings) -> Result<FitOutcome> {
    start.validate()?;
    if settings.free.is_empty() {
        return Err(CoreError::setting(
            "free",
            "name at least one parameter to fit",
        ));
    }
    let mut free = settings.free.clone();
    free.sort_by_key(|f| FitParam::ALL.iter().position(|a| a == f));
    free.dedup();
    if let Some(f) = free.iter().find(|f| f.is_log() && f.get(start) <= 0.0) {
        return Err(CoreError::setting(
            f.name(),
            "a fitted parameter other than the bias must start positive",
        ));
    }
    if data.is_empty() {
        return Err(CoreError::InvalidData("no data to fit".into()));
    }
    for ds in data {
        if ds.n_inputs() != 1 || ds.n_outputs() != 1 {
            return Err(CoreError::InvalidData(format!(
                "`{}`: the gimbal model has one input (V) and one output (rad/s)",
                ds.name()
            )));
        }
        if ds.len() <= settings.init + free.len() {
            return Err(CoreError::InvalidData(format!(
                "`{}` has {} samples: too few for the initialisation window and {} parameters",
                ds.name(),
                ds.len(),
                free.len()
            )));
        }
    }
    Algorithm::Lm(settings.lm).check()?;
    let problem = GreyBox {
        base: *start,
        free: &free,
        records: data.to_vec(),
        init: settings.init,
    };
    let theta: Vec<f64> = free
        .iter()
        .map(|f| {
            if f.is_log() {
                f.get(start).ln()
            } else {
                f.get(start)
            }
        })
        .collect();
    let outcome = train::run(
        &problem,
        theta,
        &Algorithm::Lm(settings.lm),
        &settings.stop,
        &mut |_| Control::Continue,
    )?;
    Ok(FitOutcome {
        params: problem.params(&outcome.params),
        record: outcome.record,
        stop: outcome.stop,
    })
}
