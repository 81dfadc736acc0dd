//! Free-run training: the recurrent Jacobian, and learning a simulator.

mod common;

use common::{normal_from_columns, rel_err};
use rand::RngExt;
use sysid_core::narx::{self, FreeRun, FreeRunStart, TrainMode, TrainSettings};
use sysid_core::narx::{Structure, StructureKind};
use sysid_core::net::{forward, Activation, Topology};
use sysid_core::optim::{self, Algorithm, Control, Damping, LeastSquares, LmSettings, StopRules};
use sysid_core::rng::seeded;
use sysid_core::{CoreError, Dataset, Mode};

fn structure() -> Structure {
    Structure::new(StructureKind::Narx, vec![0, 1], vec![1, 2], 1, 1).unwrap()
}

/// A stable teacher: y(n) = 0.3 tanh-net + 1.2 y(n-1) - 0.5 y(n-2), run from rest.
fn teacher(u: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; u.len()];
    for n in 2..u.len() {
        y[n] = 1.2 * y[n - 1] - 0.5 * y[n - 2]
            + 0.3 * (u[n] + 0.5 * u[n - 1]).tanh()
            + 0.05 * u[n - 1] * y[n - 1];
    }
    y
}

fn uniform(n: usize, seed: u64) -> Vec<f64> {
    let mut rng = seeded(seed);
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

#[test]
fn recurrent_jacobian_matches_finite_differences() {
    let s = structure();
    for act in [Activation::Tanh, Activation::Logsig] {
        let topo = Topology::new(s.n_regressors(), &[3], 1, &[act, Activation::Linear]).unwrap();
        let u = uniform(200, 1);
        let y = teacher(&u);
        let params: Vec<f64> = topo
            .init_params(&mut seeded(2))
            .iter()
            .map(|w| 0.3 * w)
            .collect();
        let problem =
            FreeRun::new(&s, topo.clone(), vec![(vec![u.clone()], vec![y.clone()])]).unwrap();
        let p = topo.n_params();
        let (mut jtj, mut jte) = (vec![0.0; p * p], vec![0.0; p]);
        let sse = problem.normal_equations(&params, &mut jtj, &mut jte);
        assert!(sse.is_finite());
        assert!((sse - problem.sse(&params)).abs() <= 1e-12 * sse);
        // The simulated outputs by hand, then their derivatives by central differences.
        let simulate = |w: &[f64]| -> Vec<f64> {
            let mut sim = y[..2].to_vec();
            let mut x = vec![0.0; s.n_regressors()];
            let mut acts = vec![0.0; topo.n_neurons()];
            for n in 2..u.len() {
                s.regressor(&[&u], &[&sim], n, &mut x);
                forward(&topo, w, &x, &mut acts);
                sim.push(acts[topo.n_neurons() - 1]);
            }
            sim[2..].to_vec()
        };
        let base = simulate(&params);
        let cols: Vec<Vec<f64>> = (0..p)
            .map(|i| {
                let h = 1e-6;
                let mut w = params.clone();
                w[i] += h;
                let up = simulate(&w);
                w[i] -= 2.0 * h;
                let down = simulate(&w);
                up.iter()
                    .zip(&down)
                    .map(|(a, b)| (a - b) / (2.0 * h))
                    .collect()
            })
            .collect();
        let e: Vec<f64> = base.iter().zip(&y[2..]).map(|(s, t)| t - s).collect();
        let (jtj_fd, jte_fd) = normal_from_columns(&cols, &e);
        let rel = rel_err;
        assert!(
            rel(&jte, &jte_fd) < 1e-6,
            "{act:?} J^T e: {:e}",
            rel(&jte, &jte_fd)
        );
        assert!(
            rel(&jtj, &jtj_fd) < 1e-6,
            "{act:?} J^T J: {:e}",
            rel(&jtj, &jtj_fd)
        );
    }
}

#[test]
fn teacher_student_in_free_run_mode() {
    // The teacher of the one-step test (tests/training.rs): a randomly weighted narx net
    // (2 tanh hidden, 2+2 delays) run from rest, so the student can match it exactly.
    let s = Structure::new(StructureKind::Narx, vec![0, 1, 2], vec![1, 2], 1, 1).unwrap();
    let topo = Topology::new(
        s.n_regressors(),
        &[2],
        1,
        &[Activation::Tanh, Activation::Linear],
    )
    .unwrap();
    let mut rng = seeded(2024);
    let w: Vec<f64> = (0..topo.n_params())
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let mut urng = seeded(5);
    let u: Vec<f64> = (0..2000).map(|_| urng.random_range(-1.0..1.0)).collect();
    let mut y = vec![0.0; u.len()];
    let mut x = vec![0.0; s.n_regressors()];
    let mut acts = vec![0.0; topo.n_neurons()];
    for n in 2..u.len() {
        s.regressor(&[&u], &[&y], n, &mut x);
        forward(&topo, &w, &x, &mut acts);
        y[n] = acts[2];
    }
    // Levenberg-Marquardt on the simulation error alone, from Nguyen-Widrow starts: the
    // recurrent Jacobian has to do all the work (the data are already in [-1.5, 1.5]).
    let problem = FreeRun::new(&s, topo.clone(), vec![(vec![u.clone()], vec![y.clone()])]).unwrap();
    let rules = StopRules {
        epochs: 200,
        goal: 1e-14,
        min_grad: 0.0,
        ..StopRules::default()
    };
    let mut reached = 0;
    for seed in [1, 2, 3] {
        let init = topo.init_params(&mut seeded(seed));
        let out = optim::run(
            &problem,
            init,
            &Algorithm::Lm(LmSettings::default()),
            &rules,
            &mut |_| Control::Continue,
        )
        .unwrap();
        let mse = out.record.last().unwrap().mse;
        eprintln!(
            "seed {seed}: {} free-run epochs, {:?}, simulation MSE {mse:e}",
            out.record.len() - 1,
            out.stop
        );
        if mse < 1e-12 {
            reached += 1;
        }
    }
    assert!(
        reached >= 2,
        "only {reached} of 3 seeds reached free-run MSE 1e-12"
    );
    // Through `train` (one-step start, then free run) the simulator is exact too.
    let ds = Dataset::siso("teacher", 1.0, u, y).unwrap();
    let mut settings = TrainSettings::thesis(StructureKind::Narx, 2, vec![0, 1, 2], vec![1, 2]);
    settings.mode = TrainMode::FreeRun;
    settings.stop = rules;
    let out = narx::fit(&settings.check(1, 1).unwrap(), &[&ds], &[], &mut |_| {
        Control::Continue
    })
    .unwrap();
    assert_eq!(out.trials[0].phases[0].label, "one-step");
    assert!(out.model.evaluate(&ds, Mode::FreeRun, 0).unwrap()[0].r2 > 0.999999);
}

#[test]
fn free_run_training_beats_one_step_training_in_simulation_with_output_noise() {
    let u = uniform(3000, 9);
    let clean = teacher(&u);
    let mut rng = seeded(10);
    let y: Vec<f64> = clean
        .iter()
        .map(|v| v + 0.05 * sysid_core::rng::gaussian(&mut rng))
        .collect();
    let ds = Dataset::siso("noisy", 1.0, u.clone(), y).unwrap();
    let truth = Dataset::siso("clean", 1.0, u, clean).unwrap();
    let mut settings = TrainSettings::thesis(StructureKind::Narx, 4, vec![0, 1], vec![1, 2]);
    settings.stop.epochs = 100;
    let one = narx::fit(&settings.check(1, 1).unwrap(), &[&ds], &[], &mut |_| {
        Control::Continue
    })
    .unwrap();
    settings.mode = TrainMode::FreeRun;
    let free = narx::fit(&settings.check(1, 1).unwrap(), &[&ds], &[], &mut |_| {
        Control::Continue
    })
    .unwrap();
    let score = |m: &sysid_core::NeuralModel| {
        m.evaluate(&truth, Mode::FreeRun, 0)
            .map(|v| v[0].mse)
            .unwrap_or(f64::INFINITY)
    };
    let (a, b) = (score(&one.model), score(&free.model));
    eprintln!("simulation MSE against the noise-free truth: one-step trained {a:e}, free-run trained {b:e}");
    assert!(b < a, "free-run {b:e} vs one-step {a:e}");
}

#[test]
fn an_unstable_model_is_reported_as_diverged_never_as_nan() {
    use sysid_core::scaling::MinMax;
    use sysid_core::NeuralModel;
    // y(n) = 2 y(n-1): a pole at 2.
    let s = Structure::new(StructureKind::Narx, vec![0], vec![1], 1, 1).unwrap();
    let topo = Topology::new(2, &[1], 1, &[Activation::Linear, Activation::Linear]).unwrap();
    let unit = MinMax {
        min: -1.0,
        max: 1.0,
    };
    let model = NeuralModel::new(
        s.clone(),
        topo.clone(),
        vec![0.0, 2.0, 0.0, 1.0, 0.0],
        vec![unit],
        vec![unit],
    )
    .unwrap();
    let ds = Dataset::siso("unstable", 1.0, vec![0.0; 100], vec![0.5; 100]).unwrap();
    let e = model.predict(&ds, Mode::FreeRun, 0).unwrap_err();
    assert!(e.to_string().contains("diverged at sample 11"), "{e}");
    // y(n) = 0.5 2^n leaves 1e3 times the training range at n = 11; what came before is kept.
    let CoreError::Diverged { sample, partial } = e else {
        panic!("not a divergence: {e}");
    };
    assert_eq!(sample, 11);
    assert_eq!(partial.first, 1);
    let expected: Vec<f64> = (0..11).map(|n| 0.5 * 2f64.powi(n)).collect();
    assert_eq!(partial.outputs[0].len(), 11);
    for (n, (got, want)) in partial.outputs[0].iter().zip(&expected).enumerate().skip(1) {
        assert!(
            (got - want).abs() < 1e-9 * want,
            "sample {n}: {got} vs {want}"
        );
    }
    assert!(model.predict(&ds, Mode::OneStep, 0).is_ok());
    // In training, a diverging simulation is an infinite error, which LM rejects.
    let problem =
        FreeRun::new(&s, topo, vec![(vec![vec![0.0; 100]], vec![vec![0.5; 100]])]).unwrap();
    assert_eq!(problem.sse(&[0.0, 2.0, 0.0, 1.0, 0.0]), f64::INFINITY);
    assert!(problem.sse(&[0.0, 0.5, 0.0, 1.0, 0.0]).is_finite());
}

#[test]
fn a_horizon_of_one_is_one_step_prediction_and_a_long_one_the_free_run() {
    let s = structure();
    let topo = Topology::new(
        s.n_regressors(),
        &[3],
        1,
        &[Activation::Tanh, Activation::Linear],
    )
    .unwrap();
    let u = uniform(300, 4);
    let y = teacher(&u);
    let records = vec![(vec![u.clone()], vec![y.clone()])];
    let params = topo.init_params(&mut seeded(6));
    let one_step = sysid_core::narx::SeriesParallel::new(&s, topo.clone(), &records).unwrap();
    let h1 = FreeRun::windows(&s, topo.clone(), &records, 1).unwrap();
    assert_eq!(h1.n_residuals(), one_step.n_residuals());
    let (a, b) = (h1.sse(&params), one_step.sse(&params));
    assert!((a - b).abs() <= 1e-12 * b, "{a} vs {b}");
    let full = FreeRun::new(&s, topo.clone(), records.clone()).unwrap();
    let long = FreeRun::windows(&s, topo, &records, 10_000).unwrap();
    assert_eq!(long.sse(&params), full.sse(&params));
    assert!(FreeRun::windows(
        &s,
        Topology::new(4, &[1], 1, &[Activation::Tanh, Activation::Linear]).unwrap(),
        &records,
        0
    )
    .is_err());
}

/// The twin's linear core (1.8 Hz, damping ratio 0.005, at 2500 Hz: poles within 3e-5 of the
/// unit circle) on broadband random steps, noise-free (with noise, the ARX start that the
/// OE fit begins from is too biased at this sampling rate), with the ADC's quantisation.
fn resonance(seconds: f64, seed: u64) -> Dataset {
    use sysid_core::gimbal::{simulate, TwinParams};
    use sysid_core::signal::{HoldSpacing, RandomSteps, SignalSpec};
    let fs = 2500.0;
    let u = SignalSpec::RandomSteps(RandomSteps {
        min: -0.1,
        max: 0.1,
        min_hold: 0.005,
        max_hold: 1.0,
        hold_spacing: HoldSpacing::Log,
        duration: seconds,
    })
    .generate(fs, seed)
    .unwrap();
    let y = simulate(&TwinParams::linear(), &u, fs, 0).unwrap().y;
    Dataset::siso("resonance", fs, u, y).unwrap()
}

#[test]
fn near_the_unit_circle_oe_needs_diagonal_damping_and_the_linear_start_only_improves_on_it() {
    let ds = resonance(8.0, 21);
    let oe = |damping| {
        let mut s = TrainSettings::thesis(StructureKind::Narx, 1, vec![0, 1, 2, 3], vec![1, 2, 3]);
        s.hidden.clear();
        s.mode = TrainMode::FreeRun;
        s.stop.epochs = 100;
        s.algorithm = Algorithm::Lm(LmSettings {
            damping,
            ..LmSettings::default()
        });
        let out = narx::fit(&s.check(1, 1).unwrap(), &[&ds], &[], &mut |_| {
            Control::Continue
        })
        .unwrap();
        out.model.evaluate(&ds, Mode::FreeRun, 0).unwrap()[0].r2
    };
    let (identity, diagonal) = (oe(Damping::Identity), oe(Damping::Diagonal));
    eprintln!("OE free-run R2: mu I {identity:.6}, mu diag(J^T J) {diagonal:.6}");
    assert!(diagonal > 0.999, "{diagonal}");
    // With mu I, the sensitivities dwarf mu up to mu_max and LM cannot move.
    assert!(identity < 0.9, "{identity}");

    let mut s = TrainSettings::thesis(StructureKind::Narx, 3, vec![0, 1, 2, 3], vec![1, 2, 3]);
    s.mode = TrainMode::FreeRun;
    s.start = FreeRunStart::Linear;
    s.stop.epochs = 100;
    s.algorithm = Algorithm::Lm(LmSettings {
        damping: Damping::Diagonal,
        ..LmSettings::default()
    });
    let (start_mse, end_mse) = starts_at_the_linear_fit(&s, &ds);
    eprintln!("network from the linear start: {start_mse:e} -> {end_mse:e}");
}

/// Trains `s` (a linear start) on `ds` and checks that the network starts at the OE fit
/// and that LM accepts only descents; returns the network phase's first and final MSE.
fn starts_at_the_linear_fit(s: &TrainSettings, ds: &Dataset) -> (f64, f64) {
    let out = narx::fit(&s.check(1, 1).unwrap(), &[ds], &[], &mut |_| {
        Control::Continue
    })
    .unwrap();
    let trial = &out.trials[0];
    let labels: Vec<&str> = trial.phases.iter().map(|p| p.label.as_str()).collect();
    assert_eq!(labels, ["linear one-step", "linear free-run", "full"]);
    let linear_mse = trial.phases[1].record.last().unwrap().mse;
    let start_mse = trial.record()[0].mse;
    assert!(
        (start_mse - linear_mse).abs() < 1e-3 * linear_mse,
        "{start_mse:e} vs {linear_mse:e}"
    );
    assert!(trial.mse <= start_mse, "{} vs {start_mse:e}", trial.mse);
    (start_mse, trial.mse)
}

#[test]
fn a_weight_decay_keeps_the_linear_start() {
    // The embedded linear model's near-linear units carry output weights of 1e5; a prior
    // centred on zero charged them lambda 1e10 and threw the start away (issue 21: the
    // tanks' network phase began at an MSE of 9.8e3 after a linear fit of 2.2e-2).
    let ds = resonance(4.0, 22);
    let mut s = TrainSettings::thesis(StructureKind::Narx, 3, vec![0, 1, 2, 3], vec![1, 2, 3]);
    s.mode = TrainMode::FreeRun;
    s.start = FreeRunStart::Linear;
    s.weight_decay = 1e-3;
    s.stop.epochs = 5;
    starts_at_the_linear_fit(&s, &ds);
}

#[test]
fn start_epochs_limits_the_one_step_start_and_is_refused_where_there_is_none() {
    let u = uniform(1500, 21);
    let ds = Dataset::siso("start-epochs", 1.0, u.clone(), teacher(&u)).unwrap();
    let mut s = TrainSettings::thesis(StructureKind::Narx, 3, vec![0, 1, 2], vec![1, 2]);
    s.mode = TrainMode::FreeRun;
    s.start = FreeRunStart::OneStep;
    s.stop.epochs = 6;
    s.stop.min_grad = 0.0;
    s.start_epochs = Some(2);
    let out = narx::fit(&s.check(1, 1).unwrap(), &[&ds], &[], &mut |_| {
        Control::Continue
    })
    .unwrap();
    let epochs: Vec<(&str, usize)> = out.trials[0]
        .phases
        .iter()
        .map(|p| (p.label.as_str(), p.record.len() - 1))
        .collect();
    assert_eq!(epochs, [("one-step", 2), ("full", 6)]);

    let refused = |s: &TrainSettings| match s.check(1, 1) {
        Err(CoreError::InvalidSetting { field, .. }) => field == "start-epochs",
        _ => false,
    };
    let mut zero = s.clone();
    zero.start_epochs = Some(0);
    assert!(refused(&zero));
    let mut one_step = s.clone();
    one_step.mode = TrainMode::OneStep;
    assert!(refused(&one_step));
    let mut linear = s;
    linear.start = FreeRunStart::Linear;
    assert!(refused(&linear));
}
