//! Online adaptation against a known truth: the twin whose inertia steps up by 30 %, and the
//! unchanged twin for 10 minutes (issue 17's must-shows); RLS against batch least squares;
//! the guards on an input that does not excite; bad settings refused in words.

use sysid_core::adapt::{self, window_rms, AdaptSettings, Method};
use sysid_core::gimbal::{simulate_changing, FitParam, TwinParams};
use sysid_core::narx::{StructureKind, TrainSettings};
use sysid_core::net::Activation;
use sysid_core::optim::Control;
use sysid_core::train::{fit, Settings};
use sysid_core::{Dataset, Mode, Model};

mod common;

use common::{steps, twin_hybrid, GIMBAL_FS as FS};
const SECOND: usize = 2500;

/// The identification level, 0.2 V.
fn broadband(seconds: f64, seed: u64) -> Vec<f64> {
    steps(0.2, seconds, seed)
}

/// The twin on `u`, its parameters switching to `changed` from sample `at`.
fn twin_record(u: Vec<f64>, change: Option<(usize, TwinParams)>) -> Dataset {
    let twin = TwinParams::default();
    let changes: Vec<_> = change.into_iter().collect();
    let run = simulate_changing(&twin, &changes, &u, FS, 5).unwrap();
    let peak = run.angle.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    assert!(
        peak < 0.95 * twin.stops.angle,
        "the record should stay off the stops (peak {peak} rad)"
    );
    Dataset::siso("twin", FS, u, run.y).unwrap()
}

fn mean(v: &[(usize, f64)]) -> f64 {
    v.iter().map(|w| w.1).sum::<f64>() / v.len() as f64
}

/// The value of the first tracked parameter at `sample` (the trajectory is kept every
/// second).
fn value_at(out: &adapt::Adaptation, sample: usize) -> f64 {
    out.trajectory.iter().find(|(s, _)| *s == sample).unwrap().1[0]
}

#[test]
fn the_adapted_hybrid_follows_an_inertia_step_and_the_frozen_one_does_not() {
    let model = twin_hybrid();
    let j = TwinParams::default().gimbal.inertia;
    let mut heavier = TwinParams::default();
    heavier.gimbal.inertia *= 1.3;
    let ds = twin_record(broadband(40.0, 42), Some((10 * SECOND, heavier)));
    let frozen = model.predict(&ds, Mode::FreeRun, 0).unwrap().outputs;
    let measured = &ds.outputs()[0].data;
    let frozen_err = window_rms(measured, &frozen[0], 0, SECOND);
    let frozen_before = mean(&frozen_err[1..10]);
    let frozen_after = mean(&frozen_err[11..]);
    assert!(
        frozen_after >= 5.0 * frozen_before,
        "the frozen model's error grows only {:.1} times",
        frozen_after / frozen_before
    );
    for method in [Method::Ekf, Method::LmWindow] {
        let settings = AdaptSettings {
            method,
            ..AdaptSettings::default()
        };
        let mut adapter = adapt::adapter(&model, &settings, FS, &ds).unwrap();
        let out = adapt::run(adapter.as_mut(), &ds, Some(25), SECOND);
        let name = method.name();
        assert_eq!(out.names, ["inertia"]);
        assert_eq!(out.guard_events, 0, "{name}");
        let before = value_at(&out, 10 * SECOND);
        assert!((before / j - 1.0).abs() < 0.01, "{name}: J {before} before");
        for s in 15..=40 {
            let est = value_at(&out, s * SECOND);
            assert!(
                (est / (1.3 * j) - 1.0).abs() < 0.03,
                "{name}: J {est} at {s} s, truth {}",
                1.3 * j
            );
        }
        let err = window_rms(measured, &out.ahead.as_ref().unwrap().1[0], 0, SECOND);
        let level = mean(&err[1..10]);
        // The EKF: back within 1.5 times within 3 s of the change, and staying there. The
        // sliding window (for comparison) runs its state free, and the state the wrong
        // inertia left decays with the lightly damped 1.8 Hz mode: it is back by 30 s.
        let back = if method == Method::Ekf { 12 } else { 30 };
        for (s, e) in &err[back..] {
            assert!(
                *e <= 1.5 * level,
                "{name}: 25-step error {e:.3e} over the second from {} s, {level:.3e} before",
                s / SECOND
            );
        }
    }
}

