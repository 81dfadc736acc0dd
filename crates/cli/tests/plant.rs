//! `gimbal-sysid plant simulate | show` and `datasets`.

mod common;

use common::*;
use sysid_io::{read_dataset, ReadOptions};
use tempfile::TempDir;

/// Writes `t,u` at `fs` Hz: a 0.5 V step after 10 samples.
fn input(dir: &std::path::Path, name: &str, n: usize, fs: f64) -> String {
    let mut text = String::from("t,u\n");
    for i in 0..n {
        let u = if i >= 10 { 0.5 } else { 0.0 };
        text.push_str(&format!("{},{u}\n", i as f64 / fs));
    }
    write(dir, name, &text);
    name.to_string()
}

#[test]
fn simulate_writes_the_five_columns_and_reads_back_as_u_and_y() {
    let d = TempDir::new().unwrap();
    let u = input(d.path(), "u.csv", 500, 2500.0);
    let out = ok(
        d.path(),
        &["plant", "simulate", "--input", &u, "-o", "y.csv"],
    );
    assert!(out.contains("500 samples at 2500 Hz"), "{out}");
    let text = std::fs::read_to_string(d.path().join("y.csv")).unwrap();
    assert_eq!(text.lines().next(), Some("t,u,y,y_true,angle"));
    assert_eq!(text.lines().count(), 501);
    let ds = read_dataset(&d.path().join("y.csv"), &ReadOptions::default())
        .unwrap()
        .dataset;
    assert_eq!(ds.fs(), 2500.0);
    assert_eq!(ds.inputs()[0].name, "u");
    assert_eq!(ds.outputs().len(), 1);
    assert_eq!(ds.outputs()[0].name, "y");
    // The linear plant is noise-free: y equals y_true.
    ok(
        d.path(),
        &[
            "plant", "simulate", "--input", &u, "--plant", "linear", "-o", "l.csv",
        ],
    );
    let text = std::fs::read_to_string(d.path().join("l.csv")).unwrap();
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f[2], f[3], "{line}");
    }
}

#[test]
fn the_wrong_sample_rate_is_refused() {
    let d = TempDir::new().unwrap();
    let u = input(d.path(), "u.csv", 100, 1000.0);
    fails(
        d.path(),
        &["plant", "simulate", "--input", &u, "-o", "y.csv"],
        &[
            "1000 Hz",
            "2500 Hz",
            "the plant simulates at 2500 Hz",
            "give --fs",
        ],
    );
    assert!(!d.path().join("y.csv").exists());
    // Saying the rate on purpose runs it.
    ok(
        d.path(),
        &[
            "plant", "simulate", "--input", &u, "--fs", "1000", "-o", "y.csv",
        ],
    );
}

#[test]
fn bad_plant_files_are_refused_naming_the_key() {
    let d = TempDir::new().unwrap();
    let u = input(d.path(), "u.csv", 100, 2500.0);
    write(
        d.path(),
        "neg.toml",
        "[gimbal]\ninertia = \"-2 in*lb*s^2\"\n",
    );
    write(d.path(), "key.toml", "[gimbal]\nspring_rate = 1.0\n");
    write(d.path(), "unit.toml", "[gimbal]\ninductance = \"4 mHz\"\n");
    for (file, needle) in [
        ("neg.toml", "gimbal.inertia"),
        ("key.toml", "gimbal.spring_rate"),
        ("unit.toml", "gimbal.inductance"),
    ] {
        fails(
            d.path(),
            &[
                "plant", "simulate", "--input", &u, "--plant", file, "-o", "y.csv",
            ],
            &[file, needle],
        );
        fails(d.path(), &["plant", "show", "--plant", file], &[needle]);
    }
    fails(
        d.path(),
        &["plant", "show", "--plant", "missing.toml"],
        &["missing.toml"],
    );
}

