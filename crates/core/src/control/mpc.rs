//! Model predictive control of the rate loop on a learned state model: the hybrid (or the
//! physics model alone) or a neural state-space model, rolled forward as it was trained.
//!
//! Each sample the controller
//! 1. updates its estimate of the model's state and of an input disturbance `d` (V) from
//!    the gyro's reading, with a steady-state Kalman gain from the model linearised at rest
//!    applied to the nonlinear model. The base's motion reaches an inertially held gimbal as
//!    a torque (the pivot's spring and the damping act on the angle and rate relative to
//!    the base), which is what an input disturbance is; estimating it as a random walk
//!    (one that leaks what the gyro cannot see, [`DISTURBANCE_LEAK_HZ`]) is the loop's
//!    integral action, so a torque or a model error leaves no rate offset;
//! 2. takes one Gauss-Newton step (a real-time iteration) on
//!    `sum_k (y(n+k) - r)^2 + move_weight sum_k (u(n+k) - u(n+k-1))^2` over the horizon:
//!    the model is rolled forward from the estimate under the plan left by the previous
//!    sample (shifted by one), the outputs' derivatives with respect to a correction of each
//!    block of the plan propagated along the way with the exact `F_x`, `F_u` and `h_x`, and
//!    the small regularised least-squares problem in the corrections is solved by Cholesky;
//!    the plan is clipped to the amplifier's unclipped range;
//! 3. outputs the plan's first input and predicts the state at the next sample with it.
//!
//! Nothing is allocated after [`Mpc`] is built. A step whose reading, prediction or solution
//! is not finite leaves the estimate or the plan as it was (and is counted,
//! [`Mpc::failures`]), so the output is always finite and inside the limit.

use super::plant::{fixed_point, Plant};
use super::simulate::Regulator;
use crate::error::{CoreError, Result};
use crate::gimbal::{Hybrid, TwinParams};
use crate::model::Model;
use crate::scaling::MinMax;
use crate::ssm::{NeuralSs, Scratch, StateModel};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::{factor, solve};
use faer::linalg::solvers::Solve;
use faer::{Mat, Par};
use serde::{Deserialize, Serialize};

/// Longest horizon accepted (samples): 4 s at 2500 Hz; beyond it a typo is the likely cause.
pub const MAX_HORIZON: usize = 10_000;
/// Most blocked moves accepted: the moves problem is factorised every sample.
pub const MAX_MOVES: usize = 200;
/// Doublings of the estimator's Riccati iteration before it is declared divergent: 2^64
/// plain iterations.
const RICCATI_DOUBLINGS: usize = 64;
/// The corner (Hz) below which the estimated input disturbance leaks back to zero. A
/// torque that never changes leaves the rate alone (the pivot's spring takes it: the rate
/// has a zero at DC), so the gyro cannot see it, and a disturbance that walks without a
/// leak would make the estimator's Riccati equation unsolvable; leaking what is slower than
/// the base's motion (0.2 Hz and up) costs the rate nothing.
pub const DISTURBANCE_LEAK_HZ: f64 = 0.05;

/// How the predictive controller predicts, weighs and estimates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MpcSettings {
    /// Samples predicted.
    pub horizon: usize,
    /// Blocked input moves over the horizon: the corrections the optimiser chooses, each
    /// held over an equal share of the horizon.
    pub moves: usize,
    /// Weight of the squared input increments against the squared rate errors
    /// (`(rad/s / V)^2`): larger is gentler and less sensitive to noise; it also makes the
    /// moves problem well posed.
    pub move_weight: f64,
    /// The most input the plan may ask for (V): the amplifier's unclipped range
    /// ([`TwinParams::unclipped_input`]). Beyond it the amplifier clips and the model no
    /// longer predicts the plant (and the hardware may suffer).
    pub input_limit: f64,
    /// The gyro's noise (RMS, rad/s) the estimator weighs its readings with.
    pub noise_rms: f64,
    /// The input disturbance's change per sample (RMS, V) the estimator expects: larger
    /// tracks faster torques (the base's motion) and lets more noise through.
    pub disturbance_rms: f64,
}

