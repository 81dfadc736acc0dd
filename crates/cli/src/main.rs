//! `gimbal-sysid`: identify models of gyro-stabilized gimbals and other servo systems.
//!
//! A thin layer: parse the command line, call the libraries, print.

/// `print!` to stdout that never panics: when stdout is closed (`| head -1`) the text is
/// dropped and the command still finishes its work (every file it writes).
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::output::text(format_args!($($arg)*))
    };
}

/// `println!` as [`out!`].
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::output::line(format_args!($($arg)*))
    };
}

mod adapt;
mod control;
mod data_args;
mod datasets;
mod design;
mod device;
mod eval;
mod export;
mod output;
mod physics;
mod physics_fit;
mod plant;
mod plot;
mod progress;
mod select;
mod serve;
mod signal;
mod study;
mod train;
mod train_args;
mod validate;

use clap::{CommandFactory, Parser, Subcommand};
use std::process::ExitCode;
use sysid_core::kernels::KernelChoice;

#[derive(Parser)]
#[command(name = "gimbal-sysid", version, about, long_about = None)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
    /// Arithmetic kernels for training: `native` fuses multiply-adds where the CPU has AVX2
    /// and FMA (fastest); `portable` gives the same bits on every x86-64 CPU; `sse2` is
    /// `portable` on SSE2 vectors only (the same bits, slower). Model files record which
    /// variant trained them.
    #[arg(
        long,
        global = true,
        value_enum,
        env = "GIMBAL_SYSID_KERNELS",
        default_value = "native"
    )]
    pub(crate) kernels: Kernels,
}

/// The choices of `--kernels` ([`sysid_core::kernels::KernelChoice`]).
#[derive(Clone, Copy, clap::ValueEnum)]
pub(crate) enum Kernels {
    Native,
    Portable,
    Sse2,
}

#[derive(Subcommand)]
pub(crate) enum Command {
    /// The thesis's four studies (structures, per-data-set, generalisation, traditional vs
    /// neural) with one-step and free-run figures, plots and a report (Markdown, HTML, JSON).
    Study(study::StudyArgs),
    /// Generate an excitation signal and write it as CSV or .xlsx (columns t, u), or design
    /// one to fit a safety envelope (`signal design`).
    Signal(Box<signal::SignalCommand>),
    /// Train a neural model on measured data and save it as a model file (JSON).
    Train(Box<train_args::TrainArgs>),
    /// Evaluate a saved model on data: one-step, k-step or free-run metrics.
    Eval(eval::EvalArgs),
    /// Choose among training configurations on validation data only, over several seeds
    /// (median and spread), then score the test record once, for the chosen one.
    Select(Box<select::SelectArgs>),
    /// The traditional physics model: classical identification (thesis ch. 5) and grey-box fit.
    Physics(physics::PhysicsArgs),
    /// The gimbal's digital twin: simulate it on an input file, or show its parameters.
    Plant(plant::PlantArgs),
    /// Write the thesis's seven data sets, measured on the twin, as CSV (t,u,y,y_true,angle).
    Datasets(datasets::DatasetsArgs),
    /// Validate a saved model on data: residual whiteness and independence tests, k-step curve.
    Validate(validate::ValidateArgs),
    /// Draw a figure (PNG or SVG) of data, models on data, or a training run.
    Plot(plot::PlotArgs),
    /// Run an experiment on a gimbal over the device protocol: upload the input, play it on
    /// the device's clock, record the outputs (docs/device-protocol.md).
    Acquire(Box<device::AcquireArgs>),
    /// Serve the digital twin as a gimbal over the device protocol (loopback by default).
    VirtualGimbal(Box<device::VirtualGimbalArgs>),
    /// A model as C99 for the gimbal's electronics (NAME.h, NAME.c): reset, init, step,
    /// predict; bit-identical to this program's outputs.
    Export(Box<export::ExportArgs>),
    /// Adapt a model to a record sample by sample, as on the device: RLS on a network's
    /// output layer, an EKF on a physics or hybrid model's physical parameters, or LM on a
    /// sliding window.
    Adapt(Box<adapt::AdaptArgs>),
    /// The rate loop's controller: design it on a model, judge it in closed loop on the
    /// twin (base motion, saturation, measured margins).
    Control(Box<control::ControlArgs>),
    /// The web workbench: signals, data, training with live curves, comparison and models
    /// in the browser, over the same code as these commands (loopback by default).
    Serve(Box<serve::ServeArgs>),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    sysid_core::kernels::select(match cli.kernels {
        Kernels::Native => KernelChoice::Native,
        Kernels::Portable => KernelChoice::Portable,
        Kernels::Sse2 => KernelChoice::Sse2,
    });
    let result = match cli.command {
        Command::Study(a) => study::run(&a),
        Command::Signal(a) => signal::run(&a),
        Command::Train(a) => train::run(&a),
        Command::Eval(a) => eval::run(&a),
        Command::Select(a) => select::run(&a),
        Command::Physics(a) => physics::run(&a),
        Command::Plant(a) => plant::run(&a),
        Command::Datasets(a) => datasets::run(&a),
        Command::Validate(a) => validate::run(&a),
        Command::Plot(a) => plot::run(&a),
        Command::Acquire(a) => device::run_acquire(&a),
        Command::VirtualGimbal(a) => device::run_virtual_gimbal(&a),
        Command::Serve(a) => serve::run(&a),
        Command::Export(a) => export::run(&a),
        Command::Adapt(a) => adapt::run(&a),
        Command::Control(a) => control::run(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", message(&with_flag(e)));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes joined by `: ` as `{:#}` does, but a cause is left out when the
/// message so far already ends with it: the io and core errors print their source in their
/// own message, and `{:#}` would say it twice.
pub(crate) fn message(e: &anyhow::Error) -> String {
    let mut msg = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if msg.ends_with(&text) {
            continue;
        }
        if !msg.is_empty() {
            msg.push_str(": ");
        }
        msg.push_str(&text);
    }
    msg
}

/// A refused setting that is a flag of the command run, led by the flag and the value the
/// user gave (`--goal -1: invalid setting `goal`: ...`), so the message points at what to
/// change. Left as it is when the message already names the flag.
fn with_flag(e: anyhow::Error) -> anyhow::Error {
    let args: Vec<String> = std::env::args().skip(1).collect();
    with_flag_of(e, &args)
}

/// [`with_flag`] for the command line `args` (without the program's name).
pub(crate) fn with_flag_of(e: anyhow::Error, args: &[String]) -> anyhow::Error {
    let setting = e.chain().find_map(|c| match c.downcast_ref() {
        Some(sysid_core::CoreError::InvalidSetting { field, .. }) => Some(field.clone()),
        _ => None,
    });
    let Some(field) = setting else { return e };
    // Core fields are snake_case, flags kebab-case.
    let field = field.replace('_', "-");
    let flag = format!("--{field}");
    if message(&e).starts_with(&flag) {
        return e;
    }
    // The subcommand run: follow the arguments that name one.
    let mut command = Cli::command();
    for a in args {
        match command.find_subcommand(a) {
            Some(sub) => command = sub.clone(),
            None => break,
        }
    }
    if !command
        .get_arguments()
        .any(|a| a.get_long() == Some(&field))
    {
        return e;
    }
    let given = args.iter().enumerate().find_map(|(i, a)| {
        if *a == flag {
            args.get(i + 1).cloned()
        } else {
            a.strip_prefix(&format!("{flag}=")).map(str::to_string)
        }
    });
    match given {
        Some(value) => e.context(format!("{flag} {value}")),
        None => e.context(flag),
    }
}
