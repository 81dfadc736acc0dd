//! Levenberg-Marquardt on a sliding window, as the thesis suggests for online training
//! (chapter 6): every `every` samples, a few LM iterations fit the last `window` samples,
//! starting from the present parameters.
//!
//! A network fits all its weights on the window's one-step error (the training problem of
//! series-parallel training). A physics or hybrid model fits its chosen physical parameters
//! on the window's simulation error, from the state its own simulation had at the window's
//! start (held fixed), with the exact sensitivities of its state model; between fits it
//! runs free, as an output-error model does. A fit whose error is not finite is dropped
//! (a guard event).

use super::rls::{unscaled, History};
use super::{AdaptSettings, Adapter};
use crate::error::Result;
use crate::gimbal::hybrid::HybridSetup;
use crate::gimbal::linear::{N_STATES, OUTPUT};
use crate::gimbal::{Hybrid, PhysicsModel};
use crate::model::Model;
use crate::narx::one_step::SeriesParallel;
use crate::narx::NeuralModel;
use crate::optim::{self, Algorithm, Control, Damping, LeastSquares, LmSettings, StopRules};
use crate::ssm::{Scratch, StateModel};
use std::collections::VecDeque;

/// The sliding-window LM adapter; see the module documentation.
pub struct LmWindow {
    kind: Kind,
    window: usize,
    every: usize,
    iterations: usize,
    seen: usize,
    guard_events: usize,
}

enum Kind {
    Neural {
        model: NeuralModel,
        params: Vec<f64>,
        history: History,
        /// Scaled `(u, y)` of the last `window + max_lag` samples.
        buffer: VecDeque<(Vec<f64>, Vec<f64>)>,
    },
    State {
        model: Hybrid,
        physics_source: bool,
        params: Vec<f64>,
        nc: usize,
        fs: f64,
        /// The model at `params`, recomputed only when a fit moves them.
        setup: Box<HybridSetup>,
        /// The free-run state at the next sample.
        x: Vec<f64>,
        /// `(u, y, state)` of the last `window` samples.
        buffer: VecDeque<(f64, f64, Vec<f64>)>,
    },
}

impl LmWindow {
    /// For a network: all weights, on the one-step error.
    pub fn neural(m: &NeuralModel, settings: &AdaptSettings) -> Result<Self> {
        Ok(Self::with(
            Kind::Neural {
                model: m.clone(),
                params: m.params().to_vec(),
                history: History::new(m),
                buffer: VecDeque::new(),
            },
            settings,
        ))
    }

    /// For a physics or hybrid model in adaptation form (the adapted parameters first);
    /// `physics_source` when it stands for a physics model.
    pub fn hybrid(
        model: Hybrid,
        settings: &AdaptSettings,
        fs: f64,
        physics_source: bool,
    ) -> Result<Self> {
        let params = model.params().to_vec();
        let setup = model.setup(&params, fs, false).ok_or_else(|| {
            crate::error::CoreError::setting("model", "its physical parameters are unphysical")
        })?;
        let mut x = vec![0.0; N_STATES];
        model.initial(&setup, &params, &[], &[], 0, &mut x, None);
        Ok(Self::with(
            Kind::State {
                nc: model.spec().free.len(),
                model,
                physics_source,
                params,
                fs,
                setup: Box::new(setup),
                x,
                buffer: VecDeque::new(),
            },
            settings,
        ))
    }

    fn with(kind: Kind, s: &AdaptSettings) -> Self {
        LmWindow {
            kind,
            window: s.window,
            every: s.every,
            iterations: s.iterations,
            seen: 0,
            guard_events: 0,
        }
    }

    fn rules(&self) -> StopRules {
        StopRules {
            epochs: self.iterations,
            min_grad: 0.0,
            ..StopRules::default()
        }
    }

