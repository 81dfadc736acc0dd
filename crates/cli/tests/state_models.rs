//! `train --structure hybrid|neural-ss` end to end: train, save, evaluate, validate and plot
//! like any model; bad settings are refused with the flag named.

mod common;

use common::{fails, ok};
use sysid_core::Model;
use sysid_io::ModelFile;

/// Two seconds of the twin's random-steps response, from rest, at 2500 Hz.
fn twin_record(dir: &std::path::Path, name: &str, seed: &str) -> String {
    let u = format!("{name}_u.csv");
    ok(
        dir,
        &[
            "signal",
            "random-steps",
            "--hold-spacing",
            "log",
            "--min-hold",
            "0.0004",
            "--max-hold",
            "0.5",
            "--amplitude",
            "0.3",
            "--duration",
            "2",
            "--seed",
            seed,
            "-o",
            &u,
        ],
    );
    let out = format!("{name}.csv");
    ok(
        dir,
        &[
            "plant", "simulate", "--input", &u, "--seed", seed, "-o", &out,
        ],
    );
    out
}

#[test]
fn hybrid_trains_saves_and_runs_like_any_model() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let train = twin_record(d, "train", "5");
    let test = twin_record(d, "test", "6");
    let printed = ok(
        d,
        &[
            "train",
            "--structure",
            "hybrid",
            "--data",
            &train,
            "--outputs",
            "y",
            "--hidden",
            "4",
            "--epochs",
            "20",
            "--validation",
            &test,
            "-o",
            "h.json",
            "--quiet",
        ],
    );
    assert!(
        printed.contains("hybrid,") && printed.contains("physical parameters"),
        "{printed}"
    );
    let file = ModelFile::load(&d.join("h.json")).unwrap();
    let Model::Hybrid(h) = &file.model else {
        panic!("a hybrid model was saved")
    };
    assert_eq!(h.params().len(), 3 + (2 + 1) * 4 + 5);
    let t = file.provenance.as_ref().expect("the training is recorded");
    assert!(t.trials[0].val_mse.is_some());
    // Saved and loaded, it predicts as the physics model's rival: far better than rest.
    let eval = ok(
        d,
        &[
            "eval",
            "--model",
            "h.json",
            "--data",
            &test,
            "--outputs",
            "y",
            "--json",
        ],
    );
    let v: serde_json::Value = serde_json::from_str(&eval).unwrap();
    assert!(v["r2"].as_f64().unwrap() > 0.9, "{eval}");
    assert_eq!(v["mode"].as_str(), Some("free-run"));
    ok(
        d,
        &[
            "validate",
            "--model",
            "h.json",
            "--data",
            &test,
            "--outputs",
            "y",
        ],
    );
    ok(
        d,
        &["plot", "training", "--model", "h.json", "-o", "curve.png"],
    );
    ok(
        d,
        &[
            "plot",
            "overlay",
            "--data",
            &test,
            "--outputs",
            "y",
            "--model",
            "h.json",
            "-o",
            "o.svg",
        ],
    );
    // Refused, the flag or the reason named.
    let refusals: [(&[&str], &[&str]); 4] = [
        (&["--free", "ks"], &["spring", "rest angle"]),
        (&["--features", "torque"], &["features", "torque"]),
        (&["--algorithm", "gdm"], &["--algorithm", "lm"]),
        (&["--horizons", "0"], &["--horizons", "0 samples"]),
    ];
    for (flags, needles) in refusals {
        let mut args = vec![
            "train",
            "--structure",
            "hybrid",
            "--data",
            &train,
            "--outputs",
            "y",
            "-o",
            "x.json",
        ];
        args.extend_from_slice(flags);
        fails(d, &args, needles);
    }
}

#[test]
fn neural_ss_trains_and_predicts_at_every_horizon() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let train = twin_record(d, "train", "7");
    ok(
        d,
        &[
            "train",
            "--structure",
            "neural-ss",
            "--data",
            &train,
            "--outputs",
            "y",
            "--states",
            "2",
            "--hidden",
            "3",
            "--horizons",
            "200",
            "--epochs",
            "10",
            "--rest-start",
            "-o",
            "n.json",
            "--quiet",
        ],
    );
    let file = ModelFile::load(&d.join("n.json")).unwrap();
    assert!(matches!(file.model, Model::NeuralSs(_)));
    for mode in ["one-step", "k-step:10", "free-run"] {
        let eval = ok(
            d,
            &[
                "eval",
                "--model",
                "n.json",
                "--data",
                &train,
                "--outputs",
                "y",
                "--mode",
                mode,
                "--json",
            ],
        );
        let v: serde_json::Value = serde_json::from_str(&eval).unwrap();
        assert!(v["r2"].as_f64().unwrap().is_finite(), "{mode}: {eval}");
    }
    fails(
        d,
        &[
            "train",
            "--structure",
            "neural-ss",
            "--data",
            &train,
            "--outputs",
            "y",
            "--states",
            "3",
            "--encoder-lags",
            "2",
            "-o",
            "x.json",
        ],
        &["encoder-lags"],
    );
}
