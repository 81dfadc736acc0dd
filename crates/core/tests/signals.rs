//! Each signal kind against its definition, plus determinism, serde and every validation error.

use std::f64::consts::PI;
use sysid_core::signal::{
    Chirp, HoldSpacing, Multisine, Phase, Prbs, RandomHold, RandomSegments, RandomSteps, Segment,
    SignalSpec, Sines, SinesMulti, Step, KINDS,
};
use sysid_core::CoreError;

const FS: f64 = 2500.0;

fn gen(spec: SignalSpec) -> Vec<f64> {
    spec.generate(FS, 7).expect("valid spec")
}

/// Amplitude of the component at `f` Hz: `2/N |sum x e^{-j 2 pi f n / fs}|` (exact for a
/// sine with a whole number of periods in the record).
fn amp_at(x: &[f64], f: f64, fs: f64) -> f64 {
    let (mut re, mut im) = (0.0, 0.0);
    for (n, v) in x.iter().enumerate() {
        let w = 2.0 * PI * f * n as f64 / fs;
        re += v * w.cos();
        im -= v * w.sin();
    }
    2.0 * (re * re + im * im).sqrt() / x.len() as f64
}

/// Frequency of the largest DFT bin in `(0, fs/2)`.
fn peak_freq(x: &[f64], fs: f64) -> f64 {
    let n = x.len();
    let df = fs / n as f64;
    let best = (1..n / 2)
        .max_by(|&a, &b| amp_at(x, a as f64 * df, fs).total_cmp(&amp_at(x, b as f64 * df, fs)))
        .unwrap();
    best as f64 * df
}

/// Constant runs as (start, length, level).
fn runs(x: &[f64]) -> Vec<(usize, usize, f64)> {
    let mut out: Vec<(usize, usize, f64)> = Vec::new();
    for (i, &v) in x.iter().enumerate() {
        match out.last_mut() {
            Some(r) if r.2 == v => r.1 += 1,
            _ => out.push((i, 1, v)),
        }
    }
    out
}

