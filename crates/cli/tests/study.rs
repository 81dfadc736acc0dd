//! `study --quick` end to end: the report's structure, and every number of the Markdown
//! report against results.json.

mod common;

use common::*;
use serde_json::Value;
use std::path::Path;
use sysid_core::gimbal::datasets::NAMES as SETS;
use tempfile::TempDir;

/// The Markdown tables of `md`, each as rows of trimmed cells (header first, the `---` line
/// left out).
fn markdown_tables(md: &str) -> Vec<Vec<Vec<String>>> {
    let mut tables = Vec::new();
    let mut current: Vec<Vec<String>> = Vec::new();
    for line in md.lines().chain([""]) {
        if let Some(inner) = line.strip_prefix('|').and_then(|l| l.strip_suffix('|')) {
            let cells: Vec<String> = inner.split('|').map(|c| c.trim().to_string()).collect();
            if !cells.iter().all(|c| c == "---") {
                current.push(cells);
            }
        } else if !current.is_empty() {
            tables.push(std::mem::take(&mut current));
        }
    }
    tables
}

/// Whether the shown `cell` is `value` as a column of `kind` prints it; an exploded run's
/// figure (`{"exploded": number}`) is shown as `exploded`.
fn shows(cell: &str, value: &Value, kind: &str) -> bool {
    match value {
        Value::String(s) => cell == s,
        Value::Object(o) => cell == "exploded" && o["exploded"].is_number(),
        Value::Number(n) => {
            let v = n.as_f64().unwrap();
            let Ok(shown) = cell.parse::<f64>() else {
                return false;
            };
            let tolerance = match kind {
                "mse" => 5e-4 * v.abs(),
                "r2" => 5e-6,
                "fit-pct" => 5e-3,
                "seconds" => 5e-3,
                "count" => 0.5,
                other => panic!("unknown column kind {other}"),
            };
            (shown - v).abs() <= tolerance * (1.0 + 1e-9)
        }
        other => panic!("unexpected JSON cell {other}"),
    }
}

/// The label of the row with the highest `fit` among those with no failed set, as the
/// recommendation picks it from a held-out table.
fn best_row(table: &Value) -> String {
    let columns = table["columns"].as_array().unwrap();
    let column = |prefix: &str| {
        columns
            .iter()
            .position(|c| c["label"].as_str().unwrap().starts_with(prefix))
            .unwrap()
    };
    let (fit, failed) = (column("mean "), column("sets diverged or exploded"));
    table["rows"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["values"][failed] == 0.0)
        .filter_map(|r| Some((r["values"][fit].as_f64()?, r["label"].as_str().unwrap())))
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .expect("a model stayed bounded")
        .1
        .to_string()
}

