//! Analysis: Bode, residual tests and the stability verdict, through `plot bode` and `validate`.

use super::*;

#[derive(Deserialize)]
pub(super) struct AnalysisRequest {
    models: Vec<String>,
    data: String,
    #[serde(default)]
    rest_start: bool,
    /// Highest frequency of the Bode diagram (Hz).
    max_freq: Option<f64>,
}

/// Runs `argv` as the command line would, its report captured; the report.
pub(super) fn run_captured(argv: &[String]) -> ApiResult<String> {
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
pub(super) async fn analysis(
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
