//! Figures of the device link: real-time pacing jitter at 2500 Hz, the virtual gimbal's
//! fast-mode throughput over loopback TCP (played from memory and streamed through small
//! buffers), realtime streaming at 2500 Hz (underruns and late ticks), and CRC and codec
//! throughput.
//!
//! `cargo bench -p sysid-device --bench device [-- SECONDS] [stream]` (default 60 s of
//! pacing; `stream`: only the streaming figures, with SECONDS (default 20) of realtime
//! streaming for each buffer size).

use std::net::TcpListener;
use std::time::{Duration, Instant};
use sysid_core::gimbal::TwinParams;
use sysid_device::acquire::{acquire, Request};
use sysid_device::frame::{Frame, VERSION};
use sysid_device::link;
use sysid_device::message::PlayMode;
use sysid_device::message::{samples_per_frame, Message};
use sysid_device::virtual_gimbal::{wait_until, Faults, Limits, Pace, VirtualGimbal};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let seconds: Option<f64> = args.iter().find_map(|a| a.parse().ok());
    let only_stream = args.iter().any(|a| a == "stream");
    if !only_stream {
        jitter(seconds.unwrap_or(60.0));
        fast_mode();
    }
    for buffer in [64, 256, 1024, 8192] {
        stream_fast(buffer);
    }
    let realtime_s = seconds.filter(|_| only_stream).unwrap_or(20.0);
    // The same seconds played from memory, for the late ticks the machine gives anyway.
    realtime(PlayMode::Play, 8192, realtime_s);
    for buffer in [64, 256, 1024, 8192] {
        realtime(PlayMode::Stream, buffer, realtime_s);
    }
    if !only_stream {
        codec();
    }
}

/// A virtual gimbal that stores `max_samples` and streams through `buffer`, serving one
/// session on a free loopback port.
fn streaming_gimbal(
    pace: Pace,
    max_samples: u32,
    buffer: u32,
) -> (
    link::Uri,
    std::thread::JoinHandle<sysid_device::Result<Vec<sysid_device::virtual_gimbal::RunLog>>>,
) {
    let params = TwinParams::default();
    let mut limits = Limits::for_twin(&params);
    limits.max_samples = max_samples;
    limits.stream_buffer = buffer;
    let gimbal = VirtualGimbal {
        limits,
        params,
        seed: 1,
        pace,
        faults: Faults::default(),
    };
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let uri = link::Uri::Tcp(listener.local_addr().unwrap().to_string());
    let device = std::thread::spawn(move || gimbal.serve(link::accept(&listener).unwrap()));
    (uri, device)
}

/// Samples a second streamed in fast pace through a buffer of `buffer` samples.
fn stream_fast(buffer: u32) {
    let (uri, device) = streaming_gimbal(Pace::Fast, 1000, buffer);
    let n = 250_000;
    let u: Vec<f64> = (0..n).map(|k| 0.2 * ((k / 500) % 2) as f64).collect();
    let t = link::connect(&uri, Duration::from_secs(5)).unwrap();
    let started = Instant::now();
    let (_, runs) = acquire(
        t,
        &Request {
            input: &u,
            repeat: 1,
            mode: Some(PlayMode::Stream),
            ..Request::default()
        },
        &mut |_| Ok(()),
        &mut |_, _| true,
    )
    .unwrap_or_else(|f| panic!("{f}"));
    let s = started.elapsed().as_secs_f64();
    device.join().unwrap().unwrap();
    let d = runs[0].done.unwrap();
    assert_eq!(runs[0].channels[0].len(), n);
    println!(
        "stream, fast pace, buffer {buffer}: {n} samples (100 s at 2500 Hz) in {s:.3} s: {:.0} times real time, {} underruns",
        n as f64 / 2500.0 / s,
        d.underruns
    );
}

