//! The study's report: results.json (every number), report.md and a self-contained
//! report.html (the same document) and the kept models.

use super::plan::{NARX_FINAL_FREE_RUN, NARX_SP_FINAL};
use super::plots::{self, Section};
use super::stages::{generalisation_specs, Results, GENERALISATION_SET, STRUCTURE_SET};
use super::tables::{heading, Kind, StudyTable, Value, EXPLODED_RATIO};
use super::{recommend, set_index, Lab};
use anyhow::Result;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;
use sysid_core::gimbal::datasets::NAMES;
use sysid_core::gimbal::{GimbalParams, IN_LB};
use sysid_io::{atomic_write, ModelFile};
use sysid_report::Document;

/// The value of results.json's `format` key.
pub const FORMAT: &str = "gimbal-sysid-study";
/// The layout version of results.json. 2: the held-out tables come first, tables have
/// `parts`, a figure of an exploded run is `{"exploded": number}`, `structure-sets` has a row
/// per network.
pub const FORMAT_VERSION: u32 = 2;

/// Draws the figures, saves the kept models and writes report.md, report.html and
/// results.json into `out`; returns the three report files.
pub fn write(out: &Path, lab: &Lab, results: &Results, started: Instant) -> Result<Vec<PathBuf>> {
    let figures_started = Instant::now();
    let figures = plots::draw_all(out, lab, results)?;
    let add_figures = |doc: &mut Document, section: Section| {
        for (_, f) in figures.iter().filter(|(s, _)| *s == section) {
            doc.figure(f.clone());
        }
    };
    let mut doc = Document::new("gimbal-sysid study: the thesis's studies, re-run");
    recommendation(&mut doc, results);
    introduction(&mut doc, lab);
    doc.heading(2, "The data sets");
    doc.paragraph(format!(
        "The seven sets of the thesis ({}). Zoom windows show the detail the full records hide.",
        NAMES.join(", ")
    ));
    add_figures(&mut doc, Section::Data);
    for table in results.tables.iter().filter(|t| !HELD_OUT.contains(&t.id)) {
        section(&mut doc, 2, table);
        let section = match table.id {
            "structure-sets" => Some(Section::Structure),
            "per-set" => Some(Section::PerSet),
            "generalisation" => Some(Section::Generalisation),
            "traditional" => Some(Section::Traditional),
            _ => None,
        };
        if let Some(s) = section {
            add_figures(&mut doc, s);
        }
    }
    reading(&mut doc, results);
    let models = save_models(out, lab, results)?;
    let figures_s = figures_started.elapsed().as_secs_f64();
    let wall = started.elapsed().as_secs_f64();
    doc.heading(2, "Files and time");
    doc.list([
        format!(
            "Wall time of the whole study: {wall:.1} s on {} thread(s) (figures and report: {figures_s:.1} s).",
            lab.config.threads
        ),
        "`results.json` holds every number of the tables above, the settings and every training's record; `models/` the kept models, for `gimbal-sysid eval` and `validate`.".to_string(),
        format!("Models: {}.", models.join(", ")),
        format!(
            "Reproduce: `gimbal-sysid study {}--seed {} --trials {} --epochs {}`; every random number comes from these seeds, so the tables come out the same.",
            if lab.config.quick { "--quick " } else { "" },
            lab.config.seed,
            lab.config.trials,
            lab.config.epochs
        ),
    ]);
    let trainings: Vec<_> = lab
        .trained
        .iter()
        .map(|(key, t)| {
            json!({
                "spec": key.spec,
                "set": lab.sets[key.set].name(),
                "trial": key.trial,
                "seed": t.report.seed,
                "stop": t.report.stop(),
                "mse_scaled": t.report.mse,
                "epochs": t.report.epochs(),
                "wall_time_s": t.report.wall_time_s,
            })
        })
        .collect();
    let results_json = json!({
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "program_version": env!("CARGO_PKG_VERSION"),
        "config": lab.config,
        "wall_time_s": wall,
        "tables": results.tables,
        "greybox_fit": results.physics.fit,
        "hybrid_training": results.physics.hybrid,
        "physics": results.physics.models.iter().map(|(label, m)| json!({"label": label, "model": m})).collect::<Vec<_>>(),
        "trainings": trainings,
    });
    let text = serde_json::to_string_pretty(&results_json)?;
    atomic_write(&out.join("results.json"), |w| w.write_all(text.as_bytes()))?;
    let md = doc.to_markdown();
    atomic_write(&out.join("report.md"), |w| w.write_all(md.as_bytes()))?;
    let html = doc.to_html(out)?;
    atomic_write(&out.join("report.html"), |w| w.write_all(html.as_bytes()))?;
    Ok(["report.md", "report.html", "results.json"]
        .map(|f| out.join(f))
        .to_vec())
}

