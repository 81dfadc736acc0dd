//! LM epoch cost for the thesis's narx-sp (2 tanh hidden, 2+2 delays) on 30,000 samples.
//!
//! `cargo bench -p sysid-core --bench lm_epoch`. An epoch in steady state is one
//! `normal_equations` (J^T J, J^T e at the accepted point) plus one or more `sse` trial
//! evaluations and a Cholesky solve; `lm_epochs_20` measures the whole loop.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use rand::RngExt;
use std::hint::black_box;
use sysid_core::net::{Activation, Topology};
use sysid_core::rng::seeded;
use sysid_core::structure::{Structure, StructureKind};
use sysid_core::train::{
    self, Algorithm, Control, LeastSquares, LmSettings, SeriesParallel, StopRules,
};

const SAMPLES: usize = 30_000;

fn problem() -> (SeriesParallel, Vec<f64>) {
    let mut rng = seeded(1);
    let u: Vec<f64> = (0..SAMPLES).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut y = vec![0.0; SAMPLES];
    for n in 2..SAMPLES {
        y[n] = 0.5 * y[n - 1] - 0.2 * y[n - 2] + (u[n - 1]).tanh() * 0.5;
    }
    let s = Structure::new(StructureKind::NarxSp, vec![0, 1, 2], vec![1, 2], 1, 1).unwrap();
    let topo = Topology::new(
        s.n_regressors(),
        &[2],
        1,
        &[Activation::Tanh, Activation::Linear],
    )
    .unwrap();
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
    group.bench_function("sse", |b| b.iter(|| problem.sse(black_box(&params))));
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
}

criterion_group!(benches, bench);
criterion_main!(benches);
