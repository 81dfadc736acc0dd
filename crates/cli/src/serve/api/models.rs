//! Models: list, download, rename.

use super::*;

pub(super) async fn list_models(State(app): State<Shared>) -> ApiResult<Json<Value>> {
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

pub(super) fn family(m: &sysid_core::Model) -> String {
    match m {
        sysid_core::Model::Neural(n) => n.structure().kind().to_string(),
        sysid_core::Model::Physics(_) => "physics".into(),
        sysid_core::Model::Hybrid(_) => "hybrid".into(),
        sysid_core::Model::NeuralSs(_) => "neural-ss".into(),
        sysid_core::Model::Equations(_) => "equations".into(),
    }
}

pub(super) async fn download_model(
    State(app): State<Shared>,
    Path(name): Path<String>,
) -> ApiResult<Response> {
    let path = app.workspace.existing(Area::Models, &name)?;
    download(&path, &name, "application/json")
}

#[derive(Deserialize)]
pub(super) struct Rename {
    to: String,
}

pub(super) async fn rename_model(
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
