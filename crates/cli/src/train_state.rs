//! `gimbal-sysid train --structure hybrid|neural-ss`: the state models, trained on the
//! free-run simulation error.

use crate::data_args::{check_output_path, Record};
use crate::eval::print_metrics;
use crate::physics_fit::start_params;
use crate::progress::TrainBar;
use crate::train::{check_records, parse_decay, print_trials, TrainArgs};
use anyhow::{bail, ensure, Result};
use clap::Args;
use sysid_core::gimbal::greybox::FitParam;
use sysid_core::gimbal::{Feature, HybridSettings};
use sysid_core::optim::TrialReport;
use sysid_core::ssm::{self, LinearStartKind, NeuralSsSettings, SsOutcome};
use sysid_core::{Dataset, Mode, Model};
use sysid_io::{ModelFile, StateSettings, StateTraining};

/// The flags only the state models read.
#[derive(Args, Debug)]
pub struct StateArgs {
    /// hybrid: starting physical parameters, `thesis` (computed from the thesis's lab tests),
    /// `hand-tuned`, or a physics (or hybrid) model file, e.g. from `physics fit`.
    #[arg(long, default_value = "thesis", value_name = "SET|FILE")]
    pub physics: String,
    /// hybrid: physical parameters trained with the network, comma-separated, from
    /// inertia (j), damping (c), torque-constant (k), gyro-wn, gyro-q; `none` to hold them.
    /// The spring and bias set the rest angle and stay fixed.
    #[arg(long, value_delimiter = ',', default_value = "j,c,k")]
    pub free: Vec<String>,
    /// hybrid: what the torque network sees, from angle, rate, current, input. With current
    /// or input it can imitate the motor torque, and K is no longer identified.
    #[arg(long, value_delimiter = ',', default_value = "angle,rate")]
    pub features: Vec<String>,
    /// hybrid: continue training this hybrid model file (its physics and network, its
    /// structure kept) on the data, e.g. to add large-signal records to a small-signal fit.
    /// --physics, --free, --features and --hidden are then the model's own.
    #[arg(long, value_name = "FILE")]
    pub from: Option<std::path::PathBuf>,
    /// hybrid: start the network from the given physics as it is, without first fitting
    /// the free parameters by the grey-box fit.
    #[arg(long)]
    pub no_greybox: bool,
    /// neural-ss: number of states.
    #[arg(long, default_value_t = 3)]
    pub states: usize,
    /// neural-ss: past samples of each input and output the encoder reads (default: the
    /// number of states, the least that starts it exactly at its linear model).
    #[arg(long, value_name = "N")]
    pub encoder_lags: Option<usize>,
    /// neural-ss: hidden layer sizes of an output network, y = C x + g(x), for a static
    /// output nonlinearity (e.g. a sensor that cannot see the sign); default none (y = C x).
    #[arg(long, value_delimiter = ',', value_name = "N[,N...]")]
    pub output_hidden: Vec<usize>,
    /// neural-ss: where the linear part and encoder start: subspace (a balanced realisation
    /// of a long ARX model, no iteration) or oe (an output-error model of order --states in
    /// canonical form).
    #[arg(long, default_value = "subspace", value_parser = ["subspace", "oe"])]
    pub linear_start: String,
    /// neural-ss: samples at each record's start that are not scored (the initialisation
    /// window); the encoder reads them.
    #[arg(long, default_value_t = 0, value_name = "SAMPLES")]
    pub init: usize,
}

pub fn is_state_structure(structure: &str) -> bool {
    matches!(structure, "hybrid" | "neural-ss")
}

/// What a state model's trainer gives back, whichever the family.
struct Trained {
    model: Model,
    trials: Vec<TrialReport>,
    best: usize,
    settings: StateSettings,
    n_params: usize,
    units: &'static str,
}

impl Trained {
    fn new<M>(
        out: SsOutcome<M>,
        wrap: fn(M) -> Model,
        n_params: usize,
        settings: StateSettings,
        units: &'static str,
    ) -> Self {
        Trained {
            model: wrap(out.model),
            trials: out.trials,
            best: out.best,
            settings,
            n_params,
            units,
        }
    }
}

