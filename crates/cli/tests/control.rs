//! `gimbal-sysid control design | simulate` end to end: a PI controller designed on a hybrid
//! trained on the twin, then judged on the twin on a helicopter's base, its margins
//! measured there as predicted; a notched PID from the linearisation and from the simulated
//! response; bad settings and files refused in words.

mod common;

use common::*;

#[test]
fn a_pi_designed_on_the_hybrid_holds_the_twin_on_a_helicopter() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    twin_record(dir, "train.csv", "10", "777", &[]);
    ok(
        dir,
        &[
            "train",
            "--data",
            "train.csv",
            "--structure",
            "hybrid",
            "--hidden",
            "8",
            "--epochs",
            "30",
            "--quiet",
            "-o",
            "hybrid.json",
        ],
    );
    let said = ok(
        dir,
        &[
            "control",
            "design",
            "--model",
            "hybrid.json",
            "-o",
            "pi.json",
        ],
    );
    assert!(said.contains("phase margin 45.0"), "{said}");
    let design: serde_json::Value = serde_json::from_str(&ok(
        dir,
        &[
            "control",
            "design",
            "--model",
            "hybrid.json",
            "--json",
            "-o",
            "pi.json",
        ],
    ))
    .unwrap();
    let json: serde_json::Value = serde_json::from_str(&ok(
        dir,
        &[
            "control",
            "simulate",
            "--controller",
            "pi.json",
            "--base-motion",
            "helicopter",
            "--duration",
            "4",
            "--measure-margins",
            "--json",
        ],
    ))
    .unwrap();
    let (p, m) = (&design["margins"], &json["measured_margins"]);
    let diff = |k: &str| (p[k].as_f64().unwrap() - m[k].as_f64().unwrap()).abs();
    assert!(
        diff("phase_margin_deg") < 3.0 && diff("gain_margin_db") < 1.0,
        "{p} vs {m}"
    );
    assert!(json["jitter_urad"].as_f64().unwrap() < 500.0, "{json}");
    assert_eq!(json["saturation_share"], 0.0);
    // The inertial rate's response to the base: well below 0 dB at the rotor's lines.
    let ratio = &json["stabilisation_ratio"];
    let (f, db) = (
        ratio["freq_hz"].as_array().unwrap(),
        ratio["db"].as_array().unwrap(),
    );
    let at_22 = f
        .iter()
        .position(|v| (v.as_f64().unwrap() - 22.0).abs() < 0.2)
        .unwrap();
    assert!(db[at_22].as_f64().unwrap() < -20.0, "{}", db[at_22]);
    // A notched PID on the same model, designed from its linearisation and from its
    // simulated response: both cross far above the PI and hold the line of sight better.
    let pi_jitter = json["jitter_urad"].as_f64().unwrap();
    for from in ["linearisation", "response"] {
        let said = ok(
            dir,
            &[
                "control",
                "design",
                "--model",
                "hybrid.json",
                "--structure",
                "pid",
                "--notch",
                "auto",
                "--from",
                from,
                "-o",
                "pid.json",
            ],
        );
        assert!(said.contains("notch at 9"), "{said}");
        let run: serde_json::Value = serde_json::from_str(&ok(
            dir,
            &[
                "control",
                "simulate",
                "--controller",
                "pid.json",
                "--base-motion",
                "helicopter",
                "--duration",
                "4",
                "--json",
            ],
        ))
        .unwrap();
        assert!(
            run["jitter_urad"].as_f64().unwrap() < 0.5 * pi_jitter,
            "{from}: {run} vs PI {pi_jitter}"
        );
    }
    // Each model's controller judged on the same base.
    let table: serde_json::Value = serde_json::from_str(&ok(
        dir,
        &[
            "control",
            "compare",
            "--model",
            "thesis-computed",
            "--model",
            "hand-tuned",
            "--model",
            "hybrid.json",
            "--duration",
            "2",
            "--json",
        ],
    ))
    .unwrap();
    let rows = table["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    for r in rows {
        assert!(r["jitter_urad"].as_f64().unwrap() > 0.0, "{r}");
        assert!(
            r["measured"]["phase_margin_deg"].as_f64().unwrap() > 30.0,
            "{r}"
        );
    }
    // Refused in words.
    fails(
        dir,
        &[
            "control",
            "design",
            "--model",
            "hybrid.json",
            "--notch",
            "-3",
            "-o",
            "x.json",
        ],
        &["--notch"],
    );
    fails(
        dir,
        &[
            "control",
            "design",
            "--model",
            "hybrid.json",
            "--crossover",
            "5",
            "--optimise",
            "-o",
            "x.json",
        ],
        &["--optimise"],
    );
    fails(
        dir,
        &[
            "control",
            "design",
            "--model",
            "hybrid.json",
            "--from",
            "response",
            "--response-amplitude",
            "0",
            "-o",
            "x.json",
        ],
        &["response-amplitude"],
    );
    fails(
        dir,
        &[
            "control",
            "design",
            "--model",
            "hybrid.json",
            "--crossover",
            "30",
            "-o",
            "x.json",
        ],
        &["--crossover", "unstable"],
    );
    fails(
        dir,
        &[
            "control",
            "design",
            "--model",
            "hybrid.json",
            "--phase-margin",
            "0",
            "-o",
            "x.json",
        ],
        &["--phase-margin"],
    );
    fails(
        dir,
        &[
            "control",
            "simulate",
            "--controller",
            "hybrid.json",
            "--duration",
            "1",
        ],
        &["hybrid.json", "not a gimbal-sysid-controller file"],
    );
    fails(
        dir,
        &["control", "simulate", "--controller", "pi.json"],
        &["--duration"],
    );
    write(
        dir,
        "broken.json",
        "{\"format\": \"gimbal-sysid-controller\"",
    );
    fails(
        dir,
        &[
            "control",
            "simulate",
            "--controller",
            "broken.json",
            "--duration",
            "1",
        ],
        &["broken.json"],
    );
}

