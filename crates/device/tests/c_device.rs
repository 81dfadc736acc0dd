//! The C reference device (`device/c/`) against the Rust side: its frame codec against the
//! Rust codec on random frames both ways, and the C device on a stub plant driven over
//! loopback TCP by the Rust host (`acquire`, playing from memory and streaming) and by a raw
//! client.
//!
//! The C sources are compiled here with the system C compiler (`$CC` or `cc`), with
//! `-std=c99 -Wall -Wextra -Werror -pedantic -O2`; without a C compiler the tests say so and
//! pass.

use rand::RngExt;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::OnceLock;
use std::time::Duration;
use sysid_device::acquire::{acquire, HostFaults, Request};
use sysid_device::error::code;
use sysid_device::frame::{Frame, MAX_PAYLOAD, VERSION};
use sysid_device::link::{self, Uri};
use sysid_device::message::{Message, PlayMode};
use sysid_device::DeviceError;

const FLAGS: [&str; 6] = [
    "-std=c99",
    "-Wall",
    "-Wextra",
    "-Werror",
    "-pedantic",
    "-O2",
];

/// The stub plant of `device/c/stub/stub_plant.h`.
const FS: f64 = 2500.0;
const A: f64 = 0.995;
const B: f64 = 0.02;
const DT: f64 = 1.0 / FS;

struct Built {
    codec_check: PathBuf,
    stub: PathBuf,
}

fn compiler() -> String {
    std::env::var("CC").unwrap_or_else(|_| "cc".into())
}

/// The two C programs, compiled once per test binary; `None` when there is no C compiler.
fn built() -> Option<&'static Built> {
    static BUILT: OnceLock<Option<Built>> = OnceLock::new();
    BUILT
        .get_or_init(|| {
            let cc = compiler();
            if Command::new(&cc).arg("--version").output().is_err() {
                return None;
            }
            let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../device/c");
            let out = Path::new(env!("CARGO_TARGET_TMPDIR"))
                .join(format!("device-c-{}", std::process::id()));
            std::fs::create_dir_all(&out).unwrap();
            let compile = |exe: &Path, files: &[&str]| {
                let o = Command::new(&cc)
                    .args(FLAGS)
                    .arg("-o")
                    .arg(exe)
                    .args(files.iter().map(|f| src.join(f)))
                    .arg("-lm")
                    .output()
                    .expect("run the C compiler");
                assert!(
                    o.status.success(),
                    "{cc} failed on {files:?}:\n{}",
                    String::from_utf8_lossy(&o.stderr)
                );
            };
            let built = Built {
                codec_check: out.join("codec_check"),
                stub: out.join("gs_stub"),
            };
            compile(&built.codec_check, &["codec_check.c", "gs_frame.c"]);
            compile(
                &built.stub,
                &["stub/stub_port.c", "gs_device.c", "gs_frame.c"],
            );
            Some(built)
        })
        .as_ref()
}

macro_rules! need_cc {
    () => {
        match built() {
            Some(b) => b,
            None => {
                eprintln!(
                    "SKIPPED: no C compiler (`{}`) found; the C reference device is not tested",
                    compiler()
                );
                return;
            }
        }
    };
}

