//! Helpers shared by the end-to-end tests: run the binary, write small data files.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// What one run of the binary gave.
pub struct Run {
    pub code: Option<i32>,
    pub stdout: String,
    pub stderr: String,
}

impl Run {
    pub fn ok(&self) -> bool {
        self.code == Some(0)
    }
}

/// Runs `gimbal-sysid ARGS` in `dir`.
pub fn run(dir: &Path, args: &[&str]) -> Run {
    let out = Command::new(env!("CARGO_BIN_EXE_gimbal-sysid"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("the binary runs");
    Run {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// Runs and expects success; returns stdout.
pub fn ok(dir: &Path, args: &[&str]) -> String {
    let r = run(dir, args);
    assert!(
        r.ok(),
        "gimbal-sysid {args:?} failed ({:?})\nstdout:\n{}\nstderr:\n{}",
        r.code,
        r.stdout,
        r.stderr
    );
    assert!(!r.stderr.contains("panicked"), "{}", r.stderr);
    r.stdout
}

/// Runs and expects a clean failure: a non-zero exit, no panic, and an `error:` line that
/// contains every one of `needles`. Returns stderr.
pub fn fails(dir: &Path, args: &[&str], needles: &[&str]) -> String {
    let r = run(dir, args);
    assert!(
        !r.ok(),
        "gimbal-sysid {args:?} succeeded but should fail\nstdout:\n{}",
        r.stdout
    );
    assert!(r.code.is_some(), "killed by a signal: {}", r.stderr);
    assert!(
        !r.stderr.contains("panicked") && !r.stderr.contains("RUST_BACKTRACE"),
        "gimbal-sysid {args:?} panicked:\n{}",
        r.stderr
    );
    // The message proper: notes printed before it do not count.
    let Some(at) = r.stderr.find("error:") else {
        panic!("no error message for {args:?}:\n{}", r.stderr);
    };
    let message = &r.stderr[at..];
    for n in needles {
        assert!(
            message.contains(n),
            "gimbal-sysid {args:?}: the message does not say `{n}`:\n{}",
            r.stderr
        );
    }
    r.stderr
}

/// A small deterministic excitation: pseudo-random steps in [-1, 1], held 1-8 samples.
pub fn excitation(n: usize, seed: u64) -> Vec<f64> {
    let mut state = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut next = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut u = Vec::with_capacity(n);
    while u.len() < n {
        let level = 2.0 * next() - 1.0;
        let hold = 1 + (next() * 8.0) as usize;
        u.extend(std::iter::repeat_n(level, hold));
    }
    u.truncate(n);
    u
}

/// The response of the built-in small nonlinear test system to `u`.
pub fn respond(u: &[f64]) -> Vec<f64> {
    sysid_core::testsystem::simulate(u)
}

/// Writes `t,u,y` (header, 1 kHz) with `n` samples to `dir/name`; returns the path.
pub fn write_record(dir: &Path, name: &str, n: usize, seed: u64) -> PathBuf {
    let u = excitation(n, seed);
    let y = respond(&u);
    let mut text = String::from("t,u,y\n");
    for i in 0..n {
        text.push_str(&format!("{},{},{}\n", i as f64 / 1000.0, u[i], y[i]));
    }
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Writes the thesis layout: no header, column 1 input, column 2 output, space separated.
pub fn write_thesis(dir: &Path, name: &str, n: usize, seed: u64) -> PathBuf {
    let u = excitation(n, seed);
    let y = respond(&u);
    let text: String = u
        .iter()
        .zip(&y)
        .map(|(u, y)| format!("{u} {y}\n"))
        .collect();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Writes `text` to `dir/name`; returns the path.
pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Trains a small quick model on `data` (a file in `dir`) into `dir/model`.
pub fn quick_model(dir: &Path, data: &str, model: &str, extra: &[&str]) -> String {
    let mut args = vec![
        "train", "--data", data, "-o", model, "--hidden", "3", "--epochs", "5", "--quiet",
    ];
    args.extend_from_slice(extra);
    ok(dir, &args)
}

/// The files in `dir` whose names start with `.` and end with `.tmp`: left-over temporary
/// files of an atomic write.
pub fn temp_files(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.') && n.ends_with(".tmp"))
        .collect()
}

/// Writes `header` then `n` rows, row `i` from `row(i)` (its fields, comma-separated).
pub fn write_rows(dir: &Path, name: &str, header: &str, n: usize, row: impl Fn(usize) -> String) {
    let mut text = format!("{header}\n");
    for i in 0..n {
        text.push_str(&row(i));
        text.push('\n');
    }
    std::fs::write(dir.join(name), text).unwrap();
}

/// Starts the binary with `args` in `dir` (a server that writes the port it listens on to
/// `dir/port.txt`), its stderr piped; the child and the port once the file is there.
// The caller owns the child and kills and waits for it when done (on drop).
#[allow(clippy::zombie_processes)]
pub fn spawn_listening(dir: &Path, args: &[&str]) -> (Child, u16) {
    let port_file = dir.join("port.txt");
    let _ = std::fs::remove_file(&port_file);
    let mut child = Command::new(env!("CARGO_BIN_EXE_gimbal-sysid"))
        .args(args)
        .args(["--port-file", "port.txt"])
        .current_dir(dir)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    loop {
        if let Some(p) = std::fs::read_to_string(&port_file)
            .ok()
            .and_then(|t| t.trim().parse::<u16>().ok())
        {
            return (child, p);
        }
        if started.elapsed() > Duration::from_secs(20) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{args:?}: no port file after 20 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Writes a 2 s signal `u.csv` of `kind` at 0.2 V into `dir`.
pub fn short_signal(dir: &Path, kind: &str) {
    ok(
        dir,
        &[
            "signal",
            kind,
            "--amplitude",
            "0.2",
            "--duration",
            "2",
            "-o",
            "u.csv",
        ],
    );
}

/// The column `name` of a CSV file with a header, as text.
pub fn csv_column(path: &Path, name: &str) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let at = lines
        .next()
        .unwrap()
        .split(',')
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("{}: no column {name}", path.display()));
    lines
        .map(|l| l.split(',').nth(at).unwrap().to_string())
        .collect()
}

/// The twin on log-spaced random steps (holds 0.4 to 50 ms), optionally with a change.
pub fn twin_record(dir: &std::path::Path, name: &str, seconds: &str, seed: &str, change: &[&str]) {
    let input = format!("{name}_u.csv");
    ok(
        dir,
        &[
            "signal",
            "random-steps",
            "--hold-spacing",
            "log",
            "--min-hold",
            "0.0004",
            "--max-hold",
            "0.05",
            "--amplitude",
            "0.2",
            "--duration",
            seconds,
            "--seed",
            seed,
            "-o",
            &input,
        ],
    );
    let mut args = vec!["plant", "simulate", "--input", &input, "-o", name];
    args.extend_from_slice(change);
    ok(dir, &args);
}
