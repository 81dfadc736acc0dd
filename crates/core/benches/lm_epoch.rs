//! LM epoch cost for the thesis's narx-sp (2 tanh hidden, 2+2 delays) on 30,000 samples.
//!
//! `cargo bench -p sysid-core --bench lm_epoch`. An epoch in steady state is one
//! `normal_equations` (J^T J, J^T e at the accepted point) plus one or more `sse` trial
//! evaluations and a Cholesky solve; `lm_epochs_20` measures the whole loop, and the
//! bench prints how many of each call those 20 epochs make. `normal_equations_cached`
//! follows an `sse` at the same point (as LM's accepted steps do), so it reuses the hidden
//! activations; the `1 thread` and `deep` entries show the parallel speed-up and the
//! generic per-sample path.

#[path = "common/problems.rs"]
mod problems;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use problems::{free_run_case, series_parallel_case, Counting};
use std::hint::black_box;
use sysid_core::optim::{self, Algorithm, Control, LeastSquares, LmSettings, StopRules};

const SAMPLES: usize = 30_000;

fn bench(c: &mut Criterion) {
    let case = series_parallel_case(&[2], 2, SAMPLES);
    let (problem, params) = (case.series_parallel(), case.params);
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
                optim::run(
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
    let counting = Counting::new(&problem);
    let lm = Algorithm::Lm(LmSettings::default());
    optim::run(&counting, params.clone(), &lm, &rules, &mut |_| {
        Control::Continue
    })
    .unwrap();
    let (normal, sse) = counting.calls();
    eprintln!("lm_epochs_20 makes {normal} normal_equations and {sse} sse calls");

    let case = series_parallel_case(&[4, 3], 2, SAMPLES);
    let (deep, params) = (case.series_parallel(), case.params);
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
    let case = free_run_case(&[5], 5, 3500);
    let (free, params) = (case.free_run(), case.params);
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
