//! Bad input gives a clear error, never a panic, and overwrites nothing: each case runs the
//! binary and checks the exit status, the message (file, line, column or the flag) and that
//! an existing output file is left byte for byte as it was.

mod common;

use common::*;
use std::path::Path;
use tempfile::TempDir;

const SENTINEL: &[u8] = b"an earlier model, not to be touched\n";

/// Runs `train --data DATA -o existing.json EXTRA` over an existing `existing.json`, expects
/// a clean failure naming `needles`, and checks the file and directory are as before.
fn train_fails(dir: &Path, data: &[&str], extra: &[&str], needles: &[&str]) -> String {
    let out = dir.join("existing.json");
    std::fs::write(&out, SENTINEL).unwrap();
    let mut args = vec!["train"];
    for d in data {
        args.extend(["--data", d]);
    }
    args.extend(["-o", "existing.json", "--epochs", "2", "--quiet"]);
    args.extend_from_slice(extra);
    let err = fails(dir, &args, needles);
    assert_eq!(
        std::fs::read(&out).unwrap(),
        SENTINEL,
        "a failed train changed its output file"
    );
    assert!(temp_files(dir).is_empty(), "{:?}", temp_files(dir));
    err
}

/// A directory holding a good record `good.csv` (300 samples).
fn setup() -> TempDir {
    let dir = TempDir::new().unwrap();
    write_record(dir.path(), "good.csv", 300, 1);
    dir
}

// ---- data files ----

#[test]
fn missing_data_file() {
    let d = setup();
    let err = train_fails(
        d.path(),
        &["nothere.csv"],
        &[],
        &["cannot read nothere.csv"],
    );
    assert_eq!(
        err.matches("os error").count(),
        1,
        "the reason is said once: {err}"
    );
}

#[test]
fn empty_data_file() {
    let d = setup();
    write(d.path(), "empty.csv", "");
    train_fails(
        d.path(),
        &["empty.csv"],
        &[],
        &["empty.csv", "no data rows"],
    );
    write(d.path(), "blank.csv", "\n\n  \n# only a comment\n");
    train_fails(
        d.path(),
        &["blank.csv"],
        &[],
        &["blank.csv", "no data rows"],
    );
}

#[test]
fn header_without_rows() {
    let d = setup();
    write(d.path(), "header.csv", "t,u,y\n");
    train_fails(
        d.path(),
        &["header.csv"],
        &[],
        &["header.csv", "no data rows"],
    );
}

#[test]
fn non_numeric_cell_names_file_line_and_column() {
    let d = setup();
    write(
        d.path(),
        "bad.csv",
        "t,u,y\n0,1,2\n0.001,1,2\n0.002,abc,3\n",
    );
    train_fails(
        d.path(),
        &["bad.csv"],
        &[],
        &[
            "bad.csv",
            "line 4",
            "column 2",
            "`u`",
            "`abc` is not a number",
        ],
    );
}

#[test]
fn non_numeric_cell_without_header() {
    let d = setup();
    write(d.path(), "bad.txt", "1 2\n3 4\n5 x\n");
    train_fails(
        d.path(),
        &["bad.txt"],
        &["--fs", "100"],
        &["bad.txt", "line 3", "column 2", "`x`"],
    );
}

#[test]
fn nan_and_inf_cells() {
    let d = setup();
    for (name, cell) in [
        ("nan.csv", "NaN"),
        ("inf.csv", "inf"),
        ("ninf.csv", "-Infinity"),
    ] {
        write(
            d.path(),
            name,
            &format!("t,u,y\n0,1,2\n0.001,1,2\n0.002,1,{cell}\n0.003,1,2\n"),
        );
        train_fails(
            d.path(),
            &[name],
            &[],
            &[name, "line 4", "column 3", "`y`", "not a finite number"],
        );
    }
}

