//! `gimbal-sysid acquire` and `gimbal-sysid virtual-gimbal`: experiments on a gimbal over the
//! device protocol (`docs/device-protocol.md`), and the digital twin served as such a gimbal.

use crate::data_args::check_output_path;
use crate::plant::{read_input, PlantSel};
use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use serde_json::json;
use std::collections::HashMap;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::time::Duration;
use sysid_core::gimbal::simulate;
use sysid_core::{Dataset, Mode};
use sysid_device::acquire::{acquire, HostFaults, Request, Run};
use sysid_device::error::code_name;
use sysid_device::link::{self, Uri};
use sysid_device::message::{Caps, PlayMode};
use sysid_device::virtual_gimbal::{Faults, Limits, Pace, VirtualGimbal};
use sysid_device::DeviceError;
use sysid_io::ModelFile;

#[derive(Args, Debug)]
pub struct AcquireArgs {
    /// The device: tcp://HOST:PORT or serial:///dev/PORT?baud=N.
    #[arg(long, value_name = "URI")]
    pub device: String,
    /// The input file (CSV, .xlsx or .mat), sampled at the device's rate.
    #[arg(long, value_name = "FILE")]
    pub input: PathBuf,
    /// The input column, by header name or number counted from 1.
    #[arg(long, default_value = "u", value_name = "COL")]
    pub column: String,
    /// Where to write the record (.csv or .xlsx): t, the input, the outputs and the extra
    /// channels; repeats go to NAME.run2.csv and on, the manifest to NAME.manifest.json.
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
    /// Runs of the same input.
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub repeat: usize,
    /// Simulate the input on this plant first (twin, linear or a plant file) and refuse it
    /// if the angle would pass --guard-fraction of the stop angle.
    #[arg(long, value_name = "twin|linear|FILE")]
    pub guard_plant: Option<String>,
    /// Simulate the input on this rate model first (its free-run rate less its rate with no
    /// input, integrated to an angle) and refuse it as --guard-plant does.
    #[arg(long, value_name = "FILE", conflicts_with = "guard_plant")]
    pub guard_model: Option<PathBuf>,
    /// The share of the stop angle a guarded input may reach.
    #[arg(long, default_value_t = 0.8, value_name = "FRACTION")]
    pub guard_fraction: f64,
    /// The stop angle (rad) the guard keeps to; default the guard plant's stops, else the
    /// device's angle limit.
    #[arg(long, value_name = "RAD")]
    pub stop_angle: Option<f64>,
    /// The device's watchdog (ms of link silence before it ramps down); 0 for its default.
    #[arg(long, default_value_t = 0, value_name = "MS")]
    pub watchdog_ms: u32,
    /// play: upload the input, then play it from the device's memory (the thesis's way);
    /// stream: keep the device's stream buffer filled while it plays (records longer than
    /// its memory); auto: play when the input fits the device's memory, else stream.
    #[arg(long, value_enum, default_value = "auto")]
    pub mode: ModeArg,
    /// Fault, for tests of a device's underrun handling: streaming, stop sending chunks
    /// for MS milliseconds once N samples have been sent.
    #[arg(long, value_name = "N:MS", hide = true)]
    pub fault_feed_stall: Option<String>,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModeArg {
    /// Play when the input fits the device's memory, else stream.
    Auto,
    /// Upload, then play from the device's memory.
    Play,
    /// Stream through the device's buffer.
    Stream,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PaceArg {
    /// One sample per tick of the sample clock.
    Realtime,
    /// As fast as the twin computes.
    Fast,
}

#[derive(Args, Debug)]
pub struct VirtualGimbalArgs {
    /// Address to listen on; port 0 picks a free one. Loopback unless told otherwise.
    #[arg(long, default_value = "127.0.0.1:0", value_name = "ADDR")]
    pub listen: String,
    /// Write the port listened on to this file (for scripts and tests with port 0).
    #[arg(long, value_name = "FILE")]
    pub port_file: Option<PathBuf>,
    #[command(flatten)]
    pub plant: PlantSel,
    /// Seed of the sensor noise, as `plant simulate --seed`.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// realtime (the device's clock) or fast.
    #[arg(long, value_enum, default_value = "realtime")]
    pub pace: PaceArg,
    /// Serve one session, then exit.
    #[arg(long)]
    pub once: bool,
    /// Largest |u| accepted (V).
    #[arg(long, value_name = "V")]
    pub u_max: Option<f64>,
    /// Largest slew accepted (V/s).
    #[arg(long, value_name = "V/S")]
    pub slew_max: Option<f64>,
    /// |angle| at which a run aborts (rad); default 90 % of the stop angle.
    #[arg(long, value_name = "RAD")]
    pub angle_limit: Option<f64>,
    /// Default watchdog: ms of link silence before a run ramps down.
    #[arg(long, value_name = "MS")]
    pub watchdog_ms: Option<u64>,
    /// Input samples the device stores for upload-then-play; default 10 minutes.
    #[arg(long, value_name = "N")]
    pub max_samples: Option<u32>,
    /// Samples of the stream buffer (records longer than the memory stream through it);
    /// 0: no streaming.
    #[arg(long, default_value_t = 8192, value_name = "N")]
    pub stream_buffer: u32,
    /// Fault: close the link after N samples of a run.
    #[arg(long, value_name = "N")]
    pub drop_after: Option<u32>,
    /// Fault: corrupt every K-th DATA frame.
    #[arg(long, value_name = "K")]
    pub corrupt_every: Option<u32>,
    /// Fault: stall MS milliseconds at sample N.
    #[arg(long, value_name = "N:MS")]
    pub stall: Option<String>,
    /// Fault: speak this protocol version.
    #[arg(long, value_name = "V")]
    pub protocol_version: Option<u8>,
}

pub fn run_acquire(a: &AcquireArgs) -> Result<()> {
    run_acquire_watched(a, &mut |_, _| true)
}

/// `acquire` with `watch` seeing the channels of the present run after every DATA block
/// (and the run's length); it returns false to abort the run (the workbench's abort).
pub fn run_acquire_watched(
    a: &AcquireArgs,
    watch: &mut dyn FnMut(&[Vec<f64>], usize) -> bool,
) -> Result<()> {
    check_output_path(&a.output, &[&a.input])?;
    sysid_io::check_table_path(&a.output)?;
    anyhow::ensure!(
        (1..=1000).contains(&a.repeat),
        "--repeat {}: must be between 1 and 1000",
        a.repeat
    );
    anyhow::ensure!(
        a.guard_fraction > 0.0 && a.guard_fraction <= 1.0,
        "--guard-fraction {}: must lie in (0, 1]",
        a.guard_fraction
    );
    let uri: Uri = a.device.parse()?;
    let feed_stall = a
        .fault_feed_stall
        .as_deref()
        .map(|s| parse_stall("--fault-feed-stall", s))
        .transpose()?
        .map(|(n, ms)| (n, Duration::from_millis(ms)));
    let loaded = read_input(&a.input, &a.column, None)?;
    let ds = &loaded.dataset;
    let u = ds.inputs()[0].data.clone();
    let guard = a
        .guard_plant
        .as_ref()
        .map(|p| PlantSel { plant: p.clone() }.params())
        .transpose()?;
    let guard_model = a
        .guard_model
        .as_ref()
        .map(|p| ModelFile::load(p))
        .transpose()?;
    let input_fs = ds.fs();
    let mut check = |caps: &Caps| -> sysid_device::Result<()> {
        if (input_fs - caps.sample_rate).abs() > 1e-6 * caps.sample_rate {
            return Err(DeviceError::Limit(format!(
                "{}: sampled at {input_fs} Hz; the device plays at {} Hz",
                a.input.display(),
                caps.sample_rate
            )));
        }
        let predicted = match (&guard, &guard_model) {
            (Some(p), _) => {
                let run = simulate(p, &u, caps.sample_rate, 0)
                    .map_err(|e| DeviceError::Limit(format!("the guard plant: {e}")))?;
                let stop = a.stop_angle.unwrap_or(p.stops.angle);
                Some(("plant", run.angle, stop))
            }
            (None, Some(file)) => {
                let angle = ModelAngle::new(&file.model, caps.sample_rate)
                    .angle(&u)
                    .map_err(|e| DeviceError::Limit(format!("the guard model: {e}")))?;
                let stop = a.stop_angle.unwrap_or(caps.angle_limit);
                if stop <= 0.0 {
                    return Err(DeviceError::Limit(
                        "the device has no angle limit: give --stop-angle for the guard".into(),
                    ));
                }
                Some(("model", angle, stop))
            }
            (None, None) => None,
        };
        if let Some((by, angle, stop)) = predicted {
            guard_check(by, &angle, stop, a.guard_fraction, caps.sample_rate)?;
        }
        Ok(())
    };
    let bar = crate::progress::bar(
        a.quiet,
        "acquire [{bar:30}] {pos}/{len} samples ({elapsed})",
    );
    let transport = link::connect(&uri, Duration::from_secs(5))?;
    let request = Request {
        input: &u,
        repeat: a.repeat,
        watchdog_ms: a.watchdog_ms,
        mode: match a.mode {
            ModeArg::Auto => None,
            ModeArg::Play => Some(PlayMode::Play),
            ModeArg::Stream => Some(PlayMode::Stream),
        },
        faults: HostFaults { feed_stall },
    };
    let started = std::time::SystemTime::now();
    let result = acquire(transport, &request, &mut check, &mut |got, total| {
        bar.set_length(total as u64);
        bar.set_position(got[0].len() as u64);
        watch(got, total)
    });
    bar.finish_and_clear();
    let sha = ds.source().map(|s| s.sha256.clone());
    let manifest = |caps: Option<&Caps>, runs: &[Run], files: &[PathBuf], error: Option<String>| {
        json!({
            "device": a.device,
            "caps": caps.map(caps_json),
            "input": { "file": a.input.display().to_string(), "sha256": sha, "samples": u.len(), "column": a.column },
            "repeats": a.repeat,
            "mode": runs.first().map(|r| mode_name(r.mode)),
            "started_unix_s": started.duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0),
            "runs": runs.iter().zip(files).map(|(r, f)| json!({
                "file": f.display().to_string(),
                "samples": r.channels.first().map_or(0, Vec::len),
                "seconds": r.seconds,
                "mode": mode_name(r.mode),
                "done": r.done.map(|d| json!({
                    "samples": d.samples, "late_ticks": d.late_ticks, "overruns": d.overruns,
                    "underruns": d.underruns, "aborted": d.aborted.map(code_name),
                })),
            })).collect::<Vec<_>>(),
            "error": error,
        })
    };
    match result {
        Ok((caps, runs)) => {
            let files: Vec<PathBuf> = (0..runs.len())
                .map(|k| run_path(&a.output, k, false))
                .collect();
            for (r, f) in runs.iter().zip(&files) {
                write_record(f, &caps, &u, r)?;
            }
            let m = manifest(Some(&caps), &runs, &files, None);
            write_json(&sibling(&a.output, "manifest.json", false), &m)?;
            if a.json {
                outln!("{m}");
            } else {
                for (r, f) in runs.iter().zip(&files) {
                    let d = r.done.expect("a complete run has its DONE");
                    outln!(
                        "{} samples at {} Hz from {} in {:.2} s ({}; {} late ticks, {} overruns, {} underruns), written to {}",
                        d.samples, caps.sample_rate, caps.name, r.seconds, mode_name(r.mode), d.late_ticks, d.overruns, d.underruns, f.display()
                    );
                }
            }
            Ok(())
        }
        Err(failed) => {
            let received: usize = failed
                .runs
                .iter()
                .map(|r| r.channels.first().map_or(0, Vec::len))
                .sum();
            if received == 0 {
                return Err(anyhow::Error::new(failed.error)
                    .context(format!("{}: nothing was recorded", a.device)));
            }
            let caps = failed.caps.as_ref().expect("samples came after CAPS");
            let files: Vec<PathBuf> = (0..failed.runs.len())
                .map(|k| run_path(&a.output, k, true))
                .collect();
            for (r, f) in failed.runs.iter().zip(&files) {
                write_record(f, caps, &u, r)?;
            }
            let m = manifest(
                Some(caps),
                &failed.runs,
                &files,
                Some(failed.error.to_string()),
            );
            write_json(&sibling(&a.output, "manifest.json", true), &m)?;
            let last = failed.runs.last().map_or(0, |r| r.channels[0].len());
            bail!(
                "{}: {}; what arrived ({last} of {} samples of run {}) is in {}, named partial",
                a.device,
                failed.error,
                u.len(),
                failed.runs.len(),
                files.last().expect("a run arrived").display()
            )
        }
    }
}

fn mode_name(m: PlayMode) -> &'static str {
    match m {
        PlayMode::Play => "play",
        PlayMode::Stream => "stream",
    }
}