    /// Fits the window if one is due; returns false when a fit was dropped.
    fn fit(&mut self) -> bool {
        let rules = self.rules();
        match &mut self.kind {
            Kind::Neural {
                model,
                params,
                buffer,
                ..
            } => {
                let ny = model.structure().n_outputs();
                let nu = model.structure().n_inputs();
                let u = (0..nu)
                    .map(|c| buffer.iter().map(|(u, _)| u[c]).collect())
                    .collect();
                let y = (0..ny)
                    .map(|c| buffer.iter().map(|(_, y)| y[c]).collect())
                    .collect();
                let Ok(problem) =
                    SeriesParallel::new(model.structure(), model.topology().clone(), &[(u, y)])
                else {
                    return false;
                };
                let lm = Algorithm::Lm(LmSettings::default());
                fit_with(&problem, params, &lm, &rules)
            }
            Kind::State {
                model,
                params,
                nc,
                fs,
                setup,
                x,
                buffer,
                ..
            } => {
                let u: Vec<f64> = buffer.iter().map(|b| b.0).collect();
                let y: Vec<f64> = buffer.iter().map(|b| b.1).collect();
                let problem = WindowFit {
                    model,
                    params,
                    nc: *nc,
                    fs: *fs,
                    x0: &buffer[0].2,
                    u: &u,
                    y: &y,
                };
                let lm = Algorithm::Lm(LmSettings {
                    damping: Damping::Diagonal,
                    ..LmSettings::default()
                });
                let mut theta = params[..*nc].to_vec();
                if !fit_with(&problem, &mut theta, &lm, &rules) {
                    return false;
                }
                let mut moved = params.clone();
                moved[..*nc].copy_from_slice(&theta);
                let Some(fitted) = model.setup(&moved, *fs, false) else {
                    return false;
                };
                (*params, **setup) = (moved, fitted);
                // The window again with the new parameters: the present state follows.
                let mut state = buffer[0].2.clone();
                let mut scratch = Scratch::default();
                for b in buffer.iter_mut() {
                    b.2.copy_from_slice(&state);
                    let mut next = vec![0.0; N_STATES];
                    model.step(setup, params, &state, &[b.0], &mut next, None, &mut scratch);
                    state = next;
                }
                *x = state;
                true
            }
        }
    }
}

/// LM from `params` on `problem`; keeps the result only if its error is finite.
fn fit_with(
    problem: &dyn LeastSquares,
    params: &mut Vec<f64>,
    lm: &Algorithm,
    rules: &StopRules,
) -> bool {
    match optim::run(problem, params.clone(), lm, rules, &mut |_| {
        Control::Continue
    }) {
        Ok(out)
            if out.params.iter().all(|v| v.is_finite()) && problem.sse(&out.params).is_finite() =>
        {
            *params = out.params;
            true
        }
        _ => false,
    }
}

impl Adapter for LmWindow {
    fn first(&self) -> usize {
        match &self.kind {
            Kind::Neural { model, .. } => model.structure().max_lag(),
            Kind::State { .. } => 0,
        }
    }

    fn update(&mut self, u: &[f64], y: &[f64]) -> Vec<f64> {
        self.seen += 1;
        let window = self.window;
        let predicted = match &mut self.kind {
            Kind::Neural {
                model,
                params,
                history,
                buffer,
            } => {
                history.push_input(model, u);
                let predicted = if history.full(model) {
                    unscaled(model, &history.predict(model, params))
                } else {
                    y.to_vec()
                };
                history.measured(model, y);
                let scaled = |v: &[f64], s: &[crate::scaling::MinMax]| {
                    v.iter().zip(s).map(|(&v, s)| s.apply(v)).collect()
                };
                buffer.push_back((
                    scaled(u, model.input_scaling()),
                    scaled(y, model.output_scaling()),
                ));
                if buffer.len() > window + model.structure().max_lag() {
                    buffer.pop_front();
                }
                predicted
            }
            Kind::State {
                model,
                params,
                setup,
                x,
                buffer,
                ..
            } => {
                let predicted = vec![x[OUTPUT]];
                buffer.push_back((u[0], y[0], x.clone()));
                if buffer.len() > window {
                    buffer.pop_front();
                }
                let mut next = vec![0.0; N_STATES];
                let mut scratch = Scratch::default();
                model.step(setup, params, x, u, &mut next, None, &mut scratch);
                if super::diverged(&next) {
                    model.initial(setup, params, &[], &[], 0, &mut next, None);
                    self.guard_events += 1;
                }
                *x = next;
                predicted
            }
        };
        if self.seen >= window && self.seen.is_multiple_of(self.every) && !self.fit() {
            self.guard_events += 1;
        }
        predicted
    }

    fn ahead(&self, inputs: &[&[f64]]) -> Vec<f64> {
        match &self.kind {
            Kind::Neural {
                model,
                params,
                history,
                ..
            } => unscaled(model, &history.ahead(model, params, inputs)),
            Kind::State {
                model,
                params,
                setup,
                x,
                ..
            } => super::state_ahead(model, setup, params, x, inputs),
        }
    }