#[test]
fn ragged_rows() {
    let d = setup();
    write(d.path(), "ragged.csv", "t,u,y\n0,1,2\n0.001,1\n0.002,1,2\n");
    train_fails(
        d.path(),
        &["ragged.csv"],
        &[],
        &["ragged.csv", "line 3", "expected 3 fields, found 2"],
    );
    write(d.path(), "long.csv", "t,u,y\n0,1,2\n0.001,1,2,9\n");
    train_fails(
        d.path(),
        &["long.csv"],
        &[],
        &["long.csv", "line 3", "expected 3 fields, found 4"],
    );
}

#[test]
fn fewer_rows_than_the_delays_need() {
    let d = setup();
    write(d.path(), "two.csv", "t,u,y\n0,1,2\n0.001,1,3\n");
    // Default delays reach back 2 samples: 2 rows give no regressor.
    train_fails(
        d.path(),
        &["two.csv"],
        &[],
        &["two.csv", "delays", "2 samples"],
    );
    // Long delays on an otherwise good file.
    train_fails(
        d.path(),
        &["good.csv"],
        &["--output-delays", "400"],
        &["good.csv", "delays up to 400", "300 samples"],
    );
}

#[test]
fn non_uniform_time_column() {
    let d = setup();
    write(
        d.path(),
        "gap.csv",
        "t,u,y\n0,1,2\n0.001,1,2\n0.002,1,2\n0.004,1,2\n0.005,1,2\n",
    );
    train_fails(
        d.path(),
        &["gap.csv"],
        &[],
        &[
            "gap.csv",
            "line 5",
            "column 1",
            "`t`",
            "not uniformly sampled",
        ],
    );
    write(
        d.path(),
        "back.csv",
        "t,u,y\n0,1,2\n0.001,1,2\n0.0005,1,2\n0.002,1,2\n",
    );
    train_fails(
        d.path(),
        &["back.csv"],
        &[],
        &["back.csv", "line 4", "time"],
    );
}

#[test]
fn sample_rate_disagreeing_with_time_column() {
    let d = setup();
    train_fails(
        d.path(),
        &["good.csv"],
        &["--fs", "100"],
        &["good.csv", "1000 Hz", "100 Hz"],
    );
}

#[test]
fn bad_sample_rate_without_time_column() {
    let d = setup();
    write_thesis(d.path(), "thesis.txt", 100, 2);
    for fs in ["0", "-5", "inf", "NaN"] {
        let err = train_fails(
            d.path(),
            &["thesis.txt"],
            &["--fs", fs],
            // Refused as a flag, before the file is read.
            &[&format!("'{fs}' for '--fs"), "positive"],
        );
        assert_eq!(
            err.matches("positive, finite number of Hz").count(),
            1,
            "the reason is said once: {err}"
        );
    }
    fails(
        d.path(),
        &[
            "train",
            "--data",
            "thesis.txt",
            "-o",
            "m.json",
            "--fs",
            "fast",
        ],
        &["--fs"],
    );
}

#[test]
fn unknown_column_name() {
    let d = setup();
    train_fails(
        d.path(),
        &["good.csv"],
        &["--inputs", "volts"],
        &["good.csv", "`volts`", "available: `t`, `u`, `y`"],
    );
    train_fails(
        d.path(),
        &["good.csv"],
        &["--outputs", "angle"],
        &["good.csv", "`angle`"],
    );
    train_fails(
        d.path(),
        &["good.csv"],
        &["--time", "clock"],
        &["good.csv", "`clock`"],
    );
}

#[test]
fn column_name_in_a_file_without_header() {
    let d = setup();
    write_thesis(d.path(), "thesis.txt", 100, 2);
    train_fails(
        d.path(),
        &["thesis.txt"],
        &["--inputs", "u"],
        &["thesis.txt", "`u`", "no header row", "by number"],
    );
}

#[test]
fn column_number_out_of_range() {
    let d = setup();
    train_fails(
        d.path(),
        &["good.csv"],
        &["--outputs", "7"],
        &["good.csv", "no column 7", "1 to 3"],
    );
    train_fails(
        d.path(),
        &["good.csv"],
        &["--inputs", "0"],
        &["good.csv", "column 0"],
    );
}

