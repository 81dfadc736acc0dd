//! The rate loop designed on a model and judged on the twin: the margins a PI controller
//! designed on the hybrid is predicted to have are the margins measured on the twin by an
//! injected excitation; the loop on a helicopter's moving base rejects its motion.

use sysid_core::control::{self, closed_loop, measured_margins, DesignSpec, LoopSpec, Plant};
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
        assert!(d.pole_radius < 1.0);
        assert!(
            (d.margins.phase_margin_deg - 45.0).abs() < 0.5,
            "{:?}",
            d.margins
        );
        assert!(d.margins.gain_margin_db >= 6.0, "{:?}", d.margins);
        let near = (d.margins.crossover_hz, d.margins.phase_crossover_hz);
        let m = measured_margins(&twin, d.pi, near, 3).unwrap();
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
    let run = |pi| {
        closed_loop(&LoopSpec {
            twin: &twin,
            pi,
            base_rate: &base,
            command: &[],
            injection: &[],
            seed: 4,
        })
        .unwrap()
    };
    let closed = run(d.pi);
    let open = run(control::Pi {
        kp: 0.0,
        ki: 0.0,
        fs: FS,
    });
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
