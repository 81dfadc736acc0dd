//! The workbench's JSON API. Every handler is thin: it checks names against the workspace
//! and calls the code the commands call, so the page and the terminal give the same results
//! and the same messages.

use super::jobs::Job;
use super::workspace::Area;
use super::{ApiError, Shared};
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, Path, Query, State};
use axum::http::{header, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use clap::CommandFactory;
use futures_util::stream::{self, Stream};
use serde::Deserialize;
use serde_json::{json, Value};
use std::convert::Infallible;
use std::sync::Arc;
use std::time::Duration;
use sysid_core::optim::{Control, Progress};
use sysid_core::signal::{parse_segments, FlagValue, SignalSpec, KINDS};
use sysid_core::Mode;
use sysid_io::{ModelFile, ReadOptions};

type ApiResult<T> = Result<T, ApiError>;

/// Longest signal the preview computes (samples): 400 s at 2500 Hz.
const PREVIEW_SAMPLES: usize = 1_000_000;

/// Pause between two batches of a job's stream: at most 20 updates a second, however fast
/// the epochs come.
const STREAM_BATCH: Duration = Duration::from_millis(50);

pub fn routes(app: Shared) -> Router<Shared> {
    Router::new()
        .route(
            "/api/health",
            get(|| async { Json(json!({ "status": "ok" })) }),
        )
        .route("/api/memory", get(memory))
        .route("/api/signals", get(signal_kinds))
        .route("/api/signals/preview", post(signal_preview))
        .route("/api/signals/save", post(signal_save))
        .route("/api/files", get(list_data))
        .route(
            "/api/files/{name}",
            get(download_data).put(upload_data).delete(delete_data),
        )
        .route("/api/files/{name}/data", get(file_data))
        .route("/api/train/form", get(train_form))
        .route("/api/signals/design/form", get(design_form))
        .route("/api/signals/design", post(signal_design))
        .route("/api/train", post(train))
        .route("/api/jobs", get(list_jobs))
        .route("/api/jobs/{id}", get(job))
        .route("/api/jobs/{id}/events", get(job_events))
        .route("/api/jobs/{id}/cancel", post(cancel_job))
        .route("/api/models", get(list_models))
        .route("/api/models/{name}", get(download_model))
        .route("/api/models/{name}/rename", post(rename_model))
        .route("/api/models/{name}/c/{part}", get(export_c))
        .route("/api/eval", post(eval))
        .route("/api/experiment/check", post(experiment_check))
        .route("/api/experiment", post(experiment))
        .route("/api/analysis", post(analysis))
        .route("/api/study", post(study))
        .route("/api/reports", get(list_reports))
        .route("/api/reports/{name}", get(report))
        .layer(DefaultBodyLimit::max(app.max_upload))
}

/// The server's resident memory (from /proc on Linux), for the page's status line.
async fn memory(State(app): State<Shared>) -> Json<Value> {
    let rss_kb = std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmRSS:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        });
    Json(json!({ "rss_kb": rss_kb, "jobs": app.jobs.all().len() }))
}

// ---- signals ----

/// Every kind with its parameters: the description `signal KIND --help` is made from.
async fn signal_kinds() -> ApiResult<Json<Value>> {
    let kinds = KINDS
        .iter()
        .map(|kind| Ok(json!({ "kind": kind, "parameters": SignalSpec::parameters(kind)? })))
        .collect::<sysid_core::Result<Vec<Value>>>()
        .map_err(ApiError::internal)?;
    Ok(Json(json!({ "kinds": kinds })))
}

#[derive(Deserialize)]
struct SignalRequest {
    kind: String,
    #[serde(default = "thesis_rate")]
    fs: f64,
    #[serde(default = "one")]
    seed: u64,
    /// Parameter name to value, as the form holds them: numbers, lists of numbers, words,
    /// segments as `DURATION:MIN:MAX,...`.
    #[serde(default)]
    params: serde_json::Map<String, Value>,
}

fn thesis_rate() -> f64 {
    2500.0
}

fn one() -> u64 {
    1
}

impl SignalRequest {
    fn spec(&self) -> ApiResult<SignalSpec> {
        let known = SignalSpec::parameters(&self.kind).map_err(|e| ApiError::bad(e.to_string()))?;
        let mut flags = Vec::new();
        for (name, value) in &self.params {
            if value.is_null() || value == "" {
                continue;
            }
            let Some(p) = known.iter().find(|p| p.name == name) else {
                return Err(ApiError::bad(format!(
                    "the {} signal has no parameter `{name}`",
                    self.kind
                )));
            };
            let bad = || ApiError::bad(format!("{}: `{value}` is not a {}", p.flag, p.takes));
            let number = |v: &Value| {
                v.as_f64()
                    .or_else(|| v.as_str().and_then(|s| s.trim().parse().ok()))
            };
            let flag = match p.takes {
                "number" => FlagValue::Number(number(value).ok_or_else(bad)?),
                "count" => FlagValue::Count(
                    value
                        .as_u64()
                        .or_else(|| value.as_str().and_then(|s| s.trim().parse().ok()))
                        .ok_or_else(bad)?,
                ),
                "numbers" => FlagValue::Numbers(
                    match value {
                        Value::Array(a) => a.iter().map(number).collect::<Option<_>>(),
                        Value::String(s) => s.split(',').map(|x| x.trim().parse().ok()).collect(),
                        v => number(v).map(|x| vec![x]),
                    }
                    .ok_or_else(bad)?,
                ),
                "word" => FlagValue::Word(value.as_str().ok_or_else(bad)?.to_string()),
                _ => FlagValue::Segments(
                    parse_segments(value.as_str().ok_or_else(bad)?)
                        .map_err(|e| ApiError::bad(e.to_string()))?,
                ),
            };
            flags.push((p.name, flag));
        }
        SignalSpec::from_flags(&self.kind, &flags).map_err(|e| ApiError::bad(e.to_string()))
    }

