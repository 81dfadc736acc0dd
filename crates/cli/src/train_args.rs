//! The flags of `gimbal-sysid train`, parsed into typed values, and the one [`Settings`]
//! they make for whichever family `--structure` names.

use crate::data_args::DataArgs;
use anyhow::{bail, ensure, Result};
use clap::{Args, ValueEnum};
use std::path::PathBuf;
use std::str::FromStr;
use sysid_core::equations::EquationSettings;
use sysid_core::gimbal::{Feature, FitParam, GimbalParams, HybridSettings};
use sysid_core::narx::{parse_lags, FreeRunStart, TrainMode, TrainSettings};
use sysid_core::optim::{
    Algorithm, Damping, GdmSettings, LmSettings, LmStrategy, RpropSettings, StopRules,
};
use sysid_core::ssm::{LinearStartKind, NeuralSsSettings};
use sysid_core::train::Settings;
use sysid_core::{Activation, CoreError, Model, StructureKind};
use sysid_io::ModelFile;

/// What `--structure` names: a NARX-family network or a state model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Structure {
    /// ff, ftdnn, narx or narx-sp.
    Network(StructureKind),
    /// The physics model with a network torque.
    Hybrid,
    /// The neural state-space model.
    NeuralSs,
}

/// The structures `--structure` takes, listed so that help and the workbench's form show
/// them as choices.
const STRUCTURES: [&str; 6] = ["ff", "ftdnn", "narx", "narx-sp", "hybrid", "neural-ss"];

fn structure_parser() -> impl clap::builder::TypedValueParser<Value = Structure> {
    use clap::builder::TypedValueParser as _;
    clap::builder::PossibleValuesParser::new(STRUCTURES).map(|s| {
        s.parse::<Structure>()
            .expect("every listed structure parses")
    })
}

impl FromStr for Structure {
    type Err = CoreError;
    fn from_str(s: &str) -> Result<Self, CoreError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "hybrid" => Ok(Structure::Hybrid),
            "neural-ss" | "neuralss" => Ok(Structure::NeuralSs),
            other => other.parse().map(Structure::Network),
        }
    }
}

impl std::fmt::Display for Structure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Structure::Network(k) => write!(f, "{k}"),
            Structure::Hybrid => f.write_str("hybrid"),
            Structure::NeuralSs => f.write_str("neural-ss"),
        }
    }
}

/// `--algorithm`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AlgorithmArg {
    Lm,
    Gdm,
    GdmSeq,
    Rprop,
}

impl FromStr for AlgorithmArg {
    type Err = CoreError;
    fn from_str(s: &str) -> Result<Self, CoreError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "lm" | "trainlm" => Ok(AlgorithmArg::Lm),
            "gdm" | "traingdm" => Ok(AlgorithmArg::Gdm),
            "gdm-seq" | "learngdm" => Ok(AlgorithmArg::GdmSeq),
            "rprop" | "trainrp" => Ok(AlgorithmArg::Rprop),
            other => Err(CoreError::setting(
                "algorithm",
                format!("unknown `{other}`; choose lm, gdm, gdm-seq or rprop"),
            )),
        }
    }
}

impl std::fmt::Display for AlgorithmArg {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            AlgorithmArg::Lm => "lm",
            AlgorithmArg::Gdm => "gdm",
            AlgorithmArg::GdmSeq => "gdm-seq",
            AlgorithmArg::Rprop => "rprop",
        })
    }
}

/// `--mode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModeArg {
    OneStep,
    FreeRun,
}

/// `--start`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum StartArg {
    OneStep,
    Linear,
}

/// `--lm-damping`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DampingArg {
    Identity,
    Diagonal,
}

/// `--lm-strategy`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum StrategyArg {
    Schedule,
    TrustRegion,
}

/// `--linear-start`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LinearStartArg {
    Subspace,
    Oe,
}

/// `--regularization`: `decay:LAMBDA` or `bayes`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Regularization {
    Decay(f64),
    Bayes,
}