pub fn run(args: &TrainArgs) -> Result<()> {
    check_output_path(&args.output)?;
    ensure!(
        matches!(args.algorithm.as_str(), "lm" | "trainlm"),
        "--algorithm {}: state models train by Levenberg-Marquardt (lm) only",
        args.algorithm
    );
    ensure!(
        args.regularization.as_deref() != Some("bayes"),
        "--regularization bayes: not available for state models; use decay:LAMBDA"
    );
    ensure!(
        args.input_delays.is_none() && args.output_delays.is_none(),
        "--input-delays/--output-delays: a state model has no delays (neural-ss: see --encoder-lags)"
    );
    if let Some(h) = args.horizons.iter().find(|&&h| h == 0) {
        bail!("--horizons: a horizon of {h} samples");
    }
    let weight_decay = match args.regularization.as_deref() {
        None => 0.0,
        Some(text) => parse_decay(text)?,
    };
    let records = args.data.load()?;
    let validation = args
        .validation
        .as_deref()
        .map(|v| args.data.load_validation(v))
        .transpose()?;
    check_records(records.iter().chain(&validation), 0)?;
    let prepare = |r: &Record| -> Dataset {
        if args.rest_start {
            r.dataset.rest_start(args.state.init.max(1))
        } else {
            r.dataset.clone()
        }
    };
    let data: Vec<Dataset> = records.iter().map(prepare).collect();
    let val: Vec<Dataset> = validation.iter().map(prepare).collect();
    let (data_refs, val_refs): (Vec<_>, Vec<_>) = (data.iter().collect(), val.iter().collect());
    let hidden = args.hidden_layers("8")?;
    let mut bar = TrainBar::new(args.quiet);
    let trained = match args.structure.as_str() {
        "hybrid" => {
            let start = start_params(&args.state.physics)?;
            let free = args
                .state
                .free
                .iter()
                .filter(|f| f.trim() != "none")
                .map(|f| f.parse::<FitParam>())
                .collect::<sysid_core::Result<Vec<_>>>()?;
            let features = args
                .state
                .features
                .iter()
                .map(|f| f.parse::<Feature>())
                .collect::<sysid_core::Result<Vec<_>>>()?;
            let settings = HybridSettings {
                hidden,
                features,
                free,
                greybox_first: !args.state.no_greybox,
                lm: args.lm(false),
                stop: args.stop(),
                weight_decay,
                horizons: args.horizons.clone(),
                trials: args.trials,
                seed: args.seed,
            };
            let mut observe = |p: &sysid_core::optim::Progress| bar.observe(p);
            let out = match &args.state.from {
                None => sysid_core::gimbal::train_hybrid(
                    &start,
                    &data_refs,
                    &val_refs,
                    &settings,
                    &mut observe,
                ),
                Some(path) => match ModelFile::load(path)?.model {
                    Model::Hybrid(h) => sysid_core::gimbal::continue_hybrid(
                        &h,
                        &data_refs,
                        &val_refs,
                        &settings,
                        &mut observe,
                    ),
                    _ => bail!("--from {}: not a hybrid model file", path.display()),
                },
            };
            bar.finish();
            let out = out?;
            let n_params = out.model.params().len();
            Trained::new(
                out,
                Model::Hybrid,
                n_params,
                StateSettings::Hybrid { start, settings },
                "(rad/s)^2",
            )
        }
        "neural-ss" => {
            let settings = NeuralSsSettings {
                states: args.state.states,
                encoder_lags: args.state.encoder_lags.unwrap_or(args.state.states),
                hidden,
                output_hidden: args.state.output_hidden.clone(),
                horizons: args.horizons.clone(),
                skip: args.state.init,
                linear_start: if args.state.linear_start == "oe" {
                    LinearStartKind::OutputError
                } else {
                    LinearStartKind::Subspace
                },
                lm: args.lm(false),
                stop: args.stop(),
                weight_decay,
                trials: args.trials,
                seed: args.seed,
            };
            let out =
                ssm::train_neural_ss(&data_refs, &val_refs, &settings, &mut |p| bar.observe(p));
            bar.finish();
            let out = out?;
            let n_params = out.model.params().len();
            Trained::new(
                out,
                Model::NeuralSs,
                n_params,
                StateSettings::NeuralSs(settings),
                "scaled",
            )
        }
        other => bail!("--structure {other}: not a state model"),
    };
    println!(
        "{}, {} parameters, trained on the free-run error of {} record(s), {} samples",
        args.structure,
        trained.n_params,
        records.len(),
        data.iter().map(Dataset::len).sum::<usize>()
    );
    print_trials(
        &format!("{}, free run", trained.units),
        &trained.trials,
        trained.best,
        trained.n_params,
    );
    for (r, ds) in records.iter().zip(&data) {
        match trained.model.evaluate(ds, Mode::FreeRun, args.state.init) {
            Ok(m) => print_metrics(
                &format!("training data {}", r.path.display()),
                Mode::FreeRun,
                ds,
                &m,
            ),
            Err(e) => println!("free-run on training data {}: {e}", r.path.display()),
        }
    }
    if let Model::Hybrid(h) = &trained.model {
        let p = h.physics();
        println!(
            "physical parameters: J {:.6e} kg m^2, c {:.6e} N m s/rad, K {:.6e} N m/A",
            p.inertia, p.damping, p.torque_constant
        );
    }
    let mut file = ModelFile::new(trained.model, None);
    file.state_training = Some(StateTraining {
        settings: trained.settings,
        data: records
            .iter()
            .map(Record::data_ref)
            .collect::<Result<Vec<_>>>()?,
        trials: trained.trials,
        best: trained.best,
    });
    file.save(&args.output)?;
    println!("model written to {}", args.output.display());
    Ok(())
}
