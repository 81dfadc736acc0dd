//! `validate` end to end: residual verdicts and the k-step table of CLI-trained models.

mod common;

use common::*;
use std::path::Path;
use tempfile::TempDir;

/// A directory with `train.csv`, `test.csv` (400 samples each) and `m.json`, a quick model.
fn setup() -> TempDir {
    let d = TempDir::new().unwrap();
    write_record(d.path(), "train.csv", 400, 1);
    write_record(d.path(), "test.csv", 400, 2);
    quick_model(d.path(), "train.csv", "m.json", &[]);
    d
}

fn validate_json(dir: &Path, args: &[&str]) -> serde_json::Value {
    let mut all = vec!["validate", "--json"];
    all.extend_from_slice(args);
    let out = ok(dir, &all);
    serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("not JSON ({e}): {out}"))
}

#[test]
fn prints_both_verdicts_the_lags_and_the_kstep_table() {
    let d = setup();
    let out = ok(
        d.path(),
        &["validate", "--model", "m.json", "--data", "test.csv"],
    );
    for needle in [
        "residual tests of the one-step residuals on test.csv",
        "output y: whiteness ",
        "output y vs input u: independence ",
        "outside the band at lags",
        "k-step-ahead prediction on test.csv, output y",
        "R2 (thesis)",
        "fit %",
        "free-run",
    ] {
        assert!(out.contains(needle), "no `{needle}` in:\n{out}");
    }
    let rows: Vec<&str> = out
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .filter(|k| ["1", "2", "5", "10", "20", "50", "100", "free-run"].contains(k))
        .collect();
    assert_eq!(rows, ["1", "2", "5", "10", "20", "50", "100", "free-run"]);
}

#[test]
fn json_has_the_verdicts_correlations_and_curve() {
    let d = setup();
    let j = validate_json(
        d.path(),
        &[
            "--model",
            "m.json",
            "--data",
            "test.csv",
            "--lags",
            "10",
            "--horizons",
            "3,7",
        ],
    );
    assert_eq!(j["mode"], "one-step");
    assert_eq!(j["data"], "test.csv");
    assert!(j["whiteness_pass"].is_boolean() && j["independence_pass"].is_boolean());
    let t = &j["residual_tests"][0];
    assert_eq!(
        (t["output"].as_str(), t["input"].as_str()),
        (Some("y"), Some("u"))
    );
    assert_eq!(t["autocorr"].as_array().unwrap().len(), 10);
    assert_eq!(t["crosscorr"].as_array().unwrap().len(), 21);
    for key in [
        "band",
        "autocorr_outside",
        "crosscorr_outside",
        "ljung_box_q",
        "ljung_box_limit",
        "cross_s",
        "cross_limit",
        "whiteness_pass",
        "independence_pass",
    ] {
        assert!(!t[key].is_null(), "no `{key}` in {t}");
    }
    let modes: Vec<&str> = j["kstep"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["mode"].as_str().unwrap())
        .collect();
    assert_eq!(modes, ["one-step", "k-step:3", "k-step:7", "free-run"]);
    let first = &j["kstep"][0];
    assert_eq!(first["k"], 1);
    for key in ["mse", "rmse", "r2", "fit_pct", "samples"] {
        assert!(first[key].is_number(), "no `{key}` in {first}");
    }
    let free = validate_json(
        d.path(),
        &[
            "--model", "m.json", "--data", "test.csv", "--mode", "free-run",
        ],
    );
    assert_eq!(free["mode"], "free-run");
}

#[test]
fn an_under_modelled_network_is_flagged() {
    let d = TempDir::new().unwrap();
    write_record(d.path(), "train.csv", 600, 3);
    write_record(d.path(), "test.csv", 600, 4);
    // The system's output depends on u(n-1) and u(n-2); this model sees u(n) only.
    quick_model(
        d.path(),
        "train.csv",
        "under.json",
        &["--input-delays", "0", "--output-delays", "1"],
    );
    let j = validate_json(d.path(), &["--model", "under.json", "--data", "test.csv"]);
    assert_eq!(j["whiteness_pass"], false, "{j}");
    assert_eq!(j["independence_pass"], false, "{j}");
}

#[test]
fn bad_flags_are_refused_clearly() {
    let d = setup();
    let base = ["validate", "--model", "m.json", "--data", "test.csv"];
    let with = |extra: &[&'static str]| -> Vec<&'static str> {
        base.iter().chain(extra).copied().collect()
    };
    fails(d.path(), &with(&["--lags", "0"]), &["lags", "between 1"]);
    fails(d.path(), &with(&["--lags", "5000"]), &["test.csv", "lags"]);
    fails(d.path(), &with(&["--lags", "-2"]), &["--lags"]);
    fails(d.path(), &with(&["--horizons", "2,0"]), &["horizons"]);
    fails(d.path(), &with(&["--horizons", "two"]), &["--horizons"]);
    fails(d.path(), &with(&["--mode", "sideways"]), &["unknown mode"]);
    fails(
        d.path(),
        &with(&["--init", "1000"]),
        &["test.csv", "samples"],
    );
    fails(
        d.path(),
        &["validate", "--model", "missing.json", "--data", "test.csv"],
        &["missing.json"],
    );
}

#[test]
fn a_rest_start_changes_only_the_initial_state() {
    let d = setup();
    let args = [
        "--model", "m.json", "--data", "test.csv", "--mode", "free-run",
    ];
    let measured = validate_json(d.path(), &args);
    let rest = validate_json(d.path(), &[&args[..], &["--rest-start"]].concat());
    // The same samples are tested either way; only the simulation's start differs.
    assert_eq!(
        measured["residual_tests"][0]["samples"],
        rest["residual_tests"][0]["samples"]
    );
    assert!(rest["residual_tests"][0]["samples"].as_u64().unwrap() > 0);
    assert_eq!(rest["mode"], "free-run");
}
