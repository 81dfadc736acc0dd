//! The envelope-scaled excitation: the predicted angle stays inside, the scale is as large
//! as the envelope allows, the angle-crest optimisation and the limited spectrum earn their
//! keep, and bad settings are refused by name.

use sysid_core::freq::state_response;
use sysid_core::gimbal::{simulate, TwinParams};
use sysid_core::signal::design::{
    design, estimate_response, lines, Bound, Design, DesignSpec, Shape, Spectrum,
};
use sysid_core::CoreError;

const FS: f64 = 2500.0;
/// The angle state of the linear core `[I, theta, omega, g, g']`.
const ANGLE: usize = 1;

fn spec() -> DesignSpec {
    DesignSpec {
        band: (0.2, 50.0),
        duration: 20.0,
        shape: Shape::Multisine,
        spectrum: Spectrum::Limited,
        max_angle: 0.05,
        u_max: 10.0,
        slew_max: f64::INFINITY,
        fade: 1.0,
        iterations: 100,
        seed: 7,
    }
}

fn samples(s: &DesignSpec) -> usize {
    (s.duration * FS).round() as usize
}

fn on_twin(p: &TwinParams, s: &DesignSpec) -> sysid_core::Result<Design> {
    let response = state_response(&p.gimbal, FS, &lines(samples(s), FS, s.band).1, ANGLE);
    design(s, FS, Some(&response), &mut |u| {
        Ok(simulate(p, u, FS, 0)?.angle)
    })
}

fn peak_angle(p: &TwinParams, u: &[f64]) -> f64 {
    let run = simulate(p, u, FS, 0).unwrap();
    run.angle.iter().fold(0.0f64, |m, a| m.max(a.abs()))
}

#[test]
fn the_twin_stays_inside_the_envelope_and_reaches_it() {
    let twin = TwinParams::default();
    for shape in [Shape::Multisine, Shape::Holds] {
        let s = DesignSpec { shape, ..spec() };
        let d = on_twin(&twin, &s).unwrap();
        assert_eq!(d.u.len(), samples(&s));
        assert_eq!(d.bound, Bound::Angle, "{shape:?}");
        // Simulated again, independently of the design's own bookkeeping.
        let peak = peak_angle(&twin, &d.u);
        assert_eq!(peak, d.peak_angle, "{shape:?}");
        assert!(peak <= s.max_angle, "{shape:?}: {peak}");
        assert!(peak > s.max_angle * (1.0 - 1e-6), "{shape:?}: {peak}");
        // Starts and ends at 0 V (the fade), and the power is in the band.
        assert!(d.u[0].abs() < 1e-9 && d.u[d.u.len() - 1].abs() < 1e-3 * d.peak_u);
        assert!(d.band_power > 0.8 * d.power, "{shape:?}: {d:?}");
        // Seeded: the same settings give the same signal.
        assert_eq!(on_twin(&twin, &s).unwrap().u, d.u);
    }
}

#[test]
fn angle_crest_optimisation_and_the_limited_spectrum_raise_the_band_power() {
    let twin = TwinParams::default();
    let optimised = on_twin(&twin, &spec()).unwrap();
    let plain = on_twin(
        &twin,
        &DesignSpec {
            iterations: 0,
            ..spec()
        },
    )
    .unwrap();
    let flat = on_twin(
        &twin,
        &DesignSpec {
            spectrum: Spectrum::Flat,
            ..spec()
        },
    )
    .unwrap();
    // Measured: 0.94, 0.66 and 0.034 V^2.
    assert!(
        optimised.band_power > 1.25 * plain.band_power,
        "{optimised:?} {plain:?}"
    );
    assert!(
        optimised.band_power > 10.0 * flat.band_power,
        "{optimised:?} {flat:?}"
    );
    assert_eq!(
        optimised.lines,
        lines(samples(&spec()), FS, spec().band).0.len()
    );
}

#[test]
fn the_input_and_slew_limits_bind_when_the_envelope_does_not() {
    let linear = TwinParams::linear();
    let wide = DesignSpec {
        max_angle: 10.0,
        u_max: 0.5,
        ..spec()
    };
    let d = on_twin(&linear, &wide).unwrap();
    assert_eq!(d.bound, Bound::Input);
    assert!((d.peak_u - 0.5).abs() < 1e-12, "{}", d.peak_u);
    let slow = DesignSpec {
        slew_max: 20.0,
        ..wide
    };
    let d = on_twin(&linear, &slow).unwrap();
    assert_eq!(d.bound, Bound::Slew);
    assert!(
        d.slew <= 20.0 * (1.0 + 1e-12) && d.slew > 19.99,
        "{}",
        d.slew
    );
}

