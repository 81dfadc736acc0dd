//! Classical identification (thesis ch. 5) on exact and noisy closed-form step responses, on
//! the thesis's own numbers, and on bad data.

use sysid_core::gimbal::identify::{
    angle_from_rate, damping_from_decrement, damping_from_peaks, detect_step, identify_step,
    inertia_from_damped_period, inertia_from_period, ringing, spring_from_torque_angle,
    torque_constant_from_steady_state, Motion, StepOptions,
};
use sysid_core::gimbal::IN_LB;
use sysid_core::rng::{gaussian, seeded};
use sysid_core::CoreError;

/// The thesis's computed values in SI.
const J: f64 = 1.6125 * IN_LB;
const KS: f64 = 203.0 * IN_LB;
const C: f64 = 0.18747 * IN_LB;
const K: f64 = 14.29 * IN_LB;
const FS: f64 = 2500.0;
const STEP_TIME: f64 = 1.0;
const VOLTS: f64 = 0.5;

/// Time, input, angle and rate of `J th'' + c th' + Ks th = K u` (current = u, Kc = 1) for a
/// 0.5 V step at 1 s, 12 s at 2500 Hz, in closed form.
fn step_response(j: f64, ks: f64, c: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = (12.0 * FS) as usize;
    let t: Vec<f64> = (0..n).map(|i| i as f64 / FS).collect();
    let u: Vec<f64> = t
        .iter()
        .map(|&ti| if ti >= STEP_TIME { VOLTS } else { 0.0 })
        .collect();
    let (wn2, sigma) = (ks / j, c / (2.0 * j));
    let wd = (wn2 - sigma * sigma).sqrt();
    let gain = K * VOLTS / ks;
    let (mut angle, mut rate) = (Vec::new(), Vec::new());
    for &ti in &t {
        let tau = (ti - STEP_TIME).max(0.0);
        let e = (-sigma * tau).exp();
        angle.push(gain * (1.0 - e * ((wd * tau).cos() + sigma / wd * (wd * tau).sin())));
        rate.push(gain * wn2 / wd * e * (wd * tau).sin());
    }
    (t, u, angle, rate)
}

fn close(what: &str, got: f64, want: f64, rel: f64) {
    let err = ((got - want) / want).abs();
    assert!(
        err <= rel,
        "{what}: got {got}, want {want} (relative error {err:.2e} > {rel})"
    );
}

fn damped_period() -> f64 {
    let sigma = C / (2.0 * J);
    std::f64::consts::TAU / (KS / J - sigma * sigma).sqrt()
}

fn opts() -> StepOptions {
    StepOptions {
        spring: KS,
        current_scale: 1.0,
    }
}

#[test]
fn the_thesis_numbers_come_back() {
    // delta = ln(0.06463 / 0.06256) = 0.032553, zeta = delta / sqrt(4 pi^2 + delta^2) =
    // 0.0051808, c = 2 zeta sqrt(203 * 1.6125) = 0.187468 in-lb s/rad (thesis: 0.18747).
    let d = damping_from_decrement(0.06463, 0.06256, 203.0, 1.6125).unwrap();
    close("log decrement", d.log_decrement, 0.032553, 1e-4);
    close("zeta", d.ratio, 0.0051808, 1e-4);
    close("c (in-lb s/rad)", d.coefficient, 0.18747, 1e-3);
    close(
        "J (in-lb s^2)",
        inertia_from_period(203.0, 0.56).unwrap(),
        1.6125,
        1e-3,
    );
    // 203 in-lb/rad * 0.0352 rad = 7.146 in-lb at 0.5 A.
    let k = torque_constant_from_steady_state(203.0, 0.0352, 0.5).unwrap();
    close("K (in-lb/A)", k, 14.29, 1e-3);
}

#[test]
fn the_spring_comes_from_a_noisy_torque_angle_line() {
    // Fig. 5.4: torque = -203.71 angle - 0.5321 (in-lb), here in SI with 0.01 in-lb noise.
    let mut rng = seeded(3);
    let angles: Vec<f64> = (0..10).map(|i| 0.007 * i as f64).collect();
    let torques: Vec<f64> = angles
        .iter()
        .map(|a| (-203.71 * a - 0.5321 + 0.01 * gaussian(&mut rng)) * IN_LB)
        .collect();
    let fit = spring_from_torque_angle(&angles, &torques).unwrap();
    close("Ks", fit.spring, 203.71 * IN_LB, 1e-2);
    close("bias", fit.bias, -0.5321 * IN_LB, 5e-2);
    assert!(fit.r2 > 0.999 && fit.r2 <= 1.0, "R^2 {}", fit.r2);
}

