//! The grey-box fit recovers known physical parameters.

mod common;

use common::fit_greybox as fit;
use sysid_core::gimbal::linear::{rest_state, Discrete};
use sysid_core::gimbal::GimbalParams;
use sysid_core::gimbal::{FitParam, FitSettings};
use sysid_core::rng::{gaussian, seeded};
use sysid_core::signal::{RandomSteps, SignalSpec};
use sysid_core::Dataset;

/// Random steps held `min_hold..max_hold` s: long holds put energy at and below the 1.8 Hz
/// resonance, short ones reach the gyro's 100 Hz.
fn record(truth: &GimbalParams, seed: u64, min_hold: f64, max_hold: f64) -> Dataset {
    let fs = 2500.0;
    let u = SignalSpec::RandomSteps(RandomSteps {
        min: -0.4,
        max: 0.4,
        min_hold,
        max_hold,
        duration: 8.0,
        ..RandomSteps::default()
    })
    .generate(fs, seed)
    .unwrap();
    let mut rng = seeded(seed + 100);
    let y = Discrete::new(truth, fs)
        .simulate(rest_state(truth), &u)
        .iter()
        .map(|x| x[3] + 1e-3 * gaussian(&mut rng))
        .collect();
    Dataset::siso("greybox", fs, u, y).unwrap()
}

#[test]
fn recovers_inertia_damping_and_torque_constant_from_noisy_rate_data() {
    let truth = GimbalParams {
        damping: 0.0128,
        ..GimbalParams::thesis_computed()
    };
    let ds = record(&truth, 7, 0.05, 0.6);
    // Start from the thesis's hand tuning, with Ks known from a torque-angle test.
    let start = GimbalParams {
        spring: truth.spring,
        ..GimbalParams::thesis_hand_tuned()
    };
    let (p, out) = fit(&start, &[&ds], &FitSettings::default()).unwrap();
    let rel = |a: f64, b: f64| ((a - b) / b).abs();
    eprintln!(
        "{:?} after {} epochs: {p:?}",
        out.stop(),
        out.record().len() - 1
    );
    assert!(rel(p.inertia, truth.inertia) < 0.005, "J {}", p.inertia);
    assert!(rel(p.damping, truth.damping) < 0.01, "c {}", p.damping);
    assert!(
        rel(p.torque_constant, truth.torque_constant) < 0.005,
        "K {}",
        p.torque_constant
    );
    // The final simulation error sits at the noise floor (1e-6 (rad/s)^2).
    let mse = out.record().last().unwrap().mse;
    assert!(mse < 1.05e-6, "mse {mse:e}");
}

#[test]
fn with_fast_excitation_the_gyro_is_identified_too() {
    let truth = GimbalParams {
        damping: 0.0128,
        ..GimbalParams::thesis_computed()
    };
    let ds = record(&truth, 8, 0.0004, 0.004);
    // Start from the thesis's hand tuning, with Ks known from a torque-angle test.
    let start = GimbalParams {
        spring: truth.spring,
        gyro_wn: 500.0,
        gyro_q: 5.0,
        ..GimbalParams::thesis_hand_tuned()
    };
    let settings = FitSettings {
        free: ["j", "c", "k", "wn", "q"]
            .map(|s| s.parse().unwrap())
            .to_vec(),
        ..FitSettings::default()
    };
    let (p, out) = fit(&start, &[&ds], &settings).unwrap();
    let rel = |a: f64, b: f64| ((a - b) / b).abs();
    eprintln!(
        "{:?} after {} epochs: {p:?}",
        out.stop(),
        out.record().len() - 1
    );
    assert!(rel(p.inertia, truth.inertia) < 0.01, "J {}", p.inertia);
    assert!(rel(p.damping, truth.damping) < 0.05, "c {}", p.damping);
    assert!(
        rel(p.torque_constant, truth.torque_constant) < 0.01,
        "K {}",
        p.torque_constant
    );
    assert!(rel(p.gyro_wn, truth.gyro_wn) < 0.02, "wn {}", p.gyro_wn);
    assert!(rel(p.gyro_q, truth.gyro_q) < 0.05, "Q {}", p.gyro_q);
}

#[test]
fn bad_fit_settings_are_refused() {
    let ds = record(&GimbalParams::default(), 1, 0.05, 0.6);
    let none = FitSettings {
        free: vec![],
        ..FitSettings::default()
    };
    assert!(fit(&GimbalParams::default(), &[&ds], &none)
        .unwrap_err()
        .to_string()
        .contains("free"));
    assert!("mass"
        .parse::<FitParam>()
        .unwrap_err()
        .to_string()
        .contains("inertia"));
    assert_eq!("ks".parse::<FitParam>().unwrap(), FitParam::Spring);
    // What rate data cannot tell apart is refused, not fitted.
    for free in ["j,ks,c,k", "bias", "j,ks,c,k,bias,wn,q"] {
        let settings = FitSettings {
            free: free.split(',').map(|p| p.parse().unwrap()).collect(),
            ..FitSettings::default()
        };
        let e = fit(&GimbalParams::default(), &[&ds], &settings)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("free") && e.contains("identifiable"),
            "{free}: {e}"
        );
    }
    let negative = GimbalParams {
        inertia: -2.0,
        ..GimbalParams::default()
    };
    assert!(fit(&negative, &[&ds], &FitSettings::default())
        .unwrap_err()
        .to_string()
        .contains("inertia"));
}
