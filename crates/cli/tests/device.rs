//! The lab workflow over the device link, on loopback: a virtual gimbal in its own process,
//! `acquire` recording from it, `train` and `eval` on the record; and what a fault or a
//! guard leaves behind.

mod common;

use common::*;
use std::path::Path;
use std::process::Child;
use std::time::{Duration, Instant};

/// A `virtual-gimbal --once` serving in `dir`; killed when dropped.
struct Device {
    child: Child,
    uri: String,
}

impl Device {
    fn start(dir: &Path, extra: &[&str]) -> Device {
        let mut args = vec!["virtual-gimbal", "--once", "--pace", "fast"];
        args.extend_from_slice(extra);
        let (child, port) = spawn_listening(dir, &args);
        Device {
            child,
            uri: format!("tcp://127.0.0.1:{port}"),
        }
    }

    /// Waits for the device to end its session; its log.
    fn log(mut self) -> String {
        let started = Instant::now();
        while self.child.try_wait().unwrap().is_none() {
            assert!(
                started.elapsed() < Duration::from_secs(20),
                "the device did not end"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        let mut text = String::new();
        use std::io::Read;
        self.child
            .stderr
            .take()
            .unwrap()
            .read_to_string(&mut text)
            .unwrap();
        text
    }
}

impl Drop for Device {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The lab workflow from its start: `signal design` -> `virtual-gimbal` -> `acquire` ->
/// `train` -> `eval`.
#[test]
fn design_then_acquire_from_the_virtual_gimbal_then_train_and_eval() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let designed = ok(
        dir,
        &[
            "signal",
            "design",
            "--plant",
            "twin",
            "--max-angle",
            "50%",
            "--band",
            "0.5:50",
            "--duration",
            "2",
            "--u-max",
            "10",
            "--json",
            "-o",
            "u.csv",
        ],
    );
    let designed: serde_json::Value = serde_json::from_str(&designed).unwrap();
    let predicted = designed["design"]["peak_angle"].as_f64().unwrap();
    assert_eq!(designed["design"]["bound"], "angle");
    assert!(predicted <= 0.05 && predicted > 0.0499, "{designed}");
    let device = Device::start(dir, &[]);
    let said = ok(
        dir,
        &[
            "acquire",
            "--device",
            &device.uri,
            "--input",
            "u.csv",
            "-o",
            "run.csv",
            "--guard-plant",
            "twin",
        ],
    );
    assert!(said.contains("5000 samples at 2500 Hz"), "{said}");
    // The gimbal kept to the envelope the design predicted, to the last digit.
    let recorded = csv_column(&dir.join("run.csv"), "angle")
        .iter()
        .map(|a| a.parse::<f64>().unwrap().abs())
        .fold(0.0f64, f64::max);
    assert_eq!(recorded, predicted);
    assert!(device.log().contains("run: 5000 samples, complete"));
    // The record is the simulation of the same input with the same seed, to the bit.
    ok(
        dir,
        &[
            "plant", "simulate", "--input", "u.csv", "--seed", "1", "-o", "sim.csv",
        ],
    );
    for c in ["u", "y", "angle"] {
        assert_eq!(
            csv_column(&dir.join("run.csv"), c),
            csv_column(&dir.join("sim.csv"), c),
            "{c}"
        );
    }
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("run.manifest.json")).unwrap())
            .unwrap();
    assert_eq!(manifest["runs"][0]["done"]["samples"], 5000);
    assert_eq!(manifest["caps"]["sample_rate"], 2500.0);
    assert_eq!(manifest["input"]["sha256"].as_str().unwrap().len(), 64);
    quick_model(dir, "run.csv", "m.json", &[]);
    let scored = ok(dir, &["eval", "--model", "m.json", "--data", "run.csv"]);
    assert!(scored.contains("scored samples"), "{scored}");
}

#[test]
fn a_dropped_link_leaves_only_a_record_named_partial_and_the_device_ramps_down() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    short_signal(dir, "chirp");
    let device = Device::start(dir, &["--drop-after", "1000"]);
    let err = fails(
        dir,
        &[
            "acquire",
            "--device",
            &device.uri,
            "--input",
            "u.csv",
            "-o",
            "run.csv",
        ],
        &["link", "partial", "run.partial.run1.csv"],
    );
    assert!(
        !dir.join("run.csv").exists() && !dir.join("run.manifest.json").exists(),
        "{err}"
    );
    let rows = csv_column(&dir.join("run.partial.run1.csv"), "y").len();
    assert!(rows > 0 && rows <= 1000, "{rows}");
    let manifest = std::fs::read_to_string(dir.join("run.partial.manifest.json")).unwrap();
    assert!(manifest.contains("\"error\""), "{manifest}");
    assert!(device.log().contains("VIN ramped from"));
}

#[test]
fn the_guard_refuses_an_input_that_would_hit_the_stops_before_anything_plays() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    ok(
        dir,
        &[
            "signal",
            "step",
            "--initial",
            "0",
            "--amplitude",
            "2",
            "--duration",
            "2",
            "-o",
            "u.csv",
        ],
    );
    let device = Device::start(dir, &[]);
    fails(
        dir,
        &[
            "acquire",
            "--device",
            &device.uri,
            "--input",
            "u.csv",
            "-o",
            "run.csv",
            "--guard-plant",
            "twin",
        ],
        &[
            "the guard plant predicts",
            "of the stop angle",
            "over the 80 % allowed",
            "nothing was recorded",
        ],
    );
    assert!(!dir.join("run.csv").exists());
    let log = device.log();
    assert!(
        !log.contains("run:") && !log.contains("run aborted"),
        "{log}"
    );
}

