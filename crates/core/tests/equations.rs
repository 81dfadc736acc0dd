//! Models from equations: exact sensitivities on both integrators (zero-order hold where
//! affine, Runge-Kutta otherwise), with and without the network term; a fit that recovers
//! known parameters; bad equations refused with the field named.

use sysid_core::equations::{
    fit, EquationModel, EquationModelSpec, EquationSettings, Equations, NetworkPart,
};
use sysid_core::net::{Activation, Topology};
use sysid_core::optim::{Control, LeastSquares};
use sysid_core::rng::seeded;
use sysid_core::scaling::MinMax;
use sysid_core::signal::{RandomSteps, SignalSpec};
use sysid_core::ssm::{simulate, SimRecord, Simulation};
use sysid_core::Dataset;

/// A Duffing oscillator with a network force; `k3` makes it nonlinear (Runge-Kutta), and
/// the start values read parameters and the measured output.
const DUFFING: &str = r#"
name = "duffing"
substeps = 3
[[input]]
name = "u"
[[parameter]]
name = "d"
value = 0.8
min = 0
free = true
[[parameter]]
name = "k"
value = 9.0
min = 0
free = true
[[parameter]]
name = "k3"
value = 2.0
free = true
[[parameter]]
name = "g"
value = 6.0
free = true
[[parameter]]
name = "x_0"
value = 0.3
free = true
[[state]]
name = "x"
derivative = "v"
start = "x_0"
[[state]]
name = "v"
derivative = "g*u - d*v - k*x - CUBIC + F"
start = "0.5*x_0^2 + 0.1*y"
[[output]]
name = "y"
equation = "x + 0.1*v"
[network]
name = "F"
features = ["x", "u"]
scale = 0.7
"#;

/// With `cubic` the spring term `k3 x^3` (Runge-Kutta), else `k3 x` (affine: exact).
fn duffing(cubic: bool) -> Equations {
    toml::from_str(&text(cubic)).unwrap()
}

fn text(cubic: bool) -> String {
    DUFFING.replace("CUBIC", if cubic { "k3*x^3" } else { "k3*x" })
}

fn input(fs: f64, seconds: f64, seed: u64) -> Vec<f64> {
    SignalSpec::RandomSteps(RandomSteps {
        min: -1.0,
        max: 1.0,
        min_hold: 0.2,
        max_hold: 1.0,
        duration: seconds,
        ..RandomSteps::default()
    })
    .generate(fs, seed)
    .unwrap()
}

/// The model with a network of random weights (output weights too, so that every column
/// of the Jacobian is alive).
fn with_network(eq: Equations) -> EquationModel {
    let bare = EquationModel::physics_only(eq).unwrap();
    let topology = Topology::new(2, &[3], 1, &[Activation::Tanh, Activation::Linear]).unwrap();
    let mut params: Vec<f64> = (0..bare.n_free())
        .map(|i| 0.05 * (i as f64 - 1.5))
        .collect();
    params.extend(topology.init_params(&mut seeded(3)));
    bare.with_network(
        Some(NetworkPart {
            topology,
            feature_scaling: vec![
                MinMax {
                    min: -1.0,
                    max: 1.0
                };
                2
            ],
            anchor: vec![0.3, 0.0],
        }),
        params,
    )
    .unwrap()
}