#[test]
fn ten_minutes_on_the_unchanged_twin_move_the_inertia_by_under_one_percent() {
    let model = twin_hybrid();
    // 0.15 V: over 10 minutes the angle of 0.2 V steps wanders to the stops.
    let ds = twin_record(steps(0.15, 600.0, 9), None);
    let mut adapter = adapt::adapter(&model, &AdaptSettings::default(), FS, &ds).unwrap();
    let out = adapt::run(adapter.as_mut(), &ds, None, SECOND);
    assert_eq!(out.guard_events, 0);
    let start = out.trajectory[0].1[0];
    let worst = out
        .trajectory
        .iter()
        .map(|(_, v)| (v[0] / start - 1.0).abs())
        .fold(0.0, f64::max);
    assert!(worst < 0.01, "the inertia moved {:.2} %", worst * 100.0);
    let err = window_rms(&ds.outputs()[0].data, &out.one_step[0], 0, 60 * SECOND);
    assert!(err.iter().all(|(_, e)| e.is_finite()));
    assert!(
        err[9].1 < 1.5 * err[0].1,
        "the one-step error grew from {:.3e} to {:.3e}",
        err[0].1,
        err[9].1
    );
}

/// A linear ARX model (no hidden layer) with wrong weights, on data of a known ARX system.
fn linear_arx(u: &[f64]) -> (Model, Dataset) {
    let mut y = vec![0.0; u.len()];
    for n in 2..u.len() {
        y[n] = 1.5 * y[n - 1] - 0.7 * y[n - 2] + 0.3 * u[n - 1] + 0.01 * ((n * 7919) % 13) as f64;
    }
    let ds = Dataset::siso("arx", FS, u.to_vec(), y).unwrap();
    let mut s = TrainSettings::thesis(StructureKind::NarxSp, 1, vec![1], vec![1, 2]);
    s.hidden = vec![];
    s.activations = vec![Activation::Linear];
    s.stop.epochs = 1;
    let checked = Settings::Narx(s).check(1, 1).unwrap();
    let part = ds.slice(0..200).unwrap();
    let model = fit(&checked, &[&part], &[], &mut |_| Control::Continue)
        .unwrap()
        .model;
    (model, ds)
}

#[test]
fn rls_without_forgetting_reaches_the_batch_least_squares_fit() {
    let u = broadband(2.0, 3);
    let (model, ds) = linear_arx(&u);
    let settings = AdaptSettings {
        method: Method::Rls,
        forgetting: 1.0,
        ..AdaptSettings::default()
    };
    let mut rls = adapt::adapter(&model, &settings, FS, &ds).unwrap();
    adapt::run(rls.as_mut(), &ds, Some(5), SECOND);
    let Model::Neural(adapted) = rls.model().unwrap() else {
        panic!("a network stays a network")
    };
    // Batch LS in the model's scaled units (the same regressors RLS saw).
    let Model::Neural(m) = &model else {
        unreachable!()
    };
    let (su, sy) = (m.input_scaling()[0], m.output_scaling()[0]);
    let (u, y) = (&ds.inputs()[0].data, &ds.outputs()[0].data);
    let mut ata = [[0.0; 4]; 4];
    let mut atb = [0.0; 4];
    for n in 2..ds.len() {
        let phi = [
            su.apply(u[n - 1]),
            sy.apply(y[n - 1]),
            sy.apply(y[n - 2]),
            1.0,
        ];
        for i in 0..4 {
            atb[i] += phi[i] * sy.apply(y[n]);
            for k in 0..4 {
                ata[i][k] += phi[i] * phi[k];
            }
        }
    }
    let batch = solve4(ata, atb);
    for (i, (a, b)) in adapted.params().iter().zip(&batch).enumerate() {
        assert!(
            (a - b).abs() < 1e-3 * b.abs().max(1.0),
            "weight {i}: RLS {a}, batch {b}"
        );
    }
}

