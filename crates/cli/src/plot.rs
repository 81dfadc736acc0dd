//! `gimbal-sysid plot`: figures of a record, of models on it and of training runs.

use crate::data_args::{check_output_path, DataArgs, Record, StartArgs};
use crate::validate::residual_mode;
use anyhow::{anyhow, bail, Context, Result};
use clap::{Args, Subcommand};
use std::path::{Path, PathBuf};
use sysid_core::{Mode, Model, Prediction};
use sysid_io::ModelFile;
use sysid_study::figures::{self, ModelResponse};

#[derive(Args, Debug)]
pub struct PlotArgs {
    #[command(subcommand)]
    pub kind: PlotKind,
}

#[derive(Subcommand, Debug)]
pub enum PlotKind {
    /// Input and output vs time.
    Time(TimeArgs),
    /// The output (training target) against the input.
    TargetVsInput(DataPlot),
    /// Single-sided amplitude spectra of input and output.
    Spectrum(DataPlot),
    /// Training MSE vs epoch from a model file's trial records, or a physics fit's record.
    Training(TrainingArgs),
    /// Measured output vs each model's output.
    Overlay(OverlayArgs),
    /// Bode diagram: the response estimated from the data vs each model's.
    Bode(BodeArgs),
    /// Residual autocorrelation and input-residual cross-correlation with the 99 % band.
    Residuals(ResidualArgs),
}

/// Where the figure goes.
#[derive(Args, Debug)]
pub struct Output {
    /// Figure file; .png or .svg picks the format.
    #[arg(short, long, value_name = "FILE.png|FILE.svg")]
    pub output: PathBuf,
}

#[derive(Args, Debug)]
pub struct DataPlot {
    #[command(flatten)]
    pub data: DataArgs,
    #[command(flatten)]
    pub out: Output,
}

#[derive(Args, Debug)]
pub struct TimeArgs {
    #[command(flatten)]
    pub data: DataArgs,
    /// Also show the window T0:T1 (s, from the record's start) magnified beside each panel.
    #[arg(long, value_name = "T0:T1")]
    pub zoom: Option<String>,
    #[command(flatten)]
    pub out: Output,
}

#[derive(Args, Debug)]
pub struct TrainingArgs {
    /// Model file written by `train` (trial records) or `physics fit` (the fit's record).
    #[arg(long, value_name = "FILE")]
    pub model: PathBuf,
    #[command(flatten)]
    pub out: Output,
}

#[derive(Args, Debug)]
pub struct OverlayArgs {
    #[command(flatten)]
    pub data: DataArgs,
    /// Model file (network or physics); repeat for several models on one figure.
    #[arg(long, value_name = "FILE", required = true)]
    pub model: Vec<PathBuf>,
    /// one-step, k-step:K or free-run, for every model. Default: each model's own (free-run
    /// for narx and physics models, one-step otherwise); the legend says which.
    #[arg(long)]
    pub mode: Option<String>,
    #[command(flatten)]
    pub start: StartArgs,
    /// Also show the window T0:T1 (s) magnified beside the full record.
    #[arg(long, value_name = "T0:T1")]
    pub zoom: Option<String>,
    #[command(flatten)]
    pub out: Output,
}

#[derive(Args, Debug)]
pub struct BodeArgs {
    #[command(flatten)]
    pub data: DataArgs,
    /// Model file; repeat for several. A physics model shows its exact response, a network
    /// the response estimated from its free-run simulation on the data's input.
    #[arg(long, value_name = "FILE")]
    pub model: Vec<PathBuf>,
    /// Welch segment length (samples); default the largest power of two up to a quarter of
    /// the record. Longer segments resolve finer frequencies but average fewer segments, so
    /// the estimate is noisier.
    #[arg(long, value_name = "SAMPLES")]
    pub segment: Option<usize>,
    /// Highest frequency drawn (Hz), e.g. the top of the band the input excites; default the
    /// Nyquist rate.
    #[arg(long, value_name = "HZ", allow_negative_numbers = true, value_parser = crate::data_args::hertz)]
    pub max_freq: Option<f64>,
    #[command(flatten)]
    pub start: StartArgs,
    #[command(flatten)]
    pub out: Output,
}

#[derive(Args, Debug)]
pub struct ResidualArgs {
    #[command(flatten)]
    pub data: DataArgs,
    /// Model file (network or physics).
    #[arg(long, value_name = "FILE")]
    pub model: PathBuf,
    /// Whose residuals: one-step (default for networks), free-run (default for physics
    /// models) or k-step:K.
    #[arg(long)]
    pub mode: Option<String>,
    /// Largest lag of the correlations.
    #[arg(long, default_value_t = 25, value_name = "LAGS")]
    pub lags: usize,
    #[command(flatten)]
    pub start: StartArgs,
    #[command(flatten)]
    pub out: Output,
}

pub fn run(args: &PlotArgs) -> Result<()> {
    match &args.kind {
        PlotKind::Time(a) => {
            let path = output(&a.out)?;
            let record = one_record(&a.data)?;
            let zoom = a.zoom.as_deref().map(parse_window).transpose()?;
            figures::time_io(path, &record.dataset, zoom)
        }
        PlotKind::TargetVsInput(a) => {
            let path = output(&a.out)?;
            figures::target_vs_input(path, &one_record(&a.data)?.dataset)
        }
        PlotKind::Spectrum(a) => {
            let path = output(&a.out)?;
            figures::spectra(path, &one_record(&a.data)?.dataset)
        }
        PlotKind::Training(a) => training(a),
        PlotKind::Overlay(a) => overlay(a),
        PlotKind::Bode(a) => bode(a),
        PlotKind::Residuals(a) => residuals(a),
    }
}

