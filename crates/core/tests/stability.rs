//! The stability verdict against models whose stability is known by hand.

use sysid_core::gimbal::{GimbalParams, PhysicsModel};
use sysid_core::narx::{Structure, StructureKind};
use sysid_core::net::{Activation, Topology};
use sysid_core::rng::{gaussian, seeded};
use sysid_core::scaling::MinMax;
use sysid_core::stability::{assess, Verdict};
use sysid_core::{Dataset, Mode, Model, NeuralModel};

const UNIT: MinMax = MinMax {
    min: -1.0,
    max: 1.0,
};

/// A one-hidden-neuron NARX `y(n) = act(sum a_l y(n-l) + b u(n-1))` on unit scaling.
fn narx(output_lags: Vec<usize>, coefficients: &[f64], b: f64, act: Activation) -> Model {
    let s = Structure::new(StructureKind::Narx, vec![1], output_lags, 1, 1).unwrap();
    let topo = Topology::new(s.n_regressors(), &[1], 1, &[act, Activation::Linear]).unwrap();
    let mut params = vec![b];
    params.extend_from_slice(coefficients);
    params.extend([0.0, 1.0, 0.0]);
    NeuralModel::new(s, topo, params, vec![UNIT], vec![UNIT])
        .unwrap()
        .into()
}

/// A record the model itself simulated from white-noise input, plus a little output noise.
fn record_of(model: &Model, n: usize) -> Dataset {
    let mut rng = seeded(3);
    let u: Vec<f64> = (0..n).map(|_| 0.5 * gaussian(&mut rng)).collect();
    let blank = Dataset::siso("input", 100.0, u.clone(), vec![0.0; n]).unwrap();
    let y = model
        .predict(&blank, Mode::FreeRun, 0)
        .unwrap()
        .outputs
        .remove(0);
    let noisy = y.iter().map(|v| v + 1e-3 * gaussian(&mut rng)).collect();
    Dataset::siso("record", 100.0, u, noisy).unwrap()
}

#[test]
fn a_linear_narx_is_stable_with_its_pole_radius_along_the_whole_trajectory() {
    // y(n) = 1.5 y(n-1) - 0.7 y(n-2): a complex pair of modulus sqrt(0.7).
    let model = narx(vec![1, 2], &[1.5, -0.7], 0.1, Activation::Linear);
    let s = assess(&model, &record_of(&model, 2000), 0, false).unwrap();
    assert_eq!(s.verdict, Verdict::Stable, "{:?}", s.reasons);
    let l = s.linearised.unwrap();
    assert!((l.max_modulus - 0.7f64.sqrt()).abs() < 1e-9, "{l:?}");
    assert!((l.median_modulus - 0.7f64.sqrt()).abs() < 1e-9, "{l:?}");
    assert_eq!(l.share_above_one, 0.0);
    let starts = s.starts.unwrap();
    assert_eq!(starts.runs.len(), 7);
    assert!(starts.spread_pct.unwrap() < 0.5, "{starts:?}");
    assert!(s.responses.iter().all(|r| r.bounded), "{:?}", s.responses);
}

#[test]
fn gaps_in_the_output_lags_keep_their_place_in_the_recursion() {
    // y(n) = 0.5 y(n-1) + 0.2 y(n-3): the largest root of z^3 - 0.5 z^2 - 0.2, real.
    let model = narx(vec![1, 3], &[0.5, 0.2], 0.1, Activation::Linear);
    let s = assess(&model, &record_of(&model, 500), 0, false).unwrap();
    let (mut lo, mut hi) = (0.5, 1.0);
    for _ in 0..100 {
        let z: f64 = 0.5 * (lo + hi);
        if z.powi(3) - 0.5 * z * z - 0.2 > 0.0 {
            hi = z;
        } else {
            lo = z;
        }
    }
    let l = s.linearised.unwrap();
    assert!(
        (l.max_modulus - lo).abs() < 1e-9,
        "{} vs {lo}",
        l.max_modulus
    );
}

