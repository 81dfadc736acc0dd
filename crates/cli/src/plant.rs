//! `gimbal-sysid plant simulate | show | torque-test`: run the digital twin on an input file,
//! print its parameters, or run the thesis's static torque-angle test on it.

use crate::data_args::check_output_path;
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use std::path::{Path, PathBuf};
use sysid_core::gimbal::{simulate_moving, TorqueTest, Twin, TwinParams, TwinRun};
use sysid_io::{read_dataset, read_plant_file, ColumnSel, ReadOptions};

#[derive(Args, Debug)]
pub struct PlantArgs {
    #[command(subcommand)]
    pub command: PlantCommand,
}

#[derive(Subcommand, Debug)]
pub enum PlantCommand {
    /// Simulate the plant on an input voltage file; writes t, u, y (measured rate, rad/s),
    /// y_true (noise-free gyro output, rad/s) and angle (rad).
    Simulate(SimulateArgs),
    /// Print the plant's parameters in SI and thesis units with its natural frequency,
    /// damping ratio and static gain.
    Show(ShowArgs),
    /// The thesis's static test (Fig. 5.4) on the plant: hanging weights applied one after
    /// the other at zero input, each angle read once settled. Writes `applied` (the weights'
    /// torque, N m), `torque` (the pivot's reaction, minus the applied torque, as the thesis
    /// plotted it and `physics identify --torque-angle` fits it) and `angle` (rad, as read).
    TorqueTest(TorqueTestArgs),
}

#[derive(Args, Debug)]
pub struct TorqueTestArgs {
    /// The weights' torques (N m), in the order they are applied; a positive torque turns
    /// the gimbal towards positive angles.
    #[arg(
        long,
        value_delimiter = ',',
        allow_negative_numbers = true,
        value_name = "LIST",
        default_values_t = TorqueTest::default().torques
    )]
    pub torques: Vec<f64>,
    #[command(flatten)]
    pub plant: PlantSel,
    /// Standard deviation (rad) of each angle reading. The default, 2e-4 rad (0.011
    /// degrees), gives the thesis's R^2 of 0.9997 over the default torques.
    #[arg(
        long,
        value_name = "RAD",
        default_value_t = TorqueTest::default().angle_noise,
        allow_negative_numbers = true
    )]
    pub angle_noise: f64,
    /// Seconds each torque is ramped to (raised cosine; slow against the 0.56 s period, so
    /// the gimbal hardly rings).
    #[arg(
        long,
        value_name = "S",
        default_value_t = TorqueTest::default().ramp,
        allow_negative_numbers = true
    )]
    pub ramp: f64,
    /// Seconds each torque is held; the angle is the mean of the last quarter of the hold.
    #[arg(
        long,
        value_name = "S",
        default_value_t = TorqueTest::default().hold,
        allow_negative_numbers = true
    )]
    pub hold: f64,
    /// Seed of the reading noise.
    #[arg(long, default_value_t = TorqueTest::default().seed)]
    pub seed: u64,
    /// Output file: .csv or .xlsx.
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
}

#[derive(Args, Debug)]
pub struct SimulateArgs {
    /// Input file (CSV, .xlsx or .mat) with the voltage (V); its time column gives the rate.
    #[arg(long, value_name = "FILE")]
    pub input: PathBuf,
    /// The input column, by header name or number counted from 1.
    #[arg(long, default_value = "u", value_name = "COL")]
    pub column: String,
    #[command(flatten)]
    pub plant: PlantSel,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Sample rate (Hz) the input must have; default: the plant file's sample_rate.
    #[arg(long, value_name = "HZ", allow_negative_numbers = true, value_parser = crate::data_args::hertz)]
    pub fs: Option<f64>,
    /// A parameter changing during the run, KEY=VALUE@SECONDS: a plant-file key, its new
    /// value (SI, "value unit" without quotes, or +30% / -10% of the value before), from
    /// that time on. Repeat for several; e.g. gimbal.inertia=+30%@10.
    #[arg(long, value_name = "KEY=VALUE@S", allow_hyphen_values = true)]
    pub change: Vec<String>,
    /// The base the gimbal is mounted on turns: `helicopter` (the built-in spectrum: main
    /// rotor 1/rev, 4/rev and 8/rev, tail-rotor passage, broadband 0.2-10 Hz; see
    /// sysid_core::gimbal::base_motion) or a file whose column `base_rate` (else its second
    /// column) is the inertial base rate in rad/s, one value per input sample. The output
    /// then also holds base_rate and inertial_rate; angle and rate are relative to the base.
    #[arg(long, value_name = "helicopter|FILE")]
    pub base_motion: Option<String>,
    /// Output file: .csv or .xlsx.
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
}