/// `N:MS` of the stall flags.
fn parse_stall(flag: &str, s: &str) -> Result<(u32, u64)> {
    s.split_once(':')
        .and_then(|(n, ms)| Some((n.parse().ok()?, ms.parse().ok()?)))
        .with_context(|| format!("{flag} {s}: write SAMPLE:MS, e.g. 1000:800"))
}

/// The angle a rate model predicts for `u`: its free-run rate from rest less its free-run
/// rate with no input, integrated. A rate model knows no absolute angle, and what it
/// predicts with no input is its own offset error, which integrated would drift without
/// bound; the difference is the motion the input causes.
pub(crate) struct ModelAngle<'a> {
    model: &'a sysid_core::Model,
    fs: f64,
    /// The free-run rate with no input, by record length.
    at_rest: HashMap<usize, Vec<f64>>,
}

impl<'a> ModelAngle<'a> {
    pub(crate) fn new(model: &'a sysid_core::Model, fs: f64) -> Self {
        ModelAngle {
            model,
            fs,
            at_rest: HashMap::new(),
        }
    }

    fn rate(&self, u: &[f64]) -> sysid_core::Result<Vec<f64>> {
        let ds = Dataset::siso("predicted", self.fs, u.to_vec(), vec![0.0; u.len()])?;
        Ok(self.model.predict(&ds, Mode::FreeRun, 0)?.outputs.remove(0))
    }

