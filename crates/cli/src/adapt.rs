//! `gimbal-sysid adapt`: a trained model adapts to a record sample by sample, as it would
//! on the device ([`sysid_core::adapt`]).

use crate::data_args::{check_output_path, DataArgs};
use anyhow::{ensure, Context, Result};
use clap::{Args, ValueEnum};
use serde_json::json;
use std::path::PathBuf;
use sysid_core::adapt::{self, AdaptSettings, Method};
use sysid_core::gimbal::FitParam;
use sysid_io::ModelFile;

#[derive(Args, Debug)]
pub struct AdaptArgs {
    /// The model file.
    #[arg(long, value_name = "FILE")]
    pub model: PathBuf,
    #[command(flatten)]
    pub data: DataArgs,
    /// rls (a network's output layer), ekf (a physics or hybrid model's state and physical
    /// parameters) or lm-window (Levenberg-Marquardt on a sliding window, any of them).
    #[arg(long, value_enum)]
    pub method: MethodArg,
    #[command(flatten)]
    pub filter: FilterArgs,
    /// Samples of the sliding window (lm-window) and of the noise estimate (ekf).
    #[arg(long, value_name = "N", default_value_t = AdaptSettings::default().window)]
    pub window: usize,
    /// Samples between two window fits (lm-window).
    #[arg(long, value_name = "N", default_value_t = AdaptSettings::default().every)]
    pub every: usize,
    /// LM iterations per window fit (lm-window).
    #[arg(long, value_name = "N", default_value_t = AdaptSettings::default().iterations)]
    pub iterations: usize,
    /// Horizon (samples) of the short-horizon prediction; default 25 (10 ms at 2500 Hz).
    #[arg(long, value_name = "K", default_value_t = 25)]
    pub horizon: usize,
    /// Length (s) of the windows the errors are reported over.
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    pub report_every: f64,
    /// Write the predictions (CSV or .xlsx): t, the inputs, the measured outputs, the adapted
    /// model's one-step (NAME_hat) and short-horizon (NAME_hat_K) outputs, and the frozen
    /// model's (NAME_frozen).
    #[arg(long, value_name = "FILE")]
    pub predictions: Option<PathBuf>,
    /// Save the adapted model (as it is at the end of the record).
    #[arg(short = 'o', long = "out", value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Print the errors per window and the parameter trajectories as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// The settings the on-device update carries (`adapt` and `export --adapt` share them).
#[derive(Args, Debug)]
pub struct FilterArgs {
    /// Forgetting factor in (0, 1]: information older than 1/(1-F) samples fades (rls, ekf).
    #[arg(long, value_name = "F", default_value_t = AdaptSettings::default().forgetting)]
    pub forgetting: f64,
    /// The physical parameters to adapt (ekf, lm-window): inertia (j), damping (c),
    /// torque-constant (k), spring (ks), bias, gyro-wn (wn), gyro-q (q); default j.
    #[arg(long, value_delimiter = ',', value_name = "LIST")]
    pub params: Vec<FitParam>,
    /// Measurement noise standard deviation in the output's units (ekf); default the frozen
    /// model's RMS error over the first window.
    #[arg(long, value_name = "SD")]
    pub noise: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MethodArg {
    Rls,
    Ekf,
    LmWindow,
}

impl From<MethodArg> for Method {
    fn from(m: MethodArg) -> Self {
        match m {
            MethodArg::Rls => Method::Rls,
            MethodArg::Ekf => Method::Ekf,
            MethodArg::LmWindow => Method::LmWindow,
        }
    }
}

impl FilterArgs {
    /// The settings of `method` with these flags (the sliding window's at their defaults).
    pub fn settings(&self, method: MethodArg) -> AdaptSettings {
        let defaults = AdaptSettings::default();
        AdaptSettings {
            method: method.into(),
            forgetting: self.forgetting,
            params: if self.params.is_empty() {
                defaults.params
            } else {
                self.params.clone()
            },
            noise: self.noise,
            ..defaults
        }
    }
}

impl AdaptArgs {
    fn settings(&self) -> AdaptSettings {
        AdaptSettings {
            window: self.window,
            every: self.every,
            iterations: self.iterations,
            ..self.filter.settings(self.method)
        }
    }
}

pub fn run(a: &AdaptArgs) -> Result<()> {
    ensure!(a.data.data.len() == 1, "adapt takes a single --data file");
    ensure!(a.horizon >= 1, "--horizon: must be at least 1 sample");
    ensure!(
        a.report_every.is_finite() && a.report_every > 0.0,
        "--report-every: must be a positive number of seconds"
    );
    for path in [&a.predictions, &a.out].into_iter().flatten() {
        check_output_path(path, &[a.data.data[0].as_path(), a.model.as_path()])?;
    }
    if let Some(path) = &a.predictions {
        sysid_io::check_table_path(path)?;
    }
    let file = ModelFile::load(&a.model)?;
    let record = a.data.load()?.remove(0);
    let ds = &record.dataset;
    let mut settings = a.settings();
    let estimated = settings.method == Method::Ekf && settings.noise.is_none();
    if estimated {
        settings.noise = Some(adapt::noise_estimate(&file.model, ds, settings.window)?);
    }
    let mut adapter = adapt::adapter(&file.model, &settings, ds.fs(), ds)
        .with_context(|| a.model.display().to_string())?;
    let stride = ((a.report_every * ds.fs()).round() as usize).max(1);
    let result = adapt::run(adapter.as_mut(), ds, Some(a.horizon), stride);
    let frozen = file
        .model
        .predict(ds, file.model.default_mode(), 0)
        .map(|p| p.outputs)
        .ok();
    let measured = &ds.outputs()[0].data;
    let (horizon, ahead) = result.ahead.as_ref().expect("a horizon was asked for");
    let from = result.first + horizon;
    let errors = |p: &[f64]| adapt::window_rms(measured, p, from, stride);
    let one = errors(&result.one_step[0]);
    let short = errors(&ahead[0]);
    let frozen_errors = frozen.as_ref().map(|f| errors(&f[0]));
    if let Some(path) = &a.predictions {
        write_predictions(path, ds, &result, frozen.as_deref())?;
    }
    let adapted = adapter.model()?;
    if let Some(path) = &a.out {
        let mut out = file.clone();
        out.model = adapted;
        out.save(path)?;
    }
    let value_at = |sample: usize| {
        result
            .trajectory
            .iter()
            .rev()
            .find(|(s, _)| *s <= sample)
            .map(|(_, v)| v.clone())
            .unwrap_or_default()
    };
    let fs = ds.fs();
    if a.json {
        let windows: Vec<_> = one
            .iter()
            .zip(&short)
            .enumerate()
            .map(|(i, ((s, e1), (_, ek)))| {
                json!({
                    "start_s": *s as f64 / fs,
                    "end_s": (*s + stride) as f64 / fs,
                    "one_step_rmse": e1,
                    "ahead_rmse": ek,
                    "frozen_rmse": frozen_errors.as_ref().map(|f| f[i].1),
                    "params": value_at(s + stride),
                })
            })
            .collect();
        let trajectory: serde_json::Map<_, _> = std::iter::once((
            "t".to_string(),
            json!(result
                .trajectory
                .iter()
                .map(|(s, _)| *s as f64 / fs)
                .collect::<Vec<_>>()),
        ))
        .chain(result.names.iter().enumerate().map(|(k, name)| {
            (
                name.clone(),
                json!(result
                    .trajectory
                    .iter()
                    .map(|(_, v)| v[k])
                    .collect::<Vec<_>>()),
            )
        }))
        .collect();
        outln!(
            "{}",
            json!({
                "method": settings.method.name(),
                "data": record.path.display().to_string(),
                "horizon": horizon,
                "params": result.names,
                "windows": windows,
                "trajectory": trajectory,
                "guard_events": result.guard_events,
                "noise": settings.noise,
            })
        );
        return Ok(());
    }
    outln!(
        "{}: {} on {} ({} samples), errors (RMS) over windows of {} s; short horizon {} samples",
        a.model.display(),
        settings.method.name(),
        record.path.display(),
        ds.len(),
        a.report_every,
        horizon
    );
    if let Some(sd) = settings.noise {
        let how = if estimated {
            format!(
                " (the frozen model's RMS error over the first {} samples)",
                settings.window
            )
        } else {
            String::new()
        };
        outln!("measurement noise sd {sd:.4e}{how}");
    }
    let shown: Vec<&String> = result.names.iter().take(6).collect();
    outln!(
        "{:>9} {:>11} {:>11} {:>11}  {}",
        "t (s)",
        "one-step",
        format!("{horizon}-step"),
        "frozen",
        shown.iter().map(|n| format!("{n:>12}")).collect::<String>()
    );
    for (i, ((s, e1), (_, ek))) in one.iter().zip(&short).enumerate() {
        let frozen = frozen_errors
            .as_ref()
            .map_or("-".to_string(), |f| format!("{:.4e}", f[i].1));
        let values = value_at(s + stride);
        outln!(
            "{:>9.2} {:>11.4e} {:>11.4e} {:>11}  {}",
            (*s + stride) as f64 / fs,
            e1,
            ek,
            frozen,
            values
                .iter()
                .take(shown.len())
                .map(|v| format!("{v:>12.5e}"))
                .collect::<String>()
        );
    }
    if result.guard_events > 0 {
        outln!(
            "guards acted {} times (a state reset, or a step refused)",
            result.guard_events
        );
    }
    Ok(())
}

fn write_predictions(
    path: &std::path::Path,
    ds: &sysid_core::Dataset,
    result: &adapt::Adaptation,
    frozen: Option<&[Vec<f64>]>,
) -> Result<()> {
    let t: Vec<f64> = (0..ds.len()).map(|n| n as f64 / ds.fs()).collect();
    let (k, ahead) = result.ahead.as_ref().expect("a horizon was asked for");
    let mut names = Vec::new();
    for c in ds.outputs() {
        names.push(format!("{}_hat", c.name));
        names.push(format!("{}_hat_{k}", c.name));
        names.push(format!("{}_frozen", c.name));
    }
    let mut cols: Vec<(&str, &[f64])> = vec![("t", &t)];
    cols.extend(
        ds.inputs()
            .iter()
            .chain(ds.outputs())
            .map(|c| (c.name.as_str(), &c.data[..])),
    );
    for (ch, names) in names.chunks(3).enumerate() {
        cols.push((&names[0], &result.one_step[ch]));
        cols.push((&names[1], &ahead[ch]));
        if let Some(f) = frozen {
            cols.push((&names[2], &f[ch]));
        }
    }
    sysid_io::write_table(path, &cols)?;
    Ok(())
}
