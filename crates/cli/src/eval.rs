//! `gimbal-sysid eval`.

use crate::data_args::{check_output_path, DataArgs, StartArgs};
use crate::plot::model_name;
use anyhow::Result;
use clap::Args;
use serde_json::json;
use std::path::PathBuf;
use sysid_core::{CoreError, Dataset, Metrics, Mode, Prediction};
use sysid_io::ModelFile;
use sysid_study::figures;

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Model file written by `gimbal-sysid train`.
    #[arg(long, value_name = "FILE")]
    pub model: PathBuf,
    #[command(flatten)]
    pub data: DataArgs,
    /// one-step (measured past outputs fed in), k-step:K (K-step-ahead prediction) or
    /// free-run (simulation: only the model's own outputs fed back). Default: free-run for
    /// narx, one-step otherwise.
    #[arg(long)]
    pub mode: Option<String>,
    #[command(flatten)]
    pub start: StartArgs,
    /// Also write the predictions (CSV or .xlsx): t, the inputs, the measured outputs and the
    /// model's outputs as NAME_hat (the initial samples hold the measured values). One
    /// --data file only.
    #[arg(long, value_name = "FILE")]
    pub predictions: Option<PathBuf>,
    /// Also write a figure (.png or .svg) of the measured output vs the model's. One --data
    /// file only.
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Print the metrics as one JSON object (keys mse, rmse, error_pct, r2, r2_det,
    /// fit_pct, mode, samples; per output under `outputs` for several outputs).
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &EvalArgs) -> Result<()> {
    let result = evaluate(args);
    if let (true, Err(e)) = (args.json, &result) {
        // Scripts read stdout: the failure as JSON there too (the message also goes to
        // stderr, and the exit status is non-zero).
        outln!("{}", json!({ "error": error_json(e) }));
    }
    result
}

/// What kind of failure `e` is, its whole message, and for a diverged simulation the sample.
fn error_json(e: &anyhow::Error) -> serde_json::Value {
    let core = e.chain().find_map(|c| c.downcast_ref::<CoreError>());
    let kind = match core {
        Some(CoreError::Diverged { .. }) => "diverged",
        Some(CoreError::Numerical(_)) => "numerical",
        Some(CoreError::InvalidSetting { .. }) => "setting",
        Some(CoreError::InvalidData(_)) => "data",
        None if e.chain().any(|c| c.is::<sysid_io::IoError>()) => "file",
        None => "error",
    };
    let mut error = json!({ "kind": kind, "message": crate::message(e) });
    if let Some(CoreError::Diverged { sample, .. }) = core {
        error["sample"] = json!(sample);
    }
    error
}

fn evaluate(args: &EvalArgs) -> Result<()> {
    let file = ModelFile::load(&args.model)?;
    let model = &file.model;
    let mode = match &args.mode {
        Some(m) => m.parse::<Mode>()?,
        None => model.default_mode(),
    };
    for (flag, path) in [("--predictions", &args.predictions), ("--plot", &args.plot)] {
        if let Some(path) = path {
            anyhow::ensure!(
                args.data.data.len() == 1,
                "{flag} takes a single --data file"
            );
            let mut inputs: Vec<&std::path::Path> =
                args.data.data.iter().map(|p| p.as_path()).collect();
            inputs.push(&args.model);
            check_output_path(path, &inputs)?;
        }
    }
    if let Some(path) = &args.predictions {
        sysid_io::check_table_path(path)?;
    }
    for record in args.data.load()? {
        let ds = &record.dataset;
        let pred = match model.predict(&args.start.prepare(model, ds), mode, args.start.init) {
            Ok(pred) => pred,
            Err(e) => {
                if let (CoreError::Diverged { sample, partial }, Some(path)) =
                    (&e, &args.predictions)
                {
                    // What the model did before it left the bounds is the clue to why.
                    write_predictions(path, ds, partial)?;
                    eprintln!(
                        "note: the predictions up to the divergence (samples 0..{sample}) are in {}",
                        path.display()
                    );
                }
                return Err(anyhow::Error::new(e).context(record.path.display().to_string()));
            }
        };
        let metrics = pred.metrics(ds);
        if let Some(path) = &args.predictions {
            write_predictions(path, ds, &pred)?;
        }
        if let Some(path) = &args.plot {
            let name = model_name(&args.model);
            figures::overlay(
                path,
                &format!("{}: measured vs {name}", ds.name()),
                ds,
                &[(&format!("{name} ({mode})"), &pred)],
                None,
            )?;
        }
        if args.json {
            outln!(
                "{}",
                to_json(mode, ds, &metrics, &record.path.display().to_string())
            );
        } else {
            print_metrics(&record.path.display().to_string(), mode, ds, &metrics);
        }
    }
    Ok(())
}

