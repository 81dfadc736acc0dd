//! The model predictive controller on learned state models, closed on the twin: it holds
//! the line of sight on a helicopter's base (against the PI designed on the same model),
//! tracks a rate step without offset even on a wrong model, keeps the plan inside the
//! amplifier's range, runs a neural state-space model as well as the hybrid, and its
//! sensitivities are the derivatives of its own rollout.

use sysid_core::control::{
    self, closed_loop, ControllerState, DesignSpec, LoopRun, LoopSpec, ModelMpc, Mpc, MpcSettings,
    Notch, Plant, Regulator,
};
use sysid_core::gimbal::base_motion::helicopter;
use sysid_core::gimbal::{GimbalParams, PhysicsModel, TwinParams};
use sysid_core::narx::{Structure, StructureKind};
use sysid_core::net::{Activation, Topology};
use sysid_core::scaling::MinMax;
use sysid_core::ssm::StateModel;
use sysid_core::{Model, NeuralModel};

mod common;
#[path = "../benches/common/physics_nss.rs"]
mod physics_nss;

use common::{rel_err, twin_hybrid, GIMBAL_FS as FS};

/// The amplifier's input held at zero: the open loop.
struct Open;

impl Regulator for Open {
    fn fs(&self) -> f64 {
        FS
    }
    fn control(&mut self, _r: f64, _y: f64) -> f64 {
        0.0
    }
}

fn run(base: &[f64], command: &[f64], regulator: &mut dyn Regulator) -> LoopRun {
    closed_loop(
        &LoopSpec {
            twin: &TwinParams::default(),
            base_rate: base,
            command,
            injection: &[],
            seed: 4,
        },
        regulator,
    )
    .unwrap()
}

fn figures(name: &str, run: &LoopRun) {
    println!(
        "{name:<34} jitter {:8.2} urad   rate error {:.4} mrad/s   saturated {:.1} %",
        run.jitter_rad * 1e6,
        run.rate_error_rms * 1e3,
        100.0 * run.saturation_share
    );
}

fn largest(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m: f64, x| m.max(x.abs()))
}

#[test]
fn the_mpc_on_the_twin_trained_hybrid_holds_the_line_of_sight_on_a_helicopter() {
    let model = twin_hybrid();
    let Model::Hybrid(hybrid) = &model else {
        unreachable!("twin_hybrid trains a hybrid")
    };
    let base = helicopter(4.0, FS, 2).unwrap();
    let plant = Plant::of(&model, FS).unwrap();
    let pi = control::design(&plant, &DesignSpec::default()).unwrap();
    let notched = control::design(
        &plant,
        &DesignSpec {
            notch: Notch::Auto,
            ..DesignSpec::default()
        },
    )
    .unwrap();
    let settings = MpcSettings::default();
    let mut mpc = Mpc::hybrid(hybrid, FS, &settings).unwrap();
    let open = run(&base, &[], &mut Open);
    let with_pi = run(&base, &[], &mut ControllerState::new(&pi.controller));
    let with_notched = run(&base, &[], &mut ControllerState::new(&notched.controller));
    let with_mpc = run(&base, &[], &mut mpc);
    println!("helicopter base, 4 s, seed 2, on the default twin:");
    figures("open loop", &open);
    figures(
        &format!("PI ({:.1} Hz crossover)", pi.margins.crossover_hz),
        &with_pi,
    );
    figures(
        &format!("PI + notch ({:.1} Hz)", notched.margins.crossover_hz),
        &with_notched,
    );
    figures("MPC (default settings)", &with_mpc);
    assert_eq!(mpc.failures(), 0);
    assert_eq!(with_mpc.saturation_share, 0.0);
    assert!(largest(&with_mpc.control) <= settings.input_limit);
    // It stabilises: the line of sight holds a hundredth of what it rides open loop.
    assert!(
        with_mpc.jitter_rad < 0.01 * open.jitter_rad,
        "{} vs {}",
        with_mpc.jitter_rad,
        open.jitter_rad
    );
    // Over seven base seeds its jitter was 0.13 to 0.20 of the plain PI's, whose crossover
    // the gyro's resonance holds down: a wide margin.
    assert!(
        with_mpc.jitter_rad < 0.5 * with_pi.jitter_rad,
        "{} vs {}",
        with_mpc.jitter_rad,
        with_pi.jitter_rad
    );
    assert!(with_mpc.rate_error_rms < with_pi.rate_error_rms);
}