    fn generate(&self, limit: usize) -> ApiResult<(SignalSpec, Vec<f64>)> {
        let spec = self.spec()?;
        let n = spec
            .samples(self.fs)
            .map_err(|e| ApiError::bad(e.to_string()))?;
        if n > limit {
            return Err(ApiError::bad(format!(
                "{n} samples: more than the {limit} the workbench makes at once"
            )));
        }
        let u = spec
            .generate(self.fs, self.seed)
            .map_err(|e| ApiError::bad(e.to_string()))?;
        Ok((spec, u))
    }
}

/// The signal and its amplitude spectrum, for the form's live preview.
async fn signal_preview(Json(r): Json<SignalRequest>) -> ApiResult<Json<Value>> {
    let (spec, u) =
        tokio::task::spawn_blocking(move || r.generate(PREVIEW_SAMPLES).map(|s| (s, r.fs)))
            .await
            .map_err(ApiError::internal)?
            .map(|((spec, u), fs)| (spec, (u, fs)))?;
    let (u, fs) = u;
    let (freq, amplitude) = sysid_report::amplitude_spectrum(&u, fs);
    Ok(Json(json!({
        "spec": spec,
        "fs": fs,
        "samples": u.len(),
        "u": u,
        "spectrum": { "freq_hz": freq, "amplitude": amplitude },
    })))
}

#[derive(Deserialize)]
struct SaveSignal {
    #[serde(flatten)]
    signal: SignalRequest,
    /// The data file to write (`.csv` or `.xlsx`).
    name: String,
}

async fn signal_save(
    State(app): State<Shared>,
    Json(r): Json<SaveSignal>,
) -> ApiResult<Json<Value>> {
    let path = app.workspace.path(Area::Data, &r.name)?;
    sysid_io::check_table_path(&path).map_err(|e| ApiError::bad(e.to_string()))?;
    let fs = r.signal.fs;
    let (_, u) = r.signal.generate(sysid_core::signal::MAX_SAMPLES)?;
    let t: Vec<f64> = (0..u.len()).map(|n| n as f64 / fs).collect();
    sysid_io::write_table(&path, &[("t", &t), ("u", &u)])
        .map_err(|e| ApiError::internal(e.to_string()))?;
    Ok(Json(json!({ "name": r.name, "samples": u.len() })))
}

// ---- data files ----

fn listing(files: Vec<(String, u64, u64)>) -> Json<Value> {
    Json(Value::Array(
        files
            .into_iter()
            .map(|(name, bytes, modified)| json!({ "name": name, "bytes": bytes, "modified": modified }))
            .collect(),
    ))
}

async fn list_data(State(app): State<Shared>) -> ApiResult<Json<Value>> {
    Ok(listing(app.workspace.list(Area::Data)?))
}

fn download(path: &std::path::Path, name: &str, kind: &str) -> ApiResult<Response> {
    let bytes = std::fs::read(path).map_err(ApiError::internal)?;
    Ok((
        [
            (header::CONTENT_TYPE, kind.to_string()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"{name}\""),
            ),
        ],
        bytes,
    )
        .into_response())
}

async fn download_data(State(app): State<Shared>, Path(name): Path<String>) -> ApiResult<Response> {
    let path = app.workspace.existing(Area::Data, &name)?;
    download(&path, &name, "application/octet-stream")
}

/// Stores an upload, after reading it as the data reader would: a file that does not read
/// is refused with the reader's message and never lands in the workspace.
async fn upload_data(
    State(app): State<Shared>,
    Path(name): Path<String>,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<Json<Value>> {
    let body = body.map_err(|e| {
        if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
            ApiError {
                status: StatusCode::PAYLOAD_TOO_LARGE,
                message: format!(
                    "`{name}` is larger than the upload limit of {} MB (serve --max-upload-mb)",
                    app.max_upload / 1_000_000
                ),
            }
        } else {
            ApiError::bad(e.body_text())
        }
    })?;
    let path = app.workspace.path(Area::Data, &name)?;
    let checked = {
        let path = path.clone();
        tokio::task::spawn_blocking(move || {
            let file = std::path::Path::new(path.file_name().unwrap_or_default());
            // A record (input and output), else an excitation: a column u alone.
            let record = sysid_io::read_dataset_from(&body, file, &ReadOptions::default());
            let loaded = record.or_else(|e: sysid_io::IoError| {
                let u = sysid_io::ColumnSel::Name("u".into());
                let input = ReadOptions {
                    inputs: vec![u.clone()],
                    outputs: vec![u],
                    ..ReadOptions::default()
                };
                let mut loaded = sysid_io::read_dataset_from(&body, file, &input).map_err(|_| e)?;
                loaded
                    .notes
                    .push("an input without an output: an excitation to play".into());
                Ok::<_, sysid_io::IoError>(loaded)
            });
            loaded.map(|loaded| (loaded, body))
        })
        .await
        .map_err(ApiError::internal)?
    };
    let (loaded, body) = checked.map_err(|e| ApiError::bad(e.to_string()))?;
    sysid_io::atomic_write(&path, |w| w.write_all(&body))
        .map_err(|e| ApiError::internal(e.to_string()))?;
    Ok(Json(json!({
        "name": name,
        "bytes": body.len(),
        "samples": loaded.dataset.len(),
        "fs": loaded.dataset.fs(),
        "notes": loaded.notes,
    })))
}

