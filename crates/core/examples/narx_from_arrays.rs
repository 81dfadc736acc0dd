//! Identify a NARX-SP network from plain Rust arrays, then score it on a fresh record.
//!
//! The plant is the crate's built-in test system (`sysid_core::testsystem`):
//!
//! ```text
//! y(n) = 0.5 y(n-1) - 0.2 y(n-2) + tanh(u(n-1)) + 0.1 u(n-2)^2
//! ```
//!
//! measured with white Gaussian noise. Any `Vec<f64>` pair of equal length works the same
//! way: replace `measure` with your own logged input and output.
//!
//! Run with `cargo run --release -p sysid-core --example narx_from_arrays`.

use sysid_core::narx::{StructureKind, TrainSettings};
use sysid_core::optim::Control;
use sysid_core::signal::{RandomHold, SignalSpec};
use sysid_core::train::{fit, Settings};
use sysid_core::{testsystem, Dataset, Mode, Model};

/// Sample rate of the records (Hz). The test system is discrete, so the value only sets
/// the time axis; it is stored with the data.
const FS: f64 = 100.0;
/// Standard deviation of the measurement noise added to the output.
const NOISE_STD: f64 = 0.01;

/// One experiment: a held random-level input (levels uniform in +-1.5, each held 50 ms =
/// 5 samples, 30 s = 3000 samples) from `seed`, and the test system's noisy response.
fn measure(name: &str, seed: u64) -> Result<Dataset, Box<dyn std::error::Error>> {
    let excitation = SignalSpec::RandomHold(RandomHold {
        min: -1.5,
        max: 1.5,
        hold: 0.05,
        duration: 30.0,
    });
    let u = excitation.generate(FS, seed)?;
    let y = testsystem::add_noise(&testsystem::simulate(&u), NOISE_STD, seed + 1);
    // `Dataset::siso` names the channels `u` and `y`; it checks equal, non-zero lengths.
    Ok(Dataset::siso(name, FS, u, y)?)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let t0 = std::time::Instant::now();

    // Two independent records: one to train on, a fresh one (other seed, other noise) to
    // score on. Never judge a model on its own training data.
    let train = measure("train", 10)?;
    let test = measure("test", 20)?;

    // NARX-SP (series-parallel): y(n) = f(u(n), u(n-1), u(n-2), y(n-1), y(n-2)) with the
    // *measured* past outputs fed in during training. One hidden layer of 4 tanh units,
    // linear output, Levenberg-Marquardt (MATLAB `trainlm` defaults), as the thesis.
    let mut narx = TrainSettings::thesis(StructureKind::NarxSp, 4, vec![0, 1, 2], vec![1, 2]);
    narx.stop.epochs = 100;
    narx.trials = 2; // two starts from fresh random weights; the lower training MSE is kept
    narx.seed = 7; // trial i draws its initial weights from seed 7 + i

    // Settings are checked once against the data's channel counts (1 in, 1 out); errors
    // name the offending field. `fit` only accepts checked settings.
    let checked = Settings::Narx(narx).check(train.n_inputs(), train.n_outputs())?;
    // The observer sees every epoch and could cancel; here it just lets training run.
    let outcome = fit(&checked, &[&train], &[], &mut |_| Control::Continue)?;

    // The provenance records every trial and which one the model holds.
    let kept = outcome
        .provenance
        .kept()
        .ok_or("training reported no trial")?;
    println!(
        "kept trial (seed {}): {} epochs, stop: {}, training MSE {:.3e} (scaled units)",
        kept.seed,
        kept.epochs(),
        kept.stop().describe(),
        kept.mse
    );

    // Score on the fresh record, in two different modes. They answer different questions:
    //  - one-step: y(n) predicted from the *measured* y(n-1), y(n-2). This is what the
    //    network was trained on; it says how well it predicts one sample ahead.
    //  - free-run: the model's *own* past outputs are fed back, so errors accumulate. This
    //    is the model used as a simulator, and is the harder, more honest claim.
    // `init = 0`: only the first max-lag (2) samples take measured values as initial state.
    let model: &Model = &outcome.model;
    let one_step = model.evaluate(&test, Mode::OneStep, 0)?[0];
    let free_run = model.evaluate(&test, Mode::FreeRun, 0)?[0];
    println!("fresh record, {} scored samples:", one_step.samples);
    for (label, m) in [("one-step", one_step), ("free-run", free_run)] {
        println!(
            "  {label:<9} MSE {:.3e} (y units^2)  R^2 {:.5} (squared correlation)  1-SSE/SST {:.5}",
            m.mse, m.r2, m.r2_det
        );
    }
    // For reference: a perfect model scores an MSE of about the noise variance in both
    // modes. Free-run can even come out *below* one-step on noisy data: one-step feeds the
    // noisy measured outputs into the regressor, free-run feeds back its own clean ones.
    // Free-run only wins like this when the model is good; errors compound in simulation.
    println!(
        "  (measurement noise variance: {:.1e})",
        NOISE_STD * NOISE_STD
    );

    // The claims this example makes, checked so that CI catches a regression. Measured on
    // this setup: R^2 0.99984 one-step and 0.99987 free-run; the limits leave margin.
    assert!(
        one_step.r2 > 0.999,
        "one-step R^2 on the fresh record is {:.5}, expected > 0.999",
        one_step.r2
    );
    assert!(
        free_run.r2 > 0.999,
        "free-run R^2 on the fresh record is {:.5}, expected > 0.999",
        free_run.r2
    );
    assert!(
        free_run.mse < 2.0 * NOISE_STD * NOISE_STD,
        "free-run MSE {:.3e} on the fresh record is over twice the noise variance",
        free_run.mse
    );
    println!("done in {:.1} s", t0.elapsed().as_secs_f64());
    Ok(())
}
