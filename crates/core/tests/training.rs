//! Training against problems with known answers.

use faer::linalg::solvers::Solve;
use rand::RngExt;
use sysid_core::narx::{self, TrainSettings};
use sysid_core::narx::{Structure, StructureKind};
use sysid_core::net::{forward, Activation, Topology};
use sysid_core::optim::{self, Algorithm, Control, GdmSettings, RpropSettings, StopReason};
use sysid_core::rng::seeded;
use sysid_core::{Dataset, Mode};

fn uniform(n: usize, amp: f64, seed: u64) -> Vec<f64> {
    let mut rng = seeded(seed);
    (0..n).map(|_| rng.random_range(-amp..amp)).collect()
}

/// Simulates a narx teacher y(n) = f(u(n), u(n-1), u(n-2), y(n-1), y(n-2)) from rest.
fn teacher_data(topo: &Topology, params: &[f64], u: &[f64]) -> Vec<f64> {
    let s = Structure::new(StructureKind::NarxSp, vec![0, 1, 2], vec![1, 2], 1, 1).unwrap();
    let mut y = vec![0.0; u.len()];
    let mut x = vec![0.0; s.n_regressors()];
    let mut acts = vec![0.0; topo.n_neurons()];
    for n in 2..u.len() {
        s.regressor(&[u], &[&y], n, &mut x);
        forward(topo, params, &x, &mut acts);
        y[n] = acts[topo.n_neurons() - 1];
    }
    y
}

#[test]
fn teacher_student_narx_sp_reaches_scaled_mse_below_1e_12() {
    let topo = Topology::new(5, &[2], 1, &[Activation::Tanh, Activation::Linear]).unwrap();
    let mut rng = seeded(2024);
    let teacher: Vec<f64> = (0..topo.n_params())
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let u = uniform(2000, 1.0, 5);
    let y = teacher_data(&topo, &teacher, &u);
    let ds = Dataset::siso("teacher", 2500.0, u, y).unwrap();
    let mut settings = TrainSettings::thesis(StructureKind::NarxSp, 2, vec![0, 1, 2], vec![1, 2]);
    settings.stop.min_grad = 0.0;
    settings.stop.goal = 1e-13;
    let mut reached = 0;
    for seed in [1, 2, 3] {
        settings.seed = seed;
        let checked = settings.check(1, 1).unwrap();
        let out = narx::fit(&checked, &[&ds], &[], &mut |_| Control::Continue).unwrap();
        let t = &out.trials[0];
        let best = t
            .record()
            .iter()
            .map(|r| r.mse)
            .fold(f64::INFINITY, f64::min);
        assert!(t.record().len() <= 201);
        eprintln!(
            "seed {seed}: {} epochs, stop {:?}, mse {best:e}",
            t.record().len() - 1,
            t.stop()
        );
        if best < 1e-12 {
            reached += 1;
        }
    }
    assert!(reached >= 2, "only {reached} of 3 seeds reached 1e-12");
}

/// y(n) = 0.5 y(n-1) - 0.2 y(n-2) + tanh(u(n-1)) + 0.1 u(n-2)^2, measured with noise.
fn known_system(u: &[f64], noise_seed: u64) -> (Vec<f64>, Vec<f64>) {
    let y = sysid_core::testsystem::simulate(u);
    let mut rng = seeded(noise_seed);
    let measured = y
        .iter()
        .map(|v| {
            // Sum of 12 uniforms minus 6: unit-variance, near-Gaussian.
            let g: f64 = (0..12).map(|_| rng.random::<f64>()).sum::<f64>() - 6.0;
            v + 1e-3 * g
        })
        .collect();
    (y, measured)
}

