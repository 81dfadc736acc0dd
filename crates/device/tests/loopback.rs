//! The host and the virtual gimbal over TCP on loopback: the record is the simulation bit for
//! bit (played from memory or streamed), limits are refused before anything plays, and every
//! fault (an underrun included) ends in a clear error, a partial record and a device that
//! ramped down.

use std::net::TcpListener;
use std::thread::JoinHandle;
use std::time::Duration;
use sysid_core::gimbal::{simulate, TwinParams};
use sysid_device::acquire::{acquire, HostFaults, Request, Run};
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
        ..Request::default()
    };
    acquire(t, &request, &mut |_| Ok(()), &mut |got, _| {
        seen = got[0].len();
        true
    })
    .map(|(_, runs)| (runs, seen))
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

/// A gimbal that stores `max_samples` and streams through a buffer of `buffer`.
fn streaming(pace: Pace, max_samples: u32, buffer: u32) -> VirtualGimbal {
    let mut g = gimbal(Faults::default());
    g.pace = pace;
    g.limits.max_samples = max_samples;
    g.limits.stream_buffer = buffer;
    g
}

fn stream_run(
    uri: &Uri,
    request: &Request,
) -> Result<Vec<Run>, Box<sysid_device::acquire::Failed>> {
    let t = link::connect(uri, Duration::from_secs(5)).unwrap();
    acquire(t, request, &mut |_| Ok(()), &mut |_, _| true).map(|(_, runs)| runs)
}

fn assert_is_simulation(r: &Run, g: &VirtualGimbal, u: &[f64]) {
    let expected = simulate(&g.params, u, g.params.sample_rate, g.seed).unwrap();
    assert_eq!(r.channels[0], expected.y, "y");
    assert_eq!(r.channels[1], expected.angle, "angle");
    assert_eq!(r.channels[2], expected.current, "current");
}

#[test]
fn a_record_longer_than_the_memory_streams_and_is_the_simulation_bit_for_bit() {
    // 12 000 samples through a buffer of 1000 on a device that stores 2000: auto mode streams.
    let g = streaming(Pace::Fast, 2000, 1000);
    let twin = streaming(Pace::Fast, 2000, 1000);
    let (uri, device) = serve(g);
    let u = input(12_000);
    let runs = stream_run(
        &uri,
        &Request {
            input: &u,
            repeat: 2,
            ..Request::default()
        },
    )
    .unwrap_or_else(|f| panic!("{f}"));
    assert_eq!(runs.len(), 2);
    for r in &runs {
        assert_eq!(r.mode, PlayMode::Stream);
        assert_is_simulation(r, &twin, &u);
        let d = r.done.unwrap();
        assert_eq!((d.samples, d.underruns, d.aborted), (12_000, 0, None));
    }
    let log = device.join().unwrap().unwrap();
    assert!(log
        .iter()
        .all(|l| l.mode == PlayMode::Stream && l.underruns == 0 && l.aborted.is_none()));
}

