//! The control study: does the model that fits better give the controller that stabilises
//! better? Models of every family are trained on one twin record, a PI and a notched PID
//! are designed on each, and every controller is judged on the twin itself with the same
//! helicopter base motion: its margins measured there by an injected multisine, its
//! line-of-sight jitter, its rate error. The report (`control.md`, `control.html`,
//! `control.json`, `figures/`) has the table, Bode and jitter figures and the reading.

use anyhow::{Context, Result};
use serde::Serialize;
use serde_json::json;
use std::path::{Path, PathBuf};
use sysid_core::control::{
    self, closed_loop, line_of_sight, measured_margins, ControllerState, Design, DesignPlant,
    DesignSpec, LoopRun, LoopSpec, Margins, ModelMpc, MpcSettings, Notch, Plant, Structure,
};
use sysid_core::freq::FrequencyResponse;
use sysid_core::gimbal::base_motion::helicopter;
use sysid_core::gimbal::identify::lab_physics;
use sysid_core::gimbal::TwinParams;
use sysid_core::gimbal::{simulate, FitSettings, GimbalParams, HybridSettings, PhysicsModel};
use sysid_core::narx::{StructureKind, TrainSettings};
use sysid_core::optim::{Control, StopRules};
use sysid_core::signal::{HoldSpacing, RandomSteps, SignalSpec};
use sysid_core::ssm::NeuralSsSettings;
use sysid_core::train::{fit, Settings};
use sysid_core::{Dataset, Mode, Model};
use sysid_io::atomic_write;
use sysid_report::{BodeSeries, Document, Figure, Series, Table};

/// The loop's sample rate: the thesis's electronics (Hz).
const FS: f64 = 2500.0;
/// The excitation's signal seed (training record, then validation record).
const SIGNAL_SEEDS: (u64, u64) = (42, 43);

/// What the control study runs with.
#[derive(Debug, Clone, Serialize)]
pub struct ControlStudyConfig {
    /// The plant the data comes from and the loops are judged on.
    pub twin: TwinParams,
    /// Its name in the report.
    pub plant: String,
    /// Seed of the twin's sensor noise, the base motion and the margin measurement.
    pub seed: u64,
    /// Seconds each loop runs on the helicopter base.
    pub duration_s: f64,
    /// Shorter records and fewer epochs, for a quick look and the tests.
    pub quick: bool,
}

/// One controller judged on the twin.
#[derive(Debug, Clone, Serialize)]
pub struct ControlRow {
    /// The model it was designed on.
    pub model: String,
    /// The model's free-run R^2 on the validation record, and its one-step R^2 (the same for
    /// an output-error model).
    pub fit_free_run: f64,
    /// See `fit_free_run`.
    pub fit_one_step: f64,
    /// `PI` or `PID + notch`.
    pub controller: String,
    /// What the design predicted; `None` where no design was found (`note` says why).
    pub predicted: Option<Margins>,
    /// Measured on the twin; `None` where the loop could not be measured (`note`).
    pub measured: Option<Margins>,
    /// RMS of the inertial rate on the helicopter base (rad/s).
    pub rate_error_rms: Option<f64>,
    /// Line-of-sight jitter there (urad RMS).
    pub jitter_urad: Option<f64>,
    /// Share of the samples the amplifier saturated.
    pub saturation_share: Option<f64>,
    /// The regulator's mean cost of one control step on this machine (us), for the model
    /// predictive controller (the bench `cargo bench -p sysid-core --bench mpc` is the
    /// careful figure).
    pub step_cost_us: Option<f64>,
    /// Why a figure is missing.
    pub note: Option<String>,
}

impl ControlRow {
    /// The row of `controller` on `model` (with its fits), before it is judged.
    fn new(model: &str, (fit_free_run, fit_one_step): (f64, f64), controller: &str) -> Self {
        ControlRow {
            model: model.into(),
            fit_free_run,
            fit_one_step,
            controller: controller.into(),
            predicted: None,
            measured: None,
            rate_error_rms: None,
            jitter_urad: None,
            saturation_share: None,
            step_cost_us: None,
            note: None,
        }
    }

    /// The figures of its run on the base.
    fn ran(&mut self, run: &LoopRun) {
        self.rate_error_rms = Some(run.rate_error_rms);
        self.jitter_urad = Some(run.jitter_rad * 1e6);
        self.saturation_share = Some(run.saturation_share);
    }
}

