//! `physics fit` end to end: fit, save, evaluate like any model.

use std::process::Command;
use sysid_core::gimbal::linear::{rest_state, Discrete};
use sysid_core::gimbal::GimbalParams;
use sysid_core::rng::{gaussian, seeded};
use sysid_core::signal::{RandomSteps, SignalSpec};
use sysid_io::ModelFile;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gimbal-sysid"))
}

#[test]
fn fit_writes_a_physics_model_that_eval_accepts() {
    let dir = tempfile::tempdir().unwrap();
    let truth = GimbalParams {
        damping: 0.0128,
        ..GimbalParams::thesis_computed()
    };
    let fs = 2500.0;
    let u = SignalSpec::RandomSteps(RandomSteps {
        min: -0.4,
        max: 0.4,
        min_hold: 0.05,
        max_hold: 0.6,
        hold_spacing: Default::default(),
        duration: 6.0,
    })
    .generate(fs, 3)
    .unwrap();
    let mut rng = seeded(4);
    let y: Vec<f64> = Discrete::new(&truth, fs)
        .simulate(rest_state(&truth), &u)
        .iter()
        .map(|x| x[3] + 1e-3 * gaussian(&mut rng))
        .collect();
    let t: Vec<f64> = (0..u.len()).map(|n| n as f64 / fs).collect();
    let data = dir.path().join("d.csv");
    sysid_io::write_table(&data, &[("t", &t), ("u", &u), ("y", &y)]).unwrap();
    let model = dir.path().join("physics.json");
    let out = bin()
        .args(["physics", "fit", "--data"])
        .arg(&data)
        .args(["--start", "hand-tuned", "--spring"])
        .arg(truth.spring.to_string())
        .arg("-o")
        .arg(&model)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.contains("fitted") && text.contains("free-run"),
        "{text}"
    );
    let file = ModelFile::load(&model).unwrap();
    let fit = file.provenance.as_ref().unwrap();
    assert_eq!(fit.data[0].samples, u.len());
    let sysid_core::Model::Physics(m) = &file.model else {
        panic!("a physics model was written")
    };
    assert!((m.params().inertia / truth.inertia - 1.0).abs() < 0.01);
    let eval = bin()
        .args(["eval", "--json", "--model"])
        .arg(&model)
        .arg("--data")
        .arg(&data)
        .output()
        .unwrap();
    assert!(eval.status.success());
    let json: serde_json::Value = serde_json::from_slice(&eval.stdout).unwrap();
    assert_eq!(json["mode"], "free-run");
    assert!(json["r2"].as_f64().unwrap() > 0.99, "{json}");
    // An unknown parameter is refused, naming the flag.
    let bad = bin()
        .args(["physics", "fit", "--data"])
        .arg(&data)
        .args(["--free", "mass", "-o"])
        .arg(dir.path().join("x.json"))
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("free"));
}
