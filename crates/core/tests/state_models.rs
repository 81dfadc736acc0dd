//! The hybrid and neural state-space models: exact sensitivities, the hybrid's physics
//! limit, and teacher-student recovery for each family.

mod common;

use common::{normal_from_columns, nss_teacher, rel_err};
use sysid_core::gimbal::FitParam;
use sysid_core::gimbal::{fit_hybrid, Feature, Hybrid, HybridSettings, HybridSpec, HybridStart};
use sysid_core::gimbal::{GimbalParams, PhysicsModel};
use sysid_core::net::{Activation, Topology};
use sysid_core::optim::{Control, LeastSquares, StopRules};
use sysid_core::prediction::Mode;
use sysid_core::rng::{gaussian, seeded};
use sysid_core::scaling::MinMax;
use sysid_core::signal::{RandomSteps, SignalSpec};
use sysid_core::ssm::{
    self, LinearStartKind, NeuralSs, NeuralSsSettings, SimRecord, Simulation, StateModel,
};
use sysid_core::Dataset;

const FS: f64 = 2500.0;

fn steps(seed: u64, seconds: f64, amplitude: f64, min_hold: f64, max_hold: f64) -> Vec<f64> {
    SignalSpec::RandomSteps(RandomSteps {
        min: -amplitude,
        max: amplitude,
        min_hold,
        max_hold,
        duration: seconds,
        ..RandomSteps::default()
    })
    .generate(FS, seed)
    .unwrap()
}

/// A hybrid on the thesis's parameters with J, c and K free, at log ratios `ratios`, and a
/// torque network of `hidden` units drawn from `seed` with output weights scaled by `gain`,
/// seeing `features`.
fn hybrid(ratios: [f64; 3], features: &[Feature], hidden: usize, seed: u64, gain: f64) -> Hybrid {
    let topology = Topology::new(
        features.len(),
        &[hidden],
        1,
        &[Activation::Tanh, Activation::Linear],
    )
    .unwrap();
    let scaling = |f: &Feature| match f {
        Feature::Current => MinMax {
            min: -0.5,
            max: 0.5,
        },
        Feature::Angle => MinMax {
            min: -0.05,
            max: 0.05,
        },
        Feature::Rate => MinMax {
            min: -0.5,
            max: 0.5,
        },
        Feature::Input => MinMax {
            min: -0.3,
            max: 0.3,
        },
    };
    let mut w = topology.init_params(&mut seeded(seed));
    let n = w.len();
    w[n - hidden - 1..].iter_mut().for_each(|v| *v *= gain);
    let mut params = ratios.to_vec();
    params.extend(w);
    Hybrid::new(HybridSpec {
        physics: GimbalParams::thesis_computed(),
        free: vec![
            FitParam::Inertia,
            FitParam::Damping,
            FitParam::TorqueConstant,
        ],
        features: features.to_vec(),
        topology: Some(topology),
        feature_scaling: features.iter().map(scaling).collect(),
        torque_scale: 0.05,
        params,
    })
    .unwrap()
}

fn record_of(u: Vec<f64>, y: Vec<f64>) -> SimRecord {
    SimRecord {
        u: vec![u],
        y: vec![y],
        fs: FS,
    }
}

/// Compares `normal_equations` with `J^T J` and `J^T e` from central differences of the
/// simulated outputs, with relative steps `step`.
fn check_against_differences<M: StateModel>(
    params: &[f64],
    sim: &Simulation<'_, M>,
    outputs: impl Fn(&[f64]) -> Vec<f64>,
    targets: &[f64],
    step: f64,
    tol: f64,
) {
    let np = params.len();
    let base = outputs(params);
    let e: Vec<f64> = targets.iter().zip(&base).map(|(t, s)| t - s).collect();
    // Central differences with one Richardson step: the simulation rounds too much for
    // small steps and curves too much for large ones (as in the grey-box test).
    let central = |i: usize, h: f64| -> Vec<f64> {
        let mut p = params.to_vec();
        p[i] += h;
        let plus = outputs(&p);
        p[i] -= 2.0 * h;
        let minus = outputs(&p);
        plus.iter()
            .zip(&minus)
            .map(|(a, b)| (a - b) / (2.0 * h))
            .collect()
    };
    let cols: Vec<Vec<f64>> = (0..np)
        .map(|i| {
            let h = step * params[i].abs().max(1.0);
            let (coarse, fine) = (central(i, h), central(i, h / 2.0));
            fine.iter()
                .zip(&coarse)
                .map(|(f, c)| (4.0 * f - c) / 3.0)
                .collect()
        })
        .collect();
    let (jtj_fd, jte_fd) = normal_from_columns(&cols, &e);
    let (mut jtj, mut jte) = (vec![0.0; np * np], vec![0.0; np]);
    let sse = sim.normal_equations(params, &mut jtj, &mut jte);
    let sse_ref: f64 = e.iter().map(|v| v * v).sum();
    assert!(
        (sse - sse_ref).abs() <= 1e-12 * sse_ref.max(1e-30),
        "{sse} vs {sse_ref}"
    );
    assert!((sim.sse(params) - sse).abs() <= 1e-12 * sse.max(1e-30));
    let (ea, eb) = (rel_err(&jtj, &jtj_fd), rel_err(&jte, &jte_fd));

    assert!(
        ea < tol && eb < tol,
        "J^T J rel err {ea:e}, J^T e rel err {eb:e}"
    );
}

