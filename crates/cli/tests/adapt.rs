//! `gimbal-sysid adapt` end to end: a hybrid trained on the twin follows a payload swap
//! (inertia +30 % from 10 s, `plant simulate --change`) by EKF, with the predictions file
//! and the JSON report; a network adapts by RLS and by the sliding window.

mod common;

use common::*;

#[test]
fn a_hybrid_follows_a_payload_swap_by_ekf() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    twin_record(dir, "train.csv", "10", "777", &[]);
    twin_record(
        dir,
        "swap.csv",
        "16",
        "42",
        &["--change", "gimbal.inertia=+30%@4"],
    );
    ok(
        dir,
        &[
            "train",
            "--data",
            "train.csv",
            "--structure",
            "hybrid",
            "--hidden",
            "8",
            "--physics",
            "thesis",
            "--free",
            "j,c,k",
            "--epochs",
            "30",
            "--quiet",
            "-o",
            "hybrid.json",
        ],
    );
    let text = ok(
        dir,
        &[
            "adapt",
            "--model",
            "hybrid.json",
            "--data",
            "swap.csv",
            "--method",
            "ekf",
            "--predictions",
            "pred.csv",
            "-o",
            "adapted.json",
        ],
    );
    assert!(
        text.contains("inertia") && text.contains("25-step"),
        "{text}"
    );
    let json: serde_json::Value = serde_json::from_str(&ok(
        dir,
        &[
            "adapt",
            "--model",
            "hybrid.json",
            "--data",
            "swap.csv",
            "--method",
            "ekf",
            "--json",
        ],
    ))
    .unwrap();
    let twin_j = 0.182188;
    let windows = json["windows"].as_array().unwrap();
    let j_at = |i: usize| windows[i]["params"][0].as_f64().unwrap();
    assert!((j_at(2) / twin_j - 1.0).abs() < 0.01, "{}", j_at(2));
    assert!(
        (j_at(14) / (1.3 * twin_j) - 1.0).abs() < 0.03,
        "{}",
        j_at(14)
    );
    let rmse = |i: usize, key: &str| windows[i][key].as_f64().unwrap();
    assert!(rmse(14, "frozen_rmse") > 5.0 * rmse(2, "frozen_rmse"));
    assert!(rmse(14, "ahead_rmse") < 1.5 * rmse(2, "ahead_rmse"));
    assert_eq!(json["guard_events"], 0);
    assert_eq!(json["trajectory"]["inertia"].as_array().unwrap().len(), 17);
    // The predictions: one-step, 25-step and frozen beside the record; the adapted model
    // loads and carries the new inertia.
    let hat = csv_column(&dir.join("pred.csv"), "y_hat_25");
    assert_eq!(hat.len(), 40_000);
    csv_column(&dir.join("pred.csv"), "y_frozen");
    let adapted = std::fs::read_to_string(dir.join("adapted.json")).unwrap();
    assert!(adapted.contains("\"inertia\""), "{adapted}");
    let eval = ok(
        dir,
        &[
            "eval",
            "--model",
            "adapted.json",
            "--data",
            "swap.csv",
            "--range",
            "20000:",
        ],
    );
    assert!(eval.contains("free-run"), "{eval}");
}

#[test]
fn a_network_adapts_by_rls_and_by_the_sliding_window() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    write_record(dir, "d.csv", 3000, 2);
    quick_model(dir, "d.csv", "m.json", &[]);
    for method in ["rls", "lm-window"] {
        let json: serde_json::Value = serde_json::from_str(&ok(
            dir,
            &[
                "adapt",
                "--model",
                "m.json",
                "--data",
                "d.csv",
                "--fs",
                "1000",
                "--method",
                method,
                "--window",
                "500",
                "--every",
                "100",
                "--report-every",
                "0.5",
                "--json",
            ],
        ))
        .unwrap();
        let windows = json["windows"].as_array().unwrap();
        assert_eq!(windows.len(), 5, "{method}: {json}");
        for w in windows {
            assert!(
                w["one_step_rmse"].as_f64().unwrap().is_finite(),
                "{method}: {w}"
            );
        }
        assert!(!json["params"].as_array().unwrap().is_empty());
    }
}
