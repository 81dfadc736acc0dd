//! Helpers shared by the tests: finite-difference references for the Jacobian tests and
//! the grey-box fit through the training door. Each test binary uses a part of them.
#![allow(dead_code)]

/// `J^T J` (row-major) and `J^T e` from Jacobian columns (one per parameter) and residuals.
pub fn normal_from_columns(cols: &[Vec<f64>], e: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let p = cols.len();
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let jtj = (0..p * p)
        .map(|ij| dot(&cols[ij / p], &cols[ij % p]))
        .collect();
    let jte = cols.iter().map(|c| dot(c, e)).collect();
    (jtj, jte)
}

/// `|a - b| / |b|`.
pub fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
    (d / b.iter().map(|x| x * x).sum::<f64>()).sqrt()
}

/// The grey-box fit through the core's door: the fitted parameters and the fit's trial.
pub fn fit_greybox(
    start: &sysid_core::gimbal::GimbalParams,
    data: &[&sysid_core::Dataset],
    s: &sysid_core::gimbal::FitSettings,
) -> sysid_core::Result<(
    sysid_core::gimbal::GimbalParams,
    sysid_core::optim::TrialReport,
)> {
    let checked = s.check(start)?;
    let out = sysid_core::gimbal::greybox::fit(&checked, data, &[], &mut |_| {
        sysid_core::optim::Control::Continue
    })?;
    Ok((*out.model.params(), out.trials.into_iter().next().unwrap()))
}

/// Sample rate of the gimbal tests (Hz).
pub const GIMBAL_FS: f64 = 2500.0;

/// Log-spaced random steps of `+-amplitude` V, holds 0.4 ms to 50 ms at 2500 Hz: broadband,
/// with holds short enough that the twin's angle stays inside its stops.
pub fn steps(amplitude: f64, seconds: f64, seed: u64) -> Vec<f64> {
    use sysid_core::signal::{HoldSpacing, RandomSteps, SignalSpec};
    SignalSpec::RandomSteps(RandomSteps {
        min: -amplitude,
        max: amplitude,
        min_hold: 0.0004,
        max_hold: 0.05,
        hold_spacing: HoldSpacing::Log,
        duration: seconds,
    })
    .generate(GIMBAL_FS, seed)
    .unwrap()
}

/// The default hybrid (8 tanh, J, c and K trained) trained 30 epochs on 20 s of 0.2 V steps
/// through the unchanged twin (noise seed 5).
pub fn twin_hybrid() -> sysid_core::Model {
    use sysid_core::gimbal::{simulate, GimbalParams, HybridSettings, TwinParams};
    use sysid_core::optim::{Control, StopRules};
    use sysid_core::train::{fit, Settings};
    let u = steps(0.2, 20.0, 777);
    let y = simulate(&TwinParams::default(), &u, GIMBAL_FS, 5)
        .unwrap()
        .y;
    let train = sysid_core::Dataset::siso("train", GIMBAL_FS, u, y).unwrap();
    let settings = HybridSettings {
        stop: StopRules {
            epochs: 30,
            ..StopRules::default()
        },
        ..HybridSettings::default()
    };
    let checked = Settings::Hybrid {
        start: GimbalParams::thesis_computed(),
        from: None,
        settings,
    }
    .check(1, 1)
    .unwrap();
    fit(&checked, &[&train], &[], &mut |_| Control::Continue)
        .unwrap()
        .model
}

/// A neural state-space teacher: a second-order lightly damped linear part, a network
/// residual, one input; with `output_net`, also an output network of 3 units (output
/// weights zero).
pub fn nss_teacher(output_net: bool) -> sysid_core::ssm::NeuralSs {
    use sysid_core::net::{Activation, Topology};
    use sysid_core::rng::seeded;
    use sysid_core::scaling::MinMax;
    use sysid_core::ssm::{NeuralSs, NeuralSsSpec};
    let topology = Topology::new(3, &[4], 2, &[Activation::Tanh, Activation::Linear]).unwrap();
    let output_topology = output_net
        .then(|| Topology::new(2, &[3], 1, &[Activation::Tanh, Activation::Linear]).unwrap());
    let scaling = vec![MinMax {
        min: -1.0,
        max: 1.0,
    }];
    let n_linear = NeuralSs::linear_len(2, 1, 1, 2);
    let mut params = vec![0.0; n_linear];
    let mut w = topology.init_params(&mut seeded(8));
    let n = w.len();
    w[n - 10..].iter_mut().for_each(|v| *v *= 0.005);
    params.extend(w);
    if let Some(t) = &output_topology {
        let mut g = t.init_params(&mut seeded(9));
        let m = g.len();
        g[m - 4..].fill(0.0);
        params.extend(g);
    }
    let shell = NeuralSs::new(NeuralSsSpec {
        n_states: 2,
        encoder_lags: 2,
        topology,
        output_topology,
        input_scaling: scaling.clone(),
        output_scaling: scaling,
        params: params.clone(),
    })
    .unwrap();
    // y(n) = 1.9 y(n-1) - 0.95 y(n-2) + 0.02 u(n-1) + 0.01 u(n-2): poles at 0.975 radius.
    shell
        .write_canonical(&[1.9, -0.95], &[vec![0.02, 0.01]], 0.0, &mut params)
        .unwrap();
    shell.with_params(params).unwrap()
}
