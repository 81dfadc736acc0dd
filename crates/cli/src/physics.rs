//! `gimbal-sysid physics identify`: the thesis's classical identification (ch. 5) of the
//! spring, inertia, damping and torque constant from a step response and a torque-angle test.

use crate::data_args::check_output_path;
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use serde_json::json;
use std::path::{Path, PathBuf};
use sysid_core::gimbal::identify::{
    damping_from_decrement, identify_step, spring_from_torque_angle, Motion, SpringFit,
    StepIdentification, StepOptions,
};
use sysid_core::gimbal::{GimbalParams, PhysicsModel, IN_LB};
use sysid_core::{CoreError, Model};
use sysid_io::{read_dataset, ColumnSel, IoError, Loaded, ModelFile, ReadOptions};

#[derive(Args, Debug)]
pub struct PhysicsArgs {
    #[command(subcommand)]
    pub command: PhysicsCommand,
}

#[derive(Subcommand, Debug)]
pub enum PhysicsCommand {
    /// Identify Ks, J, c and K from a voltage step response as the thesis did (ch. 5).
    Identify(IdentifyArgs),
    /// Fit physical parameters (J, c, K, ...) by Levenberg-Marquardt on the simulation error
    /// and write a physics model file that `eval` accepts; with --equations, the free
    /// parameters of a model written as equations.
    Fit(crate::physics_fit::FitArgs),
    /// List the shipped equations templates, or write one (to stdout, or -o FILE) to start a
    /// model of your own from.
    Template(crate::physics_fit::TemplateArgs),
}

#[derive(Args, Debug)]
pub struct IdentifyArgs {
    /// Step response: columns t (s), u (V) and an angle (rad, column `angle`) or, without
    /// one, a rate (rad/s, column `y`) that is integrated to the angle.
    #[arg(long, value_name = "FILE")]
    pub step: PathBuf,
    /// Static test: columns `angle` (rad) and applied `torque` (N m); Ks is fitted to them.
    #[arg(long, value_name = "FILE")]
    pub torque_angle: Option<PathBuf>,
    /// Ks (N m/rad) when no torque-angle test is given; default the thesis's 203 in-lb/rad.
    #[arg(
        long,
        value_name = "N*m/rad",
        conflicts_with = "torque_angle",
        allow_negative_numbers = true
    )]
    pub spring: Option<f64>,
    /// Angle column (rad) of the step file.
    #[arg(long, value_name = "COL", conflicts_with = "rate")]
    pub angle: Option<String>,
    /// Rate column (rad/s) of the step file, integrated by the trapezoid rule.
    #[arg(long, value_name = "COL")]
    pub rate: Option<String>,
    /// Input voltage column of the step file (default: `u`, else the first column).
    #[arg(long, value_name = "COL")]
    pub input: Option<String>,
    /// Current scale factor Kc (V/A): the current is the step voltage over Kc.
    #[arg(
        long,
        value_name = "V/A",
        default_value_t = 1.0,
        allow_negative_numbers = true
    )]
    pub current_scale: f64,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Also write the identified physics model as a model file, which `eval` and
    /// `train --structure hybrid --physics FILE` take: Ks and the bias torque from the
    /// torque-angle test (else the thesis's), J from the period, the viscous damping c less
    /// the model's back-EMF damping, and K from the steady angle through the model's current
    /// loop; the electrical and gyro values are the thesis's.
    #[arg(short, long, value_name = "FILE")]
    pub output: Option<PathBuf>,
}

pub fn run(args: &PhysicsArgs) -> Result<()> {
    match &args.command {
        PhysicsCommand::Identify(a) => identify(a),
        PhysicsCommand::Fit(a) => crate::physics_fit::run(a),
        PhysicsCommand::Template(a) => crate::physics_fit::template(a),
    }
}

/// The step file read with `output` as its motion column.
fn read_step(args: &IdentifyArgs, output: Option<ColumnSel>) -> Result<Loaded, IoError> {
    let opts = ReadOptions {
        inputs: args
            .input
            .as_deref()
            .map(ColumnSel::parse)
            .into_iter()
            .collect(),
        outputs: output.into_iter().collect(),
        ..ReadOptions::default()
    };
    read_dataset(&args.step, &opts)
}

