//! Model files of format version 1, written by the code before the one training contract
//! (`tests/data/v1/`), still load: each predicts what it predicted when it was written (to
//! rounding), its one training record becomes the provenance, and `plot training` draws it.

mod common;

use common::ok;
use std::path::Path;
use sysid_core::train::Settings;
use sysid_io::ModelFile;

/// Each fixture, the family its provenance must name, and the free-run MSE (rad/s)^2 that
/// `eval --mode free-run --json` gave on the fixtures' data when the file was written.
const FIXTURES: [(&str, &str, f64); 6] = [
    ("narx-sp", "narx", 0.04035385187225112),
    ("narx-free-run", "narx", 0.018553649050673436),
    ("narx-sp-bayes-val", "narx", 0.03618742102424141),
    ("physics-fit", "grey-box", 1.0089436959693896e-06),
    ("hybrid", "hybrid", 1.0000705656598696e-06),
    ("neural-ss", "neural-ss", 0.02395555260579762),
];

fn family(s: &Settings) -> &'static str {
    match s {
        Settings::Narx(_) => "narx",
        Settings::GreyBox { .. } => "grey-box",
        Settings::Hybrid { .. } => "hybrid",
        Settings::NeuralSs(_) => "neural-ss",
        Settings::Equations { .. } => "equations",
    }
}

#[test]
fn version_1_files_load_predict_as_written_and_keep_their_training() {
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/v1");
    let d = tempfile::tempdir().unwrap();
    // The data the fixtures were trained and scored on, made again from their seeds.
    ok(
        d.path(),
        &[
            "signal",
            "random-steps",
            "--amplitude",
            "0.3",
            "--duration",
            "0.8",
            "--min-hold",
            "0.01",
            "--max-hold",
            "0.1",
            "--seed",
            "3",
            "-o",
            "u.csv",
        ],
    );
    ok(
        d.path(),
        &[
            "plant", "simulate", "--input", "u.csv", "--seed", "1", "-o", "d.csv",
        ],
    );
    for (name, want_family, mse) in FIXTURES {
        let path = fixtures.join(format!("{name}.json"));
        let file = ModelFile::load(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(file.format_version, 1, "{name}");
        let p = file
            .provenance
            .as_ref()
            .unwrap_or_else(|| panic!("{name}: no provenance"));
        assert_eq!(family(&p.settings), want_family, "{name}");
        assert!(!p.data.is_empty() && p.data[0].sha256.is_some(), "{name}");
        let kept = p.kept().unwrap_or_else(|| panic!("{name}: no kept trial"));
        assert!(kept.epochs() > 0 && kept.mse.is_finite(), "{name}");
        let model = path.to_str().unwrap();
        let out = ok(
            d.path(),
            &[
                "eval", "--model", model, "--data", "d.csv", "--mode", "free-run", "--json",
            ],
        );
        let m: serde_json::Value = serde_json::from_str(&out).unwrap();
        // Equal to rounding: since issue 17 the gimbal's discretisation multiplies its
        // matrices in plain loops (so that the EKF's C export computes the same bits on
        // the device), which moved the physics and hybrid fixtures' MSE by about 1e-13.
        let now = m["mse"].as_f64().unwrap();
        assert!(
            (now - mse).abs() <= 1e-12 * mse,
            "{name}: {now:e}, written {mse:e}: {m}"
        );
        let png = format!("{name}.png");
        ok(
            d.path(),
            &["plot", "training", "--model", model, "-o", &png],
        );
        assert!(d.path().join(&png).is_file(), "{name}");
    }
}