#[derive(Args, Debug)]
pub struct ShowArgs {
    #[command(flatten)]
    pub plant: PlantSel,
    /// Print the parameters as a commented plant file instead (a start for your own).
    #[arg(long)]
    pub toml: bool,
}

#[derive(Args, Debug, Clone)]
pub struct PlantSel {
    /// twin (the defaults), linear (the twin with every nonlinearity and the noise off) or
    /// a plant file (TOML).
    #[arg(long, default_value = "twin", value_name = "twin|linear|FILE")]
    pub plant: String,
}

impl PlantSel {
    pub fn params(&self) -> Result<TwinParams> {
        Ok(match self.plant.as_str() {
            "twin" => TwinParams::default(),
            "linear" => TwinParams::linear(),
            path => read_plant_file(Path::new(path))?,
        })
    }
}

pub fn run(args: &PlantArgs) -> Result<()> {
    match &args.command {
        PlantCommand::Simulate(a) => run_simulate(a),
        PlantCommand::Show(a) => run_show(a),
        PlantCommand::TorqueTest(a) => run_torque_test(a),
    }
}

fn run_torque_test(a: &TorqueTestArgs) -> Result<()> {
    check_output_path(&a.output, &[])?;
    sysid_io::check_table_path(&a.output)?;
    let params = a.plant.params()?;
    let test = TorqueTest {
        torques: a.torques.clone(),
        ramp: a.ramp,
        hold: a.hold,
        angle_noise: a.angle_noise,
        seed: a.seed,
    };
    let r = test.run(&params)?;
    sysid_io::write_table(
        &a.output,
        &[
            ("applied", &r.applied),
            ("torque", &r.reaction),
            ("angle", &r.angles),
        ],
    )?;
    outln!(
        "{} torques, angle noise {} rad, seed {}, written to {}",
        a.torques.len(),
        a.angle_noise,
        a.seed,
        a.output.display()
    );
    Ok(())
}

fn run_simulate(a: &SimulateArgs) -> Result<()> {
    check_output_path(&a.output, &[&a.input])?;
    sysid_io::check_table_path(&a.output)?;
    let params = a.plant.params()?;
    let fs = a.fs.unwrap_or(params.sample_rate);
    // The changes are checked before the input is read: a typo fails at once.
    let mut changes: Vec<sysid_io::Change> = a
        .change
        .iter()
        .map(|c| sysid_io::Change::parse(c))
        .collect::<Result<_, _>>()?;
    changes.sort_by(|x, y| x.at.total_cmp(&y.at));
    let mut now = params.clone();
    let mut schedule = Vec::new();
    for c in &changes {
        now = c.apply(&now)?;
        schedule.push(((c.at * fs).round() as usize, now.clone()));
    }
    let loaded = read_input(&a.input, &a.column, Some(fs)).map_err(|e| {
        // Only a rate mismatch needs the hint; any other fault leads with its own cause.
        let mismatch = e
            .downcast_ref::<sysid_io::IoError>()
            .is_some_and(|e| matches!(e, sysid_io::IoError::FsMismatch { .. }));
        if mismatch && a.fs.is_none() {
            e.context(format!(
                "the plant simulates at {fs} Hz (its sample_rate); give --fs to simulate at the file's rate"
            ))
        } else {
            e
        }
    })?;
    let u = &loaded.dataset.inputs()[0].data;
    let base = match a.base_motion.as_deref() {
        None => Vec::new(),
        Some(spec) => base_motion(spec, u.len(), fs, a.seed)?,
    };
    let run = simulate_moving(&params, &schedule, u, &base, fs, a.seed)?;
    for c in &changes {
        outln!("from t = {} s: {} = {}", c.at, c.key, c.value);
    }
    write_run(&a.output, u, &run, fs, &base)?;
    outln!(
        "{} samples at {fs} Hz ({:.1}% by RK4 at {} sub-steps a sample), seed {}, written to {}",
        u.len(),
        100.0 * run.rk4_share,
        run.substeps,
        a.seed,
        a.output.display()
    );
    Ok(())
}

