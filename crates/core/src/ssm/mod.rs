//! Models with an internal state that simulate: the hybrid physics + network model
//! ([`Hybrid`](crate::gimbal::Hybrid)) and the neural state-space model ([`NeuralSs`]).
//!
//! Both are `x(n+1) = F(x(n), u(n); p)`, `y(n) = h(x(n); p)`, started from a state
//! `x0(p)` (rest for the hybrid, an encoder of past data for the neural model). One
//! least-squares problem ([`Simulation`]) trains either on the free-run simulation error,
//! with the exact Jacobian by forward sensitivities `S = dx/dp`:
//! `S(n+1) = F_x S(n) + F_p`, `dy/dp = h_x S + h_p`, `S(start) = dx0/dp`.

mod neural_ss;
mod subspace;
pub(crate) mod train;

pub use neural_ss::{NeuralSs, NeuralSsParts, NeuralSsSpec};
pub use train::{fit, CheckedNeuralSs, LinearStartKind, NeuralSsSettings};

use crate::dataset::Dataset;
use crate::kernels::{self, Kernel, MulAdd};
use crate::optim::normal::{fold_rows, mirror_lower};
use crate::optim::LeastSquares;
use rayon::prelude::*;

/// A simulated state beyond this magnitude (in the model's units) means the simulation
/// diverged: the error is then infinite, so Levenberg-Marquardt rejects the step.
const DIVERGED: f64 = 1e6;

/// Rows of the Jacobian gathered before they are folded into `J^T J` by one matrix product.
const BLOCK: usize = 1024;

/// One window's SSE, `J^T J` (full, row-major) and `J^T e`.
type Normal = (f64, Vec<f64>, Vec<f64>);

/// Buffers a model's step works in, kept by the caller so that the hot loop allocates
/// nothing.
#[derive(Debug, Default)]
pub struct Scratch {
    bufs: Vec<Vec<f64>>,
    /// Buffers for what a caller holding some of `bufs` calls ([`Scratch::take_nested`]).
    inner: Option<Box<Scratch>>,
}

impl Scratch {
    /// `N` zeroed buffers of the given lengths.
    pub(crate) fn take<const N: usize>(&mut self, lens: [usize; N]) -> [&mut [f64]; N] {
        zeroed(&mut self.bufs, lens)
    }

    /// `N` zeroed buffers, and a scratch of their own for the functions called with them.
    pub(crate) fn take_nested<const N: usize>(
        &mut self,
        lens: [usize; N],
    ) -> ([&mut [f64]; N], &mut Scratch) {
        let inner = self.inner.get_or_insert_with(Box::default);
        (zeroed(&mut self.bufs, lens), inner)
    }
}

/// The first `N` of `bufs` (made if missing), zeroed to the given lengths.
fn zeroed<const N: usize>(bufs: &mut Vec<Vec<f64>>, lens: [usize; N]) -> [&mut [f64]; N] {
    if bufs.len() < N {
        bufs.resize_with(N, Vec::new);
    }
    let mut bufs = bufs.iter_mut();
    std::array::from_fn(|i| {
        let v = bufs.next().expect("as many buffers as asked for");
        v.clear();
        v.resize(lens[i], 0.0);
        &mut v[..]
    })
}

