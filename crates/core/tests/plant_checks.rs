//! The twin against the traditional model and the identification methods run on it.

mod common;

use common::fit_greybox as fit;
use sysid_core::gimbal::datasets::{spec, FS};
use sysid_core::gimbal::greybox::FitSettings;
use sysid_core::gimbal::identify::{identify_step, spring_from_torque_angle, Motion, StepOptions};
use sysid_core::gimbal::linear::{rest_state, Discrete};
use sysid_core::gimbal::{simulate, torque_angle_test, GimbalParams, TwinParams};
use sysid_core::rng::{gaussian, seeded};
use sysid_core::Dataset;

fn input(name: &str) -> Vec<f64> {
    spec(name).unwrap().generate(FS, 1).unwrap()
}

#[test]
fn with_every_nonlinearity_off_the_twin_is_the_traditional_model() {
    let twin = TwinParams::linear();
    for name in ["step", "chirp"] {
        let u = input(name);
        let run = simulate(&twin, &u, FS, 1).unwrap();
        let lti = Discrete::new(&twin.gimbal, FS).simulate(rest_state(&twin.gimbal), &u);
        let n = u.len() as f64;
        let diff = (run
            .y_true
            .iter()
            .zip(&lti)
            .map(|(a, x)| (a - x[3]).powi(2))
            .sum::<f64>()
            / n)
            .sqrt();
        let rms = (run.y_true.iter().map(|a| a * a).sum::<f64>() / n).sqrt();
        assert!(
            diff < 1e-6 * rms,
            "{name}: RMS difference {diff:e} of RMS {rms:e}"
        );
    }
}

/// The twin with its friction and cable off: what the thesis's linear identification assumes.
/// (With them on, the log decrement also counts their losses: see the note on issue 3.)
fn smooth_twin() -> TwinParams {
    let mut p = TwinParams::default();
    p.friction.enabled = false;
    p.cable.enabled = false;
    p
}

#[test]
fn classical_identification_recovers_the_twins_spring_inertia_and_damping() {
    let twin = smooth_twin();
    let truth = twin.gimbal;
    // Static test: hanging weights of 0 to 1.5 N m, angles read with 1e-5 rad noise.
    let torques: Vec<f64> = (0..6).map(|k| 0.3 * k as f64).collect();
    let mut rng = seeded(5);
    let angles: Vec<f64> = torque_angle_test(&twin, &torques, FS, 2.0, 2.0)
        .unwrap()
        .iter()
        .map(|a| a + 1e-5 * gaussian(&mut rng))
        .collect();
    // The thesis plots the spring's reaction, the negative of the applied torque.
    let reaction: Vec<f64> = torques.iter().map(|t| -t).collect();
    let spring = spring_from_torque_angle(&angles, &reaction).unwrap();
    let rel = |a: f64, b: f64| ((a - b) / b).abs();
    assert!(
        rel(spring.spring, truth.spring) < 0.01,
        "Ks {}",
        spring.spring
    );
    assert!(
        rel(spring.bias, truth.bias_torque) < 0.05,
        "bias {}",
        spring.bias
    );
    // Step test: the twin's 0.5 V step, the angle read with 1e-4 rad noise.
    let u = input("step");
    let run = simulate(&twin, &u, FS, 2).unwrap();
    let angle: Vec<f64> = run
        .angle
        .iter()
        .map(|a| a + 1e-4 * gaussian(&mut rng))
        .collect();
    let t: Vec<f64> = (0..u.len()).map(|n| n as f64 / FS).collect();
    let opts = StepOptions {
        spring: spring.spring,
        ..StepOptions::default()
    };
    let id = identify_step(&t, &u, Motion::Angle(&angle), &opts).unwrap();
    assert!(rel(id.inertia, truth.inertia) < 0.05, "J {}", id.inertia);
    // The decrement measures all the damping: viscous plus the current loop's back-EMF.
    let total = truth.damping + truth.back_emf_damping();
    assert!(
        rel(id.damping.coefficient, total) < 0.05,
        "c {} vs {total}",
        id.damping.coefficient
    );
    eprintln!(
        "Ks {:.4} J {:.5} c {:.5} (truth {:.4} {:.5} {total:.5}) K {:.4}",
        spring.spring,
        id.inertia,
        id.damping.coefficient,
        truth.spring,
        truth.inertia,
        id.torque_constant
    );
}

#[test]
fn grey_box_fit_recovers_the_twin_on_the_random_set_with_nonlinearities_off() {
    let mut twin = TwinParams::linear();
    twin.sensor.noise_std = 1e-3;
    let truth = twin.gimbal;
    let u = input("random");
    let run = simulate(&twin, &u, FS, 3).unwrap();
    let ds = Dataset::siso("random", FS, u, run.y).unwrap();
    // Ks from the static test; J, c, K fitted from the thesis's computed start.
    let start = GimbalParams {
        spring: truth.spring,
        ..GimbalParams::thesis_computed()
    };
    let (p, out) = fit(&start, &[&ds], &FitSettings::default()).unwrap();
    let rel = |a: f64, b: f64| ((a - b) / b).abs();
    eprintln!(
        "{:?}: J {} c {} K {}",
        out.stop(),
        p.inertia,
        p.damping,
        p.torque_constant
    );
    assert!(rel(p.inertia, truth.inertia) < 0.02, "J {}", p.inertia);
    assert!(
        rel(p.damping, truth.damping) < 0.02,
        "c {} vs {}",
        p.damping,
        truth.damping
    );
    assert!(
        rel(p.torque_constant, truth.torque_constant) < 0.02,
        "K {}",
        p.torque_constant
    );
}
