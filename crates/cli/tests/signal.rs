//! `gimbal-sysid signal`: CSV and .xlsx with columns t and u, the right number of samples.

mod common;

use common::*;
use std::path::Path;
use sysid_io::{read_dataset, ColumnSel, ReadOptions};
use tempfile::TempDir;

/// The rows of a written CSV after checking its header is `t,u`.
fn read_csv(path: &Path) -> Vec<(f64, f64)> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t,u"));
    lines
        .map(|l| {
            let (t, u) = l.split_once(',').unwrap();
            (t.parse().unwrap(), u.parse().unwrap())
        })
        .collect()
}

/// Reads t and u of a written table back through the data reader, which takes `t` as the
/// time column (so the rate is checked) and here u as input, t as output.
fn read_back(path: &Path) -> (f64, Vec<f64>, Vec<f64>) {
    let opts = ReadOptions {
        inputs: vec![ColumnSel::Name("u".into())],
        outputs: vec![ColumnSel::Number(1)],
        ..ReadOptions::default()
    };
    let ds = read_dataset(path, &opts).unwrap().dataset;
    (
        ds.fs(),
        ds.outputs()[0].data.clone(),
        ds.inputs()[0].data.clone(),
    )
}

#[test]
fn kinds_write_the_right_number_of_samples() {
    let d = TempDir::new().unwrap();
    let cases: &[(&str, &[&str], usize)] = &[
        ("multisine", &["--duration", "0.5"], 500),
        ("chirp", &["--duration", "0.5"], 500),
        ("random-hold", &["--duration", "0.5", "--hold", "0.01"], 500),
        ("random-steps", &["--duration", "0.25"], 250),
        ("step", &["--duration", "0.3", "--step-time", "0.1"], 300),
        (
            "sines",
            &["--freqs", "5,10", "--samples-per-sine", "50"],
            100,
        ),
        ("sines", &["--freqs", "5,10,20", "--duration", "0.1"], 300),
        (
            "prbs",
            &["--order", "5", "--clock-samples", "3", "--periods", "2"],
            186,
        ),
        (
            "random-segments",
            &["--segments", "0.1:-0.5:0.5,0.2:-1:1"],
            300,
        ),
    ];
    for (kind, flags, n) in cases {
        let mut args = vec!["signal", kind, "--fs", "1000", "-o", "u.csv"];
        args.extend_from_slice(flags);
        let out = ok(d.path(), &args);
        assert!(
            out.contains(&format!("{n} samples at 1000 Hz")),
            "{kind}: {out}"
        );
        let rows = read_csv(&d.path().join("u.csv"));
        assert_eq!(rows.len(), *n, "{kind} {flags:?}");
        for (i, (t, u)) in rows.iter().enumerate() {
            assert_eq!(*t, i as f64 / 1000.0, "{kind}: t at row {i}");
            assert!(u.is_finite());
        }
    }
}

#[test]
fn amplitudes_are_respected() {
    let d = TempDir::new().unwrap();
    for (kind, flags, lo, hi) in [
        ("random-steps", &["--amplitude", "0.3"][..], -0.3, 0.3),
        ("random-hold", &["--min", "-1", "--max", "2"][..], -1.0, 2.0),
        ("prbs", &["--low", "-0.5", "--high", "0.5"][..], -0.5, 0.5),
        ("chirp", &["--amplitude", "0.2"][..], -0.2, 0.2),
        ("multisine", &["--peak", "0.7"][..], -0.7, 0.7),
    ] {
        let mut args = vec!["signal", kind, "--fs", "1000", "-o", "u.csv"];
        args.extend_from_slice(flags);
        ok(d.path(), &args);
        let rows = read_csv(&d.path().join("u.csv"));
        let (min, max) = rows.iter().fold((f64::MAX, f64::MIN), |(a, b), (_, u)| {
            (a.min(*u), b.max(*u))
        });
        assert!(
            min >= lo - 1e-12 && max <= hi + 1e-12,
            "{kind}: [{min}, {max}]"
        );
        assert!(max > min, "{kind} is constant");
    }
}