/// `J^T J` and `J^T e` of the simulation error against central differences with one
/// Richardson step, to 1e-6 of their scale.
fn check_sensitivities(model: &EquationModel, record: &SimRecord) {
    let problem = Simulation::full(model, std::slice::from_ref(record), 0);
    let theta = model.params().to_vec();
    let np = theta.len();
    let (mut jtj, mut jte) = (vec![0.0; np * np], vec![0.0; np]);
    let sse = problem.normal_equations(&theta, &mut jtj, &mut jte);
    assert!((sse - problem.sse(&theta)).abs() <= 1e-12 * sse, "{sse}");
    let outputs = |t: &[f64]| {
        simulate(model, t, record, 0, record.u[0].len())
            .unwrap()
            .remove(0)
    };
    let e: Vec<f64> = outputs(&theta)
        .iter()
        .zip(&record.y[0])
        .map(|(s, m)| m - s)
        .collect();
    let central = |i: usize, h: f64| -> Vec<f64> {
        let mut t = theta.clone();
        t[i] += h;
        let up = outputs(&t);
        t[i] -= 2.0 * h;
        let down = outputs(&t);
        up.iter()
            .zip(&down)
            .map(|(a, b)| (a - b) / (2.0 * h))
            .collect()
    };
    let cols: Vec<Vec<f64>> = (0..np)
        .map(|i| {
            let (coarse, fine) = (central(i, 1e-3), central(i, 5e-4));
            fine.iter()
                .zip(&coarse)
                .map(|(f, c)| (4.0 * f - c) / 3.0)
                .collect()
        })
        .collect();
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let scale = jte.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    // A column that is zero (the network's output bias, which the anchor cancels) is
    // judged on the largest diagonal's scale.
    let widest = (0..np).map(|i| jtj[i * np + i]).fold(0.0f64, f64::max);
    for i in 0..np {
        let fd = dot(&cols[i], &e);
        assert!(
            (jte[i] - fd).abs() < 1e-6 * scale,
            "J^T e [{i}]: {} vs {fd}",
            jte[i]
        );
        for k in 0..np {
            let fd = dot(&cols[i], &cols[k]);
            let s = (jtj[i * np + i] * jtj[k * np + k])
                .sqrt()
                .max(1e-3 * widest);
            assert!(
                (jtj[i * np + k] - fd).abs() < 1e-6 * s,
                "J^T J [{i},{k}]: {} vs {fd}",
                jtj[i * np + k]
            );
        }
    }
}

fn record(model: &EquationModel, fs: f64) -> SimRecord {
    let u = input(fs, 6.0, 5);
    let clean = SimRecord {
        u: vec![u.clone()],
        y: vec![vec![0.0; u.len()]],
        fs,
    };
    // Measured: the model's own output, perturbed, so that the residuals are not zero.
    let y = simulate(model, model.params(), &clean, 0, u.len())
        .unwrap()
        .remove(0);
    let y = y
        .iter()
        .enumerate()
        .map(|(n, v)| v * 1.05 + 0.01 * (n as f64 * 0.37).sin())
        .collect();
    SimRecord {
        u: vec![u],
        y: vec![y],
        fs,
    }
}

#[test]
fn runge_kutta_sensitivities_match_central_differences() {
    let model = with_network(duffing(true));
    check_sensitivities(&model, &record(&model, 50.0));
}

#[test]
fn zero_order_hold_sensitivities_match_central_differences() {
    // With a linear spring the equations are affine: the exact discretisation runs.
    let model = with_network(duffing(false));
    check_sensitivities(&model, &record(&model, 50.0));
}

#[test]
fn the_affine_model_is_discretised_exactly() {
    // A spring-mass (no network) sampled at 4 Hz, far too coarsely for Runge-Kutta to reach
    // 1e-13: the zero-order hold is exact, so the free response from x_0 is the damped
    // cosine, with stiffness k + k3.
    let mut eq = duffing(false);
    eq.network = None;
    eq.states[1].derivative = "g*u - d*v - k*x - k3*x".into();
    eq.states[1].start = "0".into();
    eq.outputs[0].equation = "x".into();
    let model = EquationModel::physics_only(eq).unwrap();
    let fs = 4.0;
    let n = 40;
    let rec = SimRecord {
        u: vec![vec![0.0; n]],
        y: vec![vec![0.0; n]],
        fs,
    };
    let y = simulate(&model, model.params(), &rec, 0, n)
        .unwrap()
        .remove(0);
    let (d, k, x0) = (0.8_f64, 9.0 + 2.0_f64, 0.3);
    let wd = (k - d * d / 4.0).sqrt();
    for (i, v) in y.iter().enumerate() {
        let t = i as f64 / fs;
        let exact = x0 * (-d * t / 2.0).exp() * ((wd * t).cos() + d / (2.0 * wd) * (wd * t).sin());
        assert!((v - exact).abs() < 1e-13, "t {t}: {v} vs {exact}");
    }
}

