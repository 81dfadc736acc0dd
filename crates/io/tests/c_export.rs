//! The C export computes what the Rust inference computes: every exported family is
//! compiled with `cc -std=c99 -O2 -Wall -Wextra -Werror -pedantic -Wdouble-promotion` and
//! run on 100 000 samples of a twin record, free run and one step ahead, against
//! `Model::predict`: in f64 bit for bit, in f32 within its stated bound.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use sysid_core::adapt::{self, AdaptSettings, Method};
use sysid_core::gimbal::{
    simulate, Feature, FitParam, GimbalParams, HybridSettings, PhysicsModel, TwinParams,
};
use sysid_core::narx::{StructureKind, TrainSettings};
use sysid_core::net::Activation;
use sysid_core::optim::Control;
use sysid_core::optim::StopRules;
use sysid_core::signal::{HoldSpacing, RandomSteps, SignalSpec};
use sysid_core::ssm::NeuralSsSettings;
use sysid_core::train::{fit, Settings};
use sysid_core::{Dataset, Mode, Model};
use sysid_io::{c_files, COptions, F32Bound, Precision};

const FS: f64 = 2500.0;
const N: usize = 100_000;
const FLAGS: [&str; 8] = [
    "-std=c99",
    "-O2",
    "-Wall",
    "-Wextra",
    "-Werror",
    "-pedantic",
    "-Wdouble-promotion",
    "-lm",
];

/// 40 s of log-spaced random steps through the twin.
fn record() -> Dataset {
    let spec = SignalSpec::RandomSteps(RandomSteps {
        min: -0.3,
        max: 0.3,
        min_hold: 0.002,
        max_hold: 0.5,
        hold_spacing: HoldSpacing::Log,
        duration: N as f64 / FS,
    });
    let u = spec.generate(FS, 11).unwrap();
    let y = simulate(&TwinParams::default(), &u, FS, 3).unwrap().y;
    Dataset::siso("record", FS, u, y).unwrap()
}

