//! `gimbal-sysid export`: trained models (a network, in f64 and f32, a hybrid, a neural
//! state-space model) as C99 that compiles cleanly; bad settings refused in words. (Bit-identity with the Rust inference
//! is tested in `crates/io/tests/c_export.rs`.)

mod common;

use common::*;
use std::process::Command;

#[test]
fn a_trained_model_exports_as_c_that_compiles_without_a_warning() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    ok(dir, &["datasets", "--out", "sets"]);
    quick_model(dir, "sets/random.csv", "thesis-net.json", &[]);
    let said = ok(dir, &["export", "--model", "thesis-net.json", "--out", "c"]);
    assert!(said.contains("at 2500 Hz"), "{said}");
    // The prefix comes from the file name, made a C identifier.
    let h = std::fs::read_to_string(dir.join("c/thesis_net.h")).unwrap();
    for needle in [
        "thesis_net_step",
        "thesis_net_predict",
        "THESIS_NET_WINDOW 2",
        "sets/random.csv",
        "sha256",
    ] {
        assert!(h.contains(needle), "{needle}:\n{h}");
    }
    compiles(&dir.join("c"), "thesis_net.c");
    // In float: the state, weights and arithmetic, and the bound it keeps, in the header.
    let said = ok(
        dir,
        &[
            "export",
            "--model",
            "thesis-net.json",
            "--out",
            "c",
            "--prefix",
            "thesis_f32",
            "--precision",
            "f32",
        ],
    );
    assert!(said.contains("in float"), "{said}");
    let h = std::fs::read_to_string(dir.join("c/thesis_f32.h")).unwrap();
    for needle in ["computed in float", "const float *u", "float u[1]"] {
        assert!(h.contains(needle), "{needle}:\n{h}");
    }
    compiles(&dir.join("c"), "thesis_f32.c");
    ok(
        dir,
        &[
            "export",
            "--model",
            "thesis-net.json",
            "--out",
            "c",
            "--prefix",
            "gimbal_rate",
        ],
    );
    assert!(dir.join("c/gimbal_rate.c").exists());
    fails(
        dir,
        &[
            "export",
            "--model",
            "thesis-net.json",
            "--out",
            "c",
            "--prefix",
            "9lives",
        ],
        &["9lives", "C identifier"],
    );
    ok(
        dir,
        &[
            "train",
            "--data",
            "sets/random.csv",
            "--structure",
            "hybrid",
            "--hidden",
            "2",
            "--epochs",
            "1",
            "-o",
            "h.json",
        ],
    );
    ok(dir, &["export", "--model", "h.json", "--out", "c"]);
    assert!(std::fs::read_to_string(dir.join("c/h.c"))
        .unwrap()
        .contains("TORQUE"));
    ok(
        dir,
        &[
            "train",
            "--data",
            "sets/random.csv",
            "--structure",
            "neural-ss",
            "--states",
            "2",
            "--hidden",
            "2",
            "--epochs",
            "1",
            "-o",
            "n.json",
        ],
    );
    ok(dir, &["export", "--model", "n.json", "--out", "c"]);
    let h = std::fs::read_to_string(dir.join("c/n.h")).unwrap();
    assert!(h.contains("neural state-space model"), "{h}");
    compiles(&dir.join("c"), "n.c");
    fails(
        dir,
        &["export", "--model", "sets/random.csv", "--out", "c"],
        &["random.csv"],
    );
    // The adaptation updates beside their models.
    ok(
        dir,
        &[
            "export", "--model", "h.json", "--out", "c", "--prefix", "h_ekf", "--adapt", "ekf",
            "--params", "j,k", "--noise", "1e-3",
        ],
    );
    let h = std::fs::read_to_string(dir.join("c/h_ekf.h")).unwrap();
    assert!(
        h.contains("h_ekf_ekf_update") && h.contains("inertia, torque-constant"),
        "{h}"
    );
    compiles(&dir.join("c"), "h_ekf.c");
    ok(
        dir,
        &[
            "export",
            "--model",
            "thesis-net.json",
            "--out",
            "c",
            "--prefix",
            "net_rls",
            "--adapt",
            "rls",
            "--forgetting",
            "0.999",
        ],
    );
    compiles(&dir.join("c"), "net_rls.c");
    for (args, words) in [
        (
            &["--model", "h.json", "--adapt", "ekf"][..],
            &["--noise"][..],
        ),
        (
            &["--model", "h.json", "--adapt", "rls"],
            &["rls", "network"],
        ),
        (
            &[
                "--model", "h.json", "--adapt", "ekf", "--params", "ks", "--noise", "1e-3",
            ],
            &["spring"],
        ),
        (
            &[
                "--model",
                "thesis-net.json",
                "--adapt",
                "rls",
                "--precision",
                "f32",
            ],
            &["f64 only"],
        ),
        (
            &["--model", "thesis-net.json", "--adapt", "lm-window"],
            &["lm-window"],
        ),
        (
            &[
                "--model",
                "thesis-net.json",
                "--adapt",
                "rls",
                "--forgetting",
                "2",
            ],
            &["forgetting"],
        ),
    ] {
        let mut all = vec!["export", "--out", "c"];
        all.extend_from_slice(args);
        fails(dir, &all, words);
    }
}

/// `file` compiles as C99 with every warning an error, float never promoted to double.
fn compiles(dir: &std::path::Path, file: &str) {
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let o = Command::new(cc)
        .current_dir(dir)
        .args([
            "-std=c99",
            "-O2",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-pedantic",
            "-Wdouble-promotion",
            "-c",
            file,
        ])
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{file}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}
