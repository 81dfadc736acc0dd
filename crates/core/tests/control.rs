//! The rate loop designed on a model and judged on the twin: the margins a PI controller
//! designed on the hybrid is predicted to have are the margins measured on the twin by an
//! injected excitation; the loop on a helicopter's moving base rejects its motion.

use sysid_core::control::{
    self, closed_loop, measured_margins, Controller, ControllerSpec, ControllerState, DesignPlant,
    DesignSpec, LoopSpec, Notch, Plant, Shape, Structure,
};
use sysid_core::gimbal::base_motion::helicopter;
use sysid_core::gimbal::{GimbalParams, PhysicsModel, TwinParams};
use sysid_core::optim::Control;
use sysid_core::signal::{HoldSpacing, RandomSteps, SignalSpec};
use sysid_core::train::{fit, Settings};
use sysid_core::{Dataset, Model};

mod common;

use common::{twin_hybrid, GIMBAL_FS as FS};

#[test]
fn the_hybrid_designed_pi_has_on_the_twin_the_margins_its_design_predicted() {
    let twin = TwinParams::default();
    let plant = Plant::of(&twin_hybrid(), FS).unwrap();
    // The highest crossover keeping 45 degrees and 6 dB, and a fixed 4 Hz one.
    for spec in [
        DesignSpec::default(),
        DesignSpec {
            crossover_hz: Some(4.0),
            ..DesignSpec::default()
        },
    ] {
        let d = control::design(&plant, &spec).unwrap();
        assert!(d.pole_radius.unwrap() < 1.0);
        assert!(
            (d.margins.phase_margin_deg - 45.0).abs() < 0.5,
            "{:?}",
            d.margins
        );
        assert!(d.margins.gain_margin_db >= 6.0, "{:?}", d.margins);
        let near = (d.margins.crossover_hz, d.margins.phase_crossover_hz);
        let m = measured_margins(&twin, &mut ControllerState::new(&d.controller), near, 3).unwrap();
        assert!(
            (m.phase_margin_deg - d.margins.phase_margin_deg).abs() < 3.0,
            "phase margin: predicted {:?}, measured {:?}",
            d.margins,
            m
        );
        assert!(
            (m.gain_margin_db - d.margins.gain_margin_db).abs() < 1.0,
            "gain margin: predicted {:?}, measured {:?}",
            d.margins,
            m
        );
        assert!((m.crossover_hz / d.margins.crossover_hz - 1.0).abs() < 0.02);
    }
}

#[test]
fn the_loop_holds_the_line_of_sight_on_a_helicopter() {
    let twin = TwinParams::default();
    let physics = Model::Physics(PhysicsModel::new(GimbalParams::thesis_computed()).unwrap());
    let d = control::design(&Plant::of(&physics, FS).unwrap(), &DesignSpec::default()).unwrap();
    let base = helicopter(4.0, FS, 2).unwrap();
    let run = |c: &Controller| {
        closed_loop(
            &LoopSpec {
                twin: &twin,
                base_rate: &base,
                command: &[],
                injection: &[],
                seed: 4,
            },
            &mut ControllerState::new(c),
        )
        .unwrap()
    };
    let closed = run(&d.controller);
    let open = run(&d.controller.with_gain(0.0));
    // Without control the gimbal rides the base through its spring; with it the inertial
    // rate and the line of sight hold still (the 1.8 Hz resonance the spring makes, which
    // the helicopter's broadband excites, is what the loop's high gain there removes).
    let base_rms = (base.iter().map(|w| w * w).sum::<f64>() / base.len() as f64).sqrt();
    assert!(
        closed.rate_error_rms < 0.2 * base_rms,
        "{} vs {base_rms}",
        closed.rate_error_rms
    );
    assert!(
        closed.jitter_rad < 0.2 * open.jitter_rad,
        "{} vs {}",
        closed.jitter_rad,
        open.jitter_rad
    );
    assert_eq!(closed.saturation_share, 0.0);
}

#[test]
fn designs_the_loop_cannot_hold_are_refused_in_words() {
    let physics = Model::Physics(PhysicsModel::new(GimbalParams::thesis_computed()).unwrap());
    let plant = Plant::of(&physics, FS).unwrap();
    for (spec, words) in [
        (Some(30.0), 45.0, "unstable"),
        (Some(2000.0), 45.0, "Nyquist"),
        (None, 0.0, "phase-margin"),
        (None, 95.0, "phase-margin"),
    ]
    .map(|(fc, pm, w)| {
        (
            DesignSpec {
                crossover_hz: fc,
                phase_margin_deg: pm,
                ..DesignSpec::default()
            },
            w,
        )
    }) {
        let e = control::design(&plant, &spec).unwrap_err().to_string();
        assert!(e.contains(words), "{spec:?}: {e}");
    }
}

