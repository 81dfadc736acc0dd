//! The workflow end to end, on small records and few epochs: train, eval, and the
//! ways of choosing data, structure, algorithm and mode.

mod common;

use common::*;
use std::path::Path;
use sysid_core::train::Settings;
use sysid_core::Mode;
use sysid_io::{read_dataset, ModelFile, ReadOptions};
use tempfile::TempDir;

/// `eval --json` parsed.
fn eval_json(dir: &Path, args: &[&str]) -> serde_json::Value {
    let mut all = vec!["eval", "--json"];
    all.extend_from_slice(args);
    let out = ok(dir, &all);
    serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("not JSON ({e}): {out}"))
}

/// A directory with `train.csv` and `test.csv` (400 samples each).
fn records() -> TempDir {
    let d = TempDir::new().unwrap();
    write_record(d.path(), "train.csv", 400, 1);
    write_record(d.path(), "test.csv", 400, 2);
    d
}

#[test]
fn train_then_eval_json_gives_every_metric() {
    let d = records();
    let out = quick_model(d.path(), "train.csv", "model.json", &[]);
    assert!(out.contains("model written to model.json"), "{out}");
    let m = eval_json(d.path(), &["--model", "model.json", "--data", "test.csv"]);
    for key in ["mse", "rmse", "error_pct", "r2", "r2_det", "fit_pct"] {
        assert!(m[key].is_number(), "`{key}` missing or not a number: {m}");
    }
    assert_eq!(m["mode"], "one-step");
    assert_eq!(m["samples"], 398, "400 samples less the 2 of the delays");
    let mse = m["mse"].as_f64().unwrap();
    let rmse = m["rmse"].as_f64().unwrap();
    assert!((rmse * rmse - mse).abs() <= 1e-12 * mse.max(1e-300), "{m}");
    assert_eq!(m["outputs"].as_array().unwrap().len(), 1);
    assert_eq!(m["outputs"][0]["output"], "y");
    assert_eq!(m["outputs"][0]["mse"], m["mse"]);
}

#[test]
fn every_structure_trains_and_evaluates() {
    let d = records();
    for s in ["ff", "ftdnn", "narx", "narx-sp"] {
        let model = format!("{s}.json");
        let out = quick_model(d.path(), "train.csv", &model, &["--structure", s]);
        assert!(out.starts_with(&format!("{s} ")), "{out}");
        let m = eval_json(d.path(), &["--model", &model, "--data", "test.csv"]);
        // narx is a simulation model; the others predict.
        let mode = if s == "narx" { "free-run" } else { "one-step" };
        assert_eq!(m["mode"], mode, "{s}");
        let lag = if s == "ff" { 0 } else { 2 };
        assert_eq!(m["samples"], 400 - lag, "{s}");
    }
}

#[test]
fn every_algorithm_trains() {
    let d = records();
    for a in ["lm", "gdm", "gdm-seq", "rprop"] {
        let model = format!("{a}.json");
        let out = quick_model(d.path(), "train.csv", &model, &["--algorithm", a]);
        assert!(out.contains(&format!("; {a} on 1 record(s)")), "{out}");
        assert!(out.contains("<- kept"), "{out}");
        eval_json(d.path(), &["--model", &model, "--data", "test.csv"]);
    }
}

#[test]
fn several_trials_keep_one() {
    let d = records();
    let out = quick_model(
        d.path(),
        "train.csv",
        "m.json",
        &["--trials", "3", "--seed", "7"],
    );
    assert_eq!(out.matches("<- kept").count(), 1, "{out}");
    for seed in ["7", "8", "9"] {
        assert!(
            out.lines()
                .any(|l| l.split_whitespace().nth(1) == Some(seed)),
            "no trial with seed {seed}:\n{out}"
        );
    }
    let file = ModelFile::load(&d.path().join("m.json")).unwrap();
    let t = file.provenance.unwrap();
    assert_eq!(t.trials.len(), 3);
}

