//! Experiments: the safety check and `acquire` from the virtual gimbal or a device.

use super::*;

#[derive(Deserialize)]
pub(super) struct ExperimentRequest {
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

pub(super) fn input_column() -> String {
    "u".into()
}

pub(super) fn fast() -> String {
    "fast".into()
}

pub(super) fn one_run() -> usize {
    1
}

/// What the page shows before START: the input's peak and slew against the virtual
/// gimbal's limits, and the guard plant's predicted peak angle against its stops.
pub(super) async fn experiment_check(
    State(app): State<Shared>,
    Json(r): Json<ExperimentRequest>,
) -> ApiResult<Json<Value>> {
    let path = app.workspace.existing(Area::Data, &r.input)?;
    tokio::task::spawn_blocking(move || -> ApiResult<Json<Value>> {
        let loaded = crate::plant::read_input(&path, &r.column, None)?;
        let ds = &loaded.dataset;
        let u = &ds.inputs()[0].data;
        let fs = ds.fs();
        let peak_u = sysid_core::signal::design::peak(u).1;
        let slew = sysid_core::signal::design::slew(u, fs);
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
                let peak = sysid_core::signal::design::peak(&run.angle).1;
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
pub(super) fn said(e: anyhow::Error, argv: &[String]) -> String {
    crate::message(&crate::with_flag_of(e, argv.get(1..).unwrap_or_default()))
}

/// Parses `argv` as the command line would; its command.
pub(super) fn parse_command(argv: &[String]) -> ApiResult<crate::Command> {
    <crate::Cli as clap::Parser>::try_parse_from(argv)
        .map(|c| c.command)
        .map_err(|e| ApiError::bad(e.render().to_string().trim().to_string()))
}

/// Starts an experiment job: `acquire` from the device (the virtual gimbal started for it,
/// on loopback), every DATA block streamed to the page, abort through cancel.
pub(super) async fn experiment(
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
