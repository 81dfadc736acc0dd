//! The bodies of gimbal-sysid's fuzz targets, one function per target, called by both the
//! cargo-fuzz targets in `fuzz/` (nightly, libFuzzer) and the stable test that replays the
//! committed corpora (`tests/corpora.rs`), so that CI guards the corpora without nightly.
//!
//! Each body feeds the bytes to a public entry point of the library, which must return `Ok`
//! or `Err` without panicking (the library promises that no input makes it panic); where it
//! returns `Ok`, a cheap invariant that the library promises is checked with `assert!`, so a
//! broken promise is a crash the fuzzer reports.

#![deny(missing_docs)]

use std::path::Path;
use sysid_core::signal::{parse_segments, FlagValue, SignalSpec};
use sysid_core::{Dataset, Mode, Model};
use sysid_io::{
    parse_equations, parse_plant, plant_toml, read_delimited_from, read_mat_from,
    read_spreadsheet_from, shown, ColumnSel, FsSource, IoError, Loaded, ModelFile, ReadOptions,
    FORMAT_VERSION,
};

/// A target's body: it feeds the bytes to the library and checks what it returns.
pub type Body = fn(&[u8]);

/// Every target, by the name of its corpus folder (`fuzz/corpus/NAME`), with its body.
pub const TARGETS: [(&str, Body); 7] = [
    ("delimited", delimited),
    ("xlsx", xlsx),
    ("mat", mat),
    ("model_file", model_file),
    ("plant_file", plant_file),
    ("signal_spec", signal_spec),
    ("equations_file", equations_file),
];

/// The reading options each table is read with: the defaults (columns by name or position,
/// time column `t`), and explicit choices by number and name with a given rate.
fn read_options() -> [ReadOptions; 2] {
    [
        ReadOptions::default(),
        ReadOptions {
            inputs: vec![ColumnSel::Number(1)],
            outputs: vec![ColumnSel::Name("y".into()), ColumnSel::Number(3)],
            time: Some(ColumnSel::Name("t".into())),
            fs: Some(100.0),
            sheet: None,
        },
    ]
}

/// What every reader promises of a data set it returns: at least one input and one output,
/// all of one non-zero length, finite samples, a finite positive rate (the given one when it
/// says so).
fn check_loaded(loaded: &Loaded, opts: &ReadOptions) {
    let ds = &loaded.dataset;
    assert!(ds.fs().is_finite() && ds.fs() > 0.0, "rate {}", ds.fs());
    if loaded.fs_source == FsSource::Given {
        assert_eq!(Some(ds.fs()), opts.fs);
    }
    assert!(ds.n_inputs() >= 1 && ds.n_outputs() >= 1);
    assert!(!ds.is_empty());
    for ch in ds.inputs().iter().chain(ds.outputs()) {
        assert_eq!(ch.data.len(), ds.len(), "channel `{}`", ch.name);
        assert!(
            ch.data.iter().all(|v| v.is_finite()),
            "channel `{}`",
            ch.name
        );
    }
}

/// Checks a reader's result: a data set as [`check_loaded`] wants it, or an error that is not
/// a panic of the parser caught by the reader (under libFuzzer such a panic aborts anyway; on
/// stable this makes the replay see it).
fn check_read(result: Result<Loaded, IoError>, opts: &ReadOptions) {
    match result {
        Ok(loaded) => check_loaded(&loaded, opts),
        Err(e) => {
            let text = e.to_string();
            assert!(
                !text.contains("the parser failed") && !text.contains("the reader failed"),
                "a parser panicked: {text}"
            );
        }
    }
}

/// Delimited text ([`read_delimited_from`]), as any file not named .xlsx or .mat is read.
pub fn delimited(data: &[u8]) {
    for opts in read_options() {
        check_read(
            read_delimited_from(data, Path::new("fuzz.csv"), &opts),
            &opts,
        );
    }
}

/// An .xlsx workbook ([`read_spreadsheet_from`]), its first sheet, then a sheet by name.
pub fn xlsx(data: &[u8]) {
    let [first, explicit] = read_options();
    let by_name = ReadOptions {
        sheet: Some("Sheet1".into()),
        ..explicit
    };
    for opts in [first, by_name] {
        check_read(
            read_spreadsheet_from(data, Path::new("fuzz.xlsx"), &opts),
            &opts,
        );
    }
}