/// The record and every exported family, trained briefly on a slice of it (the weights
/// need not be good, only not trivial); once for all tests.
fn models() -> &'static (Dataset, Vec<(&'static str, Model)>) {
    static MODELS: OnceLock<(Dataset, Vec<(&'static str, Model)>)> = OnceLock::new();
    MODELS.get_or_init(|| {
        let ds = record();
        let part = ds.slice(0..5000).unwrap();
        let train = |s: Settings| {
            fit(&s.check(1, 1).unwrap(), &[&part], &[], &mut |_| {
                Control::Continue
            })
            .unwrap()
            .model
        };
        let network = |kind, u_lags, y_lags, hidden: Vec<usize>, act| {
            let mut s = TrainSettings::thesis(kind, 2, u_lags, y_lags);
            s.activations = vec![act; hidden.len()];
            s.activations.push(Activation::Linear);
            s.hidden = hidden;
            s.stop.epochs = 4;
            train(Settings::Narx(s))
        };
        let hybrid = |features: &[Feature], hidden| {
            train(Settings::Hybrid {
                start: GimbalParams::thesis_computed(),
                from: None,
                settings: HybridSettings {
                    hidden,
                    features: features.to_vec(),
                    stop: StopRules {
                        epochs: 3,
                        ..StopRules::default()
                    },
                    ..HybridSettings::default()
                },
            })
        };
        let neural_ss = |states, hidden, output_hidden, weight_decay| {
            train(Settings::NeuralSs(NeuralSsSettings {
                states,
                encoder_lags: 4,
                hidden,
                output_hidden,
                horizons: vec![200],
                weight_decay,
                stop: StopRules {
                    epochs: 3,
                    ..NeuralSsSettings::default().stop
                },
                ..NeuralSsSettings::default()
            }))
        };
        let models = vec![
            (
                "ff",
                network(
                    StructureKind::Ff,
                    vec![0],
                    vec![],
                    vec![3],
                    Activation::Tanh,
                ),
            ),
            (
                "ftdnn",
                network(
                    StructureKind::Ftdnn,
                    vec![0, 1, 2],
                    vec![],
                    vec![4],
                    Activation::Logsig,
                ),
            ),
            (
                "narx_sp",
                network(
                    StructureKind::NarxSp,
                    vec![0, 1, 2],
                    vec![1, 2],
                    vec![2],
                    Activation::Tanh,
                ),
            ),
            (
                "narx",
                network(
                    StructureKind::Narx,
                    vec![0, 1, 3],
                    vec![1, 2, 5],
                    vec![5, 3],
                    Activation::Tanh,
                ),
            ),
            // Physics and a network torque; and a torque seeing all four features.
            ("hybrid", hybrid(&Feature::MECHANICAL, vec![6])),
            ("hybrid_all", hybrid(&Feature::ALL, vec![4, 3])),
            // The encoder's window sets the state; with and without an output network. A
            // little weight decay keeps the networks from making the free run over 40 s,
            // beyond the 2 s they saw, chaotic, as the unregularised one's is.
            ("neural_ss", neural_ss(3, vec![5], vec![], 1e-2)),
            ("neural_ss_g", neural_ss(2, vec![4, 3], vec![3], 1e-2)),
            ("neural_ss_raw", neural_ss(2, vec![4, 3], vec![3], 0.0)),
            // Discretised at the record's rate, from rest.
            (
                "physics",
                Model::Physics(PhysicsModel::new(GimbalParams::thesis_computed()).unwrap()),
            ),
        ];
        (ds, models)
    })
}

/// The C harness: reads n, then u and y (native order, in the export's type) from stdin;
/// writes the free run, then the one-step predictions, for samples window..n.
fn harness(prefix: &str, t: &str) -> String {
    format!(
        r#"#include <stdio.h>
#include <stdlib.h>
#include "{prefix}.h"
int main(void) {{
    long n, i, w = {up}_WINDOW;
    {t} *u, *y, out;
    {prefix}_state s;
    if (fread(&n, sizeof n, 1, stdin) != 1) return 1;
    u = malloc(sizeof *u * (size_t)n);
    y = malloc(sizeof *y * (size_t)n);
    if (!u || !y || fread(u, sizeof *u, (size_t)n, stdin) != (size_t)n || fread(y, sizeof *y, (size_t)n, stdin) != (size_t)n) return 2;
    {prefix}_init(&s, u, y);
    for (i = w; i < n; i++) {{ {prefix}_step(&s, &u[i], &out); fwrite(&out, sizeof out, 1, stdout); }}
    {prefix}_init(&s, u, y);
    for (i = w; i < n; i++) {{ {prefix}_predict(&s, &u[i], &y[i], &out); fwrite(&out, sizeof out, 1, stdout); }}
    return 0;
}}
"#,
        up = prefix.to_ascii_uppercase()
    )
}

/// `model` exported in `precision`, compiled and run on `ds`: its free run and one-step
/// outputs from the model's window on.
fn run_c(
    dir: &Path,
    prefix: &str,
    model: &Model,
    precision: Precision,
    ds: &Dataset,
) -> (Vec<f64>, Vec<f64>) {
    let opts = COptions {
        adapt: None,
        prefix: prefix.into(),
        sample_rate: FS,
        provenance: vec!["a test model".into()],
        precision,
    };
    let f32 = precision == Precision::F32;
    let t = if f32 { "float" } else { "double" };
    let exe = compile(dir, model, &opts, &harness(prefix, t));
    let values = feed(&exe, ds, f32);
    let half = values.len() / 2;
    (values[..half].to_vec(), values[half..].to_vec())
}

/// Writes `model` as C with `opts` and the harness `main_c`, and compiles them with the
/// strict flags; the executable.
fn compile(dir: &Path, model: &Model, opts: &COptions, main_c: &str) -> PathBuf {
    let prefix = &opts.prefix;
    let (h, c) = c_files(model, opts).unwrap();
    std::fs::write(dir.join(format!("{prefix}.h")), h).unwrap();
    std::fs::write(dir.join(format!("{prefix}.c")), c).unwrap();
    std::fs::write(dir.join(format!("{prefix}_main.c")), main_c).unwrap();
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let o = Command::new(&cc)
        .current_dir(dir)
        .args([
            "-o",
            prefix,
            &format!("{prefix}.c"),
            &format!("{prefix}_main.c"),
        ])
        .args(FLAGS)
        .output()
        .expect("a C compiler (cc, or $CC)");
    assert!(
        o.status.success(),
        "{prefix}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    dir.join(prefix)
}

/// Runs a harness on `ds` (n, then u and y, native order; f32 or f64) and reads back the
/// numbers it writes.
fn feed(exe: &Path, ds: &Dataset, f32: bool) -> Vec<f64> {
    let mut child = Command::new(exe)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut bytes = (ds.len() as i64).to_ne_bytes().to_vec();
    for ch in [&ds.inputs()[0].data, &ds.outputs()[0].data] {
        for &v in ch.iter() {
            if f32 {
                bytes.extend((v as f32).to_ne_bytes());
            } else {
                bytes.extend(v.to_ne_bytes());
            }
        }
    }
    child.stdin.take().unwrap().write_all(&bytes).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}: the harness failed",
        exe.display()
    );
    if f32 {
        out.stdout
            .chunks_exact(4)
            .map(|b| f32::from_ne_bytes(b.try_into().unwrap()) as f64)
            .collect()
    } else {
        out.stdout
            .chunks_exact(8)
            .map(|b| f64::from_ne_bytes(b.try_into().unwrap()))
            .collect()
    }
}

/// The Rust outputs, free run and one step, from the model's window on (as the C gives them).
fn rust(model: &Model, ds: &Dataset) -> [Vec<f64>; 2] {
    [Mode::FreeRun, Mode::OneStep].map(|mode| {
        let p = model.predict(ds, mode, 0).unwrap();
        assert_eq!(p.first, model.state_samples(0));
        p.outputs[0][p.first..].to_vec()
    })
}

fn assert_bits(what: &str, c: &[f64], rust: &[f64]) {
    assert_eq!(c.len(), rust.len(), "{what}: lengths");
    if let Some(n) = (0..c.len()).find(|&n| c[n].to_bits() != rust[n].to_bits()) {
        panic!(
            "{what}: value {n} differs: C {:e}, Rust {:e}",
            c[n], rust[n]
        );
    }
}

#[test]
fn every_exported_family_gives_the_rust_numbers_bit_for_bit() {
    let (ds, models) = models();
    let dir = tempfile::tempdir().unwrap();
    for (prefix, model) in models {
        let (c_free, c_one) = run_c(dir.path(), prefix, model, Precision::F64, ds);
        let [free, one] = rust(model, ds);
        for (what, c, rust) in [("free run", c_free, free), ("one step", c_one, one)] {
            assert_bits(&format!("{prefix} {what}"), &c, &rust);
        }
    }
}

#[test]
fn the_f32_export_stays_within_its_bound_of_the_f64_inference() {
    let (ds, models) = models();
    // The record as the C reads it in f32.
    let rounded =
        |chs: &[sysid_core::Channel]| chs[0].data.iter().map(|&v| v as f32 as f64).collect();
    let ds32 = Dataset::siso("rounded", FS, rounded(ds.inputs()), rounded(ds.outputs())).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut chaotic = vec![];
    for (prefix, model) in models {
        let (c_free, c_one) = run_c(dir.path(), prefix, model, Precision::F32, ds);
        let ([free, one], [free32, one32]) = (rust(model, ds), rust(model, &ds32));
        let bound = F32Bound::of(model);
        for (what, c, rust, rust32, bound) in [
            ("free run", c_free, free, free32, bound.free_run),
            ("one step", c_one, one, one32, bound.one_step),
        ] {
            assert_eq!(c.len(), rust.len(), "{prefix} {what}: lengths");
            let rms = (rust.iter().map(|v| v * v).sum::<f64>() / rust.len() as f64).sqrt();
            let worst = |other: &[f64]| {
                other
                    .iter()
                    .zip(&rust)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max)
            };
            // How far rounding the inputs alone moves the f64 inference.
            let moved = worst(&rust32) / rms;
            let worst = worst(&c);
            // Shown with --nocapture: the figures the bounds were set from.
            eprintln!(
                "{prefix} {what}: worst {worst:.2e} rad/s, {:.2e} of the RMS {rms:.3} (bound {bound:e}; rounded inputs alone {moved:.1e})",
                worst / rms
            );
            if moved > bound {
                chaotic.push(format!("{prefix} {what}"));
                continue;
            }
            assert!(
                worst <= bound * rms,
                "{prefix} {what}: f32 differs by {worst:e}, beyond {bound:e} of the RMS {rms:e}"
            );
        }
    }
    // Which no float code can follow: the unregularised neural state-space model's free run.
    assert_eq!(chaotic, ["neural_ss_raw free run"]);
}

