//! Writing tables: exact float round trips through CSV and xlsx, atomic replacement, hashes.

use sysid_core::{Channel, Dataset};
use sysid_io::{atomic_write, read_dataset, sha256_file, write_dataset, write_table, ReadOptions};
use tempfile::TempDir;

/// Floats whose shortest text is long, tiny, huge, negative zero or subnormal.
const AWKWARD: [f64; 8] = [
    0.1 + 0.2,
    -0.0,
    1e-300,
    5e-324,
    1.7976931348623157e308,
    std::f64::consts::PI,
    -1.2345678901234567e-8,
    123456789.0,
];

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn tables_round_trip_bit_exactly_through_csv_and_xlsx() {
    let dir = TempDir::new().unwrap();
    let y: Vec<f64> = AWKWARD.iter().map(|v| -v / 3.0).collect();
    for name in ["table.csv", "table.xlsx"] {
        let path = dir.path().join(name);
        write_table(&path, &[("u", &AWKWARD), ("y", &y)]).unwrap();
        let l = read_dataset(&path, &ReadOptions::default()).unwrap();
        assert_eq!(bits(&l.dataset.inputs()[0].data), bits(&AWKWARD), "{name}");
        assert_eq!(bits(&l.dataset.outputs()[0].data), bits(&y), "{name}");
    }
}

#[test]
fn data_sets_round_trip_with_rate_names_and_units() {
    let dir = TempDir::new().unwrap();
    let n = 500;
    let wave = |k: f64| {
        (0..n)
            .map(|i| (i as f64 * k).sin() / 7.0)
            .collect::<Vec<_>>()
    };
    let ds = Dataset::new(
        "run",
        2500.0,
        vec![
            Channel::new("u", "V", wave(0.01)),
            Channel::new("u2", "", wave(0.02)),
        ],
        vec![Channel::new("y", "rad/s", wave(0.03))],
    )
    .unwrap();
    for name in ["run.csv", "run.xlsx"] {
        let path = dir.path().join(name);
        write_dataset(&path, &ds).unwrap();
        let l = read_dataset(&path, &ReadOptions::default()).unwrap();
        // Read back, it also knows its file and the hash of its bytes.
        let source = l
            .dataset
            .source()
            .expect("a read data set has a source")
            .clone();
        assert_eq!(source.file, path.display().to_string());
        assert_eq!(source.sha256, sysid_io::sha256_file(&path).unwrap());
        assert_eq!(l.dataset, ds.clone().with_source(source), "{name}");
    }
    let text = std::fs::read_to_string(dir.path().join("run.csv")).unwrap();
    assert!(text.starts_with("t,u [V],u2,y [rad/s]\n0,"), "{text:.40}");
}

#[test]
fn excel_sheet_can_be_chosen_and_table_may_start_anywhere() {
    let dir = TempDir::new().unwrap();
    let path = dir.path().join("book.xlsx");
    let mut book = rust_xlsxwriter::Workbook::new();
    book.add_worksheet().write_string(0, 0, "other").unwrap();
    let sheet = book.add_worksheet();
    sheet.set_name("Data").unwrap();
    for (j, h) in ["t", "u", "y"].iter().enumerate() {
        sheet.write_string(2, j as u16 + 1, *h).unwrap();
        for i in 0..4u32 {
            sheet
                .write_number(3 + i, j as u16 + 1, f64::from(i) * 0.5)
                .unwrap();
        }
    }
    book.save(&path).unwrap();
    let opts = ReadOptions {
        sheet: Some("Data".into()),
        ..Default::default()
    };
    let l = read_dataset(&path, &opts).unwrap();
    assert_eq!(l.dataset.fs(), 2.0);
    assert_eq!(l.dataset.outputs()[0].data, [0.0, 0.5, 1.0, 1.5]);
}

#[test]
fn failed_write_leaves_the_existing_file_untouched_and_no_litter() {
    let dir = TempDir::new().unwrap();
    let path = dir.path().join("keep.csv");
    std::fs::write(&path, "old contents\n").unwrap();
    let err = atomic_write(&path, |w| {
        w.write_all(b"half a new fi")?;
        Err(std::io::Error::other("disk full"))
    })
    .unwrap_err();
    assert!(err.to_string().contains("keep.csv"), "{err}");
    assert!(err.to_string().contains("disk full"), "{err}");
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "old contents\n");
    let entries: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(entries.len(), 1, "temporary file left behind");

    write_table(&path, &[("u", &[1.0, 2.0]), ("y", &[3.0])]).unwrap_err();
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "old contents\n");
}

#[test]
fn successful_write_replaces_the_file() {
    let dir = TempDir::new().unwrap();
    let path = dir.path().join("model.json");
    std::fs::write(&path, "old").unwrap();
    atomic_write(&path, |w| w.write_all(b"{\"new\": true}")).unwrap();
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "{\"new\": true}");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let fresh = dir.path().join("fresh.csv");
        write_table(&fresh, &[("u", &[1.0])]).unwrap();
        let mode = std::fs::metadata(&fresh).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o644);
    }
}

#[test]
fn sha256_of_known_contents() {
    let dir = TempDir::new().unwrap();
    let path = dir.path().join("abc.txt");
    std::fs::write(&path, "abc").unwrap();
    assert_eq!(
        sha256_file(&path).unwrap(),
        "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
    );
    std::fs::write(&path, "").unwrap();
    assert_eq!(
        sha256_file(&path).unwrap(),
        "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
    );
    let missing = dir.path().join("gone.bin");
    let msg = sha256_file(&missing).unwrap_err().to_string();
    assert!(msg.contains("gone.bin"), "{msg}");
}