impl Default for MpcSettings {
    /// 60 samples (24 ms at 2500 Hz) in 6 moves, the default twin's unclipped range and
    /// gyro noise. On the helicopter's base with the twin-trained hybrid, horizons of 20 to
    /// 100 samples, 3 to 10 moves and move weights of 1e-6 to 1e-1 all held the jitter
    /// within 10 % of each other (heavier weights smooth the input); the disturbance's step
    /// matters most: 3e-4 V let 1.5 times the jitter through, 3e-3 V gained under 5 % for
    /// twice the input activity.
    fn default() -> Self {
        let twin = TwinParams::default();
        MpcSettings {
            horizon: 60,
            moves: 6,
            move_weight: 1e-2,
            input_limit: twin
                .unclipped_input()
                .expect("the default twin's amplifier clips at its supply"),
            noise_rms: twin.sensor.noise_std,
            disturbance_rms: 1e-3,
        }
    }
}

impl MpcSettings {
    /// Checks every setting; the error names the field.
    pub fn check(&self) -> Result<()> {
        let bad = |field: &str, why: String| Err(CoreError::setting(field, why));
        if !(1..=MAX_HORIZON).contains(&self.horizon) {
            return bad(
                "horizon",
                format!("must be 1 to {MAX_HORIZON} samples, got {}", self.horizon),
            );
        }
        if !(1..=MAX_MOVES.min(self.horizon)).contains(&self.moves) {
            return bad(
                "moves",
                format!(
                    "must be 1 to {} (at most one per predicted sample, at most {MAX_MOVES}), got {}",
                    MAX_MOVES.min(self.horizon),
                    self.moves
                ),
            );
        }
        let positive = [
            ("move-weight", self.move_weight, "(rad/s / V)^2"),
            ("input-limit", self.input_limit, "V"),
            ("noise-rms", self.noise_rms, "rad/s"),
            ("disturbance-rms", self.disturbance_rms, "V"),
        ];
        for (field, v, unit) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(
                    field,
                    format!("must be a positive number of {unit}, got {v}"),
                );
            }
        }
        Ok(())
    }
}

/// A state model as the controller runs it, in volts in and rad/s out: the model's input is
/// `su.apply(u + d)`, the rate `sy.invert(h(x))` (identities for the hybrid).
struct Learned<M: StateModel> {
    model: M,
    setup: M::Setup,
    params: Vec<f64>,
    su: MinMax,
    sy: MinMax,
}

/// The buffers of one control step.
struct Work {
    x: Vec<f64>,
    next: Vec<f64>,
    fx: Vec<f64>,
    fp: Vec<f64>,
    fu: Vec<f64>,
    hx: Vec<f64>,
    hp: Vec<f64>,
    /// `dx/d(move)` now and at the next sample, `nx x moves` row-major.
    s: Vec<f64>,
    s_next: Vec<f64>,
    /// Predicted rates over the horizon.
    y: Vec<f64>,
    /// `dy/d(move)`, `horizon x moves` row-major.
    g: Vec<f64>,
    /// The normal matrix and right-hand side of the moves problem.
    h: Mat<f64>,
    rhs: Mat<f64>,
    /// Cholesky's workspace.
    mem: MemBuffer,
    scratch: Scratch,
}

impl<M: StateModel> Learned<M> {
    /// The rate (rad/s) at state `x`; with `hx`, also its derivative (rad/s per state unit).
    fn rate(&self, x: &[f64], hx: Option<(&mut [f64], &mut [f64])>, scratch: &mut Scratch) -> f64 {
        let mut y = [0.0];
        self.model
            .output(&self.setup, &self.params, x, &mut y, hx, scratch);
        self.sy.invert(y[0])
    }

    /// `next = F(x, su(v))` for the input plus disturbance `v` (V), without derivatives.
    fn step(&self, x: &[f64], v: f64, next: &mut [f64], scratch: &mut Scratch) {
        let v = [self.su.apply(v)];
        self.model
            .step(&self.setup, &self.params, x, &v, next, None, scratch);
    }

