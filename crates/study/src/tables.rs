//! The study's tables as numbers (results.json) and as formatted cells (the report): one
//! struct feeds both, so the report can only show what results.json holds.

use serde::Serialize;
use sysid_core::Metrics;
use sysid_report::Table;

/// One table of the study.
#[derive(Debug, Clone, Serialize)]
pub struct StudyTable {
    /// Short name: simulation, prediction, structure, structure-sets, per-set,
    /// generalisation, traditional.
    pub id: &'static str,
    /// The title, with the thesis's table number.
    pub title: String,
    /// What the numbers are: data, mode, averaging.
    pub note: String,
    /// Wall time of the stage that trained and scored this table's models (s).
    pub wall_time_s: f64,
    /// The columns after the row labels.
    pub columns: Vec<Column>,
    /// The parts the report shows the table in, each a run of consecutive columns.
    pub parts: Vec<Part>,
    /// The rows, one value per column each.
    pub rows: Vec<Row>,
}

/// A column: its heading and how its numbers are shown.
#[derive(Debug, Clone, Serialize)]
pub struct Column {
    /// The heading, with the mode it measures (one-step or free-run) and its unit.
    pub label: String,
    /// What the numbers are.
    pub kind: Kind,
}

/// Columns of a table that the report shows as a table of their own, under `caption`: a
/// metric or a mode, so that no table is wider than [`PART_COLUMNS`] and the row labels.
#[derive(Debug, Clone, Serialize)]
pub struct Part {
    /// What the part's columns have in common.
    pub caption: String,
    /// Its columns' indices in [`StudyTable::columns`].
    pub columns: Vec<usize>,
}

/// The most columns a part holds besides the row labels.
pub const PART_COLUMNS: usize = 7;

/// How a column's numbers are shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    /// Mean squared error in (rad/s)^2: 4 significant digits.
    Mse,
    /// The thesis's R^2 (squared correlation): 5 decimals, as the thesis prints it.
    R2,
    /// MATLAB's fit, 100 (1 - ||y - yhat|| / ||y - mean(y)||), in %: 2 decimals.
    FitPct,
    /// A count (trials, sets).
    Count,
    /// Seconds.
    Seconds,
}

impl Kind {
    /// The unit a heading states.
    fn unit(self) -> Option<&'static str> {
        match self {
            Kind::Mse => Some("(rad/s)^2"),
            Kind::FitPct => Some("%"),
            Kind::Seconds => Some("s"),
            Kind::R2 | Kind::Count => None,
        }
    }
}

/// A column's heading: `label` and the kind's unit, if it has one.
pub fn heading(label: &str, kind: Kind) -> String {
    match kind.unit() {
        Some(unit) => format!("{label} [{unit}]"),
        None => label.to_string(),
    }
}

/// A row: its label (a network, a data set, a model) and one value per column.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// What the row is about.
    pub label: String,
    /// One value per column.
    pub values: Vec<Value>,
}

/// A cell: a number, or why there is none to read.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Value {
    /// A figure.
    Number(f64),
    /// A figure of a run that exploded ([`Score::Exploded`]): the report says `exploded`,
    /// results.json keeps the number as `{"exploded": number}`.
    Exploded {
        /// The figure.
        exploded: f64,
    },
    /// Why there is none: `diverged`, or `-` where the thesis gives no figure.
    Text(&'static str),
}

/// Every trial's simulation left the divergence bound.
pub const DIVERGED: Value = Value::Text("diverged");
/// The thesis gives no figure.
pub const NO_THESIS_FIGURE: Value = Value::Text("-");

/// A run whose MSE is more than this many times the variance of the measured output (over
/// the scored samples) has exploded: its figures only say that it blew up.
pub const EXPLODED_RATIO: f64 = 100.0;

/// How one run (a model on a set in a mode) went.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Score {
    /// It stayed bounded: its figures.
    Bounded(Metrics),
    /// It stayed finite but exploded ([`EXPLODED_RATIO`]).
    Exploded(Metrics),
    /// Its simulation left the divergence bound or went non-finite.
    Diverged,
}

impl Score {
    /// The score of a finite run with `metrics`.
    pub fn of(metrics: Metrics) -> Score {
        // 1 - r2_det = SSE / SST: the MSE over the measured output's variance.
        if 1.0 - metrics.r2_det > EXPLODED_RATIO {
            Score::Exploded(metrics)
        } else {
            Score::Bounded(metrics)
        }
    }