#[test]
fn hybrid_sensitivities_match_finite_differences() {
    let model = hybrid([0.03, -0.2, 0.05], &Feature::ALL, 4, 5, 1.0);
    let u = steps(3, 0.6, 0.5, 0.005, 0.05);
    let n = u.len();
    let mut rng = seeded(9);
    let truth = ssm::simulate(
        &model,
        model.params(),
        &record_of(u.clone(), vec![0.0; n]),
        0,
        n,
    )
    .unwrap();
    let y: Vec<f64> = truth[0]
        .iter()
        .map(|v| v * 1.1 + 0.01 * gaussian(&mut rng))
        .collect();
    let records = [record_of(u, y.clone())];
    let sim = Simulation::full(&model, &records, 0);
    let outputs = |p: &[f64]| {
        ssm::simulate(&model, p, &records[0], 0, n)
            .unwrap()
            .remove(0)
    };
    check_against_differences(model.params(), &sim, outputs, &y, 1e-3, 1e-6);
}

#[test]
fn hybrid_with_zero_network_output_is_the_physics_model_bit_for_bit() {
    // Hidden weights drawn, output layer zero: the torque is exactly zero.
    let model = hybrid([0.0; 3], &Feature::ALL, 6, 2, 0.0);
    let u = steps(11, 2.0, 0.8, 0.01, 0.3);
    let ds = Dataset::siso("zero", FS, u.clone(), vec![0.0; u.len()]).unwrap();
    let physics = PhysicsModel::new(GimbalParams::thesis_computed()).unwrap();
    let a = model.predict(&ds, 0).unwrap();
    let b = physics.predict(&ds, 0).unwrap();
    assert_eq!(a.outputs, b.outputs);
}

