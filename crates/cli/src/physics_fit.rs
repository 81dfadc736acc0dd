//! `gimbal-sysid physics fit`: the grey-box fit of the traditional model.

use crate::data_args::{check_output_path, DataArgs};
use crate::eval::print_metrics;
use crate::train_args::start_params;
use anyhow::{bail, Context, Result};
use clap::Args;
use std::path::PathBuf;
use sysid_core::gimbal::{FitParam, FitSettings, GimbalParams, PhysicsModel, IN_LB};
use sysid_core::optim::Control;
use sysid_core::train::{self, Settings};
use sysid_core::{Mode, Model};
use sysid_io::ModelFile;

#[derive(Args, Debug)]
pub struct FitArgs {
    #[command(flatten)]
    pub data: DataArgs,
    /// Starting parameters: `thesis` (computed values), `hand-tuned` (the thesis's tuning)
    /// or a physics model file.
    #[arg(long, default_value = "thesis", value_name = "SET|FILE")]
    pub start: String,
    /// Parameters to fit, comma-separated: inertia (j), spring (ks), damping (c),
    /// torque-constant (k), gyro-wn (wn), gyro-q (q). From rate data only K/J, Ks/J and c/J
    /// are identifiable, so at most three of j, ks, c, k are taken; the bias moves the angle
    /// only and is refused (the torque-angle test gives it).
    #[arg(long, value_delimiter = ',', default_value = "j,c,k")]
    pub free: Vec<String>,
    /// Spring constant Ks (N m/rad) to hold, e.g. from `physics identify`; default: the
    /// starting set's.
    #[arg(long, value_name = "N*m/rad", allow_hyphen_values = true)]
    pub spring: Option<f64>,
    /// Maximum Levenberg-Marquardt epochs.
    #[arg(long, default_value_t = 100)]
    pub epochs: usize,
    /// Samples at the start of each record simulated but not scored.
    #[arg(long, default_value_t = 0, value_name = "SAMPLES")]
    pub init: usize,
    /// Where to write the physics model file (JSON), which `eval` accepts like a network's.
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
}

pub fn run(args: &FitArgs) -> Result<()> {
    let inputs: Vec<&std::path::Path> = args.data.data.iter().map(|p| p.as_path()).collect();
    check_output_path(&args.output, &inputs)?;
    let mut start = start_params("--start", &args.start)?;
    if let Some(ks) = args.spring {
        start.spring = ks;
    }
    let free = args
        .free
        .iter()
        .map(|s| s.parse::<FitParam>())
        .collect::<Result<Vec<_>, _>>()?;
    let settings = FitSettings {
        free,
        init: args.init,
        stop: sysid_core::optim::StopRules {
            epochs: args.epochs,
            ..FitSettings::default().stop
        },
        ..FitSettings::default()
    };
    let records = args.data.load()?;
    let data: Vec<_> = records.iter().map(|r| &r.dataset).collect();
    let first = &records[0].dataset;
    let checked = Settings::GreyBox { start, settings }
        .check(first.n_inputs(), first.n_outputs())
        .context("grey-box fit")?;
    let outcome =
        train::fit(&checked, &data, &[], &mut |_| Control::Continue).context("grey-box fit")?;
    let Model::Physics(fitted) = &outcome.model else {
        bail!("the grey-box fit gave a model that is not a physics model");
    };
    let fitted_params = *fitted.params();
    let (free, trial) = match (&outcome.provenance.settings, outcome.provenance.kept()) {
        (Settings::GreyBox { settings, .. }, Some(t)) => (&settings.free, t),
        _ => bail!("the grey-box fit kept no trial"),
    };
    outln!(
        "grey-box fit of {} on {} record(s): {} epochs, {}",
        free.iter().map(|f| f.name()).collect::<Vec<_>>().join(", "),
        records.len(),
        trial.epochs(),
        trial.stop().describe()
    );
    print_params(&start, &fitted_params);
    let before = Model::Physics(PhysicsModel::new(start)?);
    for r in &records {
        for (model, what) in [(&before, "start"), (&outcome.model, "fitted")] {
            let m = model.evaluate(&r.dataset, Mode::FreeRun, args.init)?;
            print_metrics(
                &format!("{} ({what} parameters)", r.path.display()),
                Mode::FreeRun,
                &r.dataset,
                &m,
            );
        }
    }
    ModelFile::new(outcome.model, Some(outcome.provenance)).save(&args.output)?;
    outln!("physics model written to {}", args.output.display());
    Ok(())
}

/// Start and fitted values in SI and in the thesis's inch-pound units.
fn print_params(start: &GimbalParams, fitted: &GimbalParams) {
    let rows = [
        (
            "J",
            start.inertia,
            fitted.inertia,
            "kg m^2",
            "in-lb s^2",
            IN_LB,
        ),
        (
            "Ks",
            start.spring,
            fitted.spring,
            "N m/rad",
            "in-lb/rad",
            IN_LB,
        ),
        (
            "c",
            start.damping,
            fitted.damping,
            "N m s/rad",
            "in-lb s/rad",
            IN_LB,
        ),
        (
            "K",
            start.torque_constant,
            fitted.torque_constant,
            "N m/A",
            "in-lb/A",
            IN_LB,
        ),
        (
            "bias",
            start.bias_torque,
            fitted.bias_torque,
            "N m",
            "in-lb",
            IN_LB,
        ),
        (
            "gyro wn",
            start.gyro_wn,
            fitted.gyro_wn,
            "rad/s",
            "rad/s",
            1.0,
        ),
        ("gyro Q", start.gyro_q, fitted.gyro_q, "", "", 1.0),
    ];
    outln!(
        "{:<8} {:>14} {:>14} {:<10} {:>12} {:<12}",
        "param",
        "start (SI)",
        "fitted (SI)",
        "SI unit",
        "fitted",
        "thesis unit"
    );
    for (name, s, f, si, thesis, per) in rows {
        outln!(
            "{name:<8} {s:>14.6e} {f:>14.6e} {si:<10} {:>12.6} {thesis:<12}",
            f / per
        );
    }
}