/// `seconds` of 2500 Hz on the device's clock, streamed through `buffer` samples or played
/// from memory: the underruns (an underrun aborts the run, so 0 or 1) and late ticks.
fn realtime(mode: PlayMode, buffer: u32, seconds: f64) {
    let (uri, device) = streaming_gimbal(Pace::Realtime, 1 << 24, buffer);
    let n = (seconds * 2500.0) as usize;
    let u: Vec<f64> = (0..n).map(|k| 0.2 * ((k / 500) % 2) as f64).collect();
    let t = link::connect(&uri, Duration::from_secs(5)).unwrap();
    let started = Instant::now();
    let result = acquire(
        t,
        &Request {
            input: &u,
            repeat: 1,
            mode: Some(mode),
            ..Request::default()
        },
        &mut |_| Ok(()),
        &mut |_, _| true,
    );
    let s = started.elapsed().as_secs_f64();
    let (done, error) = match result {
        Ok((_, runs)) => (runs[0].done, None),
        Err(f) => (
            f.runs.last().and_then(|r| r.done),
            Some(f.error.to_string()),
        ),
    };
    let _ = device.join();
    let d = done.expect("a DONE");
    let what = match mode {
        PlayMode::Play => "play from memory".to_string(),
        PlayMode::Stream => format!("stream, buffer {buffer} ({:.0} ms)", buffer as f64 / 2.5),
    };
    println!(
        "realtime, {what}: {} of {n} samples ({seconds} s) in {s:.2} s: {} underruns, {} late ticks{}",
        d.samples,
        d.underruns,
        d.late_ticks,
        error.map_or(String::new(), |e| format!(" ({e})"))
    );
}

/// How late each tick of a 2500 Hz clock wakes, over `seconds`.
fn jitter(seconds: f64) {
    let period = Duration::from_secs_f64(1.0 / 2500.0);
    let ticks = (seconds * 2500.0) as u32;
    let mut late: Vec<f64> = Vec::with_capacity(ticks as usize);
    let start = Instant::now();
    for n in 1..=ticks {
        late.push(wait_until(start + period * n).as_secs_f64() * 1e6);
    }
    late.sort_by(f64::total_cmp);
    let at = |q: f64| late[((late.len() - 1) as f64 * q) as usize];
    println!(
        "pacing at 2500 Hz over {seconds} s ({ticks} ticks): lateness p50 {:.1} us, p99 {:.1} us, max {:.1} us",
        at(0.5),
        at(0.99),
        at(1.0)
    );
}

/// Samples a second the virtual gimbal records in fast mode, through acquire over loopback.
fn fast_mode() {
    let params = TwinParams::default();
    let gimbal = VirtualGimbal {
        limits: Limits::for_twin(&params),
        params,
        seed: 1,
        pace: Pace::Fast,
        faults: Faults::default(),
    };
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let uri = link::Uri::Tcp(listener.local_addr().unwrap().to_string());
    let device = std::thread::spawn(move || gimbal.serve(link::accept(&listener).unwrap()));
    let n = 250_000;
    let u: Vec<f64> = (0..n).map(|k| 0.2 * ((k / 500) % 2) as f64).collect();
    let t = link::connect(&uri, Duration::from_secs(5)).unwrap();
    let started = Instant::now();
    let (_, runs) = acquire(
        t,
        &Request {
            input: &u,
            repeat: 1,
            watchdog_ms: 0,
            ..Request::default()
        },
        &mut |_| Ok(()),
        &mut |_, _| true,
    )
    .unwrap();
    let s = started.elapsed().as_secs_f64();
    device.join().unwrap().unwrap();
    assert_eq!(runs[0].channels[0].len(), n);
    println!(
        "fast mode: {n} samples (100 s at 2500 Hz) uploaded, played and recorded in {s:.3} s: {:.0} times real time",
        n as f64 / 2500.0 / s
    );
}

/// CRC-32 and the DATA codec on full frames.
fn codec() {
    let bytes = vec![0xA5u8; 1 << 16];
    let reps = 4000;
    let started = Instant::now();
    let mut acc = 0u32;
    for _ in 0..reps {
        acc ^= crc32fast::hash(std::hint::black_box(&bytes));
    }
    let s = started.elapsed().as_secs_f64();
    println!(
        "CRC-32: {:.0} MB/s ({acc:08x})",
        (reps * bytes.len()) as f64 / s / 1e6
    );
    let values = vec![0.25; samples_per_frame(3) * 3];
    let m = Message::Data { first: 0, values };
    let reps = 2000;
    let started = Instant::now();
    let mut size = 0;
    for seq in 0..reps {
        let encoded = m.to_frame(seq).encode(VERSION);
        size = encoded.len();
        let back = Message::from_frame(&Frame::decode(&encoded, VERSION).unwrap()).unwrap();
        std::hint::black_box(back);
    }
    let s = started.elapsed().as_secs_f64();
    println!(
        "DATA codec (encode, frame, CRC, decode) on {size}-byte frames: {:.0} frames/s, {:.0} MB/s, {:.1} M samples/s of 3 channels",
        reps as f64 / s,
        (reps as usize * size) as f64 / s / 1e6,
        (reps as usize * samples_per_frame(3)) as f64 / s / 1e6
    );
}
