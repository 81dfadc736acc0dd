//! Identify the gimbal with the hybrid physics + network model, on data measured on the
//! built-in digital twin.
//!
//! The hybrid model is the thesis's linear gimbal model (amplifier, motor, inertia J,
//! flex-pivot spring Ks, viscous damping c, gyro) with a small network torque added to its
//! torque balance:
//!
//! ```text
//! J domega/dt = K I - Ks theta - c omega + bias + T_nn(theta, omega)
//! ```
//!
//! Training first fits the free physical parameters (here J, c and K) by the grey-box fit,
//! then trains them together with the network on the free-run simulation error. The twin
//! has effects the linear model lacks (Dahl friction, cable hysteresis, end stops, a
//! structural mode, sensor noise and delay); the network torque can take up the mechanical
//! ones.
//!
//! Run with `cargo run --release -p sysid-core --example hybrid_on_twin`.

use sysid_core::gimbal::datasets::{thesis_sets, FS};
use sysid_core::gimbal::{GimbalParams, HybridSettings, PhysicsModel, TwinParams, IN_LB};
use sysid_core::optim::{Control, StopRules};
use sysid_core::train::{fit, Settings};
use sysid_core::{Dataset, Mode, Model};

/// Seed of the twin's data sets (excitation and noise).
const SEED: u64 = 1;
/// Training uses the first 3 s of the 8 s random set (7500 samples at 2500 Hz). With this
/// seed the set's later holds drive the gimbal into its +-0.1 rad end stops; those impacts
/// are a hard nonlinearity that a short training of a small network does not capture, and
/// they then spoil the physical parameters too. The first 3 s stay clear of the stops.
const TRAIN_SAMPLES: usize = 7_500;
/// Scoring uses the whole 12 s step set: rest, the 0.5 V step at 1 s, the ring-down.
const TEST_SAMPLES: usize = 30_000;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let t0 = std::time::Instant::now();

    // "Measure" the thesis's seven data sets on the default twin. Each record starts at
    // rest, as the physics and hybrid models assume (they simulate from rest).
    let twin = TwinParams::default();
    let sets = thesis_sets(&twin, SEED)?;
    let record = |name: &str, samples: usize| -> Result<Dataset, Box<dyn std::error::Error>> {
        let set = sets
            .iter()
            .find(|s| s.name == name)
            .ok_or_else(|| format!("the twin has no `{name}` set"))?;
        // Input: amplifier voltage (V); output: the measured gyro rate (rad/s).
        let ds = Dataset::siso(name, FS, set.u.clone(), set.run.y.clone())?;
        Ok(if samples < ds.len() {
            ds.slice(0..samples)?
        } else {
            ds
        })
    };
    let train = record("random", TRAIN_SAMPLES)?;
    let test = record("step", TEST_SAMPLES)?;
    let peak = sets.iter().find(|s| s.name == "random").map_or(0.0, |s| {
        s.run.angle[..train.len()]
            .iter()
            .fold(0.0, |m: f64, a| m.max(a.abs()))
    });
    println!(
        "training on `{}`: {:.1} s, peak |angle| {:.3} rad (end stops at {:.3} rad)",
        train.name(),
        train.len() as f64 / FS,
        peak,
        twin.stops.angle
    );

    // The physics the fit starts from: the thesis's computed values (ch. 5).
    let start = GimbalParams::thesis_computed();

    // A small hybrid: 4 tanh units seeing angle and rate, J, c, K free, a short training.
    // `HybridSettings::default()` brings Marquardt's scale-invariant damping, which the
    // lightly damped simulation needs; the same stop rules serve the grey-box phase.
    let defaults = HybridSettings::default();
    let settings = HybridSettings {
        hidden: vec![4],
        greybox_first: true,
        stop: StopRules {
            epochs: 50,
            ..defaults.stop
        },
        seed: 3,
        ..defaults
    };
    let checked = Settings::Hybrid {
        start,
        from: None,
        settings,
    }
    .check(train.n_inputs(), train.n_outputs())?;
    let outcome = fit(&checked, &[&train], &[], &mut |_| Control::Continue)?;
    let kept = outcome
        .provenance
        .kept()
        .ok_or("training reported no trial")?;
    for phase in &kept.phases {
        println!(
            "phase {:<14} {:>3} epochs, stop: {}, {:.1} s",
            phase.label,
            phase.record.last().map_or(0, |e| e.epoch),
            phase.stop.describe(),
            phase.time_s
        );
    }
    println!(
        "training MSE {:.3e} {}",
        kept.mse,
        checked.settings().mse_unit()
    );

    let Model::Hybrid(hybrid) = &outcome.model else {
        return Err("a hybrid fit returned another model family".into());
    };
    let found = hybrid.physics();
    // The twin's own linear core, for reference: what an ideal identification would find
    // for J and K. (The thesis's computed c is the *total* measured damping, back-EMF
    // included; the model adds the back-EMF damping itself, so the twin's viscous c is lower.)
    let core = twin.gimbal;
    println!("physical parameters (SI; in-lb units in brackets):");
    println!(
        "  {:<20} {:>22} {:>22} {:>22}",
        "", "thesis start", "identified", "twin's linear core"
    );
    let row = |name: &str, unit: &str, get: fn(&GimbalParams) -> f64| {
        let cell = |p: &GimbalParams| format!("{:.4e} [{:.4}]", get(p), get(p) / IN_LB);
        println!(
            "  {:<20} {:>22} {:>22} {:>22}",
            format!("{name} ({unit})"),
            cell(&start),
            cell(&found),
            cell(&core)
        );
    };
    row("J", "kg m^2", |p| p.inertia);
    row("c", "N m s/rad", |p| p.damping);
    row("K", "N m/A", |p| p.torque_constant);
    // The twin's friction and cable hysteresis also dissipate energy; the identified c and
    // the network share that, so c lands near, not on, the twin's viscous value.

    // Free-run fit on a record the model never saw. Physics and hybrid models are
    // output-error models: every prediction is a simulation from rest.
    let before = Model::Physics(PhysicsModel::new(start)?).evaluate(&test, Mode::FreeRun, 0)?[0];
    let after = outcome.model.evaluate(&test, Mode::FreeRun, 0)?[0];
    println!("free run on `{}` ({} samples):", test.name(), after.samples);
    for (label, m) in [("thesis physics", before), ("hybrid", after)] {
        println!(
            "  {label:<15} RMSE {:.4e} rad/s  R^2 {:.4}  fit {:.1} %",
            m.rmse, m.r2, m.fit_pct
        );
    }

    // The claims, checked for CI. Measured with these seeds: J and K within 0.01 % of the
    // twin's, c 8 % above the twin's viscous c (from 66 % above), and the free-run MSE on
    // the step set 60 times below the physics start's. The limits leave margin.
    for (name, got, want) in [
        ("J", found.inertia, core.inertia),
        ("K", found.torque_constant, core.torque_constant),
    ] {
        assert!(
            (got / want - 1.0).abs() < 0.02,
            "identified {name} = {got:.5e}, the twin's is {want:.5e} (limit 2 %)"
        );
    }
    assert!(
        (found.damping - core.damping).abs() < 0.5 * (start.damping - core.damping).abs(),
        "identified c = {:.4e} did not move well towards the twin's {:.4e} from {:.4e}",
        found.damping,
        core.damping,
        start.damping
    );
    assert!(
        after.mse.is_finite() && after.mse < 0.1 * before.mse,
        "the hybrid's free-run MSE {:.3e} on `{}` is not 10 times below its physics start's {:.3e}",
        after.mse,
        test.name(),
        before.mse
    );
    println!("done in {:.1} s", t0.elapsed().as_secs_f64());
    Ok(())
}