    /// The figures of a bounded run.
    pub fn bounded(&self) -> Option<&Metrics> {
        match self {
            Score::Bounded(m) => Some(m),
            Score::Exploded(_) | Score::Diverged => None,
        }
    }

    /// A figure of the run as a cell: a number, `exploded` or `diverged`.
    pub fn value(&self, figure: fn(&Metrics) -> f64) -> Value {
        match self {
            Score::Bounded(m) => Value::Number(figure(m)),
            Score::Exploded(m) => Value::Exploded {
                exploded: figure(m),
            },
            Score::Diverged => DIVERGED,
        }
    }
}

impl Value {
    /// The thesis's figure, or `-` where it gives none.
    pub fn or_missing(v: Option<f64>) -> Value {
        v.map_or(NO_THESIS_FIGURE, Value::Number)
    }

    fn format(self, kind: Kind) -> String {
        match self {
            Value::Text(t) => t.to_string(),
            Value::Exploded { .. } => "exploded".to_string(),
            Value::Number(v) => match kind {
                Kind::Mse => format!("{v:.3e}"),
                Kind::R2 => format!("{v:.5}"),
                Kind::FitPct | Kind::Seconds => format!("{v:.2}"),
                Kind::Count => format!("{v:.0}"),
            },
        }
    }
}

/// Means of `figures` over the trials whose run stayed bounded, and how many trials did not
/// (diverged or exploded). Where none stayed bounded, the means are `diverged`, or
/// `exploded` (means over the exploded runs) if any only exploded.
pub fn trial_means(scores: &[Score], figures: &[fn(&Metrics) -> f64]) -> (Vec<Value>, usize) {
    let bounded: Vec<&Metrics> = scores.iter().filter_map(Score::bounded).collect();
    let failed = scores.len() - bounded.len();
    let exploded: Vec<&Metrics> = scores
        .iter()
        .filter_map(|s| match s {
            Score::Exploded(m) => Some(m),
            Score::Bounded(_) | Score::Diverged => None,
        })
        .collect();
    let mean = |runs: &[&Metrics], f: fn(&Metrics) -> f64| {
        runs.iter().map(|m| f(m)).sum::<f64>() / runs.len() as f64
    };
    let values = figures
        .iter()
        .map(|&f| {
            if !bounded.is_empty() {
                Value::Number(mean(&bounded, f))
            } else if !exploded.is_empty() {
                Value::Exploded {
                    exploded: mean(&exploded, f),
                }
            } else {
                DIVERGED
            }
        })
        .collect();
    (values, failed)
}

impl StudyTable {
    /// An empty table.
    pub fn new(id: &'static str, title: impl Into<String>, note: impl Into<String>) -> Self {
        StudyTable {
            id,
            title: title.into(),
            note: note.into(),
            wall_time_s: 0.0,
            columns: Vec::new(),
            parts: Vec::new(),
            rows: Vec::new(),
        }
    }

    /// Starts a part: the columns added next are shown together under `caption`.
    pub fn part(&mut self, caption: impl Into<String>) {
        self.parts.push(Part {
            caption: caption.into(),
            columns: Vec::new(),
        });
    }

    /// Adds a column to the current part; the heading gets the kind's unit. A part of more
    /// than [`PART_COLUMNS`] columns, or a column before any part, is a bug.
    pub fn column(&mut self, label: impl Into<String>, kind: Kind) {
        let label = heading(&label.into(), kind);
        let index = self.columns.len();
        let part = self.parts.last_mut().expect("a column belongs to a part");
        assert!(part.columns.len() < PART_COLUMNS, "part width");
        part.columns.push(index);
        self.columns.push(Column { label, kind });
    }

    /// Adds a row; it has one value per column (a bug otherwise).
    pub fn row(&mut self, label: impl Into<String>, values: Vec<Value>) {
        assert_eq!(values.len(), self.columns.len(), "row width");
        self.rows.push(Row {
            label: label.into(),
            values,
        });
    }

    /// The column labelled `label` (with its unit).
    pub fn column_index(&self, label: &str) -> Option<usize> {
        self.columns.iter().position(|c| c.label == label)
    }

