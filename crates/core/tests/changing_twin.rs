//! A twin whose parameters change during a run, against hand-derived physics: before the
//! change the run is the unchanged one bit for bit; after it the gimbal settles where the
//! new parameters put it.

use sysid_core::gimbal::{simulate, simulate_changing, TwinParams};

const FS: f64 = 2500.0;

/// The linear twin, damped to a ratio of 0.7 so that it settles within a second.
fn damped() -> TwinParams {
    let mut p = TwinParams::linear();
    let g = &mut p.gimbal;
    g.damping = 1.4 * (g.spring * g.inertia).sqrt() - g.back_emf_damping();
    p
}

/// The static angle for a constant input `u`: the spring holds the motor torque and the
/// bias, `theta = (K I + bias) / Ks` with `I = u G / (R + G Kc)`.
fn static_angle(p: &TwinParams, u: f64) -> f64 {
    let g = &p.gimbal;
    (g.torque_constant * g.current_gain() * u + g.bias_torque) / g.spring
}

#[test]
fn a_softer_spring_from_5_s_doubles_the_static_angle_and_changes_nothing_before() {
    let p = damped();
    let u = vec![0.1; (10.0 * FS) as usize];
    let mut soft = p.clone();
    soft.gimbal.spring *= 0.5;
    let at = (5.0 * FS) as usize;
    let changed = simulate_changing(&p, &[(at, soft.clone())], &u, FS, 0).unwrap();
    let unchanged = simulate(&p, &u, FS, 0).unwrap();
    // Before the change: the same run, to the bit.
    assert_eq!(changed.angle[..=at], unchanged.angle[..=at]);
    assert_eq!(changed.y[..at], unchanged.y[..at]);
    assert_ne!(changed.angle[at + 1], unchanged.angle[at + 1]);
    // Settled: before on the old spring, after on the new one (relative 1e-6).
    let before = changed.angle[at - 1];
    let after = changed.angle[u.len() - 1];
    let (want_before, want_after) = (static_angle(&p, 0.1), static_angle(&soft, 0.1));
    assert!(
        (before / want_before - 1.0).abs() < 1e-6,
        "{before} vs {want_before}"
    );
    assert!(
        (after / want_after - 1.0).abs() < 1e-6,
        "{after} vs {want_after}"
    );
    assert!((want_after / want_before - 2.0).abs() < 1e-12);
}

#[test]
fn heavier_gimbal_rings_slower_by_the_square_root_of_the_inertia_ratio() {
    // The undamped twin's free oscillation after a short pulse: its period is 2 pi sqrt(J / Ks).
    let mut p = TwinParams::linear();
    p.gimbal.damping = 0.0;
    let n = (12.0 * FS) as usize;
    let mut u = vec![0.0; n];
    u[..25].iter_mut().for_each(|v| *v = 0.5);
    let mut heavy = p.clone();
    heavy.gimbal.inertia *= 1.3;
    let run = simulate_changing(&p, &[(n / 2, heavy.clone())], &u, FS, 0).unwrap();
    let rest = p.gimbal.rest_angle();
    // Mean period from upward crossings of the rest angle in each half.
    let period = |from: usize, to: usize| {
        let ups: Vec<f64> = (from + 1..to)
            .filter(|&k| run.angle[k - 1] < rest && run.angle[k] >= rest)
            .map(|k| k as f64 / FS)
            .collect();
        (ups[ups.len() - 1] - ups[0]) / (ups.len() - 1) as f64
    };
    let (light, heavier) = (period(100, n / 2), period(n / 2 + 100, n));
    let ratio = heavier / light;
    assert!((ratio - 1.3f64.sqrt()).abs() < 2e-3, "period ratio {ratio}");
}