async fn delete_data(
    State(app): State<Shared>,
    Path(name): Path<String>,
) -> ApiResult<Json<Value>> {
    let path = app.workspace.existing(Area::Data, &name)?;
    std::fs::remove_file(path).map_err(ApiError::internal)?;
    Ok(Json(json!({ "deleted": name })))
}

#[derive(Deserialize)]
struct Channels {
    /// Input columns, comma-separated, as `--inputs`.
    inputs: Option<String>,
    /// Output columns, as `--outputs`.
    outputs: Option<String>,
    /// Sample rate (Hz) for a file without a time column, as `--fs`.
    fs: Option<f64>,
    /// Samples START:END, as `--range`.
    range: Option<String>,
}

impl Channels {
    /// The command line's data flags for these choices.
    fn data_args(&self, path: std::path::PathBuf) -> crate::data_args::DataArgs {
        let list = |s: &Option<String>| -> Vec<String> {
            s.as_deref()
                .map(|s| {
                    s.split(',')
                        .map(|c| c.trim().to_string())
                        .filter(|c| !c.is_empty())
                        .collect()
                })
                .unwrap_or_default()
        };
        crate::data_args::DataArgs {
            data: vec![path],
            inputs: list(&self.inputs),
            outputs: list(&self.outputs),
            time: None,
            fs: self.fs,
            range: self.range.clone().filter(|r| !r.trim().is_empty()),
            sheet: None,
        }
    }
}

/// A channel with its amplitude spectrum (DC left out), for the time and spectrum plots.
fn channel_json(c: &sysid_core::Channel, fs: f64) -> Value {
    let (freq, amplitude) = sysid_report::amplitude_spectrum(&c.data, fs);
    json!({
        "name": c.name,
        "unit": c.unit,
        "data": c.data,
        "spectrum": { "freq_hz": freq.get(1..), "amplitude": amplitude.get(1..) },
    })
}

/// A data file's channels, read with the same checks and notes as the commands.
async fn file_data(
    State(app): State<Shared>,
    Path(name): Path<String>,
    Query(c): Query<Channels>,
) -> ApiResult<Json<Value>> {
    let path = app.workspace.existing(Area::Data, &name)?;
    let (record, notes) = tokio::task::spawn_blocking(move || {
        let args = c.data_args(path.clone());
        args.read_part(&path, args.range.as_deref(), "range")
    })
    .await
    .map_err(ApiError::internal)??;
    let ds = &record.dataset;
    Ok(Json(json!({
        "name": name,
        "fs": ds.fs(),
        "samples": ds.len(),
        "inputs": ds.inputs().iter().map(|c| channel_json(c, ds.fs())).collect::<Vec<_>>(),
        "outputs": ds.outputs().iter().map(|c| channel_json(c, ds.fs())).collect::<Vec<_>>(),
        "notes": notes,
    })))
}

// ---- training ----

/// Train flags the page may not give: the server names the files itself, from the
/// workspace.
const TRAIN_PATH_FLAGS: [&str; 5] = ["--data", "--validation", "--from", "--output", "--physics"];

/// The flags of `command` with their help, defaults and choices, as its `--help` lists
/// them, less `skip` (the ones that name files, which the server names itself): the page's
/// forms are made from the commands' own descriptions, so the two cannot drift.
fn form_of(command: &clap::Command, skip: &[&str]) -> Json<Value> {
    let flags: Vec<Value> = command
        .get_arguments()
        .filter_map(|a| a.get_long().map(|l| (a, format!("--{l}"))))
        .filter(|(_, flag)| flag != "--help" && !skip.contains(&flag.as_str()))
        .map(|(a, flag)| {
            json!({
                "flag": flag,
                "help": a.get_help().map(|h| h.to_string()).unwrap_or_default(),
                "default": a.get_default_values().iter().map(|v| v.to_string_lossy().into_owned()).collect::<Vec<_>>().join(","),
                "choices": a.get_possible_values().iter().map(|v| v.get_name().to_string()).collect::<Vec<_>>(),
                "switch": !a.get_action().takes_values(),
                "value_name": a.get_value_names().and_then(|v| v.first()).map(|v| v.to_string()),
            })
        })
        .collect();
    Json(json!({ "flags": flags }))
}

/// Flags the train form leaves out: files, and the data options of a single file.
const TRAIN_SKIP: [&str; 13] = [
    "--data",
    "--validation",
    "--from",
    "--output",
    "--physics",
    "--quiet",
    "--inputs",
    "--outputs",
    "--time",
    "--fs",
    "--range",
    "--sheet",
    "--init",
];

/// Flags the design form leaves out: the files and the output format.
const DESIGN_SKIP: [&str; 3] = ["--output", "--model", "--json"];

async fn train_form() -> Json<Value> {
    let command = crate::Cli::command();
    form_of(
        command
            .find_subcommand("train")
            .expect("the train command exists"),
        &TRAIN_SKIP,
    )
}

async fn design_form() -> Json<Value> {
    let command = crate::Cli::command();
    let design = command
        .find_subcommand("signal")
        .and_then(|s| s.find_subcommand("design"))
        .expect("the signal design command exists");
    form_of(design, &DESIGN_SKIP)
}

#[derive(Deserialize)]
struct DesignRequest {
    /// `signal design`'s flags, as the command line takes them.
    #[serde(default)]
    args: Vec<String>,
    /// A rate model of the workspace to predict the angle on, instead of a plant.
    model: Option<String>,
    /// The data file to write.
    name: String,
}