/// The step data and whether its motion column is a rate: `--angle`, `--rate`, else an
/// `angle` column, else the default output column taken as a rate.
fn load_step(args: &IdentifyArgs) -> Result<(Loaded, bool)> {
    Ok(match (&args.angle, &args.rate) {
        (Some(a), _) => (read_step(args, Some(ColumnSel::parse(a)))?, false),
        (None, Some(r)) => (read_step(args, Some(ColumnSel::parse(r)))?, true),
        (None, None) => match read_step(args, Some(ColumnSel::Name("angle".into()))) {
            Err(IoError::UnknownColumn { name, .. }) if name == "angle" => {
                (read_step(args, None)?, true)
            }
            other => (other?, false),
        },
    })
}

fn load_torque_angle(path: &Path) -> Result<SpringFit> {
    let opts = ReadOptions {
        inputs: vec![ColumnSel::Name("angle".into())],
        outputs: vec![ColumnSel::Name("torque".into())],
        // Rows of a static test are not samples in time.
        fs: Some(1.0),
        ..ReadOptions::default()
    };
    let ds = read_dataset(path, &opts)?.dataset;
    spring_from_torque_angle(&ds.inputs()[0].data, &ds.outputs()[0].data)
        .with_context(|| format!("{}: torque-angle fit", path.display()))
}

fn identify(args: &IdentifyArgs) -> Result<()> {
    let thesis = GimbalParams::thesis_computed();
    let (fit, spring, spring_source) = match (&args.torque_angle, args.spring) {
        (Some(p), _) => {
            let fit = load_torque_angle(p)?;
            let source = format!("torque-angle fit of {}", p.display());
            (Some(fit), fit.spring, source)
        }
        (None, Some(ks)) => (None, ks, "given by --spring".to_string()),
        (None, None) => (
            None,
            thesis.spring,
            "the thesis's value (no --torque-angle or --spring)".to_string(),
        ),
    };
    let (loaded, is_rate) = load_step(args)?;
    for note in &loaded.notes {
        eprintln!("note: {}: {note}", args.step.display());
    }
    let ds = &loaded.dataset;
    let column = &ds.outputs()[0].name;
    let angle_source = if is_rate {
        format!("rate `{column}` integrated by the trapezoid rule")
    } else {
        format!("angle column `{column}`")
    };
    if is_rate && !args.json {
        eprintln!("note: no angle column: integrating the rate `{column}` to the angle");
    }
    let t: Vec<f64> = (0..ds.len()).map(|i| i as f64 / ds.fs()).collect();
    let (u, y) = (&ds.inputs()[0].data, &ds.outputs()[0].data);
    let motion = if is_rate {
        Motion::Rate(y)
    } else {
        Motion::Angle(y)
    };
    let opts = StepOptions {
        spring,
        current_scale: args.current_scale,
    };
    let id = identify_step(&t, u, motion, &opts)
        .with_context(|| format!("{}: step identification", args.step.display()))?;
    // The model file's parameters, and the viscous damping the table reports.
    let model = id.physics(fit.as_ref());
    if let Some(path) = &args.output {
        let mut inputs = vec![args.step.as_path()];
        inputs.extend(args.torque_angle.as_deref());
        check_output_path(path, &inputs)?;
        let p = model.clone().context("the physics model file")?;
        ModelFile::new(Model::Physics(PhysicsModel::new(p)?), None).save(path)?;
    }
    if args.json {
        let object = json!({
            "step_file": args.step,
            "angle_source": angle_source,
            "spring_source": spring_source,
            "spring_fit": fit,
            "identification": id,
            "thesis": thesis_values(&thesis),
        });
        outln!("{}", serde_json::to_string_pretty(&object)?);
    } else {
        print_table(
            &id,
            fit.as_ref(),
            &spring_source,
            &angle_source,
            &model,
            &thesis,
        );
    }
    if let (Some(path), Ok(p)) = (&args.output, &model) {
        eprintln!(
            "physics model written to {}: J {} kg m^2, Ks {} N m/rad, c {} N m s/rad (viscous), \
             K {} N m/A, bias {} N m",
            path.display(),
            sig(p.inertia),
            sig(p.spring),
            sig(p.damping),
            sig(p.torque_constant),
            sig(p.bias_torque)
        );
    }
    Ok(())
}

/// The thesis's ch. 5 results in SI, for comparison.
fn thesis_values(p: &GimbalParams) -> serde_json::Value {
    json!({
        "spring": p.spring,
        "period": THESIS_PERIOD,
        "inertia": p.inertia,
        "damping": p.damping,
        "steady_angle": THESIS_STEADY_ANGLE,
        "torque_constant": p.torque_constant,
    })
}

