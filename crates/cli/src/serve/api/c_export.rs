//! The C export of a model, as `export --lang c` writes it.

use super::*;

/// The model's C export (`export --lang c`): `part` `h` the header, `c` the source; the
/// prefix is the model's name made an identifier.
pub(super) async fn export_c(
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
        adapt: None,
        prefix: prefix.clone(),
        sample_rate,
        provenance: vec![format!("from the workbench's model {name}")],
        precision: sysid_io::Precision::F64,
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