#[test]
fn a_linear_network_linearises_to_itself() {
    use sysid_core::narx::{StructureKind, TrainSettings};
    use sysid_core::net::Activation;
    use sysid_core::Mode;
    // An ARX model with a direct input term, trained on a known ARX system.
    let u = SignalSpec::RandomSteps(RandomSteps {
        min: -1.0,
        max: 1.0,
        min_hold: 0.001,
        max_hold: 0.01,
        hold_spacing: HoldSpacing::Log,
        duration: 0.4,
    })
    .generate(FS, 3)
    .unwrap();
    let mut y = vec![0.0; u.len()];
    for n in 2..u.len() {
        y[n] = 1.5 * y[n - 1] - 0.7 * y[n - 2] + 0.2 * u[n] + 0.3 * u[n - 1] + 0.01;
    }
    let ds = Dataset::siso("arx", FS, u, y).unwrap();
    let mut s = TrainSettings::thesis(StructureKind::NarxSp, 1, vec![0, 1], vec![1, 2]);
    s.hidden = vec![];
    s.activations = vec![Activation::Linear];
    s.stop.epochs = 3;
    let checked = Settings::Narx(s).check(1, 1).unwrap();
    let model = fit(&checked, &[&ds], &[], &mut |_| Control::Continue)
        .unwrap()
        .model;
    let plant = Plant::of(&model, FS).unwrap();
    // Its impulse response: the free run with an impulse less the free run without.
    let n = 400;
    let at = 50;
    let impulse: Vec<f64> = (0..n).map(|i| f64::from(u8::from(i == at))).collect();
    let free = |u: Vec<f64>| {
        let ds = Dataset::siso("i", FS, u, vec![0.0; n]).unwrap();
        model.predict(&ds, Mode::FreeRun, 0).unwrap().outputs[0].clone()
    };
    let (with, without) = (free(impulse), free(vec![0.0; n]));
    let mut x = vec![0.0; plant.b.len()];
    for k in 0..n - at {
        let u = f64::from(u8::from(k == 0));
        let y: f64 = plant.c.iter().zip(&x).map(|(c, x)| c * x).sum::<f64>() + plant.d * u;
        let model_y = with[at + k] - without[at + k];
        assert!(
            (y - model_y).abs() < 1e-9 * (1.0 + model_y.abs()),
            "sample {k}: {y} vs {model_y}"
        );
        let nx = plant.b.len();
        x = (0..nx)
            .map(|i| (0..nx).map(|j| plant.a[i * nx + j] * x[j]).sum::<f64>() + plant.b[i] * u)
            .collect();
    }
}

/// Every structure, with and without a notch, on the twin-trained hybrid at 7 Hz.
fn controllers() -> Vec<Controller> {
    let mut out = Vec::new();
    for structure in [Structure::Pi, Structure::Pid, Structure::LeadLag] {
        for notch_hz in [None, Some(99.0)] {
            out.push(
                Controller::new(ControllerSpec {
                    structure,
                    shape: Shape {
                        corner_hz: 3.0,
                        lead_deg: if structure.has_lead() { 40.0 } else { 0.0 },
                        centre_hz: 20.0,
                        notch_hz,
                    },
                    gain: 2.5,
                    fs: FS,
                })
                .unwrap(),
            );
        }
    }
    out
}

#[test]
fn a_running_controller_has_the_response_it_reports() {
    // A sine through the running controller, over whole periods after its transients:
    // an integrator's offset does not reach a line above DC.
    for c in controllers() {
        for f in [0.5, 7.0, 60.0, 99.0, 400.0] {
            let (settle, n) = (25_000, 25_000);
            let mut state = ControllerState::new(&c);
            let w = std::f64::consts::TAU * f / FS;
            let (mut e_line, mut u_line) = (faer::c64::new(0.0, 0.0), faer::c64::new(0.0, 0.0));
            for i in 0..settle + n {
                let e = (w * i as f64).sin();
                let u = state.step(e);
                if i >= settle {
                    let q = faer::c64::from_polar(1.0, -w * i as f64);
                    e_line += q * e;
                    u_line += q * u;
                }
            }
            let (measured, reported) = (u_line / e_line, c.response(f));
            assert!(
                (measured - reported).norm() < 1e-6 * reported.norm(),
                "{:?} at {f} Hz: {measured} vs {reported}",
                c.spec()
            );
        }
    }
}