/// `lab_tests`: the data came from a plant, whose torque and step tests the models start from.
fn check_report(dir: &Path, lab_tests: bool) {
    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap();
    assert_eq!(json["format"], "gimbal-sysid-study");
    assert_eq!(json["format_version"], 2);
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    let tables = json["tables"].as_array().unwrap();
    let ids: Vec<&str> = tables.iter().map(|t| t["id"].as_str().unwrap()).collect();
    assert_eq!(
        ids,
        [
            "simulation",
            "prediction",
            "structure",
            "structure-sets",
            "per-set",
            "generalisation",
            "traditional"
        ]
    );
    let table = |id: &str| tables.iter().find(|t| t["id"] == id).unwrap();
    // The report opens with the recommendation, which names the best bounded model of each
    // held-out table.
    let opening = md.split("\n## ").nth(1).unwrap();
    assert!(opening.starts_with("Recommendation\n"), "{opening}");
    for (id, use_) in [
        ("simulation", "Simulation (controller design)"),
        ("prediction", "One-step prediction"),
    ] {
        let named = format!("**{use_}: {}.**", best_row(table(id)));
        assert!(opening.contains(&named), "{named} in {opening}");
    }
    assert!(
        !md.to_lowercase().contains("issue"),
        "internal references in report.md"
    );
    assert!(md.contains("`gimbal.damping` in a plant file is the viscous part alone"));
    assert!(md.contains("0.18747 in-lb s/rad (damping ratio about 0.005) and the about 0.40"));
    // Every part of every table is a Markdown table of its own, in order.
    let mut shown = markdown_tables(&md).into_iter();
    for table in tables {
        let id = table["id"].as_str().unwrap();
        let columns = table["columns"].as_array().unwrap();
        let rows = table["rows"].as_array().unwrap();
        let labels: Vec<&str> = rows.iter().map(|r| r["label"].as_str().unwrap()).collect();
        match id {
            // Table 4.3's seven networks and the free-run-trained final network.
            "structure" | "structure-sets" => {
                assert_eq!(labels.len(), 8, "{labels:?}");
                assert!(labels.contains(&"NARX-SP 2/2+2"), "{labels:?}");
            }
            // The physics models (from a plant also its lab-identified one and the hybrid
            // from the thesis start) and the three networks trained on random.
            "simulation" => {
                let extra = ["lab-identified", "hybrid, thesis start"];
                assert_eq!(labels.len(), if lab_tests { 9 } else { 7 }, "{labels:?}");
                for l in extra {
                    assert_eq!(labels.contains(&l), lab_tests, "{l} in {labels:?}");
                }
            }
            "prediction" => assert_eq!(labels.len(), 3, "{labels:?}"),
            _ => assert_eq!(
                labels, SETS,
                "table {id} has a row for each of the seven sets"
            ),
        }
        let parts = table["parts"].as_array().unwrap();
        let mut covered: Vec<usize> = Vec::new();
        let mut headers: Vec<String> = Vec::new();
        for part in parts {
            let shown = shown.next().expect("a Markdown table per part");
            let indices: Vec<usize> = part["columns"]
                .as_array()
                .unwrap()
                .iter()
                .map(|i| i.as_u64().unwrap() as usize)
                .collect();
            covered.extend(&indices);
            let header = &shown[0];
            assert!(header.len() <= 8, "table {id}: {} columns", header.len());
            assert_eq!(header.len(), indices.len() + 1, "table {id}: header width");
            for (h, &i) in header[1..].iter().zip(&indices) {
                assert_eq!(h, columns[i]["label"].as_str().unwrap(), "table {id}");
            }
            headers.extend(header[1..].iter().map(|h| h.to_lowercase()));
            assert_eq!(shown.len(), rows.len() + 1, "table {id}: row count");
            for (row, cells) in rows.iter().zip(&shown[1..]) {
                assert_eq!(cells[0], row["label"].as_str().unwrap());
                let values = row["values"].as_array().unwrap();
                assert_eq!(values.len(), columns.len());
                for (cell, &i) in cells[1..].iter().zip(&indices) {
                    let kind = columns[i]["kind"].as_str().unwrap();
                    assert!(
                        shows(cell, &values[i], kind),
                        "table {id}, row {}, column {}: the report shows {cell}, results.json has {}",
                        cells[0],
                        columns[i]["label"],
                        values[i]
                    );
                }
            }
        }
        covered.sort_unstable();
        assert_eq!(
            covered,
            (0..columns.len()).collect::<Vec<_>>(),
            "table {id}: every column in one part"
        );
        for h in headers.iter().filter(|h| h.contains("mse")) {
            assert!(
                h.ends_with("mse [(rad/s)^2]"),
                "table {id}: {h} has its unit"
            );
        }
        assert!(
            headers.iter().any(|h| h.contains("one-step"))
                || ["traditional", "simulation"].contains(&id),
            "table {id} has one-step columns"
        );
        assert!(
            headers.iter().any(|h| h.contains("free-run")) || id == "prediction",
            "table {id} has free-run columns"
        );
        assert!(
            headers.iter().any(|h| h.contains("thesis"))
                || ["structure-sets", "simulation", "prediction"].contains(&id),
            "table {id} shows the thesis's numbers"
        );
        assert!(table["wall_time_s"].as_f64().unwrap() >= 0.0);
    }
    assert!(shown.next().is_none(), "no Markdown table beyond the parts");
    // Numbers are real measurements: a one-step NARX-SP fit of the twin is near the noise
    // floor on its training set even after 10 epochs, far from the FF network.
    let structure = table("structure");
    let one_step_mse = |label: &str| {
        structure["rows"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["label"] == label)
            .unwrap()["values"][0]
            .as_f64()
            .unwrap()
    };
    assert!(one_step_mse("NARX-SP 2/2+2") < 1e-3 * one_step_mse("FF 5"));
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(html.starts_with("<!DOCTYPE html>"));
    // Self-contained: every figure of the Markdown report is embedded, and exists as PNG
    // and SVG.
    let figures = md.matches("](figures/").count() / 2;
    assert!(figures >= 40, "{figures} figures");
    assert_eq!(
        html.matches("src=\"data:image/png;base64,").count(),
        figures
    );
    for entry in std::fs::read_dir(dir.join("figures")).unwrap() {
        let path = entry.unwrap().path();
        let ext = path.extension().unwrap().to_str().unwrap();
        assert!(ext == "png" || ext == "svg", "{}", path.display());
        assert!(
            std::fs::metadata(&path).unwrap().len() > 5_000,
            "{}",
            path.display()
        );
    }
    assert_eq!(
        std::fs::read_dir(dir.join("figures")).unwrap().count(),
        2 * figures
    );
    for id in ["structure", "per-set", "generalisation", "traditional"] {
        let title = table(id)["title"].as_str().unwrap();
        assert!(md.contains(&format!("## {title}")), "report.md: {title}");
    }
    // Every model of a table is in its overlay, or the caption says why it is not drawn.
    for (figure, model) in [
        ("overlay_traditional_step", "thesis-computed"),
        ("overlay_generalisation_step", "NARX 2/2+2 (FR)"),
        ("overlay_structures_free_run_sine5", "FF 5"),
    ] {
        let svg = std::fs::read_to_string(dir.join(format!("figures/{figure}.svg"))).unwrap();
        let caption = md
            .lines()
            .find(|l| l.starts_with("![") && l.contains(&format!("figures/{figure}.png")))
            .unwrap();
        assert!(
            svg.contains(&format!("{model}, free-run"))
                || caption.contains(&format!("not drawn: {model}"))
                || caption.contains(&format!(", {model} (")),
            "{figure}: {model}"
        );
    }
    for model in ["narxsp2_random.json", "grey-box.json", "hand-tuned.json"] {
        assert!(dir.join("models").join(model).is_file(), "{model}");
    }
}