#[test]
fn exact_step_response_gives_every_parameter_within_one_percent() {
    let (t, u, angle, _) = step_response(J, KS, C);
    let id = identify_step(&t, &u, Motion::Angle(&angle), &opts()).unwrap();
    close("step time", id.step.time, STEP_TIME, 1e-9);
    close("step volts", id.step.volts, VOLTS, 1e-9);
    close("period", id.ringing.period, damped_period(), 1e-3);
    close("J", id.inertia, J, 1e-2);
    close("J (thesis formula)", id.inertia_undamped, J, 1e-2);
    close("c", id.damping.coefficient, C, 1e-2);
    close("c (two peaks)", id.damping_two_peaks.coefficient, C, 1e-2);
    close("steady angle", id.steady_angle, K * VOLTS / KS, 1e-3);
    close("K", id.torque_constant, K, 1e-2);
    assert!(!id.angle_from_rate);
    assert!(
        id.ringing.peaks.len() >= 15,
        "{} peaks",
        id.ringing.peaks.len()
    );
}

#[test]
fn noisy_angle_gives_every_parameter_within_five_percent() {
    let (t, u, angle, _) = step_response(J, KS, C);
    let mut rng = seeded(11);
    let noisy: Vec<f64> = angle
        .iter()
        .map(|a| a + 1e-4 * gaussian(&mut rng))
        .collect();
    let id = identify_step(&t, &u, Motion::Angle(&noisy), &opts()).unwrap();
    close("period", id.ringing.period, damped_period(), 5e-2);
    close("J", id.inertia, J, 5e-2);
    close("c", id.damping.coefficient, C, 5e-2);
    close("K", id.torque_constant, K, 5e-2);
}

#[test]
fn a_rate_alone_is_integrated_to_the_angle() {
    let (t, u, _, rate) = step_response(J, KS, C);
    let id = identify_step(&t, &u, Motion::Rate(&rate), &opts()).unwrap();
    assert!(id.angle_from_rate);
    close("J", id.inertia, J, 1e-2);
    close("c", id.damping.coefficient, C, 1e-2);
    close("K", id.torque_constant, K, 1e-2);
}

#[test]
fn heavier_damping_and_the_corrected_inertia() {
    // zeta = 0.1: the undamped formula is 1 % off, the corrected one is not.
    let c = 0.1 * 2.0 * (KS * J).sqrt();
    let (t, u, angle, _) = step_response(J, KS, c);
    let id = identify_step(&t, &u, Motion::Angle(&angle), &opts()).unwrap();
    close("J", id.inertia, J, 2e-3);
    close("c", id.damping.coefficient, c, 1e-2);
    close(
        "J (thesis formula)",
        id.inertia_undamped,
        J / (1.0 - 0.01),
        2e-3,
    );
    close(
        "corrected formula",
        inertia_from_damped_period(KS, id.ringing.period, 0.1).unwrap(),
        J,
        2e-3,
    );
}

#[test]
fn all_peaks_of_a_geometric_decay_give_its_decrement() {
    let peaks: Vec<f64> = (0..6).map(|k| 0.03 * (-0.05 * k as f64).exp()).collect();
    let d = damping_from_peaks(&peaks, KS, J).unwrap();
    close("delta", d.log_decrement, 0.05, 1e-12);
    close(
        "two peaks agree",
        damping_from_decrement(peaks[0], peaks[1], KS, J)
            .unwrap()
            .coefficient,
        d.coefficient,
        1e-12,
    );
}

fn is_data_error<T: std::fmt::Debug>(r: Result<T, CoreError>, needle: &str) {
    match r {
        Err(CoreError::InvalidData(m)) => assert!(m.contains(needle), "`{m}` lacks `{needle}`"),
        other => panic!("expected invalid data ({needle}), got {other:?}"),
    }
}

#[test]
fn bad_data_is_refused_with_a_reason() {
    is_data_error(spring_from_torque_angle(&[], &[]), "at least 3");
    is_data_error(
        spring_from_torque_angle(&[0.0, 0.1, 0.2], &[1.0, 2.0]),
        "has 2",
    );
    is_data_error(
        spring_from_torque_angle(&[0.1; 4], &[1.0, 2.0, 3.0, 4.0]),
        "angles are all equal",
    );
    is_data_error(
        spring_from_torque_angle(&[0.0, 0.1, 0.2], &[1.0; 3]),
        "torques are all equal",
    );
    is_data_error(
        spring_from_torque_angle(&[0.0, f64::NAN, 0.2], &[1.0, 2.0, 3.0]),
        "NaN",
    );
    is_data_error(ringing(&[], &[], 0.0), "at least");
    let t: Vec<f64> = (0..1000).map(|i| i as f64 / FS).collect();
    is_data_error(ringing(&t, &vec![0.2; 1000], 0.0), "constant");
    is_data_error(ringing(&t, &t[..999], 0.0), "has 999");
    is_data_error(ringing(&t, &t, 1.0), "samples after");
    is_data_error(detect_step(&t, &vec![0.5; 1000]), "no step");
    let sine: Vec<f64> = t.iter().map(|x| (30.0 * x).sin()).collect();
    is_data_error(detect_step(&t, &sine), "not a single step");
    is_data_error(angle_from_rate(&t, &[1.0]), "has 1");
    assert!(damping_from_decrement(0.0, 0.01, KS, J).is_err());
    assert!(inertia_from_period(-1.0, 0.5).is_err());
    assert!(torque_constant_from_steady_state(KS, 0.03, 0.0).is_err());
}