/// Writes the record's columns beside the prediction's, over the samples the prediction has
/// (all of them, or those before a divergence).
fn write_predictions(path: &std::path::Path, ds: &Dataset, pred: &Prediction) -> Result<()> {
    let rows = pred.outputs[0].len();
    let t: Vec<f64> = (0..rows).map(|n| n as f64 / ds.fs()).collect();
    let hats: Vec<String> = ds
        .outputs()
        .iter()
        .map(|c| format!("{}_hat", c.name))
        .collect();
    let mut cols: Vec<(&str, &[f64])> = vec![("t", &t)];
    cols.extend(
        ds.inputs()
            .iter()
            .chain(ds.outputs())
            .map(|c| (c.name.as_str(), &c.data[..rows])),
    );
    cols.extend(
        hats.iter()
            .zip(&pred.outputs)
            .map(|(h, o)| (h.as_str(), &o[..])),
    );
    sysid_io::write_table(path, &cols)?;
    Ok(())
}

fn metrics_json(m: &Metrics) -> serde_json::Map<String, serde_json::Value> {
    let mut o = serde_json::Map::new();
    for (k, v) in [
        ("mse", m.mse),
        ("rmse", m.rmse),
        ("error_pct", m.error_pct),
        ("r2", m.r2),
        ("r2_det", m.r2_det),
        ("fit_pct", m.fit_pct),
    ] {
        o.insert(k.into(), json!(v));
    }
    o.insert("samples".into(), json!(m.samples));
    o
}

/// One object: the first output's figures at the top level (the whole answer for SISO),
/// every output's under `outputs`.
fn to_json(mode: Mode, ds: &Dataset, metrics: &[Metrics], data: &str) -> serde_json::Value {
    let mut top = metrics_json(&metrics[0]);
    top.insert("mode".into(), json!(mode.to_string()));
    top.insert("data".into(), json!(data));
    let outputs: Vec<_> = ds
        .outputs()
        .iter()
        .zip(metrics)
        .map(|(ch, m)| {
            let mut o = metrics_json(m);
            o.insert("output".into(), json!(ch.name));
            serde_json::Value::Object(o)
        })
        .collect();
    top.insert("outputs".into(), json!(outputs));
    serde_json::Value::Object(top)
}

/// Prints the figures of each output, saying which mode and data they are for.
pub fn print_metrics(what: &str, mode: Mode, ds: &Dataset, metrics: &[Metrics]) {
    for (ch, m) in ds.outputs().iter().zip(metrics) {
        let (unit, unit2) = match ch.unit.as_str() {
            "" => (String::new(), String::new()),
            u => (format!(" {u}"), format!(" ({u})^2")),
        };
        outln!(
            "{mode} on {what}, output {} ({} scored samples): MSE {:.6e}{unit2}  RMSE {:.6e}{unit}  \
             error {:.4}%  R2 (thesis, squared correlation) {:.6}  R2 (1-SSE/SST) {:.6}  fit {:.3}%",
            ch.name, m.samples, m.mse, m.rmse, m.error_pct, m.r2, m.r2_det, m.fit_pct
        );
    }
}