/// The dynamics and output of a state model, with their derivatives.
pub trait StateModel: Sync {
    /// What depends on the parameters and the sample rate only (a discretisation).
    type Setup: Sync;
    /// Length of the state `x`.
    fn n_states(&self) -> usize;
    /// Number of input channels `u`.
    fn n_inputs(&self) -> usize;
    /// Number of output channels `y`.
    fn n_outputs(&self) -> usize;
    /// Length of the parameter vector `p` training moves.
    fn n_params(&self) -> usize;
    /// Samples before a window's start that its initial state is computed from; a model
    /// that only starts from rest returns `None` and is simulated over whole records.
    fn history(&self) -> Option<usize>;
    /// `None` where the parameters are unphysical. `sensitivities` asks for what
    /// [`StateModel::step`]'s Jacobians need.
    fn setup(&self, params: &[f64], fs: f64, sensitivities: bool) -> Option<Self::Setup>;
    /// The state at sample `start` of the record `(u, y)`, and `dx0/dp` (`nx x np`,
    /// row-major) when asked.
    #[allow(clippy::too_many_arguments)]
    fn initial(
        &self,
        setup: &Self::Setup,
        params: &[f64],
        u: &[Vec<f64>],
        y: &[Vec<f64>],
        start: usize,
        x0: &mut [f64],
        dx0: Option<&mut [f64]>,
    );
    /// `next = F(x, u)`; with `jac`, also `F_x` (`nx x nx`) and `F_p` (`nx x np`), row-major.
    #[allow(clippy::too_many_arguments)]
    fn step(
        &self,
        setup: &Self::Setup,
        params: &[f64],
        x: &[f64],
        u: &[f64],
        next: &mut [f64],
        jac: Option<(&mut [f64], &mut [f64])>,
        scratch: &mut Scratch,
    );
    /// `F_u` (`nx x nu`, row-major) at `(x, u)`: how the next state moves with the input
    /// (linearisation and model predictive control; training needs only `F_x` and `F_p`).
    #[allow(clippy::too_many_arguments)]
    fn input_jacobian(
        &self,
        setup: &Self::Setup,
        params: &[f64],
        x: &[f64],
        u: &[f64],
        fu: &mut [f64],
        scratch: &mut Scratch,
    );
    /// `y = h(x)`; with `jac`, also `h_x` (`ny x nx`) and `h_p` (`ny x np`), row-major.
    fn output(
        &self,
        setup: &Self::Setup,
        params: &[f64],
        x: &[f64],
        y: &mut [f64],
        jac: Option<(&mut [f64], &mut [f64])>,
        scratch: &mut Scratch,
    );
}

/// One record in the model's units: channels of inputs and outputs, and its sample rate.
#[derive(Debug, Clone)]
pub struct SimRecord {
    /// Input channels, each a full record.
    pub u: Vec<Vec<f64>>,
    /// Measured output channels, as long as the inputs.
    pub y: Vec<Vec<f64>>,
    /// Sample rate in Hz.
    pub fs: f64,
}

impl SimRecord {
    /// A record's channels as they are (physical units).
    pub fn of(ds: &Dataset) -> Self {
        let data = |chs: &[crate::dataset::Channel]| chs.iter().map(|c| c.data.clone()).collect();
        SimRecord {
            u: data(ds.inputs()),
            y: data(ds.outputs()),
            fs: ds.fs(),
        }
    }

    fn len(&self) -> usize {
        self.u[0].len()
    }
}

/// A stretch `[start, end)` of record `record` that is simulated from its own initial
/// state and scored from `score` on.
#[derive(Debug, Clone, Copy)]
struct Window {
    record: usize,
    start: usize,
    score: usize,
    end: usize,
}

/// A simulation that left the divergence bound: the first sample it could not predict, and the
/// outputs before it (one vector per channel, from the simulation's start).
#[derive(Debug, Clone, PartialEq)]
pub struct Diverged {
    /// The first sample (an index into the record) whose output could not be computed.
    pub sample: usize,
    /// The outputs at samples `start..sample`.
    pub outputs: Vec<Vec<f64>>,
}

/// Simulates `model` over `u` from the state it takes at `start`, returning the outputs at
/// samples `start..end` (one vector per channel), or where the simulation diverged.
pub fn simulate<M: StateModel>(
    model: &M,
    params: &[f64],
    record: &SimRecord,
    start: usize,
    end: usize,
) -> std::result::Result<Vec<Vec<f64>>, Diverged> {
    let mut out = vec![Vec::with_capacity(end - start); model.n_outputs()];
    match run(model, params, record, start, end, |_, _, y| {
        for (ch, v) in out.iter_mut().zip(y) {
            ch.push(*v);
        }
    }) {
        Ok(()) => Ok(out),
        Err(sample) => Err(Diverged {
            sample,
            outputs: out,
        }),
    }
}