#[test]
fn narx_sp_identifies_a_known_nonlinear_system_on_held_out_data() {
    let u_train = uniform(3000, 1.5, 10);
    let (_, y_train) = known_system(&u_train, 11);
    let u_test = uniform(3000, 1.5, 20);
    let (_, y_test) = known_system(&u_test, 21);
    let train_ds = Dataset::siso("train", 1.0, u_train, y_train).unwrap();
    let test_ds = Dataset::siso("test", 1.0, u_test, y_test).unwrap();
    let mut settings = TrainSettings::thesis(StructureKind::NarxSp, 6, vec![0, 1, 2], vec![1, 2]);
    settings.trials = 2;
    let checked = settings.check(1, 1).unwrap();
    let out = narx::fit(&checked, &[&train_ds], &[], &mut |_| Control::Continue).unwrap();
    let m = out.model.evaluate(&test_ds, Mode::OneStep, 0).unwrap()[0];
    eprintln!("held-out one-step: R2 {} rmse {}", m.r2, m.rmse);
    assert!(m.r2 > 0.9999, "one-step R2 {}", m.r2);
    // The same model simulates the system too (it is stable and well excited).
    let sim = out.model.evaluate(&test_ds, Mode::FreeRun, 0).unwrap()[0];
    assert!(sim.r2 > 0.999, "free-run R2 {}", sim.r2);
    // A horizon spanning the record is a free run, through the k-step code path.
    let free = out.model.predict(&test_ds, Mode::FreeRun, 0).unwrap();
    let long = out
        .model
        .predict(&test_ds, Mode::KStep(test_ds.len() - 1), 0)
        .unwrap();
    assert_eq!(free, long);
    let k5 = out.model.evaluate(&test_ds, Mode::KStep(5), 0).unwrap()[0];
    assert!(k5.r2 > 0.999, "5-step R2 {}", k5.r2);
}

#[test]
fn first_order_trainers_lower_the_error() {
    let u = uniform(800, 1.5, 30);
    let (_, y) = known_system(&u, 31);
    let ds = Dataset::siso("fo", 1.0, u, y).unwrap();
    for algorithm in [
        Algorithm::Gdm(GdmSettings::default()),
        Algorithm::Gdm(GdmSettings {
            sequential: true,
            lr: 0.005,
            ..GdmSettings::default()
        }),
        Algorithm::Rprop(RpropSettings::default()),
    ] {
        let mut settings =
            TrainSettings::thesis(StructureKind::NarxSp, 4, vec![0, 1, 2], vec![1, 2]);
        settings.algorithm = algorithm;
        settings.stop.epochs = 60;
        let out = narx::fit(&settings.check(1, 1).unwrap(), &[&ds], &[], &mut |_| {
            Control::Continue
        })
        .unwrap();
        let rec = &out.trials[0].record();
        let (first, last) = (rec[0].mse, rec.last().unwrap().mse);
        assert!(last < 0.5 * first, "{algorithm:?}: mse {first} -> {last}");
        assert!(rec.iter().all(|r| r.mu.is_none()));
    }
}