    /// Rolls the model from `x0` under `plan` (V per sample) with the disturbance `d` held:
    /// `w.y[k]` is the rate after `k + 1` samples, `w.g` its derivatives with respect to a
    /// correction added to every input of block `j` (`starts[j]..starts[j + 1]`). Whether
    /// everything stayed finite.
    fn rollout(&self, x0: &[f64], d: f64, plan: &[f64], starts: &[usize], w: &mut Work) -> bool {
        let nx = x0.len();
        let moves = starts.len() - 1;
        let (gain_u, unit_y) = (self.su.gain(), self.sy.unit());
        w.x.copy_from_slice(x0);
        w.s.fill(0.0);
        let mut block = 0;
        for (k, &u) in plan.iter().enumerate() {
            if k == starts[block + 1] {
                block += 1;
            }
            let v = [self.su.apply(u + d)];
            let jac = Some((&mut w.fx[..], &mut w.fp[..]));
            self.model.step(
                &self.setup,
                &self.params,
                &w.x,
                &v,
                &mut w.next,
                jac,
                &mut w.scratch,
            );
            self.model.input_jacobian(
                &self.setup,
                &self.params,
                &w.x,
                &v,
                &mut w.fu,
                &mut w.scratch,
            );
            // S(k+1) = F_x S(k) + F_u su' e_block.
            for i in 0..nx {
                let row = &mut w.s_next[i * moves..(i + 1) * moves];
                row.fill(0.0);
                for (l, &a) in w.fx[i * nx..(i + 1) * nx].iter().enumerate() {
                    if a != 0.0 {
                        for (o, &sl) in row.iter_mut().zip(&w.s[l * moves..(l + 1) * moves]) {
                            *o += a * sl;
                        }
                    }
                }
                row[block] += w.fu[i] * gain_u;
            }
            std::mem::swap(&mut w.s, &mut w.s_next);
            std::mem::swap(&mut w.x, &mut w.next);
            // dy/d(move) = sy' h_x S.
            w.y[k] = self.rate(&w.x, Some((&mut w.hx, &mut w.hp)), &mut w.scratch);
            let g = &mut w.g[k * moves..(k + 1) * moves];
            g.fill(0.0);
            for (l, &h) in w.hx.iter().enumerate() {
                if h != 0.0 {
                    for (o, &sl) in g.iter_mut().zip(&w.s[l * moves..(l + 1) * moves]) {
                        *o += unit_y * h * sl;
                    }
                }
            }
            if !w.y[k].is_finite() {
                return false;
            }
        }
        true
    }
}

/// The model predictive controller on a state model `M` ([`Hybrid`] or [`NeuralSs`]).
pub struct Mpc<M: StateModel> {
    learned: Learned<M>,
    settings: MpcSettings,
    fs: f64,
    /// The steady-state Kalman gain: the states', then the disturbance's, per rad/s of
    /// innovation.
    gain: Vec<f64>,
    rest: Vec<f64>,
    /// The estimate, as predicted for the coming sample.
    x: Vec<f64>,
    d: f64,
    /// The disturbance's leak per sample.
    leak: f64,
    /// The input held over the last sample (V).
    last: f64,
    /// The plan from this sample on (V per sample).
    plan: Vec<f64>,
    /// Where each block starts, and the horizon at the end.
    starts: Vec<usize>,
    work: Work,
    failures: usize,
}

impl Mpc<Hybrid> {
    /// The controller on the hybrid (or, without a network, the physics model) at `fs`.
    pub fn hybrid(model: &Hybrid, fs: f64, settings: &MpcSettings) -> Result<Self> {
        settings.check()?;
        let setup = model
            .setup(model.params(), fs, false)
            .ok_or_else(|| CoreError::setting("model", "its physical parameters are unphysical"))?;
        let rest = setup.rest().to_vec();
        let plant = Plant::of(&Model::Hybrid(model.clone()), fs)?;
        let unit = MinMax {
            min: -1.0,
            max: 1.0,
        };
        let learned = Learned {
            params: model.params().to_vec(),
            model: model.clone(),
            setup,
            su: unit,
            sy: unit,
        };
        Mpc::build(learned, rest, &plant, settings, fs)
    }
}

impl Mpc<NeuralSs> {
    /// The controller on a neural state-space model (one input, one output) at `fs`,
    /// started at the fixed point of its state equation with zero input.
    pub fn neural_ss(model: &NeuralSs, fs: f64, settings: &MpcSettings) -> Result<Self> {
        settings.check()?;
        let plant = Plant::of(&Model::NeuralSs(model.clone()), fs)?;
        let spec = model.spec();
        let (su, sy) = (spec.input_scaling[0], spec.output_scaling[0]);
        let rest = fixed_point(model, model.params(), su.apply(0.0))?;
        let learned = Learned {
            params: model.params().to_vec(),
            model: model.clone(),
            setup: (),
            su,
            sy,
        };
        Mpc::build(learned, rest, &plant, settings, fs)
    }
}