#[test]
fn every_mode_evaluates() {
    let d = records();
    quick_model(d.path(), "train.csv", "m.json", &[]);
    let base = ["--model", "m.json", "--data", "test.csv", "--mode"];
    let mut mse = Vec::new();
    for mode in ["one-step", "k-step:5", "free-run"] {
        let mut args = base.to_vec();
        args.push(mode);
        let m = eval_json(d.path(), &args);
        assert_eq!(m["mode"], mode);
        mse.push(m["mse"].as_f64().unwrap());
        // The text report says the mode too.
        let text = ok(d.path(), &[&["eval"][..], &args].concat());
        assert!(text.starts_with(&format!("{mode} on test.csv")), "{text}");
    }
    // k-step:1 is one-step; a horizon past the record is the free run.
    let one = eval_json(d.path(), &[&base[..], &["k-step:1"]].concat());
    assert_eq!(one["mse"].as_f64().unwrap(), mse[0]);
    let long = eval_json(d.path(), &[&base[..], &["k-step:100000"]].concat());
    assert_eq!(long["mse"].as_f64().unwrap(), mse[2]);
    // --init leaves samples unscored.
    let m = eval_json(
        d.path(),
        &[&base[..], &["one-step", "--init", "100"]].concat(),
    );
    assert_eq!(m["samples"], 300);
}

#[test]
fn thesis_layout_trains_as_is() {
    let d = TempDir::new().unwrap();
    write_thesis(d.path(), "run1.txt", 300, 3);
    let r = run(
        d.path(),
        &[
            "train", "--data", "run1.txt", "-o", "m.json", "--epochs", "3", "--quiet",
        ],
    );
    assert!(r.ok(), "{}", r.stderr);
    // The rate is assumed, and said so.
    assert!(r.stderr.contains("assuming 2500 Hz"), "{}", r.stderr);
    let file = ModelFile::load(&d.path().join("m.json")).unwrap();
    let data = &file.provenance.unwrap().data[0];
    assert_eq!((data.samples, data.fs), (300, 2500.0));
    // Also comma and semicolon separated, and with --fs.
    let text = std::fs::read_to_string(d.path().join("run1.txt")).unwrap();
    write(d.path(), "run1.csv", &text.replace(' ', ","));
    ok(
        d.path(),
        &[
            "train", "--data", "run1.csv", "-o", "m.json", "--epochs", "2", "--fs", "1000",
        ],
    );
    let file = ModelFile::load(&d.path().join("m.json")).unwrap();
    assert_eq!(file.provenance.unwrap().data[0].fs, 1000.0);
    eval_json(d.path(), &["--model", "m.json", "--data", "run1.txt"]);
}

/// A file with extra columns around the signals: t, note, volts [V], y_true, angle [rad].
fn wide_file(dir: &Path) {
    let u = excitation(300, 4);
    let y = respond(&u);
    let mut text = String::from("t,note,volts [V],y_true,angle [rad]\n");
    for i in 0..u.len() {
        text.push_str(&format!(
            "{},run a,{},{},{}\n",
            i as f64 / 500.0,
            u[i],
            y[i] * 2.0,
            y[i]
        ));
    }
    write(dir, "wide.csv", &text);
}

#[test]
fn columns_chosen_by_name_and_by_number() {
    let d = TempDir::new().unwrap();
    wide_file(d.path());
    let by_name = &["--inputs", "volts", "--outputs", "angle"];
    let by_number = &["--inputs", "3", "--outputs", "5"];
    for (i, sel) in [by_name, by_number].into_iter().enumerate() {
        let model = format!("m{i}.json");
        let out = quick_model(d.path(), "wide.csv", &model, sel);
        assert!(out.contains("output angle"), "{out}");
        // The unit from the header is reported.
        assert!(out.contains(" rad "), "{out}");
        let file = ModelFile::load(&d.path().join(&model)).unwrap();
        assert_eq!(file.provenance.unwrap().data[0].fs, 500.0);
    }
    // The same columns give the same model.
    assert_eq!(
        ModelFile::load(&d.path().join("m0.json")).unwrap().model,
        ModelFile::load(&d.path().join("m1.json")).unwrap().model
    );
    let m = eval_json(
        d.path(),
        &[
            "--model",
            "m0.json",
            "--data",
            "wide.csv",
            "--inputs",
            "volts",
            "--outputs",
            "5",
        ],
    );
    assert_eq!(m["outputs"][0]["output"], "angle");
}