fn manifest(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn acquire_streams_a_record_longer_than_the_devices_memory() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    short_signal(dir, "random-steps");
    // 5000 samples; the device stores 2000 and streams through 1024.
    let device = Device::start(dir, &["--max-samples", "2000", "--stream-buffer", "1024"]);
    let said = ok(
        dir,
        &[
            "acquire",
            "--device",
            &device.uri,
            "--input",
            "u.csv",
            "-o",
            "run.csv",
        ],
    );
    assert!(
        said.contains("5000 samples at 2500 Hz")
            && said.contains("stream;")
            && said.contains("0 underruns"),
        "{said}"
    );
    let log = device.log();
    assert!(
        log.contains("run: 5000 samples, complete (stream, 0 underruns)"),
        "{log}"
    );
    ok(
        dir,
        &[
            "plant", "simulate", "--input", "u.csv", "--seed", "1", "-o", "sim.csv",
        ],
    );
    for c in ["u", "y", "angle"] {
        assert_eq!(
            csv_column(&dir.join("run.csv"), c),
            csv_column(&dir.join("sim.csv"), c),
            "{c}"
        );
    }
    let m = manifest(&dir.join("run.manifest.json"));
    assert_eq!(m["mode"], "stream");
    assert_eq!(m["runs"][0]["mode"], "stream");
    assert_eq!(m["runs"][0]["done"]["samples"], 5000);
    assert_eq!(m["runs"][0]["done"]["underruns"], 0);
    assert_eq!(m["caps"]["stream_buffer"], 1024);
    assert_eq!(m["caps"]["max_samples"], 2000);

    // Asked to play from memory, the same input is refused before anything plays.
    let device = Device::start(dir, &["--max-samples", "2000", "--stream-buffer", "1024"]);
    fails(
        dir,
        &[
            "acquire",
            "--device",
            &device.uri,
            "--input",
            "u.csv",
            "-o",
            "run2.csv",
            "--mode",
            "play",
        ],
        &[
            "5000 samples",
            "1 to 2000",
            "ask for stream mode",
            "nothing was recorded",
        ],
    );
    assert!(!dir.join("run2.csv").exists());
    drop(device);
}

#[test]
fn an_underrun_leaves_only_a_record_named_partial_and_the_device_ramps_down() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    short_signal(dir, "chirp");
    let device = Device::start(dir, &["--stream-buffer", "1000", "--watchdog-ms", "300"]);
    // The host stops feeding for good once 2000 samples are out.
    fails(
        dir,
        &[
            "acquire",
            "--device",
            &device.uri,
            "--input",
            "u.csv",
            "-o",
            "run.csv",
            "--mode",
            "stream",
            "--fault-feed-stall",
            "2000:3600000",
        ],
        &[
            "UNDERRUN",
            "ran empty at sample 2000 of 5000",
            "ramped to 0 V",
            "run.partial.run1.csv",
        ],
    );
    assert!(
        !dir.join("run.csv").exists() && !dir.join("run.manifest.json").exists(),
        "only partial files"
    );
    assert_eq!(
        csv_column(&dir.join("run.partial.run1.csv"), "y").len(),
        2000
    );
    let m = manifest(&dir.join("run.partial.manifest.json"));
    assert_eq!(m["mode"], "stream");
    let done = &m["runs"][0]["done"];
    assert_eq!(done["underruns"], 1);
    assert_eq!(done["aborted"], "UNDERRUN");
    assert_eq!(done["samples"], 2000);
    assert!(m["error"].as_str().unwrap().contains("UNDERRUN"), "{m}");
    let log = device.log();
    assert!(
        log.contains("run aborted (UNDERRUN) after 2000 samples (stream, 1 underruns)")
            && log.contains("VIN ramped from"),
        "{log}"
    );
}

#[test]
fn bad_streaming_flags_are_refused_in_words() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    ok(
        dir,
        &[
            "signal",
            "chirp",
            "--amplitude",
            "0.2",
            "--duration",
            "1",
            "-o",
            "u.csv",
        ],
    );
    fails(
        dir,
        &["virtual-gimbal", "--once", "--max-samples", "0"],
        &["--max-samples 0", "at least 1 sample"],
    );
    fails(
        dir,
        &[
            "acquire",
            "--device",
            "tcp://127.0.0.1:1",
            "--input",
            "u.csv",
            "-o",
            "run.csv",
            "--fault-feed-stall",
            "soon",
        ],
        &["--fault-feed-stall soon", "SAMPLE:MS"],
    );
    // A device without a stream buffer cannot be asked to stream.
    let device = Device::start(dir, &["--stream-buffer", "0"]);
    fails(
        dir,
        &[
            "acquire",
            "--device",
            &device.uri,
            "--input",
            "u.csv",
            "-o",
            "run.csv",
            "--mode",
            "stream",
        ],
        &["does not stream", "nothing was recorded"],
    );
    drop(device);
}
