//! The study's figures: what each section shows, drawn in parallel as PNG and SVG into
//! `figures/`.

use super::plan::{Spec, NARX_BEST_FREE_RUN, NARX_FINAL_FREE_RUN, NARX_SP_FINAL, STRUCTURES};
use super::stages::{Results, GENERALISATION_SET, STRUCTURE_SET};
use super::tables::Score;
use super::{set_index, Lab};
use crate::figures::{self, ModelResponse};
use anyhow::{Context, Result};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use sysid_core::gimbal::datasets::NAMES;
use sysid_core::{Dataset, Mode, Model, Prediction};
use sysid_report::Figure;

/// The report section a figure belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Section {
    Data,
    Structure,
    PerSet,
    Generalisation,
    Traditional,
}

type Draw<'a> = Box<dyn Fn(&Path) -> Result<()> + Send + Sync + 'a>;

/// One figure to draw.
struct Plot<'a> {
    section: Section,
    stem: String,
    caption: String,
    draw: Draw<'a>,
}

/// Top of the Bode diagrams (Hz): past the gyro's 100 Hz mode, below the band where the
/// thesis sets' rate is sensor noise.
const BODE_MAX_HZ: f64 = 250.0;

/// Residual correlations up to this lag (samples).
const RESIDUAL_LAGS: usize = 50;

/// Draws every figure (both formats) into `out/figures`; returns them by section, in order.
pub fn draw_all(out: &Path, lab: &Lab, results: &Results) -> Result<Vec<(Section, Figure)>> {
    let plots = plan(lab, results)?;
    let dir = out.join("figures");
    lab.progress
        .message(&format!("drawing {} figures", plots.len()));
    plots
        .par_iter()
        .map(|p| {
            for ext in ["png", "svg"] {
                let path = dir.join(format!("{}.{ext}", p.stem));
                (p.draw)(&path).with_context(|| format!("figure {}", path.display()))?;
            }
            Ok((
                p.section,
                Figure {
                    png: PathBuf::from("figures").join(format!("{}.png", p.stem)),
                    svg: Some(PathBuf::from("figures").join(format!("{}.svg", p.stem))),
                    caption: p.caption.clone(),
                },
            ))
        })
        .collect()
}

/// A window to zoom into for set `k`: a few periods of a sine, the step's ringing, the
/// chirp's start, else a quarter second from the middle.
fn zoom(ds: &Dataset) -> Option<(f64, f64)> {
    let end = ds.len() as f64 / ds.fs();
    let (a, b) = match ds.name() {
        "sine5" => (0.6, 1.0),
        "sine35" => (6.0, 6.1),
        "chirp" => (0.0, 0.25),
        "step" => (0.9, 4.0),
        "random" => (2.0, 3.0),
        _ => (0.45 * end, 0.45 * end + 0.25_f64.min(end / 5.0)),
    };
    (b <= end).then_some((a, b))
}

/// The model's output on set `k` in `mode` as the tables score it, or why there is none to
/// draw: the run diverged or exploded (its line would crush the measured one).
fn predict(
    lab: &Lab,
    model: &Model,
    k: usize,
    mode: Mode,
) -> Result<Result<Prediction, &'static str>> {
    Ok(match lab.simulate(model, k, mode)? {
        None => Err("diverged"),
        Some((p, m)) => match Score::of(m) {
            Score::Bounded(_) => Ok(p),
            Score::Exploded(_) | Score::Diverged => Err("exploded"),
        },
    })
}

/// `title`, and the runs left out of its figure and why.
fn caption(title: &str, left_out: &[String]) -> String {
    if left_out.is_empty() {
        title.to_string()
    } else {
        format!("{title}; not drawn: {}", left_out.join(", "))
    }
}

/// An overlay of the measured output of set `k` with the given models' outputs; models whose
/// run diverged or exploded are left out and named in the caption.
fn overlay<'a>(
    lab: &'a Lab,
    section: Section,
    stem: String,
    title: String,
    k: usize,
    lines: Vec<(String, &'a Model, Mode)>,
) -> Result<Plot<'a>> {
    // Each simulation runs once, here, and serves the caption and both formats.
    let mut preds: Vec<(String, Prediction)> = Vec::new();
    let mut left_out: Vec<String> = Vec::new();
    for (l, m, mode) in &lines {
        match predict(lab, m, k, *mode)? {
            Ok(p) => preds.push((format!("{l}, {mode}"), p)),
            Err(why) => left_out.push(format!("{l} ({mode}, {why})")),
        }
    }
    Ok(Plot {
        section,
        stem,
        caption: caption(&title, &left_out),
        draw: Box::new(move |path| {
            let refs: Vec<(&str, &Prediction)> =
                preds.iter().map(|(l, p)| (l.as_str(), p)).collect();
            let ds = &lab.sets[k];
            figures::overlay(path, &title, ds, &refs, zoom(ds))
        }),
    })
}