#[test]
fn quick_study_reports_every_table_with_the_numbers_of_results_json() {
    let d = TempDir::new().unwrap();
    let out = ok(d.path(), &["study", "--quick", "--out", "rep", "--quiet"]);
    assert!(out.contains("study done in"), "{out}");
    check_report(&d.path().join("rep"), true);
    // The kept models serve eval on the same twin sets (seed 1, the study's default).
    ok(d.path(), &["datasets", "--out", "sets", "--seed", "1"]);
    for (model, mode) in [
        ("grey-box.json", "free-run"),
        ("narxsp2_random.json", "one-step"),
    ] {
        let out = ok(
            d.path(),
            &[
                "eval",
                "--json",
                "--model",
                &format!("rep/models/{model}"),
                "--data",
                "sets/step.csv",
            ],
        );
        let m: Value = serde_json::from_str(out.trim()).unwrap();
        assert_eq!(m["mode"], mode);
        assert_eq!(m["samples"], if mode == "free-run" { 30000 } else { 29998 });
    }
}

#[test]
fn study_on_a_data_folder_reads_the_seven_sets_and_names_what_is_missing() {
    let d = TempDir::new().unwrap();
    ok(d.path(), &["datasets", "--out", "sets", "--seed", "3"]);
    std::fs::rename(d.path().join("sets/chirp.csv"), d.path().join("chirp.csv")).unwrap();
    fails(
        d.path(),
        &[
            "study", "--quick", "--data", "sets", "--out", "rep", "--quiet",
        ],
        &["chirp.csv", "missing"],
    );
    // A refused study leaves no report folder behind.
    assert!(!d.path().join("rep").exists());
    std::fs::rename(d.path().join("chirp.csv"), d.path().join("sets/chirp.csv")).unwrap();
    ok(
        d.path(),
        &[
            "study",
            "--quick",
            "--data",
            "sets",
            "--rest-start",
            "--out",
            "rep",
            "--quiet",
        ],
    );
    check_report(&d.path().join("rep"), false);
    fails(
        d.path(),
        &["study", "--quick", "--trials", "0", "--out", "rep2"],
        &["trials"],
    );
    assert!(!d.path().join("rep2").exists());
    fails(
        d.path(),
        &["datasets", "--out", "sets2", "--plant", "nothere.toml"],
        &["nothere.toml"],
    );
    assert!(!d.path().join("sets2").exists());
}