#[test]
fn lm_record_and_stop_rules_behave_like_trainlm() {
    let u = uniform(500, 1.0, 40);
    let (_, y) = known_system(&u, 41);
    let ds = Dataset::siso("rules", 1.0, u, y).unwrap();
    let mut settings = TrainSettings::thesis(StructureKind::NarxSp, 3, vec![0, 1, 2], vec![1, 2]);
    settings.stop.epochs = 7;
    let out = narx::fit(&settings.check(1, 1).unwrap(), &[&ds], &[], &mut |_| {
        Control::Continue
    })
    .unwrap();
    let t = &out.trials[0];
    assert_eq!(t.stop(), StopReason::Epochs);
    assert_eq!(t.record().len(), 8);
    // Accepted steps never raise the error; mu starts at 1e-3 and moves by factors of 10.
    assert!(t.record().windows(2).all(|w| w[1].mse <= w[0].mse));
    assert_eq!(t.record()[0].mu, Some(1e-3));
    for r in t.record() {
        let l = r.mu.unwrap().log10();
        assert!((l - l.round()).abs() < 1e-9);
    }
    // A goal that the start already meets stops at epoch 0; cancelling stops at once.
    settings.stop.goal = 1e9;
    let out = narx::fit(&settings.check(1, 1).unwrap(), &[&ds], &[], &mut |_| {
        Control::Continue
    })
    .unwrap();
    assert_eq!(out.trials[0].stop(), StopReason::Goal);
    settings.stop.goal = 0.0;
    settings.trials = 3;
    let out = narx::fit(&settings.check(1, 1).unwrap(), &[&ds], &[], &mut |_| {
        Control::Cancel
    })
    .unwrap();
    // The trials run in parallel: a cancel stops every one of them at its next epoch, here
    // their first.
    assert_eq!(out.trials.len(), 3);
    assert!(out
        .trials
        .iter()
        .all(|t| t.stop() == StopReason::Cancelled && t.epochs() == 0));
    // Several trials: all reported, the best kept, seeds consecutive, results repeatable.
    settings.stop.epochs = 5;
    let checked = settings.check(1, 1).unwrap();
    let a = narx::fit(&checked, &[&ds], &[], &mut |_| Control::Continue).unwrap();
    let b = narx::fit(&checked, &[&ds], &[], &mut |_| Control::Continue).unwrap();
    assert_eq!(a.trials.len(), 3);
    assert_eq!(a.model, b.model);
    let best = a.trials.iter().map(|t| t.mse).fold(f64::INFINITY, f64::min);
    assert_eq!(a.trials[a.best].mse, best);
    assert_eq!(
        a.trials.iter().map(|t| t.seed).collect::<Vec<_>>(),
        vec![1, 2, 3]
    );
}

#[test]
fn validation_stops_an_overfitting_run_and_keeps_the_best_validation_weights() {
    // Few noisy samples and many weights: the training error keeps falling while the
    // validation error turns up.
    let u = uniform(150, 1.5, 60);
    let (_, y) = known_system(&u, 61);
    let y: Vec<f64> = y
        .iter()
        .enumerate()
        .map(|(i, v)| v + 0.05 * ((i * 7919) % 13) as f64 / 13.0)
        .collect();
    let train_ds = Dataset::siso("small", 1.0, u, y).unwrap();
    let uv = uniform(600, 1.5, 62);
    let (clean, _) = known_system(&uv, 63);
    let val_ds = Dataset::siso("val", 1.0, uv, clean).unwrap();
    let mut settings = TrainSettings::thesis(StructureKind::NarxSp, 12, vec![0, 1, 2], vec![1, 2]);
    settings.stop.epochs = 300;
    settings.stop.min_grad = 0.0;
    let checked = settings.check(1, 1).unwrap();
    let out = narx::fit(&checked, &[&train_ds], &[&val_ds], &mut |_| {
        Control::Continue
    })
    .unwrap();
    let t = &out.trials[0];
    assert_eq!(t.stop(), StopReason::Validation, "{:?}", t.stop());
    let vals: Vec<f64> = t.record().iter().map(|r| r.val_mse.unwrap()).collect();
    let best = vals.iter().cloned().fold(f64::INFINITY, f64::min);
    // The run went max_fail epochs past its best, and the kept weights are the best's.
    let at = vals.iter().position(|&v| v == best).unwrap();
    assert_eq!(vals.len() - 1 - at, settings.stop.max_fail);
    assert!((t.val_mse.unwrap() - best).abs() <= 1e-12 * best);
    // Without validation the same run goes on to the epoch limit.
    let plain = narx::fit(&checked, &[&train_ds], &[], &mut |_| Control::Continue).unwrap();
    assert_ne!(plain.trials[0].stop(), StopReason::Validation);
    assert!(plain.trials[0].record().iter().all(|r| r.val_mse.is_none()));
}

