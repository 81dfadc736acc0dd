//! `gimbal-sysid signal KIND`: flags are applied to the kind's default parameters by name
//! ([`SignalSpec::from_flags`]), so every parameter of every kind is reachable and a flag a
//! kind lacks is refused. `gimbal-sysid signal design`: an excitation scaled to a safety
//! envelope on a plant or a model ([`sysid_core::signal::design`]).

use crate::data_args::check_output_path;
use anyhow::{bail, Result};
use clap::{Args, Subcommand};
use std::path::PathBuf;
use sysid_core::signal::{parse_segments, FlagValue, SignalSpec, KINDS};

/// `signal KIND ...` or `signal design ...`.
#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct SignalCommand {
    #[command(subcommand)]
    pub design: Option<Design>,
    #[command(flatten)]
    pub kind: Option<SignalArgs>,
}

#[derive(Subcommand, Debug)]
pub enum Design {
    /// A broadband excitation scaled so the predicted angle stays inside an envelope while
    /// its power in the band is as large as the shape allows.
    Design(crate::design::DesignArgs),
}

#[derive(Args, Debug)]
pub struct SignalArgs {
    /// sines, sines-multi, multisine, chirp, random-hold, random-steps, random-segments,
    /// step or prbs.
    pub kind: String,
    /// Sample rate (Hz).
    #[arg(long, default_value_t = 2500.0, allow_negative_numbers = true)]
    pub fs: f64,
    /// Seed of the random kinds (and random multisine phases).
    #[arg(long, default_value_t = 1, allow_negative_numbers = true)]
    pub seed: u64,
    /// Amplitude (V). For the random kinds and prbs: levels in [-A, A].
    #[arg(long, allow_negative_numbers = true)]
    pub amplitude: Option<f64>,
    /// Length (s); for sines and sines-multi, the length of each single sine.
    #[arg(long, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Frequencies (Hz), comma-separated: the sines, or the multisine components.
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub freqs: Option<Vec<f64>>,
    /// sines, sines-multi: samples per single sine (instead of --duration).
    #[arg(long, allow_negative_numbers = true)]
    pub samples_per_sine: Option<usize>,
    /// sines-multi: frequencies (Hz) of the multi-frequency tail.
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub tail_freqs: Option<Vec<f64>>,
    /// sines-multi: amplitude (V) of each tail component.
    #[arg(long, allow_negative_numbers = true)]
    pub tail_amplitude: Option<f64>,
    /// sines-multi: tail length (s).
    #[arg(long, allow_negative_numbers = true)]
    pub tail_duration: Option<f64>,
    /// multisine: phases zero (as the thesis), random (from the seed) or schroeder (low crest
    /// factor).
    #[arg(long, value_parser = ["zero", "random", "schroeder"])]
    pub phase: Option<String>,
    /// multisine: rescale so the peak is this (V).
    #[arg(long, allow_negative_numbers = true)]
    pub peak: Option<f64>,
    /// chirp: start frequency (Hz).
    #[arg(long, allow_negative_numbers = true)]
    pub f0: Option<f64>,
    /// chirp: frequency (Hz) reached at --t1 (default fs/2).
    #[arg(long, allow_negative_numbers = true)]
    pub f1: Option<f64>,
    /// chirp: time (s) at which --f1 is reached (default half the duration).
    #[arg(long, allow_negative_numbers = true)]
    pub t1: Option<f64>,
    /// random kinds: lowest level (V).
    #[arg(long, allow_hyphen_values = true)]
    pub min: Option<f64>,
    /// random kinds: highest level (V).
    #[arg(long, allow_hyphen_values = true)]
    pub max: Option<f64>,
    /// random-hold: hold time of each level (s).
    #[arg(long, allow_negative_numbers = true)]
    pub hold: Option<f64>,
    /// random-steps, random-segments: shortest hold (s).
    #[arg(long, allow_negative_numbers = true)]
    pub min_hold: Option<f64>,
    /// random-steps, random-segments: longest hold (s).
    #[arg(long, allow_negative_numbers = true)]
    pub max_hold: Option<f64>,
    /// random-steps: hold times uniform (as the MATLAB tool) or log-uniform (even energy per
    /// decade between 1/max-hold and 1/min-hold: a broadband signal).
    #[arg(long, value_parser = ["uniform", "log"])]
    pub hold_spacing: Option<String>,
    /// random-segments: up to 4 segments DURATION:MIN:MAX (s, V, V), comma-separated, e.g.
    /// 2:-0.5:0.5,2:-0.33:0.33.
    #[arg(long, allow_hyphen_values = true)]
    pub segments: Option<String>,
    /// step: time before the step (s).
    #[arg(long, allow_negative_numbers = true)]
    pub step_time: Option<f64>,
    /// step: level before the step (V).
    #[arg(long, allow_hyphen_values = true)]
    pub initial: Option<f64>,
    /// prbs: shift-register order n (period 2^n - 1 bits).
    #[arg(long, allow_negative_numbers = true)]
    pub order: Option<u32>,
    /// prbs: samples each bit is held.
    #[arg(long, allow_negative_numbers = true)]
    pub clock_samples: Option<usize>,
    /// prbs: number of periods (instead of --duration).
    #[arg(long, allow_negative_numbers = true)]
    pub periods: Option<usize>,
    /// prbs: low level (V).
    #[arg(long, allow_hyphen_values = true)]
    pub low: Option<f64>,
    /// prbs: high level (V).
    #[arg(long, allow_hyphen_values = true)]
    pub high: Option<f64>,
    /// Output file: .csv, or .xlsx for Excel. Columns t (s) and u (V).
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
}