#[test]
fn the_estimated_response_matches_the_linear_core() {
    // Damped to a ratio of 0.3, so the probe's start has settled within the first period:
    // the twin's own 0.005 leaves its mode ringing for a minute, which bends the estimate
    // near the resonance (and only the phase optimisation, never the envelope, relies on it).
    let mut plant = TwinParams::linear();
    let g = &mut plant.gimbal;
    g.damping = 0.6 * (g.spring * g.inertia).sqrt() - g.back_emf_damping();
    let s = spec();
    let n = samples(&s);
    let (bins, freqs) = lines(n, FS, s.band);
    let exact = state_response(&plant.gimbal, FS, &freqs, ANGLE);
    // A flat probe with fixed phases, periodic in n samples.
    let probe: Vec<f64> = (0..n)
        .map(|t| {
            bins.iter()
                .map(|&k| (std::f64::consts::TAU * (k * t) as f64 / n as f64 + k as f64).cos())
                .sum::<f64>()
                * 1e-3
        })
        .collect();
    let estimated = estimate_response(&probe, n, &bins, &mut |u| {
        Ok(simulate(&plant, u, FS, 0)?.angle)
    })
    .unwrap();
    let worst = estimated
        .iter()
        .zip(&exact)
        .map(|(e, x)| (e - x).norm() / x.norm())
        .fold(0.0f64, f64::max);
    assert!(worst < 1e-6, "worst relative error {worst}");
}

#[test]
fn a_predictor_that_fails_marks_the_edge_of_the_envelope() {
    // A pure gain of 0.01 rad/V that refuses inputs above 2 V, as a model may diverge.
    let mut calls = 0;
    let s = DesignSpec {
        shape: Shape::Holds,
        max_angle: 1.0,
        ..spec()
    };
    let d = design(&s, FS, None, &mut |u| {
        calls += 1;
        if u.iter().any(|v| v.abs() > 2.0) {
            Err(CoreError::Numerical("diverged".into()))
        } else {
            Ok(u.iter().map(|v| 0.01 * v).collect())
        }
    })
    .unwrap();
    assert!(d.peak_u <= 2.0 && d.peak_u > 1.999, "{}", d.peak_u);
    assert!(calls > 10);
}

#[test]
fn bad_settings_are_refused_by_name() {
    let twin = TwinParams::default();
    let cases = [
        (
            DesignSpec {
                band: (0.2, 1250.0),
                ..spec()
            },
            "band",
            "Nyquist",
        ),
        (
            DesignSpec {
                band: (5.0, 1.0),
                ..spec()
            },
            "band",
            "above the lower",
        ),
        (
            DesignSpec {
                band: (0.01, 50.0),
                ..spec()
            },
            "band",
            "one period",
        ),
        (
            DesignSpec {
                fade: 10.0,
                ..spec()
            },
            "fade",
            "half the duration",
        ),
        (
            DesignSpec {
                max_angle: 0.0,
                ..spec()
            },
            "max_angle",
            "positive",
        ),
        (
            DesignSpec {
                u_max: f64::NAN,
                ..spec()
            },
            "u_max",
            "positive",
        ),
        (
            DesignSpec {
                duration: 0.0,
                ..spec()
            },
            "duration",
            "positive",
        ),
        // The twin rests at -0.0026 rad under its bias torque.
        (
            DesignSpec {
                max_angle: 0.001,
                ..spec()
            },
            "max_angle",
            "rests at",
        ),
    ];
    for (s, field, words) in cases {
        let e = on_twin(&twin, &s).unwrap_err().to_string();
        assert!(e.contains(field) && e.contains(words), "{field}: {e}");
    }
}

#[test]
fn the_twin_amplifier_clips_above_2_87_volts() {
    // Va = G (u - Kc I), I = Va / R at rest: 28 V (10.1 + 300) / (300 * 10.1).
    let u = TwinParams::default().unclipped_input().unwrap();
    assert!((u - 28.0 * 310.1 / 3030.0).abs() < 1e-12, "{u}");
    assert_eq!(TwinParams::linear().unclipped_input(), None);
}