/// The free run of a model that starts from its own start state, over the whole of `ds`:
/// the first `init` samples take the measured values (they are not scored); a divergence is
/// the error that carries the outputs up to it.
pub(crate) fn predict_whole<M: StateModel>(
    model: &M,
    params: &[f64],
    ds: &Dataset,
    init: usize,
) -> crate::error::Result<crate::prediction::Prediction> {
    let (mut outputs, diverged) = match simulate(model, params, &SimRecord::of(ds), 0, ds.len()) {
        Ok(y) => (y, None),
        Err(d) => (d.outputs, Some(d.sample)),
    };
    for (y, measured) in outputs.iter_mut().zip(ds.outputs()) {
        let n = init.min(y.len());
        y[..n].copy_from_slice(&measured.data[..n]);
    }
    let prediction = crate::prediction::Prediction {
        outputs,
        first: init,
    };
    match diverged {
        Some(sample) => Err(prediction.diverged_at(sample)),
        None => Ok(prediction),
    }
}

/// Simulates `model` over samples `start..end` of `record` without sensitivities, showing
/// each sample's index, state and outputs to `visit`; on divergence, the first sample it
/// could not reach (`start` where the parameters are unphysical).
#[inline]
pub(crate) fn run<M: StateModel>(
    model: &M,
    params: &[f64],
    record: &SimRecord,
    start: usize,
    end: usize,
    mut visit: impl FnMut(usize, &[f64], &[f64]),
) -> std::result::Result<(), usize> {
    let setup = model.setup(params, record.fs, false).ok_or(start)?;
    let mut x = vec![0.0; model.n_states()];
    let mut next = vec![0.0; model.n_states()];
    let mut u = vec![0.0; model.n_inputs()];
    let mut y = vec![0.0; model.n_outputs()];
    let mut scratch = Scratch::default();
    model.initial(&setup, params, &record.u, &record.y, start, &mut x, None);
    for n in start..end {
        model.output(&setup, params, &x, &mut y, None, &mut scratch);
        visit(n, &x, &y);
        gather(&record.u, n, &mut u);
        model.step(&setup, params, &x, &u, &mut next, None, &mut scratch);
        if !bounded(&next) {
            return Err(n + 1);
        }
        std::mem::swap(&mut x, &mut next);
    }
    Ok(())
}

/// The spectral radius of the state Jacobian `F_x` along the free run of `model` from
/// `start`, at every `stride`-th sample: `(sample, radius)` pairs, the evidence of
/// [`crate::stability`]; up to the divergence where the simulation diverges, none where the
/// parameters are unphysical.
pub(crate) fn recursion_moduli<M: StateModel>(
    model: &M,
    params: &[f64],
    record: &SimRecord,
    (start, end): (usize, usize),
    stride: usize,
) -> Vec<(usize, f64)> {
    let Some(setup) = model.setup(params, record.fs, true) else {
        return Vec::new();
    };
    let nx = model.n_states();
    let mut x = vec![0.0; nx];
    let mut next = vec![0.0; nx];
    let mut u = vec![0.0; model.n_inputs()];
    let mut y = vec![0.0; model.n_outputs()];
    let (mut fx, mut fp) = (vec![0.0; nx * nx], vec![0.0; nx * model.n_params()]);
    let mut scratch = Scratch::default();
    let mut moduli = Vec::with_capacity((end - start) / stride + 1);
    model.initial(&setup, params, &record.u, &record.y, start, &mut x, None);
    for n in start..end {
        model.output(&setup, params, &x, &mut y, None, &mut scratch);
        gather(&record.u, n, &mut u);
        let linearise = (n - start) % stride == 0;
        let jac = linearise.then_some((&mut fx[..], &mut fp[..]));
        model.step(&setup, params, &x, &u, &mut next, jac, &mut scratch);
        if linearise {
            moduli.push((n, crate::stability::spectral_radius(nx, &fx)));
        }
        if !bounded(&next) {
            break;
        }
        std::mem::swap(&mut x, &mut next);
    }
    moduli
}

/// Whether a simulated state is still finite and inside [`DIVERGED`].
pub(crate) fn bounded(x: &[f64]) -> bool {
    x.iter().all(|v| v.is_finite() && v.abs() < DIVERGED)
}

