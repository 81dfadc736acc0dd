//! Use the crate's Levenberg-Marquardt driver on a least-squares problem of your own.
//!
//! The problem: fit a damped sinusoid
//!
//! ```text
//! y(t) = a exp(-d t) sin(w t + p)
//! ```
//!
//! to noisy samples of one with known parameters, with an analytic Jacobian, and check that
//! the fit recovers them. A ring-down like this is what a lightly damped servo axis shows
//! after a step or a tap: `w` is its damped natural frequency, `d = zeta wn` its decay rate.
//!
//! The contract of [`LeastSquares`], stated once:
//! - the residual is `e = target - output(params)`;
//! - `J = d output / d params` (one row per residual, one column per parameter);
//! - `normal_equations` overwrites `jtj` with `J^T J` (row-major, `n_params x n_params`)
//!   and `jte` with `J^T e`, and returns the SSE `sum e^2`.
//!
//! With these signs the LM step solves `(J^T J + mu D) dx = J^T e` and *adds* `dx` to the
//! parameters. Note `d SSE / d params = -2 J^T e`: a finite-difference check below uses
//! exactly that to catch a wrong sign or a wrong derivative before the fit does.
//!
//! Run with `cargo run --release -p sysid-core --example custom_least_squares`.

use sysid_core::optim::{self, Algorithm, Control, LeastSquares, LmSettings, StopRules};
use sysid_core::rng::{gaussian, seeded};

/// Samples `(t, y)` of a damped sinusoid. Parameters in the order `[a, d, w, p]`:
/// amplitude, decay rate (1/s), angular frequency (rad/s), phase (rad).
struct DampedSine {
    t: Vec<f64>,
    y: Vec<f64>,
}

impl DampedSine {
    /// The model output at time `t` and its gradient with respect to `[a, d, w, p]`.
    fn output_and_gradient(params: &[f64], t: f64) -> (f64, [f64; 4]) {
        let (a, d, w, p) = (params[0], params[1], params[2], params[3]);
        let decay = (-d * t).exp();
        let (s, c) = (w * t + p).sin_cos();
        let out = a * decay * s;
        let grad = [
            decay * s,         // d out / d a
            -t * out,          // d out / d d
            a * decay * c * t, // d out / d w
            a * decay * c,     // d out / d p
        ];
        (out, grad)
    }
}

impl LeastSquares for DampedSine {
    fn n_params(&self) -> usize {
        4
    }

    fn n_residuals(&self) -> usize {
        self.y.len()
    }

    fn sse(&self, params: &[f64]) -> f64 {
        self.t
            .iter()
            .zip(&self.y)
            .map(|(&t, &target)| {
                let e = target - Self::output_and_gradient(params, t).0;
                e * e
            })
            .sum()
    }

    fn normal_equations(&self, params: &[f64], jtj: &mut [f64], jte: &mut [f64]) -> f64 {
        let n = self.n_params();
        jtj.fill(0.0);
        jte.fill(0.0);
        let mut sse = 0.0;
        for (&t, &target) in self.t.iter().zip(&self.y) {
            let (out, g) = Self::output_and_gradient(params, t);
            let e = target - out; // residual: target minus output
            sse += e * e;
            for i in 0..n {
                jte[i] += g[i] * e; // J^T e, with J = d output / d params
                for j in 0..n {
                    jtj[i * n + j] += g[i] * g[j];
                }
            }
        }
        sse
    }
}

