//! `select` end to end: configurations compared on a hold-out tail over seeds, the chosen
//! one scored once on a test record, its model written; bad configurations refused.

mod common;

use common::*;
use serde_json::Value;
use tempfile::TempDir;

fn rmse_of(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::INFINITY)
}

/// A JSON array of RMSEs (null: diverged, as infinity).
fn rmses(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(rmse_of).collect()
}

/// `eval`'s free-run RMSE of `model` on test.csv.
fn eval_rmse(dir: &std::path::Path, model: &str) -> f64 {
    let out = ok(
        dir,
        &[
            "eval", "--model", model, "--data", "test.csv", "--mode", "free-run", "--json",
        ],
    );
    rmse_of(&serde_json::from_str::<Value>(&out).unwrap()["rmse"])
}

/// The linear configuration the comparisons share.
const LINEAR: &str =
    "linear=--structure narx --mode free-run --hidden none --input-delays 2 --output-delays 2";
const NETWORK: &str = "network=--structure narx --mode free-run --hidden 4 --input-delays 2 --output-delays 2 --epochs 30";

/// `select` on train.csv (trained on 0:900, validated on 900:1200, seeds 1-5) with the
/// linear configuration and `extra`.
fn select(dir: &std::path::Path, extra: &[&str]) -> String {
    let mut args = vec![
        "select",
        "--data",
        "train.csv",
        "--range",
        "0:900",
        "--holdout",
        "900:1200",
        "--seeds",
        "1,2,3,4,5",
        "--config",
        LINEAR,
    ];
    args.extend_from_slice(extra);
    ok(dir, &args)
}

fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn the_choice_is_the_lowest_median_on_validation_and_the_test_is_scored_for_it_alone() {
    let dir = TempDir::new().unwrap();
    write_record(dir.path(), "train.csv", 1200, 1);
    write_record(dir.path(), "test.csv", 600, 2);
    let out = select(
        dir.path(),
        &[
            "--config",
            NETWORK,
            "--test",
            "test.csv",
            "--json",
            "-o",
            "chosen.json",
        ],
    );
    let json: Value = serde_json::from_str(&out).unwrap();
    let candidates = json["candidates"].as_array().unwrap();
    assert_eq!(candidates.len(), 2);
    let medians: Vec<f64> = candidates
        .iter()
        .map(|c| {
            let v: Vec<f64> = rmses(&c["validation"]);
            assert_eq!(v.len(), 5);
            let m = median(&v);
            assert!((rmse_of(&c["median"]) - m).abs() <= 1e-15 * m, "{c}");
            m
        })
        .collect();
    eprintln!(
        "validation medians: linear {:.4e}, network {:.4e}",
        medians[0], medians[1]
    );
    // The test system is nonlinear: the network wins on the held-out tail.
    assert!(medians[1] < medians[0], "{medians:?}");
    assert_eq!(json["chosen"], "network");
    let tests = json["test"].as_array().unwrap();
    assert_eq!(tests.len(), 1);
    assert!(tests[0]["range"].is_null());
    let test: Vec<f64> = rmses(&tests[0]["rmse"]);
    assert_eq!(test.len(), 5);
    assert!(test.iter().all(|t| t.is_finite() && *t > 0.0), "{test:?}");

    // The model written is the chosen configuration's lowest-validation seed, and eval
    // scores it on the test record as select did.
    let validation: Vec<f64> = rmses(&candidates[1]["validation"]);
    let kept = (0..5)
        .min_by(|&a, &b| validation[a].total_cmp(&validation[b]))
        .unwrap();
    let rmse = eval_rmse(dir.path(), "chosen.json");
    assert!(
        (rmse - test[kept]).abs() <= 1e-12 * rmse,
        "{rmse} vs {}",
        test[kept]
    );

    // Refitted on the training part and the hold-out together: the same choice, other
    // models for the test, and the file is the refitted one from the same seed.
    let refit = select(
        dir.path(),
        &[
            "--config",
            NETWORK,
            "--test",
            "test.csv",
            "--refit",
            "0:1200",
            "--json",
            "-o",
            "refit.json",
        ],
    );
    let refit: Value = serde_json::from_str(&refit).unwrap();
    assert_eq!(refit["chosen"], "network");
    assert_eq!(refit["refit"], "0:1200");
    assert_eq!(refit["candidates"], json["candidates"]);
    let refit_test: Vec<f64> = rmses(&refit["test"][0]["rmse"]);
    assert_ne!(refit_test, test);
    let rmse = eval_rmse(dir.path(), "refit.json");
    assert!((rmse - refit_test[kept]).abs() <= 1e-12 * rmse);

    // The tables say the same.
    let text = select(dir.path(), &[]);
    assert!(text.contains("| linear |"), "{text}");
    assert!(text.contains("| yes |"), "{text}");
    assert!(!text.contains("test, scored once"), "{text}");

    // Several test ranges: each scored, in the order given.
    let ranges = select(
        dir.path(),
        &[
            "--test",
            "test.csv",
            "--test-range",
            "0:300",
            "--test-range",
            "300:600",
            "--json",
        ],
    );
    let ranges: Value = serde_json::from_str(&ranges).unwrap();
    let scored: Vec<&str> = ranges["test"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["range"].as_str().unwrap())
        .collect();
    assert_eq!(scored, ["0:300", "300:600"]);
}