#[test]
fn show_prints_si_thesis_units_and_the_derived_figures() {
    let d = TempDir::new().unwrap();
    let out = ok(d.path(), &["plant", "show"]);
    for needle in [
        "gimbal.inertia",
        "1.612500 in*lb*s^2",
        "203.000000 in*lb/rad",
        "period 0.5600 s",
        "damping ratio",
        "static gain",
        "128 per sample",
    ] {
        assert!(out.contains(needle), "no `{needle}` in\n{out}");
    }
    // The printed plant file reads back as the same plant.
    let toml = ok(d.path(), &["plant", "show", "--plant", "linear", "--toml"]);
    write(d.path(), "lin.toml", &toml);
    let a = ok(d.path(), &["plant", "show", "--plant", "lin.toml"]);
    let b = ok(d.path(), &["plant", "show", "--plant", "linear"]);
    assert_eq!(
        a.lines().skip(1).collect::<Vec<_>>(),
        b.lines().skip(1).collect::<Vec<_>>()
    );
}

#[test]
fn datasets_writes_the_seven_thesis_sets() {
    let d = TempDir::new().unwrap();
    std::fs::create_dir(d.path().join("data")).unwrap();
    ok(d.path(), &["datasets", "--out", "data", "--seed", "5"]);
    let expected = [
        ("sine5", 3500),
        ("sine35", 30000),
        ("multifreq", 2500),
        ("sines_multi", 30000),
        ("chirp", 2500),
        ("random", 20000),
        ("step", 30000),
    ];
    for (name, n) in expected {
        let path = d.path().join("data").join(format!("{name}.csv"));
        let ds = read_dataset(&path, &ReadOptions::default())
            .unwrap()
            .dataset;
        assert_eq!(ds.len(), n, "{name}");
        assert_eq!(ds.fs(), 2500.0, "{name}");
    }
    // A missing folder is created; a file in the folder's place is refused.
    ok(d.path(), &["datasets", "--out", "new/sets"]);
    assert!(d.path().join("new/sets/step.csv").is_file());
    std::fs::write(d.path().join("taken"), "x").unwrap();
    fails(d.path(), &["datasets", "--out", "taken"], &["taken"]);
}

/// `plant simulate --change`: the run is the unchanged one up to the change, another after.
#[test]
fn a_change_during_the_run_takes_effect_from_its_time() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    ok(
        dir,
        &[
            "signal",
            "random-steps",
            "--amplitude",
            "0.05",
            "--duration",
            "2",
            "-o",
            "u.csv",
        ],
    );
    ok(
        dir,
        &["plant", "simulate", "--input", "u.csv", "-o", "plain.csv"],
    );
    let said = ok(
        dir,
        &[
            "plant",
            "simulate",
            "--input",
            "u.csv",
            "--change",
            "gimbal.inertia=+30%@1",
            "-o",
            "heavy.csv",
        ],
    );
    assert!(
        said.contains("from t = 1 s: gimbal.inertia = +30 % of the value before"),
        "{said}"
    );
    let (plain, heavy) = (
        csv_column(&dir.join("plain.csv"), "angle"),
        csv_column(&dir.join("heavy.csv"), "angle"),
    );
    assert_eq!(plain[..=2500], heavy[..=2500]);
    assert_ne!(plain[2600], heavy[2600]);
}

/// `plant simulate --base-motion`: the built-in helicopter spectrum or a file; the output
/// gains base_rate and inertial_rate, and a base of the wrong length is refused.
#[test]
fn a_moving_base_adds_its_rate_and_the_inertial_rate() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let u = input(dir, "u.csv", 5000, 2500.0);
    ok(
        dir,
        &[
            "plant",
            "simulate",
            "--input",
            &u,
            "--base-motion",
            "helicopter",
            "-o",
            "heli.csv",
        ],
    );
    let base = csv_column(&dir.join("heli.csv"), "base_rate");
    let inertial = csv_column(&dir.join("heli.csv"), "inertial_rate");
    assert_eq!((base.len(), inertial.len()), (5000, 5000));
    let rms = (base
        .iter()
        .map(|v| v.parse::<f64>().unwrap().powi(2))
        .sum::<f64>()
        / 5000.0)
        .sqrt();
    assert!(rms > 5e-3 && rms < 3e-2, "helicopter base rate RMS {rms}");
    write_rows(dir, "short.csv", "t,base_rate", 100, |i| {
        format!("{},0.01", i as f64 / 2500.0)
    });
    fails(
        dir,
        &[
            "plant",
            "simulate",
            "--input",
            &u,
            "--base-motion",
            "short.csv",
            "-o",
            "out.csv",
        ],
        &["short.csv", "100", "5000"],
    );
}