impl FromStr for Regularization {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        match text.split_once(':') {
            _ if text == "bayes" => Ok(Regularization::Bayes),
            Some(("decay", v)) => v
                .trim()
                .parse::<f64>()
                .map(Regularization::Decay)
                .map_err(|_| format!("--regularization: `{v}` is not a number")),
            _ => Err(format!(
                "--regularization: `{text}` is neither decay:LAMBDA nor bayes"
            )),
        }
    }
}

/// `--hidden`: layer sizes, or `none` for no hidden layer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layers(pub Vec<usize>);

impl FromStr for Layers {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        let text = text.trim();
        if text == "none" {
            return Ok(Layers(Vec::new()));
        }
        text.split(',')
            .map(|h| {
                h.trim()
                    .parse::<usize>()
                    .map_err(|_| format!("--hidden: `{h}` is not a whole number of neurons"))
            })
            .collect::<Result<_, _>>()
            .map(Layers)
    }
}

/// When to stop, for every family (MATLAB names).
#[derive(Args, Debug, Clone)]
pub struct StopArgs {
    /// Maximum number of epochs (in free-run mode and for state models: for each phase).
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
}

impl StopArgs {
    pub fn rules(&self) -> StopRules {
        StopRules {
            epochs: self.epochs,
            time_limit_s: self.time_limit,
            goal: self.goal,
            min_grad: self.min_grad,
            max_fail: self.max_fail,
        }
    }
}

/// Levenberg-Marquardt's settings.
#[derive(Args, Debug, Clone)]
pub struct LmArgs {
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
    /// free-run mode and for state models, whose sensitivities near the unit circle dwarf
    /// any mu I.
    #[arg(long, value_enum)]
    pub lm_damping: Option<DampingArg>,
    /// LM: how mu moves: schedule (MATLAB trainlm: mu by mu-dec / mu-inc per accepted /
    /// rejected step) or trust-region (Moré's, as MINPACK: mu from a radius on the scaled
    /// step, which grows or shrinks with how well the last step was predicted; the mu
    /// flags are then unused).
    #[arg(long, value_enum, default_value = "schedule")]
    pub lm_strategy: StrategyArg,
}

impl LmArgs {
    /// The LM settings of the flags; `diagonal` unless asked otherwise or in one-step mode.
    pub fn settings(&self, one_step: bool) -> LmSettings {
        LmSettings {
            mu: self.mu,
            mu_dec: self.mu_dec,
            mu_inc: self.mu_inc,
            mu_max: self.mu_max,
            damping: match (self.lm_damping, one_step) {
                (Some(DampingArg::Identity), _) | (None, true) => Damping::Identity,
                _ => Damping::Diagonal,
            },
            strategy: match self.lm_strategy {
                StrategyArg::Schedule => LmStrategy::Schedule,
                StrategyArg::TrustRegion => LmStrategy::TrustRegion,
            },
        }
    }
}

/// The flags only the state models read.
#[derive(Args, Debug, Clone)]
pub struct StateArgs {
    /// hybrid: starting physical parameters, `thesis` (computed from the thesis's lab tests),
    /// `hand-tuned`, or a physics (or hybrid) model file, e.g. from `physics fit`.
    #[arg(long, default_value = "thesis", value_name = "SET|FILE")]
    pub physics: String,
    /// hybrid: physical parameters trained with the network, comma-separated, from
    /// inertia (j), damping (c), torque-constant (k), gyro-wn, gyro-q; `none` to hold them.
    /// The spring and bias set the rest angle and stay fixed.
    #[arg(long, value_delimiter = ',', default_value = "j,c,k")]
    pub free: Vec<FreeParam>,
    /// hybrid: what the torque network sees, from angle, rate, current, input. With current
    /// or input it can imitate the motor torque, and K is no longer identified.
    #[arg(long, value_delimiter = ',', default_value = "angle,rate")]
    pub features: Vec<Feature>,
    /// hybrid: continue training this hybrid model file (its physics and network, its
    /// structure kept) on the data, e.g. to add large-signal records to a small-signal fit.
    /// --physics, --free, --features and --hidden are then the model's own.
    #[arg(long, value_name = "FILE")]
    pub from: Option<PathBuf>,
    /// hybrid: start the network from the given physics as it is, without first fitting
    /// the free parameters by the grey-box fit.
    #[arg(long)]
    pub no_greybox: bool,
    /// hybrid: the physics from a model written as equations (a TOML file, or a shipped
    /// template as template:NAME; see `physics template`) instead of the built-in gimbal
    /// model. The network enters at the file's `[network]` term and sees its features; the
    /// parameters marked `free` are trained; --physics, --free and --features are the
    /// file's own. `--hidden none` fits the equations alone.
    #[arg(long, value_name = "FILE|template:NAME", conflicts_with = "from")]
    pub equations: Option<PathBuf>,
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
    #[arg(long, value_enum, default_value = "subspace")]
    pub linear_start: LinearStartArg,
}