#[test]
fn range_selects_samples() {
    let d = records();
    let out = quick_model(d.path(), "train.csv", "m.json", &["--range", "100:300"]);
    assert!(out.contains("200 samples"), "{out}");
    let file = ModelFile::load(&d.path().join("m.json")).unwrap();
    let data = &file.provenance.unwrap().data[0];
    assert_eq!((data.range, data.samples), (Some((100, 300)), 200));
    let m = eval_json(
        d.path(),
        &["--model", "m.json", "--data", "test.csv", "--range", "350:"],
    );
    assert_eq!(m["samples"], 48);
    let m = eval_json(
        d.path(),
        &["--model", "m.json", "--data", "test.csv", "--range", ":50"],
    );
    assert_eq!(m["samples"], 48);
}

#[test]
fn several_data_files() {
    let d = records();
    write_record(d.path(), "more.csv", 250, 5);
    let out = ok(
        d.path(),
        &[
            "train",
            "--data",
            "train.csv",
            "--data",
            "more.csv",
            "-o",
            "m.json",
            "--epochs",
            "3",
            "--quiet",
        ],
    );
    assert!(out.contains("on 2 record(s), 650 samples"), "{out}");
    for f in ["train.csv", "more.csv"] {
        assert!(out.contains(&format!("on training data {f}")), "{out}");
    }
    let file = ModelFile::load(&d.path().join("m.json")).unwrap();
    let data = file.provenance.unwrap().data;
    assert_eq!(data.len(), 2);
    assert_eq!(data[1].samples, 250);
    assert_eq!(data[0].sha256.as_ref().map(String::len), Some(64));
    // eval reports each file.
    let out = ok(
        d.path(),
        &[
            "eval", "--model", "m.json", "--data", "test.csv", "--data", "more.csv",
        ],
    );
    assert_eq!(out.lines().count(), 2, "{out}");
}

#[test]
fn saved_model_predicts_bit_for_bit() {
    let d = records();
    let trained = quick_model(d.path(), "train.csv", "m.json", &[]);
    // The figures printed after training are those eval gives on the same file.
    let printed = trained
        .lines()
        .find(|l| l.starts_with("one-step on training data train.csv"))
        .expect("training metrics printed")
        .replace("training data ", "");
    let evaluated = ok(
        d.path(),
        &["eval", "--model", "m.json", "--data", "train.csv"],
    );
    assert_eq!(evaluated.trim(), printed);

    // eval is deterministic, and equals the library's figures on the loaded model exactly.
    let args = [
        "--model", "m.json", "--data", "test.csv", "--mode", "free-run",
    ];
    let a = eval_json(d.path(), &args);
    assert_eq!(a, eval_json(d.path(), &args));
    let path = d.path().join("m.json");
    let file = ModelFile::load(&path).unwrap();
    let ds = read_dataset(&d.path().join("test.csv"), &ReadOptions::default())
        .unwrap()
        .dataset;
    let metrics = file.model.evaluate(&ds, Mode::FreeRun, 0).unwrap();
    assert_eq!(
        a["mse"].as_f64().unwrap().to_bits(),
        metrics[0].mse.to_bits()
    );
    assert_eq!(a["r2"].as_f64().unwrap().to_bits(), metrics[0].r2.to_bits());

    // Saving what was loaded gives the same bytes, and the same predictions.
    let again = d.path().join("again.json");
    file.save(&again).unwrap();
    assert_eq!(
        std::fs::read(&path).unwrap(),
        std::fs::read(&again).unwrap()
    );
    let reloaded = ModelFile::load(&again).unwrap();
    for mode in [Mode::OneStep, Mode::KStep(5), Mode::FreeRun] {
        let p = file.model.predict(&ds, mode, 0).unwrap();
        let q = reloaded.model.predict(&ds, mode, 0).unwrap();
        let bits = |v: &Vec<Vec<f64>>| -> Vec<u64> { v[0].iter().map(|x| x.to_bits()).collect() };
        assert_eq!(bits(&p.outputs), bits(&q.outputs), "{mode}");
    }
}

