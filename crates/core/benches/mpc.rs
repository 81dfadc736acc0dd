//! The cost of one step of the model predictive controller (the estimator's update and one
//! Gauss-Newton step on the plan) against the 2500 Hz loop's 400 us: on the twin-trained
//! hybrid (8 tanh) and on a neural state-space model of 5 states and 10 tanh units (the
//! physics model as its linear part, see `common/physics_nss.rs`), each closing the loop on
//! the twin on 4 s of the helicopter's base, timed per step: the mean, the median, the
//! 99.9th percentile and the worst; with the loop's jitter and rate error, and the
//! allocations the steps made (none: everything is allocated when the controller is built).
//!
//! `cargo bench -p sysid-core --bench mpc`

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};
use std::time::Instant;
use sysid_core::control::{closed_loop, LoopSpec, ModelMpc, MpcSettings, Regulator};
use sysid_core::gimbal::base_motion::helicopter;
use sysid_core::gimbal::{simulate, GimbalParams, HybridSettings, TwinParams};
use sysid_core::optim::{Control, StopRules};
use sysid_core::signal::{HoldSpacing, RandomSteps, SignalSpec};
use sysid_core::train::{fit, Settings};
use sysid_core::{Dataset, Model};

#[path = "common/physics_nss.rs"]
mod physics_nss;

const FS: f64 = 2500.0;

/// The hybrid the core's tests train: 30 epochs on 20 s of 0.2 V random steps through the
/// twin.
fn twin_hybrid() -> Model {
    let u = SignalSpec::RandomSteps(RandomSteps {
        min: -0.2,
        max: 0.2,
        min_hold: 0.0004,
        max_hold: 0.05,
        hold_spacing: HoldSpacing::Log,
        duration: 20.0,
    })
    .generate(FS, 777)
    .unwrap();
    let y = simulate(&TwinParams::default(), &u, FS, 5).unwrap().y;
    let train = Dataset::siso("train", FS, u, y).unwrap();
    let settings = Settings::Hybrid {
        start: GimbalParams::thesis_computed(),
        from: None,
        settings: HybridSettings {
            stop: StopRules {
                epochs: 30,
                ..StopRules::default()
            },
            ..HybridSettings::default()
        },
    };
    fit(&settings.check(1, 1).unwrap(), &[&train], &[], &mut |_| {
        Control::Continue
    })
    .unwrap()
    .model
}

/// The system allocator, counting allocations: the controller's step should make none.
struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Relaxed);
        unsafe { System.realloc(ptr, layout, size) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// A regulator timed at every step, and the allocations its steps made.
struct Timed<'a> {
    inner: &'a mut dyn Regulator,
    us: Vec<f64>,
    allocations: usize,
}

impl Regulator for Timed<'_> {
    fn fs(&self) -> f64 {
        self.inner.fs()
    }
    fn control(&mut self, r: f64, y: f64) -> f64 {
        let before = ALLOCATIONS.load(Relaxed);
        let t = Instant::now();
        let u = self.inner.control(r, y);
        let elapsed = t.elapsed();
        self.allocations += ALLOCATIONS.load(Relaxed) - before;
        self.us.push(elapsed.as_secs_f64() * 1e6);
        u
    }
}

fn bench(name: &str, model: &Model, settings: &MpcSettings, base: &[f64]) {
    let mut mpc = ModelMpc::of(model, FS, settings).unwrap();
    let mut timed = Timed {
        inner: &mut mpc,
        us: Vec::with_capacity(base.len()),
        allocations: 0,
    };
    let run = closed_loop(
        &LoopSpec {
            twin: &TwinParams::default(),
            base_rate: base,
            command: &[],
            injection: &[],
            seed: 4,
        },
        &mut timed,
    )
    .unwrap();
    let (mut us, allocations) = (timed.us, timed.allocations);
    let mean = us.iter().sum::<f64>() / us.len() as f64;
    us.sort_by(f64::total_cmp);
    let median = us[us.len() / 2];
    let p999 = us[us.len() * 999 / 1000];
    let worst = us[us.len() - 1];
    println!(
        "{name:<34} mean {mean:>7.2} us  median {median:>7.2} us  99.9% {p999:>7.2} us  worst {worst:>8.1} us  ({:.1} % of 400 us at the mean)",
        mean / 4.0
    );
    println!(
        "{:<34} jitter {:.2} urad, rate error {:.4} mrad/s, saturated {:.1} %, failed steps {}, allocations {allocations}",
        "",
        run.jitter_rad * 1e6,
        run.rate_error_rms * 1e3,
        100.0 * run.saturation_share,
        mpc.failures()
    );
}

fn main() {
    let hybrid = twin_hybrid();
    let nss = Model::NeuralSs(physics_nss::physics_nss(FS, 1e-5, 8));
    let base = helicopter(4.0, FS, 2).unwrap();
    let d = MpcSettings::default();
    println!(
        "one MPC step on {} samples (4 s of the helicopter's base at 2500 Hz), this CPU:",
        base.len()
    );
    let sized = |horizon, moves| MpcSettings {
        horizon,
        moves,
        ..d
    };
    for (h, m) in [(d.horizon, d.moves), (30, 3), (100, 10)] {
        bench(
            &format!("hybrid (8 tanh), {h} samples/{m} moves"),
            &hybrid,
            &sized(h, m),
            &base,
        );
    }
    for (h, m) in [(d.horizon, d.moves), (30, 3)] {
        bench(
            &format!("neural-ss (5 x, 10 tanh), {h}/{m}"),
            &nss,
            &sized(h, m),
            &base,
        );
    }
}