/// A physical parameter of `--free`, or `none`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FreeParam(pub Option<FitParam>);

impl FromStr for FreeParam {
    type Err = CoreError;
    fn from_str(s: &str) -> Result<Self, CoreError> {
        if s.trim() == "none" {
            return Ok(FreeParam(None));
        }
        s.parse().map(|p| FreeParam(Some(p)))
    }
}

#[derive(Args, Debug, Clone)]
pub struct TrainArgs {
    #[command(flatten)]
    pub data: DataArgs,
    /// Model structure: ff (static), ftdnn (tapped delays on the input), narx (parallel: own
    /// outputs fed back when run), narx-sp (series-parallel: measured outputs fed in).
    /// See --mode for which error they are trained on. Or a state model, always trained on
    /// the free-run error: hybrid (the thesis's physics model with a network torque in its
    /// torque balance; one input in V, one rate output in rad/s, records starting at rest)
    /// or neural-ss (a neural state-space model with an encoder of its initial state).
    #[arg(long, default_value = "narx-sp", value_parser = structure_parser())]
    pub structure: Structure,
    /// Hidden layer sizes (neurons), comma-separated for several layers, e.g. 5 or 10,5;
    /// `none` for no hidden layer (with the default linear output: a linear ARX model, or an
    /// output-error model in free-run mode). Default: 2, and 8 for hybrid and neural-ss.
    #[arg(long, value_name = "N[,N...]", allow_hyphen_values = true)]
    pub hidden: Option<Layers>,
    #[command(flatten)]
    pub state: StateArgs,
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
    pub activations: Vec<Activation>,
    /// Training algorithm: lm (Levenberg-Marquardt, MATLAB trainlm), gdm (batch gradient
    /// descent with momentum, traingdm), gdm-seq (the same, updated after every sample,
    /// learngdm) or rprop (resilient backpropagation, trainrp).
    #[arg(long, default_value = "lm")]
    pub algorithm: AlgorithmArg,
    /// Error to minimise: one-step (series-parallel, measured outputs fed in) or free-run
    /// (parallel: the simulation error, own outputs fed back, exact recurrent Jacobian;
    /// narx and narx-sp only; see --start for where each trial starts).
    #[arg(long, value_enum, default_value = "one-step")]
    pub mode: ModeArg,
    /// Free-run mode and state models: simulation horizons (samples), trained in turn
    /// before the full records, e.g. 50,200,1000 (networks: windows started from measured
    /// outputs; hybrid: the records' first N samples; neural-ss: windows started by the
    /// encoder).
    #[arg(long, value_delimiter = ',', value_name = "N[,N...]")]
    pub horizons: Vec<usize>,
    /// Free-run mode: start from each trial's one-step fit (one-step), or from a linear
    /// output-error model with the same delays, fitted once and embedded in the network's
    /// near-linear region (linear; one tanh or logsig hidden layer). Default: linear where
    /// the network allows it, else one-step.
    #[arg(long, value_enum)]
    pub start: Option<StartArg>,
    /// Free-run mode with `--start one-step`: the one-step phase's epoch limit (default:
    /// --epochs). The one-step fit converges in far fewer epochs than the simulation error.
    #[arg(long)]
    pub start_epochs: Option<usize>,
    /// The records start at rest (as the twin's data sets), so each full simulation starts
    /// from the mean of its first max-lag outputs rather than from each noisy sample, which
    /// a lightly damped model would ring with. Use the same flag in eval.
    #[arg(long)]
    pub rest_start: bool,
    /// Initialisation window (samples) at each record's start: its measured outputs set the
    /// model's state and it is not scored, in the closing figures and the stability verdict
    /// as in `eval --init` (the model's longest lag is always used this way); neural-ss also
    /// trains with it (its encoder reads the window).
    #[arg(long, default_value_t = 0, value_name = "SAMPLES")]
    pub init: usize,
    #[command(flatten)]
    pub stop: StopArgs,
    /// Validation data for early stopping: a file (read with the same column flags) or a
    /// sample range START:END of the first --data file (give the training part with --range).
    #[arg(long, value_name = "FILE|START:END", allow_hyphen_values = true)]
    pub validation: Option<String>,
    /// Regularisation: `decay:LAMBDA` minimises SSE + LAMBDA |w|^2 (scaled units); `bayes`
    /// re-estimates LAMBDA every epoch from the evidence (Bayesian regularisation, MATLAB
    /// trainbr; networks only) and reports the effective number of parameters.
    #[arg(long, value_name = "decay:LAMBDA|bayes")]
    pub regularization: Option<Regularization>,
    #[command(flatten)]
    pub lm: LmArgs,
    /// gdm/gdm-seq: learning rate.
    #[arg(long, default_value_t = 0.01, allow_negative_numbers = true)]
    pub lr: f64,
    /// gdm/gdm-seq: momentum constant in [0, 1).
    #[arg(long, default_value_t = 0.9, allow_negative_numbers = true)]
    pub momentum: f64,
    /// Independent trials from fresh Nguyen-Widrow initial weights; all are reported, the
    /// one with the lowest validation (else training) MSE is kept.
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

/// A named parameter set or the physical parameters of a model file, given with `flag`.
pub fn start_params(flag: &str, text: &str) -> Result<GimbalParams> {
    Ok(match text {
        "thesis" | "computed" => GimbalParams::thesis_computed(),
        "hand-tuned" | "tuned" => GimbalParams::thesis_hand_tuned(),
        path => match ModelFile::load(path.as_ref())?.model {
            Model::Physics(m) => *m.params(),
            Model::Hybrid(m) => m.physics(),
            Model::Neural(_) | Model::NeuralSs(_) => {
                bail!("{flag} {path}: a neural model file has no physical parameters")
            }
            Model::Equations(_) => {
                bail!("{flag} {path}: a model from equations has its own parameters, not the built-in gimbal's; give its equations with --equations")
            }
        },
    })
}

impl TrainArgs {
    fn weight_decay(&self) -> f64 {
        match self.regularization {
            Some(Regularization::Decay(lambda)) => lambda,
            None | Some(Regularization::Bayes) => 0.0,
        }
    }

