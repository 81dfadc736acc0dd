//! The LM benchmark problems, shared by `lm_epoch` and `perf` so both measure the same
//! data and the same initial weights.

use rand::RngExt;
use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};
use sysid_core::narx::{FreeRun, ScaledRecord, SeriesParallel};
use sysid_core::narx::{Structure, StructureKind};
use sysid_core::net::{Activation, Topology};
use sysid_core::optim::LeastSquares;
use sysid_core::rng::{seeded, Rng};

/// One benchmark problem: one record (already in the network's units), structure, network
/// and initial weights.
pub struct Case {
    pub structure: Structure,
    pub topology: Topology,
    pub record: ScaledRecord,
    pub params: Vec<f64>,
}

impl Case {
    pub fn series_parallel(&self) -> SeriesParallel {
        SeriesParallel::new(
            &self.structure,
            self.topology.clone(),
            std::slice::from_ref(&self.record),
        )
        .unwrap()
    }

    pub fn free_run(&self) -> FreeRun {
        FreeRun::new(
            &self.structure,
            self.topology.clone(),
            vec![self.record.clone()],
        )
        .unwrap()
    }
}

/// Uniform input in [-1, 1] through `y(n) = 0.5 y(n-1) - 0.2 y(n-2) + 0.5 tanh(u(n-1))`.
fn record(rng: &mut Rng, samples: usize) -> ScaledRecord {
    let u: Vec<f64> = (0..samples).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut y = vec![0.0; samples];
    for n in 2..samples {
        y[n] = 0.5 * y[n - 1] - 0.2 * y[n - 2] + (u[n - 1]).tanh() * 0.5;
    }
    (vec![u], vec![y])
}

fn case(
    kind: StructureKind,
    hidden: &[usize],
    delays: usize,
    rng: &mut Rng,
    samples: usize,
) -> Case {
    let record = record(rng, samples);
    let structure =
        Structure::new(kind, (0..=delays).collect(), (1..=delays).collect(), 1, 1).unwrap();
    let mut acts = vec![Activation::Tanh; hidden.len()];
    acts.push(Activation::Linear);
    let topology = Topology::new(structure.n_regressors(), hidden, 1, &acts).unwrap();
    let params = topology.init_params(rng);
    Case {
        structure,
        topology,
        record,
        params,
    }
}

/// narx-sp with tanh hidden layers `hidden`, input lags `0..=delays`, output lags
/// `1..=delays`, on `samples` samples.
pub fn series_parallel_case(hidden: &[usize], delays: usize, samples: usize) -> Case {
    case(
        StructureKind::NarxSp,
        hidden,
        delays,
        &mut seeded(1),
        samples,
    )
}

/// Parallel narx as [`series_parallel_case`], initial weights shrunk to 0.3x so that the
/// first simulation stays stable.
pub fn free_run_case(hidden: &[usize], delays: usize, samples: usize) -> Case {
    let mut c = case(StructureKind::Narx, hidden, delays, &mut seeded(3), samples);
    c.params.iter_mut().for_each(|w| *w *= 0.3);
    c
}

/// Counts the calls the optimiser makes.
pub struct Counting<'a> {
    pub inner: &'a dyn LeastSquares,
    pub sse: AtomicUsize,
    pub normal: AtomicUsize,
}

impl<'a> Counting<'a> {
    pub fn new(inner: &'a dyn LeastSquares) -> Self {
        Counting {
            inner,
            sse: AtomicUsize::new(0),
            normal: AtomicUsize::new(0),
        }
    }

    /// `(normal_equations, sse)` calls so far.
    pub fn calls(&self) -> (usize, usize) {
        (self.normal.load(Relaxed), self.sse.load(Relaxed))
    }
}

impl LeastSquares for Counting<'_> {
    fn n_params(&self) -> usize {
        self.inner.n_params()
    }
    fn n_residuals(&self) -> usize {
        self.inner.n_residuals()
    }
    fn sse(&self, params: &[f64]) -> f64 {
        self.sse.fetch_add(1, Relaxed);
        self.inner.sse(params)
    }
    fn normal_equations(&self, params: &[f64], jtj: &mut [f64], jte: &mut [f64]) -> f64 {
        self.normal.fetch_add(1, Relaxed);
        self.inner.normal_equations(params, jtj, jte)
    }
}
