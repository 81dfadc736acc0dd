//! The figures of docs/PERFORMANCE.md in one table: LM epochs against their flop bound,
//! the twin's speed, one inference step, and training at a million samples.
//!
//! `cargo bench -p sysid-core --bench perf`. Every time is the median of several
//! repetitions after a warm-up. `-- --export DIR` instead writes the peer problems
//! (`bench/peers.py` reads them) with our results and times; `--scale` is the child
//! process that measures the million-sample run, so that its peak memory is its own.

#[path = "common/problems.rs"]
mod problems;
#[path = "common/sets.rs"]
mod sets;

use problems::{free_run_case, series_parallel_case, Case, Counting};
use std::hint::black_box;
use std::path::Path;
use std::time::Instant;
use sysid_core::gimbal::{datasets::FS, simulate, TwinParams};
use sysid_core::kernels::{self, KernelChoice, KernelVariant};
use sysid_core::narx::{self, TrainSettings};
use sysid_core::net;
use sysid_core::optim::{
    self, Algorithm, Control, Damping, LeastSquares, LmSettings, LmStrategy, RunOutcome, StopRules,
};
use sysid_core::{Dataset, Mode, NeuralModel, StructureKind};

const REPS: usize = 5;
/// Epochs of each LM measurement, and of the runs the peers repeat.
const SP_EPOCHS: usize = 20;
const FR_EPOCHS: usize = 10;
const SCALE_SAMPLES: usize = 1_000_000;
const SCALE_EPOCHS: usize = 200;

/// Median wall time of `f` over [`REPS`] runs after one warm-up run, in seconds.
fn median_s(mut f: impl FnMut()) -> f64 {
    f();
    let mut t: Vec<f64> = (0..REPS)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[REPS / 2]
}

fn lm(damping: Damping) -> Algorithm {
    Algorithm::Lm(LmSettings {
        damping,
        ..LmSettings::default()
    })
}

fn run(
    problem: &dyn LeastSquares,
    case: &Case,
    algorithm: &Algorithm,
    epochs: usize,
) -> RunOutcome {
    let rules = StopRules {
        epochs,
        min_grad: 0.0,
        ..StopRules::default()
    };
    optim::run(problem, case.params.clone(), algorithm, &rules, &mut |_| {
        Control::Continue
    })
    .unwrap()
}

/// An LM run of `epochs` epochs from the case's weights: its outcome, the median time per
/// epoch and the `(normal_equations, sse)` calls it made.
struct LmRun {
    outcome: RunOutcome,
    epoch_s: f64,
    calls: (usize, usize),
}

fn lm_run(problem: &dyn LeastSquares, case: &Case, algorithm: &Algorithm, epochs: usize) -> LmRun {
    let counting = Counting::new(problem);
    let outcome = run(&counting, case, algorithm, epochs);
    let done = outcome.record.len() - 1;
    let total = median_s(|| {
        black_box(run(problem, case, algorithm, epochs));
    });
    LmRun {
        outcome,
        epoch_s: total / done as f64,
        calls: counting.calls(),
    }
}

/// Flops of our branch-free tanh (`net/fastmath.rs`: the exp polynomial, the rational
/// form, one division counted as one flop); both branches are computed and one selected.
const TANH_FLOPS: f64 = 51.0;

/// A one-hidden-layer, one-output network on `n` samples, for counting flops. Each count
/// follows the code's loops; a multiply-add is two flops.
struct Shape {
    n: f64,
    r: f64,
    h: f64,
    p: f64,
    output_lags: f64,
}

impl Shape {
    fn of(case: &Case) -> Self {
        let s = &case.structure;
        Shape {
            n: (case.record.0[0].len() - s.max_lag()) as f64,
            r: s.n_regressors() as f64,
            h: case.topology.sizes()[1] as f64,
            p: case.topology.n_params() as f64,
            output_lags: s.output_lags().len() as f64,
        }
    }

    /// Per sample: hidden pre-activations and tanh, then the linear output.
    fn forward(&self) -> f64 {
        self.h * (2.0 * self.r + TANH_FLOPS) + 2.0 * self.h
    }

    /// A trial `sse`: forward pass, residual, its square summed.
    fn sse(&self) -> f64 {
        self.n * (self.forward() + 3.0)
    }