#[test]
fn bad_configurations_are_refused_with_their_name() {
    let dir = TempDir::new().unwrap();
    write_record(dir.path(), "train.csv", 400, 1);
    let base = [
        "select",
        "--data",
        "train.csv",
        "--range",
        "0:300",
        "--holdout",
        "300:400",
    ];
    let with = |extra: &[&'static str]| {
        let mut a = base.to_vec();
        a.extend_from_slice(extra);
        a
    };
    fails(
        dir.path(),
        &with(&["--config", "a=--hidden 3 --data other.csv"]),
        &["--config a", "--data", "select itself"],
    );
    fails(
        dir.path(),
        &with(&["--config", "a=--seed 4"]),
        &["--config a", "--seed"],
    );
    fails(
        dir.path(),
        &with(&["--config", "no-flags"]),
        &["NAME=FLAGS"],
    );
    fails(
        dir.path(),
        &with(&["--config", "a=--hidden 3 --no-such-flag"]),
        &["--config a", "--no-such-flag"],
    );
    fails(
        dir.path(),
        &with(&["--config", "a=--hidden 3 'unbalanced"]),
        &["--config a", "quotes"],
    );
    fails(
        dir.path(),
        &with(&["--config", "a=--hidden 3", "--seeds", "1,2,3,4"]),
        &["--seeds", "at least 5"],
    );
    fails(
        dir.path(),
        &with(&["--config", "a=--hidden 0"]),
        &["--config a, seed 1"],
    );
}

#[test]
fn folds_leave_each_block_out_in_turn_and_need_a_refit() {
    let dir = TempDir::new().unwrap();
    write_record(dir.path(), "train.csv", 1200, 1);
    write_record(dir.path(), "test.csv", 600, 2);
    let args = |extra: &[&'static str]| {
        let mut a = vec![
            "select",
            "--data",
            "train.csv",
            "--folds",
            "3",
            "--seeds",
            "1,2,3,4,5",
            "--config",
            LINEAR,
            "--config",
            NETWORK,
            "--test",
            "test.csv",
        ];
        a.extend_from_slice(extra);
        a
    };
    let out = ok(dir.path(), &args(&["--refit", "0:1200", "--json"]));
    let json: Value = serde_json::from_str(&out).unwrap();
    let candidates = json["candidates"].as_array().unwrap();
    // The linear model has no seed: every seed's score is the same root mean square of the
    // three blocks' free-run errors, each from a model that did not see its block.
    let linear = rmses(&candidates[0]["validation"]);
    assert!(
        linear
            .iter()
            .all(|v| v.is_finite() && (v - linear[0]).abs() <= 1e-12 * v),
        "{linear:?}"
    );
    let chosen = json["chosen"].as_str().unwrap();
    let best = candidates
        .iter()
        .min_by(|a, b| rmse_of(&a["median"]).total_cmp(&rmse_of(&b["median"])))
        .unwrap();
    assert_eq!(best["name"].as_str().unwrap(), chosen);
    assert_eq!(rmses(&json["test"][0]["rmse"]).len(), 5);
    // The linear model's first and last blocks by hand (trained on 400:1200 and on 0:800,
    // scored on 0:400 and 800:1200): with the middle block's, their squares make up three
    // times the square of the score.
    let block = |train: &str, test: &str| {
        ok(
            dir.path(),
            &[
                "train",
                "--data",
                "train.csv",
                "--range",
                train,
                "--structure",
                "narx",
                "--mode",
                "free-run",
                "--hidden",
                "none",
                "--input-delays",
                "2",
                "--output-delays",
                "2",
                "--quiet",
                "-o",
                "b.json",
            ],
        );
        let out = ok(
            dir.path(),
            &[
                "eval",
                "--model",
                "b.json",
                "--data",
                "train.csv",
                "--range",
                test,
                "--mode",
                "free-run",
                "--json",
            ],
        );
        rmse_of(&serde_json::from_str::<Value>(&out).unwrap()["rmse"])
    };
    let (first, last) = (block("400:1200", "0:400"), block("0:800", "800:1200"));
    let middle = 3.0 * linear[0] * linear[0] - first * first - last * last;
    assert!(
        middle > 0.0 && middle < 3.0 * linear[0] * linear[0],
        "{first} {last} {linear:?}"
    );
    fails(dir.path(), &args(&[]), &["--refit"]);
    fails(
        dir.path(),
        &args(&["--refit", "0:1200", "--holdout", "900:1200"]),
        &["--holdout"],
    );
}