/// `signal design` into the workspace; its summary (peak angle, band power, bound).
async fn signal_design(
    State(app): State<Shared>,
    Json(r): Json<DesignRequest>,
) -> ApiResult<Json<Value>> {
    refuse_path_flags(&r.args, &DESIGN_SKIP)?;
    let output = app.workspace.path(Area::Data, &r.name)?;
    let mut argv: Vec<String> = vec!["gimbal-sysid".into(), "signal".into(), "design".into()];
    argv.extend(r.args.iter().cloned());
    if let Some(m) = &r.model {
        argv.extend([
            "--model".into(),
            path_arg(app.workspace.existing(Area::Models, m)?),
        ]);
    }
    argv.extend(["--json".into(), "-o".into(), path_arg(output)]);
    let command = parse_command(&argv)?;
    tokio::task::spawn_blocking(move || {
        let (result, report) = crate::output::capture(|| match command {
            crate::Command::Signal(s) => crate::signal::run(&s),
            _ => Err(anyhow::anyhow!("not a signal command")),
        });
        result.map_err(|e| ApiError::bad(said(e, &argv)))?;
        serde_json::from_str::<Value>(&report)
            .map(Json)
            .map_err(ApiError::internal)
    })
    .await
    .map_err(ApiError::internal)?
}

/// Refuses flags in `args` that the server sets itself.
fn refuse_path_flags(args: &[String], flags: &[&str]) -> ApiResult<()> {
    match args.iter().find(|a| {
        flags
            .iter()
            .chain(&["-o"])
            .any(|f| *a == f || a.starts_with(&format!("{f}=")))
    }) {
        Some(flag) => Err(ApiError::bad(format!(
            "{flag}: the workbench names the files itself; choose them in the form"
        ))),
        None => Ok(()),
    }
}

#[derive(Deserialize)]
struct TrainRequest {
    /// Data files of the workspace to train on.
    data: Vec<String>,
    /// Early-stopping data: a data file of the workspace, or a range START:END.
    validation: Option<String>,
    /// hybrid: the starting physics, `thesis`, `hand-tuned` or a model of the workspace.
    physics: Option<String>,
    /// The model file to write.
    model: String,
    /// The other `train` flags, as the command line takes them.
    #[serde(default)]
    args: Vec<String>,
}

/// Starts a training job: `train` with the page's flags, the files named by the server.
async fn train(State(app): State<Shared>, Json(r): Json<TrainRequest>) -> ApiResult<Json<Value>> {
    refuse_path_flags(&r.args, &TRAIN_PATH_FLAGS)?;
    if r.data.is_empty() {
        return Err(ApiError::bad("choose at least one data file to train on"));
    }
    let mut argv: Vec<String> = vec!["gimbal-sysid".into(), "train".into()];
    argv.extend(r.args.iter().cloned());
    for name in &r.data {
        argv.push("--data".into());
        argv.push(path_arg(app.workspace.existing(Area::Data, name)?));
    }
    if let Some(v) = &r.validation {
        argv.push("--validation".into());
        argv.push(match app.workspace.existing(Area::Data, v) {
            Ok(path) => path_arg(path),
            Err(_) if v.contains(':') => v.clone(),
            Err(e) => return Err(e),
        });
    }
    if let Some(p) = &r.physics {
        argv.push("--physics".into());
        argv.push(match p.as_str() {
            "thesis" | "hand-tuned" => p.clone(),
            name => path_arg(app.workspace.existing(Area::Models, name)?),
        });
    }
    let output = app.workspace.path(Area::Models, &r.model)?;
    argv.extend(["-o".into(), path_arg(output), "--quiet".into()]);
    let args = match <crate::Cli as clap::Parser>::try_parse_from(&argv) {
        Ok(crate::Cli {
            command: crate::Command::Train(args),
        }) => args,
        Ok(_) => return Err(ApiError::internal("not a train command")),
        Err(e) => return Err(ApiError::bad(e.render().to_string().trim().to_string())),
    };
    let title = format!("train {} on {}", r.model, r.data.join(", "));
    let model = r.model.clone();
    let job = app.jobs.start("train", title, move |job| {
        let mut watch = JobWatch { job };
        let (result, report) =
            crate::output::capture(|| crate::train::run_watched(&args, &mut watch));
        let result = result
            .map(|()| json!({ "model": model }))
            .map_err(|e| said(e, &argv));
        (result, report)
    });
    Ok(Json(json!({ "job": job.id })))
}

fn path_arg(path: std::path::PathBuf) -> String {
    path.to_string_lossy().into_owned()
}

/// A training job's observer: every epoch becomes an event; cancel is read here.
struct JobWatch<'a> {
    job: &'a Job,
}

impl crate::train::Watch for JobWatch<'_> {
    fn observe(&mut self, p: &Progress) -> Control {
        let e = p.epoch;
        self.job.push(json!({
            "trial": p.trial,
            "trials": p.trials,
            "phase": p.phase,
            "epochs": p.epochs,
            "epoch": e.epoch,
            "mse": finite(e.mse),
            "val_mse": e.val_mse.map(finite),
            "mu": e.mu,
            "time_s": e.time_s,
        }));
        if self.job.cancelled() {
            Control::Cancel
        } else {
            Control::Continue
        }
    }
    fn finish(&mut self) {}
}

/// JSON has no infinity: a non-finite MSE is sent as null.
fn finite(v: f64) -> Value {
    if v.is_finite() {
        json!(v)
    } else {
        Value::Null
    }
}

