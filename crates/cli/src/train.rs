//! `gimbal-sysid train`.

use crate::data_args::{check_output_path, DataArgs, Record};
use crate::eval::print_metrics;
use crate::progress::TrainBar;
use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;
use sysid_core::narx::parse_lags;
use sysid_core::narx::{self, FreeRunStart, TrainMode, TrainSettings};
use sysid_core::optim::{
    Algorithm, Damping, GdmSettings, LmSettings, RpropSettings, StopRules, TrialReport,
};
use sysid_core::{Activation, Mode, StructureKind};
use sysid_io::{ModelFile, Training};

#[derive(Args, Debug)]
pub struct TrainArgs {
    #[command(flatten)]
    pub data: DataArgs,
    /// Model structure: ff (static), ftdnn (tapped delays on the input), narx (parallel: own
    /// outputs fed back when run), narx-sp (series-parallel: measured outputs fed in).
    /// See --mode for which error they are trained on. Or a state model, always trained on
    /// the free-run error: hybrid (the thesis's physics model with a network torque in its
    /// torque balance; one input in V, one rate output in rad/s, records starting at rest)
    /// or neural-ss (a neural state-space model with an encoder of its initial state).
    #[arg(long, default_value = "narx-sp")]
    pub structure: String,
    /// Hidden layer sizes (neurons), comma-separated for several layers, e.g. 5 or 10,5;
    /// `none` for no hidden layer (with the default linear output: a linear ARX model, or an
    /// output-error model in free-run mode). Default: 2, and 8 for hybrid and neural-ss.
    #[arg(long, value_name = "N[,N...]", allow_hyphen_values = true)]
    pub hidden: Option<String>,
    #[command(flatten)]
    pub state: crate::train_state::StateArgs,
    /// Input delays (samples): a count d (lags 0..=d, MATLAB's 0:d) or a list such as 0,2,4
    /// or 1:3. Default: 0 for ff, 2 otherwise.
    #[arg(long, value_name = "D|LIST", allow_hyphen_values = true)]
    pub input_delays: Option<String>,
    /// Output delays (samples): a count d (lags 1..=d) or a list. Default: 2 for narx and
    /// narx-sp, none for ff and ftdnn.
    #[arg(long, value_name = "D|LIST", allow_hyphen_values = true)]
    pub output_delays: Option<String>,
    /// Activation per layer (hidden layers, then output): linear, logsig or tanh.
    /// Default: tanh for hidden layers, linear output.
    #[arg(long, value_delimiter = ',', value_name = "ACT[,ACT...]")]
    pub activations: Vec<String>,
    /// Training algorithm: lm (Levenberg-Marquardt, MATLAB trainlm), gdm (batch gradient
    /// descent with momentum, traingdm), gdm-seq (the same, updated after every sample,
    /// learngdm) or rprop (resilient backpropagation, trainrp).
    #[arg(long, default_value = "lm")]
    pub algorithm: String,
    /// Error to minimise: one-step (series-parallel, measured outputs fed in) or free-run
    /// (parallel: the simulation error, own outputs fed back, exact recurrent Jacobian;
    /// narx and narx-sp only; see --start for where each trial starts).
    #[arg(long, default_value = "one-step", value_parser = ["one-step", "free-run"])]
    pub mode: String,
    /// Free-run mode: simulation horizons (samples), trained in turn on windows that start
    /// from measured outputs, before the full records, e.g. 50,200,1000.
    #[arg(long, value_delimiter = ',', value_name = "N[,N...]")]
    pub horizons: Vec<usize>,
    /// Free-run mode: start from each trial's one-step fit (one-step), or from a linear
    /// output-error model with the same delays, fitted once and embedded in the network's
    /// near-linear region (linear; one tanh or logsig hidden layer). Default: linear where
    /// the network allows it, else one-step.
    #[arg(long, value_parser = ["one-step", "linear"])]
    pub start: Option<String>,
    /// Free-run mode: the records start at rest (as the twin's data sets), so each full
    /// simulation starts from the mean of its first max-lag outputs rather than from each
    /// noisy sample, which a lightly damped model would ring with. Use the same flag in eval.
    #[arg(long)]
    pub rest_start: bool,
    /// Maximum number of epochs (in free-run mode: for each phase).
    #[arg(long, default_value_t = 200, allow_negative_numbers = true)]
    pub epochs: usize,
    /// Time limit per trial (s); none by default (the thesis used 300).
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true)]
    pub time_limit: Option<f64>,
    /// Stop once the training MSE (on targets scaled to [-1, 1]) is at or below this.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub goal: f64,
    /// Stop once the gradient norm 2|J^T e| (scaled units) falls below this.
    #[arg(long, default_value_t = 1e-7, allow_negative_numbers = true)]
    pub min_grad: f64,
    /// With --validation: stop after this many epochs without a new best validation error
    /// and keep the best-validation weights.
    #[arg(long, default_value_t = 6)]
    pub max_fail: usize,
    /// Validation data for early stopping: a file (read with the same column flags) or a
    /// sample range START:END of the first --data file (give the training part with --range).
    #[arg(long, value_name = "FILE|START:END", allow_hyphen_values = true)]
    pub validation: Option<String>,
    /// Regularisation: `decay:LAMBDA` minimises SSE + LAMBDA |w|^2 (scaled units); `bayes`
    /// re-estimates LAMBDA every epoch from the evidence (Bayesian regularisation, MATLAB
    /// trainbr) and reports the effective number of parameters.
    #[arg(long, value_name = "decay:LAMBDA|bayes")]
    pub regularization: Option<String>,
    /// LM: initial mu.
    #[arg(long, default_value_t = 1e-3, allow_negative_numbers = true)]
    pub mu: f64,
    /// LM: factor on mu after an accepted step.
    #[arg(long, default_value_t = 0.1, allow_negative_numbers = true)]
    pub mu_dec: f64,
    /// LM: factor on mu after a rejected step.
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    pub mu_inc: f64,
    /// LM: stop once mu exceeds this.
    #[arg(long, default_value_t = 1e10, allow_negative_numbers = true)]
    pub mu_max: f64,
    /// LM: what mu multiplies: identity (MATLAB trainlm) or diagonal (diag(J^T J), Marquardt
    /// and MINPACK: scale-invariant). Default: identity in one-step mode, diagonal in
    /// free-run mode, whose sensitivities near the unit circle dwarf any mu I.
    #[arg(long, value_parser = ["identity", "diagonal"])]
    pub lm_damping: Option<String>,
    /// gdm/gdm-seq: learning rate.
    #[arg(long, default_value_t = 0.01, allow_negative_numbers = true)]
    pub lr: f64,
    /// gdm/gdm-seq: momentum constant in [0, 1).
    #[arg(long, default_value_t = 0.9, allow_negative_numbers = true)]
    pub momentum: f64,
    /// Independent trials from fresh Nguyen-Widrow initial weights; all are reported, the
    /// one with the lowest training MSE is kept.
    #[arg(long, default_value_t = 1, allow_negative_numbers = true)]
    pub trials: usize,
    /// Seed of the initial weights; trial i uses seed + i.
    #[arg(long, default_value_t = 1, allow_negative_numbers = true)]
    pub seed: u64,
    /// Where to write the model file (JSON).
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