impl SignalArgs {
    /// The flags given, as (parameter name, value) pairs.
    fn flags(&self) -> Result<Vec<(&'static str, FlagValue)>> {
        use FlagValue::{Count, Number, Numbers, Word};
        let mut o: Vec<(&'static str, FlagValue)> = Vec::new();
        let mut put = |k: &'static str, v: Option<FlagValue>| {
            if let Some(v) = v {
                o.push((k, v));
            }
        };
        let count = |n: usize| Count(n as u64);
        put("amplitude", self.amplitude.map(Number));
        put("duration", self.duration.map(Number));
        put("freqs", self.freqs.clone().map(Numbers));
        put("samples_per_sine", self.samples_per_sine.map(count));
        put("tail_freqs", self.tail_freqs.clone().map(Numbers));
        put("tail_amplitude", self.tail_amplitude.map(Number));
        put("tail_duration", self.tail_duration.map(Number));
        put("phase", self.phase.clone().map(Word));
        put("peak", self.peak.map(Number));
        put("f0", self.f0.map(Number));
        put("f1", self.f1.map(Number));
        put("t1", self.t1.map(Number));
        put("min", self.min.map(Number));
        put("max", self.max.map(Number));
        put("hold", self.hold.map(Number));
        put("min_hold", self.min_hold.map(Number));
        put("max_hold", self.max_hold.map(Number));
        put("hold_spacing", self.hold_spacing.clone().map(Word));
        put("step_time", self.step_time.map(Number));
        put("initial", self.initial.map(Number));
        put("order", self.order.map(|n| Count(n.into())));
        put("clock_samples", self.clock_samples.map(count));
        put("periods", self.periods.map(count));
        put("low", self.low.map(Number));
        put("high", self.high.map(Number));
        if let Some(text) = &self.segments {
            o.push(("segments", FlagValue::Segments(parse_segments(text)?)));
        }
        Ok(o)
    }

    /// The kind's defaults with the flags applied.
    pub fn spec(&self) -> Result<SignalSpec> {
        Ok(SignalSpec::from_flags(&self.kind, &self.flags()?)?)
    }
}

pub fn run(command: &SignalCommand) -> Result<()> {
    match (&command.design, &command.kind) {
        (Some(Design::Design(a)), _) => crate::design::run(a),
        (None, Some(a)) => run_kind(a),
        (None, None) => bail!("give a signal kind ({}) or `design`", KINDS.join(", ")),
    }
}

fn run_kind(args: &SignalArgs) -> Result<()> {
    if !KINDS.contains(&args.kind.as_str()) {
        bail!(
            "unknown signal kind `{}`; choose one of {}",
            args.kind,
            KINDS.join(", ")
        );
    }
    check_output_path(&args.output, &[])?;
    let spec = args.spec()?;
    let u = spec.generate(args.fs, args.seed)?;
    let t: Vec<f64> = (0..u.len()).map(|n| n as f64 / args.fs).collect();
    sysid_io::write_table(&args.output, &[("t", &t), ("u", &u)])?;
    outln!(
        "{} signal, {} samples at {} Hz ({} s), seed {}, written to {}",
        spec.kind_name(),
        u.len(),
        args.fs,
        u.len() as f64 / args.fs,
        args.seed,
        args.output.display()
    );
    Ok(())
}
