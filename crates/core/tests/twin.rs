//! The digital twin against the thesis's observations, its integrator's order, energy
//! conservation, the noise, and the on/off switches.

use sysid_core::gimbal::sim::dahl_rate;
use sysid_core::gimbal::twin::MEASURED_DAMPING;
use sysid_core::gimbal::{simulate, State, Twin, TwinParams};
use sysid_core::signal::{SignalSpec, Step};
use sysid_core::CoreError;

const FS: f64 = 2500.0;

fn step(amplitude: f64) -> Vec<f64> {
    let spec = SignalSpec::Step(Step {
        amplitude,
        ..Step::default()
    });
    spec.generate(FS, 0).unwrap()
}

/// Times (s) at which `x` crosses `level` upwards, linearly interpolated, from sample `from`.
fn up_crossings(x: &[f64], level: f64, from: usize) -> Vec<f64> {
    (from..x.len() - 1)
        .filter(|&n| x[n] < level && x[n + 1] >= level)
        .map(|n| (n as f64 + (level - x[n]) / (x[n + 1] - x[n])) / FS)
        .collect()
}

/// Ringing period (s) of the rate after the step (at 1 s) has settled into its ring.
fn period(rate: &[f64]) -> f64 {
    let c = up_crossings(rate, 0.0, (1.5 * FS) as usize);
    (c[c.len() - 1] - c[0]) / (c.len() - 1) as f64
}

/// Steady-state angle change (rad): the mean of the ring over whole periods, less the rest.
fn steady_change(angle: &[f64], rate: &[f64]) -> f64 {
    let c = up_crossings(rate, 0.0, (1.5 * FS) as usize);
    let (a, b) = ((c[0] * FS) as usize, (c[c.len() - 1] * FS) as usize);
    angle[a..b].iter().sum::<f64>() / (b - a) as f64 - angle[0]
}

#[test]
fn half_volt_step_rings_at_the_measured_period_and_settles_at_the_thesis_angle() {
    let p = TwinParams::default();
    let run = simulate(&p, &step(0.5), FS, 7).unwrap();
    let t = period(&run.rate);
    let ss = steady_change(&run.angle, &run.rate);
    println!("period {t:.5} s, steady-state change {ss:.5} rad");
    assert!((t / 0.56 - 1.0).abs() < 0.05, "period {t}");
    assert!((ss / 0.0352 - 1.0).abs() < 0.05, "steady state {ss}");
    // Clear of the stops: the peak stays well inside 0.1 rad.
    let peak = run.angle.iter().fold(f64::MIN, |m, &v| m.max(v));
    assert!(peak < 0.9 * p.stops.angle, "peak {peak}");
}

#[test]
fn ring_down_keeps_the_measured_log_decrement() {
    // Peaks of the angle's ring about its steady state, as the thesis took them.
    let p = TwinParams::default();
    let run = simulate(&p, &step(0.5), FS, 7).unwrap();
    let ss = run.angle[0] + steady_change(&run.angle, &run.rate);
    let peaks: Vec<f64> = (FS as usize + 1..run.angle.len() - 1)
        .filter(|&n| run.angle[n] > run.angle[n - 1] && run.angle[n] >= run.angle[n + 1])
        .map(|n| run.angle[n] - ss)
        .collect();
    let decrement = (peaks[0] / peaks[peaks.len() - 1]).ln() / (peaks.len() - 1) as f64;
    let thesis = (0.06463f64 / 0.06256).ln();
    println!("log decrement {decrement:.5} (thesis {thesis:.5})");
    assert!((decrement / thesis - 1.0).abs() < 0.2, "{decrement}");
    let total = p.total_damping();
    assert!((total / MEASURED_DAMPING - 1.0).abs() < 1e-12, "{total}");
}

#[test]
fn one_volt_step_reaches_a_stop() {
    let p = TwinParams::default();
    let run = simulate(&p, &step(1.0), FS, 7).unwrap();
    let peak = run.angle.iter().fold(f64::MIN, |m, &v| m.max(v));
    assert!(peak > p.stops.angle, "peak {peak}");
    // The stop is stiff: it is entered by at most a few milliradians.
    assert!(peak < p.stops.angle + 0.01, "peak {peak}");
}