#[test]
fn a_short_record_can_be_streamed_too_and_a_long_one_cannot_be_played() {
    let g = streaming(Pace::Fast, 2000, 700);
    let twin = streaming(Pace::Fast, 2000, 700);
    let (uri, device) = serve(g);
    let u = input(1500);
    let runs = stream_run(
        &uri,
        &Request {
            input: &u,
            repeat: 1,
            mode: Some(PlayMode::Stream),
            ..Request::default()
        },
    )
    .unwrap_or_else(|f| panic!("{f}"));
    assert_eq!(runs[0].mode, PlayMode::Stream);
    assert_is_simulation(&runs[0], &twin, &u);
    assert_eq!(device.join().unwrap().unwrap().len(), 1);

    // Asked to play from memory, a record longer than the memory is refused before anything
    // is sent, with the way out named.
    let (uri, device) = serve(streaming(Pace::Fast, 2000, 700));
    let u = input(3000);
    let f = stream_run(
        &uri,
        &Request {
            input: &u,
            repeat: 1,
            mode: Some(PlayMode::Play),
            ..Request::default()
        },
    )
    .unwrap_err();
    let text = f.error.to_string();
    assert!(
        text.contains("3000 samples") && text.contains("1 to 2000") && text.contains("stream mode"),
        "{text}"
    );
    assert!(f.runs.is_empty());
    assert!(device.join().unwrap().unwrap().is_empty());

    // A device without a stream buffer: a record longer than its memory is refused.
    let (uri, device) = serve(streaming(Pace::Fast, 2000, 0));
    let f = stream_run(
        &uri,
        &Request {
            input: &u,
            repeat: 1,
            ..Request::default()
        },
    )
    .unwrap_err();
    let text = f.error.to_string();
    assert!(text.contains("does not stream"), "{text}");
    assert!(device.join().unwrap().unwrap().is_empty());
}

#[test]
fn realtime_streaming_keeps_the_buffer_filled_through_a_short_host_stall() {
    // 2 s on the device clock through a 1 s buffer; the host stops feeding for 200 ms once
    // 2500 samples are out, which the buffer covers.
    let g = streaming(Pace::Realtime, 1000, 2500);
    let twin = streaming(Pace::Realtime, 1000, 2500);
    let (uri, device) = serve(g);
    let u = input(5000);
    let runs = stream_run(
        &uri,
        &Request {
            input: &u,
            repeat: 1,
            faults: HostFaults {
                feed_stall: Some((2500, Duration::from_millis(200))),
            },
            ..Request::default()
        },
    )
    .unwrap_or_else(|f| panic!("{f}"));
    assert_is_simulation(&runs[0], &twin, &u);
    assert!(runs[0].seconds >= 1.9, "{} s", runs[0].seconds);
    let d = runs[0].done.unwrap();
    assert_eq!((d.samples, d.underruns, d.aborted), (5000, 0, None));
    assert_eq!(device.join().unwrap().unwrap()[0].underruns, 0);
}

#[test]
fn in_fast_pace_the_device_waits_for_a_slow_host_instead_of_underrunning() {
    // A buffer of 300 and a host that pauses 150 ms (under the 500 ms watchdog) three
    // times as long as the buffer: no underrun, the same record.
    let g = streaming(Pace::Fast, 100, 300);
    let twin = streaming(Pace::Fast, 100, 300);
    let (uri, device) = serve(g);
    let u = input(4000);
    let runs = stream_run(
        &uri,
        &Request {
            input: &u,
            repeat: 1,
            faults: HostFaults {
                feed_stall: Some((1000, Duration::from_millis(150))),
            },
            ..Request::default()
        },
    )
    .unwrap_or_else(|f| panic!("{f}"));
    assert_is_simulation(&runs[0], &twin, &u);
    assert_eq!(runs[0].done.unwrap().underruns, 0);
    device.join().unwrap().unwrap();
}

