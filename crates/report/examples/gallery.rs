//! Draws one figure of each kind, as PNG and SVG, into a folder (default /tmp/plots-examples),
//! for looking at: `cargo run -p sysid-report --example gallery [DIR]`.

use std::f64::consts::PI;
use std::path::PathBuf;

use sysid_report::{
    bode, correlation, spectrum, time_series, training_curves, xy, Band, BodeSeries,
    ConfidenceBand, Series,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or("/tmp/plots-examples".into()),
    );
    std::fs::create_dir_all(&dir)?;
    let fs = 200.0;
    let t: Vec<f64> = (0..2000).map(|i| i as f64 / fs).collect();
    // A square-wave input and a lagging, slightly noisy second-order-ish response.
    let u: Vec<f64> = t
        .iter()
        .map(|&t| if (t * 0.4).fract() < 0.5 { 1.0 } else { -1.0 })
        .collect();
    let mut y = vec![0.0; u.len()];
    let mut v = 0.0;
    for i in 1..u.len() {
        v += (u[i - 1] - y[i - 1]) * 0.02 - v * 0.08;
        y[i] = y[i - 1] + v + 0.004 * (i as f64 * 12.9898).sin();
    }
    let model: Vec<f64> = y
        .iter()
        .enumerate()
        .map(|(i, &y)| y * 0.97 + 0.01 * (i as f64 * 0.05).cos())
        .collect();
    let line = |label: &str, x: &[f64], y: &[f64]| Series::new(label, x.to_vec(), y.to_vec());
    let series = [
        Series::measured("measured", t.clone(), y.clone()),
        line("simulated (free run)", &t, &model),
        line("input", &t, &u),
    ];
    for ext in ["png", "svg"] {
        let file = |name: &str| dir.join(format!("{name}.{ext}"));
        time_series(
            file("time_series"),
            "Gimbal pitch, validation data",
            "time [s]",
            "angle [rad]",
            &series,
            None,
        )?;
        time_series(
            file("time_series_zoom"),
            "Gimbal pitch, validation data",
            "time [s]",
            "angle [rad]",
            &series,
            Some((1.0, 2.5)),
        )?;
        // A sine sweep of the input against a lagging response draws loops.
        let sweep: Vec<f64> = t
            .iter()
            .map(|&t| (2.0 * PI * (0.2 + 0.1 * t) * t).sin())
            .collect();
        let lagged: Vec<f64> = (0..sweep.len())
            .map(|i| 0.8 * sweep[i.saturating_sub(40)] + 0.05 * (i as f64 * 0.37).sin())
            .collect();
        let static_gain: Vec<f64> = sweep.iter().map(|v| 0.8 * v).collect();
        xy(
            file("xy"),
            "Pitch angle vs motor input",
            "input [V]",
            "angle [rad]",
            &[
                line("measured", &sweep, &lagged),
                line("static gain", &sweep, &static_gain),
            ],
        )?;
        spectrum(
            file("spectrum"),
            "Amplitude spectra",
            "amplitude [V], [rad]",
            fs,
            &[("input", &u), ("measured", &y)],
        )?;
        let epochs: Vec<f64> = (0..=200).map(f64::from).collect();
        let train: Vec<f64> = epochs
            .iter()
            .map(|e| 0.5 * (-e / 20.0).exp() + 1e-4)
            .collect();
        let val: Vec<f64> = epochs
            .iter()
            .map(|e| 0.6 * (-e / 22.0).exp() + 3e-4 + 1e-6 * e * e / 40.0)
            .collect();
        training_curves(
            file("training_curves"),
            "Levenberg-Marquardt training",
            "MSE [rad²]",
            &[
                line("training", &epochs, &train),
                line("validation", &epochs, &val),
            ],
            &[
                Band {
                    label: "one-step".into(),
                    from: 0.0,
                    to: 80.0,
                },
                Band {
                    label: "free-run".into(),
                    from: 80.0,
                    to: 200.0,
                },
            ],
        )?;
        let freq: Vec<f64> = (0..300)
            .map(|i| 10f64.powf(-1.0 + 3.0 * i as f64 / 299.0))
            .collect();
        let second_order = |label: &str, fn_hz: f64, zeta: f64| {
            let (mag, ph): (Vec<f64>, Vec<f64>) = freq
                .iter()
                .map(|f| {
                    let r = f / fn_hz;
                    let (re, im) = (1.0 - r * r, 2.0 * zeta * r);
                    (
                        -10.0 * (re * re + im * im).log10(),
                        -im.atan2(re).to_degrees(),
                    )
                })
                .unzip();
            BodeSeries {
                label: label.into(),
                freq_hz: freq.clone(),
                magnitude_db: mag,
                phase_deg: ph,
                measured: false,
            }
        };
        bode(
            file("bode"),
            "Frequency response",
            "rad/V",
            &[
                second_order("identified", 4.0, 0.3),
                second_order("physical model", 4.5, 0.25),
            ],
        )?;
        let lags: Vec<i64> = (0..=40).collect();
        let acf: Vec<f64> = lags
            .iter()
            .map(|&l| {
                if l == 0 {
                    1.0
                } else {
                    0.15 * (-(l as f64) / 3.0).exp() * (l as f64).cos()
                }
            })
            .collect();
        correlation(
            file("correlation"),
            "Residual autocorrelation (free-run, validation data)",
            &lags,
            &acf,
            ConfidenceBand {
                limit: 1.96 / (2000f64).sqrt(),
                percent: 95.0,
            },
        )?;
    }
    println!("figures in {}", dir.display());
    Ok(())
}