impl<M: StateModel> Mpc<M> {
    fn build(
        learned: Learned<M>,
        rest: Vec<f64>,
        plant: &Plant,
        settings: &MpcSettings,
        fs: f64,
    ) -> Result<Self> {
        let nx = learned.model.n_states();
        let np = learned.params.len();
        let (n, m) = (settings.horizon, settings.moves);
        let leak = std::f64::consts::TAU * DISTURBANCE_LEAK_HZ / fs;
        let gain = kalman_gain(plant, settings, leak)?;
        let work = Work {
            x: vec![0.0; nx],
            next: vec![0.0; nx],
            fx: vec![0.0; nx * nx],
            fp: vec![0.0; nx * np],
            fu: vec![0.0; nx],
            hx: vec![0.0; nx],
            hp: vec![0.0; np],
            s: vec![0.0; nx * m],
            s_next: vec![0.0; nx * m],
            y: vec![0.0; n],
            g: vec![0.0; n * m],
            h: Mat::zeros(m, m),
            rhs: Mat::zeros(m, 1),
            mem: MemBuffer::new(factor::cholesky_in_place_scratch::<f64>(
                m,
                Par::Seq,
                Default::default(),
            )),
            scratch: Scratch::default(),
        };
        let mut mpc = Mpc {
            learned,
            settings: *settings,
            fs,
            gain,
            x: rest.clone(),
            rest,
            d: 0.0,
            leak,
            last: 0.0,
            plan: vec![0.0; n],
            starts: (0..=m).map(|j| j * n / m).collect(),
            work,
            failures: 0,
        };
        // One step sizes the model's scratch buffers, so the loop allocates nothing.
        let (x, plan) = (mpc.x.clone(), mpc.plan.clone());
        mpc.learned
            .rollout(&x, 0.0, &plan, &mpc.starts, &mut mpc.work);
        mpc.learned
            .step(&x, 0.0, &mut mpc.work.next, &mut mpc.work.scratch);
        Ok(mpc)
    }

    /// The settings it runs with.
    pub fn settings(&self) -> &MpcSettings {
        &self.settings
    }

    /// Samples whose reading, prediction or moves problem was not finite: the estimate was
    /// not corrected, or the plan was kept as it was.
    pub fn failures(&self) -> usize {
        self.failures
    }

    /// Where each block of the plan starts, then the horizon: block `j` is
    /// `starts[j]..starts[j + 1]`.
    pub fn block_starts(&self) -> &[usize] {
        &self.starts
    }

    /// What each Gauss-Newton step linearises: the rates (rad/s) the model predicts for the
    /// `horizon` samples after the coming one, from the state the estimator holds for it,
    /// under the inputs `plan` (V, one per sample of the horizon), and their derivatives with
    /// respect to a correction added to each block of `plan` (`horizon x moves`,
    /// row-major).
    pub fn predict(&mut self, plan: &[f64]) -> Result<(&[f64], &[f64])> {
        if plan.len() != self.settings.horizon {
            return Err(CoreError::setting(
                "plan",
                format!(
                    "needs one input per sample of the {}-sample horizon, got {}",
                    self.settings.horizon,
                    plan.len()
                ),
            ));
        }
        if !self
            .learned
            .rollout(&self.x, self.d, plan, &self.starts, &mut self.work)
        {
            return Err(CoreError::Numerical(
                "the model's prediction under this plan is not finite".into(),
            ));
        }
        Ok((&self.work.y, &self.work.g))
    }

