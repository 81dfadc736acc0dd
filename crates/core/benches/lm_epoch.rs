//! LM epoch cost for the thesis's narx-sp (2 tanh hidden, 2+2 delays) on 30,000 samples.
//!
//! `cargo bench -p sysid-core --bench lm_epoch`. An epoch in steady state is one
//! `normal_equations` (J^T J, J^T e at the accepted point) plus one or more `sse` trial
//! evaluations and a Cholesky solve; `lm_epochs_20` measures the whole loop, and the
//! bench prints how many of each call those 20 epochs make. `normal_equations_cached`
//! follows an `sse` at the same point (as LM's accepted steps do), so it reuses the hidden
//! activations; the `1 thread` and `deep` entries show the parallel speed-up and the
//! generic per-sample path.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use rand::RngExt;
use std::hint::black_box;
use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};
use sysid_core::net::{Activation, Topology};
use sysid_core::rng::seeded;
use sysid_core::structure::{Structure, StructureKind};
use sysid_core::train::{
    self, Algorithm, Control, FreeRun, LeastSquares, LmSettings, SeriesParallel, StopRules,
};

const SAMPLES: usize = 30_000;

/// Counts the calls the optimiser makes.
struct Counting<'a> {
    inner: &'a SeriesParallel,
    sse: AtomicUsize,
    normal: AtomicUsize,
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

fn problem() -> (SeriesParallel, Vec<f64>) {
    problem_with(&[2])
}

fn problem_with(hidden: &[usize]) -> (SeriesParallel, Vec<f64>) {
    let mut rng = seeded(1);
    let u: Vec<f64> = (0..SAMPLES).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut y = vec![0.0; SAMPLES];
    for n in 2..SAMPLES {
        y[n] = 0.5 * y[n - 1] - 0.2 * y[n - 2] + (u[n - 1]).tanh() * 0.5;
    }
    let s = Structure::new(StructureKind::NarxSp, vec![0, 1, 2], vec![1, 2], 1, 1).unwrap();
    let mut acts = vec![Activation::Tanh; hidden.len()];
    acts.push(Activation::Linear);
    let topo = Topology::new(s.n_regressors(), hidden, 1, &acts).unwrap();
    let params = topo.init_params(&mut rng);
    (
        SeriesParallel::new(&s, topo, &[(vec![u], vec![y])]).unwrap(),
        params,
    )
}

fn bench(c: &mut Criterion) {
    let (problem, params) = problem();
    let p = problem.n_params();
    let mut group = c.benchmark_group("narx-sp 2h 2+2d 30k");
    group.bench_function("normal_equations", |b| {
        let (mut jtj, mut jte) = (vec![0.0; p * p], vec![0.0; p]);
        b.iter(|| problem.normal_equations(black_box(&params), &mut jtj, &mut jte))
    });
    group.bench_function("normal_equations_cached", |b| {
        let (mut jtj, mut jte) = (vec![0.0; p * p], vec![0.0; p]);
        problem.sse(&params);
        b.iter(|| problem.normal_equations(black_box(&params), &mut jtj, &mut jte))
    });
    group.bench_function("sse", |b| b.iter(|| problem.sse(black_box(&params))));
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    group.bench_function("normal_equations 1 thread", |b| {
        let (mut jtj, mut jte) = (vec![0.0; p * p], vec![0.0; p]);
        b.iter(|| one.install(|| problem.normal_equations(black_box(&params), &mut jtj, &mut jte)))
    });
    group.bench_function("sse 1 thread", |b| {
        b.iter(|| one.install(|| problem.sse(black_box(&params))))
    });
    let rules = StopRules {
        epochs: 20,
        min_grad: 0.0,
        ..StopRules::default()
    };
    group.bench_function("lm_epochs_20", |b| {
        b.iter_batched(
            || params.clone(),
            |w| {
                train::run(
                    &problem,
                    w,
                    &Algorithm::Lm(LmSettings::default()),
                    &rules,
                    &mut |_| Control::Continue,
                )
                .unwrap()
            },
            BatchSize::SmallInput,
        )
    });
    group.finish();
    let counting = Counting {
        inner: &problem,
        sse: AtomicUsize::new(0),
        normal: AtomicUsize::new(0),
    };
    let lm = Algorithm::Lm(LmSettings::default());
    train::run(&counting, params.clone(), &lm, &rules, &mut |_| {
        Control::Continue
    })
    .unwrap();
    eprintln!(
        "lm_epochs_20 makes {} normal_equations and {} sse calls",
        counting.normal.load(Relaxed),
        counting.sse.load(Relaxed)
    );

    let (deep, params) = problem_with(&[4, 3]);
    let p = deep.n_params();
    let mut group = c.benchmark_group("narx-sp 4+3h deep 30k");
    group.bench_function("normal_equations", |b| {
        let (mut jtj, mut jte) = (vec![0.0; p * p], vec![0.0; p]);
        b.iter(|| deep.normal_equations(black_box(&params), &mut jtj, &mut jte))
    });
    group.bench_function("sse", |b| b.iter(|| deep.sse(black_box(&params))));
    group.finish();

    // Free run: the thesis's parallel narx (5 tanh hidden, 5+5 delays) on 3500 samples,
    // the case MATLAB needed about 21 s per epoch for.
    let n = 3500;
    let mut rng = seeded(3);
    let u: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut y = vec![0.0; n];
    for k in 2..n {
        y[k] = 0.5 * y[k - 1] - 0.2 * y[k - 2] + (u[k - 1]).tanh() * 0.5;
    }
    let s = Structure::new(
        StructureKind::Narx,
        (0..=5).collect(),
        (1..=5).collect(),
        1,
        1,
    )
    .unwrap();
    let topo = Topology::new(
        s.n_regressors(),
        &[5],
        1,
        &[Activation::Tanh, Activation::Linear],
    )
    .unwrap();
    let params: Vec<f64> = topo.init_params(&mut rng).iter().map(|w| 0.3 * w).collect();
    let free = FreeRun::new(&s, topo, vec![(vec![u], vec![y])]).unwrap();
    let p = free.n_params();
    let mut group = c.benchmark_group("narx 5h 5+5d 3500 free-run");
    group.bench_function("normal_equations", |b| {
        let (mut jtj, mut jte) = (vec![0.0; p * p], vec![0.0; p]);
        b.iter(|| free.normal_equations(black_box(&params), &mut jtj, &mut jte))
    });
    group.bench_function("sse", |b| b.iter(|| free.sse(black_box(&params))));
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