#[test]
fn training_is_reproducible() {
    let d = records();
    quick_model(d.path(), "train.csv", "a.json", &["--seed", "3"]);
    quick_model(d.path(), "train.csv", "b.json", &["--seed", "3"]);
    let a = ModelFile::load(&d.path().join("a.json")).unwrap();
    let b = ModelFile::load(&d.path().join("b.json")).unwrap();
    assert_eq!(a.model, b.model);
}

#[test]
fn train_replaces_an_existing_model_atomically() {
    let d = records();
    std::fs::write(d.path().join("m.json"), "old").unwrap();
    quick_model(d.path(), "train.csv", "m.json", &[]);
    ModelFile::load(&d.path().join("m.json")).unwrap();
    assert!(
        temp_files(d.path()).is_empty(),
        "{:?}",
        temp_files(d.path())
    );
}

/// The paragraph of `--help` that documents `flag`.
fn help_of(help: &str, flag: &str) -> String {
    let mut block = String::new();
    let mut inside = false;
    for line in help.lines() {
        let t = line.trim_start();
        if t.starts_with('-') {
            let names = t.split(['<', ' ']).collect::<Vec<_>>();
            inside = names.iter().any(|n| n.trim_end_matches(',') == flag);
        } else if !line.starts_with(' ') {
            inside = false;
        }
        if inside {
            block.push_str(line);
            block.push('\n');
        }
    }
    assert!(!block.is_empty(), "`{flag}` not in:\n{help}");
    block
}

#[test]
fn help_gives_units() {
    let d = TempDir::new().unwrap();
    let cases: &[(&str, &[(&str, &str)])] = &[
        (
            "train",
            &[
                ("--fs", "(Hz)"),
                ("--time", "(s)"),
                ("--range", "Samples"),
                ("--hidden", "neurons"),
                ("--input-delays", "samples"),
                ("--output-delays", "samples"),
                ("--time-limit", "(s)"),
            ],
        ),
        (
            "eval",
            &[
                ("--fs", "(Hz)"),
                ("--time", "(s)"),
                ("--range", "Samples"),
                ("--init", "(samples)"),
            ],
        ),
        (
            "signal",
            &[
                ("--fs", "(Hz)"),
                ("--amplitude", "(V)"),
                ("--duration", "(s)"),
                ("--freqs", "(Hz)"),
                ("--samples-per-sine", "samples"),
                ("--tail-freqs", "(Hz)"),
                ("--tail-amplitude", "(V)"),
                ("--tail-duration", "(s)"),
                ("--peak", "(V)"),
                ("--f0", "(Hz)"),
                ("--f1", "(Hz)"),
                ("--t1", "(s)"),
                ("--min", "(V)"),
                ("--max", "(V)"),
                ("--hold", "(s)"),
                ("--min-hold", "(s)"),
                ("--max-hold", "(s)"),
                ("--segments", "(s, V, V)"),
                ("--step-time", "(s)"),
                ("--initial", "(V)"),
                ("--clock-samples", "samples"),
                ("--low", "(V)"),
                ("--high", "(V)"),
                ("--output", "t (s) and u (V)"),
            ],
        ),
        ("study", &[("--out", "report.md")]),
    ];
    for (cmd, flags) in cases {
        let help = ok(d.path(), &[cmd, "--help"]);
        for (flag, unit) in *flags {
            let text = help_of(&help, flag);
            assert!(text.contains(unit), "{cmd} {flag}: no `{unit}` in:\n{text}");
        }
    }
    // Every subcommand has help, and the top level lists them.
    let top = ok(d.path(), &["--help"]);
    for cmd in ["study", "signal", "train", "eval"] {
        assert!(top.contains(cmd), "{top}");
    }
}

