//! The hybrid model's speed on the thesis's random set (20,000 samples of the twin, seed 1):
//! one Levenberg-Marquardt epoch's parts and a whole training (grey-box fit, then 200
//! epochs), as `train --structure hybrid` runs it.
//!
//! `cargo bench -p sysid-core --bench state_models`. Prints medians over repeats.

#[path = "common/timing.rs"]
mod timing;

use std::time::Instant;
use sysid_core::gimbal::datasets::{thesis_sets, FS};
use sysid_core::gimbal::{fit_hybrid, HybridSettings, HybridStart};
use sysid_core::gimbal::{GimbalParams, TwinParams};
use sysid_core::optim::{Control, LeastSquares, StopRules};
use sysid_core::ssm::{SimRecord, Simulation};
use sysid_core::Dataset;
use timing::time;

fn main() {
    let sets = thesis_sets(&TwinParams::default(), 1).expect("the twin runs");
    let random = sets
        .iter()
        .find(|s| s.name == "random")
        .expect("a random set");
    let ds = Dataset::siso("random", FS, random.u.clone(), random.run.y.clone()).unwrap();
    let start = GimbalParams::thesis_computed();
    let defaults = HybridSettings::default();
    let settings = HybridSettings {
        stop: StopRules {
            epochs: 200,
            ..defaults.stop
        },
        ..defaults
    };
    let t = Instant::now();
    let checked = settings.check(HybridStart::Physics(start)).unwrap();
    let out = fit_hybrid(&checked, &[&ds], &[], &mut |_| Control::Continue).unwrap();
    let whole = t.elapsed().as_secs_f64();
    let trained = &out.trials[0];
    println!(
        "hybrid {:?} hidden, {} parameters, {} samples",
        settings.hidden,
        out.model.params().len(),
        ds.len()
    );
    println!(
        "whole training (grey-box fit {} epochs + {} epochs): {:.2} s, final MSE {:.3e} (rad/s)^2",
        trained.phases[0].record.len() - 1,
        trained.record().len() - 1,
        whole,
        trained.mse
    );
    let records = [SimRecord::of(&ds)];
    let model = &out.model;
    let problem = Simulation::full(model, &records, 0);
    let p = model.params().to_vec();
    let np = p.len();
    let (mut jtj, mut jte) = (vec![0.0; np * np], vec![0.0; np]);
    let ne = time(20, || {
        problem.normal_equations(&p, &mut jtj, &mut jte);
    });
    let sse = time(20, || {
        problem.sse(&p);
    });
    println!("normal equations (J^T J, J^T e): {:.2} ms", ne * 1e3);
    println!("simulation error (one trial step): {:.2} ms", sse * 1e3);
    // Whole LM epochs from the trained point: 20 of them, timed by the loop.
    let rules = StopRules {
        epochs: 20,
        min_grad: 0.0,
        ..StopRules::default()
    };
    let t = Instant::now();
    let run = sysid_core::optim::run(
        &problem,
        p.clone(),
        &sysid_core::optim::Algorithm::Lm(settings.lm),
        &rules,
        &mut |_| Control::Continue,
    )
    .unwrap();
    let per_epoch = t.elapsed().as_secs_f64() / (run.record.len() - 1) as f64;
    println!("LM epoch (loop, 20 epochs): {:.2} ms", per_epoch * 1e3);
}
