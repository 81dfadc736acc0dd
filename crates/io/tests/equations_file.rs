//! Equations files: the gimbal template reproduces the built-in physics and hybrid models;
//! every template loads; bad files are refused naming the file and the field.

use std::path::Path;
use sysid_core::equations::{EquationModel, NetworkPart};
use sysid_core::gimbal::{Feature, GimbalParams, Hybrid, HybridSpec, PhysicsModel};
use sysid_core::net::{Activation, Topology};
use sysid_core::rng::seeded;
use sysid_core::scaling::MinMax;
use sysid_core::signal::{RandomSteps, SignalSpec};
use sysid_core::{Dataset, Mode, Model};
use sysid_io::{parse_equations, template, TEMPLATES};

/// The template's parameter values as the built-in model's parameter set.
fn gimbal_params(model: &EquationModel) -> GimbalParams {
    let eq = model.equations();
    let v = |name: &str| eq.parameters.iter().find(|p| p.name == name).unwrap().value;
    GimbalParams {
        amp_gain: v("Ka"),
        current_scale: v("Kc"),
        inductance: v("L"),
        resistance: v("R"),
        back_emf: v("Kb"),
        torque_constant: v("K"),
        inertia: v("J"),
        spring: v("Ks"),
        bias_torque: v("bias"),
        damping: v("c"),
        gyro_wn: v("wn"),
        gyro_q: v("Q"),
    }
}

fn record() -> Dataset {
    let u = SignalSpec::RandomSteps(RandomSteps {
        min: -0.4,
        max: 0.4,
        min_hold: 0.01,
        max_hold: 0.3,
        duration: 4.0,
        ..RandomSteps::default()
    })
    .generate(2500.0, 3)
    .unwrap();
    Dataset::siso("steps", 2500.0, u.clone(), vec![0.0; u.len()]).unwrap()
}

/// The largest difference between two models' free runs, relative to the larger output.
fn difference(a: &Model, b: &Model, ds: &Dataset) -> f64 {
    let ya = a.predict(ds, Mode::FreeRun, 0).unwrap().outputs.remove(0);
    let yb = b.predict(ds, Mode::FreeRun, 0).unwrap().outputs.remove(0);
    let peak = ya.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(peak > 0.1, "{peak}");
    ya.iter()
        .zip(&yb)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
        / peak
}

#[test]
fn the_gimbal_template_reproduces_the_built_in_physics_model() {
    let eq = template("gimbal").unwrap();
    let model = EquationModel::physics_only(eq).unwrap();
    let params = gimbal_params(&model);
    // Its values are the thesis's computed set.
    let thesis = GimbalParams::thesis_computed();
    for (a, b) in [
        (params.torque_constant, thesis.torque_constant),
        (params.inertia, thesis.inertia),
        (params.spring, thesis.spring),
        (params.bias_torque, thesis.bias_torque),
        (params.damping, thesis.damping),
    ] {
        assert!((a - b).abs() <= 1e-15 * b.abs(), "{a} vs {b}");
    }
    let builtin = Model::Physics(PhysicsModel::new(params).unwrap());
    let d = difference(&Model::Equations(model), &builtin, &record());
    assert!(d < 1e-12, "{d:e}");
}

#[test]
fn the_gimbal_template_with_a_network_reproduces_the_built_in_hybrid() {
    let eq = template("gimbal").unwrap();
    let scale = eq.network.as_ref().unwrap().scale;
    let bare = EquationModel::physics_only(eq).unwrap();
    let physics = gimbal_params(&bare);
    let topology = Topology::new(2, &[4], 1, &[Activation::Tanh, Activation::Linear]).unwrap();
    // Output weights too, so that the network's torque is far from zero.
    let weights: Vec<f64> = topology
        .init_params(&mut seeded(11))
        .iter()
        .map(|w| 0.3 * w)
        .collect();
    let scaling = vec![
        MinMax {
            min: -0.02,
            max: 0.01,
        },
        MinMax {
            min: -0.5,
            max: 0.5,
        },
    ];
    let n_free = bare.n_free();
    let mut params = vec![0.0; n_free];
    params.extend(&weights);
    let from_equations = bare
        .with_network(
            Some(NetworkPart {
                topology: topology.clone(),
                feature_scaling: scaling.clone(),
                anchor: vec![physics.rest_angle(), 0.0],
            }),
            params.clone(),
        )
        .unwrap();
    let builtin = Hybrid::new(HybridSpec {
        physics,
        free: Vec::new(),
        features: vec![Feature::Angle, Feature::Rate],
        topology: Some(topology),
        feature_scaling: scaling,
        torque_scale: scale,
        params: weights,
    })
    .unwrap();
    let ds = record();
    let plain = Model::Physics(PhysicsModel::new(physics).unwrap());
    let hybrid = Model::Hybrid(builtin);
    // The network moves the response (so the comparison is of the term, not of nothing).
    assert!(difference(&hybrid, &plain, &ds) > 1e-3);
    let d = difference(&Model::Equations(from_equations), &hybrid, &ds);
    assert!(d < 1e-12, "{d:e}");
}

#[test]
fn every_template_loads_and_simulates() {
    for (name, what, _) in TEMPLATES {
        assert!(!what.is_empty());
        let eq = template(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        let model = EquationModel::physics_only(eq.clone()).unwrap();
        let fs = match *name {
            "cascaded-tanks" => 0.25,
            "coupled-drives" => 50.0,
            "duffing" => 610.35,
            _ => 1000.0,
        };
        let u: Vec<f64> = (0..400)
            .map(|n| if n % 100 < 50 { 0.5 } else { 0.2 })
            .collect();
        let u: Vec<f64> = if *name == "cascaded-tanks" {
            u.iter().map(|v| v * 10.0).collect()
        } else {
            u
        };
        let ds = Dataset::siso(*name, fs, u.clone(), vec![0.0; u.len()]).unwrap();
        let y = model
            .predict(&ds, 0)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(y.outputs[0].iter().all(|v| v.is_finite()), "{name}");
    }
    let e = template("tank").unwrap_err().to_string();
    assert!(e.contains("cascaded-tanks"), "{e}");
}

#[test]
fn bad_files_are_refused_naming_the_file_and_the_field() {
    let file = Path::new("lag.toml");
    let good = r#"format = "gimbal-sysid-equations"
format_version = 1
name = "lag"
[[input]]
name = "u"
[[parameter]]
name = "tau"
value = 0.5
min = 0
free = true
[[state]]
name = "x"
derivative = "(u - x)/tau"
[[output]]
name = "y"
equation = "x"
"#;
    assert!(parse_equations(good, file).is_ok());
    let cases = [
        (
            "format_version = 1",
            "format_version = 9",
            "newer than this program reads",
        ),
        (
            "format = \"gimbal-sysid-equations\"",
            "format = \"other\"",
            "`format` is `other`",
        ),
        ("derivative = ", "derivate = ", "unknown field `derivate`"),
        ("value = 0.5", "value = \"half\"", "line 8"),
        ("(u - x)/tau", "(u - x)/tau_", "state.x.derivative"),
        ("min = 0\n", "min = 0\nmax = 0.1\n", "parameter.tau"),
        ("name = \"x\"", "name = \"u\"", "already declared"),
    ];
    for (from, to, why) in cases {
        assert!(good.contains(from), "{from}");
        let e = parse_equations(&good.replacen(from, to, 1), file)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("lag.toml"), "{e}");
        assert!(e.contains(why), "{to}: {e}");
    }
}