#[test]
fn a_single_column_is_too_few() {
    let d = setup();
    write(d.path(), "one.csv", "1\n2\n3\n4\n5\n");
    train_fails(d.path(), &["one.csv"], &[], &["one.csv", "column"]);
}

#[test]
fn second_data_file_bad() {
    let d = setup();
    write(d.path(), "bad.csv", "t,u,y\n0,1,2\n0.001,oops,2\n");
    train_fails(
        d.path(),
        &["good.csv", "bad.csv"],
        &[],
        &["bad.csv", "line 3", "column 2", "`oops`"],
    );
}

#[test]
fn records_with_different_channel_counts() {
    let d = setup();
    write_rows(d.path(), "two_inputs.csv", "t,u1,u2,y", 50, |i| {
        format!("{},{},{},{}", i as f64 / 1000.0, i % 3, i % 5, i % 7)
    });
    train_fails(
        d.path(),
        &["good.csv", "two_inputs.csv"],
        &[],
        &["two_inputs.csv", "2 input(s)", "good.csv has 1"],
    );
}

// ---- training settings ----

#[test]
fn zero_neurons() {
    let d = setup();
    train_fails(
        d.path(),
        &["good.csv"],
        &["--hidden", "0"],
        &["hidden", "0 neurons"],
    );
    train_fails(
        d.path(),
        &["good.csv"],
        &["--hidden", "3,0"],
        &["hidden", "layer 2"],
    );
    train_fails(
        d.path(),
        &["good.csv"],
        &["--hidden", "two"],
        &["--hidden", "`two`"],
    );
    train_fails(d.path(), &["good.csv"], &["--hidden", "=-3"], &["--hidden"]);
}

#[test]
fn absurd_layer_size() {
    let d = setup();
    train_fails(
        d.path(),
        &["good.csv"],
        &["--hidden", "1000000"],
        &["hidden", "limit"],
    );
}

#[test]
fn negative_delays() {
    let d = setup();
    for flag in ["--input-delays", "--output-delays"] {
        let field = &flag[2..];
        train_fails(
            d.path(),
            &["good.csv"],
            &[&format!("{flag}=-1")],
            &[field, "negative"],
        );
        // Written with a space, as most people would: still a message about the delays.
        train_fails(d.path(), &["good.csv"], &[flag, "-1"], &[field, "negative"]);
        train_fails(
            d.path(),
            &["good.csv"],
            &[flag, "1,-2"],
            &[field, "negative"],
        );
    }
}

#[test]
fn absurd_delays() {
    let d = setup();
    train_fails(
        d.path(),
        &["good.csv"],
        &["--input-delays", "99999999"],
        &["input-delays", "limit"],
    );
    train_fails(
        d.path(),
        &["good.csv"],
        &["--output-delays", "99999999999999999999999"],
        &["output-delays", "whole number"],
    );
    train_fails(
        d.path(),
        &["good.csv"],
        &["--input-delays", "3:1"],
        &["input-delays", "backwards"],
    );
    train_fails(
        d.path(),
        &["good.csv"],
        &["--input-delays", "two"],
        &["input-delays", "`two`"],
    );
}

#[test]
fn output_lag_zero() {
    let d = setup();
    train_fails(
        d.path(),
        &["good.csv"],
        &["--output-delays", "0,1"],
        &["output-delays", "lag 0"],
    );
    train_fails(
        d.path(),
        &["good.csv"],
        &["--output-delays", "0"],
        &["output-delays", "at least one output delay"],
    );
}

#[test]
fn delays_that_do_not_fit_the_structure() {
    let d = setup();
    train_fails(
        d.path(),
        &["good.csv"],
        &["--structure", "ff", "--input-delays", "2"],
        &["input-delays", "ff"],
    );
    train_fails(
        d.path(),
        &["good.csv"],
        &["--structure", "ftdnn", "--output-delays", "2"],
        &["output-delays", "ftdnn"],
    );
}

