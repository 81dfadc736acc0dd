//! Training jobs, and the forms made from the commands' own flags.

use super::*;

/// Train flags the page may not give: the server names the files itself, from the
/// workspace.
pub(super) const TRAIN_PATH_FLAGS: [&str; 5] =
    ["--data", "--validation", "--from", "--output", "--physics"];

/// The flags of `command` with their help, defaults and choices, as its `--help` lists
/// them, less `skip` (the ones that name files, which the server names itself): the page's
/// forms are made from the commands' own descriptions, so the two cannot drift.
pub(super) fn form_of(command: &clap::Command, skip: &[&str]) -> Json<Value> {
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
pub(super) const TRAIN_SKIP: [&str; 13] = [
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
pub(super) const DESIGN_SKIP: [&str; 3] = ["--output", "--model", "--json"];

pub(super) async fn train_form() -> Json<Value> {
    let command = crate::Cli::command();
    form_of(
        command
            .find_subcommand("train")
            .expect("the train command exists"),
        &TRAIN_SKIP,
    )
}

pub(super) async fn design_form() -> Json<Value> {
    let command = crate::Cli::command();
    let design = command
        .find_subcommand("signal")
        .and_then(|s| s.find_subcommand("design"))
        .expect("the signal design command exists");
    form_of(design, &DESIGN_SKIP)
}

#[derive(Deserialize)]
pub(super) struct DesignRequest {
    /// `signal design`'s flags, as the command line takes them.
    #[serde(default)]
    args: Vec<String>,
    /// A rate model of the workspace to predict the angle on, instead of a plant.
    model: Option<String>,
    /// The data file to write.
    name: String,
}

/// `signal design` into the workspace; its summary (peak angle, band power, bound).
pub(super) async fn signal_design(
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
pub(super) fn refuse_path_flags(args: &[String], flags: &[&str]) -> ApiResult<()> {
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
pub(super) struct TrainRequest {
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
pub(super) async fn train(
    State(app): State<Shared>,
    Json(r): Json<TrainRequest>,
) -> ApiResult<Json<Value>> {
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
        // The kernels are the server's, selected when it started.
        Ok(crate::Cli {
            command: crate::Command::Train(args),
            ..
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

pub(super) fn path_arg(path: std::path::PathBuf) -> String {
    path.to_string_lossy().into_owned()
}

/// A training job's observer: every epoch becomes an event; cancel is read here.
pub(super) struct JobWatch<'a> {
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
pub(super) fn finite(v: f64) -> Value {
    if v.is_finite() {
        json!(v)
    } else {
        Value::Null
    }
}
