//! A model on a data file, as `eval` scores it.

use super::*;

#[derive(Deserialize)]
pub(super) struct EvalRequest {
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
pub(super) async fn eval(
    State(app): State<Shared>,
    Json(r): Json<EvalRequest>,
) -> ApiResult<Json<Value>> {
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
