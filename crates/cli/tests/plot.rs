//! `plot` and `eval --plot` end to end: every figure kind to PNG and SVG on the twin's data.

mod common;

use common::*;
use std::path::Path;
use tempfile::TempDir;

/// Twin data (`data/*.csv`), a tiny NARX-SP (`narx.json`) and a physics fit (`phys.json`),
/// on the 2500-sample chirp set.
fn setup() -> TempDir {
    let d = TempDir::new().unwrap();
    ok(d.path(), &["datasets", "--out", "data"]);
    let chirp = "data/chirp.csv";
    let tiny = ["--epochs", "5", "--hidden", "2", "--quiet"];
    let mut train = vec!["train", "--data", chirp, "--structure", "narx-sp"];
    train.extend(tiny);
    train.extend(["-o", "narx.json"]);
    ok(d.path(), &train);
    ok(
        d.path(),
        &[
            "physics",
            "fit",
            "--data",
            chirp,
            "--epochs",
            "2",
            "-o",
            "phys.json",
        ],
    );
    d
}

/// The file is a real figure: large enough to hold drawn lines, a PNG with its signature.
fn check_figure(path: &Path) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        bytes.len() > 5_000,
        "{}: {} bytes",
        path.display(),
        bytes.len()
    );
    match path.extension().and_then(|e| e.to_str()) {
        Some("png") => assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display()),
        _ => assert!(
            String::from_utf8_lossy(&bytes).contains("<svg"),
            "{}",
            path.display()
        ),
    }
}

#[test]
fn every_kind_draws_png_and_svg() {
    let d = setup();
    let data = ["--data", "data/chirp.csv"];
    let kinds: Vec<(&str, Vec<&str>)> = vec![
        ("time", vec!["--zoom", "0.2:0.4"]),
        ("target-vs-input", vec![]),
        ("spectrum", vec![]),
        (
            "overlay",
            vec!["--model", "narx.json", "--model", "phys.json"],
        ),
        (
            "overlay",
            vec!["--model", "narx.json", "--mode", "k-step:5", "--rest-start"],
        ),
        ("bode", vec!["--model", "narx.json", "--model", "phys.json"]),
        ("bode", vec!["--model", "phys.json", "--max-freq", "250"]),
        ("residuals", vec!["--model", "narx.json", "--lags", "10"]),
    ];
    for (i, (kind, extra)) in kinds.iter().enumerate() {
        for ext in ["png", "svg"] {
            let out = format!("{kind}{i}.{ext}");
            let mut args = vec!["plot", kind];
            args.extend(data);
            args.extend(extra);
            args.extend(["-o", &out]);
            ok(d.path(), &args);
            check_figure(&d.path().join(&out));
        }
    }
    for (model, out) in [("narx.json", "train.png"), ("phys.json", "fit.svg")] {
        ok(d.path(), &["plot", "training", "--model", model, "-o", out]);
        check_figure(&d.path().join(out));
    }
    // A Bode diagram of the data alone, and eval's overlay.
    ok(
        d.path(),
        &["plot", "bode", "--data", "data/chirp.csv", "-o", "b.svg"],
    );
    check_figure(&d.path().join("b.svg"));
    ok(
        d.path(),
        &[
            "eval",
            "--model",
            "narx.json",
            "--data",
            "data/chirp.csv",
            "--plot",
            "e.png",
        ],
    );
    check_figure(&d.path().join("e.png"));
}

#[test]
fn a_long_overlay_stays_small_as_svg() {
    let d = setup();
    // 30,000 samples, three lines and a zoom panel.
    ok(
        d.path(),
        &[
            "plot",
            "overlay",
            "--data",
            "data/step.csv",
            "--model",
            "narx.json",
            "--model",
            "phys.json",
            "--zoom",
            "1:2",
            "-o",
            "long.svg",
        ],
    );
    let size = std::fs::metadata(d.path().join("long.svg")).unwrap().len();
    assert!(size < 1_500_000, "{size} bytes");
}

#[test]
fn bad_input_fails_naming_the_file() {
    let d = setup();
    write(d.path(), "bad.json", "{ not a model");
    let data = "data/chirp.csv";
    fails(
        d.path(),
        &[
            "plot", "overlay", "--data", data, "--model", "bad.json", "-o", "x.png",
        ],
        &["bad.json"],
    );
    fails(
        d.path(),
        &["plot", "training", "--model", "bad.json", "-o", "x.png"],
        &["bad.json"],
    );
    fails(
        d.path(),
        &[
            "plot",
            "bode",
            "--data",
            data,
            "--max-freq",
            "-5",
            "-o",
            "x.png",
        ],
        &["--max-freq", "positive, finite number of Hz"],
    );
    fails(
        d.path(),
        &["plot", "time", "--data", "missing.csv", "-o", "x.png"],
        &["missing.csv"],
    );
    fails(
        d.path(),
        &["plot", "spectrum", "--data", data, "-o", "x.pdf"],
        &["x.pdf", ".png or .svg"],
    );
    fails(
        d.path(),
        &[
            "plot", "time", "--data", data, "--zoom", "3:1", "-o", "x.png",
        ],
        &["--zoom"],
    );
    fails(
        d.path(),
        &["plot", "time", "--data", data, "-o", "nowhere/x.png"],
        &["nowhere"],
    );
    assert!(!d.path().join("x.png").exists());
}