#[test]
fn a_host_that_stops_feeding_gets_an_underrun_and_the_device_ramps_down() {
    for pace in [Pace::Realtime, Pace::Fast] {
        // 0.4 V held when the host stops for good after 2000 samples, so that the device
        // has a ramp to make (one step at the twin's slew limit).
        // On the realtime clock the 2000 samples fit the buffer before START, so that a
        // loaded machine cannot make the underrun come earlier; fast pace tops up.
        let buffer = if pace == Pace::Realtime { 2000 } else { 1000 };
        let g = streaming(pace, 1000, buffer);
        let twin = streaming(pace, 1000, buffer);
        let (uri, device) = serve(g);
        let u: Vec<f64> = (0..6000).map(|k| (0.1 * k as f64).min(0.4)).collect();
        let f = stream_run(
            &uri,
            &Request {
                input: &u,
                repeat: 1,
                watchdog_ms: 300,
                faults: HostFaults {
                    feed_stall: Some((2000, Duration::from_secs(3600))),
                },
                ..Request::default()
            },
        )
        .unwrap_err();
        let text = f.error.to_string();
        assert!(
            matches!(f.error, DeviceError::Device { code: c, .. } if c == code::UNDERRUN),
            "{pace:?}: {text}"
        );
        assert!(
            text.contains("UNDERRUN")
                && text.contains("ran empty at sample 2000 of 6000")
                && text.contains("ramped"),
            "{pace:?}: {text}"
        );
        // Every sample played arrived, and it is the simulation's.
        let run = &f.runs[0];
        assert_eq!(run.channels[0].len(), 2000, "{pace:?}");
        let expected =
            simulate(&twin.params, &u[..2000], twin.params.sample_rate, twin.seed).unwrap();
        assert_eq!(run.channels[0], expected.y);
        let d = run.done.unwrap();
        assert_eq!(
            (d.samples, d.underruns, d.aborted),
            (2000, 1, Some(code::UNDERRUN)),
            "{pace:?}"
        );
        let log = device.join().unwrap().unwrap();
        assert_eq!(log[0].aborted, Some(code::UNDERRUN));
        assert_eq!(log[0].underruns, 1);
        assert_eq!(log[0].last_u, 0.4);
        assert!(log[0].ramp_samples >= 1, "{log:?}");
    }
}

/// A raw host after HELLO and CAPS.
fn raw(
    g: VirtualGimbal,
) -> (
    link::Sender,
    link::Incoming,
    JoinHandle<Result<Vec<RunLog>, DeviceError>>,
) {
    let (uri, device) = serve(g);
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
    (tx, rx, device)
}

fn expect_error(rx: &link::Incoming) -> (u16, String) {
    loop {
        match rx.expect(Duration::from_secs(5), "ERROR").unwrap() {
            Message::Error { code, text } => return (code, text),
            Message::Ack { .. } | Message::Data { .. } | Message::Pong(_) => {}
            other => panic!("{other:?}"),
        }
    }
}

#[test]
fn the_device_refuses_stream_chunks_that_break_its_rules() {
    let chunk = |first: u32, values: Vec<f64>| Message::Stream { first, values };
    // No stream buffer; too much for the buffer; out of order; a slew breach across the
    // boundary of two chunks; START with nothing streamed.
    let cases: Vec<(u32, Vec<Message>, u16, &str)> = vec![
        (
            0,
            vec![chunk(0, vec![0.1])],
            code::BAD_STATE,
            "does not stream",
        ),
        (
            100,
            vec![chunk(0, vec![0.0; 101])],
            code::TOO_LONG,
            "more than the 100",
        ),
        (
            100,
            vec![chunk(0, vec![0.0; 60]), chunk(60, vec![0.0; 41])],
            code::TOO_LONG,
            "60 buffered",
        ),
        (
            100,
            vec![chunk(0, vec![0.0; 10]), chunk(11, vec![0.0])],
            code::BAD_STATE,
            "sample 11 where 10",
        ),
        (
            100,
            vec![chunk(0, vec![0.0, 1.0]), chunk(2, vec![9.5])],
            code::LIMIT,
            "sample 2: a step",
        ),
        (
            100,
            vec![Message::Start {
                mode: PlayMode::Stream,
                samples: 10,
                watchdog_ms: 0,
            }],
            code::BAD_STATE,
            "send the first chunks with STREAM",
        ),
    ];
    for (buffer, messages, want, says) in cases {
        let mut g = streaming(Pace::Fast, 1000, buffer);
        // A slew limit of 4 V a sample, for the breach across chunks.
        g.limits.slew_max = 4.0 * g.params.sample_rate;
        let (mut tx, rx, device) = raw(g);
        for m in &messages {
            tx.send(m).unwrap();
        }
        let (c, text) = expect_error(&rx);
        assert_eq!(c, want, "{text}");
        assert!(text.contains(says), "{text}");
        assert!(device.join().unwrap().is_err());
    }
}