#[test]
fn the_fit_recovers_the_parameters_of_a_nonlinear_model() {
    let mut truth = duffing(true);
    truth.network = None;
    truth.states[1].derivative = "g*u - d*v - k*x - k3*x^3".into();
    // A start that reads the measured output would differ between the blank record and
    // the data.
    truth.states[1].start = "0.5*x_0^2".into();
    let fs = 50.0;
    let true_model = EquationModel::physics_only(truth.clone()).unwrap();
    let u = input(fs, 30.0, 9);
    let blank = Dataset::siso("blank", fs, u.clone(), vec![0.0; u.len()]).unwrap();
    let y = true_model.predict(&blank, 0).unwrap().outputs.remove(0);
    let data = Dataset::siso("duffing", fs, u, y).unwrap();
    let mut start = truth.clone();
    for (p, f) in start.parameters.iter_mut().zip([1.3, 0.8, 0.7, 1.2, 1.5]) {
        p.value *= f;
    }
    let checked = EquationSettings::default().check(&start).unwrap();
    let fitted = fit(&checked, &[&data], &[], &mut |_| Control::Continue).unwrap();
    let found = fitted.model.equations();
    for (p, t) in found.parameters.iter().zip(&truth.parameters) {
        assert!(
            (p.value - t.value).abs() < 1e-6 * t.value.abs(),
            "{}: {} vs {}",
            p.name,
            p.value,
            t.value
        );
    }
}

#[test]
fn bad_equations_are_refused_with_the_field_named() {
    let cases: [(&str, &str, &str); 10] = [
        (
            "g*u - d*v - k*x - k3*x^3 + F",
            "g*u - d*v - 1e3*x + F",
            "take no exponent",
        ),
        (
            "g*u - d*v - k*x - k3*x^3 + F",
            "g*u - d*v - k*x + -x^3 + F",
            "write -(x^2)",
        ),
        (
            "g*u - d*v - k*x - k3*x^3 + F",
            "g*u - d*v - kk*x + F",
            "`kk` is not declared",
        ),
        (
            "g*u - d*v - k*x - k3*x^3 + F",
            "g*u - d*v - k*abs(x) + F",
            "cannot be differentiated",
        ),
        (
            "g*u - d*v - k*x - k3*x^3 + F",
            "g*u - (d*v + F",
            "does not parse",
        ),
        (
            "start = \"0.5*x_0^2 + 0.1*y\"",
            "start = \"v\"",
            "the record's first sample",
        ),
        (
            "equation = \"x + 0.1*v\"",
            "equation = \"u\"",
            "states and parameters only",
        ),
        (
            "name = \"x_0\"",
            "name = \"e\"",
            "constant of the equations' language",
        ),
        ("value = 0.8", "value = -0.8", "within its bounds"),
        (
            "features = [\"x\", \"u\"]",
            "features = [\"k\"]",
            "not a state or an input",
        ),
    ];
    let text = text(true);
    for (from, to, why) in cases {
        assert!(text.contains(from), "{from}");
        let eq: Equations = toml::from_str(&text.replacen(from, to, 1)).unwrap();
        let e = EquationModel::physics_only(eq).unwrap_err().to_string();
        assert!(e.contains(why), "{to}: {e}");
    }
    // A network for equations without a term, and parameters outside their bounds.
    let mut bare = duffing(true);
    bare.network = None;
    bare.states[1].derivative = "g*u".into();
    let e = EquationSettings {
        hidden: vec![3],
        ..EquationSettings::default()
    }
    .check(&bare)
    .unwrap_err()
    .to_string();
    assert!(e.contains("no network term"), "{e}");
    let spec = EquationModelSpec {
        equations: bare,
        network: None,
        params: vec![0.0, 0.0, 0.0, 0.0, -40.0_f64.exp()],
    };
    assert!(EquationModel::new(spec).is_ok());
    let mut eq = duffing(true);
    eq.parameters[0].max = Some(1.0);
    let model = EquationModel::physics_only(eq).unwrap();
    assert!(model
        .with_params(vec![1.0, 0.0, 0.0, 0.0, 0.0])
        .unwrap_err()
        .to_string()
        .contains("outside its bounds"));
}