impl TrainArgs {
    /// `--hidden`, or `default` when not given.
    pub(crate) fn hidden_layers(&self, default: &str) -> Result<Vec<usize>> {
        let text = self.hidden.as_deref().unwrap_or(default).trim();
        if text == "none" {
            return Ok(Vec::new());
        }
        text.split(',')
            .map(|h| {
                h.trim()
                    .parse::<usize>()
                    .with_context(|| format!("--hidden: `{h}` is not a whole number of neurons"))
            })
            .collect()
    }

    /// The LM settings of the flags; `diagonal` unless asked otherwise or in one-step mode.
    pub(crate) fn lm(&self, one_step: bool) -> LmSettings {
        LmSettings {
            mu: self.mu,
            mu_dec: self.mu_dec,
            mu_inc: self.mu_inc,
            mu_max: self.mu_max,
            damping: match (self.lm_damping.as_deref(), one_step) {
                (Some("identity"), _) | (None, true) => Damping::Identity,
                _ => Damping::Diagonal,
            },
        }
    }

    pub(crate) fn stop(&self) -> StopRules {
        StopRules {
            epochs: self.epochs,
            time_limit_s: self.time_limit,
            goal: self.goal,
            min_grad: self.min_grad,
            max_fail: self.max_fail,
        }
    }