/// The held-out tables, which the recommendation opening the report is read from.
const HELD_OUT: [&str; 2] = ["simulation", "prediction"];

/// The heading of a table's first column.
pub(crate) fn first_column(t: &StudyTable) -> &'static str {
    match t.id {
        "structure" | "structure-sets" => "network",
        id if HELD_OUT.contains(&id) => "model",
        _ => "set",
    }
}

/// Which model to use for what, and the tables it follows from.
fn recommendation(doc: &mut Document, results: &Results) {
    let [simulation, prediction] = HELD_OUT.map(|id| {
        results
            .tables
            .iter()
            .find(|t| t.id == id)
            .expect("the study makes both held-out tables")
    });
    doc.heading(2, "Recommendation");
    doc.list(recommend::recommendation(
        [simulation, prediction],
        &recommend::held_out_sets(),
    ));
    doc.paragraph(
        "Chosen by the fit on the sets no model was trained on, among the models that neither \
         diverged nor exploded on any of them; the numbers behind the choice follow, and the \
         tables after them hold every model on every set.",
    );
    for t in [simulation, prediction] {
        section(doc, 3, t);
    }
}

fn introduction(doc: &mut Document, lab: &Lab) {
    let c = lab.config;
    doc.heading(2, "The study");
    doc.paragraph(format!(
        "Data: {}. {} trial(s) per network, {} epochs per training (Levenberg-Marquardt with the \
         thesis's trainlm settings: mu 0.001, x0.1 / x10, mu_max 1e10), seed {}{}.",
        c.data,
        c.trials,
        c.epochs,
        c.seed,
        if c.quick {
            "; a --quick study, whose figures are not the real ones"
        } else {
            ""
        }
    ));
    doc.heading(2, "One-step and free-run figures");
    doc.paragraph(format!(
        "The thesis reports **one-step** figures: at every sample the network gets the measured \
         past outputs and predicts the next one. At 2500 Hz the output barely changes from one \
         sample to the next, so a one-step prediction is close to the measured output for almost \
         any model, and its MSE sits near the sensor noise floor (1e-6 (rad/s)^2 on the twin). \
         A model for controller design must **simulate**: given only the input, its own past \
         outputs fed back. Every table therefore has **free-run** columns beside the one-step \
         ones, and rows marked (FR) for networks trained on the free-run error. \
         R2 is the thesis's definition, the squared correlation of target and output, which \
         ignores gain and offset errors: read it with the MSE. A run that diverged (left the \
         divergence bound) or exploded (an MSE over {EXPLODED_RATIO} times the variance of the measured \
         output) has no figures to read: its cells say `diverged` or `exploded`, and \
         results.json keeps an exploded run's numbers."
    ));
    if c.rest_start {
        doc.paragraph(
            "The records start at rest, so every free run starts from the mean of the first \
             measured samples, not from each noisy sample (`--rest-start`).",
        );
    }
    damping(doc);
}

/// What `gimbal.damping` is, and what to set it to for the thesis's totals.
fn damping(doc: &mut Document) {
    let back_emf = GimbalParams::thesis_computed().back_emf_damping();
    let viscous = |total_in_lb: f64| total_in_lb * IN_LB - back_emf;
    doc.paragraph(format!(
        "Damping: `gimbal.damping` in a plant file is the viscous part alone; the twin adds the \
         back-EMF damping of the current loop, {back_emf:.5} N m s/rad, on top. The thesis's \
         0.18747 in-lb s/rad (damping ratio about 0.005) and the about 0.40 in-lb s/rad that a \
         corrected reading of its step data gives are totals, viscous plus back-EMF. The twin \
         keeps the thesis's total, so its `gimbal.damping` is {:.5} N m s/rad. For a total of \
         0.40, set `gimbal.damping` to {:.5} N m s/rad in a plant file from `gimbal-sysid plant \
         show --toml` and run the study with `--plant FILE`.",
        viscous(0.18747),
        viscous(0.40),
    ));
}

/// A table under a heading of `level`: its note, then each part under its caption.
fn section(doc: &mut Document, level: u8, table: &StudyTable) {
    doc.heading(level, &table.title);
    doc.paragraph(format!(
        "{} Stage wall time: {:.1} s.",
        table.note, table.wall_time_s
    ));
    for (caption, part) in table.formatted(first_column(table)) {
        doc.paragraph(format!("**{caption}**"));
        doc.table(part);
    }
}