    /// The settings the flags ask for.
    pub fn settings(&self) -> Result<Settings> {
        match self.structure {
            Structure::Network(kind) => Ok(Settings::Narx(self.network(kind)?)),
            Structure::Hybrid | Structure::NeuralSs => self.state_model(),
        }
    }

    fn network(&self, structure: StructureKind) -> Result<TrainSettings> {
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
        let one_step = self.mode == ModeArg::OneStep;
        let algorithm = match self.algorithm {
            AlgorithmArg::Lm => Algorithm::Lm(self.lm.settings(one_step)),
            AlgorithmArg::Gdm | AlgorithmArg::GdmSeq => Algorithm::Gdm(GdmSettings {
                lr: self.lr,
                momentum: self.momentum,
                sequential: self.algorithm == AlgorithmArg::GdmSeq,
            }),
            AlgorithmArg::Rprop => Algorithm::Rprop(RpropSettings::default()),
        };
        let start = match (self.start, self.mode) {
            (Some(StartArg::Linear), _) => FreeRunStart::Linear,
            (None, ModeArg::FreeRun) => FreeRunStart::Auto,
            _ => FreeRunStart::OneStep,
        };
        Ok(TrainSettings {
            start,
            start_epochs: self.start_epochs,
            rest_start: self.rest_start,
            structure,
            input_lags,
            output_lags,
            // `none`: no hidden layer, so a linear output gives a linear ARX (one-step) or
            // OE (free-run) model.
            hidden: self.hidden.clone().map_or(vec![2], |l| l.0),
            activations: self.activations.clone(),
            algorithm,
            stop: self.stop.rules(),
            trials: self.trials,
            seed: self.seed,
            mode: match self.mode {
                ModeArg::OneStep => TrainMode::OneStep,
                ModeArg::FreeRun => TrainMode::FreeRun,
            },
            horizons: self.horizons.clone(),
            weight_decay: self.weight_decay(),
            bayesian: self.regularization == Some(Regularization::Bayes),
        })
    }