    /// Series-parallel `normal_equations` on cached hidden activations: the output and
    /// residual again, the Jacobian row (output layer h, deltas 4h, input weights h r),
    /// and the upper triangle of the (p+1)^2 Gram matrix of `[J e]`, (p+1)(p+2)/2 fmas.
    fn sp_normal(&self) -> f64 {
        let q = self.p + 1.0;
        self.n * (2.0 * self.h + 1.0 + self.h * (self.r + 5.0) + q * (q + 1.0))
    }

    /// Free-run `normal_equations`: forward pass and residual, the output gradient (6h + h
    /// r) and input gradient (2 h r), the sensitivity recurrence (a p-long fma per output
    /// lag), J^T e (p fmas) and the upper triangle of J^T J (p(p+1)/2 fmas).
    fn fr_normal(&self) -> f64 {
        let (h, r, p) = (self.h, self.r, self.p);
        self.n
            * (self.forward()
                + 3.0
                + h * (6.0 + 3.0 * r)
                + 2.0 * p * self.output_lags
                + 2.0 * p
                + p * (p + 1.0))
    }

    /// Cholesky of the damped p x p matrix, two triangular solves, the damping added.
    fn solve(&self) -> f64 {
        self.p.powi(3) / 3.0 + 2.0 * self.p * self.p + self.p
    }
}

/// Peak double-precision rates, flop/s, each from a register-only kernel.
#[cfg(target_arch = "x86_64")]
mod peak {
    use std::arch::x86_64::*;
    use std::hint::black_box;

    const ITERS: usize = 50_000_000;

    /// 16 independent chains of AVX-512 FMAs (latency 4, two ports: 8 chains would do).
    #[target_feature(enable = "avx512f")]
    unsafe fn fma512(iters: usize, a: f64, b: f64) -> f64 {
        let (va, vb) = (_mm512_set1_pd(a), _mm512_set1_pd(b));
        let mut acc = [_mm512_set1_pd(1.0); 16];
        for _ in 0..iters {
            for x in &mut acc {
                *x = _mm512_fmadd_pd(*x, va, vb);
            }
        }
        acc.iter().fold(0.0, |s, &x| s + _mm512_reduce_add_pd(x))
    }

    /// Separate AVX2 multiplies and adds, 6 chains of each (16 ymm registers): the
    /// instructions the training kernels compile to, which fuse nothing so that their bits
    /// do not depend on the CPU.
    #[target_feature(enable = "avx2")]
    unsafe fn mul_add256(iters: usize, a: f64, b: f64) -> f64 {
        let (va, vb) = (_mm256_set1_pd(a), _mm256_set1_pd(b));
        let mut m = [_mm256_set1_pd(1.0); 6];
        let mut s = [_mm256_set1_pd(1.0); 6];
        for _ in 0..iters {
            for x in &mut m {
                *x = _mm256_mul_pd(*x, va);
            }
            for x in &mut s {
                *x = _mm256_add_pd(*x, vb);
            }
        }
        let mut out = [0.0; 4];
        let t = m
            .iter()
            .chain(&s)
            .fold(_mm256_setzero_pd(), |t, &x| _mm256_add_pd(t, x));
        _mm256_storeu_pd(out.as_mut_ptr(), t);
        out.iter().sum()
    }

    /// Rate of `threads` copies of a kernel run at once; `None` if the CPU lacks it.
    fn rate(threads: usize, avx512: bool) -> Option<f64> {
        let flops_per_iter = if avx512 { 16.0 * 8.0 * 2.0 } else { 12.0 * 4.0 };
        let supported = if avx512 {
            is_x86_feature_detected!("avx512f")
        } else {
            is_x86_feature_detected!("avx2")
        };
        if !supported {
            return None;
        }
        let kernel = move || {
            // SAFETY: the CPU has the kernel's features, checked above.
            let v = unsafe {
                if avx512 {
                    fma512(ITERS, black_box(1.0), black_box(1e-16))
                } else {
                    mul_add256(ITERS, black_box(1.0), black_box(1e-16))
                }
            };
            black_box(v);
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let s = super::median_s(|| {
            pool.broadcast(|_| kernel());
        });
        Some(threads as f64 * ITERS as f64 * flops_per_iter / s)
    }

    /// AVX-512 FMA: the machine's peak.
    pub fn fma(threads: usize) -> Option<f64> {
        rate(threads, true)
    }

    /// AVX2 multiply and add, unfused: the peak of the training kernels' instructions.
    pub fn unfused(threads: usize) -> Option<f64> {
        rate(threads, false)
    }
}

/// faer's 512 x 512 matrix product on one thread (faer picks its SIMD at run time).
fn faer_matmul_rate() -> f64 {
    use faer::linalg::matmul::matmul;
    use faer::{Accum, Mat, Par};
    let n = 512;
    let a = Mat::<f64>::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 11) as f64 - 5.0);
    let b = Mat::<f64>::from_fn(n, n, |i, j| ((i * 5 + j) % 13) as f64 - 6.0);
    let mut c = Mat::<f64>::zeros(n, n);
    let s = median_s(|| matmul(&mut c, Accum::Replace, &a, &b, 1.0, Par::Seq));
    black_box(&c);
    2.0 * (n as f64).powi(3) / s
}