#[test]
fn xlsx_holds_the_same_signal_as_csv() {
    let d = TempDir::new().unwrap();
    for kind in ["chirp", "random-steps", "prbs"] {
        let common = [
            "signal",
            kind,
            "--fs",
            "500",
            "--duration",
            "0.4",
            "--seed",
            "9",
        ];
        ok(d.path(), &[&common[..], &["-o", "u.csv"]].concat());
        let out = ok(d.path(), &[&common[..], &["-o", "u.xlsx"]].concat());
        assert!(out.contains("written to u.xlsx"), "{out}");
        let bytes = std::fs::read(d.path().join("u.xlsx")).unwrap();
        assert_eq!(&bytes[..2], b"PK", "an .xlsx is a zip file");
        let (fs_csv, t_csv, u_csv) = read_back(&d.path().join("u.csv"));
        let (fs_xlsx, t_xlsx, u_xlsx) = read_back(&d.path().join("u.xlsx"));
        assert_eq!((fs_csv, fs_xlsx), (500.0, 500.0), "{kind}");
        assert_eq!(u_csv.len(), 200, "{kind}");
        assert_eq!(t_csv, t_xlsx, "{kind}");
        assert_eq!(u_csv, u_xlsx, "{kind}");
    }
}

#[test]
fn seed_decides_the_random_kinds() {
    let d = TempDir::new().unwrap();
    let gen = |seed: &str, out: &str| {
        ok(
            d.path(),
            &[
                "signal",
                "random-steps",
                "--fs",
                "1000",
                "--seed",
                seed,
                "-o",
                out,
            ],
        );
        std::fs::read(d.path().join(out)).unwrap()
    };
    assert_eq!(gen("4", "a.csv"), gen("4", "b.csv"));
    assert_ne!(gen("4", "a.csv"), gen("5", "c.csv"));
}

#[test]
fn a_signal_feeds_train() {
    // signal -> a simulated response -> train: the columns it writes are read by default.
    let d = TempDir::new().unwrap();
    ok(
        d.path(),
        &[
            "signal",
            "random-steps",
            "--fs",
            "1000",
            "--duration",
            "0.3",
            "-o",
            "u.csv",
        ],
    );
    let rows = read_csv(&d.path().join("u.csv"));
    let u: Vec<f64> = rows.iter().map(|r| r.1).collect();
    let y = respond(&u);
    let mut text = String::from("t,u,y\n");
    for ((t, u), y) in rows.iter().zip(&y) {
        text.push_str(&format!("{t},{u},{y}\n"));
    }
    write(d.path(), "run.csv", &text);
    quick_model(d.path(), "run.csv", "m.json", &[]);
}

/// `signal design` on a rate model: the model's integrated free-run rate stays inside the
/// envelope, and the guard of `acquire`, which predicts the same way, would let it through.
#[test]
fn design_on_a_model_keeps_its_predicted_angle_inside() {
    let d = TempDir::new().unwrap();
    let dir = d.path();
    ok(dir, &["datasets", "--out", "sets"]);
    quick_model(dir, "sets/random.csv", "m.json", &["--seed", "3"]);
    let said = ok(
        dir,
        &[
            "signal",
            "design",
            "--model",
            "m.json",
            "--max-angle",
            "0.04",
            "--band",
            "0.5:40",
            "--duration",
            "4",
            "--json",
            "-o",
            "u.csv",
        ],
    );
    let v: serde_json::Value = serde_json::from_str(&said).unwrap();
    let peak = v["design"]["peak_angle"].as_f64().unwrap();
    assert!(peak <= 0.04, "{v}");
    assert_eq!(v["fs"], 2500.0, "the model's training rate");
    assert_eq!(read_csv(&dir.join("u.csv")).len(), 10_000);
    // Human-readable output names the bound and the band power.
    let text = ok(
        dir,
        &[
            "signal",
            "design",
            "--max-angle",
            "50%",
            "--band",
            "0.5:40",
            "--duration",
            "4",
            "--shape",
            "holds",
            "-o",
            "h.csv",
        ],
    );
    assert!(
        text.contains("50 % of the stop angle") && text.contains("band power"),
        "{text}"
    );
}