    /// One Gauss-Newton step on the plan towards holding the rate at `r`; `false` (the plan
    /// untouched) where the prediction or the solution is not finite.
    fn optimise(&mut self, r: f64) -> bool {
        let (n, m) = (self.settings.horizon, self.settings.moves);
        let lambda = self.settings.move_weight;
        let w = &mut self.work;
        if !self
            .learned
            .rollout(&self.x, self.d, &self.plan, &self.starts, w)
        {
            return false;
        }
        // (G^T G + lambda D^T D) delta = G^T (r - y) - lambda D^T a, with `a_j` the
        // plan's increment into block j and `D` the differences of the corrections
        // (the one before the first is zero: the last input is held).
        for i in 0..m {
            for j in 0..=i {
                let mut v = 0.0;
                for k in 0..n {
                    v += w.g[k * m + i] * w.g[k * m + j];
                }
                w.h[(i, j)] = v;
            }
            let mut v = 0.0;
            for k in 0..n {
                v += w.g[k * m + i] * (r - w.y[k]);
            }
            w.rhs[(i, 0)] = v;
        }
        let increment = |j: usize| -> f64 {
            let s = self.starts[j];
            let before = if s == 0 { self.last } else { self.plan[s - 1] };
            self.plan[s] - before
        };
        for j in 0..m {
            w.h[(j, j)] += lambda * if j + 1 < m { 2.0 } else { 1.0 };
            if j + 1 < m {
                w.h[(j + 1, j)] -= lambda;
            }
            let next = if j + 1 < m { increment(j + 1) } else { 0.0 };
            w.rhs[(j, 0)] -= lambda * (increment(j) - next);
        }
        let stack = MemStack::new(&mut w.mem);
        if factor::cholesky_in_place(
            w.h.as_mut(),
            Default::default(),
            Par::Seq,
            stack,
            Default::default(),
        )
        .is_err()
        {
            return false;
        }
        solve::solve_in_place_with_conj(
            w.h.as_ref(),
            faer::Conj::No,
            w.rhs.as_mut(),
            Par::Seq,
            stack,
        );
        if !(0..m).all(|j| w.rhs[(j, 0)].is_finite()) {
            return false;
        }
        let limit = self.settings.input_limit;
        for j in 0..m {
            let delta = w.rhs[(j, 0)];
            for u in &mut self.plan[self.starts[j]..self.starts[j + 1]] {
                *u = (*u + delta).clamp(-limit, limit);
            }
        }
        true
    }
}

impl<M: StateModel> Regulator for Mpc<M> {
    fn fs(&self) -> f64 {
        self.fs
    }

    fn control(&mut self, r: f64, y: f64) -> f64 {
        let nx = self.x.len();
        let w = &mut self.work;
        let innovation = y - self.learned.rate(&self.x, None, &mut w.scratch);
        if innovation.is_finite() {
            for (x, k) in self.x.iter_mut().zip(&self.gain) {
                *x += k * innovation;
            }
            self.d += self.gain[nx] * innovation;
        } else {
            self.failures += 1;
        }
        let limit = self.settings.input_limit;
        if !(r.is_finite() && self.optimise(r)) {
            self.failures += 1;
        }
        let u = self.plan[0].clamp(-limit, limit);
        let w = &mut self.work;
        self.learned
            .step(&self.x, u + self.d, &mut w.next, &mut w.scratch);
        if w.next.iter().all(|v| v.is_finite()) {
            std::mem::swap(&mut self.x, &mut w.next);
            self.d *= 1.0 - self.leak;
        } else {
            // The estimate left the model's domain: start it again from rest.
            self.x.copy_from_slice(&self.rest);
            self.d = 0.0;
            self.failures += 1;
        }
        self.plan.copy_within(1.., 0);
        self.last = u;
        u
    }
}