#[test]
fn weight_decay_adds_its_prior_to_the_normal_equations_and_shrinks_the_weights() {
    use sysid_core::narx::SeriesParallel;
    use sysid_core::optim::{LeastSquares, WeightDecay};
    let u = uniform(400, 1.0, 70);
    let (_, y) = known_system(&u, 71);
    let s = Structure::new(StructureKind::NarxSp, vec![0, 1, 2], vec![1, 2], 1, 1).unwrap();
    let topo = Topology::new(5, &[3], 1, &[Activation::Tanh, Activation::Linear]).unwrap();
    let inner =
        SeriesParallel::new(&s, topo.clone(), &[(vec![u.clone()], vec![y.clone()])]).unwrap();
    let decay = WeightDecay::fixed(&inner, 0.3);
    let w = topo.init_params(&mut seeded(1));
    let p = w.len();
    let (mut a, mut b) = (vec![0.0; p * p], vec![0.0; p]);
    let (mut c, mut d) = (vec![0.0; p * p], vec![0.0; p]);
    let s0 = inner.normal_equations(&w, &mut a, &mut b);
    let s1 = decay.normal_equations(&w, &mut c, &mut d);
    let norm2: f64 = w.iter().map(|v| v * v).sum();
    assert!((s1 - s0 - 0.3 * norm2).abs() < 1e-12 * s1);
    assert!((decay.sse(&w) - s1).abs() < 1e-12 * s1);
    for i in 0..p {
        assert!((d[i] - (b[i] - 0.3 * w[i])).abs() < 1e-15);
        assert!((c[i * p + i] - (a[i * p + i] + 0.3)).abs() < 1e-12);
    }
    // Centred on a point, the prior charges the distance from it, and nothing there.
    let centre: Vec<f64> = w.iter().map(|v| 0.5 * v).collect();
    let centred = WeightDecay::fixed(&inner, 0.3).centred(&centre);
    let s2 = centred.normal_equations(&w, &mut c, &mut d);
    assert!((s2 - s0 - 0.3 * 0.25 * norm2).abs() < 1e-12 * s2);
    assert!((centred.sse(&w) - s2).abs() < 1e-12 * s2);
    for i in 0..p {
        assert!((d[i] - (b[i] - 0.3 * 0.5 * w[i])).abs() < 1e-15);
        assert!((c[i * p + i] - (a[i * p + i] + 0.3)).abs() < 1e-12);
    }
    let at_centre = WeightDecay::fixed(&inner, 0.3).centred(&w);
    assert_eq!(at_centre.sse(&w), inner.sse(&w));
    let ds = Dataset::siso("decay", 1.0, u, y).unwrap();
    let mut settings = TrainSettings::thesis(StructureKind::NarxSp, 3, vec![0, 1, 2], vec![1, 2]);
    settings.stop.epochs = 50;
    let plain = narx::fit(&settings.check(1, 1).unwrap(), &[&ds], &[], &mut |_| {
        Control::Continue
    })
    .unwrap();
    settings.weight_decay = 1.0;
    let shrunk = narx::fit(&settings.check(1, 1).unwrap(), &[&ds], &[], &mut |_| {
        Control::Continue
    })
    .unwrap();
    let size = |m: &sysid_core::NeuralModel| m.params().iter().map(|v| v * v).sum::<f64>();
    assert!(size(&shrunk.model) < size(&plain.model));
    settings.weight_decay = -1.0;
    assert!(settings
        .check(1, 1)
        .unwrap_err()
        .to_string()
        .contains("regularization"));
}

