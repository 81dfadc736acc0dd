//! `physics identify` end to end: closed-form step responses and torque-angle tests written
//! to CSV, the identified parameters read back from the table and the JSON.

mod common;

use common::*;
use std::path::Path;
use tempfile::TempDir;

/// 1 in-lb in N m.
const IN_LB: f64 = 0.112_985;
const J: f64 = 1.6125 * IN_LB;
const KS: f64 = 203.0 * IN_LB;
const C: f64 = 0.18747 * IN_LB;
const K: f64 = 14.29 * IN_LB;

/// Writes a 0.5 V step at 1 s (12 s at 2500 Hz) and the closed-form response of
/// `J th'' + c th' + Ks th = K u` as `t,u,y[,angle]` (y the rate).
fn write_step(dir: &Path, name: &str, with_angle: bool, seconds: f64) -> String {
    let fs = 2500.0;
    let (wn2, sigma) = (KS / J, C / (2.0 * J));
    let wd = (wn2 - sigma * sigma).sqrt();
    let gain = K * 0.5 / KS;
    let mut text = String::from(if with_angle {
        "t,u,y,angle\n"
    } else {
        "t,u,y\n"
    });
    for i in 0..(seconds * fs) as usize {
        let t = i as f64 / fs;
        let u = if t >= 1.0 { 0.5 } else { 0.0 };
        let tau = (t - 1.0).max(0.0);
        let e = (-sigma * tau).exp();
        let rate = gain * wn2 / wd * e * (wd * tau).sin();
        text.push_str(&format!("{t},{u},{rate}"));
        if with_angle {
            let angle = gain * (1.0 - e * ((wd * tau).cos() + sigma / wd * (wd * tau).sin()));
            text.push_str(&format!(",{angle}"));
        }
        text.push('\n');
    }
    write(dir, name, &text);
    name.to_string()
}

/// The thesis's Fig. 5.4 line in SI, `torque = -203.71 angle - 0.5321` in-lb.
fn write_torque_angle(dir: &Path) -> String {
    let mut text = String::from("angle,torque\n");
    for i in 0..8 {
        let a = 0.009 * i as f64;
        let wiggle = if i % 2 == 0 { 0.01 } else { -0.01 };
        text.push_str(&format!(
            "{a},{}\n",
            (-203.71 * a - 0.5321 + wiggle) * IN_LB
        ));
    }
    write(dir, "ta.csv", &text);
    "ta.csv".into()
}

fn json(dir: &Path, args: &[&str]) -> serde_json::Value {
    let mut all = vec!["physics", "identify", "--json"];
    all.extend_from_slice(args);
    serde_json::from_str(&ok(dir, &all)).expect("one JSON object")
}

fn num(v: &serde_json::Value, path: &str) -> f64 {
    path.split('.')
        .fold(v, |v, key| &v[key])
        .as_f64()
        .unwrap_or_else(|| panic!("no number at {path} in {v:#}"))
}

fn close(what: &str, got: f64, want: f64, rel: f64) {
    let err = ((got - want) / want).abs();
    assert!(
        err <= rel,
        "{what}: got {got}, want {want} ({err:.2e} > {rel})"
    );
}

#[test]
fn the_angle_column_gives_the_thesis_parameters() {
    let dir = TempDir::new().unwrap();
    let step = write_step(dir.path(), "step.csv", true, 12.0);
    let v = json(dir.path(), &["--step", &step]);
    let id = &v["identification"];
    close("Ks", num(id, "spring"), KS, 1e-12);
    close("J", num(id, "inertia"), J, 1e-2);
    close("c", num(id, "damping.coefficient"), C, 1e-2);
    close("K", num(id, "torque_constant"), K, 1e-2);
    close("step", num(id, "step.volts"), 0.5, 1e-9);
    assert_eq!(id["angle_from_rate"], false);
    assert!(v["spring_source"].as_str().unwrap().contains("thesis"));
    close("thesis J", num(&v, "thesis.inertia"), J, 1e-12);
}

#[test]
fn the_torque_angle_fit_sets_the_spring() {
    let dir = TempDir::new().unwrap();
    let step = write_step(dir.path(), "step.csv", true, 12.0);
    let ta = write_torque_angle(dir.path());
    let v = json(dir.path(), &["--step", &step, "--torque-angle", &ta]);
    close("Ks", num(&v, "spring_fit.spring"), 203.71 * IN_LB, 1e-2);
    close("bias", num(&v, "spring_fit.bias"), -0.5321 * IN_LB, 5e-2);
    assert!(num(&v, "spring_fit.r2") > 0.999);
    // J and K scale with the Ks they are computed with.
    let scale = num(&v, "spring_fit.spring") / KS;
    close("J", num(&v, "identification.inertia"), J * scale, 1e-2);
    close(
        "K",
        num(&v, "identification.torque_constant"),
        K * scale,
        1e-2,
    );
}

