use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use sysid_report::{
    amplitude_spectrum, bode, correlation, correlations, spectrum, time_panels, time_series,
    training_curves, xy, Band, BodeSeries, ConfidenceBand, PlotError, Series,
};

fn series(label: &str, n: usize, f: impl Fn(f64) -> f64) -> Series {
    let x: Vec<f64> = (0..n).map(|i| i as f64 * 0.01).collect();
    let y = x.iter().map(|&t| f(t)).collect();
    Series::new(label, x, y)
}

fn two_series() -> Vec<Series> {
    let measured = series("measured", 500, |t| (2.0 * PI * t).sin());
    vec![
        Series::measured(measured.label, measured.x, measured.y),
        series("model", 500, |t| 0.9 * (2.0 * PI * t).sin()),
    ]
}

const BAND_99: ConfidenceBand = ConfidenceBand {
    limit: 0.1,
    percent: 99.0,
};

/// Width and height from the PNG signature and IHDR chunk.
fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(
        &b[..8],
        b"\x89PNG\r\n\x1a\n",
        "{} is not a PNG",
        path.display()
    );
    assert_eq!(&b[12..16], b"IHDR");
    let be = |i: usize| u32::from_be_bytes(b[i..i + 4].try_into().unwrap());
    (be(16), be(20))
}

/// Draws `plot` as PNG and SVG in a fresh folder; checks the PNG size, that the SVG holds
/// every `text`, and that no temporary file is left behind.
fn check_both(size: (u32, u32), texts: &[&str], plot: impl Fn(&Path) -> Result<(), PlotError>) {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("plot.png");
    let svg = dir.path().join("plot.svg");
    plot(&png).unwrap();
    plot(&svg).unwrap();
    assert_eq!(png_size(&png), size);
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg"), "not an SVG");
    for t in texts {
        assert!(text.contains(t), "SVG lacks {t:?}");
    }
    assert_eq!(files_in(dir.path()), vec![png, svg]);
}

fn files_in(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v
}

/// The decoded RGB pixels of a PNG, by row.
fn png_pixels(path: &Path) -> Vec<Vec<[u8; 3]>> {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    buf[..info.buffer_size()]
        .chunks(info.line_size)
        .map(|row| row.chunks(3).map(|p| [p[0], p[1], p[2]]).collect())
        .collect()
}

#[test]
fn png_is_the_svg_rendered_with_smooth_lines_and_the_bundled_font() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("line.png");
    let diagonal = series("diagonal", 100, |t| t);
    time_series(&png, "Kerning AVAWAY", "t [s]", "y", &[diagonal], None).unwrap();
    let px = png_pixels(&png);
    // Anti-aliasing blends the line into the white background: many shades, not a handful.
    let mut shades: Vec<[u8; 3]> = px.iter().flatten().copied().collect();
    shades.sort_unstable();
    shades.dedup();
    assert!(shades.len() > 50, "{} colours", shades.len());
    // The title is drawn (usvg leaves out text whose font it cannot find): dark pixels in
    // the title's band, centred.
    let dark = |p: &[u8; 3]| p.iter().all(|&c| c < 100);
    let title: Vec<usize> = px[10..45]
        .iter()
        .flat_map(|row| {
            row.iter()
                .enumerate()
                .filter(|(_, p)| dark(p))
                .map(|(x, _)| x)
        })
        .collect();
    assert!(title.len() > 200, "{} dark title pixels", title.len());
    let (lo, hi) = (title.iter().min().unwrap(), title.iter().max().unwrap());
    assert!(lo.abs_diff(1000 - hi) < 20, "title spans {lo}..{hi}");
}

#[test]
fn time_series_with_and_without_zoom() {
    let s = two_series();
    let texts = [
        "Step response",
        "time [s]",
        "angle [rad]",
        "measured",
        "model",
    ];
    check_both((1000, 600), &texts, |p| {
        time_series(p, "Step response", "time [s]", "angle [rad]", &s, None)
    });
    check_both((1000, 900), &[texts.as_slice(), &["zoom"]].concat(), |p| {
        time_series(
            p,
            "Step response",
            "time [s]",
            "angle [rad]",
            &s,
            Some((1.0, 1.5)),
        )
    });
}