/// A short reading of the results, computed from the tables.
fn reading(doc: &mut Document, results: &Results) {
    let table = |id: &str| results.tables.iter().find(|t| t.id == id);
    let column = |t: &StudyTable, label: &str| t.column_index(label);
    let count_at_least = |t: &StudyTable, label: &str, limit: f64| {
        column(t, label).map(|i| {
            t.rows
                .iter()
                .filter(|r| matches!(r.values[i], Value::Number(v) if v >= limit))
                .count()
        })
    };
    let mut items = Vec::new();
    if let Some(p) = table("per-set") {
        let sp = count_at_least(p, &format!("{} free-run R2", NARX_SP_FINAL.label), 0.99);
        let fr = count_at_least(
            p,
            &format!("{} free-run R2", NARX_FINAL_FREE_RUN.label),
            0.99,
        );
        let os = count_at_least(p, &format!("{} one-step R2", NARX_SP_FINAL.label), 0.99);
        if let (Some(sp), Some(fr), Some(os)) = (sp, fr, os) {
            items.push(format!(
                "Trained and scored on each set: {} reaches R2 >= 0.99 one step ahead on {os} of 7 sets, but in free run on {sp} of 7; the same network trained on the free-run error, {}, on {fr} of 7.",
                NARX_SP_FINAL.label, NARX_FINAL_FREE_RUN.label
            ));
        }
    }
    if let Some(g) = table("generalisation") {
        for spec in generalisation_specs() {
            let one = count_at_least(g, &format!("{} one-step R2", spec.label), 0.99);
            let free = count_at_least(g, &format!("{} free-run R2", spec.label), 0.99);
            if let (Some(one), Some(free)) = (one, free) {
                items.push(format!(
                    "{} trained on {GENERALISATION_SET}: R2 >= 0.99 on {one} of 7 sets one step ahead, on {free} of 7 in free run.",
                    spec.label
                ));
            }
        }
    }
    if let Some(s) = table("structure") {
        if let (Some(os), Some(fr)) = (column(s, "one-step R2"), column(s, "free-run R2")) {
            let best = |i: usize| {
                s.rows
                    .iter()
                    .filter_map(|r| match r.values[i] {
                        Value::Number(v) => Some((v, r.label.as_str())),
                        Value::Exploded { .. } | Value::Text(_) => None,
                    })
                    .max_by(|a, b| a.0.total_cmp(&b.0))
            };
            if let (Some(a), Some(b)) = (best(os), best(fr)) {
                items.push(format!(
                    "On {STRUCTURE_SET}, the best one-step R2 is {} ({:.5}); the best free-run R2 is {} ({:.5}).",
                    a.1, a.0, b.1, b.0
                ));
            }
        }
    }
    if let Some(t) = table("traditional") {
        let mse = |model: &str| column(t, &heading(&format!("{model} free-run MSE"), Kind::Mse));
        if let (Some(h), Some(g)) = (mse("hand-tuned"), mse("grey-box")) {
            let wins = t
                .rows
                .iter()
                .filter(|r| match (r.values[g], r.values[h]) {
                    (Value::Number(g), Value::Number(h)) => g < h,
                    _ => false,
                })
                .count();
            items.push(format!(
                "The grey-box physics model, fitted on {GENERALISATION_SET}, has a lower free-run MSE than the hand-tuned one on {wins} of 7 sets."
            ));
        }
        if let (Some(hybrid), Some(greybox)) = (
            count_at_least(t, "hybrid free-run R2", 0.99),
            count_at_least(t, "grey-box free-run R2", 0.99),
        ) {
            items.push(format!(
                "The hybrid model (the grey-box model with a network torque of angle and rate, trained on the free-run error of {GENERALISATION_SET} only) simulates with R2 >= 0.99 on {hybrid} of 7 sets, the grey-box model alone on {greybox}."
            ));
        }
        if let Some(computed) = count_at_least(t, "thesis-computed free-run R2", 0.99) {
            items.push(format!(
                "The thesis-computed parameters are the twin's own linear part, so that model simulates the twin with R2 >= 0.99 on {computed} of 7 sets: what it misses is the nonlinearity (stops, friction, cable). A fit on a set that drives the gimbal into its stops (random) books those effects as damping and gain."
            ));
        }
    }
    doc.heading(2, "Reading");
    doc.list(items);
}

/// Saves the kept networks of the generalisation study and the physics models; returns
/// their file names.
fn save_models(out: &Path, lab: &Lab, results: &Results) -> Result<Vec<String>> {
    let train_set = set_index(GENERALISATION_SET);
    let mut names = Vec::new();
    for spec in generalisation_specs() {
        let name = format!("{}_{GENERALISATION_SET}.json", spec.id);
        ModelFile::new(lab.kept(spec, train_set).model.clone(), None)
            .save(&out.join("models").join(&name))?;
        names.push(format!("models/{name}"));
    }
    for (label, model) in &results.physics.models {
        let name = format!("{label}.json");
        ModelFile::new(model.clone(), None).save(&out.join("models").join(&name))?;
        names.push(format!("models/{name}"));
    }
    Ok(names)
}