#[test]
fn unknown_structure() {
    let d = setup();
    train_fails(
        d.path(),
        &["good.csv"],
        &["--structure", "rnn"],
        &[
            "--structure",
            "'rnn'",
            "ff, ftdnn, narx, narx-sp, hybrid, neural-ss",
        ],
    );
}

#[test]
fn unknown_activation() {
    let d = setup();
    train_fails(
        d.path(),
        &["good.csv"],
        &["--activations", "relu,linear"],
        &["activation", "`relu`", "linear, logsig or tanh"],
    );
    train_fails(
        d.path(),
        &["good.csv"],
        &["--activations", "tanh"],
        &["activations", "1 activations given for 2 layers"],
    );
}

#[test]
fn unknown_algorithm() {
    let d = setup();
    train_fails(
        d.path(),
        &["good.csv"],
        &["--algorithm", "adam"],
        &["algorithm", "`adam`", "lm, gdm, gdm-seq or rprop"],
    );
}

#[test]
fn zero_trials() {
    let d = setup();
    train_fails(d.path(), &["good.csv"], &["--trials", "0"], &["trials"]);
}

#[test]
fn negative_numbers_for_numeric_flags() {
    let d = setup();
    // Whatever the flag, a negative number is answered about that flag, not as a stray
    // argument.
    for (flag, field) in [
        ("--epochs", "--epochs"),
        ("--trials", "--trials"),
        ("--goal", "goal"),
        ("--min-grad", "min-grad"),
        ("--time-limit", "time-limit"),
    ] {
        train_fails(d.path(), &["good.csv"], &[flag, "-1"], &[field]);
    }
}

#[test]
fn bad_training_parameters() {
    let d = setup();
    train_fails(
        d.path(),
        &["good.csv"],
        &["--time-limit", "0"],
        &["time-limit"],
    );
    train_fails(
        d.path(),
        &["good.csv"],
        &["--algorithm", "gdm", "--momentum", "1"],
        &["momentum"],
    );
    train_fails(
        d.path(),
        &["good.csv"],
        &["--algorithm", "gdm", "--lr", "0"],
        &["lr"],
    );
}

#[test]
fn bad_range() {
    let d = setup();
    train_fails(
        d.path(),
        &["good.csv"],
        &["--range", "0:99999"],
        &["good.csv", "range", "past the 300 samples"],
    );
    train_fails(
        d.path(),
        &["good.csv"],
        &["--range", "500:"],
        &["good.csv", "range"],
    );
    train_fails(
        d.path(),
        &["good.csv"],
        &["--range", "200:100"],
        &["good.csv", "range", "START must be below END"],
    );
    train_fails(
        d.path(),
        &["good.csv"],
        &["--range", "100"],
        &["range", "START:END"],
    );
    train_fails(d.path(), &["good.csv"], &["--range", "a:b"], &["range"]);
}

#[test]
fn output_in_a_missing_directory() {
    let d = setup();
    let r = run(
        d.path(),
        &[
            "train",
            "--data",
            "good.csv",
            "-o",
            "no/such/dir/m.json",
            "--epochs",
            "2",
        ],
    );
    assert!(!r.ok() && !r.stderr.contains("panicked"), "{}", r.stderr);
    assert!(
        r.stderr.contains("no/such/dir/m.json") && r.stderr.contains("does not exist"),
        "{}",
        r.stderr
    );
    // Refused before any training is done.
    assert!(!r.stdout.contains("trial"), "{}", r.stdout);
    assert!(!d.path().join("no").exists());
}

// ---- model files and eval ----

/// A directory with good.csv and a trained model.json.
fn with_model() -> TempDir {
    let d = setup();
    quick_model(d.path(), "good.csv", "model.json", &[]);
    d
}

fn model_json(d: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(d.join("model.json")).unwrap()).unwrap()
}

fn eval_fails(d: &Path, model: &str, extra: &[&str], needles: &[&str]) -> String {
    let mut args = vec!["eval", "--model", model, "--data", "good.csv"];
    args.extend_from_slice(extra);
    fails(d, &args, needles)
}