#[test]
fn a_bad_chunk_while_streaming_aborts_the_run_with_a_ramp() {
    let mut g = streaming(Pace::Fast, 1000, 1000);
    g.limits.u_max = 1.0;
    let (mut tx, rx, device) = raw(g);
    tx.send(&Message::Stream {
        first: 0,
        values: vec![0.5; 500],
    })
    .unwrap();
    assert!(matches!(
        rx.expect(Duration::from_secs(5), "ACK").unwrap(),
        Message::Ack {
            seq: 1,
            stored: 500
        }
    ));
    tx.send(&Message::Start {
        mode: PlayMode::Stream,
        samples: 2000,
        watchdog_ms: 0,
    })
    .unwrap();
    let mut bad = vec![0.5; 500];
    bad[200] = 1.5;
    tx.send(&Message::Stream {
        first: 500,
        values: bad,
    })
    .unwrap();
    let (c, text) = expect_error(&rx);
    assert_eq!(c, code::LIMIT);
    assert!(
        text.contains("sample 700") && text.contains("aborted"),
        "{text}"
    );
    let done = loop {
        if let Message::Done(d) = rx.expect(Duration::from_secs(5), "DONE").unwrap() {
            break d;
        }
    };
    // Played as far as the first chunk went when the bad one came (fast pace: a race).
    assert!(
        (1..=500).contains(&done.samples) && done.aborted == Some(code::LIMIT),
        "{done:?}"
    );
    drop(tx);
    let log = device.join().unwrap().unwrap();
    assert_eq!((log[0].last_u, log[0].ramp_samples), (0.5, 1));
}

#[test]
fn after_an_underrun_the_chunks_still_in_flight_are_dropped_and_the_session_goes_on() {
    let (mut tx, rx, device) = raw(streaming(Pace::Fast, 1000, 1000));
    tx.send(&Message::Stream {
        first: 0,
        values: vec![0.1; 500],
    })
    .unwrap();
    rx.expect(Duration::from_secs(5), "ACK").unwrap();
    tx.send(&Message::Start {
        mode: PlayMode::Stream,
        samples: 2000,
        watchdog_ms: 100,
    })
    .unwrap();
    // The host keeps pinging (the watchdog stays fed) but sends no more chunks.
    let (c, text) = loop {
        tx.send(&Message::Ping(0)).unwrap();
        match rx.recv(Duration::from_millis(20)).unwrap() {
            Some(Message::Error { code, text }) => break (code, text),
            Some(Message::Data { .. } | Message::Pong(_)) | None => {}
            Some(other) => panic!("{other:?}"),
        }
    };
    assert_eq!(c, code::UNDERRUN, "{text}");
    let done = loop {
        if let Message::Done(d) = rx.expect(Duration::from_secs(5), "DONE").unwrap() {
            break d;
        }
    };
    assert_eq!(
        (done.samples, done.underruns, done.aborted),
        (500, 1, Some(code::UNDERRUN))
    );
    // A chunk the host sent before it heard: dropped without an answer; the device still
    // answers a ping, and a new stream run starts from sample 0.
    tx.send(&Message::Stream {
        first: 500,
        values: vec![0.1; 100],
    })
    .unwrap();
    tx.send(&Message::Ping(5)).unwrap();
    while rx.expect(Duration::from_secs(5), "PONG").unwrap() != Message::Pong(5) {}
    tx.send(&Message::Stream {
        first: 0,
        values: vec![0.1; 10],
    })
    .unwrap();
    assert!(matches!(
        rx.expect(Duration::from_secs(5), "ACK").unwrap(),
        Message::Ack { stored: 10, .. }
    ));
    drop(tx);
    let log = device.join().unwrap().unwrap();
    assert_eq!(log.len(), 1);
}
