//! The host and the virtual gimbal over TCP on loopback: the record is the simulation bit for
//! bit, limits are refused before anything plays, and every fault ends in a clear error,
//! a partial record and a device that ramped down.

use std::net::TcpListener;
use std::thread::JoinHandle;
use std::time::Duration;
use sysid_core::gimbal::{simulate, TwinParams};
use sysid_device::acquire::{acquire, Request, Run};
use sysid_device::error::code;
use sysid_device::link::{self, Uri};
use sysid_device::message::{Message, PlayMode};
use sysid_device::virtual_gimbal::{Faults, Limits, Pace, RunLog, VirtualGimbal};
use sysid_device::DeviceError;

fn gimbal(faults: Faults) -> VirtualGimbal {
    let params = TwinParams::default();
    VirtualGimbal {
        limits: Limits::for_twin(&params),
        params,
        seed: 7,
        pace: Pace::Fast,
        faults,
    }
}

/// Serves one session on a free loopback port; its address and the device's log.
fn serve(g: VirtualGimbal) -> (Uri, JoinHandle<Result<Vec<RunLog>, DeviceError>>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let uri = Uri::Tcp(listener.local_addr().unwrap().to_string());
    let handle = std::thread::spawn(move || g.serve(link::accept(&listener)?));
    (uri, handle)
}

/// A chirp-like input of `n` samples inside +-0.3 V.
fn input(n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| {
            let t = k as f64 / 2500.0;
            0.3 * (2.0 * std::f64::consts::PI * (1.0 + 5.0 * t) * t).sin()
        })
        .collect()
}

fn run(
    uri: &Uri,
    u: &[f64],
    repeat: usize,
) -> Result<(Vec<Run>, usize), Box<sysid_device::acquire::Failed>> {
    let t = link::connect(uri, Duration::from_secs(5)).unwrap();
    let mut seen = 0;
    let request = Request {
        input: u,
        repeat,
        watchdog_ms: 0,
    };
    acquire(t, &request, &mut |_| Ok(()), &mut |got, _| seen = got).map(|(_, runs)| (runs, seen))
}

#[test]
fn the_record_is_the_simulation_bit_for_bit() {
    let g = gimbal(Faults::default());
    let expected = simulate(&g.params, &input(3000), g.params.sample_rate, g.seed).unwrap();
    let (uri, device) = serve(g);
    let (runs, seen) = run(&uri, &input(3000), 2).unwrap();
    assert_eq!(seen, 3000);
    assert_eq!(runs.len(), 2);
    for r in &runs {
        assert_eq!(r.channels[0], expected.y, "y");
        assert_eq!(r.channels[1], expected.angle, "angle");
        assert_eq!(r.channels[2], expected.current, "current");
        let d = r.done.unwrap();
        assert_eq!((d.samples, d.aborted), (3000, None));
    }
    let log = device.join().unwrap().unwrap();
    assert_eq!(log.len(), 2);
}

#[test]
fn an_input_beyond_the_limits_is_refused_before_anything_plays() {
    let (uri, device) = serve(gimbal(Faults::default()));
    let mut u = input(500);
    u[123] = 12.0;
    let e = run(&uri, &u, 1).unwrap_err();
    let text = e.error.to_string();
    assert!(
        text.contains("sample 123") && text.contains("+-10 V"),
        "{text}"
    );
    assert!(e.runs.is_empty());
    assert!(device.join().unwrap().unwrap().is_empty(), "nothing played");
}

#[test]
fn the_device_checks_limits_itself() {
    let (uri, device) = serve(gimbal(Faults::default()));
    let (mut tx, rx) = link::split(link::connect(&uri, Duration::from_secs(5)).unwrap()).unwrap();
    tx.send(&Message::Hello {
        version: 1,
        host: "test".into(),
    })
    .unwrap();
    assert!(matches!(
        rx.expect(Duration::from_secs(5), "CAPS").unwrap(),
        Message::Caps(_)
    ));
    tx.send(&Message::Upload {
        first: 0,
        values: vec![0.0, 0.5, 11.0],
    })
    .unwrap();
    match rx.expect(Duration::from_secs(5), "ERROR").unwrap() {
        Message::Error { code: c, text } => {
            assert_eq!(c, code::LIMIT);
            assert!(text.contains("sample 2"), "{text}");
        }
        other => panic!("{other:?}"),
    }
    assert!(device.join().unwrap().is_err());
}

