//! `gimbal-sysid physics fit`: the grey-box fit of the traditional model, or of a model
//! written as equations (`--equations`); `physics template`: the shipped equations.

use crate::data_args::{check_output_path, DataArgs};
use crate::eval::print_metrics;
use crate::train_args::start_params;
use anyhow::{bail, Context, Result};
use clap::Args;
use std::path::{Path, PathBuf};
use sysid_core::equations::EquationSettings;
use sysid_core::gimbal::{FitParam, FitSettings, GimbalParams, PhysicsModel, IN_LB};
use sysid_core::optim::Control;
use sysid_core::train::{self, Settings};
use sysid_core::{Mode, Model};
use sysid_io::{read_equations, ModelFile, TEMPLATES};

#[derive(Args, Debug)]
pub struct FitArgs {
    #[command(flatten)]
    pub data: DataArgs,
    /// Starting parameters: `thesis` (computed values), `hand-tuned` (the thesis's tuning)
    /// or a physics model file.
    #[arg(
        long,
        default_value = "thesis",
        value_name = "SET|FILE",
        conflicts_with = "equations"
    )]
    pub start: String,
    /// A model written as equations (a TOML file, or a shipped template as template:NAME;
    /// see `physics template`) instead of the built-in gimbal model; its inputs and outputs
    /// are the data's, in order, and its parameters marked `free` are fitted.
    #[arg(long, value_name = "FILE|template:NAME")]
    pub equations: Option<PathBuf>,
    /// Parameters to fit, comma-separated. Built-in model (default j,c,k): inertia (j),
    /// spring (ks), damping (c), torque-constant (k), gyro-wn (wn), gyro-q (q); from rate
    /// data only K/J, Ks/J and c/J are identifiable, so at most three of j, ks, c, k are
    /// taken; the bias moves the angle only and is refused (the torque-angle test gives it).
    /// With --equations: parameter names, replacing the file's `free` marks.
    #[arg(long, value_delimiter = ',')]
    pub free: Option<Vec<String>>,
    /// Spring constant Ks (N m/rad) to hold, e.g. from `physics identify`; default: the
    /// starting set's.
    #[arg(
        long,
        value_name = "N*m/rad",
        allow_hyphen_values = true,
        conflicts_with = "equations"
    )]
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
    if let Some(path) = &args.equations {
        return fit_equations(args, path);
    }
    let mut start = start_params("--start", &args.start)?;
    if let Some(ks) = args.spring {
        start.spring = ks;
    }
    let free = match &args.free {
        Some(names) => names
            .iter()
            .map(|s| s.parse::<FitParam>())
            .collect::<Result<Vec<_>, _>>()?,
        None => FitSettings::default().free,
    };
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
    save_fit(args, &records, before, outcome)
}

/// The free-run figures of the start and the fitted model on every record; the fitted model
/// written to `--output`.
fn save_fit(
    args: &FitArgs,
    records: &[crate::data_args::Record],
    before: Model,
    outcome: train::Outcome,
) -> Result<()> {
    for r in records {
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
    outln!("model written to {}", args.output.display());
    Ok(())
}

/// The fit of a model from equations: its free parameters (or `--free`'s), no network.
fn fit_equations(args: &FitArgs, path: &Path) -> Result<()> {
    let mut equations = read_equations(path)?;
    if let Some(names) = &args.free {
        for name in names {
            if !equations.parameters.iter().any(|p| &p.name == name) {
                bail!(
                    "--free {name}: {} has no such parameter; it has {}",
                    path.display(),
                    equations
                        .parameters
                        .iter()
                        .map(|p| p.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                );
            }
        }
        for p in &mut equations.parameters {
            p.free = names.contains(&p.name);
        }
    }
    let settings = EquationSettings {
        init: args.init,
        stop: sysid_core::optim::StopRules {
            epochs: args.epochs,
            ..EquationSettings::default().stop
        },
        ..EquationSettings::default()
    };
    let records = args.data.load()?;
    let data: Vec<_> = records.iter().map(|r| &r.dataset).collect();
    let first = &records[0].dataset;
    let what = format!("fit of {}", path.display());
    let checked = Settings::Equations {
        equations: equations.clone(),
        settings,
    }
    .check(first.n_inputs(), first.n_outputs())
    .context(what.clone())?;
    let outcome = train::fit(&checked, &data, &[], &mut |_| Control::Continue).context(what)?;
    let Model::Equations(fitted) = &outcome.model else {
        bail!("the fit gave a model that is not a model from equations");
    };
    let trial = outcome.provenance.kept().context("the fit kept no trial")?;
    outln!(
        "grey-box fit of `{}` on {} record(s): {} epochs, {}",
        equations.name,
        records.len(),
        trial.epochs(),
        trial.stop().describe()
    );
    outln!(
        "{:<12} {:>14} {:>14}  {:<12} free",
        "param",
        "start",
        "fitted",
        "unit"
    );
    for (s, f) in equations
        .parameters
        .iter()
        .zip(fitted.equations().parameters)
    {
        outln!(
            "{:<12} {:>14.6e} {:>14.6e}  {:<12} {}",
            s.name,
            s.value,
            f.value,
            s.unit,
            if s.free { "yes" } else { "" }
        );
    }
    let before = Model::Equations(sysid_core::equations::EquationModel::physics_only(
        equations,
    )?);
    save_fit(args, &records, before, outcome)
}

#[derive(Args, Debug)]
pub struct TemplateArgs {
    /// The template to write; without one, the list.
    pub name: Option<String>,
    /// Where to write it (default: standard output).
    #[arg(short, long, value_name = "FILE")]
    pub output: Option<PathBuf>,
}

pub fn template(args: &TemplateArgs) -> Result<()> {
    let Some(name) = &args.name else {
        for (name, what, _) in TEMPLATES {
            outln!("{name:<16} {what}");
        }
        outln!("write one with `gimbal-sysid physics template NAME -o FILE`, or use it as --equations template:NAME");
        return Ok(());
    };
    let text = sysid_io::template_text(name)?;
    match &args.output {
        Some(path) => {
            sysid_io::atomic_write(path, |w| w.write_all(text.as_bytes()))?;
            outln!("template `{name}` written to {}", path.display());
        }
        None => crate::output::text(format_args!("{text}")),
    }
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