// ---- jobs ----

async fn list_jobs(State(app): State<Shared>) -> Json<Value> {
    Json(Value::Array(
        app.jobs.all().iter().map(|j| j.summary(false)).collect(),
    ))
}

fn find_job(app: &Shared, id: u64) -> ApiResult<Arc<Job>> {
    app.jobs
        .get(id)
        .ok_or_else(|| ApiError::not_found(format!("no job {id}")))
}

async fn job(State(app): State<Shared>, Path(id): Path<u64>) -> ApiResult<Json<Value>> {
    Ok(Json(find_job(&app, id)?.summary(true)))
}

async fn cancel_job(State(app): State<Shared>, Path(id): Path<u64>) -> ApiResult<Json<Value>> {
    let job = find_job(&app, id)?;
    job.cancel();
    Ok(Json(job.summary(false)))
}

#[derive(Deserialize)]
struct From {
    /// Events already received.
    #[serde(default)]
    from: usize,
}

/// A job's events as they come: `epochs` (a batch of epoch records) and at the end one
/// `end` with the job's status and report.
async fn job_events(
    State(app): State<Shared>,
    Path(id): Path<u64>,
    Query(f): Query<From>,
) -> ApiResult<Sse<impl Stream<Item = Result<Event, Infallible>>>> {
    let job = find_job(&app, id)?;
    let changes = job.subscribe();
    let stream = stream::unfold(
        (job, changes, f.from, false),
        |(job, mut changes, sent, ended)| async move {
            if ended {
                return None;
            }
            loop {
                let (events, status) = job.since(sent);
                if !events.is_empty() {
                    let sent = sent + events.len();
                    let event = Event::default()
                        .event("epochs")
                        .id(sent.to_string())
                        .data(Value::Array(events).to_string());
                    tokio::time::sleep(STREAM_BATCH).await;
                    return Some((Ok(event), (job, changes, sent, false)));
                }
                if status.finished() {
                    let event = Event::default()
                        .event("end")
                        .data(job.summary(false).to_string());
                    return Some((Ok(event), (job, changes, sent, true)));
                }
                if changes.changed().await.is_err() {
                    return None;
                }
            }
        },
    );
    Ok(Sse::new(stream).keep_alive(KeepAlive::default()))
}

// ---- models ----

async fn list_models(State(app): State<Shared>) -> ApiResult<Json<Value>> {
    let files = app.workspace.list(Area::Models)?;
    let models: Vec<Value> = files
        .into_iter()
        .map(|(name, bytes, modified)| {
            let path = app.workspace.root().join("models").join(&name);
            let described = ModelFile::load(&path).map(|f| {
                json!({
                    "family": family(&f.model),
                    "trained": f.provenance.is_some(),
                    "data": f.provenance.as_ref().map(|p| p.data.iter().map(|d| d.file.rsplit('/').next().unwrap_or(&d.file).to_string()).collect::<Vec<_>>()),
                })
            });
            match described {
                Ok(mut v) => {
                    v["name"] = json!(name);
                    v["bytes"] = json!(bytes);
                    v["modified"] = json!(modified);
                    v
                }
                Err(e) => json!({ "name": name, "bytes": bytes, "modified": modified, "error": e.to_string() }),
            }
        })
        .collect();
    Ok(Json(Value::Array(models)))
}

fn family(m: &sysid_core::Model) -> String {
    match m {
        sysid_core::Model::Neural(n) => n.structure().kind().to_string(),
        sysid_core::Model::Physics(_) => "physics".into(),
        sysid_core::Model::Hybrid(_) => "hybrid".into(),
        sysid_core::Model::NeuralSs(_) => "neural-ss".into(),
    }
}

async fn download_model(
    State(app): State<Shared>,
    Path(name): Path<String>,
) -> ApiResult<Response> {
    let path = app.workspace.existing(Area::Models, &name)?;
    download(&path, &name, "application/json")
}

#[derive(Deserialize)]
struct Rename {
    to: String,
}

async fn rename_model(
    State(app): State<Shared>,
    Path(name): Path<String>,
    Json(r): Json<Rename>,
) -> ApiResult<Json<Value>> {
    let from = app.workspace.existing(Area::Models, &name)?;
    let to = app.workspace.path(Area::Models, &r.to)?;
    if to.exists() {
        return Err(ApiError::bad(format!("a model `{}` exists already", r.to)));
    }
    std::fs::rename(from, to).map_err(ApiError::internal)?;
    Ok(Json(json!({ "name": r.to })))
}

// ---- evaluation ----

#[derive(Deserialize)]
struct EvalRequest {
    model: String,
    data: String,
    /// one-step, k-step:K or free-run; default the model's own.
    mode: Option<String>,
    #[serde(default)]
    rest_start: bool,
    #[serde(default)]
    init: usize,
}