/// Checks `jte` against central differences of the SSE: `J^T e = -0.5 d SSE / d params`.
/// Returns the largest relative mismatch.
fn check_jacobian(problem: &dyn LeastSquares, params: &[f64]) -> f64 {
    let n = problem.n_params();
    let (mut jtj, mut jte) = (vec![0.0; n * n], vec![0.0; n]);
    problem.normal_equations(params, &mut jtj, &mut jte);
    (0..n)
        .map(|i| {
            let h = 1e-6 * params[i].abs().max(1.0);
            let (mut up, mut down) = (params.to_vec(), params.to_vec());
            up[i] += h;
            down[i] -= h;
            let numeric = -0.5 * (problem.sse(&up) - problem.sse(&down)) / (2.0 * h);
            (jte[i] - numeric).abs() / numeric.abs().max(1e-9)
        })
        .fold(0.0, f64::max)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let t0 = std::time::Instant::now();

    // The truth, and 400 samples of it over 8 s (50 Hz) with white noise of 0.01.
    let truth = [1.2, 0.5, 5.0, 0.3];
    let names = ["a", "d (1/s)", "w (rad/s)", "p (rad)"];
    let noise_std = 0.01;
    let mut rng = seeded(42);
    let t: Vec<f64> = (0..400).map(|n| n as f64 / 50.0).collect();
    let y = t
        .iter()
        .map(|&t| DampedSine::output_and_gradient(&truth, t).0 + noise_std * gaussian(&mut rng))
        .collect();
    let problem = DampedSine { t, y };

    // A rough first guess, as one would read it off a plot: amplitude and decay off by
    // tens of percent, the frequency by 10 %, the phase unknown. (Sinusoid fits have many
    // local minima in `w`: start within a few tens of percent of the true frequency, e.g.
    // from counting zero crossings or an FFT peak.)
    let start = vec![0.8, 0.3, 4.5, 0.0];

    let mismatch = check_jacobian(&problem, &start);
    println!("analytic J^T e vs finite differences: max relative mismatch {mismatch:.1e}");
    assert!(
        mismatch < 1e-5,
        "the analytic Jacobian disagrees with finite differences ({mismatch:e}): check signs"
    );

    // Levenberg-Marquardt with MATLAB `trainlm` defaults (mu 1e-3, x0.1 / x10, mu_max 1e10).
    let algorithm = Algorithm::Lm(LmSettings::default());
    let rules = StopRules {
        epochs: 100,
        time_limit_s: None,
        goal: 0.0,       // no MSE goal: the noise sets the floor
        min_grad: 1e-10, // stop once 2 |J^T e| is this small
        max_fail: 6,     // only used with validation data (optim::run_validated)
    };
    // The observer sees every epoch (epoch 0 is the start); print a few, never cancel.
    let outcome = optim::run(&problem, start.clone(), &algorithm, &rules, &mut |r| {
        if r.epoch % 5 == 0 {
            println!(
                "  epoch {:>3}  MSE {:.4e}  mu {:.0e}",
                r.epoch,
                r.mse,
                r.mu.unwrap_or(f64::NAN)
            );
        }
        Control::Continue
    })?;

    let last = outcome.record.last().ok_or("no epoch recorded")?;
    println!(
        "stopped after {} epochs: {}; final MSE {:.3e} (noise variance {:.1e})",
        last.epoch,
        outcome.stop.describe(),
        last.mse,
        noise_std * noise_std
    );
    println!(
        "{:<10} {:>9} {:>9} {:>9}",
        "parameter", "start", "fitted", "true"
    );
    for i in 0..4 {
        println!(
            "{:<10} {:>9.4} {:>9.4} {:>9.4}",
            names[i], start[i], outcome.params[i], truth[i]
        );
    }

    // The claim: every parameter recovered to within 2 % of its true value (the noise
    // gives standard errors well under 1 % here), and the residual is the noise.
    for i in 0..4 {
        let rel = (outcome.params[i] - truth[i]).abs() / truth[i].abs();
        assert!(
            rel < 0.02,
            "{} fitted as {:.5}, true {:.5} ({:.2} % off, limit 2 %)",
            names[i],
            outcome.params[i],
            truth[i],
            100.0 * rel
        );
    }
    let noise_var = noise_std * noise_std;
    assert!(
        last.mse < 1.5 * noise_var,
        "final MSE {:.3e} is well above the noise variance {noise_var:.1e}: not converged",
        last.mse
    );
    println!("done in {:.2} s", t0.elapsed().as_secs_f64());
    Ok(())
}
