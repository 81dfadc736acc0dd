//! `gimbal-sysid signal KIND`: flags are applied to the kind's default parameters by name,
//! so every parameter of every kind is reachable and a flag a kind lacks is refused.

use crate::data_args::check_output_path;
use anyhow::{bail, Context, Result};
use clap::Args;
use serde_json::{json, Map, Value};
use std::path::PathBuf;
use sysid_core::signal::{SignalSpec, KINDS};

#[derive(Args, Debug)]
pub struct SignalArgs {
    /// sines, sines-multi, multisine, chirp, random-hold, random-steps, random-segments,
    /// step or prbs.
    pub kind: String,
    /// Sample rate (Hz).
    #[arg(long, default_value_t = 2500.0, allow_negative_numbers = true, value_parser = crate::data_args::hertz)]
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
    fn overrides(&self) -> Result<Vec<(&'static str, Value)>> {
        let mut o: Vec<(&'static str, Value)> = Vec::new();
        let mut put = |k: &'static str, v: Option<Value>| {
            if let Some(v) = v {
                o.push((k, v));
            }
        };
        put("amplitude", self.amplitude.map(|v| json!(v)));
        put("duration", self.duration.map(|v| json!(v)));
        put("freqs", self.freqs.as_ref().map(|v| json!(v)));
        put("samples_per_sine", self.samples_per_sine.map(|v| json!(v)));
        put("tail_freqs", self.tail_freqs.as_ref().map(|v| json!(v)));
        put("tail_amplitude", self.tail_amplitude.map(|v| json!(v)));
        put("tail_duration", self.tail_duration.map(|v| json!(v)));
        put("phase", self.phase.as_ref().map(|v| json!(v)));
        put("peak", self.peak.map(|v| json!(v)));
        put("f0", self.f0.map(|v| json!(v)));
        put("f1", self.f1.map(|v| json!(v)));
        put("t1", self.t1.map(|v| json!(v)));
        put("min", self.min.map(|v| json!(v)));
        put("max", self.max.map(|v| json!(v)));
        put("hold", self.hold.map(|v| json!(v)));
        put("min_hold", self.min_hold.map(|v| json!(v)));
        put("max_hold", self.max_hold.map(|v| json!(v)));
        put("hold_spacing", self.hold_spacing.as_ref().map(|v| json!(v)));
        put("step_time", self.step_time.map(|v| json!(v)));
        put("initial", self.initial.map(|v| json!(v)));
        put("order", self.order.map(|v| json!(v)));
        put("clock_samples", self.clock_samples.map(|v| json!(v)));
        put("periods", self.periods.map(|v| json!(v)));
        put("low", self.low.map(|v| json!(v)));
        put("high", self.high.map(|v| json!(v)));
        // JSON has no NaN or infinity (they would become null): refuse them here, by flag.
        for (k, v) in &o {
            let numbers = v.as_array().map_or(std::slice::from_ref(v), Vec::as_slice);
            if numbers.iter().any(Value::is_null) {
                bail!(
                    "--{}: not a finite number (NaN and infinity are refused)",
                    k.replace('_', "-")
                );
            }
        }
        if let Some(text) = &self.segments {
            o.push(("segments", parse_segments(text)?));
        }
        Ok(o)
    }

    /// The kind's defaults with the flags applied.
    pub fn spec(&self) -> Result<SignalSpec> {
        let default = SignalSpec::default_for(&self.kind)?;
        let mut value = serde_json::to_value(&default)?;
        let fields = value
            .as_object_mut()
            .context("a signal spec is a JSON object")?;
        for (name, v) in self.overrides()? {
            apply(fields, &self.kind, name, v)?;
        }
        serde_json::from_value(value)
            .map_err(|e| anyhow::anyhow!("invalid signal parameters for {}: {e}", self.kind))
    }
}