#[test]
fn missing_model_file() {
    let d = with_model();
    let err = eval_fails(d.path(), "nothere.json", &[], &["cannot read nothere.json"]);
    assert_eq!(err.matches("os error").count(), 1, "{err}");
}

#[test]
fn truncated_model_file() {
    let d = with_model();
    let text = std::fs::read_to_string(d.path().join("model.json")).unwrap();
    write(d.path(), "cut.json", &text[..text.len() / 2]);
    eval_fails(
        d.path(),
        "cut.json",
        &[],
        &[
            "cut.json",
            "not a gimbal-sysid model file",
            "line",
            "column",
        ],
    );
    write(d.path(), "empty.json", "");
    eval_fails(d.path(), "empty.json", &[], &["empty.json", "invalid JSON"]);
    write(d.path(), "text.json", "hello");
    eval_fails(d.path(), "text.json", &[], &["text.json", "invalid JSON"]);
}

#[test]
fn model_file_of_another_format() {
    let d = with_model();
    let mut m = model_json(d.path());
    m["format"] = "something-else".into();
    write(d.path(), "other.json", &m.to_string());
    eval_fails(d.path(), "other.json", &[], &["other.json", "`format`"]);
    write(d.path(), "array.json", "[1, 2, 3]");
    eval_fails(d.path(), "array.json", &[], &["array.json", "`format`"]);
    // A data file given as the model.
    eval_fails(
        d.path(),
        "good.csv",
        &[],
        &["good.csv", "not a gimbal-sysid model file"],
    );
}

#[test]
fn model_file_from_the_future() {
    let d = with_model();
    let mut m = model_json(d.path());
    m["format_version"] = 99.into();
    write(d.path(), "v99.json", &m.to_string());
    eval_fails(
        d.path(),
        "v99.json",
        &[],
        &["v99.json", "version 99", "newer", "upgrade"],
    );
    m.as_object_mut().unwrap().remove("format_version");
    write(d.path(), "nover.json", &m.to_string());
    eval_fails(
        d.path(),
        "nover.json",
        &[],
        &["nover.json", "format_version"],
    );
}

#[test]
fn model_file_with_wrong_number_of_params() {
    let d = with_model();
    let mut m = model_json(d.path());
    let params = m["model"]["params"].as_array_mut().unwrap();
    let n = params.len();
    params.pop();
    write(d.path(), "short.json", &m.to_string());
    eval_fails(
        d.path(),
        "short.json",
        &[],
        &[
            "short.json",
            "params",
            &format!("{} parameters", n - 1),
            &n.to_string(),
        ],
    );
    let params = m["model"]["params"].as_array_mut().unwrap();
    params.extend([0.5.into(), 0.25.into()]);
    write(d.path(), "long.json", &m.to_string());
    eval_fails(d.path(), "long.json", &[], &["long.json", "params"]);
}

#[test]
fn model_file_with_inconsistent_sizes() {
    let d = with_model();
    let m = model_json(d.path());
    let mut bad = m.clone();
    bad["model"]["topology"]["sizes"][0] = 4.into();
    write(d.path(), "topo.json", &bad.to_string());
    eval_fails(d.path(), "topo.json", &[], &["topo.json", "topology"]);
    let mut bad = m.clone();
    bad["model"]["structure"]["kind"] = "lstm".into();
    write(d.path(), "kind.json", &bad.to_string());
    eval_fails(d.path(), "kind.json", &[], &["kind.json", "`lstm`"]);
    let mut bad = m.clone();
    bad["model"]["params"][0] = "x".into();
    write(d.path(), "param.json", &bad.to_string());
    eval_fails(d.path(), "param.json", &[], &["param.json", "line"]);
}

#[test]
fn eval_on_data_with_the_wrong_number_of_columns() {
    let d = with_model();
    write_rows(d.path(), "two_inputs.csv", "t,u1,u2,y", 50, |i| {
        format!("{},{},{},{}", i as f64 / 1000.0, i % 3, i % 5, i % 7)
    });
    fails(
        d.path(),
        &["eval", "--model", "model.json", "--data", "two_inputs.csv"],
        &["two_inputs.csv", "2 input(s)", "the model expects 1"],
    );
}