    fn names(&self) -> Vec<String> {
        match &self.kind {
            Kind::Neural { params, .. } => (1..=params.len()).map(|i| format!("w{i}")).collect(),
            Kind::State { model, .. } => model
                .spec()
                .free
                .iter()
                .map(|f| f.name().to_string())
                .collect(),
        }
    }

    fn values(&self) -> Vec<f64> {
        match &self.kind {
            Kind::Neural { params, .. } => params.clone(),
            Kind::State { model, params, .. } => {
                let physics = model
                    .with_params(params.clone())
                    .map_or(model.physics(), |h| h.physics());
                model.spec().free.iter().map(|f| f.get(&physics)).collect()
            }
        }
    }

    fn model(&self) -> Result<Model> {
        Ok(match &self.kind {
            Kind::Neural { model, params, .. } => Model::Neural(model.with_params(params.clone())?),
            Kind::State {
                model,
                params,
                physics_source,
                ..
            } => {
                let h = model.with_params(params.clone())?;
                if *physics_source {
                    Model::Physics(PhysicsModel::new(h.physics())?)
                } else {
                    Model::Hybrid(h)
                }
            }
        })
    }

    fn guard_events(&self) -> usize {
        self.guard_events
    }
}

/// The simulation error of a state model over one window, from a fixed initial state, in
/// the first `nc` parameters.
struct WindowFit<'a> {
    model: &'a Hybrid,
    params: &'a [f64],
    nc: usize,
    fs: f64,
    x0: &'a [f64],
    u: &'a [f64],
    y: &'a [f64],
}

impl WindowFit<'_> {
    fn full(&self, theta: &[f64]) -> Vec<f64> {
        let mut p = self.params.to_vec();
        p[..self.nc].copy_from_slice(theta);
        p
    }

    /// SSE and, with `normal`, `J^T J` and `J^T e` by forward sensitivities.
    fn simulate(&self, theta: &[f64], mut normal: Option<(&mut [f64], &mut [f64])>) -> f64 {
        let p = self.full(theta);
        let (nc, np) = (self.nc, p.len());
        let Some(setup) = self.model.setup(&p, self.fs, normal.is_some()) else {
            return f64::INFINITY;
        };
        let mut x = self.x0.to_vec();
        let mut next = vec![0.0; N_STATES];
        let mut s = vec![0.0; N_STATES * nc];
        let (mut fx, mut fp) = (vec![0.0; N_STATES * N_STATES], vec![0.0; N_STATES * np]);
        let mut scratch = Scratch::default();
        if let Some((jtj, jte)) = normal.as_mut() {
            jtj.fill(0.0);
            jte.fill(0.0);
        }
        let mut sse = 0.0;
        for (&u, &y) in self.u.iter().zip(self.y) {
            let e = y - x[OUTPUT];
            sse += e * e;
            let jac = match normal.as_mut() {
                Some((jtj, jte)) => {
                    let row = &s[OUTPUT * nc..(OUTPUT + 1) * nc];
                    for i in 0..nc {
                        jte[i] += row[i] * e;
                        for j in 0..nc {
                            jtj[i * nc + j] += row[i] * row[j];
                        }
                    }
                    Some((&mut fx[..], &mut fp[..]))
                }
                None => None,
            };
            let with_jac = jac.is_some();
            self.model
                .step(&setup, &p, &x, &[u], &mut next, jac, &mut scratch);
            if super::diverged(&next) {
                return f64::INFINITY;
            }
            if with_jac {
                // S+ = F_x S + F_theta.
                let mut s_next = vec![0.0; N_STATES * nc];
                for k in 0..N_STATES {
                    for i in 0..nc {
                        s_next[k * nc + i] = fp[k * np + i]
                            + (0..N_STATES)
                                .map(|m| fx[k * N_STATES + m] * s[m * nc + i])
                                .sum::<f64>();
                    }
                }
                s = s_next;
            }
            std::mem::swap(&mut x, &mut next);
        }
        sse
    }
}

impl LeastSquares for WindowFit<'_> {
    fn n_params(&self) -> usize {
        self.nc
    }
    fn n_residuals(&self) -> usize {
        self.u.len()
    }
    fn sse(&self, theta: &[f64]) -> f64 {
        self.simulate(theta, None)
    }
    fn normal_equations(&self, theta: &[f64], jtj: &mut [f64], jte: &mut [f64]) -> f64 {
        self.simulate(theta, Some((jtj, jte)))
    }
}