/// The steady-state Kalman gain (filter form: the reading corrects its own sample) of the
/// model linearised at rest with the input disturbance `d` (V):
/// `[x; d]+ = [[A, b], [0, a]] [x; d] + [b; 0] u`, `y = [c, 0] [x; d]`, the disturbance's
/// step `disturbance_rms`, the reading's noise `noise_rms`, `a` its leak
/// ([`DISTURBANCE_LEAK_HZ`]). The prior covariance solves the filter's Riccati equation,
/// iterated by doubling (structure-preserving doubling: iteration `k` stands for `2^k`
/// plain ones), which the leak's slow mode would otherwise take some 10^5 plain iterations
/// to settle.
fn kalman_gain(plant: &Plant, settings: &MpcSettings, leak: f64) -> Result<Vec<f64>> {
    let nx = plant.b.len();
    let n = nx + 1;
    // The filter's equation is the control one for (A', C'): its A_0 = A', G_0 = C' C / r,
    // H_0 = Q, and H_k tends to the prior covariance.
    let mut a = Mat::<f64>::from_fn(n, n, |i, j| match (i < nx, j < nx) {
        (true, true) => plant.a[j * nx + i],
        (false, true) => plant.b[j],
        (true, false) => 0.0,
        (false, false) => 1.0 - leak,
    });
    let c: Vec<f64> = plant.c.iter().copied().chain([0.0]).collect();
    let r = settings.noise_rms.powi(2);
    let mut g = Mat::<f64>::from_fn(n, n, |i, j| c[i] * c[j] / r);
    let mut h = Mat::<f64>::zeros(n, n);
    h[(nx, nx)] = settings.disturbance_rms.powi(2);
    let eye = Mat::<f64>::identity(n, n);
    for _ in 0..RICCATI_DOUBLINGS {
        let lu = (&eye + &g * &h).partial_piv_lu();
        // W^-1 A and W^-1 G, W = I + G H.
        let wa = lu.solve(&a);
        let wg = lu.solve(&g);
        let next_h = &h + a.transpose() * &h * &wa;
        let next_g = &g + &a * &wg * a.transpose();
        let next_a = &a * &wa;
        let change = (&next_h - &h).norm_max();
        let size = next_h.norm_max();
        (a, g, h) = (next_a, next_g, next_h);
        if !size.is_finite() {
            break;
        }
        if change <= 1e-13 * size {
            let pc: Vec<f64> = (0..n)
                .map(|i| (0..n).map(|j| h[(i, j)] * c[j]).sum())
                .collect();
            let s = c.iter().zip(&pc).map(|(c, v)| c * v).sum::<f64>() + r;
            return Ok(pc.iter().map(|v| v / s).collect());
        }
    }
    Err(CoreError::Numerical(
        "the estimator's Riccati equation does not settle: the model linearised at rest is not observable from the gyro".into(),
    ))
}

/// The predictive controller on any model it can run: a hybrid or physics model, or a
/// neural state-space model (boxed: the two differ in size by their models).
pub enum ModelMpc {
    /// On the hybrid or the physics model.
    Hybrid(Box<Mpc<Hybrid>>),
    /// On a neural state-space model.
    NeuralSs(Box<Mpc<NeuralSs>>),
}

impl ModelMpc {
    /// The controller on `model` at `fs`: the physics model runs as the hybrid without a
    /// network; a NARX network is refused (its state is its past outputs and inputs, not a
    /// state an estimator can correct).
    pub fn of(model: &Model, fs: f64, settings: &MpcSettings) -> Result<Self> {
        Ok(match model {
            Model::Hybrid(h) => ModelMpc::Hybrid(Box::new(Mpc::hybrid(h, fs, settings)?)),
            Model::Physics(m) => ModelMpc::Hybrid(Box::new(Mpc::hybrid(
                &Hybrid::physics_only(*m.params(), Vec::new())?,
                fs,
                settings,
            )?)),
            Model::NeuralSs(m) => {
                ModelMpc::NeuralSs(Box::new(Mpc::neural_ss(m, fs, settings)?))
            }
            Model::Neural(_) => {
                return Err(CoreError::setting(
                    "model",
                    "predictive control needs a state model (hybrid, physics or neural state-space); a NARX network's state is its past samples, which an estimator cannot correct",
                ))
            }
            Model::Equations(_) => return Err(crate::control::plant::equations_not_yet()),
        })
    }

    /// Samples the controller could not do its work in ([`Mpc::failures`]).
    pub fn failures(&self) -> usize {
        match self {
            ModelMpc::Hybrid(m) => m.failures(),
            ModelMpc::NeuralSs(m) => m.failures(),
        }
    }
}

impl Regulator for ModelMpc {
    fn fs(&self) -> f64 {
        match self {
            ModelMpc::Hybrid(m) => m.fs(),
            ModelMpc::NeuralSs(m) => m.fs(),
        }
    }

    fn control(&mut self, r: f64, y: f64) -> f64 {
        match self {
            ModelMpc::Hybrid(m) => m.control(r, y),
            ModelMpc::NeuralSs(m) => m.control(r, y),
        }
    }
}
