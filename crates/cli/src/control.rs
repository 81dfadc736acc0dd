//! `gimbal-sysid control design | simulate`: the rate loop's controller designed on a model
//! and judged in closed loop on the twin ([`sysid_core::control`]).

use crate::data_args::check_output_path;
use crate::plant::{base_motion, read_input, PlantSel};
use anyhow::{bail, ensure, Context, Result};
use clap::{Args, Subcommand, ValueEnum};
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::path::{Path, PathBuf};
use sysid_core::control::{
    self, closed_loop, measured_margins, ControllerState, Design, DesignPlant, DesignSpec,
    FrequencyData, LoopSpec, Notch, Plant, Structure,
};
use sysid_io::ModelFile;

/// What a controller file says it is.
const FORMAT: &str = "gimbal-sysid-controller";
const FORMAT_VERSION: u32 = 2;

#[derive(Args, Debug)]
pub struct ControlArgs {
    #[command(subcommand)]
    pub command: ControlCommand,
}

#[derive(Subcommand, Debug)]
pub enum ControlCommand {
    /// Design the rate-loop controller on a model (linearised at rest) and report its
    /// crossover, margins, closed-loop bandwidth and disturbance rejection.
    Design(DesignArgs),
    /// Close the loop on the twin at its sample rate, with the amplifier's saturation: rate
    /// error, line-of-sight jitter, time in saturation, and the margins measured there.
    Simulate(SimulateArgs),
    /// Design a controller on each model and judge them all on the twin with the same base
    /// motion: does the model that fits better give the better loop?
    Compare(CompareArgs),
    /// The control study: models of every family trained on one twin record, a PI and a
    /// notched PID designed on each, all judged on the twin on a helicopter base; a report
    /// with the table, Bode and jitter figures and the reading.
    Study(ControlStudyArgs),
}

#[derive(Args, Debug)]
pub struct ControlStudyArgs {
    #[command(flatten)]
    pub plant: PlantSel,
    /// Seed of the twin's sensor noise, the base motion and the margin measurement.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Seconds each loop runs on the helicopter base.
    #[arg(long, value_name = "S", default_value_t = 4.0)]
    pub duration: f64,
    /// Shorter records and a quarter of the epochs, for a quick look and the tests.
    #[arg(long)]
    pub quick: bool,
    /// Folder (created if missing) for control.md, control.html, control.json and figures/.
    #[arg(long, default_value = "control-study", value_name = "DIR")]
    pub out: PathBuf,
    /// Say nothing while it runs.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// A model file (physics or hybrid), or `thesis-computed` / `hand-tuned` for the
    /// thesis's physics parameters; repeat.
    #[arg(long, required = true, value_name = "FILE|thesis-computed|hand-tuned")]
    pub model: Vec<String>,
    #[command(flatten)]
    pub design: DesignOpts,
    #[command(flatten)]
    pub plant: PlantSel,
    /// The base's motion (helicopter or a file with a base_rate column).
    #[arg(long, default_value = "helicopter", value_name = "helicopter|FILE")]
    pub base_motion: String,
    /// Seconds each loop runs on the base.
    #[arg(long, value_name = "S", default_value_t = 4.0)]
    pub duration: f64,
    /// The loop's sample rate (Hz).
    #[arg(long, value_name = "HZ", default_value_t = 2500.0, value_parser = crate::data_args::hertz, allow_negative_numbers = true)]
    pub fs: f64,
    /// Seed of the sensor noise and of the built-in base motion.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print the table as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct DesignArgs {
    /// The model file (physics, hybrid, neural-ss or a network).
    #[arg(long, value_name = "FILE")]
    pub model: PathBuf,
    #[command(flatten)]
    pub design: DesignOpts,
    /// The loop's sample rate (Hz); default the rate of the model's training data.
    #[arg(long, value_name = "HZ", value_parser = crate::data_args::hertz, allow_negative_numbers = true)]
    pub fs: Option<f64>,
    /// The controller file to write.
    #[arg(short = 'o', long = "out", value_name = "FILE")]
    pub out: PathBuf,
    /// Print the design as JSON.
    #[arg(long)]
    pub json: bool,
}

