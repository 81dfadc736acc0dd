//! `gimbal-sysid demo`: the whole workflow on a built-in nonlinear test system, in about a
//! second. It stands in for the gimbal digital twin until that lands.

use crate::eval::print_metrics;
use crate::progress::TrainBar;
use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;
use sysid_core::signal::{RandomSteps, SignalSpec};
use sysid_core::train::{self, TrainSettings};
use sysid_core::{testsystem, Dataset, Mode, StructureKind};
use sysid_io::{write_dataset, ModelFile};

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Seed of the training excitation and noise; the test record uses seed + 1000.
    #[arg(long, default_value_t = 1, allow_negative_numbers = true)]
    pub seed: u64,
    /// Standard deviation of the measurement noise added to the output.
    #[arg(long, default_value_t = 1e-3, allow_negative_numbers = true)]
    pub noise: f64,
    /// Samples in each of the training and test records.
    #[arg(long, default_value_t = 5000, allow_negative_numbers = true)]
    pub samples: usize,
    /// Folder (created if missing) to write the two records (train.csv, test.csv) and the model (model.json) to,
    /// for further use with `train` and `eval`.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// Sample rate of the demo records (Hz); the test system itself is discrete.
const FS: f64 = 1000.0;

fn record(name: &str, args: &DemoArgs, seed: u64) -> Result<Dataset> {
    let spec = SignalSpec::RandomSteps(RandomSteps {
        min: -1.5,
        max: 1.5,
        min_hold: 1.0 / FS,
        max_hold: 10.0 / FS,
        duration: args.samples as f64 / FS,
    });
    let u = spec.generate(FS, seed)?;
    let y = testsystem::add_noise(&testsystem::simulate(&u), args.noise, seed);
    Ok(Dataset::siso(name, FS, u, y)?)
}

/// Fewest samples per record the demo accepts: a handful beyond the model's delays.
const MIN_SAMPLES: usize = 10;

pub fn run(args: &DemoArgs) -> Result<()> {
    anyhow::ensure!(
        args.noise.is_finite() && args.noise >= 0.0,
        "--noise: the noise standard deviation must be a non-negative number, got {}",
        args.noise
    );
    anyhow::ensure!(
        args.samples >= MIN_SAMPLES,
        "--samples: each record needs at least {MIN_SAMPLES} samples, got {}",
        args.samples
    );
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create folder {}", dir.display()))?;
    }
    println!(
        "demo: y(n) = 0.5 y(n-1) - 0.2 y(n-2) + tanh(u(n-1)) + 0.1 u(n-2)^2, measured with noise std {}",
        args.noise
    );
    println!(
        "excitation: random steps in [-1.5, 1.5], holds of 1-10 samples, {} samples per record",
        args.samples
    );
    let train_ds = record("train", args, args.seed)?;
    let test_ds = record("test", args, args.seed + 1000)?;
    let mut settings = TrainSettings::thesis(StructureKind::NarxSp, 4, vec![0, 1, 2], vec![1, 2]);
    settings.trials = 3;
    settings.seed = args.seed;
    let checked = settings.check(1, 1)?;
    println!("training narx-sp 5-4-1 (2+2 delays), Levenberg-Marquardt, 200 epochs, 3 trials");
    let mut bar = TrainBar::new(false);
    let outcome = train::train(&checked, &[&train_ds], &mut |p| bar.observe(p));
    bar.finish();
    let outcome = outcome?;
    let best = &outcome.trials[outcome.best];
    println!(
        "kept trial {} of {}: {} epochs, {} after {:.3} s",
        outcome.best + 1,
        outcome.trials.len(),
        best.record.last().map_or(0, |r| r.epoch),
        best.stop.describe(),
        outcome.trials.iter().map(|t| t.wall_time_s).sum::<f64>()
    );
    for (ds, what) in [
        (&train_ds, "training record"),
        (&test_ds, "held-out test record"),
    ] {
        for mode in [Mode::OneStep, Mode::FreeRun] {
            print_metrics(what, mode, ds, &outcome.model.evaluate(ds, mode, 0)?);
        }
    }
    if let Some(dir) = &args.out {
        write_dataset(&dir.join("train.csv"), &train_ds)?;
        write_dataset(&dir.join("test.csv"), &test_ds)?;
        ModelFile::new(outcome.model, None).save(&dir.join("model.json"))?;
        println!(
            "wrote train.csv, test.csv and model.json to {}",
            dir.display()
        );
    }
    Ok(())
}