fn kept<'a>(lab: &'a Lab, spec: &Spec, set: &str) -> &'a Model {
    &lab.kept(spec, set_index(set)).model
}

fn plan<'a>(lab: &'a Lab, results: &'a Results) -> Result<Vec<Plot<'a>>> {
    let mut plots: Vec<Plot> = Vec::new();
    for (k, ds) in lab.sets.iter().enumerate() {
        let name = NAMES[k];
        plots.push(Plot {
            section: Section::Data,
            stem: format!("data_{name}"),
            caption: format!("{name}: input voltage and measured rate, with a zoom window"),
            draw: Box::new(move |p| figures::time_io(p, ds, zoom(ds))),
        });
        plots.push(Plot {
            section: Section::Data,
            stem: format!("spectra_{name}"),
            caption: format!("{name}: single-sided amplitude spectra of input and output"),
            draw: Box::new(move |p| figures::spectra(p, ds)),
        });
    }
    for name in [STRUCTURE_SET, GENERALISATION_SET] {
        let ds = &lab.sets[set_index(name)];
        plots.push(Plot {
            section: Section::Data,
            stem: format!("target_vs_input_{name}"),
            caption: format!("{name}: measured rate (target) against input voltage"),
            draw: Box::new(move |p| figures::target_vs_input(p, ds)),
        });
    }

    let s5 = set_index(STRUCTURE_SET);
    for spec in &STRUCTURES {
        let title = format!(
            "{}: training MSE on {STRUCTURE_SET}, every trial",
            spec.label
        );
        plots.push(training(
            lab,
            Section::Structure,
            format!("training_{}_{STRUCTURE_SET}", spec.id),
            title,
            spec,
            s5,
        ));
    }
    for (mode, what) in [
        (Mode::OneStep, "one-step predictions"),
        (Mode::FreeRun, "free-run simulations"),
    ] {
        let lines = STRUCTURES
            .iter()
            .map(|s| (s.label.to_string(), kept(lab, s, STRUCTURE_SET), mode))
            .collect();
        plots.push(overlay(
            lab,
            Section::Structure,
            format!(
                "overlay_structures_{}_{STRUCTURE_SET}",
                mode.to_string().replace('-', "_")
            ),
            format!("{STRUCTURE_SET}: measured vs {what} of the structures"),
            s5,
            lines,
        )?);
    }

    for name in ["random", "step"] {
        let k = set_index(name);
        for spec in [&NARX_SP_FINAL, &NARX_FINAL_FREE_RUN] {
            let title = format!("{}: training MSE on {name}, every trial", spec.label);
            plots.push(training(
                lab,
                Section::PerSet,
                format!("training_{}_{name}", spec.id),
                title,
                spec,
                k,
            ));
        }
    }
    for (k, name) in NAMES.iter().enumerate() {
        let lines = vec![
            (
                NARX_SP_FINAL.label.to_string(),
                kept(lab, &NARX_SP_FINAL, name),
                Mode::FreeRun,
            ),
            (
                NARX_FINAL_FREE_RUN.label.to_string(),
                kept(lab, &NARX_FINAL_FREE_RUN, name),
                Mode::FreeRun,
            ),
        ];
        plots.push(overlay(
            lab,
            Section::PerSet,
            format!("overlay_per_set_{name}"),
            format!("{name}: measured vs free-run simulations of the networks trained on {name}"),
            k,
            lines,
        )?);
    }

    let sp = kept(lab, &NARX_SP_FINAL, GENERALISATION_SET);
    let best = kept(lab, &NARX_BEST_FREE_RUN, GENERALISATION_SET);
    let final_free_run = kept(lab, &NARX_FINAL_FREE_RUN, GENERALISATION_SET);
    for (k, name) in NAMES.iter().enumerate() {
        let lines = vec![
            (NARX_SP_FINAL.label.to_string(), sp, Mode::OneStep),
            (NARX_SP_FINAL.label.to_string(), sp, Mode::FreeRun),
            (NARX_BEST_FREE_RUN.label.to_string(), best, Mode::FreeRun),
            (
                NARX_FINAL_FREE_RUN.label.to_string(),
                final_free_run,
                Mode::FreeRun,
            ),
        ];
        plots.push(overlay(
            lab,
            Section::Generalisation,
            format!("overlay_generalisation_{name}"),
            format!("{name}: measured vs the networks trained on {GENERALISATION_SET}"),
            k,
            lines,
        )?);
    }
    let random = set_index(GENERALISATION_SET);
    let step = set_index("step");
    for (stem, title, model, k, mode) in [
        (
            "residuals_narxsp2_one_step_random",
            format!(
                "{}, one-step residuals on {GENERALISATION_SET} (training set)",
                NARX_SP_FINAL.label
            ),
            sp,
            random,
            Mode::OneStep,
        ),
        (
            "residuals_narxsp2_one_step_step",
            format!(
                "{}, one-step residuals on step (not trained on)",
                NARX_SP_FINAL.label
            ),
            sp,
            step,
            Mode::OneStep,
        ),
        (
            "residuals_narx5_free_run_random",
            format!(
                "{}, free-run residuals on {GENERALISATION_SET} (training set)",
                NARX_BEST_FREE_RUN.label
            ),
            best,
            random,
            Mode::FreeRun,
        ),
    ] {
        let Ok(pred) = predict(lab, model, k, mode)? else {
            continue;
        };
        let caption = format!("{title}: residual autocorrelation and input-residual cross-correlation with the 99 % band");
        plots.push(Plot {
            section: Section::Generalisation,
            stem: stem.to_string(),
            caption,
            draw: Box::new(move |p| {
                figures::residual_correlation(p, &title, &lab.sets[k], &pred, RESIDUAL_LAGS)
            }),
        });
    }

    let physics = &results.physics.models;
    for (k, name) in NAMES.iter().enumerate() {
        let mut lines: Vec<(String, &Model, Mode)> = physics
            .iter()
            .map(|(l, m)| (l.to_string(), m, Mode::FreeRun))
            .collect();
        lines.push((NARX_SP_FINAL.label.to_string(), sp, Mode::FreeRun));
        lines.push((NARX_BEST_FREE_RUN.label.to_string(), best, Mode::FreeRun));
        plots.push(overlay(
            lab,
            Section::Traditional,
            format!("overlay_traditional_{name}"),
            format!("{name}: measured vs traditional models and networks, free-run"),
            k,
            lines,
        )?);
    }
    // The 1 s chirp is too short for the 1.8 Hz resonance, whose ringing outlasts it.
    for name in ["random", "sines_multi"] {
        let k = set_index(name);
        let mut models: Vec<(String, &Model)> =
            physics.iter().map(|(l, m)| (l.to_string(), m)).collect();
        models.push((NARX_SP_FINAL.label.to_string(), sp));
        models.push((NARX_BEST_FREE_RUN.label.to_string(), best));
        let title =
            format!("{name}: frequency response, empirical estimate from the data vs the models");
        // Simulated once for both formats.
        let mut responses: Vec<(String, ModelResponse)> = Vec::new();
        let mut left_out = Vec::new();
        for (label, model) in models {
            // A physics model's response is exact; any other's is estimated from its output.
            let response = match model {
                Model::Physics(m) => Ok((label.clone(), ModelResponse::Exact(*m.params()))),
                _ => predict(lab, model, k, Mode::FreeRun)?
                    .map(|p| (format!("{label}, free-run"), ModelResponse::Simulated(p))),
            };
            match response {
                Ok(r) => responses.push(r),
                Err(why) => left_out.push(format!("{label} (free-run, {why})")),
            }
        }
        plots.push(Plot {
            section: Section::Traditional,
            stem: format!("bode_{name}"),
            caption: caption(
                &format!("{title} (physics models exact, the others estimated from their free-run output)"),
                &left_out,
            ),
            draw: Box::new(move |p| {
                let refs: Vec<(&str, ModelResponse)> =
                    responses.iter().map(|(l, r)| (l.as_str(), r.clone())).collect();
                let options = figures::BodeOptions {
                    segment: None,
                    max_hz: Some(BODE_MAX_HZ),
                };
                figures::bode(p, &title, &lab.sets[k], &refs, options)
            }),
        });
    }
    Ok(plots)
}

fn training<'a>(
    lab: &'a Lab,
    section: Section,
    stem: String,
    title: String,
    spec: &'a Spec,
    k: usize,
) -> Plot<'a> {
    Plot {
        section,
        stem,
        caption: title.clone(),
        draw: Box::new(move |p| {
            let trials: Vec<_> = lab
                .trials(spec, k)
                .into_iter()
                .map(|t| t.report.clone())
                .collect();
            figures::training(p, &title, &trials, "scaled targets")
        }),
    }
}