#[test]
fn noise_has_the_chosen_std_and_seeds_repeat() {
    let p = TwinParams::default();
    let u = step(0.5);
    let a = simulate(&p, &u, FS, 3).unwrap();
    let n = a.y.len() as f64;
    let e: Vec<f64> = a.y.iter().zip(&a.y_true).map(|(y, t)| y - t).collect();
    let mean = e.iter().sum::<f64>() / n;
    let std = (e.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
    println!("noise std {std:.4e} rad/s");
    assert!((std / 1e-3 - 1.0).abs() < 0.03, "{std}");
    assert_eq!(a, simulate(&p, &u, FS, 3).unwrap());
    let b = simulate(&p, &u, FS, 4).unwrap();
    assert_ne!(a.y, b.y);
    assert_eq!(a.y_true, b.y_true);
}

/// Maximum difference of the current and the gyro output over a run, each scaled by its
/// own peak.
fn distance(a: &sysid_core::gimbal::TwinRun, b: &sysid_core::gimbal::TwinRun) -> f64 {
    let d = |x: &[f64], y: &[f64]| {
        let peak = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        x.iter()
            .zip(y)
            .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()))
            / peak
    };
    d(&a.current, &b.current).max(d(&a.y_true, &b.y_true))
}

#[test]
fn rk4_converges_with_fourth_order() {
    // The RK4 integrator (a set `substeps` uses it everywhere; the default, where the
    // exponential step does not apply). Smooth settings: no saturation, friction or stops;
    // the mode on, so its fast dynamics count too. Sub-steps never straddle the held input's
    // jumps.
    let mut p = TwinParams::linear();
    p.mode.enabled = true;
    p.mode.frequency = 2.0 * std::f64::consts::PI * 1000.0;
    let u: Vec<f64> = (0..200).map(|n| 0.5 * (n as f64 * 0.37).sin()).collect();
    let run = |s: usize| {
        let p = TwinParams {
            substeps: s,
            ..p.clone()
        };
        simulate(&p, &u, FS, 0).unwrap()
    };
    let reference = run(2048);
    let errs: Vec<f64> = [32, 64, 128]
        .iter()
        .map(|&s| distance(&run(s), &reference))
        .collect();
    for w in errs.windows(2) {
        let order = (w[0] / w[1]).log2();
        println!("errors {errs:?}, observed order {order:.2}");
        assert!((3.6..4.4).contains(&order), "order {order}");
    }
}

#[test]
fn exponential_step_matches_fine_rk4_on_every_thesis_set() {
    // Every nonlinearity on; the reference is RK4 everywhere at 16x the default sub-steps
    // (converged: at 64x the differences below agree to two digits).
    use sysid_core::gimbal::datasets::thesis_sets;
    let p = TwinParams::default();
    let reference = TwinParams {
        substeps: 16 * p.substeps_for(FS),
        ..p.clone()
    };
    let (new, fine) = (
        thesis_sets(&p, 1).unwrap(),
        thesis_sets(&reference, 1).unwrap(),
    );
    for (a, b) in new.iter().zip(&fine) {
        let (x, r) = (&a.run.y_true, &b.run.y_true);
        let n = r.len() as f64;
        let rms = (r.iter().map(|v| v * v).sum::<f64>() / n).sqrt();
        let d: Vec<f64> = x.iter().zip(r).map(|(p, q)| (p - q).abs()).collect();
        let max = d.iter().fold(0.0f64, |m, &v| m.max(v)) / rms;
        let drms = (d.iter().map(|v| v * v).sum::<f64>() / n).sqrt() / rms;
        println!(
            "{:12} RK4 on {:.2}%: max {max:.2e}, RMS {drms:.2e} of the output's RMS",
            a.name,
            100.0 * a.run.rk4_share
        );
        assert!(drms < 1e-5 && max < 3e-4, "{}: {max:e} {drms:e}", a.name);
        // RK4 is left only the clip's and the stops' short stretches.
        assert!(a.run.rk4_share < 0.2, "{}", a.name);
    }
}

#[test]
fn undamped_spring_mass_conserves_energy() {
    // No torque from the coil (K = 0), no damping, no nonlinearities: a free oscillation
    // from an initial displacement.
    let mut p = TwinParams::linear();
    p.gimbal.torque_constant = 0.0;
    p.gimbal.damping = 0.0;
    let mut twin = Twin::new(&p, FS).unwrap();
    let rest = p.gimbal.rest_angle();
    twin.set_state(State {
        angle: rest + 0.02,
        ..State::default()
    });
    let g = p.gimbal;
    let energy =
        |s: State| 0.5 * g.inertia * s.rate.powi(2) + 0.5 * g.spring * (s.angle - rest).powi(2);
    let e0 = energy(twin.state());
    let mut worst = 0.0f64;
    for _ in 0..(10.0 * 0.56 * FS) as usize {
        twin.step(0.0);
        worst = worst.max((energy(twin.state()) / e0 - 1.0).abs());
    }
    println!("largest relative energy error {worst:.2e}");
    assert!(worst < 1e-6, "{worst}");
}