/// Each data line of an SVG (a polyline 2 px wide of more than two points; the axes' ticks
/// are 1 px, the legend's swatches two points), in drawing order: its stroke colour and its
/// points' y values.
fn polylines(svg: &str) -> Vec<(String, Vec<f64>)> {
    svg.split("<polyline")
        .skip(1)
        .filter(|el| el.contains("stroke-width=\"2\""))
        .map(|el| {
            let attr = |name: &str| {
                let start = el.find(&format!("{name}=\"")).unwrap() + name.len() + 2;
                el[start..start + el[start..].find('"').unwrap()].to_string()
            };
            let ys = attr("points")
                .split_whitespace()
                .map(|p| p.split_once(',').unwrap().1.parse().unwrap())
                .collect();
            (attr("stroke"), ys)
        })
        .filter(|(_, ys): &(String, Vec<f64>)| ys.len() > 2)
        .collect()
}

#[test]
fn the_measured_record_is_drawn_first_in_dark_grey_under_models_of_distinct_colours() {
    let mut lines: Vec<Series> = (1..=9)
        .map(|k| {
            series(&format!("model {k}"), 200, move |t| {
                (t * f64::from(k)).sin()
            })
        })
        .collect();
    let measured = series("measured", 200, |t| t.sin());
    // Given last, drawn first.
    lines.push(Series::measured(measured.label, measured.x, measured.y));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("overlay.svg");
    time_series(&path, "Overlay", "t [s]", "y", &lines, None).unwrap();
    let svg = std::fs::read_to_string(&path).unwrap();
    let drawn = polylines(&svg);
    assert_eq!(drawn.len(), 10);
    assert_eq!(drawn[0].0, "#2D2D2D", "measured first, neutral dark");
    let mut colours: Vec<&str> = drawn.iter().map(|(c, _)| c.as_str()).collect();
    colours.sort_unstable();
    colours.dedup();
    assert_eq!(colours.len(), 10, "no colour repeats: {colours:?}");
    // The legend sits above the data: every label is higher up than every line's points.
    let top_of_data = drawn
        .iter()
        .flat_map(|(_, ys)| ys.iter().copied())
        .fold(f64::INFINITY, f64::min);
    for label in ["measured", "model 1", "model 9"] {
        let text = svg.find(&format!(">\n{label}\n</text>")).unwrap();
        let tag = &svg[svg[..text].rfind("<text").unwrap()..text];
        let y: f64 = tag
            .split("y=\"")
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert!(
            y + 10.0 < top_of_data,
            "{label} at y {y}, data from {top_of_data}"
        );
    }
}

#[test]
fn stacked_panels_with_and_without_zoom() {
    let u = vec![series("u", 500, |t| (t * 3.0).floor() % 2.0)];
    let y = two_series();
    let panels: [(&str, &[Series]); 2] = [("input [V]", &u), ("output [rad/s]", &y)];
    let texts = ["Record", "time [s]", "input [V]", "output [rad/s]", "model"];
    check_both((1000, 880), &texts, |p| {
        time_panels(p, "Record", "time [s]", &panels, None)
    });
    check_both((1400, 880), &[texts.as_slice(), &["zoom"]].concat(), |p| {
        time_panels(p, "Record", "time [s]", &panels, Some((1.0, 1.5)))
    });
}

#[test]
fn dense_records_are_drawn_as_a_per_pixel_envelope() {
    // 30,000 noisy samples: an SVG with every point would hold about 30,000 coordinates.
    // A stateless pseudo-random jitter: every sample lands on another pixel row.
    let noisy = series("noisy", 30_000, |t| {
        t.sin() + ((t * 1e4).sin() * 43_758.545).fract()
    });
    let dir = tempfile::tempdir().unwrap();
    let svg = dir.path().join("dense.svg");
    time_series(&svg, "dense", "t [s]", "y", &[noisy], None).unwrap();
    let points = std::fs::read_to_string(&svg).unwrap().matches(',').count();
    assert!(points < 5_000, "{points} points drawn");
}

#[test]
fn xy_plot() {
    let s = vec![series("hysteresis", 300, |t| t * t)];
    check_both((1000, 600), &["Target vs input", "input [V]"], |p| {
        xy(p, "Target vs input", "input [V]", "target [rad]", &s)
    });
}

