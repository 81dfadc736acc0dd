//! The bad-input table: every command, flags and files a user gets wrong. Each case must
//! fail cleanly (non-zero exit, no panic), say what its needles say (the flag or file and
//! the reason), and leave every file in the folder byte for byte as it was.

mod common;

use common::*;
use std::collections::BTreeMap;
use std::path::Path;

/// `(command line, what the message must contain)`. The command line is split at spaces.
const CASES: &[(&str, &[&str])] = &[
    // ---- signal ----
    (
        "signal design --max-angle 50% --band 50:5 --duration 20 -o out.csv",
        &["--band", "above the lower"],
    ),
    (
        "signal design --max-angle 50% --band 5 --duration 20 -o out.csv",
        &["--band", "LO:HI"],
    ),
    (
        "signal design --max-angle 50% --band 0.2:2000 --duration 20 -o out.csv",
        &["--band 0.2:2000", "Nyquist"],
    ),
    (
        "signal design --max-angle 50% --band 0.2:50 --duration 1 -o out.csv",
        &["--band", "one period"],
    ),
    (
        "signal design --max-angle -1 --band 0.2:50 --duration 20 -o out.csv",
        &["--max-angle -1", "positive"],
    ),
    (
        "signal design --max-angle 50% --plant linear --band 0.2:50 --duration 20 -o out.csv",
        &["--max-angle 50%", "travel stops"],
    ),
    (
        "signal design --max-angle 0.001 --band 0.2:50 --duration 20 -o out.csv",
        &["--max-angle 0.001", "rests at"],
    ),
    (
        "signal design --max-angle 50% --band 0.2:50 --duration 20 --fade 30 -o out.csv",
        &["--fade 30", "half the duration"],
    ),
    (
        "signal design --max-angle 50% --band 0.2:50 --duration 20 --u-max 0 -o out.csv",
        &["--u-max 0", "positive"],
    ),
    (
        "signal design --max-angle 50% --band 0.2:50 --duration NaN -o out.csv",
        &["--duration NaN"],
    ),
    (
        "signal design --max-angle 50% --band 0.2:50 --duration 20 --slew-max -5 -o out.csv",
        &["--slew-max -5", "positive"],
    ),
    (
        "signal design --max-angle 50% --band 0.2:50 --duration 20 --model truncated.json -o out.csv",
        &["truncated.json"],
    ),
    (
        "signal design --max-angle 50% --band 0.2:50 --duration 20 -o out.xls",
        &["out.xls"],
    ),
    (
        "signal chirp --amplitude NaN -o out.csv",
        &["--amplitude", "must be finite, got NaN"],
    ),
    (
        "signal sines --freqs 5,inf -o out.csv",
        &["--freqs", "must be finite, got inf"],
    ),
    ("signal chirp --duration -1 -o out.csv", &["duration", "-1"]),
    ("signal chirp --fs 0 -o out.csv", &["fs", "0"]),
    ("signal chirp --fs NaN -o out.csv", &["fs", "NaN"]),
    (
        "signal random-segments --segments 2:NaN:0.5 -o out.csv",
        &["--segments", "2:NaN:0.5", "three finite numbers"],
    ),
    (
        "signal random-segments --segments 2:-1 -o out.csv",
        &["--segments", "2:-1", "DURATION:MIN:MAX"],
    ),
    ("signal prbs --order 0 -o out.csv", &["order", "0"]),
    ("signal prbs --order 64 -o out.csv", &["order", "64"]),
    (
        "signal random-steps --min-hold 0.1 --max-hold 0.01 -o out.csv",
        &["min_hold", "max_hold"],
    ),
    (
        "signal multisine --phase sideways -o out.csv",
        &["--phase", "sideways"],
    ),
    ("signal step --hold 0.1 -o out.csv", &["--hold", "step"]),
    (
        "signal chirp -o out.xls",
        &["out.xls", "`.xls` is not a table format", ".xlsx"],
    ),
    ("signal chirp --seed -1 -o out.csv", &["--seed", "-1"]),
    // ---- train: flags ----
    (
        "train --data d.csv --regularization decay:x -o out.json",
        &["--regularization", "decay:x"],
    ),
    (
        "train --data d.csv --regularization decay:-1 -o out.json",
        &["--regularization", "-1"],
    ),
    (
        "train --data d.csv --regularization ridge -o out.json",
        &["--regularization", "ridge"],
    ),
    (
        "train --data d.csv --structure hybrid --regularization bayes -o out.json",
        &["--regularization bayes", "state models"],
    ),
    (
        "train --data d.csv --time-limit -1 -o out.json",
        &["time", "-1"],
    ),
    (
        "train --data d.csv --time-limit NaN -o out.json",
        &["time", "NaN"],
    ),
    (
        "train --data d.csv --epochs 0 -o out.json",
        &["epochs", "0"],
    ),
    ("train --data d.csv --mu 0 -o out.json", &["mu", "0"]),
    ("train --data d.csv --mu-dec 2 -o out.json", &["mu", "2"]),
    (
        "train --data d.csv --max-fail 0 --validation 200:300 --range 0:200 -o out.json",
        &["max", "0"],
    ),
    ("train --data d.csv --goal -1 -o out.json", &["goal", "-1"]),
    (
        "train --data d.csv --lr -0.1 --algorithm gdm -o out.json",
        &["lr", "-0.1"],
    ),
    (
        "train --data d.csv --momentum 1.5 --algorithm gdm -o out.json",
        &["momentum", "1.5"],
    ),
    (
        "train --data d.csv --validation 300:200 --range 0:200 -o out.json",
        &["300:200"],
    ),
    (
        "train --data d.csv --validation nothere.csv -o out.json",
        &["nothere.csv"],
    ),
    ("train --data d.csv --init 100000 -o out.json", &["100000"]),
    (
        "train --data d.csv --structure neural-ss --states 0 -o out.json",
        &["states", "0"],
    ),
    (
        "train --data d.csv --structure neural-ss --states 2 --encoder-lags 1 -o out.json",
        &["encoder", "1"],
    ),
    (
        "train --data d.csv --structure hybrid --free xyz -o out.json",
        &["--free", "xyz"],
    ),
    (
        "train --data d.csv --structure hybrid --physics nothere.json -o out.json",
        &["nothere.json"],
    ),
    (
        "train --data d.csv --structure hybrid --physics m.json -o out.json",
        &["--physics m.json", "no physical parameters"],
    ),
    (
        "train --data d.csv --structure hybrid --features nonsense -o out.json",
        &["--features", "nonsense"],
    ),
    (
        "train --data d.csv --structure narx --mode free-run --horizons 0 -o out.json",
        &["horizons", "0"],
    ),
    (
        "train --data d.csv --structure ff --mode free-run -o out.json",
        &["--mode free-run", "output feedback"],
    ),
    (
        "train --data d.csv --hidden 3 --activations tanh,tanh,tanh -o out.json",
        &["activations", "3"],
    ),
    (
        "train --data d.csv --input-delays 3:1 -o out.json",
        &["3:1"],
    ),
    (
        "train --data d.csv --input-delays x -o out.json",
        &["--input-delays", "x"],
    ),
    (
        "train --data d.csv --seed -1 -o out.json",
        &["--seed", "-1"],
    ),
    (
        "train --data d.csv --trials -2 -o out.json",
        &["--trials", "-2"],
    ),
    (
        "train --data d.csv --inputs u --outputs nope -o out.json",
        &["nope", "d.csv"],
    ),
    (
        "train --data d.csv --time u -o out.json",
        &["d.csv", "column 2 (`u`)", "not a time column"],
    ),
    (
        "train --data d.csv --fs -5 -o out.json",
        &["--fs", "-5", "positive"],
    ),
    (
        "train --data d.csv --validation-x 1 -o out.json",
        &["--validation-x"],
    ),
    ("train --data d.csv -o d.csv", &["d.csv", "input"]),
    ("train --data empty.csv -o out.json", &["empty.csv"]),
    ("train --data d.csv --range 0:1 -o out.json", &["d.csv"]),
    // ---- eval ----
    (
        "eval --model m.json --data d.csv --mode k-step:0",
        &["k-step:0"],
    ),
    (
        "eval --model m.json --data d.csv --mode k-step:x",
        &["k-step:x"],
    ),
    (
        "eval --model m.json --data d.csv --mode sideways",
        &["sideways"],
    ),
    (
        "eval --model m.json --data d.csv --predictions out.png",
        &["out.png", "`.png` is not a table format"],
    ),
    (
        "eval --model m.json --data d.csv --plot out.gif",
        &["out.gif"],
    ),
    (
        "eval --model m.json --data d.csv --init -5",
        &["--init", "-5"],
    ),
    ("eval --model d.csv --data d.csv", &["d.csv"]),
    (
        "eval --model m.json --data d.csv --data d.csv --plot out.png",
        &["--plot", "single"],
    ),
    (
        "eval --model m.json --data d.csv --predictions m.json",
        &["m.json"],
    ),
    ("eval --model nothere.json --data d.csv", &["nothere.json"]),
    ("eval --model m.json --data nothere.csv", &["nothere.csv"]),
    (
        "eval --model m.json --data d.csv --init 100000",
        &["100000"],
    ),
    // ---- validate ----
    (
        "validate --model m.json --data d.csv --lags 0",
        &["lags", "0"],
    ),
    (
        "validate --model m.json --data d.csv --lags 100000",
        &["lags", "100000"],
    ),
    (
        "validate --model m.json --data d.csv --horizons 0",
        &["horizons"],
    ),
    (
        "validate --model m.json --data d.csv --mode k-step:0",
        &["k-step:0"],
    ),
    (
        "validate --model m.json --data d.csv --lags -1",
        &["--lags", "-1"],
    ),
    (
        "validate --model truncated.json --data d.csv",
        &["truncated.json"],
    ),
    // ---- plant ----
    (
        "plant simulate --input d.csv --change gimbal.inertia=x@2 -o out.csv",
        &["--change", "gimbal.inertia", "`x`"],
    ),
    (
        "plant simulate --input d.csv --change gimbal.nope=1@2 -o out.csv",
        &["--change", "gimbal.nope", "not a plant-file key"],
    ),
    (
        "plant simulate --input d.csv --change gimbal.inertia=-100%@2 -o out.csv",
        &["--change", "-100%", "above -100"],
    ),
    (
        "plant simulate --input d.csv --change gimbal.inertia=+30% -o out.csv",
        &["--change", "KEY=VALUE@SECONDS"],
    ),
    (
        "plant simulate --input d.csv --change gimbal.inertia=+30%@-1 -o out.csv",
        &["--change", "`-1`", "seconds"],
    ),
    (
        "plant simulate --input d.csv --change stops.enabled=+5%@1 -o out.csv",
        &["--change", "stops.enabled", "no percentage"],
    ),
    (
        "plant simulate --input d.csv --change gimbal.inertia=-2@1 -o out.csv",
        &["--change", "inertia"],
    ),
    (
        "plant simulate --input nothere.csv -o out.csv",
        &["nothere.csv"],
    ),
    (
        "plant simulate --input d.csv --column nope -o out.csv",
        &["error: d.csv: no column named `nope`", "available"],
    ),
    (
        "plant simulate --input d.csv --plant nothere.toml -o out.csv",
        &["nothere.toml"],
    ),
    (
        "plant simulate --input d.csv --plant bad.toml -o out.csv",
        &["bad.toml", "line"],
    ),
    (
        "plant simulate --input d.csv --plant negative.toml -o out.csv",
        &["negative.toml", "inertia"],
    ),
    (
        "plant simulate --input d.csv --fs 2500 -o out.csv",
        &["2500", "1000"],
    ),
    (
        "plant simulate --input d.csv --seed x -o out.csv",
        &["--seed", "x"],
    ),
    ("plant simulate --input d.csv -o d.csv", &["d.csv", "input"]),
    (
        "plant simulate --input d.csv --fs 1000 -o out.gif",
        &["out.gif", "`.gif` is not a table format"],
    ),
    ("plant show --plant bad.toml", &["bad.toml", "line"]),
    (
        "plant show --plant unknown-field.toml",
        &["unknown-field.toml", "wobble"],
    ),
    // ---- physics ----
    ("physics identify --step nothere.csv", &["nothere.csv"]),
    (
        "physics identify --step d.csv --angle nope",
        &["nope", "d.csv"],
    ),
    (
        "physics identify --step step.csv --current-scale 0",
        &["current", "0"],
    ),
    (
        "physics identify --step step.csv --spring -1",
        &["spring", "-1"],
    ),
    (
        "physics identify --step step.csv --torque-angle nothere.csv",
        &["nothere.csv"],
    ),
    (
        "physics fit --data d.csv --free xyz -o out.json",
        &["--free", "xyz"],
    ),
    (
        "physics fit --data d.csv --start nothere.json -o out.json",
        &["nothere.json"],
    ),
    (
        "physics fit --data d.csv --epochs 0 -o out.json",
        &["epochs", "0"],
    ),
    (
        "physics fit --data d.csv --spring -1 -o out.json",
        &["spring", "-1"],
    ),
    (
        "physics fit --data d.csv --init 100000 -o out.json",
        &["400 samples", "initialisation window of 100000 samples"],
    ),
    ("physics fit --data d.csv -o d.csv", &["d.csv", "input"]),
    // ---- plot ----
    ("plot time --data d.csv -o out.gif", &["out.gif"]),
    (
        "plot time --data d.csv --zoom 0.2:0.1 -o out.png",
        &["--zoom", "0.2:0.1"],
    ),
    (
        "plot time --data d.csv --zoom x -o out.png",
        &["--zoom", "x"],
    ),
    ("plot time --data nothere.csv -o out.png", &["nothere.csv"]),
    ("plot overlay --data d.csv -o out.png", &["--model"]),
    (
        "plot overlay --data d.csv --model nothere.json -o out.png",
        &["nothere.json"],
    ),
    (
        "plot overlay --data d.csv --model m.json -o d.csv",
        &["d.csv"],
    ),
    (
        "plot bode --data d.csv --model m.json --segment 1 -o out.png",
        &["segment", "1"],
    ),
    (
        "plot bode --data d.csv --model m.json --max-freq -5 -o out.png",
        &["--max-freq", "-5", "positive"],
    ),
    (
        "plot residuals --data d.csv --model m.json --lags 0 -o out.png",
        &["lags", "0"],
    ),
    ("plot training --model d.csv -o out.png", &["d.csv"]),
    ("plot spectrum --data empty.csv -o out.png", &["empty.csv"]),
    ("plot sideways --data d.csv -o out.png", &["sideways"]),
    // ---- adapt ----
    (
        "adapt --model m.json --data d.csv --method ekf",
        &["ekf", "physical parameters", "rls"],
    ),
    (
        "adapt --model m.json --data d.csv --method rls --forgetting 0",
        &["--forgetting", "(0, 1]"],
    ),
    (
        "adapt --model m.json --data d.csv --method rls --forgetting NaN",
        &["--forgetting"],
    ),
    (
        "adapt --model m.json --data d.csv --method lm-window --window 3",
        &["--window", "10 samples"],
    ),
    (
        "adapt --model m.json --data d.csv --method rls --horizon 0",
        &["--horizon", "at least 1"],
    ),
    (
        "adapt --model m.json --data d.csv --method ekf --params wobble",
        &["--params", "wobble"],
    ),
    (
        "adapt --model m.json --data d.csv --method rls --predictions d.csv",
        &["d.csv", "input"],
    ),
    (
        "adapt --model truncated.json --data d.csv --method rls",
        &["truncated.json"],
    ),
    (
        "adapt --model m.json --data d.csv --method rls --predictions out.xls",
        &["out.xls"],
    ),
    // ---- datasets, study ----
    (
        "datasets --out outdir --plant nothere.toml",
        &["nothere.toml"],
    ),
    ("datasets --out d.csv", &["d.csv"]),
    ("study --data nothere --out outdir", &["nothere"]),
    (
        "study --data outdir --out outdir2",
        &["outdir", "sine5.csv"],
    ),
    ("study --epochs 0 --out outdir", &["epochs", "0"]),
    ("study --trials 0 --out outdir", &["trials", "0"]),
    ("study --plant bad.toml --out outdir", &["bad.toml"]),
];