    /// The table's parts as formatted tables under their captions, the first column the row
    /// labels under `first`.
    pub fn formatted(&self, first: &str) -> Vec<(&str, Table)> {
        self.parts
            .iter()
            .map(|part| {
                let header = std::iter::once(first.to_string())
                    .chain(part.columns.iter().map(|&i| self.columns[i].label.clone()))
                    .collect();
                let rows = self
                    .rows
                    .iter()
                    .map(|r| {
                        std::iter::once(r.label.clone())
                            .chain(
                                part.columns
                                    .iter()
                                    .map(|&i| r.values[i].format(self.columns[i].kind)),
                            )
                            .collect()
                    })
                    .collect();
                (part.caption.as_str(), Table { header, rows })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Metrics of a run with MSE `mse` on an output of variance 1.
    fn m(mse: f64, r2: f64) -> Metrics {
        Metrics {
            mse,
            rmse: mse.sqrt(),
            error_pct: 0.0,
            r2,
            r2_det: 1.0 - mse,
            fit_pct: 100.0 * (1.0 - mse.sqrt()),
            samples: 10,
        }
    }

    const MSE_R2: [fn(&Metrics) -> f64; 2] = [|m| m.mse, |m| m.r2];

    #[test]
    fn a_run_explodes_past_a_hundred_times_the_output_variance() {
        assert!(matches!(Score::of(m(100.0, 0.1)), Score::Bounded(_)));
        assert!(matches!(Score::of(m(100.5, 0.1)), Score::Exploded(_)));
    }

    #[test]
    fn means_leave_out_diverged_and_exploded_trials_and_count_them() {
        let scores = [
            Score::Bounded(m(1.0, 0.5)),
            Score::Diverged,
            Score::Exploded(m(1e3, 0.2)),
            Score::Bounded(m(3.0, 0.7)),
        ];
        let (values, failed) = trial_means(&scores, &MSE_R2);
        assert_eq!(values[0], Value::Number(2.0));
        assert!(matches!(values[1], Value::Number(v) if (v - 0.6).abs() < 1e-15));
        assert_eq!(failed, 2);
        assert_eq!(
            trial_means(&[Score::Diverged], &MSE_R2),
            (vec![DIVERGED, DIVERGED], 1)
        );
        let (values, failed) =
            trial_means(&[Score::Diverged, Score::Exploded(m(1e3, 0.2))], &MSE_R2);
        assert_eq!(values[0], Value::Exploded { exploded: 1e3 });
        assert_eq!(failed, 2);
    }

    #[test]
    fn cells_are_formatted_by_kind_and_parts_are_tables_of_their_own() {
        let mut t = StudyTable::new("t", "T", "n");
        t.part("errors");
        t.column("MSE", Kind::Mse);
        t.column("R2", Kind::R2);
        t.part("counts");
        t.column("n", Kind::Count);
        t.row(
            "a",
            vec![
                Value::Number(1.23456e-6),
                Value::Number(0.999994),
                Value::Number(2.0),
            ],
        );
        t.row(
            "b",
            vec![
                Value::Exploded { exploded: 7e3 },
                DIVERGED,
                NO_THESIS_FIGURE,
            ],
        );
        let parts = t.formatted("set");
        assert_eq!(parts.len(), 2);
        let (caption, errors) = &parts[0];
        assert_eq!(*caption, "errors");
        assert_eq!(errors.header, ["set", "MSE [(rad/s)^2]", "R2"]);
        assert_eq!(errors.rows[0], ["a", "1.235e-6", "0.99999"]);
        assert_eq!(errors.rows[1], ["b", "exploded", "diverged"]);
        assert_eq!(parts[1].1.header, ["set", "n"]);
        assert_eq!(parts[1].1.rows[1], ["b", "-"]);
        let json = serde_json::to_value(&t).unwrap();
        assert_eq!(json["rows"][1]["values"][0]["exploded"], 7e3);
        assert_eq!(json["rows"][1]["values"][1], "diverged");
        assert_eq!(json["rows"][0]["values"][0], 1.23456e-6);
        assert_eq!(json["parts"][1]["columns"], serde_json::json!([2]));
    }

    #[test]
    #[should_panic(expected = "part width")]
    fn a_part_holds_at_most_seven_columns() {
        let mut t = StudyTable::new("t", "T", "n");
        t.part("wide");
        for i in 0..=PART_COLUMNS {
            t.column(format!("c{i}"), Kind::Count);
        }
    }
}
