//! The determinism rules of the kernel choice (`sysid_core::kernels`): for every choice,
//! results do not depend on the thread count; the portable kernels give the same bits on
//! AVX2 and on SSE2 vectors; the fused ones stay within rounding of them; the model's
//! provenance records the variant. One test, since the choice is global to the process.

use rand::RngExt;
use sysid_core::kernels::{self, KernelChoice, KernelVariant};
use sysid_core::narx::{StructureKind, TrainMode, TrainSettings};
use sysid_core::optim::Control;
use sysid_core::rng::seeded;
use sysid_core::ssm::NeuralSsSettings;
use sysid_core::train::{fit, Outcome, Settings};
use sysid_core::Dataset;

fn data() -> Dataset {
    let mut rng = seeded(50);
    let u: Vec<f64> = (0..3000).map(|_| rng.random_range(-1.0..1.0)).collect();
    let y = sysid_core::testsystem::simulate(&u);
    Dataset::siso("kernels", 1.0, u, y).unwrap()
}

/// The three families whose arithmetic the choice covers: series-parallel, free run (its
/// sensitivity recursion and blocked fold) and a state model (the fold of `ssm`).
fn families() -> Vec<(&'static str, Settings)> {
    let mut sp = TrainSettings::thesis(StructureKind::NarxSp, 4, vec![0, 1, 2], vec![1, 2]);
    sp.stop.epochs = 5;
    let mut fr = sp.clone();
    fr.structure = StructureKind::Narx;
    fr.mode = TrainMode::FreeRun;
    let ss = NeuralSsSettings {
        states: 2,
        encoder_lags: 2,
        hidden: vec![4],
        horizons: vec![100],
        ..NeuralSsSettings::default()
    };
    let mut ss = ss;
    ss.stop.epochs = 4;
    vec![
        ("narx-sp one-step", Settings::Narx(sp)),
        ("narx free run", Settings::Narx(fr)),
        ("neural-ss", Settings::NeuralSs(ss)),
    ]
}

fn train(settings: &Settings, ds: &Dataset, threads: usize) -> Outcome {
    let checked = settings.check(1, 1).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| fit(&checked, &[ds], &[], &mut |_| Control::Continue).unwrap())
}

fn params(o: &Outcome) -> Vec<f64> {
    serde_json::to_value(&o.model)
        .map(|v| {
            let mut out = Vec::new();
            collect_numbers(&v, &mut out);
            out
        })
        .unwrap()
}

fn collect_numbers(v: &serde_json::Value, out: &mut Vec<f64>) {
    match v {
        serde_json::Value::Number(n) => out.push(n.as_f64().unwrap()),
        serde_json::Value::Array(a) => a.iter().for_each(|x| collect_numbers(x, out)),
        serde_json::Value::Object(o) => o.values().for_each(|x| collect_numbers(x, out)),
        _ => {}
    }
}

#[test]
fn kernel_choices_keep_their_determinism_rules() {
    let ds = data();
    for (name, settings) in families() {
        let mut by_choice = Vec::new();
        for choice in [
            KernelChoice::Native,
            KernelChoice::Portable,
            KernelChoice::Sse2,
        ] {
            kernels::select(choice);
            let one = train(&settings, &ds, 1);
            let two = train(&settings, &ds, 2);
            assert_eq!(
                params(&one),
                params(&two),
                "{name}, {choice:?}: 1 and 2 threads differ"
            );
            let expected = match choice {
                KernelChoice::Native
                    if cfg!(target_arch = "x86_64")
                        && std::arch::is_x86_feature_detected!("avx2")
                        && std::arch::is_x86_feature_detected!("fma") =>
                {
                    KernelVariant::Avx2Fma
                }
                _ => KernelVariant::Portable,
            };
            assert_eq!(one.provenance.kernels, Some(expected), "{name}, {choice:?}");
            by_choice.push(one);
        }
        kernels::select(KernelChoice::Native);
        let [native, portable, sse2] = &by_choice[..] else {
            unreachable!()
        };
        assert_eq!(
            params(portable),
            params(sse2),
            "{name}: the portable kernels on AVX2 and on SSE2 differ"
        );
        if native.provenance.kernels == Some(KernelVariant::Avx2Fma) {
            // One rounding instead of two moves the bits: the fused path ran.
            assert_ne!(
                params(native),
                params(portable),
                "{name}: FMA changed nothing"
            );
        }
        let mse = |o: &Outcome| o.provenance.kept().unwrap().mse;
        let (a, b) = (mse(native), mse(portable));
        assert!(
            (a - b).abs() <= 1e-6 * b,
            "{name}: fused {a:e} and portable {b:e} training errors are further apart than rounding explains"
        );
    }
}
