//! The traditional (LTI) model: exact discretisation and physical sanity.

use sysid_core::gimbal::linear::{continuous, rest_state, Discrete, N_STATES};
use sysid_core::gimbal::{GimbalParams, PhysicsModel};
use sysid_core::{Dataset, Mode, Model};

fn deriv(a: &[f64; 25], b: &[f64; 10], x: &[f64; N_STATES], u: f64) -> [f64; N_STATES] {
    let mut d = [0.0; N_STATES];
    for i in 0..N_STATES {
        d[i] = (0..N_STATES)
            .map(|k| a[i * N_STATES + k] * x[k])
            .sum::<f64>()
            + b[i * 2] * u
            + b[i * 2 + 1];
    }
    d
}

/// Classic RK4 with a held input, fine enough to be exact to rounding for this system.
fn rk4(
    p: &GimbalParams,
    x0: [f64; N_STATES],
    u: &[f64],
    fs: f64,
    sub: usize,
) -> Vec<[f64; N_STATES]> {
    let (a, b) = continuous(p);
    let h = 1.0 / (fs * sub as f64);
    let mut x = x0;
    let mut out = Vec::new();
    for &un in u {
        out.push(x);
        for _ in 0..sub {
            let add = |x: &[f64; N_STATES], k: &[f64; N_STATES], s: f64| {
                let mut r = *x;
                r.iter_mut().zip(k).for_each(|(r, k)| *r += s * k);
                r
            };
            let k1 = deriv(&a, &b, &x, un);
            let k2 = deriv(&a, &b, &add(&x, &k1, h / 2.0), un);
            let k3 = deriv(&a, &b, &add(&x, &k2, h / 2.0), un);
            let k4 = deriv(&a, &b, &add(&x, &k3, h), un);
            for i in 0..N_STATES {
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
    }
    out
}

#[test]
fn zero_order_hold_matches_a_fine_integration() {
    let p = GimbalParams::thesis_computed();
    let fs = 2500.0;
    let u: Vec<f64> = (0..2500)
        .map(|n| 0.5 * (2.0 * std::f64::consts::PI * 7.0 * n as f64 / fs).sin())
        .collect();
    let exact = Discrete::new(&p, fs).simulate(rest_state(&p), &u);
    let fine = rk4(&p, rest_state(&p), &u, fs, 200);
    let (mut err, mut norm) = (0.0f64, 0.0f64);
    for (e, f) in exact.iter().zip(&fine) {
        err = err.max((e[3] - f[3]).abs());
        norm = norm.max(f[3].abs());
    }
    assert!(err < 1e-9 * norm, "max gyro difference {err:e} of {norm:e}");
}

#[test]
fn step_response_settles_at_the_static_gain_and_rings_at_the_natural_frequency() {
    let p = GimbalParams::thesis_computed();
    let fs = 2500.0;
    let u = vec![0.5; 500_000];
    let x = Discrete::new(&p, fs).simulate(rest_state(&p), &u);
    let last = x.last().unwrap();
    let dtheta = last[1] - rest_state(&p)[1];
    assert!((dtheta - 0.5 * p.static_angle_gain()).abs() < 1e-6 * dtheta.abs());
    assert!(last[2].abs() < 1e-6 && last[3].abs() < 1e-6);
    // 0.5 V: 0.0341 rad with the finite amplifier gain (thesis measured 0.034).
    assert!((dtheta - 0.0341).abs() < 2e-4, "{dtheta}");
    // Period from upward zero crossings of the rate over the first seconds.
    let crossings: Vec<usize> = (1..12_000)
        .filter(|&n| x[n - 1][2] < 0.0 && x[n][2] >= 0.0)
        .collect();
    let period =
        (crossings[crossings.len() - 1] - crossings[0]) as f64 / (crossings.len() - 1) as f64 / fs;
    let zeta = p.damping_ratio();
    let expected =
        2.0 * std::f64::consts::PI / (p.natural_frequency() * (1.0 - zeta * zeta).sqrt());
    assert!(
        (period - expected).abs() < 2e-3 * expected,
        "{period} vs {expected}"
    );
    assert!((period - 0.56).abs() < 0.03);
}

#[test]
fn physics_model_simulates_from_rest_in_every_mode_and_checks_its_data() {
    let model = Model::Physics(PhysicsModel::new(GimbalParams::thesis_hand_tuned()).unwrap());
    let u: Vec<f64> = (0..500).map(|n| if n > 100 { 0.5 } else { 0.0 }).collect();
    let y = vec![0.0; 500];
    let ds = Dataset::siso("step", 2500.0, u, y).unwrap();
    let a = model.predict(&ds, Mode::OneStep, 0).unwrap();
    let b = model.predict(&ds, Mode::FreeRun, 0).unwrap();
    assert_eq!(a, b);
    assert_eq!(model.default_mode(), Mode::FreeRun);
    let quiet = a.outputs[0][..101]
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(quiet < 1e-12, "at rest the gyro reads {quiet:e}");
    assert!(a.outputs[0][200] > 0.0);
    assert!(model.predict(&ds, Mode::FreeRun, 500).is_err());
    let mut p = GimbalParams::thesis_computed();
    p.inertia = -1.0;
    assert!(PhysicsModel::new(p)
        .unwrap_err()
        .to_string()
        .contains("inertia"));
}