    fn settings(&self) -> Result<TrainSettings> {
        let structure: StructureKind = self.structure.parse()?;
        let input_lags = match (&self.input_delays, structure) {
            (Some(t), _) => parse_lags(t, "input-delays", false)?,
            (None, StructureKind::Ff) => vec![0],
            (None, _) => vec![0, 1, 2],
        };
        let output_lags = match (&self.output_delays, structure.has_output_feedback()) {
            (Some(t), _) => parse_lags(t, "output-delays", true)?,
            (None, true) => vec![1, 2],
            (None, false) => Vec::new(),
        };
        // `none`: no hidden layer, so a linear output gives a linear ARX (one-step) or
        // OE (free-run) model.
        let hidden = self.hidden_layers("2")?;
        let activations = self
            .activations
            .iter()
            .map(|a| a.parse::<Activation>())
            .collect::<Result<Vec<_>, _>>()?;
        let algorithm = match self.algorithm.as_str() {
            "lm" | "trainlm" => Algorithm::Lm(self.lm(self.mode == "one-step")),
            "gdm" | "gdm-seq" | "traingdm" => Algorithm::Gdm(GdmSettings {
                lr: self.lr,
                momentum: self.momentum,
                sequential: self.algorithm == "gdm-seq",
            }),
            "rprop" | "trainrp" => Algorithm::Rprop(RpropSettings::default()),
            other => anyhow::bail!(
                "invalid setting `algorithm`: unknown `{other}`; choose lm, gdm, gdm-seq or rprop"
            ),
        };
        let start = match (self.start.as_deref(), self.mode.as_str()) {
            (Some("linear"), _) => FreeRunStart::Linear,
            (None, "free-run") => FreeRunStart::Auto,
            _ => FreeRunStart::OneStep,
        };
        Ok(TrainSettings {
            start,
            rest_start: self.rest_start,
            structure,
            input_lags,
            output_lags,
            hidden,
            activations,
            algorithm,
            stop: self.stop(),
            trials: self.trials,
            seed: self.seed,
            mode: if self.mode == "free-run" {
                TrainMode::FreeRun
            } else {
                TrainMode::OneStep
            },
            horizons: self.horizons.clone(),
            weight_decay: match self.regularization.as_deref() {
                None | Some("bayes") => 0.0,
                Some(text) => parse_decay(text)?,
            },
            bayesian: self.regularization.as_deref() == Some("bayes"),
        })
    }
}