/// One markdown table row.
struct Table(Vec<[String; 4]>);

impl Table {
    fn row(&mut self, what: &str, value: String, target: &str, met: Option<bool>) {
        let met = match met {
            Some(true) => "met",
            Some(false) => "missed",
            None => "",
        };
        self.0.push([what.into(), value, target.into(), met.into()]);
    }

    fn print(&self) {
        println!("| figure | value | target | |");
        println!("|---|---|---|---|");
        for [a, b, c, d] in &self.0 {
            println!("| {a} | {b} | {c} | {d} |");
        }
    }
}

/// Figures of one LM benchmark against its flop bound.
fn lm_rows(t: &mut Table, name: &str, case: &Case, free_run: bool, peaks: &Peaks) {
    let shape = Shape::of(case);
    let (problem, algorithm, epochs): (Box<dyn LeastSquares>, _, _) = if free_run {
        (Box::new(case.free_run()), lm(Damping::Diagonal), FR_EPOCHS)
    } else {
        (
            Box::new(case.series_parallel()),
            lm(Damping::Identity),
            SP_EPOCHS,
        )
    };
    let r = lm_run(&*problem, case, &algorithm, epochs);
    let done = (r.outcome.record.len() - 1) as f64;
    let (normal_calls, sse_calls) = (r.calls.0 as f64, r.calls.1 as f64);
    let p = case.topology.n_params();
    let (mut jtj, mut jte) = (vec![0.0; p * p], vec![0.0; p]);
    let mut normal = || {
        black_box(problem.normal_equations(black_box(&case.params), &mut jtj, &mut jte));
    };
    // The cache holds the last trial of the run above, so this call computes the forward
    // pass; LM's own calls follow a trial `sse` at the same point and reuse its hidden
    // activations, as after the `sse` below.
    let normal_s = median_s(&mut normal);
    let cached_s = (!free_run).then(|| {
        problem.sse(&case.params);
        median_s(&mut normal)
    });
    let total_flops = if free_run {
        normal_calls * shape.fr_normal() + sse_calls * (shape.sse() + shape.solve())
    } else {
        // The first call, at the initial weights, has no cached activations.
        normal_calls * shape.sp_normal()
            + shape.n * shape.forward()
            + sse_calls * (shape.sse() + shape.solve())
    };
    let flops = total_flops / done;
    // Free run parallelises over records, and these have one.
    let threads = if free_run { 1 } else { peaks.threads };
    let (peak, unfused) = peaks.at(threads);
    let bound_s = flops / peak;
    let ratio = r.epoch_s / bound_s;
    let epoch_target = if free_run { "<= 5 ms" } else { "" };
    t.row(
        &format!(
            "{name}: LM epoch ({} epochs, {:.2} trial sse per epoch)",
            done,
            sse_calls / done
        ),
        format!("{:.3} ms", r.epoch_s * 1e3),
        epoch_target,
        free_run.then_some(r.epoch_s <= 5e-3),
    );
    t.row(
        &format!("{name}: normal_equations alone"),
        match cached_s {
            Some(c) => format!(
                "{:.3} ms ({:.3} ms on cached activations)",
                normal_s * 1e3,
                c * 1e3
            ),
            None => format!("{:.3} ms", normal_s * 1e3),
        },
        "",
        None,
    );
    t.row(
        &format!("{name}: flops per epoch / bound at {threads}-thread peak"),
        format!(
            "{:.3e} flop, bound {:.3} ms; time/bound {ratio:.1} ({:.1} against the unfused AVX2 peak)",
            flops,
            bound_s * 1e3,
            r.epoch_s / (flops / unfused)
        ),
        if free_run { "" } else { "<= 2x" },
        (!free_run).then_some(ratio <= 2.0),
    );
}

