//! `gimbal-sysid validate`: residual tests and k-step-ahead prediction curves.

use crate::data_args::{DataArgs, StartArgs};
use anyhow::{anyhow, Result};
use clap::Args;
use serde_json::{json, Value};
use std::path::PathBuf;
use sysid_core::validate::{self, ResidualTests};
use sysid_core::{CoreError, Dataset, Metrics, Mode, Model};
use sysid_io::ModelFile;

#[derive(Args, Debug)]
pub struct ValidateArgs {
    /// Model file written by `gimbal-sysid train` or `gimbal-sysid physics`.
    #[arg(long, value_name = "FILE")]
    pub model: PathBuf,
    #[command(flatten)]
    pub data: DataArgs,
    /// Whose residuals are tested: one-step (prediction errors, the test of a predictor;
    /// default for networks), free-run (simulation errors, the test of an output-error
    /// model; default for physics models) or k-step:K.
    #[arg(long)]
    pub mode: Option<String>,
    /// Largest lag of the correlations: autocorrelation at 1..=LAGS, cross-correlation at
    /// -LAGS..=LAGS.
    #[arg(
        long,
        default_value_t = 25,
        value_name = "LAGS",
        allow_negative_numbers = true
    )]
    pub lags: usize,
    /// Prediction horizons of the k-step table, comma-separated; k = 1 and free run are
    /// always included.
    #[arg(
        long,
        value_delimiter = ',',
        default_values_t = [1, 2, 5, 10, 20, 50, 100],
        value_name = "K,..."
    )]
    pub horizons: Vec<usize>,
    #[command(flatten)]
    pub start: StartArgs,
    /// Print one JSON object per data file (keys data, mode, whiteness_pass,
    /// independence_pass, residual_tests, kstep).
    #[arg(long)]
    pub json: bool,
}

/// One residual test: the output whose residual and the input it is tested against.
struct Test<'a> {
    output: &'a str,
    input: &'a str,
    result: ResidualTests,
}

pub fn run(args: &ValidateArgs) -> Result<()> {
    let file = ModelFile::load(&args.model)?;
    let model = &file.model;
    let mode = match &args.mode {
        Some(m) => m.parse::<Mode>()?,
        None => residual_mode(model),
    };
    for record in args.data.load()? {
        let ds = &record.dataset;
        let what = record.path.display().to_string();
        let at = |e: CoreError| anyhow!("{what}: {e}");
        let started = args.start.prepare(model, ds);
        let (first, residuals) =
            validate::residuals(model, &started, mode, args.start.init).map_err(at)?;
        let mut tests = Vec::new();
        for (output, e) in ds.outputs().iter().zip(&residuals) {
            for input in ds.inputs() {
                tests.push(Test {
                    output: &output.name,
                    input: &input.name,
                    result: validate::residual_tests(e, &input.data[first..], args.lags)
                        .map_err(at)?,
                });
            }
        }
        let curve =
            validate::kstep_curve(model, &started, &args.horizons, args.start.init).map_err(at)?;
        if args.json {
            outln!("{}", to_json(&what, mode, ds, &tests, &curve));
        } else {
            print_tests(&what, mode, &tests);
            print_curve(&what, model, ds, &curve);
        }
    }
    Ok(())
}

/// Networks are tested as predictors (one-step residuals; a neural state-space model's
/// encoder is its observer); the models that start from rest have no predictor form, so
/// their simulation residuals are tested.
pub(crate) fn residual_mode(model: &Model) -> Mode {
    if model.starts_at_rest() {
        Mode::FreeRun
    } else {
        Mode::OneStep
    }
}

fn verdict(pass: bool) -> &'static str {
    if pass {
        "PASS"
    } else {
        "FAIL"
    }
}

fn lag_list<T: ToString>(lags: &[T]) -> String {
    if lags.is_empty() {
        return "none".into();
    }
    lags.iter().map(T::to_string).collect::<Vec<_>>().join(", ")
}

