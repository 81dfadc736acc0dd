//! The four studies, each a stage that trains what it needs (reusing what an earlier stage
//! trained) and fills its tables.

use super::plan::{Spec, NARX_BEST_FREE_RUN, NARX_FINAL_FREE_RUN, NARX_SP_FINAL, STRUCTURES};
use super::tables::{trial_means, Kind, Score, StudyTable, Value};
use super::{recommend, set_index, Lab};
use anyhow::Result;
use std::time::Instant;
use sysid_core::gimbal::datasets::NAMES;
use sysid_core::gimbal::{FitSettings, GimbalParams, HybridSettings, PhysicsModel};
use sysid_core::optim::{Control, StopRules};
use sysid_core::train::{self, Outcome, Settings};
use sysid_core::{Metrics, Mode, Model};

/// Training set of the structure comparison (thesis section 4.2).
pub const STRUCTURE_SET: &str = "sine5";
/// Training set of the generalisation and traditional-vs-neural studies.
pub const GENERALISATION_SET: &str = "random";

/// The tables, and the physics models the report plots.
pub struct Results {
    pub tables: Vec<StudyTable>,
    pub physics: Physics,
}

/// The traditional models of Table 5.1.
pub struct Physics {
    /// Thesis-computed, hand-tuned, grey-box and hybrid, with their labels.
    pub models: Vec<(&'static str, Model)>,
    /// Epochs and stop reason of the grey-box fit.
    pub fit: String,
    /// Size, epochs and stop reason of the hybrid's training.
    pub hybrid: String,
}

pub fn run_all(lab: &mut Lab) -> Result<Results> {
    let mut planned: Vec<(&str, usize)> = [structure_jobs(), per_set_jobs(), generalisation_jobs()]
        .concat()
        .into_iter()
        .map(|(spec, set)| (spec.id, set))
        .collect();
    planned.sort_unstable();
    planned.dedup();
    lab.progress.planned(planned.len() * lab.config.trials);
    let mut tables = Vec::new();
    tables.extend(structure(lab)?);
    tables.push(per_set(lab)?);
    tables.push(generalisation(lab)?);
    let (table, physics) = traditional(lab)?;
    tables.push(table);
    // The report opens with the choice these tables hold.
    let held_out = recommend::held_out_tables(lab, &physics)?;
    tables.splice(0..0, held_out);
    Ok(Results { tables, physics })
}

/// The scores of every trial of `spec` trained on `set`, run on `on` in `mode`.
fn trial_scores(lab: &Lab, spec: &Spec, set: usize, on: usize, mode: Mode) -> Result<Vec<Score>> {
    lab.trials(spec, set)
        .iter()
        .map(|t| lab.score(&t.model, on, mode))
        .collect()
}

/// MSE and R^2 of a run, as [`by_metric`] takes them.
const MSE_R2: [fn(&Metrics) -> f64; 2] = [|m| m.mse, |m| m.r2];

/// The mean MSE and R^2 over the trials of `spec` trained and scored on `set` in `mode`, and
/// how many trials diverged or exploded.
fn trial_cells(lab: &Lab, spec: &Spec, set: usize, mode: Mode) -> Result<([Value; 2], usize)> {
    let (values, failed) = trial_means(&trial_scores(lab, spec, set, set, mode)?, &MSE_R2);
    Ok(([values[0], values[1]], failed))
}

/// The MSE and R^2 cells of one run.
fn run_cells(score: Score) -> [Value; 2] {
    MSE_R2.map(|f| score.value(f))
}

/// Two parts, MSE and R^2 (captions `{what} MSE` and `{what} R2`), each with a column per
/// stem (who and in which mode): a table split by metric.
fn by_metric(t: &mut StudyTable, what: &str, stems: &[String]) {
    for metric in ["MSE", "R2"] {
        t.part(format!("{what} {metric}").trim_start().to_string());
        for stem in stems {
            let kind = if metric == "MSE" { Kind::Mse } else { Kind::R2 };
            t.column(format!("{stem} {metric}"), kind);
        }
    }
}

/// A row's values in [`by_metric`]'s columns: `cells[i]` holds stem i's MSE and R^2.
fn by_metric_row(cells: &[[Value; 2]]) -> Vec<Value> {
    (0..2)
        .flat_map(|m| cells.iter().map(move |c| c[m]))
        .collect()
}

fn mean_train_seconds(lab: &Lab, spec: &Spec, set: usize) -> f64 {
    let trials = lab.trials(spec, set);
    trials.iter().map(|t| t.report.wall_time_s).sum::<f64>() / trials.len().max(1) as f64
}

/// Each stage's networks and training sets.
fn structure_jobs() -> Vec<(&'static Spec, usize)> {
    let set = set_index(STRUCTURE_SET);
    STRUCTURES.iter().map(|s| (s, set)).collect()
}

fn per_set_jobs() -> Vec<(&'static Spec, usize)> {
    (0..NAMES.len())
        .flat_map(|k| [(&NARX_SP_FINAL, k), (&NARX_FINAL_FREE_RUN, k)])
        .collect()
}

fn generalisation_jobs() -> Vec<(&'static Spec, usize)> {
    let set = set_index(GENERALISATION_SET);
    generalisation_specs()
        .into_iter()
        .map(|s| (s, set))
        .collect()
}

/// Tables 4.1-4.3: every structure trained on the 5 Hz set, then each kept model run on
/// every set.
fn structure(lab: &mut Lab) -> Result<[StudyTable; 2]> {
    let started = Instant::now();
    let set = set_index(STRUCTURE_SET);
    lab.train(1, "structure comparison", &structure_jobs())?;
    let trials = lab.config.trials;
    let mut t = StudyTable::new(
        "structure",
        "Structure comparison (thesis Tables 4.1-4.3)",
        format!(
            "Trained on {STRUCTURE_SET}, scored on {STRUCTURE_SET}; means over {trials} trial(s). \
             One-step: measured past outputs fed in (the thesis's figure). Free-run: the model's own \
             outputs fed back (a simulation); trials that diverged are counted and left out of the \
             means. (FR) rows are trained on the free-run error. FF and FTDNN have no output \
             feedback, so their two figures agree."
        ),
    );
    t.part("one-step (the thesis's figure)");
    t.column("one-step MSE", Kind::Mse);
    t.column("one-step R2", Kind::R2);
    t.column("thesis MSE", Kind::Mse);
    t.column("thesis R2", Kind::R2);
    t.column("training time per trial", Kind::Seconds);
    t.part("free-run");
    t.column("free-run MSE", Kind::Mse);
    t.column("free-run R2", Kind::R2);
    t.column("free-run runs diverged or exploded", Kind::Count);
    for spec in &STRUCTURES {
        let thesis = THESIS_STRUCTURES
            .iter()
            .find(|(id, _)| *id == spec.id)
            .map(|(_, v)| *v);
        let (one_step, _) = trial_cells(lab, spec, set, Mode::OneStep)?;
        let (free_run, failed) = trial_cells(lab, spec, set, Mode::FreeRun)?;
        let mut values = one_step.to_vec();
        values.push(Value::or_missing(thesis.map(|v| v[0])));
        values.push(Value::or_missing(thesis.map(|v| v[1])));
        values.push(Value::Number(mean_train_seconds(lab, spec, set)));
        values.extend(free_run);
        values.push(Value::Number(failed as f64));
        t.row(spec.label, values);
    }
    let mut sets = StudyTable::new(
        "structure-sets",
        "The structures on every set",
        format!(
            "Each structure's kept trial (lowest training MSE), trained on {STRUCTURE_SET}, run on \
             every set. A structure that fits one 5 Hz sine one step ahead says little about the \
             gimbal; its free run on other sets shows what it learned."
        ),
    );
    let modes = [Mode::OneStep, Mode::FreeRun];
    for mode in modes {
        sets.part(format!("{mode} R2"));
        for name in NAMES {
            sets.column(format!("{name} {mode} R2"), Kind::R2);
        }
    }
    for spec in &STRUCTURES {
        let model = &lab.kept(spec, set).model;
        let mut values = Vec::new();
        for mode in modes {
            for k in 0..NAMES.len() {
                values.push(lab.score(model, k, mode)?.value(|m| m.r2));
            }
        }
        sets.row(spec.label, values);
    }
    let wall = started.elapsed().as_secs_f64();
    t.wall_time_s = wall;
    sets.wall_time_s = wall;
    Ok([t, sets])
}

/// Table 4.4: the final network trained on each set, one-step and free-run trained.
fn per_set(lab: &mut Lab) -> Result<StudyTable> {
    let started = Instant::now();
    lab.train(2, "per-data-set training", &per_set_jobs())?;
    let mut t = StudyTable::new(
        "per-set",
        "Training on each data set (thesis Table 4.4)",
        format!(
            "{} (one-step trained, as the thesis) and {} trained on each set and scored on the \
             same set; means over {} trial(s).",
            NARX_SP_FINAL.label, NARX_FINAL_FREE_RUN.label, lab.config.trials
        ),
    );
    let (sp, fr) = (NARX_SP_FINAL.label, NARX_FINAL_FREE_RUN.label);
    let stems = [
        format!("{sp} one-step"),
        "thesis".to_string(),
        format!("{sp} free-run"),
        format!("{fr} one-step"),
        format!("{fr} free-run"),
    ];
    by_metric(&mut t, "", &stems);
    t.part("free-run failures and training time");
    for label in [sp, fr] {
        t.column(
            format!("{label} free-run runs diverged or exploded"),
            Kind::Count,
        );
    }
    t.column("training time per trial (both)", Kind::Seconds);
    for (k, name) in NAMES.iter().enumerate() {
        let (sp_one_step, _) = trial_cells(lab, &NARX_SP_FINAL, k, Mode::OneStep)?;
        let (sp_free_run, sp_failed) = trial_cells(lab, &NARX_SP_FINAL, k, Mode::FreeRun)?;
        let (fr_one_step, _) = trial_cells(lab, &NARX_FINAL_FREE_RUN, k, Mode::OneStep)?;
        let (fr_free_run, fr_failed) = trial_cells(lab, &NARX_FINAL_FREE_RUN, k, Mode::FreeRun)?;
        let thesis = THESIS_PER_SET[k];
        let thesis = [Value::Number(thesis.0), Value::or_missing(thesis.1)];
        let mut values =
            by_metric_row(&[sp_one_step, thesis, sp_free_run, fr_one_step, fr_free_run]);
        let secs = mean_train_seconds(lab, &NARX_SP_FINAL, k)
            + mean_train_seconds(lab, &NARX_FINAL_FREE_RUN, k);
        values.extend([
            Value::Number(sp_failed as f64),
            Value::Number(fr_failed as f64),
            Value::Number(secs),
        ]);
        t.row(*name, values);
    }
    t.wall_time_s = started.elapsed().as_secs_f64();
    Ok(t)
}

/// The networks of the generalisation study, with their labels: trained once on the
/// random set.
pub fn generalisation_specs() -> [&'static Spec; 3] {
    [&NARX_SP_FINAL, &NARX_BEST_FREE_RUN, &NARX_FINAL_FREE_RUN]
}

/// Table 4.5: trained once on the random set, run on every set.
fn generalisation(lab: &mut Lab) -> Result<StudyTable> {
    let started = Instant::now();
    let train_set = set_index(GENERALISATION_SET);
    lab.train(3, "generalisation", &generalisation_jobs())?;
    let mut t = StudyTable::new(
        "generalisation",
        "Generalisation: trained on the random set, run on every set (thesis Table 4.5)",
        format!(
            "Each network's kept trial (lowest training MSE) of {} trained on {GENERALISATION_SET} \
             (the row `{GENERALISATION_SET}` is the training set), scored on every set.",
            lab.config.trials
        ),
    );
    let specs = generalisation_specs();
    let modes = [Mode::OneStep, Mode::FreeRun];
    let mut stems = Vec::new();
    for spec in specs {
        stems.extend(modes.map(|mode| format!("{} {mode}", spec.label)));
        if spec.id == NARX_SP_FINAL.id {
            stems.push("thesis NN".to_string());
        }
    }
    by_metric(&mut t, "", &stems);
    for (k, name) in NAMES.iter().enumerate() {
        let mut cells = Vec::new();
        for spec in specs {
            let model = &lab.kept(spec, train_set).model;
            for mode in modes {
                cells.push(run_cells(lab.score(model, k, mode)?));
            }
            if spec.id == NARX_SP_FINAL.id {
                let [mse, r2, ..] = THESIS_GENERALISATION[k];
                cells.push([Value::Number(mse), Value::Number(r2)]);
            }
        }
        t.row(*name, by_metric_row(&cells));
    }
    t.wall_time_s = started.elapsed().as_secs_f64();
    Ok(t)
}

/// Table 5.1: the physics model (thesis-computed, hand-tuned, grey-box fitted on the random
/// set) beside the networks trained on the random set.
fn traditional(lab: &mut Lab) -> Result<(StudyTable, Physics)> {
    let started = Instant::now();
    let train_set = set_index(GENERALISATION_SET);
    lab.progress.stage(4, "traditional vs neural", 0);
    lab.progress.message("grey-box fit of the physics model");
    let mut settings = FitSettings::default();
    if lab.config.quick {
        settings.stop.epochs = lab.config.epochs;
    }
    let fit = |settings: Settings| -> Result<Outcome> {
        let checked = settings.check(1, 1)?;
        Ok(train::fit(
            &checked,
            &[&lab.sets[train_set]],
            &[],
            &mut |_| Control::Continue,
        )?)
    };
    let summary = |o: &Outcome| {
        o.provenance.kept().map_or(String::new(), |t| {
            format!("{} epochs, {}", t.epochs(), t.stop().describe())
        })
    };
    // The models start from the plant's lab tests where there are any (issue 20): the
    // twin's linear core is the thesis's parameter set, so the thesis start is handed the
    // truth. It is trained beside, for comparison.
    let thesis = GimbalParams::thesis_computed();
    let start = lab.lab_physics.unwrap_or(thesis);
    let fitted = fit(Settings::GreyBox { start, settings })?;
    let greybox_fit = summary(&fitted);
    let Model::Physics(greybox) = fitted.model else {
        anyhow::bail!("the grey-box fit gave no physics model");
    };
    // The hybrid: the grey-box model with a network torque in its torque balance, trained
    // on the same set's free-run error (issue 7).
    lab.progress.message("hybrid physics + network model");
    let defaults = HybridSettings::default();
    let hybrid_settings = HybridSettings {
        greybox_first: false,
        stop: StopRules {
            epochs: lab.config.epochs,
            ..defaults.stop
        },
        seed: lab.config.seed,
        ..defaults
    };
    let hidden = hybrid_settings.hidden[0];
    let hybrid = fit(Settings::Hybrid {
        start: *greybox.params(),
        from: None,
        settings: hybrid_settings.clone(),
    })?;
    let hybrid_fit = format!(
        "{hidden} tanh units on angle and rate, {}",
        summary(&hybrid)
    );
    let mut physics = vec![
        (
            "thesis-computed",
            Model::Physics(PhysicsModel::new(thesis)?),
        ),
        (
            "hand-tuned",
            Model::Physics(PhysicsModel::new(GimbalParams::thesis_hand_tuned())?),
        ),
    ];
    if let Some(identified) = lab.lab_physics {
        physics.push((
            "lab-identified",
            Model::Physics(PhysicsModel::new(identified)?),
        ));
    }
    physics.extend([
        ("grey-box", Model::Physics(greybox)),
        ("hybrid", hybrid.model),
    ]);
    if lab.lab_physics.is_some() {
        lab.progress
            .message("hybrid from the thesis's parameters, for comparison");
        let from_thesis = fit(Settings::Hybrid {
            start: thesis,
            from: None,
            settings: HybridSettings {
                greybox_first: true,
                ..hybrid_settings
            },
        })?;
        physics.push(("hybrid, thesis start", from_thesis.model));
    }
    let start_words = if lab.lab_physics.is_some() {
        "the plant's own lab tests (lab-identified: Ks and the bias from the torque-angle test, \
         J, c and K from the step set's ringing and steady angle, as `physics identify`; the \
         twin's linear core is the thesis's parameter set, so the thesis start would be handed \
         the truth). hybrid, thesis start, is the same training started from thesis-computed, \
         for comparison only"
    } else {
        "thesis-computed (data from a folder have no torque test to identify from)"
    };
    let mut t = StudyTable::new(
        "traditional",
        "Traditional (physics) model vs neural networks (thesis Table 5.1)",
        format!(
            "The physics model is a simulator: its figures are free-run from rest. thesis-computed \
             and hand-tuned use the thesis's parameters; grey-box is fitted on {GENERALISATION_SET} \
             (J, c, K free; {greybox_fit}); hybrid is the grey-box model with a network torque in \
             its torque balance, trained with J, c, K on the free-run error of {GENERALISATION_SET} \
             ({hybrid_fit}). Both start from {start_words}. The networks are the kept trials \
             trained on {GENERALISATION_SET}. The thesis's traditional figures are its hand-tuned \
             model on the real gimbal."
        ),
    );
    let mut physics_stems: Vec<String> = physics
        .iter()
        .map(|(label, _)| format!("{label} free-run"))
        .collect();
    physics_stems.push("thesis traditional".to_string());
    by_metric(&mut t, "physics models,", &physics_stems);
    let [sp, best, _] = generalisation_specs();
    let network_runs = [
        (sp, Mode::OneStep),
        (sp, Mode::FreeRun),
        (best, Mode::FreeRun),
    ];
    let mut network_stems: Vec<String> = network_runs
        .iter()
        .map(|(spec, mode)| format!("{} {mode}", spec.label))
        .collect();
    network_stems.push("thesis NN".to_string());
    by_metric(
        &mut t,
        &format!("networks trained on {GENERALISATION_SET},"),
        &network_stems,
    );
    for (k, name) in NAMES.iter().enumerate() {
        let [nn_mse, nn_r2, trad_mse, trad_r2] = THESIS_GENERALISATION[k];
        let mut physics_cells = physics
            .iter()
            .map(|(_, model)| Ok(run_cells(lab.score(model, k, Mode::FreeRun)?)))
            .collect::<Result<Vec<_>>>()?;
        physics_cells.push([Value::Number(trad_mse), Value::Number(trad_r2)]);
        let mut network_cells = network_runs
            .iter()
            .map(|(spec, mode)| {
                let model = &lab.kept(spec, train_set).model;
                Ok(run_cells(lab.score(model, k, *mode)?))
            })
            .collect::<Result<Vec<_>>>()?;
        network_cells.push([Value::Number(nn_mse), Value::Number(nn_r2)]);
        let mut values = by_metric_row(&physics_cells);
        values.extend(by_metric_row(&network_cells));
        t.row(*name, values);
    }
    t.wall_time_s = started.elapsed().as_secs_f64();
    Ok((
        t,
        Physics {
            models: physics,
            fit: greybox_fit,
            hybrid: hybrid_fit,
        },
    ))
}

/// Table 4.3's averages (MSE, R^2) by spec id.
const THESIS_STRUCTURES: [(&str, [f64; 2]); 7] = [
    ("ff5", [0.014151, 0.0028621]),
    ("ftdnn5", [0.005924, 0.58258]),
    ("narx5", [0.0067479, 0.52972]),
    ("narxsp5", [1.4101e-7, 0.99999]),
    ("narxsp3", [1.4384e-7, 0.99999]),
    ("narxsp2_55", [1.4221e-7, 0.99999]),
    ("narxsp2", [9.0352e-7, 0.99994]),
];

/// Table 4.4's average MSE per set (in [`NAMES`] order) and the R^2 where the thesis gives
/// one. The 35 Hz figure is the per-trial 7.9e-7: the text's average says 7.9007e-6, which
/// its trials contradict.
const THESIS_PER_SET: [(f64, Option<f64>); 7] = [
    (9.0352e-7, Some(0.99994)),
    (7.9e-7, Some(0.9957)),
    (1.8427e-6, None),
    (1.4585e-6, None),
    (1.0184e-6, None),
    (2.0100e-6, None),
    (1.1390e-6, None),
];

/// Tables 4.5 and 5.1 per set (in [`NAMES`] order): the network's one-step MSE and R^2, then
/// the hand-tuned traditional model's MSE and R^2, all on the real gimbal.
const THESIS_GENERALISATION: [[f64; 4]; 7] = [
    [1.7119e-6, 0.99988, 0.001343, 0.92557],
    [1.848e-6, 0.99003, 0.00020419, 0.40264],
    [2.2514e-6, 0.99993, 0.0039535, 0.89522],
    [1.948e-6, 0.99963, 0.0015455, 0.75175],
    [1.9082e-6, 0.9921, 6.1893e-5, 0.85409],
    [1.9801e-6, 0.99997, 0.026229, 0.74866],
    [1.8851e-6, 0.99986, 0.0042323, 0.67779],
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thesis_tables_follow_the_set_order() {
        assert_eq!(NAMES[0], "sine5");
        assert_eq!(NAMES[1], "sine35");
        assert_eq!(NAMES[5], "random");
        // Table 4.4's 5 Hz entry is Table 4.3's final network.
        assert_eq!(THESIS_PER_SET[0].0, THESIS_STRUCTURES[6].1[0]);
        assert!(STRUCTURES
            .iter()
            .all(|s| THESIS_STRUCTURES.iter().any(|(id, _)| *id == s.id)
                || s.mode == sysid_core::narx::TrainMode::FreeRun));
    }
}
