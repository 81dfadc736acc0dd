//! What the tool says about a model can be trusted: the stability verdict, the closing
//! figure of `train` scored as `eval` scores it, and a diverged run's output for scripts.

mod common;

use common::*;
use serde_json::Value;
use std::path::Path;
use tempfile::TempDir;

/// A record and a linear NARX (no hidden layer, one output lag) trained on it, whose weights
/// a test then sets by hand.
fn linear_narx() -> TempDir {
    let d = tempfile::tempdir().unwrap();
    write_record(d.path(), "d.csv", 600, 3);
    ok(
        d.path(),
        &[
            "train",
            "--data",
            "d.csv",
            "--structure",
            "narx",
            "--hidden",
            "none",
            "--input-delays",
            "1",
            "--output-delays",
            "1",
            "--epochs",
            "2",
            "--quiet",
            "-o",
            "linear.json",
        ],
    );
    d
}

/// The model of `linear_narx` as `y(n) = a y(n-1)` (scaled units), written to `name`.
fn with_feedback(dir: &Path, a: f64, name: &str) {
    let mut m: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("linear.json")).unwrap()).unwrap();
    let params = m["model"]["params"].as_array_mut().unwrap();
    let n = params.len();
    // Weights u(n), u(n-1), y(n-1), then the bias.
    for (i, p) in params.iter_mut().enumerate() {
        *p = if i == n - 2 { a.into() } else { 0.0.into() };
    }
    write(dir, name, &m.to_string());
}

#[test]
fn validate_gives_a_stability_verdict_with_its_evidence() {
    let d = linear_narx();
    with_feedback(d.path(), 0.5, "half.json");
    with_feedback(d.path(), 2.0, "double.json");
    let text = ok(
        d.path(),
        &["validate", "--model", "half.json", "--data", "d.csv"],
    );
    assert!(
        text.contains("stability of the free run on d.csv: stable"),
        "{text}"
    );
    assert!(text.contains("largest modulus 0.500000"), "{text}");
    assert!(text.contains("window shifted by 10 samples"), "{text}");
    assert!(text.contains("response to step to the maximum"), "{text}");
    // An unstable model is still validated: its verdict, and each horizon that diverged.
    let text = ok(
        d.path(),
        &["validate", "--model", "double.json", "--data", "d.csv"],
    );
    assert!(
        text.contains("on d.csv: unstable (7 of 7 free runs"),
        "{text}"
    );
    assert!(text.contains("free-run diverged at sample"), "{text}");
    let json = ok(
        d.path(),
        &[
            "validate",
            "--model",
            "double.json",
            "--data",
            "d.csv",
            "--json",
        ],
    );
    let v: Value = serde_json::from_str(&json).unwrap();
    let s = &v["stability"];
    assert_eq!(s["verdict"], "unstable", "{s}");
    assert!((s["linearised"]["max_modulus"].as_f64().unwrap() - 2.0).abs() < 1e-9);
    assert_eq!(s["starts"]["runs"].as_array().unwrap().len(), 7);
    assert!(
        s["starts"]["runs"][0]["diverged_at"].as_u64().is_some(),
        "{s}"
    );
    assert_eq!(s["responses"].as_array().unwrap().len(), 4);
}

#[test]
fn a_diverged_eval_says_where_as_json_and_keeps_the_predictions_up_to_it() {
    let d = linear_narx();
    with_feedback(d.path(), 2.0, "double.json");
    let r = run(
        d.path(),
        &[
            "eval",
            "--model",
            "double.json",
            "--data",
            "d.csv",
            "--json",
            "--predictions",
            "p.csv",
        ],
    );
    assert!(!r.ok() && !r.stderr.contains("panicked"), "{}", r.stderr);
    assert!(r.stdout.ends_with('\n'));
    let v: Value = serde_json::from_str(&r.stdout).unwrap();
    assert_eq!(v["error"]["kind"], "diverged", "{v}");
    let sample = v["error"]["sample"].as_u64().unwrap() as usize;
    assert!(sample > 1 && sample < 600, "{v}");
    assert!(
        r.stderr
            .contains(&format!("up to the divergence (samples 0..{sample})")),
        "{}",
        r.stderr
    );
    let written = std::fs::read_to_string(d.path().join("p.csv")).unwrap();
    let lines: Vec<&str> = written.lines().collect();
    assert_eq!(lines[0], "t,u,y,y_hat");
    assert_eq!(lines.len(), 1 + sample, "{written}");
    // Every value written is a number: the prediction up to the divergence, not NaN.
    for line in &lines[1..] {
        for field in line.split(',') {
            assert!(field.parse::<f64>().unwrap().is_finite(), "{line}");
        }
    }
}

#[test]
fn train_prints_the_verdict_and_scores_with_evals_initial_window() {
    let d = tempfile::tempdir().unwrap();
    write_record(d.path(), "d.csv", 800, 5);
    let trained = ok(
        d.path(),
        &[
            "train",
            "--data",
            "d.csv",
            "--structure",
            "narx",
            "--hidden",
            "2",
            "--epochs",
            "5",
            "--init",
            "20",
            "--quiet",
            "-o",
            "m.json",
        ],
    );
    assert!(
        trained.contains("stability of the free run on training data d.csv: "),
        "{trained}"
    );
    let evaluated = ok(
        d.path(),
        &[
            "eval", "--model", "m.json", "--data", "d.csv", "--init", "20",
        ],
    );
    // The same figure to the last digit: 780 scored samples, not 798 from the longest lag.
    let figure = |text: &str| {
        let line = text
            .lines()
            .find(|l| l.starts_with("free-run on "))
            .unwrap();
        line[line.find("output y").unwrap()..].to_string()
    };
    assert_eq!(figure(&trained), figure(&evaluated));
    assert!(
        figure(&trained).contains("(780 scored samples)"),
        "{trained}"
    );
}