pub fn run(args: &TrainArgs) -> Result<()> {
    if crate::train_state::is_state_structure(&args.structure) {
        return crate::train_state::run(args);
    }
    check_output_path(&args.output)?;
    let settings = args.settings()?;
    let records = args.data.load()?;
    let first = &records[0].dataset;
    let checked = settings.check(first.n_inputs(), first.n_outputs())?;
    let validation = args
        .validation
        .as_deref()
        .map(|v| args.data.load_validation(v))
        .transpose()?;
    check_records(
        records.iter().chain(&validation),
        checked.structure().max_lag(),
    )?;
    let datasets: Vec<_> = records.iter().map(|r| &r.dataset).collect();
    let val: Vec<_> = validation.iter().map(|r| &r.dataset).collect();
    let mut bar = TrainBar::new(args.quiet);
    let outcome = narx::train_validated(&checked, &datasets, &val, &mut |p| bar.observe(p));
    bar.finish();
    let outcome = outcome?;
    let s = checked.structure();
    println!(
        "{} {}, input lags {:?}, output lags {:?}, {} parameters; {} on {} record(s), {} samples",
        s.kind(),
        checked
            .topology()
            .sizes()
            .iter()
            .map(|n| n.to_string())
            .collect::<Vec<_>>()
            .join("-"),
        s.input_lags(),
        s.output_lags(),
        checked.topology().n_params(),
        args.algorithm,
        records.len(),
        datasets.iter().map(|d| d.len()).sum::<usize>()
    );
    print_trials(
        &format!("scaled, {}", args.mode),
        &outcome.trials,
        outcome.best,
        checked.topology().n_params(),
    );
    let mode = outcome.model.default_mode();
    for r in &records {
        // Scored as training simulated it: from rest when asked.
        let m = if settings.rest_start && mode == Mode::FreeRun {
            let rested = r.dataset.rest_start(outcome.model.structure().max_lag());
            outcome.model.evaluate(&rested, mode, 0)
        } else {
            outcome.model.evaluate(&r.dataset, mode, 0)
        };
        match m {
            Ok(m) => print_metrics(
                &format!("training data {}", r.path.display()),
                mode,
                &r.dataset,
                &m,
            ),
            Err(e) => println!("{mode} on training data {}: {e}", r.path.display()),
        }
    }
    let data = records
        .iter()
        .map(Record::data_ref)
        .collect::<Result<Vec<_>>>()?;
    let file = ModelFile::new(
        outcome.model,
        Some(Training {
            // As checked: the start resolved to the one used.
            settings: checked.settings().clone(),
            data,
            trials: outcome.trials,
            best: outcome.best,
        }),
    );
    file.save(&args.output)?;
    println!("model written to {}", args.output.display());
    Ok(())
}

/// Checks each record against the first and the delays, naming its file (the trainer's
/// own checks know records only by name).
pub(crate) fn check_records<'a>(
    records: impl IntoIterator<Item = &'a Record>,
    max_lag: usize,
) -> Result<()> {
    let mut records = records.into_iter().peekable();
    let Some(&first) = records.peek() else {
        return Ok(());
    };
    for r in records {
        let (ds, f) = (&r.dataset, &first.dataset);
        anyhow::ensure!(
            ds.n_inputs() == f.n_inputs() && ds.n_outputs() == f.n_outputs(),
            "{}: {} input(s) and {} output(s), but {} has {} and {}",
            r.path.display(),
            ds.n_inputs(),
            ds.n_outputs(),
            first.path.display(),
            f.n_inputs(),
            f.n_outputs()
        );
        anyhow::ensure!(
            ds.len() > max_lag,
            "{}: {} samples, but delays up to {max_lag} (--input-delays, --output-delays) \
             need at least {}",
            r.path.display(),
            ds.len(),
            max_lag + 1
        );
    }
    Ok(())
}

/// One line per trial: seed, epochs, stop reason, training MSE (in `mse_unit`), time, and
/// the validation MSE and effective parameters where there are any.
pub(crate) fn print_trials(mse_unit: &str, trials: &[TrialReport], best: usize, n_params: usize) {
    println!(
        "trial  seed  epochs  stop                       training MSE ({mse_unit:<18})  time (s)"
    );
    for (i, t) in trials.iter().enumerate() {
        println!(
            "{:>5} {:>5} {:>7}  {:<26} {:>31.6e} {:>9.3}{}",
            i + 1,
            t.seed,
            t.record.last().map_or(0, |r| r.epoch),
            t.stop.describe(),
            t.mse,
            t.wall_time_s,
            [
                t.val_mse.map(|v| format!("  validation MSE {v:.6e}")),
                t.effective_params
                    .map(|g| format!("  effective parameters {g:.1} of {n_params}")),
                (i == best).then(|| "  <- kept".to_string()),
            ]
            .into_iter()
            .flatten()
            .collect::<String>()
        );
    }
}

/// The LAMBDA of `decay:LAMBDA`.
pub(crate) fn parse_decay(text: &str) -> Result<f64> {
    match text.split_once(':') {
        Some(("decay", v)) => v
            .trim()
            .parse::<f64>()
            .with_context(|| format!("--regularization: `{v}` is not a number")),
        _ => anyhow::bail!("--regularization: `{text}` is neither decay:LAMBDA nor bayes"),
    }
}