/// A 0.02 rad/s step held 1 s from 0.5 s, then zero: the mean inertial rate over the last
/// 0.4 s of the step.
fn step_tracked(regulator: &mut dyn Regulator) -> (f64, LoopRun) {
    let (on, off) = (1250, 3750);
    let command: Vec<f64> = (0..5000)
        .map(|i| if (on..off).contains(&i) { 0.02 } else { 0.0 })
        .collect();
    let run = run(&[], &command, regulator);
    let held = &run.inertial_rate[off - 1000..off];
    (held.iter().sum::<f64>() / held.len() as f64, run)
}

#[test]
fn a_rate_step_is_tracked_without_offset_even_on_a_wrong_model() {
    // The twin-trained hybrid, and the thesis's hand-tuned physics (inertia 24 % and
    // spring 13 % high, damping 4.5 times): the disturbance estimate takes up the error.
    let hand = Model::Physics(PhysicsModel::new(GimbalParams::thesis_hand_tuned()).unwrap());
    for (name, model) in [
        ("twin-trained hybrid", twin_hybrid()),
        ("hand-tuned physics", hand),
    ] {
        let mut mpc = ModelMpc::of(&model, FS, &MpcSettings::default()).unwrap();
        let (held, run) = step_tracked(&mut mpc);
        let pi = control::design(&Plant::of(&model, FS).unwrap(), &DesignSpec::default()).unwrap();
        let (pi_held, _) = step_tracked(&mut ControllerState::new(&pi.controller));
        println!(
            "{name}: 0.02 rad/s step held at {held:.5} rad/s by the MPC, {pi_held:.5} by the PI"
        );
        assert_eq!(mpc.failures(), 0);
        assert!((held / 0.02 - 1.0).abs() < 0.01, "{name}: {held}");
        // And back to rest after it.
        let after = &run.inertial_rate[4500..];
        assert!(largest(after) < 2e-3, "{name}: {}", largest(after));
    }
}

#[test]
fn the_plan_never_asks_for_more_than_the_limit() {
    // 1 rad/s for 40 ms wants some 12 V; the plan is clipped at the limit, and the loop comes
    // back to rest.
    let Model::Hybrid(hybrid) = twin_hybrid() else {
        unreachable!("twin_hybrid trains a hybrid")
    };
    for limit in [TwinParams::default().unclipped_input().unwrap(), 1.0] {
        let settings = MpcSettings {
            input_limit: limit,
            ..MpcSettings::default()
        };
        let mut mpc = Mpc::hybrid(&hybrid, FS, &settings).unwrap();
        let command: Vec<f64> = (0..5000)
            .map(|i| if (1250..1350).contains(&i) { 1.0 } else { 0.0 })
            .collect();
        let run = run(&[], &command, &mut mpc);
        let peak = largest(&run.control);
        println!(
            "limit {limit:.3} V: peak input {peak:.3} V, peak rate {:.3} rad/s",
            largest(&run.inertial_rate)
        );
        assert_eq!(mpc.failures(), 0);
        assert!(peak <= limit, "{peak} > {limit}");
        assert!(
            (peak - limit).abs() < 1e-12,
            "the step should use all of it"
        );
        assert_eq!(run.saturation_share, 0.0);
        assert!(largest(&run.inertial_rate[4000..]) < 2e-3);
    }
}

#[test]
fn a_neural_state_space_model_closes_the_loop_too() {
    // The physics model as a neural state-space model (scaled units, a small residual and an
    // output network): its scaling, fixed point and networks on the controller's path.
    let model = Model::NeuralSs(physics_nss::physics_nss(FS, 1e-5, 8));
    let base = helicopter(2.0, FS, 2).unwrap();
    let mut mpc = ModelMpc::of(&model, FS, &MpcSettings::default()).unwrap();
    let open = run(&base, &[], &mut Open);
    let closed = run(&base, &[], &mut mpc);
    figures("open loop (2 s)", &open);
    figures("MPC on the neural-ss (2 s)", &closed);
    assert_eq!(mpc.failures(), 0);
    assert_eq!(closed.saturation_share, 0.0);
    assert!(closed.jitter_rad < 0.05 * open.jitter_rad);
}

