//! Signals: the kinds with their parameters, the live preview, saving, and `signal design`.

use super::*;

/// Every kind with its parameters: the description `signal KIND --help` is made from.
pub(super) async fn signal_kinds() -> ApiResult<Json<Value>> {
    let kinds = KINDS
        .iter()
        .map(|kind| Ok(json!({ "kind": kind, "parameters": SignalSpec::parameters(kind)? })))
        .collect::<sysid_core::Result<Vec<Value>>>()
        .map_err(ApiError::internal)?;
    Ok(Json(json!({ "kinds": kinds })))
}

#[derive(Deserialize)]
pub(super) struct SignalRequest {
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

pub(super) fn thesis_rate() -> f64 {
    2500.0
}

pub(super) fn one() -> u64 {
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
pub(super) async fn signal_preview(Json(r): Json<SignalRequest>) -> ApiResult<Json<Value>> {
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
pub(super) struct SaveSignal {
    #[serde(flatten)]
    signal: SignalRequest,
    /// The data file to write (`.csv` or `.xlsx`).
    name: String,
}

pub(super) async fn signal_save(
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
