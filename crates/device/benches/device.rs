//! Figures of the device link: real-time pacing jitter at 2500 Hz, the virtual gimbal's
//! fast-mode throughput over loopback TCP, and CRC and codec throughput.
//!
//! `cargo bench -p sysid-device --bench device [-- SECONDS]` (default 60 s of pacing).

use std::net::TcpListener;
use std::time::{Duration, Instant};
use sysid_core::gimbal::TwinParams;
use sysid_device::acquire::{acquire, Request};
use sysid_device::frame::{Frame, VERSION};
use sysid_device::link;
use sysid_device::message::{samples_per_frame, Message};
use sysid_device::virtual_gimbal::{wait_until, Faults, Limits, Pace, VirtualGimbal};

fn main() {
    let seconds: f64 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(60.0);
    jitter(seconds);
    fast_mode();
    codec();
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
        &mut |_, _| {},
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