struct Peaks {
    threads: usize,
    /// (AVX-512 FMA, AVX2 unfused) at 1 thread and at `threads`.
    one: (f64, f64),
    all: (f64, f64),
}

impl Peaks {
    fn at(&self, threads: usize) -> (f64, f64) {
        if threads == 1 {
            self.one
        } else {
            self.all
        }
    }
}

#[cfg(target_arch = "x86_64")]
fn peaks(t: &mut Table) -> Peaks {
    let threads = rayon::current_num_threads();
    let measure = |n: usize| {
        let unfused = peak::unfused(n).expect("AVX2");
        (peak::fma(n).unwrap_or(unfused), unfused)
    };
    let (one, all) = (measure(1), measure(threads));
    let g = |v: f64| format!("{:.1} Gflop/s", v * 1e-9);
    t.row("peak: AVX-512 FMA loop, 1 thread", g(one.0), "", None);
    t.row(
        &format!("peak: AVX-512 FMA loop, {threads} threads"),
        g(all.0),
        "",
        None,
    );
    t.row(
        "peak: AVX2 unfused mul+add loop, 1 thread",
        g(one.1),
        "",
        None,
    );
    t.row(
        &format!("peak: AVX2 unfused mul+add loop, {threads} threads"),
        g(all.1),
        "",
        None,
    );
    t.row(
        "peak: faer 512x512 matmul, 1 thread",
        g(faer_matmul_rate()),
        "",
        None,
    );
    Peaks { threads, one, all }
}

fn twin_row(t: &mut Table) {
    let p = TwinParams::default();
    let inputs = sets::thesis_inputs();
    let data_s = inputs.iter().map(Vec::len).sum::<usize>() as f64 / FS;
    let s = median_s(|| {
        for u in &inputs {
            black_box(simulate(&p, black_box(u), FS, 2).unwrap());
        }
    });
    let x = data_s / s;
    t.row(
        &format!("twin, seven thesis sets ({data_s:.1} s of data), 1 thread"),
        format!("{:.3} s: {x:.0}x real time", s),
        ">= 500x",
        Some(x >= 500.0),
    );
}

/// One inference step through the public API: scale the raw regressor values, forward
/// pass, unscale the output. `raw` lists the values in regressor order.
fn infer_step(m: &NeuralModel, raw: &[f64], reg: &mut [f64], acts: &mut [f64]) -> f64 {
    let (su, sy) = (m.input_scaling()[0], m.output_scaling()[0]);
    let n_u = m.structure().input_lags().len();
    for (i, (r, &v)) in reg.iter_mut().zip(raw).enumerate() {
        *r = if i < n_u { su.apply(v) } else { sy.apply(v) };
    }
    net::forward(m.topology(), m.params(), reg, acts);
    sy.invert(acts[acts.len() - 1])
}

fn inference_rows(t: &mut Table) {
    let train_case = series_parallel_case(&[2], 2, 5000);
    let ds = |c: &Case| {
        Dataset::siso("bench", FS, c.record.0[0].clone(), c.record.1[0].clone()).unwrap()
    };
    let mut settings = TrainSettings::thesis(StructureKind::NarxSp, 2, vec![0, 1, 2], vec![1, 2]);
    settings.stop.epochs = 50;
    let checked = settings.check(1, 1).unwrap();
    let model = narx::fit(&checked, &[&ds(&train_case)], &[], &mut |_| {
        Control::Continue
    })
    .unwrap()
    .model;
    // Another seed's record: data the model was not trained on.
    let long = free_run_case(&[2], 2, 1_000_000);
    let (u, y) = (&long.record.0[0], &long.record.1[0]);
    let mut reg = vec![0.0; 5];
    let mut acts = vec![0.0; model.topology().n_neurons()];
    let steps = u.len() - 2;
    let s = median_s(|| {
        let mut sum = 0.0;
        for n in 2..u.len() {
            let raw = [u[n], u[n - 1], u[n - 2], y[n - 1], y[n - 2]];
            sum += infer_step(&model, black_box(&raw), &mut reg, &mut acts);
        }
        black_box(sum);
    });
    let ns = s / steps as f64 * 1e9;
    t.row(
        "inference step, narx-sp 2/2+2 (scale, forward, unscale; mean over 1e6 steps)",
        format!("{ns:.1} ns"),
        "<= 200 ns",
        Some(ns <= 200.0),
    );
    let record = ds(&long);
    let s = median_s(|| {
        black_box(model.predict(&record, Mode::OneStep, 0).unwrap());
    });
    t.row(
        "one-step `predict` of a 1e6-sample record, per sample",
        format!("{:.1} ns", s / steps as f64 * 1e9),
        "",
        None,
    );
}