/// A regulator with the time its steps take.
struct Timed<'a> {
    inner: &'a mut dyn control::Regulator,
    spent: std::time::Duration,
    steps: usize,
}

impl control::Regulator for Timed<'_> {
    fn fs(&self) -> f64 {
        self.inner.fs()
    }
    fn control(&mut self, r: f64, y: f64) -> f64 {
        let started = std::time::Instant::now();
        let u = self.inner.control(r, y);
        self.spent += started.elapsed();
        self.steps += 1;
        u
    }
}

/// The models the study designs on, trained on `train` as each family's CLI defaults do,
/// the physical ones from `start`.
fn models(train: &Dataset, start: GimbalParams, quick: bool) -> Result<Vec<(String, Model)>> {
    let epochs = |full: usize| if quick { full / 4 } else { full };
    let stop = |full: usize| StopRules {
        epochs: epochs(full),
        ..StopRules::default()
    };
    let physics = |p: GimbalParams| -> Result<Model> { Ok(Model::Physics(PhysicsModel::new(p)?)) };
    let trained = |s: Settings| -> Result<Model> {
        let checked = s.check(1, 1)?;
        Ok(fit(&checked, &[train], &[], &mut |_| Control::Continue)?.model)
    };
    let mut narx = TrainSettings::thesis(StructureKind::NarxSp, 2, vec![1, 2], vec![1, 2]);
    narx.stop = stop(200);
    // 25 encoder lags (10 ms): at 2500 Hz fewer amplify the gyro's noise into the state
    // (docs/state-models.md); with the default 3 its free run scored R^2 0.37 here.
    let neural_ss = NeuralSsSettings {
        encoder_lags: 25,
        stop: stop(NeuralSsSettings::default().stop.epochs),
        ..NeuralSsSettings::default()
    };
    Ok(vec![
        (
            "thesis-computed".into(),
            physics(GimbalParams::thesis_computed())?,
        ),
        (
            "hand-tuned".into(),
            physics(GimbalParams::thesis_hand_tuned())?,
        ),
        (
            "grey-box".into(),
            trained(Settings::GreyBox {
                start,
                settings: FitSettings::default(),
            })?,
        ),
        ("NARX-SP 2/2+2".into(), trained(Settings::Narx(narx))?),
        (
            "hybrid".into(),
            trained(Settings::Hybrid {
                start,
                from: None,
                settings: HybridSettings {
                    stop: stop(30),
                    ..HybridSettings::default()
                },
            })?,
        ),
        ("neural-ss".into(), trained(Settings::NeuralSs(neural_ss))?),
    ])
}

/// `seconds` of random steps (+-0.2 V, holds 0.4-50 ms log-spaced) through the twin.
fn record(cfg: &ControlStudyConfig, name: &str, seconds: f64, signal_seed: u64) -> Result<Dataset> {
    let u = SignalSpec::RandomSteps(RandomSteps {
        min: -0.2,
        max: 0.2,
        min_hold: 0.0004,
        max_hold: 0.05,
        hold_spacing: HoldSpacing::Log,
        duration: seconds,
    })
    .generate(FS, signal_seed)?;
    let y = simulate(&cfg.twin, &u, FS, cfg.seed)?.y;
    Ok(Dataset::siso(name, FS, u, y)?)
}