/// The C harness of an adaptation update: reads n, u and y; writes each sample's prediction,
/// then the tracked values at the end.
fn adapt_harness(prefix: &str, method: &str) -> String {
    let up = prefix.to_ascii_uppercase();
    let m_up = method.to_ascii_uppercase();
    format!(
        r#"#include <stdio.h>
#include <stdlib.h>
#include "{prefix}.h"
int main(void) {{
    long n, i;
    double *u, *y, out, values[{up}_{m_up}_N_VALUES];
    static {prefix}_{method}_state s;
    if (fread(&n, sizeof n, 1, stdin) != 1) return 1;
    u = malloc(sizeof *u * (size_t)n);
    y = malloc(sizeof *y * (size_t)n);
    if (!u || !y || fread(u, sizeof *u, (size_t)n, stdin) != (size_t)n || fread(y, sizeof *y, (size_t)n, stdin) != (size_t)n) return 2;
    {prefix}_{method}_reset(&s);
    for (i = 0; i < n; i++) {{ {prefix}_{method}_update(&s, &u[i], &y[i], &out); fwrite(&out, sizeof out, 1, stdout); }}
    {prefix}_{method}_values(&s, values);
    fwrite(values, sizeof values[0], {up}_{m_up}_N_VALUES, stdout);
    return 0;
}}
"#
    )
}