#[test]
fn training_curves_on_a_log_axis_with_named_phases() {
    let curve = |label: &str, scale: f64| {
        Series::new(
            label,
            (1..=100).map(f64::from).collect(),
            (1..=100).map(|e| scale / f64::from(e).powi(2)).collect(),
        )
    };
    let s = vec![curve("training", 1.0), curve("validation", 2.0)];
    let phase = |label: &str, from: f64, to: f64| Band {
        label: label.into(),
        from,
        to,
    };
    // One phase too narrow for its name across it, which then stands upright.
    let phases = [
        phase("one-step", 1.0, 60.0),
        phase("horizon 50", 60.0, 62.0),
        phase("full", 62.0, 100.0),
    ];
    check_both(
        (1000, 600),
        &[
            "Training",
            "MSE [rad²]",
            "training",
            "validation",
            "one-step",
            "horizon 50",
            "full",
            "rotate(270",
        ],
        |p| training_curves(p, "Training", "MSE [rad²]", &s, &phases),
    );
}

#[test]
fn spectrum_plot() {
    let fs = 100.0;
    let u: Vec<f64> = (0..1024)
        .map(|i| (2.0 * PI * 5.0 * i as f64 / fs).sin())
        .collect();
    let y: Vec<f64> = u.iter().map(|v| 0.5 * v).collect();
    check_both(
        (1000, 600),
        &["Spectra", "frequency [Hz]", "input", "output"],
        |p| {
            spectrum(
                p,
                "Spectra",
                "amplitude [V]",
                fs,
                &[("input", &u), ("output", &y)],
            )
        },
    );
}

#[test]
fn bode_plot() {
    let freq: Vec<f64> = (0..200)
        .map(|i| 10f64.powf(-1.0 + 3.0 * i as f64 / 199.0))
        .collect();
    let response = |label: &str, pole: f64| BodeSeries {
        label: label.into(),
        magnitude_db: freq
            .iter()
            .map(|f| -10.0 * (1.0 + (f / pole).powi(2)).log10())
            .collect(),
        phase_deg: freq
            .iter()
            .map(|f| -(f / pole).atan().to_degrees())
            .collect(),
        freq_hz: freq.clone(),
        measured: false,
    };
    let r = vec![response("identified", 10.0), response("physical", 12.0)];
    check_both(
        (1000, 900),
        &[
            "Bode",
            "magnitude [dB re 1 rad/V]",
            "phase [deg]",
            "identified",
            "physical",
        ],
        |p| bode(p, "Bode", "rad/V", &r),
    );
}

#[test]
fn correlation_plot() {
    let lags: Vec<i64> = (-20..=20).collect();
    let values: Vec<f64> = lags
        .iter()
        .map(|&l| if l == 0 { 1.0 } else { 0.05 / l as f64 })
        .collect();
    check_both(
        (1000, 600),
        &[
            "Residual autocorrelation",
            "lag [samples]",
            "99 % confidence band (±0.100)",
        ],
        |p| correlation(p, "Residual autocorrelation", &lags, &values, BAND_99),
    );
}

#[test]
fn stacked_correlations() {
    let auto: Vec<i64> = (1..=20).collect();
    let cross: Vec<i64> = (-20..=20).collect();
    let values = |lags: &[i64]| {
        lags.iter()
            .map(|&l| 0.02 * (l as f64).cos())
            .collect::<Vec<_>>()
    };
    let (a, c) = (values(&auto), values(&cross));
    check_both(
        (1000, 1050),
        &["Residual tests", "autocorrelation", "cross-correlation"],
        |p| {
            correlations(
                p,
                "Residual tests",
                &[
                    ("autocorrelation", &auto, &a),
                    ("cross-correlation", &cross, &c),
                ],
                BAND_99,
            )
        },
    );
}