fn hex(bytes: &[u8]) -> String {
    if bytes.is_empty() {
        return "-".into();
    }
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(s: &str) -> Vec<u8> {
    if s == "-" {
        return Vec::new();
    }
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

/// Answers of `codec_check` to `requests`, a line each.
fn codec_check(b: &Built, requests: Vec<String>) -> Vec<String> {
    let mut child = Command::new(&b.codec_check)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let n = requests.len();
    let writer = std::thread::spawn(move || {
        for r in requests {
            writeln!(stdin, "{r}").unwrap();
        }
    });
    let answers: Vec<String> = BufReader::new(child.stdout.take().unwrap())
        .lines()
        .map(|l| l.unwrap())
        .collect();
    writer.join().unwrap();
    assert!(child.wait().unwrap().success());
    assert_eq!(answers.len(), n);
    answers
}

#[test]
fn the_c_codec_agrees_with_the_rust_one_on_random_frames() {
    let b = need_cc!();
    let mut rng = sysid_core::rng::seeded(15);
    let frames: Vec<Frame> = (0..1000)
        .map(|i| {
            let len = match i {
                0 => 0,
                1 => MAX_PAYLOAD,
                _ if i % 100 == 0 => rng.random_range(0..=MAX_PAYLOAD),
                _ => rng.random_range(0..300),
            };
            Frame {
                kind: rng.random(),
                seq: rng.random(),
                payload: (0..len).map(|_| rng.random()).collect(),
            }
        })
        .collect();
    let mut requests = vec!["C 313233343536373839".to_string()];
    let mut flipped = Vec::new();
    for f in &frames {
        let bytes = f.encode(VERSION);
        let mut bad = bytes.clone();
        let bit = rng.random_range(0..bad.len() * 8);
        bad[bit / 8] ^= 1 << (bit % 8);
        requests.push(format!("D {}", hex(&bytes)));
        requests.push(format!(
            "E {VERSION} {} {} {}",
            f.kind,
            f.seq,
            hex(&f.payload)
        ));
        requests.push(format!("D {}", hex(&bad)));
        requests.push(format!("C {}", hex(&f.payload)));
        flipped.push(bad);
    }
    let answers = codec_check(b, requests);
    assert_eq!(answers[0], "cbf43926", "the CRC of \"123456789\"");
    for (i, f) in frames.iter().enumerate() {
        let a = &answers[1 + 4 * i..5 + 4 * i];
        // Rust encodes, C decodes.
        assert_eq!(
            a[0],
            format!("OK {VERSION} {} {} {}", f.kind, f.seq, hex(&f.payload)),
            "frame {i}: C decodes the Rust frame"
        );
        // C encodes: the same bytes, and Rust decodes them.
        let c_bytes = unhex(&a[1]);
        assert_eq!(
            c_bytes,
            f.encode(VERSION),
            "frame {i}: C encodes as Rust does"
        );
        assert_eq!(Frame::decode(&c_bytes, VERSION).unwrap(), *f, "frame {i}");
        // One flipped bit: both refuse it.
        assert!(
            a[2].starts_with("ERR "),
            "frame {i}: C took a flipped bit: {}",
            a[2]
        );
        assert!(Frame::decode(&flipped[i], VERSION).is_err(), "frame {i}");
        assert_eq!(
            a[3],
            format!("{:08x}", crc32fast::hash(&f.payload)),
            "frame {i}: CRC"
        );
    }
}

/// The C device on the stub plant, listening on a free loopback port.
struct Stub {
    child: Child,
    stdout: BufReader<ChildStdout>,
    uri: Uri,
}

impl Stub {
    fn start(b: &Built, args: &[&str]) -> Stub {
        let mut child = Command::new(&b.stub)
            .args(args)
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let mut stdout = BufReader::new(child.stdout.take().unwrap());
        let mut line = String::new();
        stdout.read_line(&mut line).unwrap();
        let port: u16 = line
            .trim()
            .strip_prefix("port ")
            .unwrap_or_else(|| panic!("the stub said {line:?}"))
            .parse()
            .unwrap();
        Stub {
            child,
            stdout,
            uri: Uri::Tcp(format!("127.0.0.1:{port}")),
        }
    }

    fn connect(&self) -> Box<dyn link::Transport> {
        link::connect(&self.uri, Duration::from_secs(5)).unwrap()
    }

    /// The stub's last line ("end CODE samples N abort CODE ramp TICKS late N underruns N
    /// streamed 0|1") as numbers.
    fn finish(mut self) -> Vec<i64> {
        let mut line = String::new();
        self.stdout.read_line(&mut line).unwrap();
        assert!(self.child.wait().unwrap().success());
        line.split_whitespace()
            .skip(1)
            .step_by(2)
            .map(|v| v.parse().unwrap())
            .collect()
    }
}

/// The stub plant in Rust: the DAC is held over each period.
#[derive(Default)]
struct Plant {
    dac: f64,
    y: f64,
    angle: f64,
}

impl Plant {
    fn tick(&mut self) {
        self.y = A * self.y + B * self.dac;
        self.angle += self.y * DT;
    }
    /// One played sample: the tick, the DAC, the sensors.
    fn play(&mut self, u: f64) -> (f64, f64) {
        self.tick();
        self.dac = u;
        (self.y, self.angle)
    }
}

fn chirp(n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| {
            let t = k as f64 / FS;
            0.3 * (2.0 * std::f64::consts::PI * (1.0 + 5.0 * t) * t).sin()
        })
        .collect()
}

#[test]
fn the_c_device_plays_a_record_that_is_the_stub_plant_bit_for_bit() {
    let b = need_cc!();
    let u = chirp(3000);
    let stub = Stub::start(b, &[]);
    let request = Request {
        input: &u,
        repeat: 2,
        // Fast ticks: the watchdog counts ticks, so the host's pings every 100 ms would
        // not keep up with the default 500 ms (1250 ticks).
        watchdog_ms: 3_600_000,
        ..Request::default()
    };
    let (caps, runs) = acquire(stub.connect(), &request, &mut |_| Ok(()), &mut |_, _| true)
        .unwrap_or_else(|f| panic!("{f}"));
    assert_eq!(caps.sample_rate, FS);
    assert_eq!(caps.outputs[0].name, "y");
    assert_eq!(caps.extras[0].name, "angle");
    // The plant is never reset: the second run starts where the first and its one-tick
    // ramp from the chirp's last value to 0 V left it.
    let step = caps.slew_max / caps.sample_rate;
    assert!(u[2999].abs() <= step);
    let mut plant = Plant::default();
    for run in &runs {
        let (y, angle): (Vec<f64>, Vec<f64>) = u.iter().map(|&v| plant.play(v)).unzip();
        plant.tick();
        plant.dac = 0.0;
        assert_eq!(run.channels.len(), 2);
        assert!(run.channels[0] == y, "y differs from the stub plant");
        assert!(
            run.channels[1] == angle,
            "the angle differs from the stub plant"
        );
        let d = run.done.unwrap();
        assert_eq!((d.samples, d.aborted, d.overruns), (3000, None, 0));
    }
    assert_eq!(runs.len(), 2);
    // end 0 (the host hung up), 3000 samples, no abort, a ramp of one tick.
    assert_eq!(&stub.finish()[..4], &[0, 3000, 0, 1]);
}

#[test]
fn a_realtime_run_is_kept_alive_by_the_hosts_pings() {
    let b = need_cc!();
    // 1 s at 2500 Hz, twice the default 500 ms watchdog, then ending at 0 V.
    let mut u = chirp(2500);
    u.push(0.0);
    let stub = Stub::start(b, &["--realtime"]);
    let request = Request {
        input: &u,
        repeat: 1,
        watchdog_ms: 0,
        ..Request::default()
    };
    let (_, runs) = acquire(stub.connect(), &request, &mut |_| Ok(()), &mut |_, _| true)
        .unwrap_or_else(|f| panic!("{f}"));
    let mut plant = Plant::default();
    let y: Vec<f64> = u.iter().map(|&v| plant.play(v).0).collect();
    assert!(runs[0].channels[0] == y);
    assert!(runs[0].seconds >= 0.9, "{} s", runs[0].seconds);
    assert_eq!(runs[0].done.unwrap().aborted, None);
    assert_eq!(&stub.finish()[..4], &[0, 2501, 0, 0]);
}

#[test]
fn an_input_beyond_the_limits_is_refused_with_error_limit_naming_the_sample() {
    let b = need_cc!();
    // The host refuses it itself, before anything is sent to play.
    let stub = Stub::start(b, &[]);
    let request = Request {
        input: &[0.0, 1.0, 12.0],
        repeat: 1,
        watchdog_ms: 0,
        ..Request::default()
    };
    let f = acquire(stub.connect(), &request, &mut |_| Ok(()), &mut |_, _| true).unwrap_err();
    assert!(matches!(f.error, DeviceError::Limit(_)), "{f}");
    assert_eq!(stub.finish()[..2], [0, 0]);

    // The device refuses what a host uploads anyway: |u| and slew, naming the sample.
    for (args, values, sample) in [
        (vec![], vec![0.0, 1.0, 12.0], "sample 2:"),
        (vec!["--slew-max", "2500"], vec![0.5, 1.7, 2.0], "sample 1:"),
        (vec!["--slew-max", "2500"], vec![1.5], "sample 0:"),
    ] {
        let stub = Stub::start(b, &args);
        let (mut tx, rx) = link::split(stub.connect()).unwrap();
        tx.send(&Message::Hello {
            version: VERSION,
            host: "raw".into(),
        })
        .unwrap();
        assert!(matches!(
            rx.expect(Duration::from_secs(5), "CAPS").unwrap(),
            Message::Caps(_)
        ));
        tx.send(&Message::Upload { first: 0, values }).unwrap();
        match rx.expect(Duration::from_secs(5), "ERROR").unwrap() {
            Message::Error { code: c, text } => {
                assert_eq!(c, code::LIMIT, "{text}");
                assert!(text.starts_with(sample), "{text}");
            }
            other => panic!("{other:?}"),
        }
        drop(tx);
        assert_eq!(stub.finish()[0], code::LIMIT as i64);
    }
}

/// HELLO, the input uploaded in one frame, START: the raw link.
fn raw_start(stub: &Stub, u: &[f64], watchdog_ms: u32) -> (link::Sender, link::Incoming) {
    let (mut tx, rx) = link::split(stub.connect()).unwrap();
    let wait = Duration::from_secs(5);
    tx.send(&Message::Hello {
        version: VERSION,
        host: "raw".into(),
    })
    .unwrap();
    rx.expect(wait, "CAPS").unwrap();
    tx.send(&Message::Upload {
        first: 0,
        values: u.to_vec(),
    })
    .unwrap();
    match rx.expect(wait, "ACK").unwrap() {
        // ACK names the UPLOAD's sequence number (the host's second frame: 1).
        Message::Ack { seq, stored } => assert_eq!((seq, stored), (1, u.len() as u32)),
        other => panic!("{other:?}"),
    }
    tx.send(&Message::Start {
        mode: PlayMode::Play,
        samples: u.len() as u32,
        watchdog_ms,
    })
    .unwrap();
    (tx, rx)
}

/// Messages until DONE: the samples received and the DONE.
fn until_done(rx: &link::Incoming) -> (usize, sysid_device::message::Done) {
    let mut got = 0;
    loop {
        match rx.expect(Duration::from_secs(10), "DONE").unwrap() {
            Message::Data { values, .. } => got += values.len() / 2,
            Message::Done(d) => return (got, d),
            Message::Pong(_) => {}
            other => panic!("{other:?}"),
        }
    }
}

#[test]
fn a_silent_link_trips_the_watchdog_after_its_ticks_and_the_dac_ramps_down() {
    let b = need_cc!();
    let dir = tempdir("watchdog");
    let log = dir.join("dac.txt");
    // 0.1 V a sample: the ramp from 0.5 V takes 5 ticks.
    let stub = Stub::start(
        b,
        &["--slew-max", "250", "--dac-log", log.to_str().unwrap()],
    );
    let u: Vec<f64> = (0..5000).map(|k| (0.1 * (k + 1) as f64).min(0.5)).collect();
    let (tx, rx) = raw_start(&stub, &u, 40);
    // 40 ms at 2500 Hz is 100 ticks; nothing comes from the host, so the 101st ends it.
    let (got, d) = until_done(&rx);
    assert_eq!(
        (got, d.samples, d.aborted),
        (101, 101, Some(code::WATCHDOG))
    );
    drop(tx);
    assert_eq!(&stub.finish()[..4], &[0, 101, code::WATCHDOG as i64, 5]);
    let dac: Vec<f64> = std::fs::read_to_string(&log)
        .unwrap()
        .lines()
        .map(|l| l.parse().unwrap())
        .collect();
    // The rest at 0 V, 101 samples played, 5 ramp ticks.
    assert_eq!(dac.len(), 1 + 101 + 5);
    let ramp = &dac[101..];
    assert_eq!(ramp[0], 0.5);
    assert_eq!(*ramp.last().unwrap(), 0.0);
    for w in ramp.windows(2) {
        assert!(w[1] < w[0] && w[0] - w[1] <= 0.1 + 1e-12, "{w:?}");
    }
}

#[test]
fn the_angle_limit_and_a_host_abort_end_the_run_with_a_ramp() {
    let b = need_cc!();
    // A constant 0.3 V settles the rate at 1.2 rad/s: the angle passes 0.01 rad early.
    let stub = Stub::start(b, &["--angle-limit", "0.01"]);
    let u = vec![0.3; 20_000];
    let request = Request {
        input: &u,
        repeat: 1,
        watchdog_ms: 3_600_000,
        ..Request::default()
    };
    let f = acquire(stub.connect(), &request, &mut |_| Ok(()), &mut |_, _| true).unwrap_err();
    assert!(
        matches!(f.error, DeviceError::Device { code: c, .. } if c == code::ANGLE),
        "{f}"
    );
    let run = &f.runs[0];
    let d = run.done.unwrap();
    assert_eq!(run.channels[1].len(), d.samples as usize);
    let angle = &run.channels[1];
    assert!(angle[angle.len() - 1] > 0.01 && angle[angle.len() - 2] <= 0.01);
    assert_eq!(stub.finish()[2], code::ANGLE as i64);

    // ABORT while playing in real time.
    let stub = Stub::start(b, &["--realtime"]);
    let (mut tx, rx) = raw_start(&stub, &vec![0.2; 5000], 0);
    let first = loop {
        if let Message::Data { values, .. } = rx.expect(Duration::from_secs(5), "DATA").unwrap() {
            break values.len() / 2;
        }
    };
    tx.send(&Message::Abort {
        code: code::HOST_ABORT,
        text: "test".into(),
    })
    .unwrap();
    let (got, d) = until_done(&rx);
    assert_eq!(d.aborted, Some(code::HOST_ABORT));
    assert_eq!(
        first + got,
        d.samples as usize,
        "every sample played arrives"
    );
    assert!(d.samples < 5000, "{}", d.samples);
    drop(tx);
    assert_eq!(&stub.finish()[2..4], &[code::HOST_ABORT as i64, 1]);
}

fn tempdir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("device-c-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn the_c_device_streams_a_record_longer_than_its_memory_bit_for_bit() {
    let b = need_cc!();
    // 20 000 samples; the stub stores 4000 and streams through a ring of 1000.
    let u = chirp(20_000);
    let stub = Stub::start(b, &["--max-samples", "4000", "--stream-buffer", "1000"]);
    let request = Request {
        input: &u,
        repeat: 2,
        watchdog_ms: 3_600_000,
        ..Request::default()
    };
    let (caps, runs) = acquire(stub.connect(), &request, &mut |_| Ok(()), &mut |_, _| true)
        .unwrap_or_else(|f| panic!("{f}"));
    assert_eq!((caps.max_samples, caps.stream_buffer), (4000, 1000));
    assert_eq!(runs.len(), 2);
    let mut plant = Plant::default();
    for run in &runs {
        assert_eq!(run.mode, PlayMode::Stream);
        let (y, angle): (Vec<f64>, Vec<f64>) = u.iter().map(|&v| plant.play(v)).unzip();
        // The one-tick ramp from the chirp's last value to 0 V between runs.
        plant.tick();
        plant.dac = 0.0;
        assert!(run.channels[0] == y, "y differs from the stub plant");
        assert!(run.channels[1] == angle, "the angle differs");
        let d = run.done.unwrap();
        assert_eq!((d.samples, d.underruns, d.aborted), (20_000, 0, None));
    }
    let end = stub.finish();
    // end 0, 20 000 samples, no abort, a one-tick ramp, no underrun, streamed.
    assert_eq!((&end[..4], end[5], end[6]), (&[0, 20_000, 0, 1][..], 0, 1));
}

#[test]
fn a_c_device_that_the_host_stops_feeding_underruns_and_ramps_down() {
    let b = need_cc!();
    for realtime in [true, false] {
        let dir = tempdir(if realtime {
            "underrun-rt"
        } else {
            "underrun-fast"
        });
        let log = dir.join("dac.txt");
        // 0.1 V a tick up to 0.5 V: the ramp from 0.5 V takes 5 ticks. On the realtime
        // clock the 2000 samples fed fit the ring before START, so that a loaded machine
        // cannot make the underrun come earlier; fast ticks top up.
        let mut args = vec![
            "--stream-buffer",
            if realtime { "2000" } else { "1000" },
            "--slew-max",
            "250",
            "--dac-log",
            log.to_str().unwrap(),
        ];
        if realtime {
            args.push("--realtime");
        }
        let stub = Stub::start(b, &args);
        let u: Vec<f64> = (0..5000).map(|k| (0.1 * (k + 1) as f64).min(0.5)).collect();
        let request = Request {
            input: &u,
            repeat: 1,
            mode: Some(PlayMode::Stream),
            watchdog_ms: if realtime { 0 } else { 3_600_000 },
            faults: HostFaults {
                feed_stall: Some((2000, Duration::from_secs(3600))),
            },
        };
        let f = acquire(stub.connect(), &request, &mut |_| Ok(()), &mut |_, _| true).unwrap_err();
        let text = f.error.to_string();
        assert!(
            matches!(f.error, DeviceError::Device { code: c, .. } if c == code::UNDERRUN)
                && text.contains("ran empty at sample 2000 of 5000"),
            "{text}"
        );
        let run = &f.runs[0];
        assert_eq!(run.channels[0].len(), 2000);
        let mut plant = Plant::default();
        let y: Vec<f64> = u[..2000].iter().map(|&v| plant.play(v).0).collect();
        assert!(run.channels[0] == y, "the samples before the underrun");
        let d = run.done.unwrap();
        assert_eq!(
            (d.samples, d.underruns, d.aborted),
            (2000, 1, Some(code::UNDERRUN))
        );
        let end = stub.finish();
        assert_eq!(
            (&end[..4], end[5], end[6]),
            (&[0, 2000, code::UNDERRUN as i64, 5][..], 1, 1)
        );
        let dac: Vec<f64> = std::fs::read_to_string(&log)
            .unwrap()
            .lines()
            .map(|l| l.parse().unwrap())
            .collect();
        // The rest at 0 V, 2000 samples played, 5 ramp ticks down to 0 V.
        assert_eq!(dac.len(), 1 + 2000 + 5);
        assert_eq!(dac[2000], 0.5);
        assert_eq!(*dac.last().unwrap(), 0.0);
        for w in dac[2000..].windows(2) {
            assert!(w[1] < w[0] && w[0] - w[1] <= 0.1 + 1e-12, "{w:?}");
        }
    }
}

#[test]
fn the_c_device_refuses_stream_chunks_that_break_its_rules() {
    let b = need_cc!();
    let chunk = |first: u32, values: Vec<f64>| Message::Stream { first, values };
    let cases: Vec<(&str, Vec<Message>, u16, &str)> = vec![
        (
            "0",
            vec![chunk(0, vec![0.1])],
            code::BAD_STATE,
            "does not stream",
        ),
        (
            "100",
            vec![chunk(0, vec![0.0; 101])],
            code::TOO_LONG,
            "more than the 100",
        ),
        (
            "100",
            vec![chunk(0, vec![0.0; 10]), chunk(11, vec![0.0])],
            code::BAD_STATE,
            "sample 11 where 10",
        ),
        // 1 V a tick: the breach is across the boundary of two chunks.
        (
            "100",
            vec![chunk(0, vec![0.0, 0.9]), chunk(2, vec![2.0])],
            code::LIMIT,
            "sample 2: a step",
        ),
        (
            "100",
            vec![Message::Start {
                mode: PlayMode::Stream,
                samples: 10,
                watchdog_ms: 0,
            }],
            code::BAD_STATE,
            "send the first chunks with STREAM",
        ),
        (
            "100",
            vec![
                chunk(0, vec![0.0; 10]),
                Message::Upload {
                    first: 0,
                    values: vec![0.0],
                },
            ],
            code::BAD_STATE,
            "UPLOAD after STREAM",
        ),
    ];
    for (buffer, messages, want, says) in cases {
        let stub = Stub::start(b, &["--stream-buffer", buffer, "--slew-max", "2500"]);
        let (mut tx, rx) = link::split(stub.connect()).unwrap();
        tx.send(&Message::Hello {
            version: VERSION,
            host: "raw".into(),
        })
        .unwrap();
        assert!(matches!(
            rx.expect(Duration::from_secs(5), "CAPS").unwrap(),
            Message::Caps(c) if c.stream_buffer.to_string() == buffer
        ));
        for m in &messages {
            tx.send(m).unwrap();
        }
        let (c, text) = loop {
            match rx.expect(Duration::from_secs(5), "ERROR").unwrap() {
                Message::Error { code, text } => break (code, text),
                Message::Ack { .. } => {}
                other => panic!("{other:?}"),
            }
        };
        assert_eq!(c, want, "{text}");
        assert!(text.contains(says), "{text}");
        drop(tx);
        assert_eq!(stub.finish()[0], want as i64);
    }
}