#[test]
fn eval_on_too_short_data() {
    let d = with_model();
    write(d.path(), "two.csv", "t,u,y\n0,1,2\n0.001,1,3\n");
    fails(
        d.path(),
        &["eval", "--model", "model.json", "--data", "two.csv"],
        &["two.csv", "2 samples"],
    );
    eval_fails(
        d.path(),
        "model.json",
        &["--init", "400"],
        &["good.csv", "300 samples"],
    );
    eval_fails(d.path(), "model.json", &["--init", "-1"], &["--init"]);
}

#[test]
fn eval_with_bad_data() {
    let d = with_model();
    write(d.path(), "bad.csv", "t,u,y\n0,1,2\n0.001,1,2\n0.002,1,?\n");
    fails(
        d.path(),
        &["eval", "--model", "model.json", "--data", "bad.csv"],
        &["bad.csv", "line 4", "column 3"],
    );
    eval_fails(d.path(), "model.json", &["--range", "50:20"], &["range"]);
}

#[test]
fn bad_mode() {
    let d = with_model();
    eval_fails(
        d.path(),
        "model.json",
        &["--mode", "k-step:0"],
        &["mode", "`k-step:0`", "at least 1"],
    );
    eval_fails(
        d.path(),
        "model.json",
        &["--mode", "k-step:x"],
        &["mode", "`k-step:x`"],
    );
    eval_fails(d.path(), "model.json", &["--mode", "k-step:"], &["mode"]);
    eval_fails(
        d.path(),
        "model.json",
        &["--mode", "predict"],
        &["mode", "`predict`", "one-step, k-step:K or free-run"],
    );
}

// ---- signal ----

fn signal_fails(d: &Path, args: &[&str], needles: &[&str]) {
    let out = d.join("u.csv");
    std::fs::write(&out, SENTINEL).unwrap();
    let mut all = vec!["signal"];
    all.extend_from_slice(args);
    all.extend(["-o", "u.csv"]);
    fails(d, &all, needles);
    assert_eq!(std::fs::read(&out).unwrap(), SENTINEL);
    assert!(temp_files(d).is_empty());
}

#[test]
fn signal_of_unknown_kind() {
    let d = TempDir::new().unwrap();
    signal_fails(d.path(), &["noise"], &["`noise`", "chirp", "prbs"]);
}

#[test]
fn signal_flag_that_does_not_apply() {
    let d = TempDir::new().unwrap();
    signal_fails(
        d.path(),
        &["chirp", "--order", "5"],
        &["--order", "chirp", "--f0", "--f1", "--t1"],
    );
    signal_fails(d.path(), &["step", "--freqs", "5"], &["--freqs", "step"]);
    signal_fails(d.path(), &["prbs", "--hold", "0.1"], &["--hold", "prbs"]);
}

#[test]
fn signal_above_nyquist() {
    let d = TempDir::new().unwrap();
    signal_fails(
        d.path(),
        &["sines", "--fs", "1000", "--freqs", "10,600"],
        &["freqs", "600 Hz", "Nyquist", "500 Hz"],
    );
    signal_fails(
        d.path(),
        &["multisine", "--fs", "1000", "--freqs", "500"],
        &["freqs", "Nyquist"],
    );
    signal_fails(
        d.path(),
        &["chirp", "--fs", "1000", "--f1", "900"],
        &["f1", "Nyquist"],
    );
}