/// A model on a data file: its metrics and its output beside the measured one, as `eval`
/// scores it. A diverged free run answers with the part before it and the sample.
async fn eval(State(app): State<Shared>, Json(r): Json<EvalRequest>) -> ApiResult<Json<Value>> {
    let model_path = app.workspace.existing(Area::Models, &r.model)?;
    let data_path = app.workspace.existing(Area::Data, &r.data)?;
    tokio::task::spawn_blocking(move || -> ApiResult<Json<Value>> {
        let file = ModelFile::load(&model_path).map_err(|e| ApiError::bad(e.to_string()))?;
        let model = &file.model;
        let mode = match &r.mode {
            Some(m) => m
                .parse::<Mode>()
                .map_err(|e| ApiError::bad(e.to_string()))?,
            None => model.default_mode(),
        };
        let loaded = sysid_io::read_dataset(&data_path, &ReadOptions::default())
            .map_err(|e| ApiError::bad(e.to_string()))?;
        let start = crate::data_args::StartArgs {
            init: r.init,
            rest_start: r.rest_start,
        };
        let ds = start.prepare(model, &loaded.dataset);
        let measured: Vec<&[f64]> = ds.outputs().iter().map(|c| c.data.as_slice()).collect();
        let (prediction, error) = match model.predict(&ds, mode, r.init) {
            Ok(p) => (Some(p), None),
            Err(sysid_core::CoreError::Diverged { sample, partial }) => (
                Some(*partial),
                Some(json!({ "kind": "diverged", "sample": sample })),
            ),
            Err(e) => return Err(ApiError::bad(e.to_string())),
        };
        let metrics = match (&prediction, &error) {
            (Some(p), None) => Some(p.metrics(&ds)),
            _ => None,
        };
        Ok(Json(json!({
            "model": r.model,
            "data": r.data,
            "mode": mode.to_string(),
            "fs": ds.fs(),
            "measured": measured,
            "predicted": prediction.as_ref().map(|p| &p.outputs),
            "first": prediction.as_ref().map(|p| p.first),
            "metrics": metrics,
            "error": error,
        })))
    })
    .await
    .map_err(ApiError::internal)?
}

// ---- experiments ----

#[derive(Deserialize)]
struct ExperimentRequest {
    /// The input: a data file of the workspace, its column `u` (or `column`).
    input: String,
    #[serde(default = "input_column")]
    column: String,
    /// `virtual` (the twin served in the server) or a device URI (tcp://, serial://).
    device: String,
    /// For the virtual device: realtime (its clock) or fast.
    #[serde(default = "fast")]
    pace: String,
    /// Guard plant: simulate first, refuse beyond 80 % of the stop angle.
    guard_plant: Option<String>,
    /// auto, play or stream.
    mode: Option<String>,
    #[serde(default = "one_run")]
    repeat: usize,
    /// The record to write into the workspace's data.
    output: Option<String>,
}

fn input_column() -> String {
    "u".into()
}

fn fast() -> String {
    "fast".into()
}

fn one_run() -> usize {
    1
}

/// What the page shows before START: the input's peak and slew against the virtual
/// gimbal's limits, and the guard plant's predicted peak angle against its stops.
async fn experiment_check(
    State(app): State<Shared>,
    Json(r): Json<ExperimentRequest>,
) -> ApiResult<Json<Value>> {
    let path = app.workspace.existing(Area::Data, &r.input)?;
    tokio::task::spawn_blocking(move || -> ApiResult<Json<Value>> {
        let loaded = crate::plant::read_input(&path, &r.column, None)?;
        let ds = &loaded.dataset;
        let u = &ds.inputs()[0].data;
        let fs = ds.fs();
        let peak_u = u.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut prev = 0.0;
        let slew = u.iter().fold(0.0f64, |m, &v| {
            let s = (v - prev).abs() * fs;
            prev = v;
            m.max(s)
        });
        let twin = sysid_core::gimbal::TwinParams::default();
        let limits = sysid_device::virtual_gimbal::Limits::for_twin(&twin);
        let guard = match &r.guard_plant {
            Some(plant) => {
                let p = crate::plant::PlantSel {
                    plant: plant.clone(),
                }
                .params()?;
                let run = sysid_core::gimbal::simulate(&p, u, fs, 0)
                    .map_err(|e| ApiError::bad(e.to_string()))?;
                let peak = run.angle.iter().fold(0.0f64, |m, a| m.max(a.abs()));
                json!({
                    "plant": plant,
                    "peak_angle": peak,
                    "stop_angle": p.stops.angle,
                    "share_of_stop": peak / p.stops.angle,
                    "allowed_share": 0.8,
                })
            }
            None => Value::Null,
        };
        Ok(Json(json!({
            "samples": u.len(),
            "fs": fs,
            "seconds": u.len() as f64 / fs,
            "peak_u": peak_u,
            "slew": slew,
            "virtual_limits": { "u_max": limits.u_max, "slew_max": limits.slew_max, "angle_limit": limits.angle_limit },
            "guard": guard,
        })))
    })
    .await
    .map_err(ApiError::internal)?
}

/// A command's failure as the command line words it, with the flag of a refused setting.
fn said(e: anyhow::Error, argv: &[String]) -> String {
    crate::message(&crate::with_flag_of(e, argv.get(1..).unwrap_or_default()))
}

/// Parses `argv` as the command line would; its command.
fn parse_command(argv: &[String]) -> ApiResult<crate::Command> {
    <crate::Cli as clap::Parser>::try_parse_from(argv)
        .map(|c| c.command)
        .map_err(|e| ApiError::bad(e.render().to_string().trim().to_string()))
}