    pub(crate) fn angle(&mut self, u: &[f64]) -> sysid_core::Result<Vec<f64>> {
        if !self.at_rest.contains_key(&u.len()) {
            let rest = self.rate(&vec![0.0; u.len()])?;
            self.at_rest.insert(u.len(), rest);
        }
        let rate = self.rate(u)?;
        let mut angle = 0.0;
        Ok(rate
            .iter()
            .zip(&self.at_rest[&u.len()])
            .map(|(r, r0)| {
                angle += (r - r0) / self.fs;
                angle
            })
            .collect())
    }
}

/// Refuses a predicted angle beyond `fraction` of `stop`, saying where and by how much.
fn guard_check(
    by: &str,
    angle: &[f64],
    stop: f64,
    fraction: f64,
    fs: f64,
) -> sysid_device::Result<()> {
    let (n, peak) = sysid_core::signal::design::peak(angle);
    if peak > fraction * stop {
        return Err(DeviceError::Limit(format!(
            "the guard {by} predicts |angle| {peak:.4} rad at sample {n} (t = {:.4} s): {:.0} % of the stop angle {stop} rad, over the {:.0} % allowed; lower the input's amplitude by {:.0} % or more",
            n as f64 / fs,
            100.0 * peak / stop,
            100.0 * fraction,
            100.0 * (1.0 - fraction * stop / peak)
        )));
    }
    Ok(())
}

