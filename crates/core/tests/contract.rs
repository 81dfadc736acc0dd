//! The one training door, family by family: checked settings in, the observer sees every
//! phase and can cancel, one outcome with one provenance record out.

use std::collections::BTreeSet;
use sysid_core::equations::{
    EquationSettings, Equations, NetworkTerm, Output, Parameter, Quantity, State,
};
use sysid_core::gimbal::{FitSettings, GimbalParams, HybridSettings, PhysicsModel};
use sysid_core::narx::{StructureKind, TrainMode, TrainSettings};
use sysid_core::optim::{Control, StopReason, StopRules};
use sysid_core::ssm::NeuralSsSettings;
use sysid_core::train::{fit, Settings};
use sysid_core::{Dataset, Model};

const FS: f64 = 2500.0;

/// The physics model's response to a square wave, from rest, a little off the thesis's
/// parameters so that every family has something to fit.
fn gimbal_record() -> Dataset {
    let u: Vec<f64> = (0..2500)
        .map(|n| if n % 500 < 250 { 0.2 } else { -0.2 })
        .collect();
    let truth = PhysicsModel::new(GimbalParams {
        damping: 0.015,
        ..GimbalParams::thesis_computed()
    })
    .unwrap();
    let rest = Dataset::siso("square", FS, u.clone(), vec![0.0; u.len()]).unwrap();
    let y = truth.predict(&rest, 0).unwrap().outputs.remove(0);
    Dataset::siso("square", FS, u, y).unwrap()
}

/// A first-order lag with a network term: the smallest model from equations.
fn lag() -> Equations {
    let param = |name: &str, value: f64| Parameter {
        name: name.into(),
        unit: String::new(),
        value,
        min: Some(0.0),
        max: None,
        free: true,
    };
    Equations {
        format: None,
        format_version: None,
        name: "lag".into(),
        description: String::new(),
        substeps: 1,
        inputs: vec![Quantity {
            name: "u".into(),
            unit: "V".into(),
        }],
        parameters: vec![param("gain", 0.5), param("tau", 0.1)],
        states: vec![State {
            name: "x".into(),
            unit: "rad/s".into(),
            derivative: "(gain*u - x)/tau + q".into(),
            start: "0".into(),
        }],
        outputs: vec![Output {
            name: "y".into(),
            unit: "rad/s".into(),
            equation: "x".into(),
        }],
        network: Some(NetworkTerm {
            name: "q".into(),
            unit: "rad/s^2".into(),
            features: vec!["x".into()],
            scale: 1.0,
        }),
    }
}

/// One settings of each family, a few epochs each, two trials where the family has them.
fn every_family() -> Vec<(&'static str, Settings)> {
    let quick = StopRules {
        epochs: 3,
        min_grad: 0.0,
        ..StopRules::default()
    };
    let mut narx = TrainSettings::thesis(StructureKind::Narx, 2, vec![0, 1, 2], vec![1, 2]);
    narx.mode = TrainMode::FreeRun;
    narx.horizons = vec![100];
    narx.stop = quick;
    narx.trials = 2;
    vec![
        ("narx", Settings::Narx(narx)),
        (
            "grey-box",
            Settings::GreyBox {
                start: GimbalParams::thesis_computed(),
                settings: FitSettings {
                    stop: quick,
                    ..FitSettings::default()
                },
            },
        ),
        (
            "hybrid",
            Settings::Hybrid {
                start: GimbalParams::thesis_computed(),
                from: None,
                settings: HybridSettings {
                    hidden: vec![3],
                    stop: quick,
                    trials: 2,
                    ..HybridSettings::default()
                },
            },
        ),
        (
            "neural-ss",
            Settings::NeuralSs(NeuralSsSettings {
                states: 2,
                encoder_lags: 2,
                hidden: vec![3],
                horizons: vec![200],
                stop: quick,
                trials: 2,
                ..NeuralSsSettings::default()
            }),
        ),
        (
            "equations",
            Settings::Equations {
                equations: lag(),
                settings: EquationSettings {
                    hidden: vec![3],
                    stop: quick,
                    trials: 2,
                    ..EquationSettings::default()
                },
            },
        ),
    ]
}

#[test]
fn every_family_trains_through_the_one_door() {
    let data = gimbal_record();
    let validation = data.slice(1500..2500).unwrap();
    for (family, settings) in every_family() {
        let checked = settings.check(1, 1).unwrap();
        let mut seen = BTreeSet::new();
        let outcome = fit(&checked, &[&data], &[&validation], &mut |p| {
            seen.insert(p.phase.to_string());
            Control::Continue
        })
        .unwrap_or_else(|e| panic!("{family}: {e}"));
        let p = &outcome.provenance;
        assert_eq!(&p.settings, checked.settings(), "{family}");
        assert_eq!(p.data.len(), 1, "{family}");
        assert_eq!((p.data[0].samples, p.data[0].fs), (2500, FS), "{family}");
        assert_eq!(p.validation.len(), 1, "{family}");
        let kept = p
            .kept()
            .unwrap_or_else(|| panic!("{family}: no kept trial"));
        assert!(kept.mse.is_finite() && kept.val_mse.is_some(), "{family}");
        for trial in &p.trials {
            assert!(!trial.phases.is_empty(), "{family}");
            for phase in &trial.phases {
                // Every phase has its epochs (epoch 0 first), its stop and its time.
                assert_eq!(phase.record[0].epoch, 0, "{family} {}", phase.label);
                assert!(phase.time_s >= 0.0, "{family} {}", phase.label);
                assert!(
                    seen.contains(&phase.label),
                    "{family}: {} unseen",
                    phase.label
                );
            }
        }
        // The best of the trials by validation MSE is the one kept.
        let best = p
            .trials
            .iter()
            .map(|t| t.val_mse.unwrap())
            .fold(f64::INFINITY, f64::min);
        assert_eq!(kept.val_mse, Some(best), "{family}");
        let model_family = match outcome.model {
            Model::Neural(_) => "narx",
            Model::Physics(_) => "grey-box",
            Model::Hybrid(_) => "hybrid",
            Model::NeuralSs(_) => "neural-ss",
            Model::Equations(_) => "equations",
        };
        assert_eq!(model_family, family);
    }
}

#[test]
fn every_family_stops_at_once_when_cancelled() {
    let data = gimbal_record();
    for (family, settings) in every_family() {
        let checked = settings.check(1, 1).unwrap();
        let outcome = fit(&checked, &[&data], &[], &mut |_| Control::Cancel)
            .unwrap_or_else(|e| panic!("{family}: {e}"));
        for trial in &outcome.provenance.trials {
            assert_eq!(trial.stop(), StopReason::Cancelled, "{family}");
            assert_eq!(trial.epochs(), 0, "{family}");
        }
    }
}

#[test]
fn settings_are_refused_at_the_door_with_the_field_named() {
    // The gimbal's families take one input and one output.
    let hybrid = &every_family()[2].1;
    let e = hybrid.check(2, 1).unwrap_err().to_string();
    assert!(e.contains("one input"), "{e}");
    let zero = Settings::NeuralSs(NeuralSsSettings {
        trials: 0,
        ..NeuralSsSettings::default()
    });
    assert!(zero.check(1, 1).unwrap_err().to_string().contains("trials"));
    let empty = Settings::GreyBox {
        start: GimbalParams::thesis_computed(),
        settings: FitSettings {
            free: Vec::new(),
            ..FitSettings::default()
        },
    };
    assert!(empty.check(1, 1).unwrap_err().to_string().contains("free"));
}