/// `a x = b` for a symmetric positive definite `a`.
fn solve4(a: [[f64; 4]; 4], b: [f64; 4]) -> [f64; 4] {
    use faer::linalg::solvers::Solve;
    let llt = faer::Mat::<f64>::from_fn(4, 4, |i, k| a[i][k])
        .llt(faer::Side::Lower)
        .unwrap();
    let x = llt.solve(faer::Mat::<f64>::from_fn(4, 1, |i, _| b[i]));
    std::array::from_fn(|i| x[(i, 0)])
}

#[test]
fn an_input_that_does_not_excite_moves_nothing_and_winds_nothing_up() {
    let model = twin_hybrid();
    // 5 s of broadband, 20 s at rest, 5 s of broadband again: the parameters hold at rest,
    // and the excitation after the long quiet spell does not throw them (no covariance
    // wound up meanwhile).
    let mut u = broadband(5.0, 4);
    u.extend(vec![0.0; 20 * SECOND]);
    u.extend(broadband(5.0, 5));
    let ds = twin_record(u, None);
    for method in [Method::Ekf, Method::LmWindow] {
        let settings = AdaptSettings {
            method,
            ..AdaptSettings::default()
        };
        let mut adapter = adapt::adapter(&model, &settings, FS, &ds).unwrap();
        let out = adapt::run(adapter.as_mut(), &ds, None, SECOND / 10);
        let start = out.trajectory[0].1[0];
        for (s, v) in &out.trajectory {
            assert!(
                (v[0] / start - 1.0).abs() < 0.01,
                "{}: J moved {:.2} % by sample {s}",
                method.name(),
                (v[0] / start - 1.0) * 100.0
            );
        }
    }
    let (narx, arx) = linear_arx(&vec![0.0; 10 * SECOND]);
    let settings = AdaptSettings {
        method: Method::Rls,
        forgetting: 0.99,
        ..AdaptSettings::default()
    };
    let mut rls = adapt::adapter(&narx, &settings, FS, &arx).unwrap();
    let out = adapt::run(rls.as_mut(), &arx, None, SECOND);
    let (first, last) = (&out.trajectory[0].1, &out.trajectory.last().unwrap().1);
    assert!(last.iter().all(|v| v.is_finite()));
    assert_eq!(out.guard_events, 0);
    assert!(first.iter().zip(last).all(|(a, b)| (a - b).abs() < 1.0));
}

#[test]
fn bad_adaptation_settings_are_refused_in_words() {
    let hybrid = twin_hybrid();
    let (narx, ds) = linear_arx(&broadband(1.0, 1));
    let with = |method, f: fn(&mut AdaptSettings)| {
        let mut s = AdaptSettings {
            method,
            ..AdaptSettings::default()
        };
        f(&mut s);
        s
    };
    let cases: [(&Model, AdaptSettings, &str); 7] = [
        (
            &hybrid,
            with(Method::Ekf, |s| s.forgetting = 0.0),
            "forgetting",
        ),
        (
            &hybrid,
            with(Method::Ekf, |s| s.forgetting = 1.5),
            "forgetting",
        ),
        (
            &hybrid,
            with(Method::Ekf, |s| s.params.clear()),
            "at least one",
        ),
        (
            &hybrid,
            with(Method::Ekf, |s| s.params = vec![FitParam::Spring]),
            "spring",
        ),
        (
            &hybrid,
            with(Method::Ekf, |s| s.noise = Some(-1.0)),
            "noise",
        ),
        (&hybrid, with(Method::Rls, |_| {}), "output layer"),
        (&narx, with(Method::Ekf, |_| {}), "physical parameters"),
    ];
    for (model, settings, words) in cases {
        let e = adapt::adapter(model, &settings, FS, &ds)
            .err()
            .expect("refused")
            .to_string();
        assert!(e.contains(words), "{settings:?}: {e}");
    }
}