/// The verdicts and the lags outside the bands. Whiteness depends on the output only, so it
/// is printed once per output.
fn print_tests(what: &str, mode: Mode, tests: &[Test]) {
    let t0 = &tests[0].result;
    outln!(
        "residual tests of the {mode} residuals on {what} ({} residuals, lags up to {}, \
         99% band +-{:.4}):",
        t0.samples,
        t0.max_lag,
        t0.band
    );
    let mut last_output = None;
    for t in tests {
        let r = &t.result;
        if last_output != Some(t.output) {
            last_output = Some(t.output);
            outln!(
                "  output {}: whiteness {} (Ljung-Box Q {:.2}, 99% limit {:.2}, {} dof); \
                 autocorrelation outside the band at lags: {}",
                t.output,
                verdict(r.whiteness_pass),
                r.ljung_box_q,
                r.ljung_box_limit,
                r.max_lag,
                lag_list(&r.autocorr_outside)
            );
        }
        outln!(
            "  output {} vs input {}: independence {} (S {:.2}, 99% limit {:.2}, {} dof); \
             cross-correlation outside the band at lags: {}",
            t.output,
            t.input,
            verdict(r.independence_pass),
            r.cross_s,
            r.cross_limit,
            2 * r.max_lag + 1,
            lag_list(&r.crosscorr_outside)
        );
    }
}

/// The horizon as a table cell: k, or `free-run`.
fn horizon(mode: Mode) -> String {
    match mode {
        Mode::OneStep => "1".into(),
        Mode::KStep(k) => k.to_string(),
        Mode::FreeRun => "free-run".into(),
    }
}

/// The k-step table per output.
fn print_curve(what: &str, model: &Model, ds: &Dataset, curve: &[(Mode, Vec<Metrics>)]) {
    for (i, ch) in ds.outputs().iter().enumerate() {
        outln!(
            "k-step-ahead prediction on {what}, output {} ({} scored samples){}:",
            ch.name,
            curve[0].1[i].samples,
            if model.starts_at_rest() {
                " (a model that starts from rest simulates at every horizon)"
            } else {
                ""
            }
        );
        outln!(
            "  {:>9} {:>14} {:>14} {:>12} {:>9}",
            "k",
            "MSE",
            "RMSE",
            "R2 (thesis)",
            "fit %"
        );
        for (mode, metrics) in curve {
            let m = &metrics[i];
            outln!(
                "  {:>9} {:>14.6e} {:>14.6e} {:>12.6} {:>9.3}",
                horizon(*mode),
                m.mse,
                m.rmse,
                m.r2,
                m.fit_pct
            );
        }
    }
}

fn to_json(
    what: &str,
    mode: Mode,
    ds: &Dataset,
    tests: &[Test],
    curve: &[(Mode, Vec<Metrics>)],
) -> Value {
    let residual_tests: Vec<Value> = tests
        .iter()
        .map(|t| {
            let mut v = json!(t.result);
            v["output"] = json!(t.output);
            v["input"] = json!(t.input);
            v
        })
        .collect();
    let kstep: Vec<Value> = curve
        .iter()
        .flat_map(|(m, metrics)| {
            ds.outputs().iter().zip(metrics).map(move |(ch, met)| {
                let mut v = json!(met);
                v["mode"] = json!(m.to_string());
                v["k"] = match m {
                    Mode::OneStep => json!(1),
                    Mode::KStep(k) => json!(k),
                    Mode::FreeRun => Value::Null,
                };
                v["output"] = json!(ch.name);
                v
            })
        })
        .collect();
    json!({
        "data": what,
        "mode": mode.to_string(),
        "whiteness_pass": tests.iter().all(|t| t.result.whiteness_pass),
        "independence_pass": tests.iter().all(|t| t.result.independence_pass),
        "residual_tests": residual_tests,
        "kstep": kstep,
    })
}
