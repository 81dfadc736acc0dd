//! Reading delimited text: separators, headers, time columns, column choice, units.

use std::path::PathBuf;
use sysid_io::{read_dataset, ColumnSel, FsSource, Loaded, ReadOptions};
use tempfile::TempDir;

fn file(dir: &TempDir, name: &str, text: &str) -> PathBuf {
    let path = dir.path().join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn read(text: &str, opts: &ReadOptions) -> Loaded {
    let dir = TempDir::new().unwrap();
    read_dataset(&file(&dir, "data.csv", text), opts).unwrap()
}

fn inputs(l: &Loaded) -> Vec<Vec<f64>> {
    l.dataset.inputs().iter().map(|c| c.data.clone()).collect()
}

fn outputs(l: &Loaded) -> Vec<Vec<f64>> {
    l.dataset.outputs().iter().map(|c| c.data.clone()).collect()
}

#[test]
fn header_and_time_column_give_names_and_rate() {
    let l = read(
        "t,u,y\n0,1,2\n0.001,3,4\n0.002,5,6\n",
        &ReadOptions::default(),
    );
    assert_eq!(l.fs_source, FsSource::TimeColumn);
    assert_eq!(l.dataset.fs(), 1000.0);
    assert_eq!(inputs(&l), [[1.0, 3.0, 5.0]]);
    assert_eq!(outputs(&l), [[2.0, 4.0, 6.0]]);
    assert_eq!(l.dataset.inputs()[0].name, "u");
    assert_eq!(l.dataset.name(), "data");
}

#[test]
fn every_separator_is_detected() {
    for sep in [",", ";", "\t", " ", "  \t "] {
        let text = format!("u{sep}y\n1.5{sep}-2\n3{sep}4e-3\n");
        let l = read(&text, &ReadOptions::default());
        assert_eq!(inputs(&l), [[1.5, 3.0]], "separator {sep:?}");
        assert_eq!(outputs(&l), [[-2.0, 4e-3]], "separator {sep:?}");
    }
}

#[test]
fn thesis_layout_without_header_assumes_2500_hz() {
    let l = read("0.5 1.5 9\n0.25 2.5 9\n", &ReadOptions::default());
    assert_eq!(inputs(&l), [[0.5, 0.25]]);
    assert_eq!(outputs(&l), [[1.5, 2.5]]);
    assert_eq!(l.dataset.inputs()[0].name, "u");
    assert_eq!(l.dataset.outputs()[0].name, "y");
    assert_eq!(l.fs_source, FsSource::Assumed);
    assert_eq!(l.dataset.fs(), 2500.0);
    assert!(l.notes.iter().any(|n| n.contains("2500")), "{:?}", l.notes);
}

#[test]
fn given_rate_is_used_without_time_column_and_checked_with_one() {
    let opts = ReadOptions {
        fs: Some(100.0),
        ..Default::default()
    };
    let l = read("1,2\n3,4\n", &opts);
    assert_eq!((l.fs_source, l.dataset.fs()), (FsSource::Given, 100.0));
    let l = read("t,u,y\n0,1,2\n0.01,3,4\n", &opts);
    assert_eq!((l.fs_source, l.dataset.fs()), (FsSource::TimeColumn, 100.0));
}

#[test]
fn time_column_names_are_recognised() {
    for name in [
        "t", "T", "time", "Time", "time_s", "t_s", "time (s)", "t [s]",
    ] {
        let l = read(
            &format!("{name},u,y\n1,1,2\n1.5,3,4\n2,3,4\n"),
            &ReadOptions::default(),
        );
        assert_eq!(l.dataset.fs(), 2.0, "{name}");
        assert_eq!(inputs(&l), [[1.0, 3.0, 3.0]], "{name}");
    }
}

#[test]
fn written_time_stamps_give_the_exact_rate() {
    let fs = 2500.0;
    let text: String = (0..1000)
        .map(|i| format!("{:?},1,2\n", i as f64 / fs))
        .collect();
    let l = read(&format!("t,u,y\n{text}"), &ReadOptions::default());
    assert_eq!(l.dataset.fs(), fs);
}

#[test]
fn columns_are_chosen_by_name_and_by_number() {
    let opts = ReadOptions {
        inputs: vec![ColumnSel::parse("c"), ColumnSel::parse("4")],
        outputs: vec![ColumnSel::parse("1")],
        time: Some(ColumnSel::Name("b".into())),
        ..Default::default()
    };
    let l = read("a,b,c,d\n1,0,3,4\n5,1,7,8\n", &opts);
    assert_eq!(inputs(&l), [[3.0, 7.0], [4.0, 8.0]]);
    assert_eq!(outputs(&l), [[1.0, 5.0]]);
    assert_eq!(l.dataset.fs(), 1.0);
    // Without a header, numbers name the columns and channels are numbered.
    let opts = ReadOptions {
        inputs: vec![ColumnSel::Number(3), ColumnSel::Number(2)],
        ..Default::default()
    };
    let l = read("1,2,3\n4,5,6\n", &opts);
    assert_eq!(inputs(&l), [[3.0, 6.0], [2.0, 5.0]]);
    assert_eq!(outputs(&l), [[1.0, 4.0]]);
    assert_eq!(l.dataset.inputs()[1].name, "u2");
}

#[test]
fn column_sel_parses_digits_as_numbers() {
    assert_eq!(ColumnSel::parse("2"), ColumnSel::Number(2));
    assert_eq!(ColumnSel::parse(" 10 "), ColumnSel::Number(10));
    assert_eq!(ColumnSel::parse("u1"), ColumnSel::Name("u1".into()));
    assert_eq!(ColumnSel::parse("-1"), ColumnSel::Name("-1".into()));
}

#[test]
fn u_and_y_headers_are_inputs_and_outputs_and_y_true_is_ignored() {
    let l = read(
        "t,y_true,y1,u1,note,u2,y2,ytrue\n0,9,1,2,x,3,4,9\n1,9,5,6,x,7,8,9\n",
        &ReadOptions::default(),
    );
    let names = |c: &[sysid_core::Channel]| c.iter().map(|c| c.name.clone()).collect::<Vec<_>>();
    assert_eq!(names(l.dataset.inputs()), ["u1", "u2"]);
    assert_eq!(names(l.dataset.outputs()), ["y1", "y2"]);
    assert!(
        l.notes.iter().any(|n| n.contains("`u1` (column 4)")),
        "{:?}",
        l.notes
    );
}

#[test]
fn units_are_read_from_headers() {
    let l = read(
        "time (s),\"u [V]\",y (rad/s)\n0,1,2\n0.5,3,4\n",
        &ReadOptions::default(),
    );
    let (u, y) = (&l.dataset.inputs()[0], &l.dataset.outputs()[0]);
    assert_eq!((u.name.as_str(), u.unit.as_str()), ("u", "V"));
    assert_eq!((y.name.as_str(), y.unit.as_str()), ("y", "rad/s"));
    assert_eq!(l.dataset.fs(), 2.0);
}

#[test]
fn comments_blank_lines_bom_and_crlf_are_tolerated() {
    let text = "\u{feff}# exported by the rig\r\n% MATLAB comment\r\n\r\nu,y\r\n1,2\r\n  \r\n# mid\r\n3,4\r\n";
    let l = read(text, &ReadOptions::default());
    assert_eq!(inputs(&l), [[1.0, 3.0]]);
    assert_eq!(outputs(&l), [[2.0, 4.0]]);
}

#[test]
fn semicolons_with_decimal_commas() {
    let l = read("u;y\n1,5;2,25\n-3;4,0\n", &ReadOptions::default());
    assert_eq!(inputs(&l), [[1.5, -3.0]]);
    assert_eq!(outputs(&l), [[2.25, 4.0]]);
}

#[test]
fn text_in_ignored_columns_does_no_harm() {
    let l = read("u,y,label\n1,2,start\n3,4,\n", &ReadOptions::default());
    assert_eq!(inputs(&l), [[1.0, 3.0]]);
}