/// Peak resident memory of this process, kB.
fn vm_hwm_kb() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(0)
}

/// The child: builds and trains the million-sample problem, prints one line
/// `scale build_s train_s epochs peak_kb`.
fn scale_child() {
    let start = Instant::now();
    let case = series_parallel_case(&[2], 2, SCALE_SAMPLES);
    let problem = case.series_parallel();
    let build_s = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let outcome = run(&problem, &case, &lm(Damping::Identity), SCALE_EPOCHS);
    let train_s = start.elapsed().as_secs_f64();
    println!(
        "scale {build_s} {train_s} {} {}",
        outcome.record.len() - 1,
        vm_hwm_kb()
    );
}

fn scale_row(t: &mut Table) {
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .arg("--scale")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().find_map(|l| l.strip_prefix("scale "));
    let v: Vec<f64> = line
        .map(|l| l.split(' ').filter_map(|x| x.parse().ok()).collect())
        .unwrap_or_default();
    let [build_s, train_s, epochs, kb] = v[..] else {
        t.row(
            "1e6 samples",
            format!("child failed: {text}"),
            "",
            Some(false),
        );
        return;
    };
    let mb = kb / 1024.0;
    t.row(
        &format!("1e6 samples, narx-sp 2/2+2, {epochs} series-parallel epochs: wall"),
        format!("{train_s:.2} s training + {build_s:.2} s building the regressors"),
        "<= 10 s",
        Some(train_s + build_s <= 10.0),
    );
    t.row(
        "1e6 samples: peak RSS (VmHWM of the child process)",
        format!("{mb:.0} MiB"),
        "<= 200 MB",
        Some(kb * 1024.0 <= 200e6),
    );
}

/// A `.npy` file (format 1.0) of little-endian f64 in C order.
fn write_npy(path: &Path, shape: &[usize], data: &[f64]) {
    let dims: Vec<String> = shape.iter().map(usize::to_string).collect();
    let shape = match &dims[..] {
        [d] => format!("({d},)"),
        _ => format!("({})", dims.join(", ")),
    };
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, }}");
    // Magic, version and length take 10 bytes; with the newline the header ends on a
    // multiple of 64.
    header.push_str(&" ".repeat(63 - (10 + header.len()) % 64));
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.bytes());
    data.iter().for_each(|v| out.extend(v.to_le_bytes()));
    std::fs::write(path, out).unwrap();
}

/// Writes `<dir>/<tag>_*.npy` (the data, the initial and final weights, the MSE of every
/// epoch) and returns the run's figures for `ours.json`.
fn export_case(dir: &Path, tag: &str, case: &Case, free_run: bool) -> serde_json::Value {
    let s = &case.structure;
    let (u, y) = (&case.record.0[0], &case.record.1[0]);
    let npy = |name: &str, shape: &[usize], data: &[f64]| {
        write_npy(&dir.join(format!("{tag}_{name}.npy")), shape, data)
    };
    let r = if free_run {
        npy("u", &[u.len()], u);
        npy("y", &[y.len()], y);
        lm_run(&case.free_run(), case, &lm(Damping::Diagonal), FR_EPOCHS)
    } else {
        // The regressors exactly as the trainer builds them, row by row.
        let (n_reg, lag) = (s.n_regressors(), s.max_lag());
        let mut x = vec![0.0; (u.len() - lag) * n_reg];
        for (n, row) in (lag..u.len()).zip(x.chunks_exact_mut(n_reg)) {
            s.regressor(&case.record.0, &case.record.1, n, row);
        }
        npy("X", &[u.len() - lag, n_reg], &x);
        npy("t", &[u.len() - lag], &y[lag..]);
        lm_run(
            &case.series_parallel(),
            case,
            &lm(Damping::Identity),
            SP_EPOCHS,
        )
    };
    let mse: Vec<f64> = r.outcome.record.iter().map(|e| e.mse).collect();
    npy("w0", &[case.params.len()], &case.params);
    npy("w", &[r.outcome.params.len()], &r.outcome.params);
    npy("mse", &[mse.len()], &mse);
    serde_json::json!({
        "input_lags": s.input_lags(),
        "output_lags": s.output_lags(),
        "hidden": case.topology.sizes()[1],
        "epochs": mse.len() - 1,
        "epoch_s": r.epoch_s,
        "normal_calls": r.calls.0,
        "sse_calls": r.calls.1,
        "damping": if free_run { "diagonal" } else { "identity" },
    })
}

