//! The digital twin on all seven thesis data sets (118,500 samples, 47.4 s of data at
//! 2500 Hz) with the default plant: every nonlinearity and the noise on, exponential steps with
//! RK4 where the supply clips or a stop is reached.
//!
//! `cargo bench -p sysid-core --bench twin`. Prints the time per pass and the real-time
//! factor (seconds of data per second of wall time), on one thread and through the parallel
//! `thesis_sets`; the target is at least 500x.

#[path = "common/sets.rs"]
mod sets;

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use std::time::Instant;
use sysid_core::gimbal::datasets::{thesis_sets, FS};
use sysid_core::gimbal::{simulate, TwinParams};

fn bench(c: &mut Criterion) {
    let p = TwinParams::default();
    let inputs = sets::thesis_inputs();
    let samples: usize = inputs.iter().map(Vec::len).sum();
    let simulate_all = || {
        for u in &inputs {
            black_box(simulate(&p, black_box(u), FS, 2).unwrap());
        }
    };
    c.bench_function("twin_seven_sets", |b| b.iter(simulate_all));
    c.bench_function("thesis_sets_parallel", |b| {
        b.iter(|| black_box(thesis_sets(&p, 1).unwrap()))
    });

    let data_s = samples as f64 / FS;
    let report = |what: &str, f: &dyn Fn()| {
        let passes = 5;
        let start = Instant::now();
        for _ in 0..passes {
            f();
        }
        let per_pass = start.elapsed().as_secs_f64() / passes as f64;
        println!(
            "twin, {what}: {samples} samples ({data_s:.1} s of data) in {per_pass:.4} s: \
             {:.0}x real time",
            data_s / per_pass
        );
    };
    report("one thread", &simulate_all);
    report(
        &format!("thesis_sets on {} threads", rayon::current_num_threads()),
        &|| {
            black_box(thesis_sets(&p, 1).unwrap());
        },
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