#[test]
fn an_overdamped_step_shows_no_oscillation() {
    let (t, u, _, _) = step_response(J, KS, C);
    let (wn, zeta) = ((KS / J).sqrt(), 2.0);
    let (r1, r2) = (-wn * (zeta - 3f64.sqrt()), -wn * (zeta + 3f64.sqrt()));
    let angle: Vec<f64> = t
        .iter()
        .map(|&ti| {
            let tau = (ti - STEP_TIME).max(0.0);
            1.0 + (r2 * (r1 * tau).exp() - r1 * (r2 * tau).exp()) / (r1 - r2)
        })
        .collect();
    is_data_error(
        identify_step(&t, &u, Motion::Angle(&angle), &opts()),
        "no oscillation",
    );
}

#[test]
fn the_identified_physics_model_keeps_the_measured_steady_angle_and_total_damping() {
    let (t, u, angle, _) = step_response(J, KS, C);
    let id = identify_step(&t, &u, Motion::Angle(&angle), &opts()).unwrap();
    let p = id.physics(None).unwrap();
    // Through its finite-gain current loop, the model settles at the angle measured.
    close(
        "steady angle",
        VOLTS * p.static_angle_gain(),
        id.steady_angle,
        1e-12,
    );
    // Its viscous damping plus its own back-EMF damping is the damping measured.
    close(
        "total damping",
        p.damping + p.back_emf_damping(),
        id.damping.coefficient,
        1e-12,
    );
    assert_eq!((p.spring, p.inertia), (KS, id.inertia));
    // A measured damping below the model's back-EMF damping leaves no viscous part.
    let (t, u, angle, _) = step_response(J, KS, 1e-3);
    let id = identify_step(&t, &u, Motion::Angle(&angle), &opts()).unwrap();
    is_data_error(id.physics(None), "back-EMF damping");
}

/// The twin's own lab tests (issue 20): what a model of the twin starts from is close to the
/// twin's linear core, not equal to it, and a torque test without a line is refused.
#[test]
fn the_twins_lab_tests_identify_its_linear_core_with_the_labs_errors() {
    use sysid_core::gimbal::identify::lab_physics;
    use sysid_core::gimbal::{TorqueTest, TwinParams};
    let twin = TwinParams::default();
    let truth = twin.gimbal;
    let lab = lab_physics(&twin, 1).unwrap();
    let rel = |a: f64, b: f64| (a - b) / b;
    for (what, got, want, tol) in [
        ("Ks", lab.spring, truth.spring, 0.02),
        ("J", lab.inertia, truth.inertia, 0.02),
        ("K", lab.torque_constant, truth.torque_constant, 0.02),
        ("bias", lab.bias_torque, truth.bias_torque, 0.05),
        ("c (viscous)", lab.damping, truth.damping, 0.3),
    ] {
        let e = rel(got, want);
        assert!(e.abs() <= tol, "{what}: {got} against {want} ({e:+.3})");
        // Lab values with their errors: never the truth itself.
        assert!(e.abs() > 1e-6, "{what}: {got} is the twin's own value");
    }
    // Another noise seed reads other angles, so another spring.
    let other = TorqueTest {
        seed: 2,
        ..TorqueTest::default()
    };
    let (a, b) = (
        TorqueTest::default().run(&twin).unwrap(),
        other.run(&twin).unwrap(),
    );
    assert_eq!(a.applied, b.applied);
    assert_ne!(a.angles, b.angles);
    for (test, field) in [
        (
            TorqueTest {
                torques: vec![0.0, 0.1],
                ..TorqueTest::default()
            },
            "torques",
        ),
        (
            TorqueTest {
                angle_noise: f64::NAN,
                ..TorqueTest::default()
            },
            "angle_noise",
        ),
    ] {
        match test.run(&twin) {
            Err(CoreError::InvalidSetting { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: {other:?}"),
        }
    }
}
