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

use super::linear::{rest_state, Discrete, N_STATES};
use super::GimbalParams;
use crate::dataset::Dataset;
use crate::error::{CoreError, Result};
use crate::optim::{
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

    pub(crate) fn get(self, p: &GimbalParams) -> f64 {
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

    pub(crate) fn slot(self, p: &mut GimbalParams) -> &mut f64 {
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
    pub(crate) fn is_log(self) -> bool {
        self != FitParam::Bias
    }

    /// `d(A, B)/d(param)` of [`super::linear::continuous`] and `d(rest state)/d(param)`,
    /// by hand from the matrices' entries (checked against differences in the tests).
    pub(crate) fn derivative(self, p: &GimbalParams) -> (([f64; 25], [f64; 10]), [f64; N_STATES]) {
        let (mut da, mut db, mut dx0) = ([0.0; 25], [0.0; 10], [0.0; N_STATES]);
        let j = p.inertia;
        let wn = p.gyro_wn;
        // Row 2 of A is (K, -Ks, -c) / J; B[2][1] = bias / J; the rest angle is bias / Ks.
        match self {
            FitParam::Inertia => {
                da[10] = -p.torque_constant / (j * j);
                da[11] = p.spring / (j * j);
                da[12] = p.damping / (j * j);
                db[5] = -p.bias_torque / (j * j);
            }
            FitParam::Spring => {
                da[11] = -1.0 / j;
                dx0[1] = -p.bias_torque / (p.spring * p.spring);
            }
            FitParam::Damping => da[12] = -1.0 / j,
            FitParam::TorqueConstant => da[10] = 1.0 / j,
            FitParam::Bias => {
                db[5] = 1.0 / j;
                dx0[1] = 1.0 / p.spring;
            }
            // Row 4 of A is (0, 0, wn^2, -wn^2, -wn / q).
            FitParam::GyroWn => {
                da[22] = 2.0 * wn;
                da[23] = -2.0 * wn;
                da[24] = -1.0 / p.gyro_q;
            }
            FitParam::GyroQ => da[24] = wn / (p.gyro_q * p.gyro_q),
        }
        ((da, db), dx0)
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

    /// The exact Jacobian by forward sensitivities through the discrete simulation:
    /// `s(n+1) = Phi s(n) + dPhi x(n) + dGamma [u(n), 1]`, with `dPhi` and `dGamma` exact
    /// (Van Loan) and `s(0)` the rest state's derivative; chained through the logarithms.
    fn normal_equations(&self, theta: &[f64], jtj: &mut [f64], jte: &mut [f64]) -> f64 {
        let np = theta.len();
        let p = self.params(theta);
        if p.validate().is_err() {
            return f64::INFINITY;
        }
        let derivs: Vec<_> = self.free.iter().map(|f| f.derivative(&p)).collect();
        // d(param)/d(theta): the parameter itself for a logarithm.
        let chain: Vec<f64> = self
            .free
            .iter()
            .map(|&f| if f.is_log() { f.get(&p) } else { 1.0 })
            .collect();
        let d_ab: Vec<_> = derivs.iter().map(|(d, _)| *d).collect();
        jtj.fill(0.0);
        jte.fill(0.0);
        let mut sse = 0.0;
        let mut row = vec![0.0; np];
        for ds in &self.records {
            let (model, d_model) = Discrete::with_derivatives(&p, ds.fs(), &d_ab);
            let mut x = rest_state(&p);
            let mut sens: Vec<[f64; N_STATES]> = derivs.iter().map(|(_, dx0)| *dx0).collect();
            let (u, meas) = (&ds.inputs()[0].data, &ds.outputs()[0].data);
            for n in 0..u.len() {
                if n >= self.init {
                    let e = meas[n] - x[3];
                    for (r, (s, c)) in row.iter_mut().zip(sens.iter().zip(&chain)) {
                        *r = s[3] * c;
                    }
                    sse += e * e;
                    for i in 0..np {
                        jte[i] += row[i] * e;
                        for k in 0..=i {
                            jtj[i * np + k] += row[i] * row[k];
                        }
                    }
                }
                for (s, d) in sens.iter_mut().zip(&d_model) {
                    let from_state = model.step(s, 0.0, 0.0);
                    let from_params = d.step(&x, u[n], 1.0);
                    *s = std::array::from_fn(|i| from_state[i] + from_params[i]);
                }
                x = model.step(&x, u[n], 1.0);
            }
        }
        for i in 0..np {
            for k in 0..i {
                jtj[k * np + i] = jtj[i * np + k];
            }
        }
        if sse.is_finite() {
            sse
        } else {
            f64::INFINITY
        }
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
    let outcome = optim::run(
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::signal::{RandomSteps, SignalSpec};

    #[test]
    fn sensitivities_match_central_differences_for_every_parameter() {
        let fs = 2500.0;
        let u = SignalSpec::RandomSteps(RandomSteps {
            min: -0.4,
            max: 0.4,
            min_hold: 0.02,
            max_hold: 0.3,
            duration: 1.5,
            ..RandomSteps::default()
        })
        .generate(fs, 7)
        .unwrap();
        let truth = GimbalParams::thesis_computed();
        let y: Vec<f64> = Discrete::new(&truth, fs)
            .simulate(rest_state(&truth), &u)
            .iter()
            .map(|x| x[3] + 0.01)
            .collect();
        let ds = Dataset::siso("sens", fs, u, y).unwrap();
        let base = GimbalParams {
            inertia: truth.inertia * 1.1,
            damping: truth.damping * 0.8,
            bias_torque: truth.bias_torque + 0.01,
            ..truth
        };
        // The rate does not depend on the bias (it moves the angle only): its column is
        // zero to rounding, where differences are all noise, so it is checked apart below.
        let free: Vec<FitParam> = FitParam::ALL
            .into_iter()
            .filter(|&f| f != FitParam::Bias)
            .collect();
        let problem = GreyBox {
            base,
            free: &free,
            records: vec![&ds],
            init: 10,
        };
        let theta: Vec<f64> = free
            .iter()
            .map(|f| {
                if f.is_log() {
                    f.get(&base).ln()
                } else {
                    f.get(&base)
                }
            })
            .collect();
        let np = theta.len();
        let (mut jtj, mut jte) = (vec![0.0; np * np], vec![0.0; np]);
        let sse = problem.normal_equations(&theta, &mut jtj, &mut jte);
        assert!((sse - problem.sse(&theta)).abs() <= 1e-12 * sse);
        // Output derivatives (output = m - e) by central differences with one Richardson
        // step: the simulation rounds too much for small steps and curves too much for
        // large ones, so plain differences cannot reach 1e-6 here.
        let e = problem.residuals(&theta).unwrap();
        let central = |i: usize, h: f64| -> Vec<f64> {
            let mut t = theta.clone();
            t[i] += h;
            let up = problem.residuals(&t).unwrap();
            t[i] -= 2.0 * h;
            let down = problem.residuals(&t).unwrap();
            up.iter()
                .zip(&down)
                .map(|(a, b)| -(a - b) / (2.0 * h))
                .collect()
        };
        let cols: Vec<Vec<f64>> = (0..np)
            .map(|i| {
                // Every parameter here is a logarithm: a step of 0.1 %.
                let h = 1e-3;
                let (coarse, fine) = (central(i, h), central(i, h / 2.0));
                fine.iter()
                    .zip(&coarse)
                    .map(|(f, c)| (4.0 * f - c) / 3.0)
                    .collect()
            })
            .collect();
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        let rel = |a: f64, b: f64, scale: f64| (a - b).abs() / scale;
        let jte_scale = jte.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for i in 0..np {
            let fd = dot(&cols[i], &e);
            assert!(
                rel(jte[i], fd, jte_scale) < 1e-6,
                "J^T e [{i}]: {} vs {fd}",
                jte[i]
            );
            for k in 0..np {
                let fd = dot(&cols[i], &cols[k]);
                let scale = (jtj[i * np + i] * jtj[k * np + k]).sqrt();
                assert!(
                    rel(jtj[i * np + k], fd, scale) < 1e-6,
                    "J^T J [{i},{k}]: {} vs {fd}",
                    jtj[i * np + k]
                );
            }
        }
        let all = GreyBox {
            free: &FitParam::ALL,
            ..problem
        };
        let theta: Vec<f64> = FitParam::ALL
            .iter()
            .map(|f| {
                if f.is_log() {
                    f.get(&base).ln()
                } else {
                    f.get(&base)
                }
            })
            .collect();
        let np = theta.len();
        let (mut jtj, mut jte) = (vec![0.0; np * np], vec![0.0; np]);
        all.normal_equations(&theta, &mut jtj, &mut jte);
        let bias = FitParam::ALL
            .iter()
            .position(|&f| f == FitParam::Bias)
            .unwrap();
        assert!(
            jtj[bias * np + bias] < 1e-15 * jtj[0],
            "{}",
            jtj[bias * np + bias]
        );
    }
}