/// A MATLAB level-5 .mat file ([`read_mat_from`]).
pub fn mat(data: &[u8]) {
    for opts in read_options() {
        check_read(read_mat_from(data, Path::new("fuzz.mat"), &opts), &opts);
    }
}

/// A model file ([`ModelFile::parse`]): what loads saves ([`ModelFile::to_json`]) and loads
/// again to the same file in the current layout, and runs over short records without
/// panicking (where it predicts: a channel per output, as long as the record).
pub fn model_file(data: &[u8]) {
    // `ModelFile::load` refuses text that is not UTF-8 before parsing.
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz.json");
    let Ok(file) = ModelFile::parse(text, path) else {
        return;
    };
    let json = file.to_json().expect("a loaded model file encodes");
    let again = ModelFile::parse(&json, path).expect("a saved model file loads");
    let current = ModelFile {
        format_version: FORMAT_VERSION,
        ..file.clone()
    };
    assert_eq!(again, current, "saved and loaded again");
    predict_briefly(&file.model);
}

/// Runs `model` over short records of one input and output, and of its own channel counts.
fn predict_briefly(model: &Model) {
    const LEN: usize = 24;
    let wave = |k: f64| (0..LEN).map(|n| (k * n as f64).sin()).collect::<Vec<_>>();
    let channels = |n: usize, role: &str, k: f64| {
        (0..n)
            .map(|i| sysid_core::Channel::new(format!("{role}{i}"), "", wave(k + i as f64)))
            .collect::<Vec<_>>()
    };
    let mut shapes = vec![(1, 1)];
    if let Model::Neural(m) = model {
        let s = m.structure();
        if s.n_inputs() <= 8 && s.n_outputs() <= 8 {
            shapes.push((s.n_inputs(), s.n_outputs()));
        }
    }
    for (n_in, n_out) in shapes {
        let Ok(ds) = Dataset::new(
            "fuzz",
            100.0,
            channels(n_in, "u", 0.3),
            channels(n_out, "y", 0.7),
        ) else {
            continue;
        };
        for mode in [Mode::OneStep, Mode::FreeRun] {
            if let Ok(p) = model.predict(&ds, mode, 0) {
                assert_eq!(p.outputs.len(), ds.n_outputs(), "{mode}");
                assert!(p.outputs.iter().all(|c| c.len() == LEN), "{mode}");
            }
        }
    }
}

/// A plant file ([`parse_plant`]): what parses is written back ([`plant_toml`]) and parses
/// again to the same parameters.
pub fn plant_file(data: &[u8]) {
    // `read_plant_file` refuses text that is not UTF-8 before parsing.
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz.toml");
    let Ok(params) = parse_plant(text, path) else {
        return;
    };
    let written = plant_toml(&params);
    let again = parse_plant(&written, path)
        .unwrap_or_else(|e| panic!("a written plant file parses: {e}\n{written}"));
    assert_eq!(again, params, "written and parsed again:\n{written}");
    assert_eq!(shown(&params).len(), sysid_io::KEYS.len());
}

/// An equations file: [`parse_equations`] refuses it or gives equations that compile into a
/// model (it checks that itself), which simulates a short record with every input at 0.5,
/// without panicking, to an output as long as the record where it does not diverge; and its
/// C export returns code or an error.
pub fn equations_file(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(equations) = parse_equations(text, Path::new("fuzz.toml")) else {
        return;
    };
    let model = sysid_core::equations::EquationModel::physics_only(equations)
        .unwrap_or_else(|e| panic!("parsed equations compile: {e}"));
    let (nu, ny) = (
        model.spec().equations.inputs.len(),
        model.spec().equations.outputs.len(),
    );
    let n = 20;
    let channel = |name: String, v: f64| sysid_core::Channel::new(name, "", vec![v; n]);
    let record = Dataset::new(
        "fuzz",
        100.0,
        (0..nu).map(|k| channel(format!("u{k}"), 0.5)).collect(),
        (0..ny).map(|k| channel(format!("y{k}"), 0.1)).collect(),
    );
    if let Ok(record) = record {
        if let Ok(p) = model.predict(&record, 0) {
            assert!(p.outputs.iter().all(|y| y.len() == n));
        }
    }
    let model = Model::Equations(model);
    let _ = sysid_io::c_files(
        &model,
        &sysid_io::COptions {
            adapt: None,
            prefix: "fuzz".into(),
            sample_rate: 100.0,
            provenance: Vec::new(),
            precision: sysid_io::Precision::F64,
        },
    );
}