#[test]
fn bayesian_regularisation_follows_the_evidence_formulas_and_counts_effective_parameters() {
    use sysid_core::narx::SeriesParallel;
    use sysid_core::optim::{LeastSquares, WeightDecay};
    let u = uniform(300, 1.0, 80);
    let (_, y) = known_system(&u, 81);
    let s = Structure::new(StructureKind::NarxSp, vec![0, 1, 2], vec![1, 2], 1, 1).unwrap();
    let topo = Topology::new(5, &[8], 1, &[Activation::Tanh, Activation::Linear]).unwrap();
    let inner =
        SeriesParallel::new(&s, topo.clone(), &[(vec![u.clone()], vec![y.clone()])]).unwrap();
    let w = topo.init_params(&mut seeded(2));
    let (p, n) = (w.len(), inner.n_residuals() as f64);
    let (mut a, mut b) = (vec![0.0; p * p], vec![0.0; p]);
    let sse = inner.normal_equations(&w, &mut a, &mut b);
    let norm2: f64 = w.iter().map(|v| v * v).sum();
    let bayes = WeightDecay::bayesian(&inner);
    let (mut c, mut d) = (vec![0.0; p * p], vec![0.0; p]);
    // First estimate: gamma = p, as trainbr starts.
    bayes.normal_equations(&w, &mut c, &mut d);
    let lambda1 = p as f64 * sse / ((n - p as f64) * norm2);
    assert!((bayes.lambda() - lambda1).abs() < 1e-12 * lambda1);
    assert_eq!(bayes.effective_params(), Some(p as f64));
    // Second: gamma = p - lambda tr((J^T J + lambda I)^-1), by an independent inverse.
    bayes.normal_equations(&w, &mut c, &mut d);
    let m = faer::Mat::<f64>::from_fn(p, p, |i, j| {
        a[i * p + j] + if i == j { lambda1 } else { 0.0 }
    });
    let inv = m.partial_piv_lu().solve(faer::Mat::<f64>::identity(p, p));
    let gamma = p as f64 - lambda1 * (0..p).map(|i| inv[(i, i)]).sum::<f64>();
    let got = bayes.effective_params().unwrap();
    assert!((got - gamma).abs() < 1e-8 * gamma, "{got} vs {gamma}");
    let lambda2 = gamma * sse / ((n - gamma) * norm2);
    assert!((bayes.lambda() - lambda2).abs() < 1e-8 * lambda2);

    // Trained: fewer effective parameters than weights, and smaller weights than plain LM.
    let ds = Dataset::siso("bayes", 1.0, u, y).unwrap();
    let mut settings = TrainSettings::thesis(StructureKind::NarxSp, 8, vec![0, 1, 2], vec![1, 2]);
    settings.stop.epochs = 60;
    let plain = narx::fit(&settings.check(1, 1).unwrap(), &[&ds], &[], &mut |_| {
        Control::Continue
    })
    .unwrap();
    settings.bayesian = true;
    let br = narx::fit(&settings.check(1, 1).unwrap(), &[&ds], &[], &mut |_| {
        Control::Continue
    })
    .unwrap();
    let g = br.trials[0].effective_params.unwrap();
    eprintln!("effective parameters {g:.2} of {p}");
    assert!(g > 1.0 && g < p as f64 - 1.0, "{g}");
    let size = |m: &sysid_core::NeuralModel| m.params().iter().map(|v| v * v).sum::<f64>();
    assert!(size(&br.model) < size(&plain.model));
    assert!(plain.trials[0].effective_params.is_none());
    settings.weight_decay = 0.1;
    assert!(settings
        .check(1, 1)
        .unwrap_err()
        .to_string()
        .contains("either"));
}

#[test]
fn a_diverged_trial_survives_a_json_round_trip() {
    let record = optim::EpochRecord {
        epoch: 3,
        mse: f64::INFINITY,
        mu: Some(1e-3),
        grad_norm: f64::NAN,
        val_mse: None,
        time_s: 0.5,
    };
    let text = serde_json::to_string(&record).unwrap();
    let back: optim::EpochRecord = serde_json::from_str(&text).unwrap();
    assert_eq!(back.mse, f64::INFINITY);
    assert_eq!(back.grad_norm, f64::INFINITY);
    assert_eq!(back.epoch, 3);
}