/// Starts an experiment job: `acquire` from the device (the virtual gimbal started for it,
/// on loopback), every DATA block streamed to the page, abort through cancel.
async fn experiment(
    State(app): State<Shared>,
    Json(r): Json<ExperimentRequest>,
) -> ApiResult<Json<Value>> {
    let input = app.workspace.existing(Area::Data, &r.input)?;
    let output_name = r.output.clone().unwrap_or_else(|| "run.csv".into());
    let output = app.workspace.path(Area::Data, &output_name)?;
    let virtual_device = r.device == "virtual";
    let device = if virtual_device {
        let argv: Vec<String> = [
            "gimbal-sysid",
            "virtual-gimbal",
            "--listen",
            "127.0.0.1:0",
            "--once",
            "--pace",
            &r.pace,
        ]
        .map(String::from)
        .to_vec();
        let crate::Command::VirtualGimbal(args) = parse_command(&argv)? else {
            return Err(ApiError::internal("not a virtual-gimbal command"));
        };
        let (gimbal, listener) = crate::device::bind_virtual_gimbal(&args)?;
        let port = listener.local_addr().map_err(ApiError::internal)?.port();
        std::thread::spawn(move || crate::device::serve_virtual_gimbal(&gimbal, &listener, true));
        format!("tcp://127.0.0.1:{port}")
    } else {
        r.device.clone()
    };
    let mut argv: Vec<String> = vec![
        "gimbal-sysid".into(),
        "acquire".into(),
        "--device".into(),
        device.clone(),
    ];
    argv.extend([
        "--input".into(),
        path_arg(input),
        "--column".into(),
        r.column.clone(),
    ]);
    argv.extend([
        "-o".into(),
        path_arg(output),
        "--quiet".into(),
        "--repeat".into(),
        r.repeat.to_string(),
    ]);
    if let Some(g) = &r.guard_plant {
        argv.extend(["--guard-plant".into(), g.clone()]);
    }
    if let Some(m) = &r.mode {
        argv.extend(["--mode".into(), m.clone()]);
    }
    let crate::Command::Acquire(args) = parse_command(&argv)? else {
        return Err(ApiError::internal("not an acquire command"));
    };
    let title = format!(
        "acquire {} from {} into {output_name}",
        r.input,
        if virtual_device {
            "the virtual gimbal"
        } else {
            &r.device
        }
    );
    let job = app.jobs.start("acquire", title, move |job| {
        let mut shown = 0usize;
        let (result, report) = crate::output::capture(|| {
            crate::device::run_acquire_watched(&args, &mut |channels, total| {
                let got = channels[0].len();
                // A repeat starts its channels again.
                if got < shown {
                    shown = 0;
                }
                job.push(json!({ "got": got, "total": total, "first": shown, "y": &channels[0][shown..] }));
                shown = got;
                !job.cancelled()
            })
        });
        let result = result
            .map(|()| json!({ "record": output_name, "device": device }))
            .map_err(|e| said(e, &argv));
        (result, report)
    });
    Ok(Json(json!({ "job": job.id })))
}

// ---- the study ----

#[derive(Deserialize)]
struct StudyRequest {
    /// The report's folder in the workspace.
    name: String,
    /// The reduced study (1 trial, 10 epochs).
    #[serde(default)]
    quick: bool,
    trials: Option<usize>,
    epochs: Option<usize>,
}

/// A study job's progress: stages and finished trainings as events, the running message at
/// most five times a second.
struct StudyWatch<'a> {
    job: &'a Job,
    done: std::sync::atomic::AtomicUsize,
    said: std::sync::Mutex<std::time::Instant>,
}

impl sysid_study::StudyProgress for StudyWatch<'_> {
    fn planned(&self, jobs: usize) {
        self.job.push(json!({ "planned": jobs }));
    }
    fn stage(&self, number: usize, name: &str, jobs: usize) {
        self.job
            .push(json!({ "stage": number, "name": name, "jobs": jobs }));
    }
    fn message(&self, text: &str) {
        let mut said = self.said.lock().unwrap_or_else(|e| e.into_inner());
        if said.elapsed() >= Duration::from_millis(200) {
            *said = std::time::Instant::now();
            self.job.push(json!({ "message": text }));
        }
    }
    fn job_done(&self) {
        let done = self.done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        self.job.push(json!({ "done": done }));
    }
}

async fn study(State(app): State<Shared>, Json(r): Json<StudyRequest>) -> ApiResult<Json<Value>> {
    let out = app.workspace.path(Area::Reports, &r.name)?;
    let mut argv: Vec<String> = vec![
        "gimbal-sysid".into(),
        "study".into(),
        "--out".into(),
        path_arg(out),
        "--quiet".into(),
    ];
    if r.quick {
        argv.push("--quick".into());
    }
    for (flag, v) in [("--trials", r.trials), ("--epochs", r.epochs)] {
        if let Some(v) = v {
            argv.extend([flag.to_string(), v.to_string()]);
        }
    }
    let crate::Command::Study(args) = parse_command(&argv)? else {
        return Err(ApiError::internal("not a study command"));
    };
    let name = r.name.clone();
    let job = app
        .jobs
        .start("study", format!("study into {name}"), move |job| {
            let watch = StudyWatch {
                job,
                done: Default::default(),
                said: std::sync::Mutex::new(std::time::Instant::now()),
            };
            let (result, report) = crate::output::capture(|| {
                crate::study::run_study(&args, &watch).map(|s| crate::study::print_study(&s))
            });
            (
                result
                    .map(|()| json!({ "report": name }))
                    .map_err(|e| said(e, &argv)),
                report,
            )
        });
    Ok(Json(json!({ "job": job.id })))
}

async fn list_reports(State(app): State<Shared>) -> ApiResult<Json<Value>> {
    let reports: Vec<Value> = app
        .workspace
        .list(Area::Reports)?
        .into_iter()
        .filter(|(name, _, _)| {
            app.workspace
                .root()
                .join("reports")
                .join(name)
                .join("report.html")
                .is_file()
        })
        .map(|(name, _, modified)| json!({ "name": name, "modified": modified }))
        .collect();
    Ok(Json(Value::Array(reports)))
}