/// Epochs of the long series-parallel runs that `peers.py` reads to time each strategy to
/// scipy's final MSE.
const REACH_EPOCHS: usize = 400;

/// Writes `<dir>/sp_reach_<strategy>.npy`: the MSE and the elapsed seconds at every epoch
/// of a long series-parallel run, for both LM strategies (the second of two runs, so the
/// first warms the caches).
fn export_reach(dir: &Path, case: &Case) {
    let problem = case.series_parallel();
    for (name, strategy) in [
        ("schedule", LmStrategy::Schedule),
        ("trust-region", LmStrategy::TrustRegion),
    ] {
        let algorithm = Algorithm::Lm(LmSettings {
            strategy,
            ..LmSettings::default()
        });
        run(&problem, case, &algorithm, REACH_EPOCHS);
        let record = run(&problem, case, &algorithm, REACH_EPOCHS).record;
        let curve: Vec<f64> = record.iter().flat_map(|e| [e.mse, e.time_s]).collect();
        write_npy(
            &dir.join(format!("sp_reach_{name}.npy")),
            &[record.len(), 2],
            &curve,
        );
    }
}

fn export(dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    let sp = series_parallel_case(&[2], 2, 30_000);
    export_reach(dir, &sp);
    let ours = serde_json::json!({
        "threads": rayon::current_num_threads(),
        "reach_epochs": REACH_EPOCHS,
        "sp": export_case(dir, "sp", &sp, false),
        "fr": export_case(dir, "fr", &free_run_case(&[5], 5, 3500), true),
    });
    std::fs::write(dir.join("ours.json"), ours.to_string()).unwrap();
    println!("wrote {}", dir.display());
}

fn main() {
    // `cargo bench` adds `--bench`; the other arguments are ours.
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    match &args[..] {
        [flag] if flag == "--scale" => return scale_child(),
        [flag, dir] if flag == "--export" => return export(Path::new(dir)),
        [] => {}
        _ => panic!("usage: perf [--export DIR | --scale]"),
    }
    let simd = ["sse2", "avx2", "fma", "avx512f"]
        .into_iter()
        .filter(|f| match *f {
            "sse2" => cfg!(target_feature = "sse2"),
            "avx2" => cfg!(target_feature = "avx2"),
            "fma" => cfg!(target_feature = "fma"),
            _ => cfg!(target_feature = "avx512f"),
        })
        .collect::<Vec<_>>()
        .join(", ");
    println!("compiled for: {simd} (training kernels chosen at run time, both variants below)");
    let mut t = Table(Vec::new());
    let peaks = peaks(&mut t);
    // Side by side in one run: the fused kernels (the default where the CPU has AVX2 and
    // FMA) and the portable ones.
    for choice in [KernelChoice::Native, KernelChoice::Portable] {
        kernels::select(choice);
        let tag = match kernels::variant() {
            KernelVariant::Avx2Fma => "avx2-fma",
            KernelVariant::Portable => "portable",
        };
        let cases = [
            ("sp 2/2+2 30k", series_parallel_case(&[2], 2, 30_000), false),
            (
                "sp 10/10+10 30k",
                series_parallel_case(&[10], 10, 30_000),
                false,
            ),
            ("free-run 5/5+5 3500", free_run_case(&[5], 5, 3500), true),
        ];
        for (name, case, free_run) in &cases {
            lm_rows(&mut t, &format!("{name} [{tag}]"), case, *free_run, &peaks);
        }
    }
    kernels::select(KernelChoice::Native);
    twin_row(&mut t);
    inference_rows(&mut t);
    scale_row(&mut t);
    t.print();
}