#[test]
fn signal_with_bad_numbers() {
    let d = TempDir::new().unwrap();
    signal_fails(d.path(), &["step", "--duration", "0"], &["duration"]);
    signal_fails(d.path(), &["step", "--duration", "-1"], &["duration"]);
    signal_fails(
        d.path(),
        &["step", "--duration", "1e12"],
        &["duration", "limit"],
    );
    signal_fails(d.path(), &["chirp", "--fs", "0"], &["fs"]);
    signal_fails(d.path(), &["chirp", "--fs", "-1000"], &["fs"]);
    signal_fails(
        d.path(),
        &["chirp", "--amplitude", "lots"],
        &["--amplitude"],
    );
    signal_fails(d.path(), &["prbs", "--order", "99"], &["order"]);
    signal_fails(
        d.path(),
        &["random-segments", "--segments", "1:2"],
        &["--segments", "`1:2`"],
    );
    signal_fails(
        d.path(),
        &["multisine", "--phase", "odd"],
        &["--phase", "odd", "schroeder"],
    );
}

#[test]
fn signal_output_in_a_missing_directory() {
    let d = TempDir::new().unwrap();
    fails(
        d.path(),
        &["signal", "chirp", "-o", "missing/u.csv"],
        &["missing/u.csv", "does not exist"],
    );
}

// ---- the command line itself ----

#[test]
fn missing_required_flags() {
    let d = setup();
    fails(d.path(), &["train", "--data", "good.csv"], &["--output"]);
    fails(d.path(), &["train", "-o", "m.json"], &["--data"]);
    fails(d.path(), &["eval", "--data", "good.csv"], &["--model"]);
    fails(d.path(), &["signal", "chirp"], &["--output"]);
    fails(d.path(), &["fly"], &["fly"]);
}

// ---- inputs that training or writing would spoil ----

#[test]
fn an_output_onto_an_input_is_refused_before_anything_is_written() {
    let d = setup();
    let before = std::fs::read(d.path().join("good.csv")).unwrap();
    // The model file onto the training data.
    fails(
        d.path(),
        &[
            "train", "--data", "good.csv", "-o", "good.csv", "--epochs", "2", "--quiet",
        ],
        &["cannot write good.csv", "is the input good.csv"],
    );
    // The simulated data onto the plant's input.
    fails(
        d.path(),
        &[
            "plant", "simulate", "--input", "good.csv", "--column", "u", "--fs", "1000", "-o",
            "good.csv",
        ],
        &["cannot write good.csv", "is the input"],
    );
    // The predictions onto the data they are made on.
    ok(
        d.path(),
        &[
            "train", "--data", "good.csv", "-o", "m.json", "--epochs", "2", "--quiet",
        ],
    );
    fails(
        d.path(),
        &[
            "eval",
            "--model",
            "m.json",
            "--data",
            "good.csv",
            "--predictions",
            "./good.csv",
        ],
        &["is the input"],
    );
    assert_eq!(std::fs::read(d.path().join("good.csv")).unwrap(), before);
}

#[test]
fn records_at_different_sample_rates_are_refused() {
    let d = setup();
    write_rows(d.path(), "fast.csv", "t,u,y", 300, |i| {
        format!("{},{},{}", i as f64 / 2500.0, i % 3, i % 5)
    });
    train_fails(
        d.path(),
        &["good.csv", "fast.csv"],
        &[],
        &[
            "fast.csv",
            "2500 Hz",
            "good.csv",
            "1000 Hz",
            "one sample rate",
        ],
    );
}

#[test]
fn validation_samples_that_are_also_training_samples_are_refused() {
    let d = setup();
    // Without --range the whole file trains, the validation range included.
    train_fails(
        d.path(),
        &["good.csv"],
        &["--validation", "200:300"],
        &[
            "validation samples 200:300",
            "also training samples (0:300)",
        ],
    );
    // Overlapping ranges.
    train_fails(
        d.path(),
        &["good.csv"],
        &["--range", "0:250", "--validation", "200:300"],
        &["validation samples 200:300", "(0:250)"],
    );
}

#[test]
fn a_closed_stdout_is_no_error_and_every_file_is_still_written() {
    let d = setup();
    let closed = || {
        // A pipe whose reading end is gone: every write to it fails (`| head -1`).
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        writer
    };
    for args in [
        &["plant", "show"][..],
        &["datasets", "--out", "sets", "--seed", "1"][..],
    ] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_gimbal-sysid"))
            .args(args)
            .current_dir(d.path())
            .stdout(closed())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
            .wait_with_output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
    let written = std::fs::read_dir(d.path().join("sets")).unwrap().count();
    assert_eq!(written, 7, "every data set is written");
}