#[test]
fn the_control_study_writes_its_table_figures_and_reading() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    ok(
        dir,
        &[
            "control",
            "study",
            "--quick",
            "--quiet",
            "--duration",
            "2",
            "--out",
            "cs",
        ],
    );
    let md = std::fs::read_to_string(dir.join("cs/control.md")).unwrap();
    for words in [
        "| model | free-run R^2",
        "hybrid | ",
        "NARX-SP 2/2+2",
        "neural-ss",
        "## Reading",
        "The PI designed on the hybrid crosses at",
    ] {
        assert!(md.contains(words), "control.md lacks `{words}`:\n{md}");
    }
    // Every row of the table has the header's cells.
    let table: Vec<&str> = md.lines().filter(|l| l.starts_with("| ")).collect();
    let cells = |l: &str| l.matches(" | ").count();
    assert!(table.iter().all(|l| cells(l) == cells(table[0])), "{md}");
    for stem in ["control_plants", "control_loops", "control_jitter"] {
        for ext in ["png", "svg"] {
            let f = dir.join(format!("cs/figures/{stem}.{ext}"));
            assert!(
                std::fs::metadata(&f).unwrap().len() > 1000,
                "{}",
                f.display()
            );
        }
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("cs/control.json")).unwrap())
            .unwrap();
    let rows = json["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 14);
    // The hybrid's PI: its margins measured on the twin as predicted.
    let pi = rows
        .iter()
        .find(|r| r["model"] == "hybrid" && r["controller"] == "PI")
        .unwrap();
    let (p, m) = (&pi["predicted"], &pi["measured"]);
    let diff = |k: &str| (p[k].as_f64().unwrap() - m[k].as_f64().unwrap()).abs();
    assert!(
        diff("phase_margin_deg") < 3.0 && diff("gain_margin_db") < 1.0,
        "{pi}"
    );
    fails(
        dir,
        &["control", "study", "--duration", "1", "--out", "x"],
        &["--duration"],
    );
}