#[test]
fn a_rate_alone_is_integrated_and_the_table_shows_both_units() {
    let dir = TempDir::new().unwrap();
    let step = write_step(dir.path(), "rate.csv", false, 12.0);
    let r = run(dir.path(), &["physics", "identify", "--step", &step]);
    assert!(r.ok(), "{}", r.stderr);
    assert!(
        r.stderr.contains("integrating the rate `y`"),
        "{}",
        r.stderr
    );
    let line = |name: &str| {
        r.stdout
            .lines()
            .find(|l| l.starts_with(name))
            .unwrap_or_else(|| panic!("no `{name}` row in\n{}", r.stdout))
            .to_string()
    };
    // The value in thesis units is the number before the first `in-lb` unit.
    let in_thesis_units = |name: &str| {
        let row = line(name);
        let words: Vec<&str> = row[name.len()..].split_whitespace().collect();
        let unit = words.iter().position(|w| w.starts_with("in-lb")).unwrap();
        words[unit - 1].parse::<f64>().unwrap()
    };
    close("J (in-lb s^2)", in_thesis_units("J inertia"), 1.6125, 1e-2);
    close(
        "c (in-lb s/rad)",
        in_thesis_units("c damping (all peaks)"),
        0.18747,
        1e-2,
    );
    close(
        "K (in-lb/A)",
        in_thesis_units("K torque constant"),
        14.29,
        1e-2,
    );
    assert!(line("K torque constant").contains("14.29 in-lb/A"));
    let v = json(dir.path(), &["--step", &step, "--spring", &KS.to_string()]);
    assert_eq!(v["identification"]["angle_from_rate"], true);
    close("c", num(&v, "identification.damping.coefficient"), C, 1e-2);
}

#[test]
fn bad_input_fails_cleanly() {
    let dir = TempDir::new().unwrap();
    let d = dir.path();
    fails(
        d,
        &["physics", "identify", "--step", "missing.csv"],
        &["missing.csv"],
    );
    let mut flat = String::from("t,u,angle\n");
    for i in 0..5000 {
        flat.push_str(&format!(
            "{},0.5,{}\n",
            i as f64 / 2500.0,
            0.01 * (i as f64).sin()
        ));
    }
    write(d, "flat.csv", &flat);
    fails(
        d,
        &["physics", "identify", "--step", "flat.csv"],
        &["flat.csv", "no step"],
    );
    let short = write_step(d, "short.csv", true, 1.004);
    fails(
        d,
        &["physics", "identify", "--step", &short],
        &["short.csv", "samples after"],
    );
    let step = write_step(d, "step.csv", true, 12.0);
    fails(
        d,
        &["physics", "identify", "--step", &step, "--spring", "-3"],
        &["spring"],
    );
    fails(
        d,
        &["physics", "identify", "--step", &step, "--angle", "theta"],
        &["theta"],
    );
    write(d, "ta.csv", "angle,torque\n0.01,1\n0.01,2\n0.01,3\n");
    fails(
        d,
        &[
            "physics",
            "identify",
            "--step",
            &step,
            "--torque-angle",
            "ta.csv",
        ],
        &["ta.csv", "angles are all equal"],
    );
}

/// The twin's own lab tests (issue 20, item 0): the static test by `plant torque-test`, the
/// step by `datasets`, identified into a physics model file that `eval` takes.
#[test]
fn the_twins_torque_and_step_tests_identify_a_physics_model_file() {
    let dir = TempDir::new().unwrap();
    let d = dir.path();
    ok(d, &["datasets", "--out", "sets"]);
    let out = ok(d, &["plant", "torque-test", "-o", "ta.csv"]);
    assert!(out.contains("13 torques"), "{out}");
    let reaction = csv_column(&d.join("ta.csv"), "torque");
    let applied = csv_column(&d.join("ta.csv"), "applied");
    assert_eq!(reaction[1], "-0.1");
    assert_eq!(applied[1], "0.1");
    ok(
        d,
        &[
            "physics",
            "identify",
            "--step",
            "sets/step.csv",
            "--torque-angle",
            "ta.csv",
            "-o",
            "physics.json",
        ],
    );
    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("physics.json")).unwrap()).unwrap();
    let m = &file["model"];
    assert_eq!(m["family"], "physics");
    // The twin's truth: the thesis's computed values, its viscous damping the measured
    // total less the back-EMF damping of the current loop (K Ke / (R + G Kc)).
    let back_emf = K * 1.615 / (10.1 + 300.0);
    close("Ks", num(m, "spring"), KS, 0.02);
    close("J", num(m, "inertia"), J, 0.02);
    close("K", num(m, "torque_constant"), K, 0.02);
    close("bias", num(m, "bias_torque"), -0.53 * IN_LB, 0.05);
    close("c (viscous)", num(m, "damping"), C - back_emf, 0.3);
    // The core's own lab identification (what the study starts from) is this pipeline.
    let core = sysid_core::gimbal::identify::lab_physics(&Default::default(), 1).unwrap();
    for (key, want) in [
        ("spring", core.spring),
        ("inertia", core.inertia),
        ("damping", core.damping),
        ("torque_constant", core.torque_constant),
        ("bias_torque", core.bias_torque),
    ] {
        close(&format!("core's {key}"), num(m, key), want, 1e-12);
    }
    let eval = ok(
        d,
        &[
            "eval",
            "--json",
            "--model",
            "physics.json",
            "--data",
            "sets/sine5.csv",
        ],
    );
    let v: serde_json::Value = serde_json::from_str(&eval).expect("one JSON object");
    let r2 = num(&v, "r2");
    assert!(r2 > 0.999, "free-run R2 on sine5 {r2}");
}

#[test]
fn a_torque_test_refuses_weights_that_reach_the_stops_and_too_few_torques() {
    let dir = TempDir::new().unwrap();
    let d = dir.path();
    fails(
        d,
        &[
            "plant",
            "torque-test",
            "--torques",
            "0,1,2.5",
            "-o",
            "ta.csv",
        ],
        &["--torques", "2.5 N m", "stops"],
    );
    fails(
        d,
        &["plant", "torque-test", "--torques", "0,0.1", "-o", "ta.csv"],
        &["at least 3"],
    );
    fails(
        d,
        &[
            "plant",
            "torque-test",
            "--angle-noise",
            "-1",
            "-o",
            "ta.csv",
        ],
        &["--angle-noise"],
    );
    assert!(!d.join("ta.csv").exists());
}
