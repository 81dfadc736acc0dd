//! The twin on a moving base, against hand-derived physics: a still base is the twin as it
//! was, bit for bit; a gimbal with nothing coupling it to its base stays inertially still
//! while the base turns under it; a damped gimbal ends up turning with its base, the gyro
//! reading the base's rate and the spring back at rest.

use sysid_core::gimbal::{simulate, simulate_moving, TwinParams};

const FS: f64 = 2500.0;

#[test]
fn a_still_base_is_the_twin_as_it_was_bit_for_bit() {
    let p = TwinParams::default();
    let u: Vec<f64> = (0..20_000)
        .map(|n| 0.3 * ((n / 700) % 2) as f64 - 0.15)
        .collect();
    let still = simulate(&p, &u, FS, 7).unwrap();
    let zero = simulate_moving(&p, &[], &u, &vec![0.0; u.len()], FS, 7).unwrap();
    for (a, b) in [
        (&still.y, &zero.y),
        (&still.rate, &zero.rate),
        (&still.angle, &zero.angle),
    ] {
        assert!(a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()));
    }
    assert_eq!(still.rate, still.inertial_rate);
}

/// The linear twin with no bias, damped to a ratio of 0.7 relative to its base.
fn damped() -> TwinParams {
    let mut p = TwinParams::linear();
    let g = &mut p.gimbal;
    g.bias_torque = 0.0;
    g.damping = 1.4 * (g.spring * g.inertia).sqrt() - g.back_emf_damping();
    p
}

#[test]
fn an_uncoupled_gimbal_stays_inertially_still_while_its_base_turns() {
    // No spring to speak of, no damping, no back-EMF: nothing carries the base's motion.
    let mut p = TwinParams::linear();
    let g = &mut p.gimbal;
    g.bias_torque = 0.0;
    g.spring = 1e-12;
    g.damping = 0.0;
    g.back_emf = 0.0;
    let n = (2.0 * FS) as usize;
    let base: Vec<f64> = (0..n).map(|i| if i < n / 4 { 0.0 } else { 0.1 }).collect();
    let run = simulate_moving(&p, &[], &vec![0.0; n], &base, FS, 1).unwrap();
    // The gyro reads the inertial rate: none.
    assert!(run.y_true.iter().all(|y| y.abs() < 1e-9), "the gyro moved");
    assert!(run.inertial_rate.iter().all(|w| w.abs() < 1e-12));
    // The base turned 0.1 rad/s for 1.5 s under it: the relative angle is -0.15 rad.
    let last = run.angle[n - 1];
    let turned = 0.1 * (n - 1 - n / 4) as f64 / FS;
    assert!((last + turned).abs() < 1e-9, "{last} vs {}", -turned);
}

#[test]
fn a_damped_gimbal_ends_up_turning_with_its_base() {
    let p = damped();
    let n = (6.0 * FS) as usize;
    let base = vec![0.05; n];
    let run = simulate_moving(&p, &[], &vec![0.0; n], &base, FS, 1).unwrap();
    // At first the gimbal's momentum keeps it still: the gyro reads 0.
    assert!(run.y_true[0].abs() < 1e-12);
    // Settled: the gyro reads the base's rate and nothing moves relative to the base, so
    // neither the spring nor the damping holds a torque: the gimbal is back at rest.
    let end = n - 1;
    assert!((run.y_true[end] - 0.05).abs() < 1e-6, "{}", run.y_true[end]);
    assert!(run.rate[end].abs() < 1e-6, "{}", run.rate[end]);
    assert!(run.angle[end].abs() < 1e-6, "{}", run.angle[end]);
    // While it caught up, the spring wound by the integral of the relative rate.
    let wound: f64 = run.rate.iter().sum::<f64>() / FS;
    assert!((wound - run.angle[end]).abs() < 1e-3);
}

#[test]
fn a_base_motion_of_the_wrong_length_or_not_finite_is_refused() {
    let p = TwinParams::default();
    let u = vec![0.0; 100];
    let e = simulate_moving(&p, &[], &u, &[0.0; 99], FS, 1)
        .unwrap_err()
        .to_string();
    assert!(e.contains("99") && e.contains("100"), "{e}");
    let mut bad = vec![0.0; 100];
    bad[40] = f64::NAN;
    let e = simulate_moving(&p, &[], &u, &bad, FS, 1)
        .unwrap_err()
        .to_string();
    assert!(e.contains("40") && e.contains("not finite"), "{e}");
}
