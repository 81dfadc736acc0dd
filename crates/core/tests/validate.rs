//! Residual tests and k-step curves against sequences and fits whose answer is known.

use rand::RngExt;
use sysid_core::narx::StructureKind;
use sysid_core::narx::{self, TrainSettings};
use sysid_core::optim::Control;
use sysid_core::rng::seeded;
use sysid_core::validate::{chi_square_99, kstep_curve, residual_tests, residuals};
use sysid_core::{CoreError, Dataset, Mode, Model};

fn uniform(n: usize, seed: u64) -> Vec<f64> {
    let mut rng = seeded(seed);
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

/// y(n) = 1.5 y(n-1) - 0.7 y(n-2) + u(n-1) + e(n), e white: a second-order ARX system whose
/// true one-step residual is exactly the white equation noise.
fn arx_record(n: usize, seed: u64, noise: f64) -> Dataset {
    let u = uniform(n, seed);
    let e = uniform(n, seed + 100);
    let mut y = vec![0.0; n];
    for t in 2..n {
        y[t] = 1.5 * y[t - 1] - 0.7 * y[t - 2] + u[t - 1] + noise * e[t];
    }
    Dataset::siso(format!("arx-{seed}"), 1000.0, u, y).unwrap()
}

fn narx_sp(data: &Dataset, input_lags: Vec<usize>, output_lags: Vec<usize>) -> Model {
    let settings = TrainSettings::thesis(StructureKind::NarxSp, 3, input_lags, output_lags);
    let checked = settings.check(1, 1).unwrap();
    let out = narx::fit(&checked, &[data], &[], &mut |_| Control::Continue).unwrap();
    out.model.into()
}

#[test]
fn chi_square_quantile_matches_the_table() {
    for (dof, table) in [(1, 6.635), (10, 23.209), (25, 44.314), (51, 77.386)] {
        let q = chi_square_99(dof);
        assert!(
            (q - table).abs() / table < 0.01,
            "dof {dof}: {q} vs {table}"
        );
    }
}

#[test]
fn white_noise_independent_of_the_input_passes_both_tests() {
    let e = uniform(4000, 1);
    let u = uniform(4000, 2);
    let t = residual_tests(&e, &u, 25).unwrap();
    assert!(t.whiteness_pass && t.independence_pass, "{t:?}");
    assert_eq!((t.autocorr.len(), t.crosscorr.len()), (25, 51));
    assert!((t.band - 2.576 / 4000f64.sqrt()).abs() < 1e-4);
    assert!(t.ljung_box_q <= t.ljung_box_limit && t.cross_s <= t.cross_limit);
    // A few lags may leave the band by chance; nowhere near most.
    assert!(t.autocorr_outside.len() <= 3 && t.crosscorr_outside.len() <= 3);
}

#[test]
fn coloured_residual_fails_whiteness() {
    let w = uniform(4000, 3);
    let mut e = vec![0.0; w.len()];
    for n in 1..w.len() {
        e[n] = 0.8 * e[n - 1] + w[n];
    }
    let t = residual_tests(&e, &uniform(4000, 4), 20).unwrap();
    assert!(!t.whiteness_pass, "{t:?}");
    assert!(t.autocorr_outside.contains(&1));
    assert!(
        (t.autocorr[0] - 0.8).abs() < 0.05,
        "r_ee(1) = {}",
        t.autocorr[0]
    );
}

#[test]
fn residual_carrying_a_past_input_fails_independence() {
    let u = uniform(4000, 15);
    let w = uniform(4000, 16);
    let mut e = w.clone();
    for n in 2..e.len() {
        e[n] += 0.5 * u[n - 2];
    }
    let t = residual_tests(&e, &u, 10).unwrap();
    assert!(!t.independence_pass, "{t:?}");
    // Positive lag: the input two samples back shows in the residual.
    assert!(
        t.crosscorr_outside.contains(&2),
        "{:?}",
        t.crosscorr_outside
    );
    assert!(t.crosscorr[10 + 2] > 0.3);
    assert!(t.whiteness_pass, "a white input adds a white term: {t:?}");
}

#[test]
fn residual_tests_flag_an_under_modelled_fit_and_pass_the_right_structure() {
    let (train_ds, val) = (arx_record(1500, 7, 0.1), arx_record(1500, 8, 0.1));
    let under = narx_sp(&train_ds, vec![0], vec![1]);
    let right = narx_sp(&train_ds, vec![1, 2], vec![1, 2]);
    let test = |m: &Model| {
        let (first, res) = residuals(m, &val, Mode::OneStep, 0).unwrap();
        residual_tests(&res[0], &val.inputs()[0].data[first..], 25).unwrap()
    };
    let (bad, good) = (test(&under), test(&right));
    for (name, t) in [("under-modelled", &bad), ("right", &good)] {
        eprintln!(
            "{name}: Q {:.1} (limit {:.1}), S {:.1} (limit {:.1})",
            t.ljung_box_q, t.ljung_box_limit, t.cross_s, t.cross_limit
        );
    }
    assert!(!bad.whiteness_pass, "under-modelled: Q {}", bad.ljung_box_q);
    assert!(!bad.independence_pass, "under-modelled: S {}", bad.cross_s);
    assert!(bad.crosscorr_outside.contains(&1), "u(n-1) is missing");
    assert!(
        good.whiteness_pass && good.independence_pass,
        "right structure: Q {} (limit {}), S {} (limit {})",
        good.ljung_box_q,
        good.ljung_box_limit,
        good.cross_s,
        good.cross_limit
    );
}

#[test]
fn kstep_curve_runs_from_one_step_to_free_run() {
    let ds = arx_record(600, 9, 0.1);
    let model = narx_sp(&ds, vec![1, 2], vec![1, 2]);
    let curve = kstep_curve(&model, &ds, &[5, 2, 10_000, 5], 3).unwrap();
    let modes: Vec<Mode> = curve.iter().map(|(m, _)| *m).collect();
    assert_eq!(
        modes,
        [
            Mode::OneStep,
            Mode::KStep(2),
            Mode::KStep(5),
            Mode::KStep(10_000),
            Mode::FreeRun
        ]
    );
    let scores = |i: usize| curve[i].1.clone().unwrap();
    assert_eq!(scores(0), model.evaluate(&ds, Mode::OneStep, 3).unwrap());
    assert_eq!(scores(2), model.evaluate(&ds, Mode::KStep(5), 3).unwrap());
    assert_eq!(
        scores(3),
        scores(4),
        "a horizon past the record is free run"
    );
    assert!(scores(0)[0].mse <= scores(4)[0].mse);
    assert_eq!(
        kstep_curve(&model, &ds, &[], 0).unwrap().len(),
        2,
        "k = 1 and free run"
    );
}

fn is_setting<T>(r: Result<T, CoreError>, field: &str) -> bool {
    matches!(r, Err(CoreError::InvalidSetting { field: f, .. }) if f == field)
}

#[test]
fn bad_input_is_refused() {
    let e = uniform(100, 10);
    let u = uniform(100, 11);
    assert!(is_setting(residual_tests(&e, &u, 0), "lags"));
    assert!(is_setting(residual_tests(&e, &u, 100), "lags"));
    assert!(residual_tests(&e, &u, 99).is_ok());
    assert!(matches!(
        residual_tests(&e, &u[..99], 5),
        Err(CoreError::InvalidData(_))
    ));
    assert!(matches!(
        residual_tests(&[], &[], 5),
        Err(CoreError::InvalidData(_))
    ));
    assert!(matches!(
        residual_tests(&[0.0; 100], &u, 5),
        Err(CoreError::InvalidData(m)) if m.contains("constant")
    ));
    let mut nan = e.clone();
    nan[3] = f64::NAN;
    assert!(matches!(
        residual_tests(&nan, &u, 5),
        Err(CoreError::InvalidData(_))
    ));
    let ds = arx_record(200, 12, 0.1);
    let model = narx_sp(&ds, vec![1], vec![1]);
    assert!(is_setting(kstep_curve(&model, &ds, &[1, 0], 0), "horizons"));
}