/// The adaptation update of `settings` exported beside `model` as `prefix`, compiled and run
/// on `ds`: its predictions of every sample and its final values equal the Rust adapter's
/// bit for bit.
fn assert_adaptation_bits(
    dir: &Path,
    prefix: &str,
    model: &Model,
    settings: &AdaptSettings,
    ds: &Dataset,
) {
    let method = settings.method.name();
    let opts = COptions {
        adapt: Some(settings.clone()),
        prefix: prefix.into(),
        sample_rate: FS,
        provenance: vec![],
        precision: Precision::F64,
    };
    let c = feed(
        &compile(dir, model, &opts, &adapt_harness(prefix, method)),
        ds,
        false,
    );
    let mut adapter = adapt::adapter(model, settings, FS, ds).unwrap();
    let out = adapt::run(adapter.as_mut(), ds, None, ds.len());
    assert_bits(
        &format!("{prefix}: predictions"),
        &c[..ds.len()],
        &out.one_step[0],
    );
    assert_bits(
        &format!("{prefix}: values"),
        &c[ds.len()..],
        &adapter.values(),
    );
}

#[test]
fn the_rls_update_in_c_gives_the_rust_numbers_bit_for_bit() {
    let (ds, models) = models();
    let dir = tempfile::tempdir().unwrap();
    let settings = AdaptSettings {
        method: Method::Rls,
        forgetting: 0.999,
        ..AdaptSettings::default()
    };
    for (name, model) in models.iter().filter(|(_, m)| matches!(m, Model::Neural(_))) {
        assert_adaptation_bits(dir.path(), &format!("{name}_rls"), model, &settings, ds);
    }
}

#[test]
fn the_ekf_update_in_c_gives_the_rust_numbers_bit_for_bit() {
    let (ds, models) = models();
    let dir = tempfile::tempdir().unwrap();
    let gimbal = models
        .iter()
        .filter(|(_, m)| matches!(m, Model::Physics(_) | Model::Hybrid(_)));
    for (name, model) in gimbal {
        // Log ratios and the bias's offset; one parameter and several.
        let params = match (model, *name) {
            (Model::Physics(_), _) => vec![FitParam::Inertia, FitParam::Damping, FitParam::Bias],
            (_, "hybrid") => vec![FitParam::Inertia, FitParam::TorqueConstant],
            _ => vec![FitParam::Inertia],
        };
        let settings = AdaptSettings {
            method: Method::Ekf,
            params,
            noise: Some(1e-3),
            ..AdaptSettings::default()
        };
        assert_adaptation_bits(dir.path(), &format!("{name}_ekf"), model, &settings, ds);
    }
}