/// What the controller is designed as, and on what.
#[derive(Args, Debug, Clone)]
pub struct DesignOpts {
    /// The controller's structure.
    #[arg(long, value_enum, default_value = "pi")]
    pub structure: StructureArg,
    /// The crossover (Hz); default the highest that keeps both margins.
    #[arg(long, value_name = "HZ", conflicts_with = "optimise")]
    pub crossover: Option<f64>,
    /// Search the crossover and the integrator's corner for the most disturbance rejection
    /// (the mean |S| in dB at 1, 5.5, 10, 22, 44 and 80 Hz) that keeps both margins.
    #[arg(long)]
    pub optimise: bool,
    /// A notch: `auto` at the model's most prominent resonance above the crossover reached
    /// without one (the gyro's), or at a frequency in Hz.
    #[arg(long, value_name = "auto|HZ", value_parser = notch, allow_negative_numbers = true)]
    pub notch: Option<Notch>,
    /// Phase margin (degrees).
    #[arg(long, value_name = "DEG", default_value_t = DesignSpec::default().phase_margin_deg)]
    pub phase_margin: f64,
    /// Gain margin (dB).
    #[arg(long, value_name = "DB", default_value_t = DesignSpec::default().gain_margin_db)]
    pub gain_margin: f64,
    /// What the design reads the model by: its linearisation at rest, or its simulated
    /// frequency response to a small multisine (--response-amplitude).
    #[arg(long, value_enum, default_value = "linearisation")]
    pub from: FromArg,
    /// RMS of the multisine (V) of --from response.
    #[arg(long, value_name = "V", default_value_t = 0.05)]
    pub response_amplitude: f64,
}

fn notch(text: &str) -> std::result::Result<Notch, String> {
    match text.trim() {
        "auto" => Ok(Notch::Auto),
        "none" => Ok(Notch::None),
        f => match f.parse::<f64>() {
            Ok(f) if f.is_finite() && f > 0.0 => Ok(Notch::At(f)),
            _ => Err("must be auto, none or a positive number of Hz".into()),
        },
    }
}

impl DesignOpts {
    fn spec(&self) -> DesignSpec {
        DesignSpec {
            structure: self.structure.into(),
            crossover_hz: self.crossover,
            optimise: self.optimise,
            phase_margin_deg: self.phase_margin,
            gain_margin_db: self.gain_margin,
            notch: self.notch.unwrap_or_default(),
        }
    }

    /// The plant `model` is designed on at `fs`.
    fn plant(&self, model: &sysid_core::Model, fs: f64) -> Result<Box<dyn DesignPlant>> {
        Ok(match self.from {
            FromArg::Linearisation => Box::new(Plant::of(model, fs)?),
            FromArg::Response => Box::new(FrequencyData::simulated(
                model,
                fs,
                self.response_amplitude,
                1,
            )?),
        })
    }

    /// The design on `model` at `fs`.
    fn design(&self, model: &sysid_core::Model, fs: f64) -> Result<Design> {
        Ok(control::design(
            self.plant(model, fs)?.as_ref(),
            &self.spec(),
        )?)
    }