#[test]
fn the_closed_loop_poles_reach_the_unit_circle_at_the_gain_margin() {
    // The state-space realisation the pole check uses, against the margins read off the
    // response: raising the gain by the gain margin puts a pole on the unit circle.
    let plant = Plant::of(&twin_hybrid(), FS).unwrap();
    for spec in [
        DesignSpec::default(),
        DesignSpec {
            structure: Structure::Pid,
            notch: Notch::Auto,
            ..DesignSpec::default()
        },
        DesignSpec {
            structure: Structure::LeadLag,
            ..DesignSpec::default()
        },
    ] {
        let d = control::design(&plant, &spec).unwrap();
        let g = d.controller.spec().gain;
        let at = |db: f64| {
            plant
                .closed_loop_radius(&d.controller.with_gain(g * 10f64.powf(db / 20.0)))
                .unwrap()
        };
        let gm = d.margins.gain_margin_db;
        assert!(
            at(gm - 0.05) < 1.0 && at(gm + 0.05) > 1.0,
            "{spec:?}: {:?}",
            d.margins
        );
    }
}

#[test]
fn pid_parallel_gains_are_the_continuous_controller() {
    let c = &controllers()[2];
    let [kp, ki, kd, tf] = c.parallel_gains().unwrap();
    for f in [0.2, 1.0, 3.0] {
        let s = faer::c64::new(0.0, std::f64::consts::TAU * f);
        let one = faer::c64::new(1.0, 0.0);
        let continuous = one * kp + one * ki / s + s * kd / (s * tf + one);
        let discrete = c.response(f);
        // Tustin's rule prewarped at 20 Hz scales the integrator by
        // 1 + (w0 Ts)^2 / 12 = 1 + 2e-4 far below it.
        assert!(
            (continuous - discrete).norm() < 5e-4 * continuous.norm(),
            "{f} Hz: {continuous} vs {discrete}"
        );
    }
}

#[test]
fn a_notch_at_the_gyro_resonance_raises_the_crossover_and_the_twin_confirms_the_margins() {
    let twin = TwinParams::default();
    let model = twin_hybrid();
    let plant = Plant::of(&model, FS).unwrap();
    let plain = control::design(&plant, &DesignSpec::default()).unwrap();
    for structure in [Structure::Pi, Structure::Pid] {
        let d = control::design(
            &plant,
            &DesignSpec {
                structure,
                notch: Notch::Auto,
                ..DesignSpec::default()
            },
        )
        .unwrap();
        let notch = d.controller.spec().shape.notch_hz.unwrap();
        assert!((notch - 100.0).abs() < 2.0, "notch at {notch} Hz");
        assert!(d.margins.crossover_hz > 5.0 * plain.margins.crossover_hz);
        let near = (d.margins.crossover_hz, d.margins.phase_crossover_hz);
        let m = measured_margins(&twin, &mut ControllerState::new(&d.controller), near, 3).unwrap();
        // Above 100 Hz the hybrid knows the twin less well than at 7 Hz: the gain margin
        // (read near 160 Hz for the PID) is predicted within 1.5 dB, not 1.
        assert!(
            (m.phase_margin_deg - d.margins.phase_margin_deg).abs() < 3.0
                && (m.gain_margin_db - d.margins.gain_margin_db).abs() < 1.5,
            "{structure:?}: predicted {:?}, measured {m:?}",
            d.margins
        );
    }
}

#[test]
fn a_simulated_response_is_the_linearisation_for_a_linear_model_and_a_small_signal() {
    use sysid_core::control::FrequencyData;
    let physics = Model::Physics(PhysicsModel::new(GimbalParams::thesis_computed()).unwrap());
    // A neural state-space model with a network residual (its output weights drawn), at a
    // small amplitude.
    let mut nss = common::nss_teacher(true);
    let mut p = nss.params().to_vec();
    let mut rng = sysid_core::rng::seeded(4);
    let linear = sysid_core::ssm::NeuralSs::linear_len(2, 1, 1, 2);
    p[linear..]
        .iter_mut()
        .for_each(|v| *v += 0.02 * sysid_core::rng::gaussian(&mut rng));
    nss = nss.with_params(p).unwrap();
    // Above the spring mode at 1.8 Hz (0.02 Hz wide, it falls between the 0.125 Hz lines)
    // and below where |G| is 70 dB under its peak and what is left of the start-up
    // transient's leakage shows.
    for (model, rms, fs, band) in [
        (physics, 0.05, FS, [3.0, 300.0]),
        (Model::NeuralSs(nss), 1e-4, 100.0, [0.5, 45.0]),
    ] {
        let linear = Plant::of(&model, fs).unwrap();
        let simulated = FrequencyData::simulated(&model, fs, rms, 1).unwrap();
        let mut f = band[0];
        while f < band[1] {
            let (a, b) = (linear.response(f), simulated.response(f));
            let db = 20.0 * (b.norm() / a.norm()).log10();
            let deg = (b / a).arg().to_degrees();
            // What is left is the interpolation between lines 1.5 % apart.
            assert!(
                db.abs() < 0.25 && deg.abs() < 1.0,
                "{f} Hz: {db} dB, {deg} deg"
            );
            f *= 1.3;
        }
    }
}
