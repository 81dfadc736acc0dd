//! Model files: exact round trips and refusal of corrupt or future files.

use sysid_core::gimbal::{GimbalParams, PhysicsModel};
use sysid_core::narx::TrainSettings;
use sysid_core::optim::{self, Control};
use sysid_core::train::{self, Outcome, Settings};
use sysid_core::{testsystem, Dataset, Mode, Model, StructureKind};
use sysid_io::{IoError, ModelFile, FORMAT_VERSION};

/// Trains through the core's one door.
fn fit(settings: Settings, ds: &Dataset) -> Outcome {
    let checked = settings.check(ds.n_inputs(), ds.n_outputs()).unwrap();
    train::fit(&checked, &[ds], &[], &mut |_| Control::Continue).unwrap()
}

fn trained() -> (ModelFile, Dataset) {
    let mut rng = sysid_core::rng::seeded(3);
    let u: Vec<f64> = (0..600)
        .map(|_| rand::RngExt::random_range(&mut rng, -1.0..1.0))
        .collect();
    let y = testsystem::add_noise(&testsystem::simulate(&u), 1e-3, 4);
    let ds = Dataset::siso("rt", 100.0, u, y).unwrap();
    let mut settings = TrainSettings::thesis(StructureKind::Narx, 3, vec![0, 1, 2], vec![1, 2]);
    settings.stop.epochs = 15;
    settings.trials = 2;
    let out = fit(Settings::Narx(settings), &ds);
    let file = ModelFile::new(out.model, Some(out.provenance));
    (file, ds)
}

#[test]
fn save_then_load_is_bit_exact_and_predicts_identically() {
    let (file, ds) = trained();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.json");
    file.save(&path).unwrap();
    let loaded = ModelFile::load(&path).unwrap();
    assert_eq!(loaded, file);
    let weights = |f: &ModelFile| match &f.model {
        Model::Neural(m) => m.params().iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        _ => unreachable!("a network was saved"),
    };
    assert_eq!(weights(&loaded), weights(&file));
    for mode in [Mode::OneStep, Mode::KStep(4), Mode::FreeRun] {
        let p = file.model.predict(&ds, mode, 0).unwrap();
        let q = loaded.model.predict(&ds, mode, 0).unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&p.outputs[0]), bits(&q.outputs[0]));
    }
}

/// Saves a valid file, applies `edit` to its JSON text and loads the result.
fn load_edited(edit: impl Fn(String) -> String) -> IoError {
    let (file, _) = trained();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.json");
    file.save(&path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, edit(text)).unwrap();
    ModelFile::load(&path).unwrap_err()
}

#[test]
fn corrupt_and_future_files_are_refused_with_clear_messages() {
    let current = format!("\"format_version\": {FORMAT_VERSION}");
    let future = load_edited(|t| t.replacen(&current, "\"format_version\": 99", 1));
    assert!(
        matches!(future, IoError::FutureModel { found: 99, .. }),
        "{future}"
    );
    assert!(future.to_string().contains("upgrade"));

    let wrong = load_edited(|t| t.replacen("gimbal-sysid-model", "something-else", 1));
    assert!(
        wrong.to_string().contains("not a gimbal-sysid model file"),
        "{wrong}"
    );

    let truncated = load_edited(|t| t[..t.len() / 2].to_string());
    let msg = truncated.to_string();
    assert!(msg.contains("m.json") && msg.contains("line"), "{msg}");

    // One weight too few: the sizes no longer agree.
    let short = load_edited(|t| {
        let at = t.find("\"params\": [").unwrap() + "\"params\": [".len();
        let end = at + t[at..].find(',').unwrap() + 1;
        format!("{}{}", &t[..at], &t[end..])
    });
    assert!(
        short
            .to_string()
            .contains("parameters for a network that has"),
        "{short}"
    );

    let no_version = load_edited(|t| t.replacen("\"format_version\"", "\"version\"", 1));
    assert!(
        no_version.to_string().contains("format_version"),
        "{no_version}"
    );
}