/// Central differences of the rollout, a column per block, against `predict`'s.
fn check_sensitivities<M: StateModel>(name: &str, mpc: &mut Mpc<M>) {
    let n = mpc.settings().horizon;
    // Somewhere off rest: half a second on the helicopter's base.
    run(&helicopter(0.5, FS, 2).unwrap(), &[], mpc);
    let plan: Vec<f64> = (0..n).map(|k| 0.3 * (k as f64 * 0.2).sin()).collect();
    let (y, g) = mpc.predict(&plan).unwrap();
    let (y, g) = (y.to_vec(), g.to_vec());
    assert!(y.iter().all(|v| v.is_finite()));
    let starts = mpc.block_starts().to_vec();
    let moves = starts.len() - 1;
    let h = 1e-5;
    for j in 0..moves {
        let moved = |by: f64| {
            let mut p = plan.clone();
            p[starts[j]..starts[j + 1]]
                .iter_mut()
                .for_each(|u| *u += by);
            p
        };
        let up = mpc.predict(&moved(h)).unwrap().0.to_vec();
        let down = mpc.predict(&moved(-h)).unwrap().0.to_vec();
        let fd: Vec<f64> = up
            .iter()
            .zip(&down)
            .map(|(a, b)| (a - b) / (2.0 * h))
            .collect();
        let exact: Vec<f64> = (0..n).map(|k| g[k * moves + j]).collect();
        let e = rel_err(&exact, &fd);
        println!("{name}: block {j}, relative error {e:.2e}");
        assert!(e < 1e-6, "{name}: block {j}: {e}");
    }
}

#[test]
fn the_sensitivities_are_the_derivatives_of_the_rollout() {
    let Model::Hybrid(hybrid) = twin_hybrid() else {
        unreachable!("twin_hybrid trains a hybrid")
    };
    let settings = MpcSettings::default();
    check_sensitivities("hybrid", &mut Mpc::hybrid(&hybrid, FS, &settings).unwrap());
    // A residual large enough that the networks shape the Jacobians.
    let nss = physics_nss::physics_nss(FS, 1e-3, 3);
    check_sensitivities(
        "neural-ss",
        &mut Mpc::neural_ss(&nss, FS, &settings).unwrap(),
    );
}

#[test]
fn bad_settings_and_models_are_refused_in_words() {
    let good = MpcSettings::default();
    good.check().unwrap();
    let cases = [
        (MpcSettings { horizon: 0, ..good }, "horizon"),
        (
            MpcSettings {
                horizon: 1_000_000,
                ..good
            },
            "horizon",
        ),
        (MpcSettings { moves: 0, ..good }, "moves"),
        (
            MpcSettings {
                moves: good.horizon + 1,
                ..good
            },
            "moves",
        ),
        (
            MpcSettings {
                move_weight: -1.0,
                ..good
            },
            "move-weight",
        ),
        (
            MpcSettings {
                move_weight: f64::NAN,
                ..good
            },
            "move-weight",
        ),
        (
            MpcSettings {
                input_limit: 0.0,
                ..good
            },
            "input-limit",
        ),
        (
            MpcSettings {
                input_limit: f64::INFINITY,
                ..good
            },
            "input-limit",
        ),
        (
            MpcSettings {
                noise_rms: -1e-3,
                ..good
            },
            "noise-rms",
        ),
        (
            MpcSettings {
                disturbance_rms: 0.0,
                ..good
            },
            "disturbance-rms",
        ),
    ];
    let physics = Model::Physics(PhysicsModel::new(GimbalParams::thesis_computed()).unwrap());
    for (settings, field) in cases {
        let e = settings.check().unwrap_err().to_string();
        assert!(e.contains(field), "{settings:?}: {e}");
        // The constructors check them too.
        let e = ModelMpc::of(&physics, FS, &settings)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains(field), "{e}");
    }
    // A NARX network has no state to estimate.
    let unit = MinMax {
        min: -1.0,
        max: 1.0,
    };
    let narx = NeuralModel::new(
        Structure::new(StructureKind::Narx, vec![1], vec![1], 1, 1).unwrap(),
        Topology::new(2, &[], 1, &[Activation::Linear]).unwrap(),
        vec![0.1, 0.5, 0.0],
        vec![unit],
        vec![unit],
    )
    .unwrap();
    let e = ModelMpc::of(&Model::Neural(narx), FS, &good)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("state model"), "{e}");
    // A plan of the wrong length.
    let ModelMpc::Hybrid(mut mpc) = ModelMpc::of(&physics, FS, &good).unwrap() else {
        unreachable!("the physics model runs as the hybrid")
    };
    let e = mpc.predict(&[0.0; 3]).unwrap_err().to_string();
    assert!(e.contains("plan"), "{e}");
}
