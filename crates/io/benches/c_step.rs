//! The cost of one step of the exported C code, against the 2500 Hz loop's 400 us: the
//! thesis's NARX-SP 2/2+2, a NARX 5/5+5, the hybrid and the physics model, each compiled with
//! `cc -std=c99 -O2` and timed over 10^6 free-run steps by `clock_gettime` in C.
//!
//! Then the cost of one adaptation update in C (RLS on the two networks, the EKF on the
//! hybrid and the physics model adapting the inertia), each update timed over 40 s of the
//! twin whose inertia steps up 30 % at 10 s: the mean, the 99.9th percentile and the worst.
//!
//! `cargo bench -p sysid-io --bench c_step`

use std::io::Write;
use std::process::{Command, Stdio};
use sysid_core::adapt::{AdaptSettings, Method};
use sysid_core::gimbal::FitParam;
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

/// Times every adaptation update over the record on stdin (n, u, y): mean, 99.9th
/// percentile and worst, in ns.
fn adapt_timing_main(prefix: &str, method: &str) -> String {
    format!(
        r#"#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "{prefix}.h"
static int by_value(const void *a, const void *b) {{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}}
int main(void) {{
    static {prefix}_{method}_state s;
    double *u, *y, *t, out, sum = 0.0, total = 0.0;
    struct timespec a, b;
    long n, i;
    if (fread(&n, sizeof n, 1, stdin) != 1) return 1;
    u = malloc(sizeof *u * (size_t)n);
    y = malloc(sizeof *y * (size_t)n);
    t = malloc(sizeof *t * (size_t)n);
    if (!u || !y || !t || fread(u, sizeof *u, (size_t)n, stdin) != (size_t)n || fread(y, sizeof *y, (size_t)n, stdin) != (size_t)n) return 2;
    {prefix}_{method}_reset(&s);
    for (i = 0; i < n; i++) {{
        clock_gettime(CLOCK_MONOTONIC, &a);
        {prefix}_{method}_update(&s, &u[i], &y[i], &out);
        clock_gettime(CLOCK_MONOTONIC, &b);
        t[i] = (b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec);
        total += t[i];
        sum += out;
    }}
    qsort(t, (size_t)n, sizeof *t, by_value);
    printf("%.1f %.1f %.1f %g\n", total / (double)n, t[n * 999 / 1000], t[n - 1], sum);
    return 0;
}}
"#
    )
}

/// 40 s of log-spaced random steps through the twin whose inertia steps up 30 % at 10 s,
/// as the native bytes the timing harness reads.
fn changing_record() -> Vec<u8> {
    use sysid_core::gimbal::{simulate_changing, TwinParams};
    use sysid_core::signal::{HoldSpacing, RandomSteps, SignalSpec};
    let u = SignalSpec::RandomSteps(RandomSteps {
        min: -0.2,
        max: 0.2,
        min_hold: 0.0004,
        max_hold: 0.05,
        hold_spacing: HoldSpacing::Log,
        duration: 40.0,
    })
    .generate(FS, 42)
    .unwrap();
    let twin = TwinParams::default();
    let mut heavier = twin.clone();
    heavier.gimbal.inertia *= 1.3;
    let y = simulate_changing(&twin, &[(25_000, heavier)], &u, FS, 5)
        .unwrap()
        .y;
    let mut bytes = (u.len() as i64).to_ne_bytes().to_vec();
    for v in u.iter().chain(&y) {
        bytes.extend(v.to_ne_bytes());
    }
    bytes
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
    let build = |prefix: &str, model: &Model, adapt: Option<AdaptSettings>, main_c: String| {
        let opts = COptions {
            adapt,
            prefix: prefix.into(),
            sample_rate: FS,
            provenance: vec![],
            precision: Precision::F64,
        };
        let (h, c) = c_files(model, &opts).unwrap();
        std::fs::write(dir.path().join(format!("{prefix}.h")), h).unwrap();
        std::fs::write(dir.path().join(format!("{prefix}.c")), c).unwrap();
        std::fs::write(dir.path().join("main.c"), main_c).unwrap();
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
        dir.path().join(prefix)
    };
    for (prefix, label, model) in &cases {
        let exe = build(prefix, model, None, timing_main(prefix));
        let out = Command::new(exe).output().unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        let ns: f64 = text.split_whitespace().next().unwrap().parse().unwrap();
        println!(
            "{label}: {ns:.1} ns a step ({:.4} % of the 400 us budget at 2500 Hz), {STEPS} free-run steps",
            ns / 400_000.0 * 100.0
        );
    }
    let record = changing_record();
    let with = |method, params: Vec<FitParam>| AdaptSettings {
        method,
        params,
        noise: Some(1e-3),
        ..AdaptSettings::default()
    };
    let updates = [
        ("rls", &cases[0], with(Method::Rls, vec![])),
        ("rls", &cases[1], with(Method::Rls, vec![])),
        ("ekf", &cases[2], with(Method::Ekf, vec![FitParam::Inertia])),
        ("ekf", &cases[3], with(Method::Ekf, vec![FitParam::Inertia])),
    ];
    for (method, (prefix, label, model), settings) in updates {
        let name = format!("{prefix}_{method}");
        let exe = build(
            &name,
            model,
            Some(settings),
            adapt_timing_main(&name, method),
        );
        let mut child = Command::new(exe)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        child.stdin.take().unwrap().write_all(&record).unwrap();
        let out = child.wait_with_output().unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        let ns: Vec<f64> = text
            .split_whitespace()
            .take(3)
            .map(|v| v.parse().unwrap())
            .collect();
        println!(
            "{method} update, {label}: mean {:.2} us, 99.9 % {:.2} us, worst {:.1} us ({:.2} % of 400 us at the mean), 100000 updates on the twin whose inertia steps up 30 %",
            ns[0] / 1e3,
            ns[1] / 1e3,
            ns[2] / 1e3,
            ns[0] / 400_000.0 * 100.0
        );
    }
}
