//! The cost of one step of the exported C code, against the 2500 Hz loop's 400 us: the
//! thesis's NARX-SP 2/2+2, a NARX 5/5+5, the hybrid and the physics model, each compiled with
//! `cc -std=c99 -O2` and timed over 10^6 free-run steps by `clock_gettime` in C.
//!
//! `cargo bench -p sysid-io --bench c_step`

use std::process::Command;
use sysid_core::gimbal::{GimbalParams, HybridSettings, PhysicsModel};
use sysid_core::narx::{StructureKind, TrainSettings};
use sysid_core::optim::Control;
use sysid_core::train::{fit, Settings};
use sysid_core::{Dataset, Model};
use sysid_io::{c_files, COptions, Precision};

const FS: f64 = 2500.0;
const STEPS: u64 = 1_000_000;

fn narx(kind: StructureKind, hidden: usize, u_lags: Vec<usize>, y_lags: Vec<usize>) -> Model {
    let u: Vec<f64> = (0..4000)
        .map(|n| ((n / 37) as f64 * 1.7).sin() * 0.3)
        .collect();
    let y = sysid_core::testsystem::simulate(&u);
    let ds = Dataset::siso("bench", FS, u, y).unwrap();
    let mut s = TrainSettings::thesis(kind, hidden, u_lags, y_lags);
    s.stop.epochs = 3;
    let checked = Settings::Narx(s).check(1, 1).unwrap();
    fit(&checked, &[&ds], &[], &mut |_| Control::Continue)
        .unwrap()
        .model
}

fn hybrid() -> Model {
    let u: Vec<f64> = (0..4000)
        .map(|n| ((n / 37) as f64 * 1.7).sin() * 0.3)
        .collect();
    let twin = sysid_core::gimbal::TwinParams::default();
    let y = sysid_core::gimbal::simulate(&twin, &u, FS, 1).unwrap().y;
    let ds = Dataset::siso("bench", FS, u, y).unwrap();
    let mut settings = HybridSettings::default();
    settings.stop.epochs = 2;
    let checked = Settings::Hybrid {
        start: GimbalParams::thesis_computed(),
        from: None,
        settings,
    }
    .check(1, 1)
    .unwrap();
    fit(&checked, &[&ds], &[], &mut |_| Control::Continue)
        .unwrap()
        .model
}

fn timing_main(prefix: &str) -> String {
    format!(
        r#"#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
#include "{prefix}.h"
int main(void) {{
    {prefix}_state s;
    double u, y, sum = 0.0;
    struct timespec a, b;
    long i;
    {prefix}_reset(&s);
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (i = 0; i < {STEPS}; i++) {{
        u = 0.3 * (double)((i / 500) % 2) - 0.15;
        {prefix}_step(&s, &u, &y);
        sum += y;
    }}
    clock_gettime(CLOCK_MONOTONIC, &b);
    printf("%.1f %g\n", ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / {STEPS}.0, sum);
    return 0;
}}
"#
    )
}

fn main() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "narx_sp_2_2p2",
            "narx-sp 2 hidden, 2+2 delays",
            narx(StructureKind::NarxSp, 2, vec![0, 1, 2], vec![1, 2]),
        ),
        (
            "narx_5_5p5",
            "narx 5 hidden, 5+5 delays",
            narx(StructureKind::Narx, 5, (0..=5).collect(), (1..=5).collect()),
        ),
        (
            "hybrid",
            "hybrid (5 states, 8-neuron torque network)",
            hybrid(),
        ),
        (
            "physics",
            "physics (5 states)",
            Model::Physics(PhysicsModel::new(GimbalParams::thesis_computed()).unwrap()),
        ),
    ];
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    for (prefix, label, model) in &cases {
        let opts = COptions {
            adapt: None,
            prefix: (*prefix).into(),
            sample_rate: FS,
            provenance: vec![],
            precision: Precision::F64,
        };
        let (h, c) = c_files(model, &opts).unwrap();
        std::fs::write(dir.path().join(format!("{prefix}.h")), h).unwrap();
        std::fs::write(dir.path().join(format!("{prefix}.c")), c).unwrap();
        std::fs::write(dir.path().join("main.c"), timing_main(prefix)).unwrap();
        let o = Command::new(&cc)
            .current_dir(dir.path())
            .args([
                "-std=c99",
                "-O2",
                "-o",
                prefix,
                &format!("{prefix}.c"),
                "main.c",
                "-lm",
            ])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let out = Command::new(dir.path().join(prefix)).output().unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        let ns: f64 = text.split_whitespace().next().unwrap().parse().unwrap();
        println!(
            "{label}: {ns:.1} ns a step ({:.4} % of the 400 us budget at 2500 Hz), {STEPS} free-run steps",
            ns / 400_000.0 * 100.0
        );
    }
}
