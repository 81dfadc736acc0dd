//! The study's tables as numbers (results.json) and as formatted cells (the report): one
//! struct feeds both, so the report can only show what results.json holds.

use serde::Serialize;
use sysid_core::Metrics;
use sysid_report::Table;

/// One table of the study.
#[derive(Debug, Clone, Serialize)]
pub struct StudyTable {
    /// Short name: structure, structure-sets, per-set, generalisation, traditional.
    pub id: &'static str,
    /// The title, with the thesis's table number.
    pub title: String,
    /// What the numbers are: data, mode, averaging.
    pub note: String,
    /// Wall time of the stage that trained and scored this table's models (s).
    pub wall_time_s: f64,
    /// The columns after the row labels.
    pub columns: Vec<Column>,
    /// The rows, one value per column each.
    pub rows: Vec<Row>,
}

/// A column: its heading and how its numbers are shown.
#[derive(Debug, Clone, Serialize)]
pub struct Column {
    /// The heading, with the mode it measures (one-step or free-run).
    pub label: String,
    /// What the numbers are.
    pub kind: Kind,
}

/// How a column's numbers are shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    /// Mean squared error, (rad/s)^2 on the twin: 4 significant digits.
    Mse,
    /// The thesis's R^2 (squared correlation): 5 decimals, as the thesis prints it.
    R2,
    /// A count (trials).
    Count,
    /// Seconds.
    Seconds,
}

/// A row: its label (a network, a data set, a model) and one value per column.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// What the row is about.
    pub label: String,
    /// One value per column.
    pub values: Vec<Value>,
}

/// A cell: a number, or why there is none.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Value {
    /// A figure.
    Number(f64),
    /// Why there is none: `diverged`, or `-` where the thesis gives no figure.
    Text(&'static str),
}

/// Every trial's simulation left the divergence bound.
pub const DIVERGED: Value = Value::Text("diverged");
/// The thesis gives no figure.
pub const NO_THESIS_FIGURE: Value = Value::Text("-");

impl Value {
    /// The thesis's figure, or `-` where it gives none.
    pub fn or_missing(v: Option<f64>) -> Value {
        v.map_or(NO_THESIS_FIGURE, Value::Number)
    }

    fn format(self, kind: Kind) -> String {
        match self {
            Value::Text(t) => t.to_string(),
            Value::Number(v) => match kind {
                Kind::Mse => format!("{v:.3e}"),
                Kind::R2 => format!("{v:.5}"),
                Kind::Count => format!("{v:.0}"),
                Kind::Seconds => format!("{v:.2}"),
            },
        }
    }
}

/// Mean MSE and mean R^2 over trials whose run stayed bounded (`None` where it diverged),
/// and how many diverged.
pub fn trial_means(scores: &[Option<Metrics>]) -> (Value, Value, usize) {
    let ok: Vec<&Metrics> = scores.iter().flatten().collect();
    let diverged = scores.len() - ok.len();
    if ok.is_empty() {
        return (DIVERGED, DIVERGED, diverged);
    }
    let mean = |f: fn(&Metrics) -> f64| {
        Value::Number(ok.iter().map(|m| f(m)).sum::<f64>() / ok.len() as f64)
    };
    (mean(|m| m.mse), mean(|m| m.r2), diverged)
}

/// MSE and R^2 of one run, or "diverged".
pub fn mse_r2(score: Option<Metrics>) -> [Value; 2] {
    match score {
        Some(m) => [Value::Number(m.mse), Value::Number(m.r2)],
        None => [DIVERGED, DIVERGED],
    }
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
            rows: Vec::new(),
        }
    }

    /// Adds a column.
    pub fn column(&mut self, label: impl Into<String>, kind: Kind) {
        self.columns.push(Column {
            label: label.into(),
            kind,
        });
    }

    /// Adds a row; it has one value per column (a bug otherwise).
    pub fn row(&mut self, label: impl Into<String>, values: Vec<Value>) {
        assert_eq!(values.len(), self.columns.len(), "row width");
        self.rows.push(Row {
            label: label.into(),
            values,
        });
    }

    /// The formatted table, first column the row labels under `first`.
    pub fn formatted(&self, first: &str) -> Table {
        Table {
            header: std::iter::once(first.to_string())
                .chain(self.columns.iter().map(|c| c.label.clone()))
                .collect(),
            rows: self
                .rows
                .iter()
                .map(|r| {
                    std::iter::once(r.label.clone())
                        .chain(
                            r.values
                                .iter()
                                .zip(&self.columns)
                                .map(|(v, c)| v.format(c.kind)),
                        )
                        .collect()
                })
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(mse: f64, r2: f64) -> Metrics {
        Metrics {
            mse,
            rmse: mse.sqrt(),
            error_pct: 0.0,
            r2,
            r2_det: r2,
            fit_pct: 0.0,
            samples: 10,
        }
    }

    #[test]
    fn means_leave_out_diverged_trials_and_count_them() {
        let (mse, r2, diverged) = trial_means(&[Some(m(1.0, 0.5)), None, Some(m(3.0, 0.7))]);
        assert_eq!(mse, Value::Number(2.0));
        assert!(matches!(r2, Value::Number(v) if (v - 0.6).abs() < 1e-15));
        assert_eq!(diverged, 1);
        assert_eq!(trial_means(&[None]), (DIVERGED, DIVERGED, 1));
    }

    #[test]
    fn cells_are_formatted_by_kind() {
        let mut t = StudyTable::new("t", "T", "n");
        t.column("MSE", Kind::Mse);
        t.column("R2", Kind::R2);
        t.column("n", Kind::Count);
        t.row(
            "a",
            vec![
                Value::Number(1.23456e-6),
                Value::Number(0.999994),
                Value::Number(2.0),
            ],
        );
        t.row("b", vec![DIVERGED, NO_THESIS_FIGURE, NO_THESIS_FIGURE]);
        let f = t.formatted("set");
        assert_eq!(f.header, ["set", "MSE", "R2", "n"]);
        assert_eq!(f.rows[0], ["a", "1.235e-6", "0.99999", "2"]);
        assert_eq!(f.rows[1], ["b", "diverged", "-", "-"]);
        let json = serde_json::to_value(&t).unwrap();
        assert_eq!(json["rows"][1]["values"][0], "diverged");
        assert_eq!(json["rows"][0]["values"][0], 1.23456e-6);
    }
}