/// The file of run `k` (0-based): the output itself, then NAME.run2.csv and on; partial
/// runs are all NAME.partial.runK.csv, so nothing that failed looks complete.
fn run_path(output: &Path, k: usize, partial: bool) -> PathBuf {
    let ext = output.extension().and_then(|e| e.to_str()).unwrap_or("csv");
    match (partial, k) {
        (false, 0) => output.to_path_buf(),
        (false, k) => sibling(output, &format!("run{}.{ext}", k + 1), false),
        (true, k) => sibling(output, &format!("run{}.{ext}", k + 1), true),
    }
}

/// `NAME.suffix` (or `NAME.partial.suffix`) beside `output` (NAME: its stem).
fn sibling(output: &Path, suffix: &str, partial: bool) -> PathBuf {
    let stem = output.file_stem().and_then(|s| s.to_str()).unwrap_or("run");
    let name = if partial {
        format!("{stem}.partial.{suffix}")
    } else {
        format!("{stem}.{suffix}")
    };
    output.with_file_name(name)
}

fn write_record(path: &Path, caps: &Caps, u: &[f64], run: &Run) -> Result<()> {
    let n = run.channels[0].len();
    let t: Vec<f64> = (0..n).map(|k| k as f64 / caps.sample_rate).collect();
    let mut cols: Vec<(&str, &[f64])> = vec![("t", &t), (caps.inputs[0].name.as_str(), &u[..n])];
    for (info, ch) in caps.outputs.iter().chain(&caps.extras).zip(&run.channels) {
        cols.push((info.name.as_str(), ch));
    }
    sysid_io::write_table(path, &cols)?;
    Ok(())
}