fn gather(channels: &[Vec<f64>], n: usize, out: &mut [f64]) {
    for (o, ch) in out.iter_mut().zip(channels) {
        *o = ch[n];
    }
}

/// The free-run simulation error of a state model over windows of records.
pub struct Simulation<'a, M> {
    model: &'a M,
    records: &'a [SimRecord],
    windows: Vec<Window>,
}

impl<'a, M: StateModel> Simulation<'a, M> {
    /// Every record simulated whole and scored from sample `skip` on (a record's
    /// initialisation window). A model with a history starts after it (or at `skip` when
    /// that is later); a model that starts from rest starts at the record's first sample.
    pub fn full(model: &'a M, records: &'a [SimRecord], skip: usize) -> Self {
        let first = model.history().unwrap_or(0).max(skip);
        let start = model.history().map_or(0, |_| first);
        let windows = records
            .iter()
            .enumerate()
            .filter(|(_, r)| r.len() > first)
            .map(|(record, r)| Window {
                record,
                start,
                score: first,
                end: r.len(),
            })
            .collect();
        Simulation {
            model,
            records,
            windows,
        }
    }

    /// Windows of `horizon` samples, each from its own initial state (multiple shooting),
    /// starting every `horizon` samples. A model that only starts from rest has no state to
    /// start a window with: it gets the first `horizon` samples of each record instead, so a
    /// growing horizon reaches the whole records without ever leaving rest.
    pub fn windows(model: &'a M, records: &'a [SimRecord], skip: usize, horizon: usize) -> Self {
        let horizon = horizon.max(1);
        let Some(history) = model.history() else {
            let mut prefixes = Self::full(model, records, skip);
            for w in &mut prefixes.windows {
                w.end = w.end.min(w.score + horizon);
            }
            return prefixes;
        };
        let first = history.max(skip);
        let mut windows = Vec::new();
        for (record, r) in records.iter().enumerate() {
            let mut start = first;
            while start < r.len() {
                let end = (start + horizon).min(r.len());
                windows.push(Window {
                    record,
                    start,
                    score: start,
                    end,
                });
                start = end;
            }
        }
        Simulation {
            model,
            records,
            windows,
        }
    }

    /// SSE of one window and, with `normal`, its `J^T J` (full) and `J^T e`, compiled as
    /// [`kernels::run`] says: the sensitivity and `J^T e` updates fuse under FMA; the
    /// simulation itself never does, so its bits are the same in every copy.
    fn window(&self, params: &[f64], w: Window, normal: bool) -> Option<Normal> {
        struct WindowKernel<'s, 'a, M> {
            problem: &'s Simulation<'a, M>,
            params: &'s [f64],
            window: Window,
            normal: bool,
        }
        impl<M: StateModel> Kernel for WindowKernel<'_, '_, M> {
            type Output = Option<Normal>;
            #[inline(always)]
            fn body<F: MulAdd>(self) -> Option<Normal> {
                (self.problem).window_impl::<F>(self.params, self.window, self.normal)
            }
        }
        kernels::run(WindowKernel {
            problem: self,
            params,
            window: w,
            normal,
        })
    }

