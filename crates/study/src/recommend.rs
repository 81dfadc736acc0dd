//! The report's opening: which model to simulate the gimbal with (controller design) and
//! which to predict it one step ahead with, chosen by their scores on the sets they were not
//! trained on, with the numbers behind each choice.

use super::stages::{generalisation_specs, Physics, GENERALISATION_SET};
use super::tables::{heading, Kind, Score, StudyTable, Value, DIVERGED, EXPLODED_RATIO};
use super::{set_index, Lab};
use anyhow::Result;
use std::time::Instant;
use sysid_core::gimbal::datasets::NAMES;
use sysid_core::{Metrics, Mode, Model};

/// The sets no model was trained or fitted on.
pub fn held_out_sets() -> Vec<&'static str> {
    NAMES
        .into_iter()
        .filter(|n| *n != GENERALISATION_SET)
        .collect()
}

/// The held-out tables' columns in `mode`: mean fit, lowest fit, mean MSE, failed sets.
fn labels(mode: Mode) -> [(String, Kind); 4] {
    [
        (format!("mean {mode} fit"), Kind::FitPct),
        (format!("lowest {mode} fit"), Kind::FitPct),
        (format!("mean {mode} MSE"), Kind::Mse),
        ("sets diverged or exploded".to_string(), Kind::Count),
    ]
}

/// The tables the recommendation is read from: every model of the generalisation and
/// traditional studies on the held-out sets, in free run ("simulation") and, for the
/// networks, one step ahead ("prediction").
pub fn held_out_tables(lab: &Lab, physics: &Physics) -> Result<[StudyTable; 2]> {
    let train_set = set_index(GENERALISATION_SET);
    let networks: Vec<(&str, &Model)> = generalisation_specs()
        .into_iter()
        .map(|spec| (spec.label, &lab.kept(spec, train_set).model))
        .collect();
    let simulators: Vec<(&str, &Model)> = physics
        .models
        .iter()
        .map(|(label, m)| (*label, m))
        .chain(networks.iter().copied())
        .collect();
    let sets = held_out_sets();
    let table = |id, mode: Mode, models: &[(&str, &Model)], what: &str| -> Result<StudyTable> {
        let started = Instant::now();
        let mut t = StudyTable::new(
            id,
            format!("{what}: {mode} on the held-out sets"),
            format!(
                "Every model of the generalisation and traditional tables, {mode}, scored on the \
                 {} sets none of them was trained or fitted on ({}). Fit is MATLAB's, 100 (1 - \
                 |y - yhat| / |y - mean(y)|): 100 % is perfect, 0 % no better than the mean. A \
                 model that diverged or exploded on a set (an MSE over {EXPLODED_RATIO} times the \
                 output's variance) has no means.",
                sets.len(),
                sets.join(", ")
            ),
        );
        t.part(format!("{mode}, over the held-out sets"));
        for (label, kind) in labels(mode) {
            t.column(label, kind);
        }
        for (label, model) in models {
            let scores = sets
                .iter()
                .map(|s| lab.score(model, set_index(s), mode))
                .collect::<Result<Vec<_>>>()?;
            t.row(*label, summary(&scores));
        }
        t.wall_time_s = started.elapsed().as_secs_f64();
        Ok(t)
    };
    Ok([
        table("simulation", Mode::FreeRun, &simulators, "Simulation")?,
        table(
            "prediction",
            Mode::OneStep,
            &networks,
            "One-step prediction",
        )?,
    ])
}

/// A held-out row: mean fit, lowest fit, mean MSE (marked as the worst run went where any
/// diverged or exploded) and the count of those runs.
fn summary(scores: &[Score]) -> Vec<Value> {
    let metrics: Vec<&Metrics> = scores
        .iter()
        .filter_map(|s| match s {
            Score::Bounded(m) | Score::Exploded(m) => Some(m),
            Score::Diverged => None,
        })
        .collect();
    let failed = scores.iter().filter(|s| s.bounded().is_none()).count();
    let n = metrics.len() as f64;
    let figures = [
        metrics.iter().map(|m| m.fit_pct).sum::<f64>() / n,
        metrics
            .iter()
            .map(|m| m.fit_pct)
            .fold(f64::INFINITY, f64::min),
        metrics.iter().map(|m| m.mse).sum::<f64>() / n,
    ];
    let diverged = scores.iter().any(|s| matches!(s, Score::Diverged));
    let mut values: Vec<Value> = figures
        .into_iter()
        .map(|v| match (diverged, failed) {
            (true, _) => DIVERGED,
            (false, 0) => Value::Number(v),
            (false, _) => Value::Exploded { exploded: v },
        })
        .collect();
    values.push(Value::Number(failed as f64));
    values
}

