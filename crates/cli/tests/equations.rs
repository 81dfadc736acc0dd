//! Models from equations end to end: the templates, `physics fit --equations` recovering
//! known parameters, a hybrid of equations and a network, `eval`, and clear refusals.

mod common;

use common::{fails, ok, write};
use sysid_core::equations::EquationModel;
use sysid_core::signal::{RandomSteps, SignalSpec};
use sysid_core::Dataset;
use sysid_io::{template, ModelFile, TEMPLATES};

const FS: f64 = 610.35;

/// A Duffing oscillator's response to random steps, from parameters off the template's.
fn duffing_record(dir: &std::path::Path) -> (std::path::PathBuf, Vec<(String, f64)>) {
    let mut truth = template("duffing").unwrap();
    for (p, f) in truth.parameters.iter_mut().zip([1.2, 0.9, 1.5, 1.1]) {
        p.value *= f;
    }
    let u = SignalSpec::RandomSteps(RandomSteps {
        min: -0.05,
        max: 0.05,
        min_hold: 0.02,
        max_hold: 0.2,
        duration: 8.0,
        ..RandomSteps::default()
    })
    .generate(FS, 5)
    .unwrap();
    let blank = Dataset::siso("blank", FS, u.clone(), vec![0.0; u.len()]).unwrap();
    let model = EquationModel::physics_only(truth.clone()).unwrap();
    let y = model.predict(&blank, 0).unwrap().outputs.remove(0);
    let path = dir.join("duffing.csv");
    sysid_io::write_table(&path, &[("u", &u), ("y", &y)]).unwrap();
    let values = truth
        .parameters
        .iter()
        .map(|p| (p.name.clone(), p.value))
        .collect();
    (path, values)
}

fn rmse(dir: &std::path::Path, model: &str, data: &str) -> f64 {
    let out = ok(
        dir,
        &[
            "eval", "--model", model, "--data", data, "--fs", "610.35", "--json",
        ],
    );
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    v["rmse"].as_f64().unwrap()
}

#[test]
fn templates_are_listed_and_written() {
    let dir = tempfile::tempdir().unwrap();
    let list = ok(dir.path(), &["physics", "template"]);
    for (name, _, _) in TEMPLATES {
        assert!(list.contains(name), "{list}");
    }
    ok(
        dir.path(),
        &["physics", "template", "dc-motor", "-o", "m.toml"],
    );
    let written = std::fs::read_to_string(dir.path().join("m.toml")).unwrap();
    assert_eq!(
        written,
        TEMPLATES.iter().find(|t| t.0 == "dc-motor").unwrap().2
    );
    let printed = ok(dir.path(), &["physics", "template", "gimbal"]);
    assert!(
        printed.contains("format = \"gimbal-sysid-equations\""),
        "{printed}"
    );
    fails(
        dir.path(),
        &["physics", "template", "tank"],
        &["no such template", "cascaded-tanks"],
    );
}

#[test]
fn physics_fit_recovers_the_parameters_of_equations() {
    let dir = tempfile::tempdir().unwrap();
    let (data, truth) = duffing_record(dir.path());
    let data = data.to_str().unwrap();
    let out = ok(
        dir.path(),
        &[
            "physics",
            "fit",
            "--equations",
            "template:duffing",
            "--data",
            data,
            "--fs",
            "610.35",
            "--epochs",
            "100",
            "-o",
            "fit.json",
        ],
    );
    assert!(out.contains("fitted parameters"), "{out}");
    let file = ModelFile::load(&dir.path().join("fit.json")).unwrap();
    let sysid_core::Model::Equations(m) = &file.model else {
        panic!("not a model from equations");
    };
    for (p, (name, value)) in m.equations().parameters.iter().zip(&truth) {
        assert_eq!(&p.name, name);
        assert!(
            (p.value - value).abs() < 1e-6 * value.abs(),
            "{name}: {} vs {value}",
            p.value
        );
    }
    assert!(rmse(dir.path(), "fit.json", data) < 1e-8);
    // --free replaces the file's marks: with g held at the template's value, the fit is off.
    ok(
        dir.path(),
        &[
            "physics",
            "fit",
            "--equations",
            "template:duffing",
            "--free",
            "d,k,k3",
            "--data",
            data,
            "--fs",
            "610.35",
            "-o",
            "held.json",
        ],
    );
    assert!(rmse(dir.path(), "held.json", data) > 1e-4);
    fails(
        dir.path(),
        &[
            "physics",
            "fit",
            "--equations",
            "template:duffing",
            "--free",
            "mass",
            "--data",
            data,
            "--fs",
            "610.35",
            "-o",
            "x.json",
        ],
        &["--free mass", "no such parameter", "k3"],
    );
}

#[test]
fn a_hybrid_of_equations_and_a_network_trains_and_evaluates() {
    let dir = tempfile::tempdir().unwrap();
    let (data, _) = duffing_record(dir.path());
    let data = data.to_str().unwrap();
    let out = ok(
        dir.path(),
        &[
            "train",
            "--structure",
            "hybrid",
            "--equations",
            "template:duffing",
            "--hidden",
            "3",
            "--epochs",
            "5",
            "--data",
            data,
            "--fs",
            "610.35",
            "--quiet",
            "-o",
            "h.json",
        ],
    );
    assert!(out.contains("whole records"), "{out}");
    let file = ModelFile::load(&dir.path().join("h.json")).unwrap();
    let sysid_core::Model::Equations(m) = &file.model else {
        panic!("not a model from equations");
    };
    assert!(m.spec().network.is_some());
    assert!(rmse(dir.path(), "h.json", data).is_finite());
    // The C export takes it (tested bit for bit in sysid-io's C export tests), in f64.
    ok(dir.path(), &["export", "--model", "h.json", "--out", "c"]);
    let source = std::fs::read_to_string(dir.path().join("c/h.c")).unwrap();
    assert!(source.contains("static void rates("), "{source}");
    fails(
        dir.path(),
        &[
            "export",
            "--model",
            "h.json",
            "--out",
            "c32",
            "--precision",
            "f32",
        ],
        &["f64 only"],
    );
}

#[test]
fn bad_equations_files_are_refused_naming_the_file_and_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let (data, _) = duffing_record(dir.path());
    let data = data.to_str().unwrap();
    let text = TEMPLATES.iter().find(|t| t.0 == "duffing").unwrap().2;
    write(dir.path(), "bad.toml", &text.replace("- k*x -", "- kx -"));
    fails(
        dir.path(),
        &[
            "physics",
            "fit",
            "--equations",
            "bad.toml",
            "--data",
            data,
            "--fs",
            "610.35",
            "-o",
            "b.json",
        ],
        &["bad.toml", "state.v.derivative", "`kx` is not declared"],
    );
    write(
        dir.path(),
        "two.toml",
        &text.replace("[[output]]", "[[input]]\nname = \"u2\"\n[[output]]"),
    );
    fails(
        dir.path(),
        &[
            "physics",
            "fit",
            "--equations",
            "two.toml",
            "--data",
            data,
            "--fs",
            "610.35",
            "-o",
            "b.json",
        ],
        &["1 input(s)", "have 2"],
    );
    fails(
        dir.path(),
        &[
            "physics",
            "fit",
            "--equations",
            "missing.toml",
            "--data",
            data,
            "--fs",
            "610.35",
            "-o",
            "b.json",
        ],
        &["missing.toml"],
    );
}