    #[inline(always)]
    fn window_impl<F: MulAdd>(&self, params: &[f64], w: Window, normal: bool) -> Option<Normal> {
        let m = self.model;
        let (nx, ny, np) = (m.n_states(), m.n_outputs(), m.n_params());
        let record = &self.records[w.record];
        if !normal {
            let mut sse = 0.0;
            run(m, params, record, w.start, w.end, |n, _, y| {
                if n >= w.score {
                    for (k, v) in y.iter().enumerate() {
                        let e = record.y[k][n] - v;
                        sse += e * e;
                    }
                }
            })
            .ok()?;
            return sse.is_finite().then_some((sse, Vec::new(), Vec::new()));
        }
        let setup = m.setup(params, record.fs, true)?;
        let mut x = vec![0.0; nx];
        let mut next = vec![0.0; nx];
        let mut u = vec![0.0; m.n_inputs()];
        let mut y = vec![0.0; ny];
        let mut sse = 0.0;
        let mut scratch = Scratch::default();
        let mut s = vec![0.0; nx * np];
        let mut s_next = vec![0.0; nx * np];
        let (mut fx, mut fp) = (vec![0.0; nx * nx], vec![0.0; nx * np]);
        let (mut hx, mut hp) = (vec![0.0; ny * nx], vec![0.0; ny * np]);
        let mut jtj = vec![0.0; np * np];
        let mut jte = vec![0.0; np];
        // Jacobian rows (`dy/dp` per scored output), column-major `np x block`.
        let block = BLOCK.min((w.end - w.score) * ny);
        let mut rows = vec![0.0; np * block];
        let mut filled = 0;
        m.initial(
            &setup,
            params,
            &record.u,
            &record.y,
            w.start,
            &mut x,
            Some(&mut s),
        );
        for n in w.start..w.end {
            m.output(
                &setup,
                params,
                &x,
                &mut y,
                Some((&mut hx, &mut hp)),
                &mut scratch,
            );
            for k in (0..ny).filter(|_| n >= w.score) {
                let e = record.y[k][n] - y[k];
                sse += e * e;
                let row = &mut rows[filled * np..(filled + 1) * np];
                row.copy_from_slice(&hp[k * np..(k + 1) * np]);
                for (i, &h) in hx[k * nx..(k + 1) * nx].iter().enumerate() {
                    if h != 0.0 {
                        for (r, &si) in row.iter_mut().zip(&s[i * np..(i + 1) * np]) {
                            *r = F::mul_add(h, si, *r);
                        }
                    }
                }
                for (g, &r) in jte.iter_mut().zip(row.iter()) {
                    *g = F::mul_add(r, e, *g);
                }
                filled += 1;
                if filled == block {
                    fold_rows(&mut jtj, &rows, np, filled);
                    filled = 0;
                }
            }
            gather(&record.u, n, &mut u);
            m.step(
                &setup,
                params,
                &x,
                &u,
                &mut next,
                Some((&mut fx, &mut fp)),
                &mut scratch,
            );
            if !bounded(&next) {
                return None;
            }
            // S(n+1) = F_x S(n) + F_p.
            s_next.copy_from_slice(&fp);
            for i in 0..nx {
                let out = &mut s_next[i * np..(i + 1) * np];
                for (j, &a) in fx[i * nx..(i + 1) * nx].iter().enumerate() {
                    if a != 0.0 {
                        for (o, &sj) in out.iter_mut().zip(&s[j * np..(j + 1) * np]) {
                            *o = F::mul_add(a, sj, *o);
                        }
                    }
                }
            }
            std::mem::swap(&mut s, &mut s_next);
            std::mem::swap(&mut x, &mut next);
        }
        fold_rows(&mut jtj, &rows, np, filled);
        (sse.is_finite() && jte.iter().all(|v| v.is_finite())).then_some((sse, jtj, jte))
    }

    /// Every window in parallel, reduced in window order so that results repeat bit for bit.
    fn all(&self, params: &[f64], normal: bool) -> Option<Vec<Normal>> {
        self.windows
            .par_iter()
            .map(|&w| self.window(params, w, normal))
            .collect()
    }
}

impl<M: StateModel> LeastSquares for Simulation<'_, M> {
    fn n_params(&self) -> usize {
        self.model.n_params()
    }

    fn n_residuals(&self) -> usize {
        self.windows.iter().map(|w| w.end - w.score).sum::<usize>() * self.model.n_outputs()
    }

    fn sse(&self, params: &[f64]) -> f64 {
        self.all(params, false)
            .map_or(f64::INFINITY, |parts| parts.iter().map(|p| p.0).sum())
    }

    fn normal_equations(&self, params: &[f64], jtj: &mut [f64], jte: &mut [f64]) -> f64 {
        jtj.fill(0.0);
        jte.fill(0.0);
        let Some(parts) = self.all(params, true) else {
            return f64::INFINITY;
        };
        let mut sse = 0.0;
        for (s, a, g) in parts {
            sse += s;
            jtj.iter_mut().zip(&a).for_each(|(t, v)| *t += v);
            jte.iter_mut().zip(&g).for_each(|(t, v)| *t += v);
        }
        mirror_lower(jtj, self.model.n_params());
        sse
    }
}
