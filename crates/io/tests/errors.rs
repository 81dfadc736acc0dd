//! Every bad input gives an error that names the file and, for a cell, its line and column.

use std::path::PathBuf;
use sysid_io::{read_dataset, write_table, ColumnSel, IoError, ReadOptions};
use tempfile::TempDir;

fn file(dir: &TempDir, name: &str, text: &str) -> PathBuf {
    let path = dir.path().join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// The error message of reading `text` from `bad.csv`, checked to name the file.
fn message(text: &str, opts: &ReadOptions) -> String {
    let dir = TempDir::new().unwrap();
    let path = file(&dir, "bad.csv", text);
    let msg = read_dataset(&path, opts).unwrap_err().to_string();
    assert!(msg.contains(&path.display().to_string()), "{msg}");
    msg
}

fn assert_has(msg: &str, parts: &[&str]) {
    for p in parts {
        assert!(msg.contains(p), "`{p}` missing from: {msg}");
    }
}

#[test]
fn missing_file() {
    let path = PathBuf::from("/nonexistent/dir/run1.csv");
    for p in [
        path.clone(),
        path.with_extension("xlsx"),
        path.with_extension("mat"),
    ] {
        let err = read_dataset(&p, &ReadOptions::default()).unwrap_err();
        assert!(matches!(err, IoError::Open { .. }), "{err:?}");
        assert_has(&err.to_string(), &["cannot read", &p.display().to_string()]);
    }
}

#[test]
fn empty_file_comments_only_and_header_only() {
    for text in ["", "\n\n", "# nothing here\n% nor here\n", "u,y\n"] {
        assert_has(&message(text, &ReadOptions::default()), &["no data rows"]);
    }
}

#[test]
fn non_numeric_cell_names_line_column_and_text() {
    let msg = message("# c\nu,y\n1,2\n3,abc\n", &ReadOptions::default());
    assert_has(&msg, &["line 4, column 2 (`y`)", "`abc` is not a number"]);
    let msg = message("1 2\n3 4x\n", &ReadOptions::default());
    assert_has(&msg, &["line 2, column 2:", "`4x`"]);
}

#[test]
fn nan_and_infinite_cells() {
    for bad in ["NaN", "inf", "-Infinity", "1e999"] {
        let msg = message(&format!("u,y\n1,2\n{bad},3\n"), &ReadOptions::default());
        assert_has(
            &msg,
            &[
                "line 3, column 1 (`u`)",
                &format!("`{bad}`"),
                "not a finite number",
            ],
        );
    }
}

#[test]
fn ragged_row() {
    let msg = message("u,y\n1,2\n3,4\n5\n", &ReadOptions::default());
    assert_has(&msg, &["line 4", "expected 2 fields, found 1"]);
    let msg = message("1 2\n3 4 5\n", &ReadOptions::default());
    assert_has(&msg, &["line 2", "expected 2 fields, found 3"]);
}

#[test]
fn non_uniform_time_names_the_odd_step() {
    let msg = message(
        "t,u,y\n0,1,1\n0.1,1,1\n0.2,1,1\n0.4,1,1\n0.5,1,1\n",
        &ReadOptions::default(),
    );
    assert_has(
        &msg,
        &[
            "line 5, column 1 (`t`)",
            "step 0.2",
            "0.1 was expected",
            "uniformly",
        ],
    );
    let msg = message(
        "t,u,y\n0,1,1\n1,1,1\n1,1,1\n2,1,1\n",
        &ReadOptions::default(),
    );
    assert_has(&msg, &["line 4", "step 0 found", "increasing"]);
    let msg = message("t,u,y\n2,1,1\n1,1,1\n0,1,1\n", &ReadOptions::default());
    // Mostly decreasing or constant: not a time column at all, whatever the odd step.
    assert_has(
        &msg,
        &[
            "column 1 (`t`)",
            "not a time column",
            "do not increase (median step -1)",
        ],
    );
}

#[test]
fn given_rate_disagreeing_with_time_column() {
    let opts = ReadOptions {
        fs: Some(2000.0),
        ..Default::default()
    };
    let msg = message("t,u,y\n0,1,1\n0.001,1,1\n0.002,1,1\n", &opts);
    assert_has(&msg, &["1000 Hz", "2000 Hz"]);
}

#[test]
fn unknown_column_lists_the_available_ones() {
    let opts = ReadOptions {
        outputs: vec![ColumnSel::parse("z")],
        ..Default::default()
    };
    let msg = message("t,u [V],y\n0,1,1\n1,1,1\n", &opts);
    assert_has(&msg, &["no column named `z`", "`t`, `u [V]`, `y`"]);
    let msg = message("0 1\n1 1\n", &opts);
    assert_has(&msg, &["no column named `z`", "no header row", "by number"]);
}

#[test]
fn column_number_out_of_range() {
    for n in ["0", "3"] {
        let opts = ReadOptions {
            inputs: vec![ColumnSel::parse(n)],
            ..Default::default()
        };
        let msg = message("u,y\n1,1\n", &opts);
        assert_has(&msg, &[&format!("no column {n}"), "numbered 1 to 2"]);
    }
}

#[test]
fn too_few_columns() {
    let msg = message("1\n2\n", &ReadOptions::default());
    assert_has(&msg, &["only 1 data column"]);
    let msg = message("t,u\n0,1\n1,2\n", &ReadOptions::default());
    assert_has(&msg, &["only 1 data column"]);
}

#[test]
fn core_data_errors_are_wrapped_with_the_file() {
    let opts = ReadOptions {
        fs: Some(-5.0),
        ..Default::default()
    };
    let msg = message("1,2\n3,4\n", &opts);
    assert_has(&msg, &["sample rate must be a positive number"]);
}

#[test]
fn output_directory_missing() {
    let dir = TempDir::new().unwrap();
    let path = dir.path().join("no/such/dir/out.csv");
    let err = write_table(&path, &[("u", &[1.0])]).unwrap_err();
    assert!(matches!(err, IoError::NoDirectory { .. }), "{err:?}");
    assert_has(
        &err.to_string(),
        &[&path.display().to_string(), "does not exist"],
    );
}

#[test]
fn unequal_columns_are_not_written() {
    let dir = TempDir::new().unwrap();
    let path = dir.path().join("out.csv");
    let err = write_table(&path, &[("u", &[1.0, 2.0]), ("y", &[1.0])]).unwrap_err();
    assert_has(
        &err.to_string(),
        &["out.csv", "`y` has 1 values but `u` has 2"],
    );
    assert!(!path.exists());
}

#[test]
fn excel_errors() {
    let dir = TempDir::new().unwrap();
    let path = file(&dir, "junk.xlsx", "this is not a zip file");
    let msg = read_dataset(&path, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert_has(&msg, &["junk.xlsx", "Excel"]);

    let path = dir.path().join("ok.xlsx");
    write_table(&path, &[("u", &[1.0]), ("y", &[2.0])]).unwrap();
    let opts = ReadOptions {
        sheet: Some("Data".into()),
        ..Default::default()
    };
    let msg = read_dataset(&path, &opts).unwrap_err().to_string();
    assert_has(&msg, &["ok.xlsx", "no sheet named `Data`", "Sheet1"]);
}

#[test]
fn excel_cell_errors_name_row_and_column() {
    let dir = TempDir::new().unwrap();
    let path = dir.path().join("cells.xlsx");
    let mut book = rust_xlsxwriter::Workbook::new();
    let sheet = book.add_worksheet();
    sheet.write_string(0, 0, "u").unwrap();
    sheet.write_string(0, 1, "y").unwrap();
    sheet.write_number(1, 0, 1.0).unwrap();
    sheet.write_number(1, 1, 2.0).unwrap();
    sheet.write_number(2, 0, 3.0).unwrap();
    sheet.write_string(2, 1, "oops").unwrap();
    book.save(&path).unwrap();
    let msg = read_dataset(&path, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert_has(&msg, &["cells.xlsx", "row 3, column 2 (`y`)", "`oops`"]);

    // A gap in a used column is reported as such (row 4 is empty and skipped).
    sheet_gap(&path);
    let msg = read_dataset(&path, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert_has(
        &msg,
        &["row 5, column 1 (`u`): an empty cell is not a number"],
    );
}

fn sheet_gap(path: &std::path::Path) {
    let mut book = rust_xlsxwriter::Workbook::new();
    let sheet = book.add_worksheet();
    sheet.write_string(0, 0, "u").unwrap();
    sheet.write_string(0, 1, "y").unwrap();
    sheet.write_number(1, 0, 1.0).unwrap();
    sheet.write_number(1, 1, 2.0).unwrap();
    sheet.write_number(4, 1, 5.0).unwrap();
    book.save(path).unwrap();
}

#[test]
fn binary_garbage_as_text_is_an_error_not_a_panic() {
    let dir = TempDir::new().unwrap();
    let path = dir.path().join("noise.dat");
    let bytes: Vec<u8> = (0..4000u32)
        .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
        .collect();
    std::fs::write(&path, bytes).unwrap();
    let msg = read_dataset(&path, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert_has(&msg, &["noise.dat"]);
}