/// Sets one parameter, mapping the generic flags onto the kind's own names: --amplitude to
/// the level limits of the random kinds and prbs, --duration to the sines' piece length.
fn apply(fields: &mut Map<String, Value>, kind: &str, name: &str, v: Value) -> Result<()> {
    let has = |f: &Map<String, Value>, k: &str| f.contains_key(k) || optional_field(kind, k);
    if has(fields, name) {
        fields.insert(name.into(), v);
        return Ok(());
    }
    match name {
        "amplitude" if fields.contains_key("min") => {
            let a = v.as_f64().unwrap_or(f64::NAN);
            fields.insert("min".into(), json!(-a));
            fields.insert("max".into(), json!(a));
        }
        "amplitude" if fields.contains_key("segments") => {
            let a = v.as_f64().unwrap_or(f64::NAN);
            if let Some(segs) = fields.get_mut("segments").and_then(Value::as_array_mut) {
                for s in segs {
                    s["min"] = json!(-a);
                    s["max"] = json!(a);
                }
            }
        }
        "amplitude" if fields.contains_key("low") => {
            let a = v.as_f64().unwrap_or(f64::NAN);
            fields.insert("low".into(), json!(-a));
            fields.insert("high".into(), json!(a));
        }
        "duration" if optional_field(kind, "seconds_per_sine") => {
            fields.remove("samples_per_sine");
            fields.insert("seconds_per_sine".into(), v);
        }
        _ => {
            // The flags this kind takes, optional ones (absent from the default) included.
            let mut names: Vec<String> = FLAGS
                .iter()
                .filter(|k| {
                    has(fields, k)
                        || match **k {
                            "amplitude" => ["min", "segments", "low"]
                                .iter()
                                .any(|f| fields.contains_key(*f)),
                            "duration" => optional_field(kind, "seconds_per_sine"),
                            _ => false,
                        }
                })
                .map(|k| format!("--{}", k.replace('_', "-")))
                .collect();
            names.sort();
            bail!(
                "--{} does not apply to the {kind} signal; its parameters are {}",
                name.replace('_', "-"),
                names.join(", ")
            )
        }
    }
    Ok(())
}

/// The parameters that have a flag, as [`SignalArgs::overrides`] names them.
const FLAGS: [&str; 26] = [
    "amplitude",
    "duration",
    "freqs",
    "samples_per_sine",
    "tail_freqs",
    "tail_amplitude",
    "tail_duration",
    "phase",
    "peak",
    "f0",
    "f1",
    "t1",
    "min",
    "max",
    "hold",
    "min_hold",
    "max_hold",
    "hold_spacing",
    "segments",
    "step_time",
    "initial",
    "order",
    "clock_samples",
    "periods",
    "low",
    "high",
];

/// Optional parameters that a default spec leaves out of its JSON.
fn optional_field(kind: &str, name: &str) -> bool {
    matches!(
        (kind, name),
        (
            "sines" | "sines-multi",
            "samples_per_sine" | "seconds_per_sine"
        ) | ("multisine", "peak")
            | ("chirp", "f1" | "t1")
            | ("prbs", "periods" | "duration")
    )
}

fn parse_segments(text: &str) -> Result<Value> {
    let segs = text
        .split(',')
        .map(|s| {
            let parts: Vec<&str> = s.split(':').collect();
            let nums = parts
                .iter()
                .map(|p| p.trim().parse::<f64>().ok().filter(|v| v.is_finite()))
                .collect::<Option<Vec<_>>>();
            match (parts.len(), nums) {
                (3, Some(n)) => Ok(json!({"duration": n[0], "min": n[1], "max": n[2]})),
                _ => bail!("--segments: `{s}` is not DURATION:MIN:MAX (three finite numbers)"),
            }
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Value::Array(segs))
}

pub fn run(args: &SignalArgs) -> Result<()> {
    if !KINDS.contains(&args.kind.as_str()) {
        bail!(
            "unknown signal kind `{}`; choose one of {}",
            args.kind,
            KINDS.join(", ")
        );
    }
    check_output_path(&args.output, &[])?;
    sysid_io::check_table_path(&args.output)?;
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