/// The period the thesis read off its step response (s).
const THESIS_PERIOD: f64 = 0.56;
/// The steady angle the thesis measured (rad); it computed K with 0.0352 rad.
const THESIS_STEADY_ANGLE: f64 = 0.034;

/// `v` with five significant digits.
fn sig(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let decimals = (4 - v.abs().log10().floor() as i32).clamp(0, 12) as usize;
    format!("{v:.decimals$}")
}

fn print_table(
    id: &StepIdentification,
    fit: Option<&SpringFit>,
    spring_source: &str,
    angle_source: &str,
    model: &Result<GimbalParams, CoreError>,
    thesis: &GimbalParams,
) {
    outln!(
        "step: {} V at t = {} s (from the first sample); current {} A with Kc = {} V/A",
        sig(id.step.volts),
        sig(id.step.time),
        sig(id.current),
        sig(id.step.volts / id.current)
    );
    outln!("angle: {angle_source}");
    outln!("Ks: {spring_source}");
    outln!(
        "ringing: {} peaks, {} troughs, final angle {} rad",
        id.ringing.peaks.len(),
        id.ringing.troughs.len(),
        sig(id.final_angle)
    );
    outln!(
        "{:<28} {:>24} {:>24} {:>22}",
        "parameter",
        "SI",
        "thesis units",
        "thesis"
    );
    let row = |name: &str, si: f64, unit: &str, per_thesis: Option<(f64, &str)>, th: &str| {
        let thesis_units =
            per_thesis.map_or(String::new(), |(s, u)| format!("{} {u}", sig(si / s)));
        outln!(
            "{name:<28} {:>24} {thesis_units:>24} {th:>22}",
            format!("{} {unit}", sig(si))
        );
    };
    let in_lb = |u: &'static str| Some((IN_LB, u));
    row(
        "Ks spring",
        id.spring,
        "N m/rad",
        in_lb("in-lb/rad"),
        "203 in-lb/rad",
    );
    if let Some(f) = fit {
        row(
            "torque bias",
            f.bias,
            "N m",
            in_lb("in-lb"),
            "-0.5321 in-lb",
        );
        row("R^2 of the fit", f.r2, "", None, "0.9997");
    }
    row("damped period Td", id.ringing.period, "s", None, "0.56 s");
    row(
        "J inertia",
        id.inertia,
        "kg m^2",
        in_lb("in-lb s^2"),
        "1.6125 in-lb s^2",
    );
    row(
        "J by Ks T^2/(4 pi^2)",
        id.inertia_undamped,
        "kg m^2",
        in_lb("in-lb s^2"),
        "1.6125 in-lb s^2",
    );
    // Thesis decrement and ratio from its two peaks; its units cancel in them.
    let th = damping_from_decrement(0.06463, 0.06256, 203.0, 1.6125).ok();
    let th_d = th.map_or(String::new(), |d| sig(d.log_decrement));
    let th_z = th.map_or(String::new(), |d| sig(d.ratio));
    row(
        "log decrement (all peaks)",
        id.damping.log_decrement,
        "",
        None,
        &th_d,
    );
    row("zeta (all peaks)", id.damping.ratio, "", None, &th_z);
    let c_thesis = format!("{} in-lb s/rad", sig(thesis.damping / IN_LB));
    row(
        "c damping (all peaks)",
        id.damping.coefficient,
        "N m s/rad",
        in_lb("in-lb s/rad"),
        &c_thesis,
    );
    row(
        "c damping (first 2 peaks)",
        id.damping_two_peaks.coefficient,
        "N m s/rad",
        in_lb("in-lb s/rad"),
        &c_thesis,
    );
    row("steady angle", id.steady_angle, "rad", None, "0.034 rad");
    row(
        "K torque constant",
        id.torque_constant,
        "N m/A",
        in_lb("in-lb/A"),
        "14.29 in-lb/A",
    );
    let viscous = match model {
        Ok(p) => format!(
            "c less the model's back-EMF damping ({} N m s/rad), here {} N m s/rad",
            sig(p.back_emf_damping()),
            sig(p.damping)
        ),
        Err(e) => format!("c less the model's back-EMF damping, but {e}"),
    };
    outln!(
        "c is the total damping of the ringing (viscous + back-EMF), as the thesis's 0.18747 is; \
         a plant file's gimbal.damping is the viscous part alone: {viscous}"
    );
}
