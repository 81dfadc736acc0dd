//! Grey-box fit of the traditional model: Levenberg-Marquardt on the simulation error, the
//! physics model run as a state model (a hybrid without a network) through the same
//! simulation-error problem and trial runner as every other family.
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

use super::fit_param::FitParam;
use super::hybrid::Hybrid;
use super::{GimbalParams, PhysicsModel};
use crate::dataset::{check_records, Dataset};
use crate::error::{CoreError, Result};
use crate::optim::{Algorithm, LmSettings, Observer, StopRules, Trained};
use crate::ssm::train::{fit_state, Schedule};
use crate::ssm::SimRecord;
use serde::{Deserialize, Serialize};

/// What to fit and when to stop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitSettings {
    /// Parameters to fit, at least one; [`FitSettings::check`] sorts them and drops repeats.
    pub free: Vec<FitParam>,
    /// Levenberg-Marquardt settings.
    pub lm: LmSettings,
    /// When to stop; the goal is an MSE in (rad/s)^2.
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

impl FitSettings {
    /// Checks the settings once for a fit from `start`; errors name the field.
    pub fn check(&self, start: &GimbalParams) -> Result<CheckedGreyBox> {
        start.validate()?;
        self.stop.check()?;
        if self.free.is_empty() {
            return Err(CoreError::setting(
                "free",
                "name at least one parameter to fit",
            ));
        }
        let mut free = self.free.clone();
        free.sort_by_key(|f| FitParam::ALL.iter().position(|a| a == f));
        free.dedup();
        // From the rate, only K/J, Ks/J and c/J are identifiable, and the bias moves the
        // angle only (see the module notes): such sets have no unique fit.
        let scale_free = [
            FitParam::Inertia,
            FitParam::Spring,
            FitParam::Damping,
            FitParam::TorqueConstant,
        ];
        if scale_free.iter().all(|p| free.contains(p)) {
            return Err(CoreError::setting(
                "free",
                "J, Ks, c and K together are not identifiable from rate data (only K/J, Ks/J and c/J are): hold one of them, e.g. Ks from a torque-angle test",
            ));
        }
        if free.contains(&FitParam::Bias) {
            return Err(CoreError::setting(
                "free",
                "the bias torque moves the angle, not the rate: it is not identifiable from rate data; take it from a torque-angle test",
            ));
        }
        if let Some(f) = free.iter().find(|f| f.is_log() && f.get(start) <= 0.0) {
            return Err(CoreError::setting(
                f.name(),
                "a fitted parameter other than the bias must start positive",
            ));
        }
        Algorithm::Lm(self.lm).check()?;
        let model = Hybrid::physics_only(*start, free)?;
        Ok(CheckedGreyBox {
            settings: self.clone(),
            model,
        })
    }
}

/// Settings that passed [`FitSettings::check`], with the physics model they start from.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedGreyBox {
    settings: FitSettings,
    /// The physics as a hybrid model without a network, its free parameters at the start.
    model: Hybrid,
}

impl CheckedGreyBox {
    /// The settings as given.
    pub fn settings(&self) -> &FitSettings {
        &self.settings
    }
}

/// Fits the free parameters to the rate records `data` (one input in V, one output in
/// rad/s, each starting at rest) by Levenberg-Marquardt on the simulation error, with early
/// stopping on `validation` (none for none). MSE in (rad/s)^2.
pub fn fit(
    checked: &CheckedGreyBox,
    data: &[&Dataset],
    validation: &[&Dataset],
    observer: &mut Observer<'_>,
) -> Result<Trained<PhysicsModel>> {
    let s = &checked.settings;
    let n_free = checked.model.params().len();
    check_records(data, validation, 1, 1)?;
    if let Some(ds) = data.iter().find(|d| d.len() <= s.init + n_free) {
        return Err(CoreError::InvalidData(format!(
            "`{}` has {} samples: too few for the initialisation window of {} samples and {} parameters",
            ds.origin(),
            ds.len(),
            s.init,
            n_free
        )));
    }
    let records: Vec<SimRecord> = data.iter().map(|d| SimRecord::of(d)).collect();
    let val_records: Vec<SimRecord> = validation.iter().map(|d| SimRecord::of(d)).collect();
    let schedule = Schedule {
        horizons: &[],
        label: "",
        whole: "grey-box",
        skip: s.init,
        lm: &s.lm,
        stop: &s.stop,
        weight_decay: 0.0,
    };
    let fitted = fit_state(
        &checked.model,
        vec![(0, vec![0.0; n_free])],
        &schedule,
        (&records, &val_records),
        Vec::new(),
        observer,
    )?;
    Ok(Trained {
        model: PhysicsModel::new(fitted.model.physics())?,
        trials: fitted.trials,
        best: fitted.best,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gimbal::linear::{rest_state, Discrete};
    use crate::optim::LeastSquares;
    use crate::signal::{RandomSteps, SignalSpec};
    use crate::ssm::{simulate, Simulation};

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
        let records = [SimRecord::of(&ds)];
        let init = 10;
        let physics = |free: &[FitParam]| Hybrid::physics_only(base, free.to_vec()).unwrap();
        let model = physics(&free);
        let problem = Simulation::full(&model, &records, init);
        let residuals = |theta: &[f64]| -> Vec<f64> {
            let sim = simulate(&model, theta, &records[0], 0, ds.len()).unwrap();
            let meas = &ds.outputs()[0].data;
            (init..ds.len()).map(|n| meas[n] - sim[0][n]).collect()
        };
        let theta = vec![0.0; free.len()];
        let np = theta.len();
        let (mut jtj, mut jte) = (vec![0.0; np * np], vec![0.0; np]);
        let sse = problem.normal_equations(&theta, &mut jtj, &mut jte);
        assert!((sse - problem.sse(&theta)).abs() <= 1e-12 * sse);
        // Output derivatives (output = m - e) by central differences with one Richardson
        // step: the simulation rounds too much for small steps and curves too much for
        // large ones, so plain differences cannot reach 1e-6 here.
        let e = residuals(&theta);
        let central = |i: usize, h: f64| -> Vec<f64> {
            let mut t = theta.clone();
            t[i] += h;
            let up = residuals(&t);
            t[i] -= 2.0 * h;
            let down = residuals(&t);
            up.iter()
                .zip(&down)
                .map(|(a, b)| -(a - b) / (2.0 * h))
                .collect()
        };
        let cols: Vec<Vec<f64>> = (0..np)
            .map(|i| {
                // Every parameter here is a log ratio: a step of 0.1 %.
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
        let all_model = physics(&FitParam::ALL);
        let all = Simulation::full(&all_model, &records, init);
        let theta = vec![0.0; FitParam::ALL.len()];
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
