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

mod analysis;
mod c_export;
mod evaluation;
mod experiments;
mod files;
mod job_streams;
mod models;
mod signals;
mod study;
mod training;

use analysis::*;
use c_export::*;
use evaluation::*;
use experiments::*;
use files::*;
use job_streams::*;
use models::*;
use signals::*;
use study::*;
use training::*;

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