#[test]
fn a_dropped_link_is_an_error_with_the_samples_that_arrived() {
    let (uri, device) = serve(gimbal(Faults {
        drop_after: Some(1000),
        ..Faults::default()
    }));
    let e = run(&uri, &input(3000), 1).unwrap_err();
    assert!(matches!(e.error, DeviceError::Link(_)), "{}", e.error);
    let partial = &e.runs[0];
    assert!(partial.done.is_none());
    assert!(partial.channels[0].len() <= 1000 && !partial.channels[0].is_empty());
    let log = device.join().unwrap().unwrap();
    assert_eq!(log[0].samples, 1000);
    assert!(log[0].ramp_samples >= 1, "{log:?}");
}

#[test]
fn a_corrupted_frame_is_caught_by_its_crc() {
    let (uri, _device) = serve(gimbal(Faults {
        corrupt_every: Some(3),
        ..Faults::default()
    }));
    let e = run(&uri, &input(3000), 1).unwrap_err();
    let text = e.error.to_string();
    assert!(text.contains("bad frame") && text.contains("CRC"), "{text}");
    assert_eq!(e.runs[0].channels[0].len(), 500, "two good blocks arrived");
}

#[test]
fn another_protocol_version_is_named() {
    let (uri, _device) = serve(gimbal(Faults {
        version: Some(2),
        ..Faults::default()
    }));
    let e = run(&uri, &input(100), 1).unwrap_err();
    assert_eq!(e.error.to_string(), "protocol version 2 where 1 is spoken");
}

#[test]
fn a_silent_host_trips_the_watchdog_and_the_device_ramps_down() {
    // On the device's clock: 2 s of input, and a host silent after START.
    let mut g = gimbal(Faults::default());
    g.pace = Pace::Realtime;
    let (uri, device) = serve(g);
    let (mut tx, rx) = link::split(link::connect(&uri, Duration::from_secs(5)).unwrap()).unwrap();
    tx.send(&Message::Hello {
        version: 1,
        host: "test".into(),
    })
    .unwrap();
    rx.expect(Duration::from_secs(5), "CAPS").unwrap();
    let u = vec![0.2; 5000];
    for (k, c) in u.chunks(8000).enumerate() {
        tx.send(&Message::Upload {
            first: (k * 8000) as u32,
            values: c.to_vec(),
        })
        .unwrap();
        rx.expect(Duration::from_secs(5), "ACK").unwrap();
    }
    tx.send(&Message::Start {
        mode: PlayMode::Play,
        samples: u.len() as u32,
        watchdog_ms: 200,
    })
    .unwrap();
    let done = loop {
        match rx.expect(Duration::from_secs(30), "DONE").unwrap() {
            Message::Done(d) => break d,
            _ => continue,
        }
    };
    assert_eq!(done.aborted, Some(code::WATCHDOG));
    // 200 ms at 2500 Hz, and a little for the device to notice.
    assert!((500..=600).contains(&done.samples), "{done:?}");
    drop(tx);
    let log = device.join().unwrap().unwrap();
    assert_eq!(log[0].last_u, 0.2);
    assert_eq!(log[0].ramp_samples, 1, "one sample at this slew limit");
}

#[test]
fn the_angle_limit_aborts_before_the_stops() {
    let (uri, device) = serve(gimbal(Faults::default()));
    // 2 V held drives the twin far past its stops.
    let e = run(
        &uri,
        &vec![2.0; 5000]
            .iter()
            .enumerate()
            .map(|(k, v)| if k < 10 { 0.2 * k as f64 } else { *v })
            .collect::<Vec<_>>(),
        1,
    )
    .unwrap_err();
    let text = e.error.to_string();
    assert!(text.contains("ANGLE") && text.contains("ramped"), "{text}");
    let log = device.join().unwrap().unwrap();
    assert_eq!(log[0].aborted, Some(code::ANGLE));
    let limit = 0.9 * TwinParams::default().stops.angle;
    let angles = &e.runs[0].channels[1];
    assert!(angles.last().unwrap().abs() > limit);
    assert!(angles[..angles.len() - 1].iter().all(|a| a.abs() <= limit));
}
