//! The C export computes what the Rust inference computes, bit for bit: every exported
//! family is compiled with `cc -std=c99 -O2 -Wall -Wextra -Werror -pedantic` and run on
//! 100 000 samples of a twin record, free run and one step ahead, against `Model::predict`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use sysid_core::gimbal::{
    simulate, Feature, GimbalParams, HybridSettings, PhysicsModel, TwinParams,
};
use sysid_core::narx::{StructureKind, TrainSettings};
use sysid_core::net::Activation;
use sysid_core::optim::Control;
use sysid_core::optim::StopRules;
use sysid_core::signal::{HoldSpacing, RandomSteps, SignalSpec};
use sysid_core::train::{fit, Settings};
use sysid_core::{Dataset, Mode, Model};
use sysid_io::{c_files, COptions};

const FS: f64 = 2500.0;
const N: usize = 100_000;
const FLAGS: [&str; 7] = [
    "-std=c99",
    "-O2",
    "-Wall",
    "-Wextra",
    "-Werror",
    "-pedantic",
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

fn network(
    kind: StructureKind,
    u_lags: Vec<usize>,
    y_lags: Vec<usize>,
    hidden: Vec<usize>,
    act: Activation,
    ds: &Dataset,
) -> Model {
    let mut s = TrainSettings::thesis(kind, 2, u_lags, y_lags);
    s.hidden = hidden.clone();
    s.activations = vec![act; hidden.len()];
    s.activations.push(Activation::Linear);
    s.stop.epochs = 4;
    let checked = Settings::Narx(s).check(1, 1).unwrap();
    // A slice trains it (the weights need not be good, only not trivial).
    let part = ds.slice(0..5000).unwrap();
    fit(&checked, &[&part], &[], &mut |_| Control::Continue)
        .unwrap()
        .model
}

/// The C harness: reads n, then u and y (f64, native order) from stdin; writes the free
/// run, then the one-step predictions, for samples window..n.
fn harness(prefix: &str) -> String {
    format!(
        r#"#include <stdio.h>
#include <stdlib.h>
#include "{prefix}.h"
int main(void) {{
    long n, i, w = {up}_WINDOW;
    double *u, *y, out;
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

fn compile(dir: &Path, prefix: &str, model: &Model) -> PathBuf {
    let (h, c) = c_files(
        model,
        &COptions {
            prefix: prefix.into(),
            sample_rate: FS,
            provenance: vec!["a test model".into()],
        },
    )
    .unwrap();
    std::fs::write(dir.join(format!("{prefix}.h")), h).unwrap();
    std::fs::write(dir.join(format!("{prefix}.c")), c).unwrap();
    std::fs::write(dir.join(format!("{prefix}_main.c")), harness(prefix)).unwrap();
    let exe = dir.join(prefix);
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
    exe
}

/// The C outputs: free run and one step, from the model's window on.
fn run_c(exe: &Path, ds: &Dataset) -> (Vec<f64>, Vec<f64>) {
    let mut child = Command::new(exe)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut bytes = (ds.len() as i64).to_ne_bytes().to_vec();
    for ch in [&ds.inputs()[0].data, &ds.outputs()[0].data] {
        for v in ch.iter() {
            bytes.extend(v.to_ne_bytes());
        }
    }
    child.stdin.take().unwrap().write_all(&bytes).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    let values: Vec<f64> = out
        .stdout
        .chunks_exact(8)
        .map(|b| f64::from_ne_bytes(b.try_into().unwrap()))
        .collect();
    let half = values.len() / 2;
    (values[..half].to_vec(), values[half..].to_vec())
}

fn assert_bits(what: &str, c: &[f64], rust: &[f64]) {
    assert_eq!(c.len(), rust.len(), "{what}: lengths");
    if let Some(n) = (0..c.len()).find(|&n| c[n].to_bits() != rust[n].to_bits()) {
        panic!(
            "{what}: sample {n} differs: C {:e}, Rust {:e}",
            c[n], rust[n]
        );
    }
}

#[test]
fn every_exported_family_gives_the_rust_numbers_bit_for_bit() {
    let ds = record();
    let dir = tempfile::tempdir().unwrap();
    let models = [
        (
            "ff",
            network(
                StructureKind::Ff,
                vec![0],
                vec![],
                vec![3],
                Activation::Tanh,
                &ds,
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
                &ds,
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
                &ds,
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
                &ds,
            ),
        ),
    ];
    for (prefix, model) in &models {
        let exe = compile(dir.path(), prefix, model);
        let (free, one) = run_c(&exe, &ds);
        let Model::Neural(m) = model else {
            unreachable!()
        };
        let first = m.structure().max_lag();
        let rust_free = model.predict(&ds, Mode::FreeRun, 0).unwrap();
        let rust_one = model.predict(&ds, Mode::OneStep, 0).unwrap();
        assert_eq!(rust_free.first, first);
        assert_bits(
            &format!("{prefix} free run"),
            &free,
            &rust_free.outputs[0][first..],
        );
        assert_bits(
            &format!("{prefix} one step"),
            &one,
            &rust_one.outputs[0][first..],
        );
    }
    // The hybrid: physics and a network torque, from rest; and one seeing all four features.
    for (prefix, features, hidden) in [
        ("hybrid", Feature::MECHANICAL.to_vec(), vec![6]),
        ("hybrid_all", Feature::ALL.to_vec(), vec![4, 3]),
    ] {
        let settings = HybridSettings {
            hidden,
            features,
            stop: StopRules {
                epochs: 3,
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
        let part = ds.slice(0..5000).unwrap();
        let model = fit(&checked, &[&part], &[], &mut |_| Control::Continue)
            .unwrap()
            .model;
        let exe = compile(dir.path(), prefix, &model);
        let (free, one) = run_c(&exe, &ds);
        let rust = model.predict(&ds, Mode::FreeRun, 0).unwrap();
        assert_bits(prefix, &free, &rust.outputs[0]);
        assert_bits(&format!("{prefix} one step"), &one, &rust.outputs[0]);
    }
    // The physics model, discretised at the record's rate, from rest.
    let physics = Model::Physics(PhysicsModel::new(GimbalParams::thesis_computed()).unwrap());
    let exe = compile(dir.path(), "physics", &physics);
    let (free, one) = run_c(&exe, &ds);
    let rust = physics.predict(&ds, Mode::FreeRun, 0).unwrap();
    assert_bits("physics", &free, &rust.outputs[0]);
    assert_bits("physics one step", &one, &rust.outputs[0]);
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
                prefix: prefix.into(),
                sample_rate: fs,
                provenance: vec![],
            },
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains(words), "{prefix}: {e}");
    }
}
