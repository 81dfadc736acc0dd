//! The thesis study as a job, and its reports.

use super::*;

#[derive(Deserialize)]
pub(super) struct StudyRequest {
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
pub(super) struct StudyWatch<'a> {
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

pub(super) async fn study(
    State(app): State<Shared>,
    Json(r): Json<StudyRequest>,
) -> ApiResult<Json<Value>> {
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

pub(super) async fn list_reports(State(app): State<Shared>) -> ApiResult<Json<Value>> {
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
pub(super) async fn report(
    State(app): State<Shared>,
    Path(name): Path<String>,
) -> ApiResult<Response> {
    let path = app
        .workspace
        .existing(Area::Reports, &name)?
        .join("report.html");
    let html = std::fs::read(&path)
        .map_err(|_| ApiError::not_found(format!("the study `{name}` has no report yet")))?;
    Ok(([(header::CONTENT_TYPE, "text/html; charset=utf-8")], html).into_response())
}