/// The recommendation, one item per use, from the held-out tables (`simulation`, then
/// `prediction`) over the `held_out` sets: the model with the best mean fit among those that
/// neither diverged nor exploded on any of them.
pub fn recommendation(tables: [&StudyTable; 2], held_out: &[&str]) -> Vec<String> {
    let uses = [
        (
            "Simulation (controller design)",
            Mode::FreeRun,
            "of the models that stayed bounded on every held-out set: given only the input, it \
             reproduces the gimbal best, which is what a controller is designed against",
        ),
        (
            "One-step prediction",
            Mode::OneStep,
            "on held-out data; it is fed the measured output at every sample, so use it where \
             measurements arrive every sample (an observer, fault detection), not to simulate",
        ),
    ];
    tables
        .into_iter()
        .zip(uses)
        .map(|(t, (use_, mode, why))| {
            let [fit, lowest, mse, failed] =
                labels(mode).map(|(l, k)| t.column_index(&heading(&l, k)));
            let number = |row: &super::tables::Row, column: Option<usize>| match column
                .map(|i| row.values[i])
            {
                Some(Value::Number(v)) => Some(v),
                _ => None,
            };
            let best = t
                .rows
                .iter()
                .filter(|r| number(r, failed) == Some(0.0))
                .filter_map(|r| Some((r, number(r, fit)?, number(r, lowest)?, number(r, mse)?)))
                .max_by(|a, b| a.1.total_cmp(&b.1));
            let sets = format!(
                "the {} held-out sets ({})",
                held_out.len(),
                held_out.join(", ")
            );
            match best {
                Some((row, fit, lowest, mse)) => format!(
                    "**{use_}: {}.** Mean {mode} fit {fit:.1} % over {sets}, lowest {lowest:.1} %; \
                     mean {mode} MSE {mse:.3e} (rad/s)^2. It has the best {mode} fit {why}.",
                    row.label
                ),
                None => format!(
                    "**{use_}: no model.** Every one of the {} models diverged or exploded in \
                     {mode} on at least one of {sets}.",
                    t.rows.len()
                ),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A held-out table in `mode` with rows `(label, mean fit, lowest fit, mean MSE, failed)`.
    fn table(mode: Mode, rows: &[(&str, Value, f64, f64, f64)]) -> StudyTable {
        let mut t = StudyTable::new("t", "T", "n");
        t.part("p");
        for (label, kind) in labels(mode) {
            t.column(label, kind);
        }
        for &(label, fit, lowest, mse, failed) in rows {
            t.row(
                label,
                vec![
                    fit,
                    Value::Number(lowest),
                    Value::Number(mse),
                    Value::Number(failed),
                ],
            );
        }
        t
    }

    fn recommend(simulation: &StudyTable, prediction: &StudyTable) -> Vec<String> {
        recommendation([simulation, prediction], &["sine5", "step"])
    }

    #[test]
    fn the_recommendation_follows_the_numbers() {
        let prediction = table(
            Mode::OneStep,
            &[
                ("net A", Value::Number(99.1), 98.0, 2e-6, 0.0),
                ("net B", Value::Number(97.0), 95.0, 4e-6, 0.0),
            ],
        );
        let physics_wins = table(
            Mode::FreeRun,
            &[
                ("physics", Value::Number(80.0), 60.0, 1.5e-3, 0.0),
                ("net A", Value::Number(40.0), -10.0, 9e-3, 0.0),
                // The best fit, but it blew up on one set: not a simulator.
                ("net B", Value::Exploded { exploded: 90.0 }, 85.0, 1e-4, 1.0),
            ],
        );
        let text = recommend(&physics_wins, &prediction);
        assert!(
            text[0].starts_with("**Simulation (controller design): physics.**"),
            "{}",
            text[0]
        );
        assert!(text[0].contains("Mean free-run fit 80.0 % over the 2 held-out sets (sine5, step)"));
        assert!(text[0].contains("lowest 60.0 %"), "{}", text[0]);
        assert!(text[0].contains("1.500e-3 (rad/s)^2"), "{}", text[0]);
        assert!(
            text[1].starts_with("**One-step prediction: net A.**"),
            "{}",
            text[1]
        );
        assert!(text[1].contains("Mean one-step fit 99.1 %"), "{}", text[1]);

        let network_wins = table(
            Mode::FreeRun,
            &[
                ("physics", Value::Number(80.0), 60.0, 1.5e-3, 0.0),
                ("net A", Value::Number(85.5), 70.0, 9e-4, 0.0),
            ],
        );
        let text = recommend(&network_wins, &prediction);
        assert!(
            text[0].starts_with("**Simulation (controller design): net A.**"),
            "{}",
            text[0]
        );
        assert!(text[0].contains("Mean free-run fit 85.5 %"), "{}", text[0]);
    }

    #[test]
    fn no_model_is_recommended_when_every_one_failed() {
        let failed = table(Mode::FreeRun, &[("net", DIVERGED, 0.0, 0.0, 2.0)]);
        let text = recommend(&failed, &failed);
        assert!(text[0].contains("no model"), "{}", text[0]);
    }

    #[test]
    fn held_out_rows_mark_a_failed_set() {
        let m = |mse: f64| Metrics {
            mse,
            rmse: mse.sqrt(),
            error_pct: 0.0,
            r2: 0.5,
            r2_det: 1.0 - mse,
            fit_pct: 100.0 * (1.0 - mse.sqrt()),
            samples: 10,
        };
        let bounded = summary(&[Score::Bounded(m(0.04)), Score::Bounded(m(0.16))]);
        assert_eq!(bounded[0], Value::Number(70.0));
        assert_eq!(bounded[1], Value::Number(60.0));
        assert_eq!(bounded[3], Value::Number(0.0));
        let exploded = summary(&[Score::Bounded(m(0.04)), Score::of(m(400.0))]);
        assert!(matches!(exploded[0], Value::Exploded { .. }));
        assert_eq!(exploded[3], Value::Number(1.0));
        let diverged = summary(&[Score::Bounded(m(0.04)), Score::Diverged]);
        assert_eq!(diverged[..3], [DIVERGED; 3]);
    }
}