/// The two designs every model gets.
fn designs() -> [(&'static str, DesignSpec); 2] {
    [
        ("PI", DesignSpec::default()),
        (
            "PID + notch",
            DesignSpec {
                structure: Structure::Pid,
                notch: Notch::Auto,
                ..DesignSpec::default()
            },
        ),
    ]
}

/// The loop of `regulator` on the helicopter base `base`.
fn on_base(
    cfg: &ControlStudyConfig,
    base: &[f64],
    regulator: &mut dyn control::Regulator,
) -> Result<LoopRun> {
    Ok(closed_loop(
        &LoopSpec {
            twin: &cfg.twin,
            base_rate: base,
            command: &[],
            injection: &[],
            seed: cfg.seed,
        },
        regulator,
    )?)
}

/// What the study found, and the runs its figures draw.
pub struct ControlStudy {
    /// One row per model and controller.
    pub rows: Vec<ControlRow>,
    /// The files written.
    pub files: Vec<PathBuf>,
}

/// Runs the study and writes its report into `out`; `say` hears what it is doing.
pub fn run(cfg: &ControlStudyConfig, out: &Path, say: &dyn Fn(&str)) -> Result<ControlStudy> {
    let (train_s, valid_s) = if cfg.quick { (10.0, 5.0) } else { (20.0, 10.0) };
    let train = record(cfg, "train", train_s, SIGNAL_SEEDS.0)?;
    let valid = record(cfg, "validation", valid_s, SIGNAL_SEEDS.1)?;
    say("training the models");
    // The grey-box and hybrid models start from the plant's own lab tests (issue 20).
    let start = lab_physics(&cfg.twin, cfg.seed).context("the plant's torque and step tests")?;
    let models = models(&train, start, cfg.quick)?;
    let base = helicopter(cfg.duration_s, FS, cfg.seed)?;
    let mut rows = Vec::new();
    let mut plants = Vec::new();
    let mut hybrid_runs = Vec::new();
    let mut hybrid_mpc = None;
    for (name, model) in &models {
        say(&format!("designing on {name}"));
        let r2 = |mode| -> Result<f64> {
            let ds = model.at_rest(&valid, 0);
            Ok(model.evaluate(&ds, mode, 0)?[0].r2)
        };
        let (fit_free_run, fit_one_step) = (r2(Mode::FreeRun)?, r2(Mode::OneStep)?);
        let plant = Plant::of(model, FS);
        if let Ok(p) = &plant {
            plants.push((name.clone(), p.clone()));
        }
        for (label, spec) in designs() {
            let mut row = ControlRow::new(name, (fit_free_run, fit_one_step), label);
            match plant
                .as_ref()
                .map_err(|e| e.to_string())
                .and_then(|p| control::design(p, &spec).map_err(|e| e.to_string()))
            {
                Err(e) => row.note = Some(e),
                Ok(d) => {
                    judge(cfg, &base, &d, &mut row)?;
                    if name == "hybrid" {
                        hybrid_runs.push((label, d));
                    }
                }
            }
            rows.push(row);
        }
        if matches!(model, Model::Hybrid(_) | Model::NeuralSs(_)) {
            let (row, run) = mpc_row(cfg, &base, name, model, (fit_free_run, fit_one_step))?;
            rows.push(row);
            if name == "hybrid" {
                hybrid_mpc = run;
            }
        }
    }
    say("drawing the figures");
    let files = write(cfg, out, &rows, &plants, (&hybrid_runs, hybrid_mpc), &base)?;
    Ok(ControlStudy { rows, files })
}

/// The model predictive controller on `model` (default settings), run on the base, and its
/// loop's margins measured on the twin (it has no predicted ones).
fn mpc_row(
    cfg: &ControlStudyConfig,
    base: &[f64],
    name: &str,
    model: &Model,
    (fit_free_run, fit_one_step): (f64, f64),
) -> Result<(ControlRow, Option<LoopRun>)> {
    let mut row = ControlRow::new(name, (fit_free_run, fit_one_step), "MPC");
    let mut mpc = match ModelMpc::of(model, FS, &MpcSettings::default()) {
        Ok(m) => m,
        Err(e) => {
            row.note = Some(e.to_string());
            return Ok((row, None));
        }
    };
    // Its loop gain at the injection's amplitude, measured near the hybrid PI's crossover
    // and the gyro's resonance, from rest.
    let fresh = || ModelMpc::of(model, FS, &MpcSettings::default());
    match measured_margins(&cfg.twin, &mut fresh()?, (20.0, Some(150.0)), cfg.seed) {
        Ok(m) => row.measured = Some(m),
        Err(e) => row.note = Some(e.to_string()),
    }
    let mut timed = Timed {
        inner: &mut mpc,
        spent: std::time::Duration::ZERO,
        steps: 0,
    };
    let run = on_base(cfg, base, &mut timed)?;
    row.step_cost_us = Some(timed.spent.as_secs_f64() * 1e6 / timed.steps.max(1) as f64);
    row.ran(&run);
    Ok((row, Some(run)))
}

/// Fills `row` with the loop of `d` measured and run on the twin.
fn judge(cfg: &ControlStudyConfig, base: &[f64], d: &Design, row: &mut ControlRow) -> Result<()> {
    let p = d.margins;
    row.predicted = Some(p);
    match measured_margins(
        &cfg.twin,
        &mut ControllerState::new(&d.controller),
        (p.crossover_hz, p.phase_crossover_hz),
        cfg.seed,
    ) {
        Ok(m) => row.measured = Some(m),
        Err(e) => row.note = Some(e.to_string()),
    }
    let run = on_base(cfg, base, &mut ControllerState::new(&d.controller))?;
    row.ran(&run);
    Ok(())
}

fn cell(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// The Bode diagrams' frequencies (Hz): past the gyro's mode, into the notched PID's
/// phase crossover.
fn bode_grid() -> Vec<f64> {
    (0..300)
        .map(|i| 1.0 * 500f64.powf(i as f64 / 299.0))
        .collect()
}

fn bode_series(label: &str, f: &[f64], g: impl Fn(f64) -> faer::c64) -> BodeSeries {
    let h: Vec<faer::c64> = f.iter().map(|&f| g(f)).collect();
    crate::figures::bode_series(label, FrequencyResponse::exact(f.to_vec(), &h))
}

fn write(
    cfg: &ControlStudyConfig,
    out: &Path,
    rows: &[ControlRow],
    plants: &[(String, Plant)],
    (hybrid, hybrid_mpc): (&[(&str, Design)], Option<LoopRun>),
    base: &[f64],
) -> Result<Vec<PathBuf>> {
    let dir = out.join("figures");
    std::fs::create_dir_all(&dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let f = bode_grid();
    let plant_bode: Vec<BodeSeries> = plants
        .iter()
        .map(|(name, p)| bode_series(name, &f, |f| p.response(f)))
        .collect();
    let hybrid_plant = plants.iter().find(|(n, _)| n == "hybrid").map(|(_, p)| p);
    let loop_bode: Vec<BodeSeries> = hybrid_plant
        .map(|p| {
            hybrid
                .iter()
                .map(|(label, d)| {
                    bode_series(label, &f, |f| d.controller.response(f) * p.response(f))
                })
                .collect()
        })
        .unwrap_or_default();
    // The line of sight on the base with each hybrid-designed loop and the MPC (the open
    // loop's, some hundred times larger, would flatten them).
    let mut los = Vec::new();
    for (label, d) in hybrid {
        los.push((
            label.to_string(),
            on_base(cfg, base, &mut ControllerState::new(&d.controller))?,
        ));
    }
    los.extend(hybrid_mpc.map(|run| ("MPC".to_string(), run)));
    let t: Vec<f64> = (0..base.len()).map(|i| i as f64 / FS).collect();
    let jitter: Vec<Series> = los
        .iter()
        .map(|(label, run)| {
            let angle = line_of_sight(&run.inertial_rate, FS);
            Series::new(
                label.clone(),
                t.clone(),
                angle.iter().map(|v| v * 1e6).collect(),
            )
        })
        .collect();
    let mut figures = Vec::new();
    let mut draw = |stem: &str, caption: &str, f: &dyn Fn(&Path) -> Result<()>| -> Result<()> {
        for ext in ["png", "svg"] {
            f(&dir.join(format!("{stem}.{ext}")))?;
        }
        figures.push(Figure {
            png: PathBuf::from("figures").join(format!("{stem}.png")),
            svg: Some(PathBuf::from("figures").join(format!("{stem}.svg"))),
            caption: caption.into(),
        });
        Ok(())
    };
    draw(
        "control_plants",
        "Each model linearised at rest: amplifier input to gyro rate",
        &|p| {
            Ok(sysid_report::bode(
                p,
                "The models the controllers are designed on",
                "(rad/s)/V",
                &plant_bode,
            )?)
        },
    )?;
    if !loop_bode.is_empty() {
        draw("control_loops", "Loop gains designed on the hybrid", &|p| {
            Ok(sysid_report::bode(
                p,
                "Loop gain L = C G on the hybrid",
                "",
                &loop_bode,
            )?)
        })?;
    }
    draw(
        "control_jitter",
        "Line of sight on the helicopter base, about its trend",
        &|p| {
            Ok(sysid_report::time_series(
                p,
                "Line of sight on the twin, helicopter base",
                "time [s]",
                "inertial angle [urad]",
                &jitter,
                Some((1.0, 1.5f64.min(cfg.duration_s))),
            )?)
        },
    )?;
    let mut doc =
        Document::new("gimbal-sysid control study: does the better fit give the better loop?");
    doc.paragraph(format!(
        "Every model was trained on {} s of random steps through {} (signal seed {}, noise seed {}) and scored on {} s more (signal seed {}). On each, a PI and a PID with a notch at the most prominent resonance above the PI's crossover were designed for 45 deg and 6 dB at the highest crossover that keeps both; every controller was then run on {} itself, on the same {} s of helicopter base motion (seed {}), and its margins measured there by an injected multisine.",
        if cfg.quick { 10 } else { 20 },
        cfg.plant,
        SIGNAL_SEEDS.0,
        cfg.seed,
        if cfg.quick { 5 } else { 10 },
        SIGNAL_SEEDS.1,
        cfg.plant,
        cfg.duration_s,
        cfg.seed
    ));
    let header = [
        "model",
        "free-run R^2",
        "one-step R^2",
        "controller",
        "fc (Hz)",
        "PM pred",
        "PM twin",
        "GM pred",
        "GM twin",
        "rate RMS (rad/s)",
        "jitter (urad)",
        "step (us)",
    ];
    doc.table(Table {
        header: header.iter().map(|h| h.to_string()).collect(),
        rows: rows
            .iter()
            .map(|r| {
                let p = r.predicted.as_ref();
                let m = r.measured.as_ref();
                let unmeasured = r.predicted.is_some() && r.measured.is_none();
                vec![
                    r.model.clone(),
                    format!("{:.4}", r.fit_free_run),
                    format!("{:.4}", r.fit_one_step),
                    r.controller.clone(),
                    match (p, m) {
                        (Some(p), _) => format!("{:.2}", p.crossover_hz),
                        (None, Some(m)) => format!("{:.2} (twin)", m.crossover_hz),
                        (None, None) => "-".into(),
                    },
                    cell(p.map(|p| p.phase_margin_deg), 2),
                    if unmeasured {
                        "unstable".into()
                    } else {
                        cell(m.map(|m| m.phase_margin_deg), 2)
                    },
                    cell(p.map(|p| p.gain_margin_db), 2),
                    if unmeasured {
                        "unstable".into()
                    } else {
                        cell(m.map(|m| m.gain_margin_db), 2)
                    },
                    r.rate_error_rms.map_or("-".into(), |v| format!("{v:.3e}")),
                    cell(r.jitter_urad, 1),
                    cell(r.step_cost_us, 1),
                ]
            })
            .collect(),
    });
    let notes: Vec<String> = rows
        .iter()
        .filter_map(|r| {
            r.note
                .as_ref()
                .map(|n| format!("{}, {}: {n}", r.model, r.controller))
        })
        .collect();
    if !notes.is_empty() {
        doc.list(notes);
    }
    reading(&mut doc, rows);
    for f in figures.iter().cloned() {
        doc.figure(f);
    }
    let json = json!({
        "format": "gimbal-sysid-control-study",
        "format_version": 1,
        "program_version": env!("CARGO_PKG_VERSION"),
        "config": cfg,
        "rows": rows,
    });
    let mut files = Vec::new();
    let mut save = |name: &str, text: String| -> Result<()> {
        let path = out.join(name);
        atomic_write(&path, |w| w.write_all(text.as_bytes()))?;
        files.push(path);
        Ok(())
    };
    save("control.json", serde_json::to_string_pretty(&json)?)?;
    save("control.md", doc.to_markdown())?;
    save("control.html", doc.to_html(out)?)?;
    Ok(files)
}

/// The reading: what the table says, in the figures it shows.
fn reading(doc: &mut Document, rows: &[ControlRow]) {
    doc.heading(2, "Reading");
    let find = |model: &str, controller: &str| {
        rows.iter()
            .find(|r| r.model == model && r.controller == controller)
    };
    let mut lines = Vec::new();
    if let Some(r) = find("hybrid", "PI") {
        if let (Some(p), Some(m)) = (r.predicted, r.measured) {
            lines.push(format!(
                "The PI designed on the hybrid crosses at {:.2} Hz; the twin confirms its margins: phase {:.2} deg against {:.2} predicted, gain {:.2} dB against {:.2}. What limits it is the gyro's own resonance near 100 Hz (the peak in the first figure): the PI's gain there must stay 6 dB under 1, which holds the crossover down.",
                p.crossover_hz, m.phase_margin_deg, p.phase_margin_deg, m.gain_margin_db, p.gain_margin_db
            ));
        }
    }
    if let (Some(pi), Some(pid)) = (find("hybrid", "PI"), find("hybrid", "PID + notch")) {
        if let (Some(a), Some(b), Some(ja), Some(jb)) =
            (pi.predicted, pid.predicted, pi.jitter_urad, pid.jitter_urad)
        {
            lines.push(format!(
                "A notch at that resonance removes the limit: the PID with it crosses at {:.1} Hz instead of {:.1}, and the line of sight's jitter on the helicopter falls from {ja:.1} to {jb:.1} urad (the third figure). The loop gain (second figure) now passes 1 above the rotor's lines, so the loop, not only the gimbal's inertia, rejects them.",
                b.crossover_hz, a.crossover_hz
            ));
        }
    }
    if let Some(r) = find("NARX-SP 2/2+2", "PI") {
        let hybrid_fit = find("hybrid", "PI").map_or(f64::NAN, |h| h.fit_one_step);
        let state = match (r.predicted, r.measured) {
            (Some(p), None) => format!("its PI crosses at {:.1} Hz on the model and is unstable on the twin", p.crossover_hz),
            (Some(p), Some(m)) => format!(
                "its PI crosses at {:.1} Hz, and the twin measures {:.1} deg and {:.2} dB against {:.1} and {:.2} predicted",
                p.crossover_hz, m.phase_margin_deg, m.gain_margin_db, p.phase_margin_deg, p.gain_margin_db
            ),
            _ => "no PI was found on it".into(),
        };
        lines.push(format!(
            "The NARX-SP predicts one step ahead with R^2 {:.4} (the hybrid {hybrid_fit:.4}), but its free run scores {:.4}: a network of 2+2 lags that predicts from measured outputs has no need to learn the gyro's resonance, and its linearisation at rest (the first figure) has none; {state}. One-step fit does not make a model a plant to design on.",
            r.fit_one_step, r.fit_free_run
        ));
    }
    if let Some(r) = find("hand-tuned", "PID + notch") {
        if let (Some(p), Some(m)) = (r.predicted, r.measured) {
            lines.push(format!(
                "The notched PID pays for its bandwidth in robustness to the model: its loop gain stays within a few dB of 1 from about 30 Hz to its crossover (the second figure), so a gain error moves the crossover far. Designed on the hand-tuned parameters it is predicted {:.1} deg and measured {:.1} deg on the twin.",
                p.phase_margin_deg, m.phase_margin_deg
            ));
        }
    }
    if let Some(r) = find("hand-tuned", "PI") {
        if let (Some(p), Some(m)) = (r.predicted, r.measured) {
            lines.push(format!(
                "The thesis's hand-tuned parameters are not the twin's: the PI designed on them is predicted {:.2} deg and {:.2} dB and measured {:.2} deg and {:.2} dB on the twin. A model off in its parameters gives margins that are off by as much, and nobody knows it until the loop is measured.",
                p.phase_margin_deg, p.gain_margin_db, m.phase_margin_deg, m.gain_margin_db
            ));
        }
    }
    if let (Some(mpc), Some(pid)) = (find("hybrid", "MPC"), find("hybrid", "PID + notch")) {
        if let (Some(jm), Some(jp), Some(cost)) =
            (mpc.jitter_urad, pid.jitter_urad, mpc.step_cost_us)
        {
            lines.push(format!(
                "The model predictive controller on the hybrid (60 samples ahead in 6 moves, a Kalman estimator with an input-disturbance state, one Gauss-Newton step of the nonlinear model per sample) holds the line of sight to {jm:.1} urad against the notched PID's {jp:.1}, at {cost:.1} us a step here, inside the 400 us of the 2500 Hz loop, and without a notch: the gyro's resonance is in the model its plan is made with.{}",
                mpc.measured.map_or(String::new(), |m| format!(
                    " Its loop, measured on the twin at the injection's amplitude, crosses at {:.1} Hz with {:.1} deg and {:.2} dB.",
                    m.crossover_hz, m.phase_margin_deg, m.gain_margin_db
                ))
            ));
        }
    }
    if let Some(r) = find("neural-ss", "PI") {
        lines.push(match (r.predicted, r.measured) {
            (Some(p), Some(m)) => format!(
                "The neural state-space model (free-run R^2 {:.4}), linearised at its fixed point, gives a PI crossing at {:.2} Hz whose margins the twin measures at {:.2} deg and {:.2} dB (predicted {:.2} and {:.2}).",
                r.fit_free_run, p.crossover_hz, m.phase_margin_deg, m.gain_margin_db, p.phase_margin_deg, p.gain_margin_db
            ),
            _ => format!(
                "The neural state-space model (free-run R^2 {:.4}) gives no measurable PI: {}.",
                r.fit_free_run,
                r.note.as_deref().unwrap_or("no design")
            ),
        });
    }
    doc.list(lines);
}