#[test]
fn what_the_help_calls_unidentifiable_is_refused_and_sheets_of_csv_files_too() {
    let d = setup();
    fails(
        d.path(),
        &[
            "physics",
            "fit",
            "--data",
            "good.csv",
            "--free",
            "j,ks,c,k,bias,wn,q",
            "-o",
            "p.json",
        ],
        &["free", "not identifiable"],
    );
    assert!(!d.path().join("p.json").exists());
    train_fails(
        d.path(),
        &["good.csv"],
        &["--sheet", "Sheet1"],
        &["good.csv", "`sheet` does not apply", "not a spreadsheet"],
    );
}

#[test]
fn a_constant_output_is_refused() {
    let d = setup();
    write_rows(d.path(), "flat.csv", "t,u,y", 300, |i| {
        format!("{},{},0.5", i as f64 / 1000.0, i % 7)
    });
    train_fails(
        d.path(),
        &["flat.csv"],
        &[],
        &["output `y`", "flat.csv", "constant (0.5)", "nothing to fit"],
    );
}

#[test]
fn a_column_in_two_roles_or_two_columns_of_one_name_are_refused() {
    let d = setup();
    train_fails(
        d.path(),
        &["good.csv"],
        &["--inputs", "u", "--outputs", "u"],
        &["good.csv", "column `u`", "an input and as an output"],
    );
    write_rows(d.path(), "twice.csv", "t,u,u,y", 300, |i| {
        format!("{},{},{},{}", i as f64 / 1000.0, i % 3, i % 5, i % 7)
    });
    train_fails(
        d.path(),
        &["twice.csv"],
        &[],
        &["twice.csv", "columns 2 and 3 are both named `u`"],
    );
}

#[test]
fn eval_json_reports_a_failure_as_json_on_stdout() {
    let d = with_model();
    write(d.path(), "two.csv", "t,u,y\n0,1,2\n0.001,1,3\n");
    let r = run(
        d.path(),
        &[
            "eval",
            "--model",
            "model.json",
            "--data",
            "two.csv",
            "--json",
        ],
    );
    assert!(!r.ok(), "{}", r.stdout);
    assert!(r.stdout.ends_with('\n'), "{:?}", r.stdout);
    let v: serde_json::Value = serde_json::from_str(&r.stdout).unwrap();
    assert_eq!(v["error"]["kind"], "data", "{v}");
    let message = v["error"]["message"].as_str().unwrap();
    assert!(
        message.contains("two.csv") && message.contains("2 samples"),
        "{v}"
    );
    // The same message on stderr, for a person.
    assert!(r.stderr.contains(message), "{}", r.stderr);
}

#[test]
fn fewer_samples_than_parameters_are_refused_and_few_are_noted() {
    let d = setup();
    let rows = |name: &str, n: usize| {
        write_rows(d.path(), name, "t,u,y", n, |i| {
            format!("{},{},{}", i as f64 / 1000.0, i % 3, (i * 7) % 5)
        })
    };
    // narx-sp 5 hidden, 2+2 delays: 36 parameters, 10 regressor rows.
    rows("twelve.csv", 12);
    train_fails(
        d.path(),
        &["twelve.csv"],
        &["--hidden", "5"],
        &["10 scored samples for 36 parameters", "more data"],
    );
    rows("sixty.csv", 60);
    let r = run(
        d.path(),
        &[
            "train",
            "--data",
            "sixty.csv",
            "--hidden",
            "5",
            "--epochs",
            "2",
            "--quiet",
            "-o",
            "m.json",
        ],
    );
    assert!(r.ok(), "{}", r.stderr);
    assert!(
        r.stderr.contains("fewer than 10 a parameter"),
        "{}",
        r.stderr
    );
}