#[test]
fn missing_model_file_names_the_file() {
    let e = ModelFile::load(std::path::Path::new("/nonexistent/model.json")).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/model.json"));
}

#[test]
fn physics_models_round_trip_too() {
    let model = Model::Physics(PhysicsModel::new(GimbalParams::thesis_hand_tuned()).unwrap());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("p.json");
    ModelFile::new(model.clone(), None).save(&path).unwrap();
    assert_eq!(ModelFile::load(&path).unwrap().model, model);
    // A negative inertia in the file is refused, naming the field.
    let text = std::fs::read_to_string(&path).unwrap();
    let inertia = GimbalParams::thesis_hand_tuned().inertia;
    let bad = text.replacen(&format!("\"inertia\": {inertia}"), "\"inertia\": -1.0", 1);
    assert_ne!(bad, text);
    std::fs::write(&path, bad).unwrap();
    let e = ModelFile::load(&path).unwrap_err().to_string();
    assert!(e.contains("inertia"), "{e}");
}

/// Round trip of a state model: the loaded model predicts bit for bit the same, and a file
/// with one parameter missing is refused.
fn state_model_round_trip(model: Model, ds: &Dataset, modes: &[Mode]) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.json");
    ModelFile::new(model.clone(), None).save(&path).unwrap();
    let loaded = ModelFile::load(&path).unwrap();
    assert_eq!(loaded.model, model);
    for &mode in modes {
        let bits = |m: &Model| {
            m.predict(ds, mode, 0).unwrap().outputs[0]
                .iter()
                .map(|v| v.to_bits())
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&loaded.model), bits(&model));
    }
    let text = std::fs::read_to_string(&path).unwrap();
    let at = text.find("\"params\": [").unwrap() + "\"params\": [".len();
    let end = at + text[at..].find(',').unwrap() + 1;
    std::fs::write(&path, format!("{}{}", &text[..at], &text[end..])).unwrap();
    let e = ModelFile::load(&path).unwrap_err().to_string();
    assert!(e.contains("parameters for a model that has"), "{e}");
}

#[test]
fn state_models_round_trip_and_corrupt_ones_are_refused() {
    use sysid_core::gimbal::HybridSettings;
    use sysid_core::ssm::NeuralSsSettings;
    let (_, ds) = trained();
    let quick = optim::StopRules {
        epochs: 3,
        min_grad: 0.0,
        ..optim::StopRules::default()
    };
    let nss = fit(
        Settings::NeuralSs(NeuralSsSettings {
            states: 2,
            encoder_lags: 2,
            hidden: vec![3],
            horizons: vec![50],
            stop: quick,
            ..NeuralSsSettings::default()
        }),
        &ds,
    )
    .model;
    state_model_round_trip(nss, &ds, &[Mode::OneStep, Mode::KStep(5), Mode::FreeRun]);
    // The hybrid on a gimbal record: the physics model's response to a short input.
    let u: Vec<f64> = (0..2500)
        .map(|n| if n % 500 < 250 { 0.2 } else { -0.2 })
        .collect();
    let physics = PhysicsModel::new(GimbalParams::thesis_computed()).unwrap();
    let rest = Dataset::siso("gimbal", 2500.0, u.clone(), vec![0.0; u.len()]).unwrap();
    let y = physics.predict(&rest, 0).unwrap().outputs.remove(0);
    let gimbal = Dataset::siso("gimbal", 2500.0, u, y.iter().map(|v| v * 1.05).collect()).unwrap();
    let hybrid = fit(
        Settings::Hybrid {
            start: GimbalParams::thesis_computed(),
            from: None,
            settings: HybridSettings {
                stop: quick,
                ..HybridSettings::default()
            },
        },
        &gimbal,
    )
    .model;
    state_model_round_trip(hybrid, &gimbal, &[Mode::FreeRun]);
}