fn crest(x: &[f64]) -> f64 {
    let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let rms = (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt();
    peak / rms
}

fn sign_changes(x: &[f64]) -> usize {
    x.windows(2)
        .filter(|w| (w[0] >= 0.0) != (w[1] >= 0.0))
        .count()
}

/// The field named by the validation error of `spec` at `fs`; generate must fail the same way.
fn err_field(spec: &SignalSpec, fs: f64) -> String {
    let e = spec.validate(fs).expect_err("spec should be rejected");
    assert_eq!(spec.generate(fs, 1).expect_err("generate too"), e);
    match e {
        CoreError::InvalidSetting { field, .. } => field,
        other => panic!("expected InvalidSetting, got {other:?}"),
    }
}

fn bits(x: &[f64]) -> Vec<u64> {
    x.iter().map(|v| v.to_bits()).collect()
}

fn all_defaults() -> Vec<SignalSpec> {
    KINDS
        .iter()
        .map(|k| SignalSpec::default_for(k).unwrap())
        .collect()
}

/// `T::default()` after `change`: specs that differ from the defaults in a few fields.
fn with<T: Default>(change: impl FnOnce(&mut T)) -> T {
    let mut t = T::default();
    change(&mut t);
    t
}

fn max_abs(x: &[f64]) -> f64 {
    x.iter().fold(0.0f64, |m, v| m.max(v.abs()))
}

#[test]
fn sines_default_is_the_thesis_5hz_data_set() {
    let x = gen(SignalSpec::Sines(Sines::default()));
    assert_eq!((x.len(), x[0]), (3500, 0.0));
    assert_eq!(peak_freq(&x, FS), 5.0);
    assert!((amp_at(&x, 5.0, FS) - 0.5).abs() < 1e-9);
    assert!((max_abs(&x) - 0.5).abs() < 1e-6);
}

#[test]
fn sines_pieces_follow_each_other_with_local_time() {
    let freqs = [10.0, 20.0, 30.0];
    let spec = with(|s: &mut Sines| {
        (s.freqs, s.amplitude, s.samples_per_sine) = (freqs.to_vec(), 0.3, Some(1000))
    });
    let x = gen(SignalSpec::Sines(spec));
    assert_eq!(x.len(), 3000);
    for (k, &f) in freqs.iter().enumerate() {
        let piece = &x[k * 1000..(k + 1) * 1000];
        assert_eq!(piece[0], 0.0, "piece {k} restarts at t = 0");
        assert_eq!(peak_freq(piece, FS), f);
        for (n, &v) in piece.iter().enumerate() {
            assert!((v - 0.3 * (2.0 * PI * f * n as f64 / FS).sin()).abs() < 1e-12);
        }
    }
    let by_time = with(|s: &mut Sines| {
        (s.freqs, s.amplitude, s.seconds_per_sine) = (freqs.to_vec(), 0.3, Some(0.4))
    });
    assert_eq!(gen(SignalSpec::Sines(by_time)), x);
}

#[test]
fn sines_multi_default_is_the_thesis_12s_data_set() {
    let spec = SinesMulti::default();
    let x = gen(SignalSpec::SinesMulti(spec.clone()));
    assert_eq!(x.len(), 30_000);
    for (k, &f) in spec.freqs.iter().enumerate() {
        assert!((amp_at(&x[k * 5000..(k + 1) * 5000], f, FS) - 0.5).abs() < 1e-9);
    }
    let tail = &x[25_000..];
    assert_eq!(tail[0], 0.0);
    for &f in &spec.tail_freqs {
        assert!((amp_at(tail, f, FS) - 0.5).abs() < 1e-9, "{f} Hz");
    }
    assert!(amp_at(tail, 10.0, FS) < 1e-9);
}

#[test]
fn multisine_components_and_phases() {
    let x = gen(SignalSpec::Multisine(Multisine::default()));
    assert_eq!(x.len(), 2500);
    for f in [5.0, 15.0, 20.0, 30.0, 40.0, 50.0] {
        assert!((amp_at(&x, f, FS) - 0.5).abs() < 1e-9, "{f} Hz");
    }
    assert!(amp_at(&x, 10.0, FS) < 1e-9);
    let r = gen(SignalSpec::Multisine(with(|s: &mut Multisine| {
        s.phase = Phase::Random
    })));
    assert_ne!(bits(&r), bits(&x));
    for f in [5.0, 15.0, 50.0] {
        assert!((amp_at(&r, f, FS) - 0.5).abs() < 1e-9);
    }
}

#[test]
fn schroeder_phases_lower_the_crest_factor() {
    let harmonics = |phase| Multisine {
        freqs: (1..=20).map(|k| 5.0 * k as f64).collect(),
        amplitude: 0.1,
        duration: 0.2,
        phase,
        peak: None,
    };
    let zero = crest(&gen(SignalSpec::Multisine(harmonics(Phase::Zero))));
    let schroeder = crest(&gen(SignalSpec::Multisine(harmonics(Phase::Schroeder))));
    assert!(
        schroeder < 0.5 * zero && schroeder < 2.0,
        "{schroeder} vs {zero}"
    );
}

#[test]
fn multisine_peak_normalisation() {
    let spec = with(|s: &mut Multisine| (s.phase, s.peak) = (Phase::Schroeder, Some(0.8)));
    assert!((max_abs(&gen(SignalSpec::Multisine(spec))) - 0.8).abs() < 1e-12);
}

#[test]
fn chirp_default_sweeps_dc_to_nyquist_at_half_time() {
    let x = gen(SignalSpec::Chirp(Chirp::default()));
    assert_eq!((x.len(), x[0]), (2500, 0.5));
    for (n, &v) in x.iter().enumerate() {
        let t = n as f64 / FS;
        // f0 = 0, f1 = 1250 Hz at t1 = 0.5 s: phase 2 pi 1250 t^2.
        assert!((v - 0.5 * (2.0 * PI * 1250.0 * t * t).cos()).abs() < 1e-9);
    }
    // Near DC at the start, near Nyquist (a sign change almost every sample) at T/2.
    assert!(sign_changes(&x[..100]) <= 5);
    assert!(sign_changes(&x[1200..1300]) >= 90);
}

#[test]
fn chirp_instantaneous_frequency_from_zero_crossings() {
    let spec = Chirp {
        amplitude: 1.0,
        duration: 2.0,
        f0: 10.0,
        f1: Some(110.0),
        t1: Some(2.0),
    };
    let x = gen(SignalSpec::Chirp(spec));
    assert_eq!(x.len(), 5000);
    // Over a 0.2 s window the crossings count 2 * integral of f(t) = 10 + 50 t.
    for start in [0usize, 2000, 4500] {
        let (a, b) = (start as f64 / FS, (start + 500) as f64 / FS);
        let cycles = 10.0 * (b - a) + 25.0 * (b * b - a * a);
        let got = sign_changes(&x[start..start + 500]) as f64;
        assert!((got - 2.0 * cycles).abs() <= 1.0, "at {a} s: {got}");
    }
}

#[test]
fn random_hold_levels_and_fixed_holds() {
    let spec = RandomHold {
        min: -0.2,
        max: 0.7,
        hold: 0.1,
        duration: 1.01,
    };
    let x = gen(SignalSpec::RandomHold(spec));
    let r = runs(&x);
    assert_eq!((x.len(), r.len(), r[10].1), (2525, 11, 25));
    assert!(r[..10].iter().all(|&(_, len, _)| len == 250));
    assert!(r.iter().all(|&(_, _, v)| (-0.2..=0.7).contains(&v)));
}

/// Runs of `x` hold `lo..=hi` samples (the last may be cut short) at levels in `min..=max`.
fn check_holds(x: &[f64], (lo, hi): (usize, usize), (min, max): (f64, f64)) {
    let r = runs(x);
    let (last, body) = r.split_last().unwrap();
    assert!(body.iter().all(|&(_, len, _)| (lo..=hi).contains(&len)));
    assert!(last.1 <= hi);
    assert!(r.iter().all(|&(_, _, v)| (min..=max).contains(&v)));
}

#[test]
fn random_steps_holds_within_limits() {
    let x = gen(SignalSpec::RandomSteps(with(|s: &mut RandomSteps| {
        s.duration = 20.0
    })));
    assert_eq!(x.len(), 50_000);
    check_holds(&x, (25, 250), (-0.5, 0.5));
    // About 20 s / 55 ms holds, using both ends of the hold range.
    let r = runs(&x);
    assert!(r.len() > 300, "{}", r.len());
    assert!(r.iter().any(|&(_, len, _)| len < 50));
    assert!(r.iter().any(|&(_, len, _)| len > 225));
}

#[test]
fn random_segments_default_is_the_thesis_arari() {
    let spec = RandomSegments::default();
    let x = gen(SignalSpec::RandomSegments(spec.clone()));
    assert_eq!(x.len(), 20_000);
    for (k, s) in spec.segments.iter().enumerate() {
        check_holds(&x[k * 5000..(k + 1) * 5000], (25, 250), (s.min, s.max));
        if k > 0 {
            assert_ne!(x[k * 5000 - 1], x[k * 5000], "segment {k}: a fresh level");
        }
    }
}

#[test]
fn random_segments_own_lengths() {
    let seg = |duration, min, max| Segment { duration, min, max };
    let spec = RandomSegments {
        segments: vec![seg(0.5, 1.0, 2.0), seg(1.5, -3.0, -2.0)],
        min_hold: 0.02,
        max_hold: 0.02,
    };
    let x = gen(SignalSpec::RandomSegments(spec));
    assert_eq!(x.len(), 5000);
    check_holds(&x[..1250], (50, 50), (1.0, 2.0));
    check_holds(&x[1250..], (50, 50), (-3.0, -2.0));
    assert_eq!(runs(&x).len(), 100);
}

#[test]
fn step_timing_and_levels() {
    let x = gen(SignalSpec::Step(Step::default()));
    assert_eq!(runs(&x), vec![(0, 2500, 0.0), (2500, 27_500, 0.5)]);
    let down = |step_time| Step {
        amplitude: -0.3,
        step_time,
        duration: 1.0,
        initial: 0.1,
    };
    let after = 0.1 - 0.3;
    let x = gen(SignalSpec::Step(down(0.5)));
    assert_eq!(runs(&x), vec![(0, 1250, 0.1), (1250, 1250, after)]);
    assert_eq!(
        runs(&gen(SignalSpec::Step(down(0.0)))),
        vec![(0, 2500, after)]
    );
    assert_eq!(
        runs(&gen(SignalSpec::Step(down(1.0)))),
        vec![(0, 2500, 0.1)]
    );
}

fn spec_gen(p: &Prbs, seed: u64) -> Vec<f64> {
    SignalSpec::Prbs(p.clone()).generate(FS, seed).unwrap()
}

#[test]
fn prbs_is_maximum_length_and_balanced_for_every_order() {
    for order in 2..=20u32 {
        let period = (1usize << order) - 1;
        let spec = with(|s: &mut Prbs| {
            (s.order, s.low, s.high) = (order, -1.0, 1.0);
            (s.clock_samples, s.periods) = (1, Some(2));
        });
        let x = spec_gen(&spec, u64::from(order));
        assert_eq!(x.len(), 2 * period);
        assert!(x.iter().all(|&v| v == 1.0 || v == -1.0));
        assert_eq!(&x[..period], &x[period..], "order {order}: period 2^n - 1");
        let highs = x[..period].iter().filter(|&&v| v == 1.0).count();
        // One more +1 than -1; with periodicity this also rules out a shorter period.
        assert_eq!(highs, period / 2 + 1, "order {order}: balance");
        if order <= 12 {
            // Every nonzero order-bit window occurs exactly once per period.
            let mut seen = vec![false; period + 1];
            for i in 0..period {
                let w = (0..order as usize).fold(0, |acc, j| acc << 1 | (x[i + j] > 0.0) as usize);
                assert!(w != 0 && !seen[w], "order {order}: window {w} repeats");
                seen[w] = true;
            }
        }
    }
}

#[test]
fn prbs_clock_levels_and_duration() {
    let spec = with(|s: &mut Prbs| {
        (s.order, s.low, s.high) = (5, 0.0, 2.0);
        (s.clock_samples, s.periods) = (3, Some(1));
    });
    let x = spec_gen(&spec, 3);
    assert_eq!(x.len(), 93);
    assert!(runs(&x).iter().all(|&(_, n, _)| n % 3 == 0 && n <= 15));
    assert_eq!(x.iter().filter(|&&v| v == 2.0).count(), 16 * 3);
    let timed = Prbs {
        periods: None,
        duration: Some(0.1),
        ..spec.clone()
    };
    // Same seed, same start; the sequence wraps.
    let y = spec_gen(&timed, 3);
    assert_eq!(y.len(), 250);
    assert_eq!((&y[..93], &y[93..186]), (&x[..], &x[..]));
    assert_eq!(spec_gen(&Prbs::default(), 0).len(), 1023 * 5);
    assert_ne!(spec_gen(&spec, 3), spec_gen(&spec, 4), "seeded start state");
}

#[test]
fn same_seed_same_bits_different_seed_different_random_kinds() {
    let random_phase = SignalSpec::Multisine(with(|s: &mut Multisine| s.phase = Phase::Random));
    for spec in all_defaults().into_iter().chain([random_phase]) {
        let a = bits(&spec.generate(FS, 42).unwrap());
        assert_eq!(a, bits(&spec.generate(FS, 42).unwrap()), "{spec:?}");
        let random = matches!(
            spec,
            SignalSpec::RandomHold(_)
                | SignalSpec::RandomSteps(_)
                | SignalSpec::RandomSegments(_)
                | SignalSpec::Prbs(_)
                | SignalSpec::Multisine(Multisine {
                    phase: Phase::Random,
                    ..
                })
        );
        assert_eq!(
            a != bits(&spec.generate(FS, 43).unwrap()),
            random,
            "{spec:?}"
        );
    }
}

#[test]
fn samples_counts_what_generate_gives() {
    for spec in all_defaults() {
        for fs in [FS, 1000.0] {
            let n = spec.samples(fs).unwrap();
            assert_eq!(
                spec.generate(fs, 3).unwrap().len(),
                n,
                "{spec:?} at {fs} Hz"
            );
        }
        assert_eq!(spec.samples(0.0), spec.validate(0.0).map(|_| 0));
    }
}

#[test]
fn kinds_names_and_serde() {
    for (spec, &name) in all_defaults().iter().zip(KINDS.iter()) {
        assert_eq!(spec.kind_name(), name);
        let json = serde_json::to_string(spec).unwrap();
        assert!(json.contains(&format!("\"kind\":\"{name}\"")), "{json}");
        assert_eq!(&serde_json::from_str::<SignalSpec>(&json).unwrap(), spec);
        // Only the kind given: all defaults.
        let minimal = format!("{{\"kind\":\"{name}\"}}");
        assert_eq!(&serde_json::from_str::<SignalSpec>(&minimal).unwrap(), spec);
    }
    let parse = |s: &str| serde_json::from_str::<SignalSpec>(s);
    let partial = parse(r#"{"kind":"sines","freqs":[10,20],"samples_per_sine":100}"#);
    assert_eq!(gen(partial.unwrap()).len(), 200);
    let schroeder = parse(r#"{"kind":"multisine","phase":"schroeder"}"#).unwrap();
    let want = SignalSpec::Multisine(with(|s: &mut Multisine| s.phase = Phase::Schroeder));
    assert_eq!(schroeder, want);
    assert!(parse(r#"{"kind":"sines","bogus":1}"#).is_err());
    assert!(parse(r#"{"kind":"noise"}"#).is_err());
    match SignalSpec::default_for("noise") {
        Err(CoreError::InvalidSetting { field, .. }) => assert_eq!(field, "kind"),
        other => panic!("{other:?}"),
    }
}

/// A change to a default setting, and the field its error must name.
type Case<T> = (fn(&mut T), &'static str);

/// Applies each case to `T::default()` and checks the field named by the error.
fn rejects<T: Default>(wrap: fn(T) -> SignalSpec, cases: &[Case<T>]) {
    for (i, (change, field)) in cases.iter().enumerate() {
        let mut t = T::default();
        change(&mut t);
        let spec = wrap(t);
        assert_eq!(&err_field(&spec, FS), field, "case {i}: {spec:?}");
    }
}

#[test]
fn bad_sampling_frequency() {
    for spec in all_defaults() {
        for fs in [0.0, -2500.0, f64::NAN, f64::INFINITY] {
            assert_eq!(err_field(&spec, fs), "fs");
        }
        // Far too many samples, except for a PRBS counted in periods.
        let too_long = spec.validate(1e12).is_err();
        assert_eq!(too_long, spec.kind_name() != "prbs", "{}", spec.kind_name());
    }
}

#[test]
fn bad_sines_settings() {
    rejects::<Sines>(
        SignalSpec::Sines,
        &[
            (|s| s.freqs = vec![], "freqs"),
            (|s| s.freqs = vec![0.0], "freqs[0]"),
            (|s| s.freqs = vec![-5.0], "freqs[0]"),
            (|s| s.freqs = vec![f64::NAN], "freqs[0]"),
            (|s| s.freqs = vec![5.0, 1250.0], "freqs[1]"),
            (|s| s.freqs = vec![5.0, 2000.0], "freqs[1]"),
            (|s| s.amplitude = 0.0, "amplitude"),
            (|s| s.amplitude = -0.5, "amplitude"),
            (|s| s.amplitude = f64::INFINITY, "amplitude"),
            (|s| s.samples_per_sine = Some(0), "samples_per_sine"),
            (
                |s| s.samples_per_sine = Some(usize::MAX),
                "samples_per_sine",
            ),
            (|s| s.seconds_per_sine = Some(0.0), "seconds_per_sine"),
            (|s| s.seconds_per_sine = Some(-1.0), "seconds_per_sine"),
            (|s| s.seconds_per_sine = Some(1e-4), "seconds_per_sine"),
            (|s| s.seconds_per_sine = Some(f64::NAN), "seconds_per_sine"),
            (|s| s.seconds_per_sine = Some(1e6), "seconds_per_sine"),
            (
                |s| (s.samples_per_sine, s.seconds_per_sine) = (Some(10), Some(1.0)),
                "samples_per_sine",
            ),
            (
                |s| (s.freqs, s.samples_per_sine) = (vec![5.0, 6.0], Some(60_000_000)),
                "freqs",
            ),
        ],
    );
}

#[test]
fn bad_sines_multi_and_multisine_settings() {
    rejects::<SinesMulti>(
        SignalSpec::SinesMulti,
        &[
            (|s| s.freqs = vec![], "freqs"),
            (|s| s.amplitude = 0.0, "amplitude"),
            (|s| s.samples_per_sine = Some(0), "samples_per_sine"),
            (|s| s.tail_freqs = vec![], "tail_freqs"),
            (|s| s.tail_freqs = vec![5.0, 3000.0], "tail_freqs[1]"),
            (|s| s.tail_amplitude = -1.0, "tail_amplitude"),
            (|s| s.tail_duration = 0.0, "tail_duration"),
            (|s| s.tail_duration = f64::NAN, "tail_duration"),
            (
                |s| (s.samples_per_sine, s.tail_duration) = (Some(20_000_000), 30_000.0),
                "tail_duration",
            ),
        ],
    );
    rejects::<Multisine>(
        SignalSpec::Multisine,
        &[
            (|s| s.freqs = vec![], "freqs"),
            (|s| s.freqs = vec![5.0, 0.0], "freqs[1]"),
            (|s| s.amplitude = f64::NAN, "amplitude"),
            (|s| s.duration = 0.0, "duration"),
            (|s| s.duration = -1.0, "duration"),
            (|s| s.duration = 1e6, "duration"),
            (|s| s.peak = Some(0.0), "peak"),
            (|s| s.peak = Some(f64::INFINITY), "peak"),
        ],
    );
    // One sample of zero-phase sines is 0: valid settings, but no peak to scale.
    let flat = SignalSpec::Multisine(Multisine {
        duration: 1.0 / FS,
        peak: Some(1.0),
        ..Multisine::default()
    });
    assert!(flat.validate(FS).is_ok());
    match flat.generate(FS, 0) {
        Err(CoreError::InvalidSetting { field, .. }) => assert_eq!(field, "peak"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn bad_chirp_and_step_settings() {
    rejects::<Chirp>(
        SignalSpec::Chirp,
        &[
            (|s| s.amplitude = 0.0, "amplitude"),
            (|s| s.duration = 0.0, "duration"),
            (|s| s.duration = f64::INFINITY, "duration"),
            (|s| s.f0 = -1.0, "f0"),
            (|s| s.f0 = 1300.0, "f0"),
            (|s| s.f0 = f64::NAN, "f0"),
            (|s| s.f1 = Some(1250.1), "f1"),
            (|s| s.f1 = Some(-3.0), "f1"),
            (|s| s.t1 = Some(0.0), "t1"),
            (|s| s.t1 = Some(f64::NAN), "t1"),
        ],
    );
    // The band edges themselves are allowed, and so is a downward sweep.
    let down = Chirp {
        f0: 1250.0,
        f1: Some(0.0),
        ..Chirp::default()
    };
    assert!(SignalSpec::Chirp(down).validate(FS).is_ok());
    rejects::<Step>(
        SignalSpec::Step,
        &[
            (|s| s.amplitude = f64::NAN, "amplitude"),
            (|s| s.initial = f64::INFINITY, "initial"),
            (|s| s.duration = 0.0, "duration"),
            (|s| s.step_time = -0.1, "step_time"),
            (|s| s.step_time = 12.5, "step_time"),
            (|s| s.step_time = f64::NAN, "step_time"),
        ],
    );
}

#[test]
fn bad_random_settings() {
    rejects::<RandomHold>(
        SignalSpec::RandomHold,
        &[
            (|s| s.min = 1.0, "min"),
            (|s| s.min = f64::NAN, "min"),
            (|s| s.max = f64::INFINITY, "max"),
            (|s| s.hold = 0.0, "hold"),
            (|s| s.hold = -0.1, "hold"),
            (|s| s.hold = 1e-4, "hold"),
            (|s| s.hold = 1e300, "hold"),
            (|s| s.duration = 0.0, "duration"),
        ],
    );
    rejects::<RandomSteps>(
        SignalSpec::RandomSteps,
        &[
            (|s| s.max = -1.0, "min"),
            (|s| s.min_hold = 0.0, "min_hold"),
            (|s| s.min_hold = -0.01, "min_hold"),
            (|s| s.min_hold = 1e-4, "min_hold"),
            (|s| s.min_hold = 0.2, "min_hold"),
            (|s| s.max_hold = f64::NAN, "max_hold"),
            (|s| s.duration = -2.0, "duration"),
        ],
    );
    rejects::<RandomSegments>(
        SignalSpec::RandomSegments,
        &[
            (|s| s.segments.clear(), "segments"),
            (|s| s.segments.push(s.segments[0].clone()), "segments"),
            (|s| s.segments[1].min = 0.4, "segments[1].min"),
            (|s| s.segments[0].max = f64::NAN, "segments[0].max"),
            (|s| s.segments[2].duration = 0.0, "segments[2].duration"),
            (
                |s| s.segments[3].duration = 50_000.0,
                "segments[3].duration",
            ),
            (|s| s.segments[3].duration = 39_999.0, "segments"),
            (|s| s.min_hold = 0.5, "min_hold"),
            (|s| s.max_hold = -1.0, "max_hold"),
        ],
    );
}

#[test]
fn bad_prbs_settings() {
    rejects::<Prbs>(
        SignalSpec::Prbs,
        &[
            (|s| s.order = 0, "order"),
            (|s| s.order = 1, "order"),
            (|s| s.order = 21, "order"),
            (|s| s.order = u32::MAX, "order"),
            (|s| s.low = 0.5, "low"),
            (|s| s.low = 1.0, "low"),
            (|s| s.high = f64::NAN, "high"),
            (|s| s.clock_samples = 0, "clock_samples"),
            (|s| s.clock_samples = usize::MAX, "clock_samples"),
            (|s| s.periods = Some(0), "periods"),
            (|s| s.periods = Some(usize::MAX), "periods"),
            (
                |s| (s.periods, s.duration) = (Some(1), Some(1.0)),
                "periods",
            ),
            (|s| (s.order, s.clock_samples) = (20, 1000), "periods"),
            (|s| s.duration = Some(0.0), "duration"),
            (|s| s.duration = Some(f64::NAN), "duration"),
        ],
    );
}

#[test]
fn edge_cases_do_not_panic() {
    // One-sample signals; half a sample rounds up to one.
    let one = Step {
        duration: 1.0 / FS,
        step_time: 0.0,
        ..Step::default()
    };
    assert_eq!(gen(SignalSpec::Step(one)), vec![0.5]);
    let half = RandomHold {
        hold: 0.5 / FS,
        duration: 0.5 / FS,
        ..RandomHold::default()
    };
    assert_eq!(gen(SignalSpec::RandomHold(half)).len(), 1);
    // Equal limits give a constant; an endless hold gives one level.
    let flat = RandomSteps {
        min: 0.25,
        max: 0.25,
        ..RandomSteps::default()
    };
    assert!(gen(SignalSpec::RandomSteps(flat))
        .iter()
        .all(|&v| v == 0.25));
    let long = RandomSteps {
        min_hold: 10.0,
        max_hold: 1e300,
        ..RandomSteps::default()
    };
    assert_eq!(runs(&gen(SignalSpec::RandomSteps(long))).len(), 1);
    // A very low sampling rate.
    let slow = Sines {
        freqs: vec![0.25],
        seconds_per_sine: Some(8.0),
        ..Sines::default()
    };
    assert_eq!(SignalSpec::Sines(slow).generate(1.0, 0).unwrap().len(), 8);
    // Finite but overflowing settings fail cleanly.
    let huge = SignalSpec::Multisine(Multisine {
        amplitude: f64::MAX,
        ..Multisine::default()
    });
    assert!(matches!(huge.generate(FS, 0), Err(CoreError::Numerical(_))));
    let wide = SignalSpec::RandomSteps(RandomSteps {
        min: -f64::MAX,
        max: f64::MAX,
        ..RandomSteps::default()
    });
    assert!(matches!(wide.generate(FS, 0), Err(CoreError::Numerical(_))));
    // Extreme seeds are ordinary seeds.
    for seed in [0, u64::MAX] {
        assert_eq!(spec_gen(&Prbs::default(), seed).len(), 5115);
    }
}

#[test]
fn log_spaced_holds_spread_evenly_over_the_decades() {
    let spec = RandomSteps {
        min_hold: 0.001,
        max_hold: 1.0,
        hold_spacing: HoldSpacing::Log,
        duration: 2000.0,
        ..RandomSteps::default()
    };
    let x = SignalSpec::RandomSteps(spec).generate(FS, 5).unwrap();
    // Drop the last (cut) hold; every other lies within the limits.
    let holds: Vec<f64> = runs(&x)[..runs(&x).len() - 1]
        .iter()
        .map(|r| r.1 as f64 / FS)
        .collect();
    assert!(holds.iter().all(|&h| (0.0008..=1.0002).contains(&h)));
    // Log-uniform over three decades: about a third of the holds in each.
    for (lo, hi) in [(0.001, 0.01), (0.01, 0.1), (0.1, 1.0)] {
        let share =
            holds.iter().filter(|&&h| h >= lo && h < hi).count() as f64 / holds.len() as f64;
        assert!((share - 1.0 / 3.0).abs() < 0.05, "{lo}-{hi}: {share}");
    }
}
