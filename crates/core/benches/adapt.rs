//! The cost of one adaptation update against the 2500 Hz loop's 400 us: RLS on the thesis's
//! NARX-SP 2/2+2 and a NARX 5/5+5, the EKF on the hybrid (8 tanh) and the physics model
//! (adapting the inertia, and the inertia and damping), and LM on a sliding window (1 s,
//! every 0.1 s, 3 iterations) for comparison. Each runs over 40 s of the twin whose
//! inertia steps up 30 % at 10 s, timed per update: the mean, the 99.9th percentile and
//! the worst.
//!
//! `cargo bench -p sysid-core --bench adapt`

use std::time::Instant;
use sysid_core::adapt::{self, AdaptSettings, Method};
use sysid_core::gimbal::{simulate_changing, FitParam, GimbalParams, HybridSettings};
use sysid_core::gimbal::{PhysicsModel, TwinParams};
use sysid_core::narx::{StructureKind, TrainSettings};
use sysid_core::optim::{Control, StopRules};
use sysid_core::signal::{HoldSpacing, RandomSteps, SignalSpec};
use sysid_core::train::{fit, Settings};
use sysid_core::{Dataset, Model};

const FS: f64 = 2500.0;

fn record(seconds: f64, seed: u64, change: bool) -> Dataset {
    let u = SignalSpec::RandomSteps(RandomSteps {
        min: -0.2,
        max: 0.2,
        min_hold: 0.0004,
        max_hold: 0.05,
        hold_spacing: HoldSpacing::Log,
        duration: seconds,
    })
    .generate(FS, seed)
    .unwrap();
    let twin = TwinParams::default();
    let mut heavier = twin.clone();
    heavier.gimbal.inertia *= 1.3;
    let changes = if change {
        vec![(25_000, heavier)]
    } else {
        vec![]
    };
    let y = simulate_changing(&twin, &changes, &u, FS, 5).unwrap().y;
    Dataset::siso("twin", FS, u, y).unwrap()
}

fn trained(settings: Settings, ds: &Dataset) -> Model {
    let checked = settings.check(1, 1).unwrap();
    fit(&checked, &[ds], &[], &mut |_| Control::Continue)
        .unwrap()
        .model
}

fn narx(kind: StructureKind, hidden: usize, lags: usize, ds: &Dataset) -> Model {
    let mut s = TrainSettings::thesis(kind, hidden, (1..=lags).collect(), (1..=lags).collect());
    s.stop.epochs = 20;
    trained(Settings::Narx(s), ds)
}

/// Times every update of `settings.method` on `model` over `ds`.
fn bench(name: &str, model: &Model, settings: AdaptSettings, ds: &Dataset) {
    let mut adapter = adapt::adapter(model, &settings, FS, ds).unwrap();
    let (u, y) = (&ds.inputs()[0].data, &ds.outputs()[0].data);
    let mut times: Vec<f64> = (0..ds.len())
        .map(|n| {
            let t = Instant::now();
            std::hint::black_box(adapter.update(&[u[n]], &[y[n]]));
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    let mean = times.iter().sum::<f64>() / times.len() as f64;
    times.sort_by(f64::total_cmp);
    let p999 = times[times.len() * 999 / 1000];
    let worst = times[times.len() - 1];
    println!(
        "{name:<44} mean {mean:>8.2} us   99.9% {p999:>8.2} us   worst {worst:>9.1} us   ({:.1} % of 400 us at the mean)",
        mean / 4.0
    );
}

fn main() {
    let train = record(20.0, 777, false);
    let ds = record(40.0, 42, true);
    let hybrid = trained(
        Settings::Hybrid {
            start: GimbalParams::thesis_computed(),
            from: None,
            settings: HybridSettings {
                stop: StopRules {
                    epochs: 30,
                    ..StopRules::default()
                },
                ..HybridSettings::default()
            },
        },
        &train,
    );
    let physics = Model::Physics(PhysicsModel::new(GimbalParams::thesis_computed()).unwrap());
    let narx_sp = narx(StructureKind::NarxSp, 2, 2, &train);
    let narx5 = narx(StructureKind::Narx, 5, 5, &train);
    println!(
        "one update on {} samples (40 s at 2500 Hz), this CPU:",
        ds.len()
    );
    let with = |method, params: &[FitParam]| AdaptSettings {
        method,
        params: params.to_vec(),
        ..AdaptSettings::default()
    };
    let j = [FitParam::Inertia];
    let jc = [FitParam::Inertia, FitParam::Damping];
    bench("rls, narx-sp 2/2+2", &narx_sp, with(Method::Rls, &j), &ds);
    bench("rls, narx 5/5+5", &narx5, with(Method::Rls, &j), &ds);
    bench(
        "ekf, hybrid (8 tanh), inertia",
        &hybrid,
        with(Method::Ekf, &j),
        &ds,
    );
    bench(
        "ekf, hybrid (8 tanh), inertia + damping",
        &hybrid,
        with(Method::Ekf, &jc),
        &ds,
    );
    bench(
        "ekf, physics, inertia",
        &physics,
        with(Method::Ekf, &j),
        &ds,
    );
    let window = |params: &[FitParam]| AdaptSettings {
        every: 250,
        ..with(Method::LmWindow, params)
    };
    bench("lm-window, hybrid, inertia", &hybrid, window(&j), &ds);
    bench(
        "lm-window, narx-sp 2/2+2 (all weights)",
        &narx_sp,
        window(&j),
        &ds,
    );
}
