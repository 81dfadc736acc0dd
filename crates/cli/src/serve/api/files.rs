//! Data files: listing, upload (read before it lands), download, delete, and their channels.

use super::*;

pub(super) fn listing(files: Vec<(String, u64, u64)>) -> Json<Value> {
    Json(Value::Array(
        files
            .into_iter()
            .map(|(name, bytes, modified)| json!({ "name": name, "bytes": bytes, "modified": modified }))
            .collect(),
    ))
}

pub(super) async fn list_data(State(app): State<Shared>) -> ApiResult<Json<Value>> {
    Ok(listing(app.workspace.list(Area::Data)?))
}

pub(super) fn download(path: &std::path::Path, name: &str, kind: &str) -> ApiResult<Response> {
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

pub(super) async fn download_data(
    State(app): State<Shared>,
    Path(name): Path<String>,
) -> ApiResult<Response> {
    let path = app.workspace.existing(Area::Data, &name)?;
    download(&path, &name, "application/octet-stream")
}

/// Stores an upload, after reading it as the data reader would: a file that does not read
/// is refused with the reader's message and never lands in the workspace.
pub(super) async fn upload_data(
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

pub(super) async fn delete_data(
    State(app): State<Shared>,
    Path(name): Path<String>,
) -> ApiResult<Json<Value>> {
    let path = app.workspace.existing(Area::Data, &name)?;
    std::fs::remove_file(path).map_err(ApiError::internal)?;
    Ok(Json(json!({ "deleted": name })))
}

#[derive(Deserialize)]
pub(super) struct Channels {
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
pub(super) fn channel_json(c: &sysid_core::Channel, fs: f64) -> Value {
    let (freq, amplitude) = sysid_report::amplitude_spectrum(&c.data, fs);
    json!({
        "name": c.name,
        "unit": c.unit,
        "data": c.data,
        "spectrum": { "freq_hz": freq.get(1..), "amplitude": amplitude.get(1..) },
    })
}

/// A data file's channels, read with the same checks and notes as the commands.
pub(super) async fn file_data(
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
