//! `gimbal-sysid validate`: residual tests and k-step-ahead prediction curves.

use crate::data_args::{DataArgs, StartArgs};
use anyhow::{anyhow, Result};
use clap::Args;
use serde_json::{json, Value};
use std::path::PathBuf;
use sysid_core::stability::{self, Stability};
use sysid_core::validate::{self, HorizonScores, ResidualTests};
use sysid_core::{CoreError, Dataset, Mode, Model};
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
    /// independence_pass, residual_tests, kstep, stability).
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
        // A run that diverges leaves no residuals to test; the rest still reports.
        let (tests, diverged) = match validate::residuals(model, &started, mode, args.start.init) {
            Ok((first, residuals)) => {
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
                (tests, None)
            }
            Err(CoreError::Diverged { sample, .. }) => (Vec::new(), Some(sample)),
            Err(e) => return Err(at(e)),
        };
        let curve =
            validate::kstep_curve(model, &started, &args.horizons, args.start.init).map_err(at)?;
        let stability =
            stability::assess(model, ds, args.start.init, args.start.rest_start).map_err(at)?;
        if args.json {
            let mut v = to_json(&what, mode, ds, &tests, &curve);
            if let Some(n) = diverged {
                v["residuals_diverged_at"] = json!(n);
            }
            v["stability"] = json!(stability);
            outln!("{v}");
        } else {
            match diverged {
                Some(n) => outln!(
                    "residual tests of the {mode} residuals on {what}: none, the run diverged at sample {n}"
                ),
                None => print_tests(&what, mode, &tests),
            }
            print_curve(&what, model, ds, &curve);
            print_stability(&what, &stability, true);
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

/// The k-step table per output; a horizon whose simulation diverged says where.
fn print_curve(what: &str, model: &Model, ds: &Dataset, curve: &[(Mode, HorizonScores)]) {
    for (i, ch) in ds.outputs().iter().enumerate() {
        let scored = curve
            .iter()
            .find_map(|(_, m)| m.as_ref().ok())
            .map_or("no".into(), |m| m[i].samples.to_string());
        outln!(
            "k-step-ahead prediction on {what}, output {} ({scored} scored samples){}:",
            ch.name,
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
        for (mode, scores) in curve {
            match scores {
                Ok(metrics) => {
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
                Err(n) => outln!("  {:>9} diverged at sample {n}", horizon(*mode)),
            }
        }
    }
}

fn to_json(
    what: &str,
    mode: Mode,
    ds: &Dataset,
    tests: &[Test],
    curve: &[(Mode, HorizonScores)],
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
        .flat_map(|(m, scores)| {
            ds.outputs().iter().enumerate().map(move |(i, ch)| {
                let mut v = match scores {
                    Ok(metrics) => json!(metrics[i]),
                    Err(n) => json!({ "diverged_at": n }),
                };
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
        // No residuals (a diverged run) pass no test.
        "whiteness_pass": !tests.is_empty() && tests.iter().all(|t| t.result.whiteness_pass),
        "independence_pass": !tests.is_empty() && tests.iter().all(|t| t.result.independence_pass),
        "residual_tests": residual_tests,
        "kstep": kstep,
    })
}

/// The stability verdict of the free run on `what`, with the reasons in words; `evidence`
/// adds the numbers behind it (each start, the linearised recursion, each test response).
pub(crate) fn print_stability(what: &str, s: &Stability, evidence: bool) {
    outln!(
        "stability of the free run on {what}: {} ({})",
        s.verdict,
        s.reasons.join("; ")
    );
    if !evidence {
        return;
    }
    match &s.starts {
        Some(starts) => {
            outln!(
                "  free runs from nearby starts, scored from sample {}:",
                starts.scored_from
            );
            for r in &starts.runs {
                let how = if r.perturbation == 0.0 {
                    format!("window shifted by {} samples", r.shift)
                } else {
                    format!("initial outputs {:+.0} % of a std", 100.0 * r.perturbation)
                };
                let result = match (r.fit_pct, r.diverged_at) {
                    (Some(fit), _) => format!("fit {fit:.3} %"),
                    (None, Some(n)) => format!("diverged at sample {n}"),
                    (None, None) => "no figure".into(),
                };
                outln!("    {how:<34} {result}");
            }
        }
        None => outln!("  it starts from rest: no initial outputs to shift or perturb"),
    }
    match &s.linearised {
        Some(l) => outln!(
            "  linearised recursion, every {} samples ({} points): largest modulus {:.6} at sample {}, median {:.6}, above 1 on {:.1} %",
            l.stride,
            l.evaluated,
            l.max_modulus,
            l.at_sample,
            l.median_modulus,
            100.0 * l.share_above_one
        ),
        None => outln!("  no output feedback: no recursion to linearise"),
    }
    for r in &s.responses {
        let result = match r.diverged_at {
            Some(n) => format!("diverged at sample {n}"),
            None => format!(
                "peak {:.3} half-spans of the measured output{}",
                r.peak,
                if r.bounded { "" } else { " (unbounded)" }
            ),
        };
        outln!("  response to {:<20} {result}", r.input);
    }
}