fn write_json(path: &Path, v: &serde_json::Value) -> Result<()> {
    sysid_io::atomic_write(path, |w| writeln!(w, "{v:#}"))
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

fn caps_json(c: &Caps) -> serde_json::Value {
    let chans = |l: &[sysid_device::message::ChannelInfo]| {
        l.iter()
            .map(|c| json!({"name": c.name, "unit": c.unit}))
            .collect::<Vec<_>>()
    };
    json!({
        "name": c.name, "version": c.version, "sample_rate": c.sample_rate,
        "inputs": chans(&c.inputs), "outputs": chans(&c.outputs), "extras": chans(&c.extras),
        "max_samples": c.max_samples, "stream_buffer": c.stream_buffer, "u_max": c.u_max,
        "slew_max": c.slew_max, "angle_limit": c.angle_limit, "watchdog_ms": c.watchdog_ms,
    })
}

pub fn run_virtual_gimbal(a: &VirtualGimbalArgs) -> Result<()> {
    let (gimbal, listener) = bind_virtual_gimbal(a)?;
    serve_virtual_gimbal(&gimbal, &listener, a.once)
}

/// The virtual gimbal `a` describes, bound to its address (the port written to
/// `--port-file`), not yet serving.
pub fn bind_virtual_gimbal(a: &VirtualGimbalArgs) -> Result<(VirtualGimbal, TcpListener)> {
    let params = a.plant.params()?;
    let mut limits = Limits::for_twin(&params);
    limits.u_max = a.u_max.unwrap_or(limits.u_max);
    limits.slew_max = a.slew_max.unwrap_or(limits.slew_max);
    limits.angle_limit = a.angle_limit.unwrap_or(limits.angle_limit);
    if let Some(ms) = a.watchdog_ms {
        limits.watchdog = Duration::from_millis(ms);
    }
    if let Some(n) = a.max_samples {
        anyhow::ensure!(
            n > 0,
            "--max-samples 0: the device must store at least 1 sample"
        );
        limits.max_samples = n;
    }
    limits.stream_buffer = a.stream_buffer;
    for (flag, v) in [("--u-max", limits.u_max), ("--slew-max", limits.slew_max)] {
        anyhow::ensure!(
            v.is_finite() && v > 0.0,
            "{flag} {v}: must be a positive number"
        );
    }
    let stall = a
        .stall
        .as_deref()
        .map(|s| parse_stall("--stall", s))
        .transpose()?;
    let gimbal = VirtualGimbal {
        params,
        seed: a.seed,
        pace: match a.pace {
            PaceArg::Realtime => Pace::Realtime,
            PaceArg::Fast => Pace::Fast,
        },
        limits,
        faults: Faults {
            drop_after: a.drop_after,
            corrupt_every: a.corrupt_every.filter(|k| *k > 0),
            stall,
            version: a.protocol_version,
        },
    };
    let listener =
        TcpListener::bind(&a.listen).with_context(|| format!("--listen {}", a.listen))?;
    let addr = listener.local_addr()?;
    if let Some(f) = &a.port_file {
        sysid_io::atomic_write(f, |w| writeln!(w, "{}", addr.port()))?;
    }
    eprintln!(
        "virtual gimbal listening on tcp://{addr} ({})",
        a.plant.plant
    );
    Ok((gimbal, listener))
}

/// Serves sessions on `listener` one after the other, logging each run; one only when
/// `once`.
pub fn serve_virtual_gimbal(
    gimbal: &VirtualGimbal,
    listener: &TcpListener,
    once: bool,
) -> Result<()> {
    loop {
        let transport = link::accept(listener)?;
        match gimbal.serve(transport) {
            Ok(runs) => {
                for r in runs {
                    match r.aborted {
                        None => eprintln!(
                            "run: {} samples, complete ({}, {} underruns)",
                            r.samples,
                            mode_name(r.mode),
                            r.underruns
                        ),
                        Some(c) => eprintln!(
                            "run aborted ({}) after {} samples ({}, {} underruns); VIN ramped from {} V to 0 V in {} samples",
                            code_name(c), r.samples, mode_name(r.mode), r.underruns, r.last_u, r.ramp_samples
                        ),
                    }
                }
            }
            Err(e) => eprintln!("session ended: {e}"),
        }
        if once {
            return Ok(());
        }
    }
}