    /// What the design is, in words.
    fn describe(&self) -> String {
        let spec = self.spec();
        let notch = match spec.notch {
            Notch::None => String::new(),
            Notch::Auto => " with a notch at the resonance".into(),
            Notch::At(f) => format!(" with a notch at {f} Hz"),
        };
        let how = match (spec.crossover_hz, spec.optimise) {
            (Some(fc), _) => format!("crossing at {fc} Hz"),
            (None, true) => "the most rejection".into(),
            (None, false) => "the highest such crossover".into(),
        };
        format!(
            "{}{notch} ({} deg, {} dB, {how}, from the {})",
            self.structure.name(),
            spec.phase_margin_deg,
            spec.gain_margin_db,
            match self.from {
                FromArg::Linearisation => "linearisation",
                FromArg::Response => "simulated response",
            }
        )
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum StructureArg {
    /// Proportional-integral.
    Pi,
    /// PI with a filtered derivative (a lead at the crossover).
    Pid,
    /// A lag (no integrator: 20 dB more gain at DC) and a lead.
    LeadLag,
}

impl StructureArg {
    fn name(self) -> &'static str {
        match self {
            StructureArg::Pi => "PI",
            StructureArg::Pid => "PID",
            StructureArg::LeadLag => "lead-lag",
        }
    }
}

impl From<StructureArg> for Structure {
    fn from(s: StructureArg) -> Structure {
        match s {
            StructureArg::Pi => Structure::Pi,
            StructureArg::Pid => Structure::Pid,
            StructureArg::LeadLag => Structure::LeadLag,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FromArg {
    /// The model linearised at rest.
    Linearisation,
    /// The model's simulated frequency response.
    Response,
}

#[derive(Args, Debug)]
pub struct SimulateArgs {
    /// The controller file `control design` wrote.
    #[arg(long, value_name = "FILE")]
    pub controller: PathBuf,
    #[command(flatten)]
    pub plant: PlantSel,
    /// The base's motion: helicopter (the built-in spectrum) or a file with a base_rate
    /// column (rad/s); default a still base.
    #[arg(long, value_name = "helicopter|FILE")]
    pub base_motion: Option<String>,
    /// A file whose column `command` (else its second) is the commanded inertial rate
    /// (rad/s); default zero: stabilise.
    #[arg(long, value_name = "FILE")]
    pub command: Option<PathBuf>,
    /// Seconds to run (with --command, its length by default).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Seed of the sensor noise and of the built-in base motion.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Also measure the loop's margins on the plant by an injected multisine.
    #[arg(long)]
    pub measure_margins: bool,
    /// Print the figures as JSON.
    #[arg(long)]
    pub json: bool,
}

/// A controller file.
#[derive(Debug, Serialize, Deserialize)]
struct ControllerFile {
    format: String,
    format_version: u32,
    /// The model it was designed on.
    model: String,
    /// The controller and what the model predicted of its loop.
    design: Design,
}

impl ControllerFile {
    fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read", path.display()))?;
        let head: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a controller file", path.display()))?;
        let (format, version) = (head["format"].as_str(), head["format_version"].as_u64());
        ensure!(
            format == Some(FORMAT) && version == Some(u64::from(FORMAT_VERSION)),
            "{}: a {} file of version {}, not a {FORMAT} file of version {FORMAT_VERSION}{}",
            path.display(),
            format.unwrap_or("unnamed"),
            version.map_or("none".into(), |v| v.to_string()),
            if format == Some(FORMAT) {
                "; design it again with `control design`"
            } else {
                ""
            }
        );
        serde_json::from_value(head).with_context(|| format!("{}: field design", path.display()))
    }
}

pub fn run(a: &ControlArgs) -> Result<()> {
    match &a.command {
        ControlCommand::Design(d) => run_design(d),
        ControlCommand::Simulate(s) => run_simulate(s),
        ControlCommand::Compare(c) => run_compare(c),
        ControlCommand::Study(s) => run_study(s),
    }
}

fn run_study(a: &ControlStudyArgs) -> Result<()> {
    ensure!(
        a.duration.is_finite() && a.duration >= 2.0,
        "--duration: must be at least 2 seconds (the jitter figure shows 1 to 1.5 s), got {}",
        a.duration
    );
    let cfg = sysid_study::control::ControlStudyConfig {
        twin: a.plant.params()?,
        plant: a.plant.plant.clone(),
        seed: a.seed,
        duration_s: a.duration,
        quick: a.quick,
    };
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("{}: cannot create", a.out.display()))?;
    let quiet = a.quiet;
    let study = sysid_study::control::run(&cfg, &a.out, &|m| {
        if !quiet {
            eprintln!("{m}");
        }
    })?;
    for r in &study.rows {
        outln!(
            "{:<16} {:<12} fc {:>8} Hz  PM {:>6} / {:>6} deg  GM {:>5} / {:>5} dB  jitter {:>7} urad{}",
            r.model,
            r.controller,
            r.predicted.map_or("-".into(), |p| format!("{:.2}", p.crossover_hz)),
            r.predicted.map_or("-".into(), |p| format!("{:.2}", p.phase_margin_deg)),
            r.measured.map_or("-".into(), |m| format!("{:.2}", m.phase_margin_deg)),
            r.predicted.map_or("-".into(), |p| format!("{:.2}", p.gain_margin_db)),
            r.measured.map_or("-".into(), |m| format!("{:.2}", m.gain_margin_db)),
            r.jitter_urad.map_or("-".into(), |j| format!("{j:.1}")),
            r.note.as_ref().map(|n| format!("  ({n})")).unwrap_or_default()
        );
    }
    for f in &study.files {
        outln!("wrote {}", f.display());
    }
    Ok(())
}

/// A model named on the command line: a file, or one of the thesis's physics parameter sets.
fn named_model(name: &str) -> Result<sysid_core::Model> {
    use sysid_core::gimbal::{GimbalParams, PhysicsModel};
    let params = match name {
        "thesis-computed" => GimbalParams::thesis_computed(),
        "hand-tuned" => GimbalParams::thesis_hand_tuned(),
        path => return Ok(ModelFile::load(Path::new(path))?.model),
    };
    Ok(sysid_core::Model::Physics(PhysicsModel::new(params)?))
}

fn run_compare(a: &CompareArgs) -> Result<()> {
    ensure!(
        a.duration.is_finite() && a.duration > 0.0,
        "--duration: must be a positive number of seconds, got {}",
        a.duration
    );
    let twin = a.plant.params()?;
    let n = (a.duration * a.fs).round() as usize;
    let base = base_motion(&a.base_motion, n, a.fs, a.seed)?;
    let mut rows = Vec::new();
    for name in &a.model {
        let model = named_model(name)?;
        let design = a
            .design
            .design(&model, a.fs)
            .with_context(|| name.clone())?;
        let p = design.margins;
        let controller = &design.controller;
        // An unstable loop has no margins: the row says so.
        let m = measured_margins(
            &twin,
            &mut ControllerState::new(controller),
            (p.crossover_hz, p.phase_crossover_hz),
            a.seed,
        )
        .map_err(|e| e.to_string());
        let run = closed_loop(
            &LoopSpec {
                twin: &twin,
                base_rate: &base,
                command: &[],
                injection: &[],
                seed: a.seed,
            },
            &mut ControllerState::new(controller),
        )?;
        rows.push(json!({
            "model": name,
            "controller": controller,
            "parallel_gains": controller.parallel_gains(),
            "predicted": p,
            "measured": m.as_ref().ok(),
            "unmeasured": m.as_ref().err(),
            "bandwidth_hz": design.bandwidth_hz,
            "rate_error_rms": run.rate_error_rms,
            "jitter_urad": run.jitter_rad * 1e6,
            "saturation_share": run.saturation_share,
        }));
    }
    if a.json {
        outln!(
            "{}",
            json!({ "base_motion": a.base_motion, "duration_s": a.duration, "rows": rows })
        );
        return Ok(());
    }
    outln!(
        "{} designed on each model, judged on {} with a {} base for {} s:",
        a.design.describe(),
        a.plant.plant,
        a.base_motion,
        a.duration
    );
    outln!(
        "{:<22} {:>9} {:>9} {:>9} {:>8} {:>8} {:>11} {:>11}",
        "model",
        "fc (Hz)",
        "PM pred",
        "PM twin",
        "GM pred",
        "GM twin",
        "rate RMS",
        "jitter urad"
    );
    let mut unmeasured = Vec::new();
    for r in &rows {
        if let Some(why) = r["unmeasured"].as_str() {
            unmeasured.push(format!("{}: {why}", r["model"].as_str().unwrap_or("")));
        }
        let f = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
        outln!(
            "{:<22} {:>9.3} {:>9.2} {:>9.2} {:>8.2} {:>8.2} {:>11.4e} {:>11.2}",
            r["model"].as_str().unwrap_or(""),
            f(&r["predicted"]["crossover_hz"]),
            f(&r["predicted"]["phase_margin_deg"]),
            f(&r["measured"]["phase_margin_deg"]),
            f(&r["predicted"]["gain_margin_db"]),
            f(&r["measured"]["gain_margin_db"]),
            f(&r["rate_error_rms"]),
            f(&r["jitter_urad"])
        );
    }
    for line in unmeasured {
        outln!("no margins measured on the plant for {line}");
    }
    Ok(())
}

fn run_design(a: &DesignArgs) -> Result<()> {
    check_output_path(&a.out, &[&a.model])?;
    let file = ModelFile::load(&a.model)?;
    let fs = match (a.fs, file.provenance.as_ref().and_then(|p| p.data.first())) {
        (Some(fs), _) => fs,
        (None, Some(d)) => d.fs,
        (None, None) => bail!(
            "{}: names no training data to take the rate from; give --fs",
            a.model.display()
        ),
    };
    let design = a
        .design
        .design(&file.model, fs)
        .with_context(|| a.model.display().to_string())?;
    let out = ControllerFile {
        format: FORMAT.into(),
        format_version: FORMAT_VERSION,
        model: a.model.display().to_string(),
        design: design.clone(),
    };
    let text = serde_json::to_string_pretty(&out)?;
    sysid_io::atomic_write(&a.out, |w| w.write_all(text.as_bytes()))?;
    let m = &design.margins;
    if a.json {
        outln!("{}", serde_json::to_string(&design)?);
        return Ok(());
    }
    let c = design.controller.spec();
    let gains = design
        .controller
        .parallel_gains()
        .map(|[kp, ki, kd, tf]| {
            format!(": Kp {kp:.5e} V per rad/s, Ki {ki:.5e} V per rad, Kd {kd:.5e} V s/rad, Tf {tf:.4e} s")
        })
        .unwrap_or_default();
    outln!(
        "{} on {} at {fs} Hz{gains}",
        a.design.describe(),
        a.model.display()
    );
    outln!(
        "shape: gain {:.5e}, corner {:.3} Hz, lead {:.1} deg at {:.3} Hz{}",
        c.gain,
        c.shape.corner_hz,
        c.shape.lead_deg,
        c.shape.centre_hz,
        c.shape
            .notch_hz
            .map(|f| format!(", notch at {f:.2} Hz"))
            .unwrap_or_default()
    );
    outln!(
        "crossover {:.3} Hz, phase margin {:.2} deg, gain margin {:.2} dB{}; closed-loop bandwidth {:.2} Hz; {}",
        m.crossover_hz,
        m.phase_margin_deg,
        m.gain_margin_db,
        m.phase_crossover_hz
            .map(|f| format!(" (at {f:.1} Hz)"))
            .unwrap_or_default(),
        design.bandwidth_hz,
        design.pole_radius.map_or(
            "stability from the margins alone (a response has no poles)".into(),
            |r| format!("closed-loop poles within {r:.7} of the origin")
        )
    );
    let rejection: Vec<String> = design
        .rejection_db
        .iter()
        .map(|(f, db)| format!("{f} Hz {db:.1} dB"))
        .collect();
    outln!("disturbance rejection |S|: {}", rejection.join(", "));
    outln!("controller written to {}", a.out.display());
    Ok(())
}

fn run_simulate(a: &SimulateArgs) -> Result<()> {
    let file = ControllerFile::load(&a.controller)?;
    let twin = a.plant.params()?;
    let controller = &file.design.controller;
    let fs = controller.fs();
    let command = match &a.command {
        None => Vec::new(),
        Some(path) => {
            let loaded = read_input(path, "command", Some(fs))
                .or_else(|_| read_input(path, "2", Some(fs)))
                .with_context(|| format!("--command {}", path.display()))?;
            loaded.dataset.inputs()[0].data.to_vec()
        }
    };
    let n = match a.duration {
        Some(s) => {
            ensure!(
                s.is_finite() && s > 0.0,
                "--duration: must be a positive number of seconds, got {s}"
            );
            (s * fs).round() as usize
        }
        None if !command.is_empty() => command.len(),
        None => bail!("--duration: how long to run (or give --command)"),
    };
    ensure!(
        command.is_empty() || command.len() >= n,
        "--command has {} samples, fewer than the {n} of --duration",
        command.len()
    );
    let base = match a.base_motion.as_deref() {
        None => Vec::new(),
        Some(spec) => base_motion(spec, n, fs, a.seed)?,
    };
    let run = closed_loop(
        &LoopSpec {
            twin: &twin,
            base_rate: &base,
            command: &command[..command.len().min(n)],
            injection: &vec![0.0; n],
            seed: a.seed,
        },
        &mut ControllerState::new(controller),
    )?;
    // The stabilisation ratio: the inertial rate's response to the base's, per frequency.
    let ratio = if base.is_empty() {
        None
    } else {
        let segment = (4.0 * fs) as usize;
        Some(sysid_core::freq::empirical_tf(
            &base,
            &run.inertial_rate,
            fs,
            segment.min(n),
        )?)
    };
    let ratio_at = |f: f64| {
        ratio.as_ref().and_then(|r| {
            r.freq_hz
                .iter()
                .zip(&r.magnitude_db)
                .min_by(|x, y| (x.0 - f).abs().total_cmp(&(y.0 - f).abs()))
                .map(|(&bin, &db)| (bin, db))
        })
    };
    let shown: Vec<(f64, f64)> = [1.0, 5.5, 10.0, 22.0, 44.0, 80.0]
        .into_iter()
        .filter_map(ratio_at)
        .collect();
    let predicted = &file.design.margins;
    let measured = if a.measure_margins {
        Some(measured_margins(
            &twin,
            &mut ControllerState::new(controller),
            (predicted.crossover_hz, predicted.phase_crossover_hz),
            a.seed,
        )?)
    } else {
        None
    };
    if a.json {
        outln!(
            "{}",
            json!({
                "samples": n,
                "rate_error_rms": run.rate_error_rms,
                "jitter_urad": run.jitter_rad * 1e6,
                "saturation_share": run.saturation_share,
                "predicted_margins": predicted,
                "measured_margins": measured,
                "stabilisation_ratio": ratio.as_ref().map(|r| json!({
                    "freq_hz": r.freq_hz,
                    "db": r.magnitude_db,
                })),
            })
        );
        return Ok(());
    }
    outln!(
        "{} on {} for {} s{}: rate error RMS {:.4e} rad/s, line-of-sight jitter {:.2} urad RMS, {:.2} % of the time in saturation",
        a.controller.display(),
        a.plant.plant,
        n as f64 / fs,
        a.base_motion
            .as_ref()
            .map(|b| format!(" on a {b} base"))
            .unwrap_or_default(),
        run.rate_error_rms,
        run.jitter_rad * 1e6,
        run.saturation_share * 100.0
    );
    if !shown.is_empty() {
        let cells: Vec<String> = shown
            .iter()
            .map(|(f, db)| format!("{f:.2} Hz {db:.1} dB"))
            .collect();
        outln!(
            "stabilisation ratio (inertial rate over base rate): {}",
            cells.join(", ")
        );
    }
    if let Some(m) = measured {
        outln!(
            "margins measured on the plant: crossover {:.3} Hz, phase {:.2} deg, gain {:.2} dB (predicted {:.3} Hz, {:.2} deg, {:.2} dB)",
            m.crossover_hz,
            m.phase_margin_deg,
            m.gain_margin_db,
            predicted.crossover_hz,
            predicted.phase_margin_deg,
            predicted.gain_margin_db
        );
    }
    Ok(())
}