/// The figure's path, checked before any work.
fn output(out: &Output) -> Result<&Path> {
    check_output_path(&out.output, &[])?;
    Ok(&out.output)
}

fn one_record(data: &DataArgs) -> Result<Record> {
    anyhow::ensure!(data.data.len() == 1, "plot takes a single --data file");
    Ok(data.load()?.remove(0))
}

/// `T0:T1` in seconds.
fn parse_window(text: &str) -> Result<(f64, f64)> {
    let bad = || anyhow!("--zoom `{text}`: expected T0:T1 in seconds, e.g. 2:3.5");
    let (a, b) = text.split_once(':').ok_or_else(bad)?;
    let (a, b): (f64, f64) = (
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    );
    anyhow::ensure!(
        a.is_finite() && b.is_finite() && a < b,
        "--zoom `{text}`: T0 must be below T1"
    );
    Ok((a, b))
}

/// The name a model goes by in a legend: its file's stem.
pub fn model_name(path: &Path) -> String {
    path.file_stem().map_or_else(
        || path.display().to_string(),
        |s| s.to_string_lossy().into(),
    )
}

fn training(a: &TrainingArgs) -> Result<()> {
    let path = output(&a.out)?;
    let file = ModelFile::load(&a.model)?;
    let name = model_name(&a.model);
    let what = || a.model.display().to_string();
    let Some(p) = &file.provenance else {
        bail!("{}: the model file holds no training record", what());
    };
    figures::training(
        path,
        &format!("training of {name} (best: trial {})", p.best + 1),
        &p.trials,
        p.settings.mse_unit(),
    )
    .with_context(what)
}

/// Loads each model file.
fn load_models(paths: &[PathBuf]) -> Result<Vec<(String, Model)>> {
    paths
        .iter()
        .map(|p| Ok((model_name(p), ModelFile::load(p)?.model)))
        .collect()
}

/// `model`'s prediction on `record` in `mode`, started as `start` says; errors name the files.
fn predict(
    model: &Model,
    model_path: &Path,
    record: &Record,
    mode: Mode,
    start: &StartArgs,
) -> Result<Prediction> {
    model
        .predict(&start.prepare(model, &record.dataset), mode, start.init)
        .map_err(|e| anyhow!("{} on {}: {e}", model_path.display(), record.path.display()))
}

fn overlay(a: &OverlayArgs) -> Result<()> {
    let path = output(&a.out)?;
    let record = one_record(&a.data)?;
    let mode = a.mode.as_deref().map(str::parse::<Mode>).transpose()?;
    let zoom = a.zoom.as_deref().map(parse_window).transpose()?;
    let mut runs = Vec::new();
    for ((name, model), file) in load_models(&a.model)?.iter().zip(&a.model) {
        let mode = mode.unwrap_or_else(|| model.default_mode());
        let pred = predict(model, file, &record, mode, &a.start)?;
        runs.push((format!("{name} ({mode})"), pred));
    }
    let lines: Vec<(&str, &Prediction)> = runs.iter().map(|(l, p)| (l.as_str(), p)).collect();
    let ds = &record.dataset;
    figures::overlay(
        path,
        &format!("{}: measured vs model output", ds.name()),
        ds,
        &lines,
        zoom,
    )
}

fn bode(a: &BodeArgs) -> Result<()> {
    let path = output(&a.out)?;
    let record = one_record(&a.data)?;
    let ds = &record.dataset;
    let (mut labels, mut responses) = (Vec::new(), Vec::new());
    for ((name, model), file) in load_models(&a.model)?.iter().zip(&a.model) {
        let started = a.start.prepare(model, ds);
        let r = ModelResponse::of(model, &started, a.start.init)
            .map_err(|e| anyhow!("{} on {}: {e}", file.display(), record.path.display()))?;
        labels.push(match r {
            ModelResponse::Exact(_) => format!("{name} (exact)"),
            ModelResponse::Simulated(_) => format!("{name} (free-run, H1 estimate)"),
        });
        responses.push(r);
    }
    let models: Vec<(&str, ModelResponse)> =
        labels.iter().map(String::as_str).zip(responses).collect();
    figures::bode(
        path,
        &format!("{}: frequency response, input to output", ds.name()),
        ds,
        &models,
        figures::BodeOptions {
            segment: a.segment,
            max_hz: a.max_freq,
        },
    )
    .with_context(|| record.path.display().to_string())
}

fn residuals(a: &ResidualArgs) -> Result<()> {
    let path = output(&a.out)?;
    let record = one_record(&a.data)?;
    let model = ModelFile::load(&a.model)?.model;
    let mode = match &a.mode {
        Some(m) => m.parse::<Mode>()?,
        None => residual_mode(&model),
    };
    let pred = predict(&model, &a.model, &record, mode, &a.start)?;
    let ds = &record.dataset;
    figures::residual_correlation(
        path,
        &format!(
            "{}: residual tests of {} ({mode} residuals, 99 % band)",
            ds.name(),
            model_name(&a.model)
        ),
        ds,
        &pred,
        a.lags,
    )
    .with_context(|| record.path.display().to_string())
}