#[test]
fn dahl_tends_to_coulomb_friction() {
    // Sliding at a constant rate through 0.01 rad: the torque approaches Tc as the
    // presliding range Tc/s shrinks, and follows Tc (1 - exp(-s theta / Tc)) on the way.
    let (tc, omega, dt) = (3e-4, 0.1, 1e-6);
    for s in [0.3, 3.0, 30.0] {
        let mut t = 0.0;
        for _ in 0..(0.01 / omega / dt) as usize {
            t += dt * dahl_rate(s, tc, 1.0, t, omega);
        }
        let exact = tc * (1.0 - (-s * 0.01 / tc).exp());
        assert!((t - exact).abs() < 1e-3 * tc, "s {s}: {t} vs {exact}");
    }
}

#[test]
fn each_switch_changes_the_output_and_off_means_off() {
    let u = step(0.5)[..5000].to_vec();
    let linear = simulate(&TwinParams::linear(), &u, FS, 1).unwrap();
    type Edit = fn(&mut TwinParams, bool);
    let switches: [(&str, Edit); 6] = [
        ("supply", |p, on| p.supply.enabled = on),
        ("friction", |p, on| p.friction.enabled = on),
        ("cable", |p, on| p.cable.enabled = on),
        ("stops", |p, on| {
            p.stops.enabled = on;
            p.stops.angle = 0.02;
        }),
        ("mode", |p, on| p.mode.enabled = on),
        ("adc", |p, on| p.adc.enabled = on),
    ];
    for (name, edit) in switches {
        let mut p = TwinParams::linear();
        edit(&mut p, false);
        // Off means off even with extreme parameters.
        p.supply.voltage = 1e-3;
        p.friction.coulomb_torque = 1.0;
        p.cable.hysteresis_torque = 1.0;
        p.adc.lsb = 1.0;
        assert_eq!(simulate(&p, &u, FS, 1).unwrap(), linear, "{name} off");
        let mut p = TwinParams::linear();
        edit(&mut p, true);
        let on = simulate(&p, &u, FS, 1).unwrap();
        assert_ne!(on.y, linear.y, "{name} on");
    }
    let mut p = TwinParams::linear();
    p.sensor.delay_samples = 1;
    let delayed = simulate(&p, &u, FS, 1).unwrap();
    assert_eq!(delayed.y[1..], linear.y[..u.len() - 1]);
}

#[test]
fn bad_parameters_name_the_field() {
    let mut p = TwinParams::default();
    p.gimbal.inertia = -1.0;
    let e = simulate(&p, &[0.0], FS, 0).unwrap_err();
    assert!(
        matches!(&e, CoreError::InvalidSetting { field, .. } if field == "gimbal.inertia"),
        "{e}"
    );
    let mut p = TwinParams::default();
    p.stops.angle = 0.001;
    let e = p.validate().unwrap_err();
    assert!(e.to_string().contains("rest angle"), "{e}");
    assert!(simulate(&TwinParams::default(), &[f64::NAN], FS, 0).is_err());
    assert!(simulate(&TwinParams::default(), &[0.0], 0.0, 0).is_err());
}

#[test]
fn default_substeps_resolve_the_electrical_pole() {
    let p = TwinParams::default();
    let g = p.gimbal;
    let lambda = (g.resistance + g.amp_gain * g.current_scale) / g.inductance;
    let s = p.substeps_for(FS);
    assert!(lambda / (FS * s as f64) <= 1.0 && s == 30, "{s}");
}

#[test]
fn thesis_sets_have_the_thesis_lengths_and_repeat_from_the_seed() {
    use sysid_core::gimbal::datasets::{thesis_sets, NAMES};
    let p = TwinParams::default();
    let a = thesis_sets(&p, 9).unwrap();
    let lens: Vec<usize> = a.iter().map(|s| s.u.len()).collect();
    assert_eq!(lens, [3500, 30000, 2500, 30000, 2500, 20000, 30000]);
    assert_eq!(a.iter().map(|s| s.name).collect::<Vec<_>>(), NAMES);
    let b = thesis_sets(&p, 9).unwrap();
    assert!(a.iter().zip(&b).all(|(x, y)| x.u == y.u && x.run == y.run));
    // No deterministic set reaches the stops. The random set can: its 10-100 ms holds pump
    // the lightly damped (zeta 0.005) resonance to 0.06-0.19 rad peaks over 30 seeds.
    for s in a.iter().filter(|s| s.name != "random") {
        let peak = s.run.angle.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(peak < p.stops.angle, "{}: {peak}", s.name);
    }
}