/// Most work (samples times sine components) a signal is generated with; longer signals are
/// only checked, so that every run stays well under libFuzzer's one-second timeout.
const MAX_WORK: usize = 1_000_000;

/// A signal specification as the command line gives it: the text `KIND --flag VALUE ...`
/// (`--fs` and `--seed` as `gimbal-sysid signal` takes them, default 2500 Hz and seed 1),
/// turned into a spec by [`SignalSpec::from_flags`], then checked and, when short, generated.
/// A value is typed by its text, as the command line's parser would: `--segments` by
/// [`parse_segments`], a comma-separated list as numbers, then a whole number, a number, a
/// word. The whole text is also given to [`parse_segments`].
pub fn signal_spec(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    if let Ok(segs) = parse_segments(&text) {
        assert_eq!(segs.len(), text.split(',').count());
        assert!(segs
            .iter()
            .all(|s| s.duration.is_finite() && s.min.is_finite() && s.max.is_finite()));
    }
    let mut tokens = text.split_whitespace();
    let kind = tokens.next().unwrap_or_default();
    let (mut fs, mut seed) = (2500.0, 1);
    let mut flags = Vec::new();
    while let Some(token) = tokens.next() {
        // The command line would refuse a stray word or a flag without a value.
        let (Some(name), Some(value)) = (token.strip_prefix("--"), tokens.next()) else {
            return;
        };
        let name = name.replace('-', "_");
        let v = match name.as_str() {
            "fs" => match value.parse() {
                Ok(v) => {
                    fs = v;
                    continue;
                }
                Err(_) => return,
            },
            "seed" => match value.parse() {
                Ok(v) => {
                    seed = v;
                    continue;
                }
                Err(_) => return,
            },
            "segments" => match parse_segments(value) {
                Ok(segs) => FlagValue::Segments(segs),
                Err(_) => return,
            },
            _ if value.contains(',') => {
                match value.split(',').map(str::parse).collect::<Result<_, _>>() {
                    Ok(v) => FlagValue::Numbers(v),
                    Err(_) => return,
                }
            }
            _ => match (value.parse::<u64>(), value.parse::<f64>()) {
                (Ok(n), _) => FlagValue::Count(n),
                (_, Ok(x)) => FlagValue::Number(x),
                _ => FlagValue::Word(value.to_string()),
            },
        };
        flags.push((name, v));
    }
    let flags: Vec<(&str, FlagValue)> =
        flags.iter().map(|(n, v)| (n.as_str(), v.clone())).collect();
    let Ok(spec) = SignalSpec::from_flags(kind, &flags) else {
        return;
    };
    assert_eq!(spec.kind_name(), kind);
    match spec.samples(fs) {
        Err(_) => {
            assert!(spec.validate(fs).is_err());
            assert!(
                spec.generate(fs, seed).is_err(),
                "generated what does not validate"
            );
        }
        Ok(n) => {
            assert!(n >= 1);
            assert!(spec.validate(fs).is_ok());
            if n.saturating_mul(1 + components(&spec)) <= MAX_WORK {
                if let Ok(x) = spec.generate(fs, seed) {
                    assert_eq!(x.len(), n, "samples() and generate() disagree");
                    assert!(x.iter().all(|v| v.is_finite()));
                }
            }
        }
    }
}

/// Sine components summed per sample (the most of a multisine's and a tail's).
fn components(spec: &SignalSpec) -> usize {
    use sysid_core::signal::{Multisine, SinesMulti};
    match spec {
        SignalSpec::Multisine(Multisine { freqs, .. }) => freqs.len(),
        SignalSpec::SinesMulti(SinesMulti { tail_freqs, .. }) => tail_freqs.len(),
        _ => 1,
    }
}