/// The base rate (rad/s) of `--base-motion`: the built-in helicopter spectrum over `n`
/// samples, or a file's column `base_rate` (else its second), which must have `n` samples.
pub fn base_motion(spec: &str, n: usize, fs: f64, seed: u64) -> Result<Vec<f64>> {
    if spec == "helicopter" {
        return Ok(sysid_core::gimbal::base_motion::helicopter(
            n as f64 / fs,
            fs,
            seed,
        )?);
    }
    let path = Path::new(spec);
    let column = match read_input(path, "base_rate", Some(fs)) {
        Ok(loaded) => loaded,
        Err(_) => read_input(path, "2", Some(fs)).with_context(|| {
            format!("--base-motion {spec}: helicopter, or a file with a base_rate column")
        })?,
    };
    let rate = column.dataset.inputs()[0].data.to_vec();
    anyhow::ensure!(
        rate.len() == n,
        "--base-motion {spec}: {} samples of base rate for {n} input samples; they must match",
        rate.len()
    );
    Ok(rate)
}

/// One column of an input file (an excitation), at `fs` where given (checked against its
/// time column); its notes printed.
pub fn read_input(path: &Path, column: &str, fs: Option<f64>) -> Result<sysid_io::Loaded> {
    let col = ColumnSel::parse(column);
    let opts = ReadOptions {
        inputs: vec![col.clone()],
        outputs: vec![col],
        fs,
        ..ReadOptions::default()
    };
    let loaded = read_dataset(path, &opts)?;
    for note in &loaded.notes {
        eprintln!("note: {}: {note}", path.display());
    }
    Ok(loaded)
}

/// Writes t, u, y, y_true, angle: plain names, so the data readers pick u and y by default;
/// on a moving base (`base` not empty) also base_rate and inertial_rate.
pub fn write_run(path: &Path, u: &[f64], run: &TwinRun, fs: f64, base: &[f64]) -> Result<()> {
    let t: Vec<f64> = (0..u.len()).map(|n| n as f64 / fs).collect();
    let mut columns: Vec<(&str, &[f64])> = vec![
        ("t", &t),
        ("u", u),
        ("y", &run.y),
        ("y_true", &run.y_true),
        ("angle", &run.angle),
    ];
    if !base.is_empty() {
        columns.push(("base_rate", base));
        columns.push(("inertial_rate", &run.inertial_rate));
    }
    sysid_io::write_table(path, &columns)?;
    Ok(())
}

fn run_show(a: &ShowArgs) -> Result<()> {
    let p = a.plant.params()?;
    if a.toml {
        out!("{}", sysid_io::plant_toml(&p));
        return Ok(());
    }
    outln!("plant: {}", a.plant.plant);
    for s in sysid_io::shown(&p) {
        let unit = match s.key.kind {
            sysid_io::Kind::Num(u, _) => u,
            _ => "",
        };
        let other = s
            .other
            .map_or(String::new(), |(v, u)| format!("  = {v:.6} {u}"));
        let line = format!("  {:<26} {} {unit}{other}", s.key.path, s.si);
        outln!("{}", line.trim_end());
    }
    let g = &p.gimbal;
    let wn = g.natural_frequency();
    outln!("derived (linear core):");
    outln!(
        "  natural frequency        {wn:.4} rad/s = {:.4} Hz (period {:.4} s)",
        wn / std::f64::consts::TAU,
        std::f64::consts::TAU / wn
    );
    outln!(
        "  damping ratio            {:.5} (viscous {:.5} + back-EMF {:.5} N m s/rad)",
        g.damping_ratio(),
        g.damping,
        g.back_emf_damping()
    );
    outln!(
        "  static gain              {:.5} rad/V ({:.5} A/V current gain); 0.5 V step: {:.5} rad",
        g.static_angle_gain(),
        g.current_gain(),
        0.5 * g.static_angle_gain()
    );
    outln!(
        "  rest angle               {:.6} rad (bias/Ks)",
        g.rest_angle()
    );
    outln!(
        "  RK4 sub-steps            {} per sample at {} Hz, where used",
        Twin::new(&p, p.sample_rate)?.substeps(),
        p.sample_rate
    );
    Ok(())
}