#[test]
fn validation_data_from_a_file_or_a_range_is_scored_every_epoch() {
    let d = TempDir::new().unwrap();
    write_record(d.path(), "train.csv", 400, 1);
    write_record(d.path(), "val.csv", 400, 2);
    let args = [
        "train",
        "--data",
        "train.csv",
        "--hidden",
        "10",
        "--epochs",
        "300",
        "--min-grad",
        "0",
    ];
    for extra in [
        &["--validation", "val.csv"][..],
        &["--range", "0:300", "--validation", "300:400"][..],
    ] {
        let mut a = args.to_vec();
        a.extend_from_slice(extra);
        a.extend_from_slice(&["--max-fail", "3", "-o", "m.json"]);
        let out = ok(d.path(), &a);
        assert!(out.contains("validation MSE"), "{out}");
        let file = sysid_io::ModelFile::load(&d.path().join("m.json")).unwrap();
        let t = &file.provenance.unwrap().trials[0];
        assert!(t.val_mse.is_some() && t.record().iter().all(|r| r.val_mse.is_some()));
    }
    fails(
        d.path(),
        &[
            "train",
            "--data",
            "train.csv",
            "--validation",
            "300:900",
            "-o",
            "x.json",
        ],
        &["--validation"],
    );
    fails(
        d.path(),
        &[
            "train",
            "--data",
            "train.csv",
            "--validation",
            "nope.csv",
            "-o",
            "x.json",
        ],
        &["nope.csv"],
    );
}

#[test]
fn output_error_model_trains_free_run_from_rest_and_evaluates_from_rest() {
    let d = records();
    let out = ok(
        d.path(),
        &[
            "train",
            "--data",
            "train.csv",
            "--structure",
            "narx",
            "--hidden",
            "none",
            "--mode",
            "free-run",
            "--rest-start",
            "--epochs",
            "5",
            "-o",
            "oe.json",
            "--quiet",
        ],
    );
    assert!(
        out.contains("narx 5-1"),
        "a linear model has no hidden layer: {out}"
    );
    let file = ModelFile::load(&d.path().join("oe.json")).unwrap();
    let Some(Settings::Narx(settings)) = file.provenance.as_ref().map(|p| &p.settings) else {
        panic!("a network's settings are recorded")
    };
    assert!(settings.rest_start && settings.hidden.is_empty());
    let m = eval_json(
        d.path(),
        &["--model", "oe.json", "--data", "test.csv", "--rest-start"],
    );
    assert_eq!(m["mode"], "free-run");
    assert!(m["rmse"].as_f64().unwrap().is_finite(), "{m}");
}

#[test]
fn the_training_table_shows_every_phase_and_says_what_not_to_miss() {
    let d = records();
    let out = quick_model(
        d.path(),
        "train.csv",
        "fr.json",
        &[
            "--structure",
            "narx",
            "--mode",
            "free-run",
            "--horizons",
            "50",
        ],
    );
    for phase in [
        "phase linear one-step",
        "phase linear free-run",
        "phase horizon 50",
        "phase full",
    ] {
        assert!(out.contains(phase), "{phase}:\n{out}");
    }
    // Five epochs a phase cut LM off while it still descends.
    assert!(out.contains("still improving at its epoch limit"), "{out}");
    // The trial line itself still leads with its number and seed.
    assert!(
        out.lines()
            .any(|l| l.split_whitespace().take(2).eq(["1", "1"])),
        "{out}"
    );
}