#[test]
fn sine_spectrum_peaks_at_its_frequency_with_its_amplitude() {
    let (fs, f0, a, n) = (200.0, 12.5, 1.7, 1600);
    let signal: Vec<f64> = (0..n)
        .map(|i| 0.3 + a * (2.0 * PI * f0 * i as f64 / fs).sin())
        .collect();
    let (freqs, amps) = amplitude_spectrum(&signal, fs);
    assert_eq!(freqs.len(), n / 2 + 1);
    let peak = (1..amps.len())
        .max_by(|&i, &j| amps[i].total_cmp(&amps[j]))
        .unwrap();
    assert!(
        (freqs[peak] - f0).abs() < 1e-9,
        "peak at {} Hz",
        freqs[peak]
    );
    assert!((amps[peak] - a).abs() < 1e-9, "amplitude {}", amps[peak]);
    assert!((amps[0] - 0.3).abs() < 1e-9, "DC {}", amps[0]);
    assert_eq!(amplitude_spectrum(&[], fs), (vec![], vec![]));
}

#[test]
fn constant_and_gappy_series_still_plot() {
    let mut gappy = series("gappy", 100, |t| t);
    gappy.y[10] = f64::NAN;
    gappy.y[20] = f64::INFINITY;
    let constant = series("constant", 100, |_| 2.0);
    check_both((1000, 600), &["gaps"], |p| {
        time_series(
            p,
            "gaps",
            "t [s]",
            "y [-]",
            &[gappy.clone(), constant.clone()],
            None,
        )
    });
}

#[test]
fn bad_input_is_an_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let s = two_series();
    let pdf = dir.path().join("plot.pdf");
    let e = time_series(&pdf, "t", "x", "y", &s, None).unwrap_err();
    assert!(matches!(e, PlotError::Format { .. }), "{e}");
    assert!(e.to_string().contains("plot.pdf"), "{e}");
    let no_ext = dir.path().join("plot");
    assert!(matches!(
        xy(&no_ext, "t", "x", "y", &s),
        Err(PlotError::Format { .. })
    ));

    let png = dir.path().join("plot.png");
    let data_err = |r: Result<(), PlotError>| match r {
        Err(e @ PlotError::Data { .. }) => assert!(e.to_string().contains("plot.png"), "{e}"),
        other => panic!("expected a data error, got {other:?}"),
    };
    data_err(time_series(&png, "t", "x", "y", &[], None));
    let empty = Series::new("empty", vec![], vec![]);
    data_err(xy(&png, "t", "x", "y", &[empty]));
    let ragged = Series::new("ragged", vec![1.0, 2.0], vec![1.0]);
    data_err(xy(&png, "t", "x", "y", &[ragged]));
    let nan = series("nan", 10, |_| f64::NAN);
    data_err(time_series(&png, "t", "x", "y", &[nan], None));
    data_err(time_series(&png, "t", "x", "y", &s, Some((100.0, 200.0))));
    data_err(time_series(&png, "t", "x", "y", &s, Some((2.0, 1.0))));
    let zeros = series("zero", 10, |_| 0.0);
    data_err(training_curves(&png, "t", "MSE", &[zeros], &[]));
    data_err(spectrum(&png, "t", "A", 0.0, &[("u", &[1.0, 2.0])]));
    data_err(spectrum(&png, "t", "A", 10.0, &[("u", &[1.0, f64::NAN])]));
    data_err(spectrum(&png, "t", "A", 10.0, &[]));
    data_err(bode(&png, "t", "rad/V", &[]));
    data_err(correlation(&png, "t", &[0, 1], &[1.0], BAND_99));
    data_err(correlation(&png, "t", &[], &[], BAND_99));
    let nan_band = ConfidenceBand {
        limit: f64::NAN,
        ..BAND_99
    };
    data_err(correlation(&png, "t", &[0], &[1.0], nan_band));
    let no_level = ConfidenceBand {
        percent: 100.0,
        ..BAND_99
    };
    data_err(correlation(&png, "t", &[0], &[1.0], no_level));
    data_err(correlations(&png, "t", &[], BAND_99));
    data_err(time_panels(&png, "t", "x", &[], None));
    data_err(time_panels(
        &png,
        "t",
        "x",
        &[("y", &s)],
        Some((100.0, 200.0)),
    ));
    // Nothing was written, not even a temporary.
    assert!(files_in(dir.path()).is_empty());

    let missing = dir.path().join("no such folder").join("plot.svg");
    let e = xy(&missing, "t", "x", "y", &s).unwrap_err();
    assert!(matches!(e, PlotError::Io { .. }), "{e}");
    assert!(e.to_string().contains("no such folder"), "{e}");
}