/// A study's self-contained report.html (its figures are inside it).
async fn report(State(app): State<Shared>, Path(name): Path<String>) -> ApiResult<Response> {
    let path = app
        .workspace
        .existing(Area::Reports, &name)?
        .join("report.html");
    let html = std::fs::read(&path)
        .map_err(|_| ApiError::not_found(format!("the study `{name}` has no report yet")))?;
    Ok(([(header::CONTENT_TYPE, "text/html; charset=utf-8")], html).into_response())
}

// ---- analysis: Bode, residual tests, stability ----

#[derive(Deserialize)]
struct AnalysisRequest {
    models: Vec<String>,
    data: String,
    #[serde(default)]
    rest_start: bool,
    /// Highest frequency of the Bode diagram (Hz).
    max_freq: Option<f64>,
}

/// Runs `argv` as the command line would, its report captured; the report.
fn run_captured(argv: &[String]) -> ApiResult<String> {
    let command = parse_command(argv)?;
    let (result, report) = crate::output::capture(|| match command {
        crate::Command::Validate(a) => crate::validate::run(&a),
        crate::Command::Plot(a) => crate::plot::run(&a),
        _ => Err(anyhow::anyhow!("not a command the analysis runs")),
    });
    result.map_err(|e| ApiError::bad(said(e, argv)))?;
    Ok(report)
}

/// The Bode diagram of the data's estimate against every model (the figure `plot bode`
/// draws, as SVG) and, per model, `validate`'s residual tests and stability verdict.
async fn analysis(
    State(app): State<Shared>,
    Json(r): Json<AnalysisRequest>,
) -> ApiResult<Json<Value>> {
    let data = path_arg(app.workspace.existing(Area::Data, &r.data)?);
    let models = r
        .models
        .iter()
        .map(|m| {
            Ok((
                m.clone(),
                path_arg(app.workspace.existing(Area::Models, m)?),
            ))
        })
        .collect::<ApiResult<Vec<_>>>()?;
    if models.is_empty() {
        return Err(ApiError::bad("choose at least one model"));
    }
    tokio::task::spawn_blocking(move || -> ApiResult<Json<Value>> {
        let rest: Vec<String> = r
            .rest_start
            .then(|| "--rest-start".to_string())
            .into_iter()
            .collect();
        let mut validated = Vec::new();
        for (name, path) in &models {
            let mut argv: Vec<String> = [
                "gimbal-sysid",
                "validate",
                "--json",
                "--model",
                path,
                "--data",
                &data,
            ]
            .map(String::from)
            .to_vec();
            argv.extend(rest.iter().cloned());
            let report = run_captured(&argv);
            validated.push(
                match report
                    .and_then(|t| serde_json::from_str::<Value>(&t).map_err(ApiError::internal))
                {
                    Ok(v) => json!({
                        "model": name,
                        "stability": v["stability"]["verdict"],
                        "reasons": v["stability"]["reasons"],
                        "whiteness_pass": v["whiteness_pass"],
                        "independence_pass": v["independence_pass"],
                        "residual_tests": v["residual_tests"],
                    }),
                    Err(e) => json!({ "model": name, "error": e.message }),
                },
            );
        }
        static FIGURES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let svg = std::env::temp_dir().join(format!(
            "gimbal-sysid-bode-{}-{}.svg",
            std::process::id(),
            FIGURES.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
        ));
        let mut argv: Vec<String> = ["gimbal-sysid", "plot", "bode", "--data", &data]
            .map(String::from)
            .to_vec();
        for (_, path) in &models {
            argv.extend(["--model".into(), path.clone()]);
        }
        argv.extend(rest.iter().cloned());
        if let Some(f) = r.max_freq {
            argv.extend(["--max-freq".into(), f.to_string()]);
        }
        argv.extend(["-o".into(), path_arg(svg.clone())]);
        let bode = run_captured(&argv)
            .and_then(|_| std::fs::read_to_string(&svg).map_err(ApiError::internal));
        let _ = std::fs::remove_file(&svg);
        Ok(Json(json!({
            "validate": validated,
            "bode_svg": bode.as_ref().ok(),
            "bode_error": bode.err().map(|e| e.message),
        })))
    })
    .await
    .map_err(ApiError::internal)?
}

// ---- C export ----

/// The model's C export (`export --lang c`): `part` `h` the header, `c` the source; the
/// prefix is the model's name made an identifier.
async fn export_c(
    State(app): State<Shared>,
    Path((name, part)): Path<(String, String)>,
) -> ApiResult<Response> {
    let path = app.workspace.existing(Area::Models, &name)?;
    let file = ModelFile::load(&path).map_err(|e| ApiError::bad(e.to_string()))?;
    let sample_rate = file
        .provenance
        .as_ref()
        .and_then(|p| p.data.first())
        .map_or(2500.0, |d| d.fs);
    let prefix = crate::export::identifier(name.trim_end_matches(".json"));
    let opts = sysid_io::COptions {
        prefix: prefix.clone(),
        sample_rate,
        provenance: vec![format!("from the workbench's model {name}")],
    };
    let (h, c) = sysid_io::c_files(&file.model, &opts).map_err(|e| ApiError::bad(e.to_string()))?;
    let (text, file_name) = match part.as_str() {
        "h" => (h, format!("{prefix}.h")),
        "c" => (c, format!("{prefix}.c")),
        other => return Err(ApiError::not_found(format!("no part `{other}`: h or c"))),
    };
    Ok((
        [
            (header::CONTENT_TYPE, "text/x-c; charset=utf-8".to_string()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"{file_name}\""),
            ),
        ],
        text,
    )
        .into_response())
}
