//! `gimbal-sysid signal design`: a broadband excitation scaled to a safety envelope, predicted
//! on a plant (the twin or a plant file) or on a rate model.

use crate::data_args::check_output_path;
use crate::device::ModelAngle;
use crate::plant::PlantSel;
use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use serde_json::json;
use std::path::PathBuf;
use sysid_core::freq::state_response;
use sysid_core::gimbal::simulate;
use sysid_core::signal::design::{design, lines, Bound, DesignSpec, Shape, Spectrum};
use sysid_io::ModelFile;

/// The angle state of the plant's linear core `[I, theta, omega, g, g']`.
const ANGLE_STATE: usize = 1;

/// The virtual gimbal's |u| limit (V), the default one.
const DEVICE_U_MAX: f64 = 10.0;

#[derive(Args, Debug)]
pub struct DesignArgs {
    /// Predict the angle on this plant: twin, linear or a plant file (TOML).
    #[arg(long, value_name = "twin|linear|FILE", conflicts_with = "model")]
    pub plant: Option<String>,
    /// Predict the angle on this rate model instead: its free-run rate from rest, less its
    /// rate with no input (its offset), integrated.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// The largest |angle| allowed: radians, or a percentage of the plant's stop angle
    /// (e.g. 50%).
    #[arg(long, value_name = "RAD|PCT%", allow_hyphen_values = true)]
    pub max_angle: String,
    /// The band LO:HI (Hz) to put the power in.
    #[arg(long, value_name = "LO:HI", value_parser = band, allow_hyphen_values = true)]
    pub band: (f64, f64),
    /// Length (s).
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub duration: f64,
    /// multisine (random phases, crest factor of the predicted angle optimised) or holds
    /// (random levels held log-uniform times).
    #[arg(long, value_enum, default_value = "multisine")]
    pub shape: ShapeArg,
    /// multisine: limited (flat, but no line's angle above the band's lowest line: a
    /// resonance does not set the scale) or flat.
    #[arg(long, value_enum, default_value = "limited")]
    pub spectrum: SpectrumArg,
    /// Sample rate (Hz); default the plant's, or the model's training data's.
    #[arg(long, value_name = "HZ", value_parser = crate::data_args::hertz, allow_negative_numbers = true)]
    pub fs: Option<f64>,
    /// Largest |u| (V). Default the virtual gimbal's limit, 10 V, or for a plant with a
    /// supply limit the input where its amplifier clips (2.87 V for the twin): power beyond
    /// it drives the current loop into saturation rather than the gimbal.
    #[arg(long, value_name = "V", allow_negative_numbers = true)]
    pub u_max: Option<f64>,
    /// Largest slew (V/s), from 0 V before the first sample; default none.
    #[arg(long, value_name = "V/S", allow_negative_numbers = true)]
    pub slew_max: Option<f64>,
    /// Raised-cosine fade in and out (s); default 5 % of the duration.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub fade: Option<f64>,
    /// Phase-optimisation sweeps (multisine).
    #[arg(long, default_value_t = 100, value_name = "N")]
    pub iterations: usize,
    /// Seed of the phases or the holds.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Output file: .csv or .xlsx, columns t (s) and u (V).
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ShapeArg {
    Multisine,
    Holds,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SpectrumArg {
    Limited,
    Flat,
}

/// `LO:HI` in Hz.
fn band(text: &str) -> std::result::Result<(f64, f64), String> {
    let (lo, hi) = text
        .split_once(':')
        .ok_or_else(|| format!("`{text}`: expected LO:HI in Hz, e.g. 0.2:50"))?;
    let number = |s: &str| {
        s.trim()
            .parse::<f64>()
            .map_err(|_| format!("`{s}` in `{text}` is not a number"))
    };
    Ok((number(lo)?, number(hi)?))
}

/// What the design predicts the angle on.
enum Predictor {
    Plant(Box<sysid_core::gimbal::TwinParams>),
    Model(Box<sysid_core::Model>),
}

pub fn run(a: &DesignArgs) -> Result<()> {
    check_output_path(&a.output, &[])?;
    sysid_io::check_table_path(&a.output)?;
    let (predictor, default_fs, label) = match (&a.plant, &a.model) {
        (_, Some(path)) => {
            let file = ModelFile::load(path)?;
            let fs = file
                .provenance
                .as_ref()
                .and_then(|p| p.data.first())
                .map(|d| d.fs);
            (
                Predictor::Model(Box::new(file.model)),
                fs,
                format!("the model {}", path.display()),
            )
        }
        (plant, None) => {
            let name = plant.clone().unwrap_or_else(|| "twin".into());
            let p = PlantSel {
                plant: name.clone(),
            }
            .params()?;
            let fs = p.sample_rate;
            (
                Predictor::Plant(Box::new(p)),
                Some(fs),
                format!("the plant {name}"),
            )
        }
    };
    let fs = match (a.fs, default_fs) {
        (Some(fs), _) | (None, Some(fs)) => fs,
        (None, None) => bail!("{label} holds no sample rate: give --fs"),
    };
    let stop = match &predictor {
        Predictor::Plant(p) if p.stops.enabled => Some(p.stops.angle),
        _ => None,
    };
    let max_angle = max_angle(&a.max_angle, stop)?;
    let unclipped = match &predictor {
        Predictor::Plant(p) => p.unclipped_input(),
        Predictor::Model(_) => None,
    };
    let u_max = a
        .u_max
        .unwrap_or_else(|| unclipped.map_or(DEVICE_U_MAX, |u| u.min(DEVICE_U_MAX)));
    let spec = DesignSpec {
        band: a.band,
        duration: a.duration,
        shape: match a.shape {
            ShapeArg::Multisine => Shape::Multisine,
            ShapeArg::Holds => Shape::Holds,
        },
        spectrum: match a.spectrum {
            SpectrumArg::Limited => Spectrum::Limited,
            SpectrumArg::Flat => Spectrum::Flat,
        },
        max_angle,
        u_max,
        slew_max: a.slew_max.unwrap_or(f64::INFINITY),
        fade: a.fade.unwrap_or(0.05 * a.duration),
        iterations: a.iterations,
        seed: a.seed,
    };
    let d = match &predictor {
        Predictor::Plant(p) => {
            let n = (a.duration * fs).round();
            // An absurd duration is refused by the design's own check before this is used.
            let freqs = if (1.0..=1e8).contains(&n) {
                lines(n as usize, fs, a.band).1
            } else {
                Vec::new()
            };
            let response = state_response(&p.gimbal, fs, &freqs, ANGLE_STATE);
            design(&spec, fs, Some(&response), &mut |u| {
                Ok(simulate(p, u, fs, 0)?.angle)
            })
        }
        Predictor::Model(m) => {
            let mut predicted = ModelAngle::new(m, fs);
            design(&spec, fs, None, &mut |u| predicted.angle(u))
        }
    }
    .with_context(|| format!("designing on {label}"))?;
    let t: Vec<f64> = (0..d.u.len()).map(|n| n as f64 / fs).collect();
    sysid_io::write_table(&a.output, &[("t", &t), ("u", &d.u)])?;
    let bound = match d.bound {
        Bound::Angle => "the angle envelope",
        Bound::Input => "the |u| limit",
        Bound::Slew => "the slew limit",
    };
    if a.json {
        let v = json!({
            "output": a.output.display().to_string(),
            "predictor": label,
            "samples": d.u.len(),
            "fs": fs,
            "max_angle": max_angle,
            "u_max": u_max,
            "stop_angle": stop,
            "spec": spec,
            "design": d,
        });
        outln!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    let (lo, hi) = a.band;
    let what = match spec.shape {
        Shape::Multisine => format!("a multisine of {} lines", d.lines),
        Shape::Holds => "random holds".into(),
    };
    outln!(
        "designed {what} in {lo}-{hi} Hz, {} samples at {fs} Hz ({} s), seed {}, on {label}",
        d.u.len(),
        a.duration,
        a.seed
    );
    let of_stop = stop
        .map(|s| {
            format!(
                " ({:.0} % of the stop angle {s} rad)",
                100.0 * d.peak_angle / s
            )
        })
        .unwrap_or_default();
    outln!(
        "predicted peak |angle| {:.5} rad{of_stop} at t = {:.3} s; the scale is set by {bound}",
        d.peak_angle,
        d.peak_angle_sample as f64 / fs
    );
    outln!(
        "band power {:.4e} V^2 ({:.1} % of the input's {:.4e} V^2); rms {:.4} V, peak {:.4} V of {u_max:.4} V allowed (crest factor {:.2}), largest slew {:.4} V/s",
        d.band_power,
        100.0 * d.band_power / d.power,
        d.power,
        d.power.sqrt(),
        d.peak_u,
        d.crest_factor,
        d.slew
    );
    outln!("written to {}", a.output.display());
    Ok(())
}

/// `--max-angle`: radians, or `PCT%` of the plant's stop angle.
fn max_angle(text: &str, stop: Option<f64>) -> Result<f64> {
    let value = |s: &str| {
        s.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && *v > 0.0)
            .with_context(|| format!("--max-angle {text}: expected a positive angle in rad or a percentage such as 50%"))
    };
    match text.strip_suffix('%') {
        Some(pct) => {
            let pct = value(pct)?;
            let Some(stop) = stop else {
                bail!("--max-angle {text}: a percentage needs a plant with travel stops; give the angle in rad");
            };
            Ok(pct / 100.0 * stop)
        }
        None => value(text),
    }
}