#[test]
fn hybrid_student_recovers_teacher_physics_and_torque() {
    // The teacher: J 4 %, c 30 % and K 5 % off the thesis's values, and a mechanical network
    // torque, which can imitate the damper but neither the inertia nor the motor.
    let teacher = hybrid([0.04, 0.26, -0.05], &Feature::MECHANICAL, 3, 21, 2.0);
    let sim_of = |u: &[f64]| {
        let n = u.len();
        ssm::simulate(
            &teacher,
            teacher.params(),
            &record_of(u.to_vec(), vec![0.0; n]),
            0,
            n,
        )
        .unwrap()
        .remove(0)
    };
    let u_train = steps(31, 8.0, 0.3, 0.0004, 0.8);
    let u_test = steps(32, 4.0, 0.2, 0.0004, 0.8);
    let (y_train, y_test) = (sim_of(&u_train), sim_of(&u_test));
    let train = Dataset::siso("teacher", FS, u_train, y_train).unwrap();
    let test = Dataset::siso("teacher test", FS, u_test, y_test.clone()).unwrap();
    let settings = HybridSettings {
        hidden: vec![3],
        greybox_first: true,
        seed: 4,
        ..HybridSettings::default()
    };
    let checked = settings
        .check(HybridStart::Physics(GimbalParams::thesis_computed()))
        .unwrap();
    let out = fit_hybrid(&checked, &[&train], &[], &mut |_| Control::Continue).unwrap();
    let student = out.model.predict(&test, 0).unwrap().outputs.remove(0);
    let physics_only = PhysicsModel::new(GimbalParams::thesis_computed())
        .unwrap()
        .predict(&test, 0)
        .unwrap()
        .outputs
        .remove(0);
    let rms = |a: &[f64], b: &[f64]| {
        (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
    };
    let (err, start) = (rms(&student, &y_test), rms(&physics_only, &y_test));
    let p = out.model.physics();
    let t = teacher.physics();
    assert!(
        err < 0.01 * start,
        "student {err:e} vs physics {start:e} (test record)"
    );
    // The network sees angle and rate only, so it cannot stand in for J or K.
    for (got, want) in [
        (p.inertia, t.inertia),
        (p.torque_constant, t.torque_constant),
    ] {
        assert!((got / want - 1.0).abs() < 0.005, "{got} vs {want}");
    }
}

#[test]
fn neural_ss_sensitivities_match_finite_differences() {
    let mut teacher = nss_teacher(true);
    // Perturb every block so that no derivative is trivially zero.
    let mut p = teacher.params().to_vec();
    let mut rng = seeded(4);
    p.iter_mut().for_each(|v| *v += 0.01 * gaussian(&mut rng));
    teacher = teacher.with_params(p).unwrap();
    let u = steps(5, 0.3, 0.8, 0.001, 0.01);
    let n = u.len();
    let y: Vec<f64> = (0..n).map(|k| (k as f64 * 0.01).sin() * 0.3).collect();
    let records = [record_of(u, y.clone())];
    // Windows of 100 samples, each started by the encoder.
    let sim = Simulation::windows(&teacher, &records, 0, 100);
    let outputs = |p: &[f64]| {
        let mut out = Vec::new();
        let mut start = 2;
        while start < n {
            let end = (start + 100).min(n);
            out.extend(
                ssm::simulate(&teacher, p, &records[0], start, end)
                    .unwrap()
                    .remove(0),
            );
            start = end;
        }
        out
    };
    check_against_differences(teacher.params(), &sim, outputs, &y[2..], 1e-5, 1e-6);
}

#[test]
fn neural_ss_starts_at_its_linear_model_and_the_encoder_is_exact() {
    // With the network at zero and the canonical encoder, free run from any start equals
    // the linear recursion run on the measured past.
    let teacher = nss_teacher(false);
    let mut p = teacher.params().to_vec();
    let n_linear = NeuralSs::linear_len(2, 1, 1, 2);
    let topo_params = p.len() - n_linear;
    p[n_linear + topo_params - 10..].fill(0.0);
    let linear = teacher.with_params(p).unwrap();
    let u = steps(6, 0.2, 1.0, 0.001, 0.01);
    let n = u.len();
    let mut y = vec![0.0; n];
    y[0] = 0.3;
    y[1] = -0.1;
    for k in 2..n {
        y[k] = 1.9 * y[k - 1] - 0.95 * y[k - 2] + 0.02 * u[k - 1] + 0.01 * u[k - 2];
    }
    let ds = Dataset::siso("linear", FS, u, y.clone()).unwrap();
    let pred = linear.predict(&ds, Mode::FreeRun, 40).unwrap();
    let err = pred.outputs[0][40..]
        .iter()
        .zip(&y[40..])
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(err < 1e-12, "{err:e}");
}

#[test]
fn neural_ss_student_recovers_teacher() {
    let teacher = nss_teacher(false);
    let gen = |seed: u64, seconds: f64| {
        let u = steps(seed, seconds, 1.0, 0.0004, 0.05);
        let n = u.len();
        let rec = record_of(u.clone(), vec![0.0; n]);
        let y = ssm::simulate(&teacher, teacher.params(), &rec, 2, n)
            .unwrap()
            .remove(0);
        let mut full = vec![0.0; 2];
        full.extend(y);
        Dataset::siso(format!("teacher {seed}"), FS, u, full).unwrap()
    };
    let (train, test) = (gen(41, 2.0), gen(42, 1.0));
    // Both linear starts; the encoder reads twice the teacher's order. The output-error
    // start is the teacher's own form (canonical, x_1 = y) and recovers it to rounding; the
    // balanced realisation of the teacher's best linear approximation ends in another
    // minimum, 2e-4 short of it in R2.
    for (start, r2) in [
        (LinearStartKind::OutputError, 0.9999),
        (LinearStartKind::Subspace, 0.9995),
    ] {
        let settings = NeuralSsSettings {
            states: 2,
            encoder_lags: 4,
            hidden: vec![8],
            horizons: vec![100],
            linear_start: start,
            seed: 3,
            stop: StopRules {
                epochs: 200,
                ..NeuralSsSettings::default().stop
            },
            ..NeuralSsSettings::default()
        };
        let checked = settings.check(1, 1).unwrap();
        let out = ssm::fit(&checked, &[&train], &[], &mut |_| Control::Continue).unwrap();
        let pred = out.model.predict(&test, Mode::FreeRun, 4).unwrap();
        let m = &pred.metrics(&test)[0];
        assert!(
            m.r2 > r2,
            "{start:?} start: free-run R2 {} on the teacher's test record",
            m.r2
        );
    }
}

#[test]
fn bad_state_model_settings_are_refused() {
    let ds = Dataset::siso("short", FS, vec![0.0; 5], vec![0.0; 5]).unwrap();
    let checked = NeuralSsSettings::default().check(1, 1).unwrap();
    let e = ssm::fit(&checked, &[&ds], &[], &mut |_| Control::Continue)
        .unwrap_err()
        .to_string();
    assert!(e.contains("short"), "{e}");
    let zero = NeuralSsSettings {
        states: 0,
        ..NeuralSsSettings::default()
    };
    let e = zero.check(1, 1).unwrap_err().to_string();
    assert!(e.contains("states"), "{e}");
    let spring = HybridSettings {
        free: vec![FitParam::Spring],
        greybox_first: false,
        ..HybridSettings::default()
    };
    let e = spring
        .check(HybridStart::Physics(GimbalParams::thesis_computed()))
        .unwrap_err()
        .to_string();
    assert!(e.contains("spring"), "{e}");
}

/// `F_u` against central differences of `step` in the input, at a few states and inputs.
fn check_input_jacobian<M: StateModel>(model: &M, params: &[f64], states: &[Vec<f64>], fs: f64) {
    let setup = model.setup(params, fs, false).unwrap();
    let (nx, nu) = (model.n_states(), model.n_inputs());
    let mut scratch = ssm::Scratch::default();
    let next = |x: &[f64], u: &[f64], scratch: &mut ssm::Scratch| {
        let mut out = vec![0.0; nx];
        model.step(&setup, params, x, u, &mut out, None, scratch);
        out
    };
    for (i, x) in states.iter().enumerate() {
        let u: Vec<f64> = (0..nu).map(|k| 0.1 * (i + k) as f64 - 0.2).collect();
        let mut fu = vec![0.0; nx * nu];
        model.input_jacobian(&setup, params, x, &u, &mut fu, &mut scratch);
        for k in 0..nu {
            let h = 1e-5;
            let (mut up, mut um) = (u.clone(), u.clone());
            up[k] += h;
            um[k] -= h;
            let (p, m) = (next(x, &up, &mut scratch), next(x, &um, &mut scratch));
            // Relative to the column's largest entry: rounding limits the small ones.
            let scale = (0..nx).map(|j| fu[j * nu + k].abs()).fold(1e-12, f64::max);
            for j in 0..nx {
                let fd = (p[j] - m[j]) / (2.0 * h);
                let exact = fu[j * nu + k];
                assert!(
                    (fd - exact).abs() <= 1e-7 * scale,
                    "state {i}, F_u[{j}][{k}]: {exact:e} vs {fd:e}"
                );
            }
        }
    }
}

#[test]
fn input_jacobians_match_finite_differences() {
    let hybrid = hybrid([0.03, -0.2, 0.05], &Feature::ALL, 4, 5, 1.0);
    let states = vec![
        vec![0.0; 5],
        vec![0.1, -0.01, 0.2, 0.05, 0.3],
        vec![-0.2, 0.02, -0.1, -0.3, 0.1],
    ];
    check_input_jacobian(&hybrid, hybrid.params(), &states, FS);
    let mut nss = nss_teacher(true);
    let mut p = nss.params().to_vec();
    let mut rng = seeded(4);
    p.iter_mut().for_each(|v| *v += 0.05 * gaussian(&mut rng));
    nss = nss.with_params(p).unwrap();
    check_input_jacobian(&nss, nss.params(), &[vec![0.0, 0.0], vec![0.3, -0.5]], 1.0);
}
