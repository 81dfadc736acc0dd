//! Replays the committed fuzz corpora (`fuzz/corpus/TARGET/`) and the inputs that once
//! crashed a target (`fuzz/regressions/TARGET/`) through the targets' bodies, on stable, so
//! that plain `cargo test` guards what the fuzzers found. A target without a corpus, an empty
//! corpus, or a folder or fuzz target that names no target fails the test: it must not pass
//! by replaying nothing.

use std::collections::BTreeSet;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::time::Instant;
use sysid_fuzz_targets::TARGETS;

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz")
}

/// The files of `dir`, sorted, or `None` when it does not exist.
fn files(dir: &Path) -> Option<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).ok()?;
    let mut files: Vec<PathBuf> = entries
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    Some(files)
}

/// The names of the entries of `dir` (file stems for files), or none when it is missing.
fn names(dir: &Path) -> BTreeSet<String> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return BTreeSet::new();
    };
    entries
        .map(|e| e.unwrap().path())
        .filter_map(|p| Some(p.file_stem()?.to_string_lossy().into_owned()))
        .collect()
}

#[test]
fn fuzz_corpora_replay_without_panics() {
    let fuzz = fuzz_dir();
    let known: BTreeSet<String> = TARGETS.iter().map(|(n, _)| n.to_string()).collect();
    // Every fuzz target and every folder of inputs belongs to a target the replay knows.
    for (what, dir) in [
        ("fuzz target", fuzz.join("fuzz_targets")),
        ("corpus", fuzz.join("corpus")),
        ("regressions", fuzz.join("regressions")),
    ] {
        let unknown: Vec<_> = names(&dir).difference(&known).cloned().collect();
        assert!(unknown.is_empty(), "{what} of no known target: {unknown:?}");
    }
    assert_eq!(
        names(&fuzz.join("fuzz_targets")),
        known,
        "a target lacks its fuzz target"
    );

    let mut failures = Vec::new();
    let mut summary = Vec::new();
    for (name, body) in TARGETS {
        let corpus = files(&fuzz.join("corpus").join(name))
            .unwrap_or_else(|| panic!("fuzz/corpus/{name} is missing"));
        assert!(!corpus.is_empty(), "fuzz/corpus/{name} is empty");
        let regressions = files(&fuzz.join("regressions").join(name)).unwrap_or_default();
        let start = Instant::now();
        for file in corpus.iter().chain(&regressions) {
            let data = std::fs::read(file).unwrap();
            if catch_unwind(AssertUnwindSafe(|| body(&data))).is_err() {
                failures.push(file.display().to_string());
            }
        }
        summary.push(format!(
            "{name}: {} corpus + {} regression inputs in {:.2} s",
            corpus.len(),
            regressions.len(),
            start.elapsed().as_secs_f64()
        ));
    }
    println!("{}", summary.join("\n"));
    assert!(failures.is_empty(), "inputs that panic: {failures:#?}");
}