#[test]
fn bad_export_settings_are_refused_in_words() {
    let physics = Model::Physics(PhysicsModel::new(GimbalParams::thesis_computed()).unwrap());
    for (prefix, fs, words) in [
        ("9lives", FS, "C identifier"),
        ("a-b", FS, "C identifier"),
        ("", FS, "C identifier"),
        ("ok", 0.0, "sample rate"),
    ] {
        let e = c_files(
            &physics,
            &COptions {
                adapt: None,
                prefix: prefix.into(),
                sample_rate: fs,
                provenance: vec![],
                precision: Precision::F64,
            },
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains(words), "{prefix}: {e}");
    }
    // A weight beyond float's range exports only in f64.
    let Model::Neural(ff) = &models().1[0].1 else {
        unreachable!()
    };
    let mut params = ff.params().to_vec();
    params[0] = 1e39;
    let huge = Model::Neural(ff.with_params(params).unwrap());
    let opts = |precision| COptions {
        adapt: None,
        prefix: "huge".into(),
        sample_rate: FS,
        provenance: vec![],
        precision,
    };
    let e = c_files(&huge, &opts(Precision::F32))
        .unwrap_err()
        .to_string();
    assert!(e.contains("1e39") && e.contains("range of float"), "{e}");
    assert!(c_files(&huge, &opts(Precision::F64)).is_ok());
}

/// A nonlinear lag with a network term, stepped by Runge-Kutta, started from the measured
/// output.
const LAG: &str = r#"format = "gimbal-sysid-equations"
format_version = 1
name = "lag"
substeps = 2
[[input]]
name = "u"
[[parameter]]
name = "g"
value = 2.0
free = true
[[parameter]]
name = "tau"
value = 0.01
min = 0
free = true
[[parameter]]
name = "a"
value = 3.0
free = true
[[state]]
name = "x"
derivative = "(g*u - x - a*x^3 + q)/tau - 0.1*sin(x)^2 + tanh x/tau"
start = "rate + 0.5*u"
[[output]]
name = "rate"
equation = "x - 0.01*x^2"
[network]
name = "q"
features = ["x", "u"]
"#;

#[test]
fn models_from_equations_give_the_rust_numbers_bit_for_bit() {
    let (ds, _) = models();
    let part = ds.slice(0..5000).unwrap();
    let gimbal = sysid_io::template("gimbal").unwrap();
    let lag = sysid_io::parse_equations(LAG, Path::new("lag.toml")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    // The gimbal template is affine (the exact discretisation) and starts at rest; the lag
    // is stepped by Runge-Kutta and starts from the window's first sample.
    for (prefix, equations, window) in [("eq_gimbal", gimbal, 0), ("eq_lag", lag, 1)] {
        let settings = Settings::Equations {
            equations,
            settings: sysid_core::equations::EquationSettings {
                hidden: vec![3],
                stop: StopRules {
                    epochs: 2,
                    ..StopRules::default()
                },
                ..Default::default()
            },
        };
        let model = fit(&settings.check(1, 1).unwrap(), &[&part], &[], &mut |_| {
            Control::Continue
        })
        .unwrap()
        .model;
        let (c_free, c_one) = run_c(dir.path(), prefix, &model, Precision::F64, ds);
        let free = model
            .predict(ds, Mode::FreeRun, 0)
            .unwrap()
            .outputs
            .remove(0);
        for (what, c) in [("free run", c_free), ("one step", c_one)] {
            assert_bits(&format!("{prefix} {what}"), &c, &free[window..]);
        }
        let opts = COptions {
            adapt: None,
            prefix: prefix.into(),
            sample_rate: FS,
            provenance: Vec::new(),
            precision: Precision::F32,
        };
        let e = c_files(&model, &opts).unwrap_err().to_string();
        assert!(e.contains("f64 only"), "{e}");
    }
}
