//! `gimbal-sysid demo`: the thesis's comparison on the built-in digital twin, end to end,
//! in a few seconds: the seven data sets, the traditional model (computed and hand-tuned
//! parameters), its grey-box fit and a NARX-SP network, each scored on every set.

use crate::plant::write_run;
use crate::progress::TrainBar;
use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;
use sysid_core::plant::datasets::{thesis_sets, FS, NAMES};
use sysid_core::plant::fit::{fit, FitSettings};
use sysid_core::plant::{GimbalParams, PhysicsModel, TwinParams};
use sysid_core::train::{self, TrainSettings};
use sysid_core::{Dataset, Metrics, Mode, Model, StructureKind};
use sysid_io::ModelFile;

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Seed of the data sets (signals and sensor noise) and of the network's initial weights.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Network trials from fresh initial weights; the best on the training set is kept.
    #[arg(long, default_value_t = 3)]
    pub trials: usize,
    /// Folder (created if missing) for the seven data sets (CSV: t, u, y, y_true, angle) and
    /// the three fitted models (JSON), for further use with `train` and `eval`.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// The thesis's Table 4.5 / 5.1 (trained or tuned on the random set): per set, the network's
/// one-step MSE and R^2, then the traditional model's.
const THESIS: [(&str, [f64; 4]); 7] = [
    ("sine5", [1.7119e-6, 0.99988, 0.001343, 0.92557]),
    ("sine35", [1.848e-6, 0.99003, 0.00020419, 0.40264]),
    ("multifreq", [2.2514e-6, 0.99993, 0.0039535, 0.89522]),
    ("sines_multi", [1.948e-6, 0.99963, 0.0015455, 0.75175]),
    ("chirp", [1.9082e-6, 0.9921, 6.1893e-5, 0.85409]),
    ("random", [1.9801e-6, 0.99997, 0.026229, 0.74866]),
    ("step", [1.8851e-6, 0.99986, 0.0042323, 0.67779]),
];

/// Training set of the fitted models, as in the thesis's generalisation study.
const TRAIN_SET: &str = "random";

pub fn run(args: &DemoArgs) -> Result<()> {
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create folder {}", dir.display()))?;
    }
    let twin = TwinParams::default();
    println!(
        "digital twin of the inner azimuth gimbal (defaults: docs/plant.toml), seven thesis data sets at {FS} Hz, seed {}",
        args.seed
    );
    let sets = thesis_sets(&twin, args.seed)?;
    let data: Vec<Dataset> = sets
        .iter()
        .map(|s| Dataset::siso(s.name, FS, s.u.clone(), s.run.y.clone()))
        .collect::<std::result::Result<_, _>>()?;
    let train_ds = &data[NAMES
        .iter()
        .position(|n| *n == TRAIN_SET)
        .context("the random set exists")?];

    let computed = Model::Physics(PhysicsModel::new(GimbalParams::thesis_computed())?);
    let tuned = Model::Physics(PhysicsModel::new(GimbalParams::thesis_hand_tuned())?);
    let fitted = fit(
        &GimbalParams::thesis_computed(),
        &[train_ds],
        &FitSettings::default(),
    )?;
    println!(
        "grey-box fit (J, c, K free; Ks and the bias from the thesis) on {TRAIN_SET}: {} epochs, {}",
        fitted.record.last().map_or(0, |r| r.epoch),
        fitted.stop.describe()
    );
    let greybox = Model::Physics(PhysicsModel::new(fitted.params)?);

    let mut settings = TrainSettings::thesis(StructureKind::NarxSp, 2, vec![0, 1, 2], vec![1, 2]);
    settings.trials = args.trials;
    settings.seed = args.seed;
    let checked = settings.check(1, 1)?;
    println!("training narx-sp 5-2-1 (2+2 delays) on {TRAIN_SET}: Levenberg-Marquardt, 200 epochs, {} trials", args.trials);
    let mut bar = TrainBar::new(false);
    let outcome = train::train(&checked, &[train_ds], &mut |p| bar.observe(p));
    bar.finish();
    let outcome = outcome?;
    let narx = Model::Neural(outcome.model);

    println!("\nTraditional model vs the twin: free-run simulation from rest, against the measured rate y");
    println!("(MSE in (rad/s)^2, R2 = squared correlation as the thesis; thesis = its Table 5.1 on the real gimbal)");
    println!(
        "{:<12} {:>22} {:>22} {:>22} {:>22}",
        "set", "thesis-computed", "hand-tuned", "grey-box fit", "thesis (hand-tuned)"
    );
    for (ds, (_, thesis)) in data.iter().zip(THESIS) {
        let cells: Vec<String> = [&computed, &tuned, &greybox]
            .iter()
            .map(|m| cell(m.evaluate(ds, Mode::FreeRun, 0)))
            .collect();
        println!(
            "{:<12} {:>22} {:>22} {:>22} {:>22}",
            ds.name(),
            cells[0],
            cells[1],
            cells[2],
            pair(thesis[2], thesis[3])
        );
    }
    println!("\nNARX-SP trained one-step on {TRAIN_SET}: one-step prediction (as the thesis reported) and free-run simulation");
    println!(
        "{:<12} {:>22} {:>22} {:>22}",
        "set", "one-step", "free-run", "thesis (one-step)"
    );
    for (ds, (_, thesis)) in data.iter().zip(THESIS) {
        println!(
            "{:<12} {:>22} {:>22} {:>22}",
            ds.name(),
            cell(narx.evaluate(ds, Mode::OneStep, 0)),
            cell(narx.evaluate(ds, Mode::FreeRun, 0)),
            pair(thesis[0], thesis[1])
        );
    }
    println!("\nThe sensor noise alone (std 1e-3 rad/s) sets an MSE floor of 1e-6 against y.");
    if let Some(dir) = &args.out {
        for s in &sets {
            write_run(&dir.join(format!("{}.csv", s.name)), &s.u, &s.run, FS)?;
        }
        for (model, file) in [
            (&narx, "narx_sp.json"),
            (&greybox, "greybox.json"),
            (&tuned, "hand_tuned.json"),
        ] {
            ModelFile::new(model.clone(), None).save(&dir.join(file))?;
        }
        println!(
            "wrote the seven data sets and narx_sp.json, greybox.json, hand_tuned.json to {}",
            dir.display()
        );
    }
    Ok(())
}

fn pair(mse: f64, r2: f64) -> String {
    format!("{mse:.3e}  {r2:.5}")
}

/// MSE and R^2 of a SISO evaluation, or why there are none.
fn cell(m: sysid_core::Result<Vec<Metrics>>) -> String {
    match m {
        Ok(m) => pair(m[0].mse, m[0].r2),
        Err(_) => "diverged".into(),
    }
}
