//! Metrics, modes and the initialisation window.

use rand::RngExt;
use sysid_core::narx::{self, TrainSettings};
use sysid_core::optim::Control;
use sysid_core::rng::seeded;
use sysid_core::{Channel, Dataset, Metrics, Mode, StructureKind};

#[test]
fn metrics_follow_their_definitions() {
    let target = [1.0, 2.0, 3.0, 4.0];
    // A scaled and shifted copy: perfectly correlated (thesis R^2 = 1) yet not a perfect fit.
    let output = [2.0, 4.0, 6.0, 8.0];
    let m = Metrics::compute(&target, &output);
    assert_eq!(m.mse, (1.0 + 4.0 + 9.0 + 16.0) / 4.0);
    assert_eq!(m.rmse, m.mse.sqrt());
    let rms_target = ((1.0 + 4.0 + 9.0 + 16.0) / 4.0f64).sqrt();
    assert!((m.error_pct - m.rmse / rms_target * 100.0).abs() < 1e-12);
    assert!((m.r2 - 1.0).abs() < 1e-12);
    // SST = 5, SSE = 30.
    assert!((m.r2_det - (1.0 - 30.0 / 5.0)).abs() < 1e-12);
    assert!((m.fit_pct - 100.0 * (1.0 - (30.0f64 / 5.0).sqrt())).abs() < 1e-12);
    assert_eq!(m.samples, 4);
    let perfect = Metrics::compute(&target, &target);
    assert_eq!(
        (perfect.mse, perfect.r2_det, perfect.fit_pct),
        (0.0, 1.0, 100.0)
    );
}

#[test]
fn modes_parse_and_print() {
    for (text, mode) in [
        ("one-step", Mode::OneStep),
        ("k-step:7", Mode::KStep(7)),
        ("free-run", Mode::FreeRun),
    ] {
        assert_eq!(text.parse::<Mode>().unwrap(), mode);
        assert_eq!(mode.to_string(), text);
    }
    assert_eq!("k-step:1".parse::<Mode>().unwrap(), Mode::OneStep);
    for bad in ["k-step:0", "k-step:x", "k-step:", "two-step"] {
        let e = bad.parse::<Mode>().unwrap_err().to_string();
        assert!(e.contains("mode"), "{bad}: {e}");
    }
}

/// Two inputs, two coupled outputs: the network is MIMO end to end.
#[test]
fn mimo_narx_sp_trains_and_evaluates_per_output() {
    let n = 1500;
    let mut rng = seeded(9);
    let u1: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let u2: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let (mut y1, mut y2) = (vec![0.0; n], vec![0.0; n]);
    for k in 1..n {
        y1[k] = 0.6 * y1[k - 1] + 0.1 * y2[k - 1] + u1[k - 1].tanh();
        y2[k] = 0.3 * y2[k - 1] + 0.5 * u2[k - 1] * u1[k - 1];
    }
    let ds = Dataset::new(
        "mimo",
        1.0,
        vec![Channel::new("u1", "V", u1), Channel::new("u2", "V", u2)],
        vec![Channel::new("y1", "", y1), Channel::new("y2", "", y2)],
    )
    .unwrap();
    let mut s = TrainSettings::thesis(StructureKind::NarxSp, 8, vec![0, 1], vec![1]);
    s.stop.epochs = 100;
    let checked = s.check(2, 2).unwrap();
    assert_eq!(checked.topology().n_inputs(), 2 * 2 + 2);
    let out = narx::fit(&checked, &[&ds], &[], &mut |_| Control::Continue).unwrap();
    let m = out.model.evaluate(&ds, Mode::OneStep, 0).unwrap();
    assert_eq!(m.len(), 2);
    assert!(m.iter().all(|m| m.r2 > 0.999), "{m:?}");
    assert!(out
        .model
        .evaluate(&ds, Mode::FreeRun, 0)
        .unwrap()
        .iter()
        .all(|m| m.r2 > 0.99));
}

#[test]
fn initialisation_window_is_not_scored_and_sets_the_state() {
    let n = 400;
    let mut rng = seeded(5);
    let u: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let y = sysid_core::testsystem::simulate(&u);
    let ds = Dataset::siso("init", 1.0, u, y.clone()).unwrap();
    let mut s = TrainSettings::thesis(StructureKind::Narx, 3, vec![0, 1, 2], vec![1, 2]);
    s.stop.epochs = 10;
    let model = narx::fit(&s.check(1, 1).unwrap(), &[&ds], &[], &mut |_| {
        Control::Continue
    })
    .unwrap()
    .model;
    let p = model.predict(&ds, Mode::FreeRun, 50).unwrap();
    assert_eq!(p.first, 50);
    assert_eq!(&p.outputs[0][..50], &y[..50]);
    assert_eq!(
        model.evaluate(&ds, Mode::FreeRun, 50).unwrap()[0].samples,
        n - 50
    );
    // The longest lag always sets the state.
    assert_eq!(model.predict(&ds, Mode::FreeRun, 0).unwrap().first, 2);
    let too_long = model
        .predict(&ds, Mode::FreeRun, n)
        .unwrap_err()
        .to_string();
    assert!(too_long.contains("samples"), "{too_long}");
}