/// Every file under `dir` (relative path -> bytes), folders included as empty entries.
fn snapshot(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let name = p.strip_prefix(dir).unwrap().display().to_string();
            if p.is_dir() {
                out.insert(format!("{name}/"), Vec::new());
                stack.push(p);
            } else {
                out.insert(name, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

#[test]
fn every_bad_input_of_the_table_fails_clearly_and_touches_nothing() {
    assert!(CASES.len() >= 100, "{} cases", CASES.len());
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    write_record(dir, "d.csv", 400, 2);
    quick_model(dir, "d.csv", "m.json", &[]);
    let model = std::fs::read_to_string(dir.join("m.json")).unwrap();
    write(dir, "truncated.json", &model[..model.len() / 2]);
    write(dir, "empty.csv", "");
    write(dir, "bad.toml", "[gimbal\ninertia = 1\n");
    write(dir, "negative.toml", "[gimbal]\ninertia = -1.0\n");
    write(dir, "unknown-field.toml", "[gimbal]\nwobble = 1.0\n");
    write_rows(dir, "step.csv", "t,u,angle", 500, |i| {
        let t = i as f64 / 1000.0;
        format!(
            "{t},{},{}",
            if i < 50 { 0.0 } else { 1.0 },
            0.01 * (1.0 - (-t).exp())
        )
    });
    for name in ["out.csv", "out.json", "out.png", "out.txt", "out.gif"] {
        write(dir, name, "an earlier file, not to be touched\n");
    }
    std::fs::create_dir(dir.join("outdir")).unwrap();
    write(&dir.join("outdir"), "keep.txt", "an earlier result\n");
    let before = snapshot(dir);
    // Every case runs; the failures are reported together.
    let mut wrong = Vec::new();
    for (line, needles) in CASES {
        let args: Vec<&str> = line.split(' ').collect();
        let r = run(dir, &args);
        let message = r.stderr.find("error:").map(|at| &r.stderr[at..]);
        let missing: Vec<&&str> = needles
            .iter()
            .filter(|n| !message.is_some_and(|m| m.contains(**n)))
            .collect();
        let after = snapshot(dir);
        let changed: Vec<&String> = after
            .keys()
            .filter(|k| before.get(*k) != after.get(*k))
            .chain(before.keys().filter(|k| !after.contains_key(*k)))
            .collect();
        if r.ok() || r.code.is_none() || r.stderr.contains("panicked") || !missing.is_empty() {
            wrong.push(format!(
                "`{line}`: exit {:?}, missing {missing:?}\n{}",
                r.code, r.stderr
            ));
        }
        if !changed.is_empty() {
            wrong.push(format!("`{line}` changed {changed:?}"));
            for k in changed {
                let path = dir.join(k.trim_end_matches('/'));
                match before.get(k) {
                    Some(bytes) if !k.ends_with('/') => std::fs::write(&path, bytes).unwrap(),
                    Some(_) => {}
                    None if path.is_dir() => std::fs::remove_dir_all(&path).unwrap(),
                    None => std::fs::remove_file(&path).unwrap(),
                }
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "{} of {} cases:\n{}",
        wrong.len(),
        CASES.len(),
        wrong.join("\n")
    );
}