    fn state_model(&self) -> Result<Settings> {
        ensure!(
            self.algorithm == AlgorithmArg::Lm,
            "--algorithm {}: state models train by Levenberg-Marquardt (lm) only",
            self.algorithm
        );
        ensure!(
            self.regularization != Some(Regularization::Bayes),
            "--regularization bayes: not available for state models; use decay:LAMBDA"
        );
        ensure!(
            self.input_delays.is_none() && self.output_delays.is_none(),
            "--input-delays/--output-delays: a state model has no delays (neural-ss: see --encoder-lags)"
        );
        let hidden = self.hidden.clone().map_or(vec![8], |l| l.0);
        let state = &self.state;
        if let (Structure::Hybrid, Some(path)) = (self.structure, &state.equations) {
            return Ok(Settings::Equations {
                equations: sysid_io::read_equations(path)?,
                settings: EquationSettings {
                    hidden,
                    greybox_first: !state.no_greybox,
                    lm: self.lm.settings(false),
                    stop: self.stop.rules(),
                    weight_decay: self.weight_decay(),
                    horizons: self.horizons.clone(),
                    trials: self.trials,
                    seed: self.seed,
                    init: self.init,
                },
            });
        }
        Ok(match self.structure {
            Structure::Hybrid => {
                let settings = HybridSettings {
                    hidden,
                    features: state.features.clone(),
                    free: state.free.iter().filter_map(|f| f.0).collect(),
                    greybox_first: !state.no_greybox,
                    lm: self.lm.settings(false),
                    stop: self.stop.rules(),
                    weight_decay: self.weight_decay(),
                    horizons: self.horizons.clone(),
                    trials: self.trials,
                    seed: self.seed,
                };
                match &state.from {
                    None => Settings::Hybrid {
                        start: start_params("--physics", &state.physics)?,
                        from: None,
                        settings,
                    },
                    Some(path) => match ModelFile::load(path)?.model {
                        Model::Hybrid(h) => Settings::Hybrid {
                            start: h.physics(),
                            from: Some(Box::new(h)),
                            settings,
                        },
                        _ => bail!("--from {}: not a hybrid model file", path.display()),
                    },
                }
            }
            _ => Settings::NeuralSs(NeuralSsSettings {
                states: state.states,
                encoder_lags: state.encoder_lags.unwrap_or(state.states),
                hidden,
                output_hidden: state.output_hidden.clone(),
                horizons: self.horizons.clone(),
                skip: self.init,
                linear_start: match state.linear_start {
                    LinearStartArg::Subspace => LinearStartKind::Subspace,
                    LinearStartArg::Oe => LinearStartKind::OutputError,
                },
                lm: self.lm.settings(false),
                stop: self.stop.rules(),
                weight_decay: self.weight_decay(),
                trials: self.trials,
                seed: self.seed,
            }),
        })
    }

    /// The validation record, if `--validation` names one.
    pub fn load_validation(&self) -> Result<Option<crate::data_args::Record>> {
        self.validation
            .as_deref()
            .map(|v| self.data.load_validation(v))
            .transpose()
    }
}
