//! Reading MATLAB level-5 files, made here by a minimal writer (uncompressed, little endian)
//! since fixtures would need MATLAB.

use std::path::PathBuf;
use sysid_io::{read_dataset, ColumnSel, FsSource, IoError, ReadOptions};
use tempfile::TempDir;

/// One variable: name, rows, columns, real part (column-major), optional imaginary part.
struct Var<'a>(&'a str, i32, i32, &'a [f64], Option<&'a [f64]>);

fn element(out: &mut Vec<u8>, kind: u32, data: &[u8]) {
    out.extend(kind.to_le_bytes());
    out.extend((data.len() as u32).to_le_bytes());
    out.extend(data);
    out.resize(out.len().next_multiple_of(8), 0);
}

fn doubles(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// A level-5 MAT file: 128-byte header, then one miMATRIX (14) element per variable holding
/// array flags (miUINT32, class 6 = double), dimensions (miINT32), name (miINT8) and the
/// real and imaginary parts (miDOUBLE).
fn mat_bytes(vars: &[Var]) -> Vec<u8> {
    let mut out = format!("{:<116}", "MATLAB 5.0 MAT-file, written by sysid-io tests").into_bytes();
    out.extend([0u8; 8]);
    out.extend(0x0100u16.to_le_bytes());
    out.extend(b"IM");
    for Var(name, rows, cols, re, im) in vars {
        let mut m = Vec::new();
        let flags = 6u32 | if im.is_some() { 0x0800 } else { 0 };
        element(
            &mut m,
            6,
            &[flags.to_le_bytes(), 0u32.to_le_bytes()].concat(),
        );
        element(
            &mut m,
            5,
            &[rows.to_le_bytes(), cols.to_le_bytes()].concat(),
        );
        element(&mut m, 1, name.as_bytes());
        element(&mut m, 9, &doubles(re));
        if let Some(im) = im {
            element(&mut m, 9, &doubles(im));
        }
        element(&mut out, 14, &m);
    }
    out
}

fn mat_file(dir: &TempDir, vars: &[Var]) -> PathBuf {
    let path = dir.path().join("rig.mat");
    std::fs::write(&path, mat_bytes(vars)).unwrap();
    path
}

fn sel(names: &[&str]) -> Vec<ColumnSel> {
    names.iter().map(|n| ColumnSel::parse(n)).collect()
}

const U: [f64; 4] = [0.5, -1.0, 2.25, 0.1];
const Y: [f64; 4] = [1.0, 2.0, 3.0, 4.5];
const T: [f64; 4] = [0.0, 0.01, 0.02, 0.03];

#[test]
fn vectors_are_read_by_name_row_or_column() {
    let dir = TempDir::new().unwrap();
    let path = mat_file(
        &dir,
        &[
            Var("input", 1, 4, &U, None),
            Var("output", 4, 1, &Y, None),
            Var("extra", 2, 2, &Y, None),
        ],
    );
    let opts = ReadOptions {
        inputs: sel(&["input"]),
        outputs: sel(&["output"]),
        ..Default::default()
    };
    let l = read_dataset(&path, &opts).unwrap();
    assert_eq!(l.dataset.inputs()[0].data, U);
    assert_eq!(l.dataset.outputs()[0].data, Y);
    assert_eq!(l.dataset.inputs()[0].name, "input");
    assert_eq!(l.dataset.name(), "rig");
    assert_eq!(l.fs_source, FsSource::Assumed);
}

#[test]
fn default_names_and_time_variable() {
    let dir = TempDir::new().unwrap();
    let path = mat_file(
        &dir,
        &[
            Var("t", 4, 1, &T, None),
            Var("y", 4, 1, &Y, None),
            Var("u", 1, 4, &U, None),
        ],
    );
    let l = read_dataset(&path, &ReadOptions::default()).unwrap();
    assert_eq!(l.dataset.inputs()[0].data, U);
    assert_eq!(l.dataset.outputs()[0].data, Y);
    assert_eq!((l.fs_source, l.dataset.fs()), (FsSource::TimeColumn, 100.0));
}

#[test]
fn unknown_variable_lists_the_available_ones() {
    let dir = TempDir::new().unwrap();
    let path = mat_file(&dir, &[Var("u", 1, 4, &U, None), Var("y", 1, 4, &Y, None)]);
    let opts = ReadOptions {
        outputs: sel(&["theta"]),
        ..Default::default()
    };
    let err = read_dataset(&path, &opts).unwrap_err();
    assert!(matches!(err, IoError::UnknownVariable { .. }), "{err:?}");
    let msg = err.to_string();
    for part in ["rig.mat", "no variable named `theta`", "`u`, `y`"] {
        assert!(msg.contains(part), "`{part}` missing from: {msg}");
    }
}

#[test]
fn matrices_complex_and_non_finite_values_are_refused() {
    let dir = TempDir::new().unwrap();
    let nan = [1.0, f64::NAN, 3.0, 4.0];
    let cases: [(&[Var], &str); 4] = [
        (
            &[Var("u", 2, 2, &U, None), Var("y", 1, 4, &Y, None)],
            "`u` is 2x2, not a vector",
        ),
        (
            &[Var("u", 1, 4, &U, Some(&Y)), Var("y", 1, 4, &Y, None)],
            "`u` is complex",
        ),
        (
            &[Var("u", 1, 4, &U, None), Var("y", 1, 4, &nan, None)],
            "element 2 (`y`): `NaN`",
        ),
        (
            &[Var("u", 1, 4, &U, None), Var("y", 1, 3, &Y[..3], None)],
            "`y` has 3 samples",
        ),
    ];
    for (vars, part) in cases {
        let path = mat_file(&dir, vars);
        let msg = read_dataset(&path, &ReadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("rig.mat") && msg.contains(part),
            "`{part}` missing from: {msg}"
        );
    }
}

#[test]
fn time_variable_of_another_length_is_refused() {
    let dir = TempDir::new().unwrap();
    let path = mat_file(
        &dir,
        &[
            Var("t", 1, 3, &T[..3], None),
            Var("u", 1, 4, &U, None),
            Var("y", 1, 4, &Y, None),
        ],
    );
    let msg = read_dataset(&path, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("time `t` has 3 samples but `u` has 4"),
        "{msg}"
    );
}

#[test]
fn corrupt_files_are_errors_not_panics() {
    let dir = TempDir::new().unwrap();
    let good = mat_bytes(&[Var("u", 1, 4, &U, None), Var("y", 1, 4, &Y, None)]);
    let path = dir.path().join("bad.mat");
    let mut hdf5 = vec![0u8; 600];
    hdf5[512..516].copy_from_slice(b"\x89HDF");
    let mut huge_dims = good.clone();
    // Dimensions of the first variable: 65536 x 65536 (the product overflows i32).
    huge_dims[128 + 8 + 16 + 8..128 + 8 + 16 + 16]
        .copy_from_slice(&[[0, 0, 1, 0], [0, 0, 1, 0]].concat());
    let mut huge_part = good.clone();
    // Size of the first variable's real part (its fourth part): near 4 GiB.
    huge_part[128 + 8 + 16 + 16 + 16 + 4..][..4].copy_from_slice(&0xFFFF_FFF9u32.to_le_bytes());
    let cases: [(&[u8], &str); 7] = [
        (b"", "no data rows"),
        (b"hello, this is not a MAT file", "not a level-5 MAT file"),
        (&good[..good.len() - 20], "truncated"),
        (&good[..100], "not a level-5 MAT file"),
        (&hdf5, "v7.3"),
        (&huge_dims, "more than 2^31 elements"),
        (&huge_part, "its part 4 needs 4294967289 bytes"),
    ];
    for (bytes, part) in cases {
        std::fs::write(&path, bytes).unwrap();
        let msg = read_dataset(&path, &ReadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("bad.mat") && msg.contains(part),
            "`{part}` missing from: {msg}"
        );
    }
    // Every truncation and every flipped byte gives an error or a data set, never a panic.
    for cut in 0..good.len() {
        std::fs::write(&path, &good[..cut]).unwrap();
        let _ = read_dataset(&path, &ReadOptions::default());
    }
    for at in 128..good.len() {
        let mut bytes = good.clone();
        bytes[at] ^= 0xA5;
        std::fs::write(&path, &bytes).unwrap();
        let _ = read_dataset(&path, &ReadOptions::default());
    }
}