#[test]
fn a_growing_recursion_is_unstable_and_says_where_it_diverged() {
    let stable = narx(vec![1], &[0.9], 0.1, Activation::Linear);
    let ds = record_of(&stable, 1000);
    let model = narx(vec![1], &[2.0], 0.1, Activation::Linear);
    let s = assess(&model, &ds, 0, false).unwrap();
    assert_eq!(s.verdict, Verdict::Unstable);
    assert!(
        s.reasons.iter().any(|r| r.contains("diverged")),
        "{:?}",
        s.reasons
    );
    assert!(s
        .starts
        .unwrap()
        .runs
        .iter()
        .all(|r| r.diverged_at.is_some()));
    let l = s.linearised.unwrap();
    assert!((l.max_modulus - 2.0).abs() < 1e-9, "{l:?}");
    assert_eq!(l.share_above_one, 1.0);
}

#[test]
fn a_model_whose_free_run_depends_on_its_start_is_unstable_without_diverging() {
    // y(n) = tanh(3 y(n-1)): two stable fixed points near +-0.995, and the initial output's
    // sign picks one. On a record that alternates 0.6, -0.2 the start decides the figure.
    let model = narx(vec![1], &[3.0], 0.0, Activation::Tanh);
    let y: Vec<f64> = (0..400)
        .map(|n| if n % 2 == 0 { 0.6 } else { -0.2 })
        .collect();
    let ds = Dataset::siso("alternating", 100.0, vec![0.0; 400], y).unwrap();
    let s = assess(&model, &ds, 0, false).unwrap();
    assert_eq!(s.verdict, Verdict::Unstable, "{:?}", s.reasons);
    let starts = s.starts.unwrap();
    assert!(starts.runs.iter().all(|r| r.diverged_at.is_none()));
    assert!(starts.spread_pct.unwrap() > 50.0, "{starts:?}");
}

#[test]
fn an_integrator_is_marginal_its_step_response_ramps() {
    let model = narx(vec![1], &[1.0], 0.01, Activation::Linear);
    let s = assess(&model, &record_of(&model, 2000), 0, false).unwrap();
    assert_eq!(s.verdict, Verdict::Marginal, "{:?}", s.reasons);
    let step = s
        .responses
        .iter()
        .find(|r| r.input == "step to the maximum")
        .unwrap();
    assert!(!step.bounded && step.diverged_at.is_none(), "{step:?}");
    assert!((s.linearised.unwrap().max_modulus - 1.0).abs() < 1e-9);
}

#[test]
fn the_physics_model_is_stable_with_a_constant_radius_below_one() {
    let model: Model = Model::Physics(PhysicsModel::new(GimbalParams::thesis_computed()).unwrap());
    let mut rng = seeded(5);
    let u: Vec<f64> = (0..5000)
        .map(|n| if (n / 250) % 2 == 0 { 0.3 } else { -0.3 } + 0.05 * gaussian(&mut rng))
        .collect();
    let blank = Dataset::siso("u", 2500.0, u.clone(), vec![0.0; u.len()]).unwrap();
    let y = model
        .predict(&blank, Mode::FreeRun, 0)
        .unwrap()
        .outputs
        .remove(0);
    let ds = Dataset::siso("steps", 2500.0, u, y).unwrap();
    let s = assess(&model, &ds, 0, false).unwrap();
    assert_eq!(s.verdict, Verdict::Stable, "{:?}", s.reasons);
    // Starting from rest, it reads no initial outputs: that evidence does not apply.
    assert!(s.starts.is_none());
    let l = s.linearised.unwrap();
    assert!(l.max_modulus < 1.0 && l.max_modulus > 0.9, "{l:?}");
    assert!((l.max_modulus - l.median_modulus).abs() < 1e-12, "{l:?}");
    assert!(l.evaluated <= 2000 && l.stride == 3, "{l:?}");
}

#[test]
fn a_network_without_feedback_has_no_recursion() {
    let s = Structure::new(StructureKind::Ftdnn, vec![0, 1], vec![], 1, 1).unwrap();
    let topo = Topology::new(2, &[2], 1, &[Activation::Tanh, Activation::Linear]).unwrap();
    let model: Model = NeuralModel::new(
        s,
        topo,
        vec![0.3, -0.2, 0.1, 0.4, 0.0, 0.1, 1.0, -1.0, 0.0],
        vec![UNIT],
        vec![UNIT],
    )
    .unwrap()
    .into();
    let stable = narx(vec![1], &[0.9], 0.1, Activation::Linear);
    let s = assess(&model, &record_of(&stable, 300), 0, false).unwrap();
    assert!(s.linearised.is_none());
    assert_eq!(s.verdict, Verdict::Stable, "{:?}", s.reasons);
}
