//! Figures of records, models and training runs, drawn by `sysid-report` as PNG or SVG (by the
//! file's extension): what `plot` and `eval --plot` write.
//!
//! Channels without a unit are labelled as the gimbal's: inputs in V, outputs in rad/s.
//! Samples before a prediction's `first` hold measured values, not predictions, so they are
//! not drawn as the model's.

use anyhow::{bail, ensure, Result};
use std::path::Path;
use sysid_core::gimbal::GimbalParams;
use sysid_core::optim::TrialReport;
use sysid_core::validate::residual_tests;
use sysid_core::{
    empirical_tf, physics_response, Channel, Dataset, FrequencyResponse, Mode, Model, Prediction,
};
use sysid_report::{Band, BodeSeries, ConfidenceBand, Series};

/// The unit of `channels` for an axis label: theirs when they agree, `default` when none has
/// one, all of them otherwise.
fn unit(channels: &[Channel], default: &str) -> String {
    let mut units: Vec<&str> = Vec::new();
    for c in channels {
        if !c.unit.is_empty() && !units.contains(&c.unit.as_str()) {
            units.push(&c.unit);
        }
    }
    match units.as_slice() {
        [] => default.into(),
        _ => units.join(", "),
    }
}

fn input_unit(ds: &Dataset) -> String {
    unit(ds.inputs(), "V")
}

fn output_unit(ds: &Dataset) -> String {
    unit(ds.outputs(), "rad/s")
}

/// `input u [V]` for one channel (which a panel then shows without a legend), `input [V]`
/// for several.
fn axis_label(kind: &str, channels: &[Channel], unit: &str) -> String {
    match channels {
        [one] => format!("{kind} {} [{unit}]", one.name),
        _ => format!("{kind} [{unit}]"),
    }
}

/// Sample times (s).
fn times(ds: &Dataset) -> Vec<f64> {
    (0..ds.len()).map(|n| n as f64 / ds.fs()).collect()
}

fn channel_series(t: &[f64], channels: &[Channel]) -> Vec<Series> {
    channels
        .iter()
        .map(|c| Series::new(c.name.clone(), t.to_vec(), c.data.clone()))
        .collect()
}

/// The input(s) above the output(s) over time; with `zoom = Some((t0, t1))` (s) each has a
/// panel beside it showing only that window.
pub fn time_io(path: &Path, ds: &Dataset, zoom: Option<(f64, f64)>) -> Result<()> {
    let t = times(ds);
    let inputs = channel_series(&t, ds.inputs());
    let outputs = channel_series(&t, ds.outputs());
    let in_label = axis_label("input", ds.inputs(), &input_unit(ds));
    let out_label = axis_label("output", ds.outputs(), &output_unit(ds));
    sysid_report::time_panels(
        path,
        &format!("{}: input and output", ds.name()),
        "time [s]",
        &[(&in_label, &inputs), (&out_label, &outputs)],
        zoom,
    )?;
    Ok(())
}

/// Each output against each input, as the training targets the network maps from.
pub fn target_vs_input(path: &Path, ds: &Dataset) -> Result<()> {
    let several = ds.n_inputs() * ds.n_outputs() > 1;
    let series: Vec<Series> = ds
        .outputs()
        .iter()
        .flat_map(|y| {
            ds.inputs().iter().map(move |u| {
                let label = if several {
                    format!("{} vs {}", y.name, u.name)
                } else {
                    y.name.clone()
                };
                Series::new(label, u.data.clone(), y.data.clone())
            })
        })
        .collect();
    sysid_report::xy(
        path,
        &format!("{}: target vs input", ds.name()),
        &axis_label("input", ds.inputs(), &input_unit(ds)),
        &axis_label("target", ds.outputs(), &output_unit(ds)),
        &series,
    )?;
    Ok(())
}

/// Single-sided amplitude spectra of every input and output, on one log-log plot: each line
/// is in its own signal's unit, named in the legend.
pub fn spectra(path: &Path, ds: &Dataset) -> Result<()> {
    let named = |c: &Channel, default: &str| {
        let unit = if c.unit.is_empty() { default } else { &c.unit };
        format!("{} [{unit}]", c.name)
    };
    let labels: Vec<String> = ds
        .inputs()
        .iter()
        .map(|c| named(c, "V"))
        .chain(ds.outputs().iter().map(|c| named(c, "rad/s")))
        .collect();
    let signals: Vec<(&str, &[f64])> = labels
        .iter()
        .zip(ds.inputs().iter().chain(ds.outputs()))
        .map(|(l, c)| (l.as_str(), &c.data[..]))
        .collect();
    sysid_report::spectrum(
        path,
        &format!("{}: amplitude spectra", ds.name()),
        "amplitude [unit of the signal]",
        ds.fs(),
        &signals,
    )?;
    Ok(())
}

/// Training MSE (in `mse_unit`) vs epoch, log scale: a line per trial (and its validation MSE
/// where recorded) over the phases (a linear or grey-box start, the one-step fit, each
/// horizon of free-run training, the whole records), which are shaded bands on one continued
/// epoch axis. A phase's band is as long as its longest trial's, so every trial's phase
/// starts where the band does; a line breaks between phases, whose errors differ in kind.
pub fn training(path: &Path, title: &str, trials: &[TrialReport], mse_unit: &str) -> Result<()> {
    let phase_count = trials.iter().map(|t| t.phases.len()).max().unwrap_or(0);
    let mut bands = Vec::new();
    let mut start = 0.0;
    for p in 0..phase_count {
        let length = trials
            .iter()
            .filter_map(|t| t.phases.get(p)?.record.last())
            .map(|r| r.epoch)
            .max()
            .unwrap_or(0) as f64;
        let label = trials
            .iter()
            .find_map(|t| t.phases.get(p))
            .map_or(String::new(), |phase| phase.label.clone());
        bands.push(Band {
            label,
            from: start,
            to: start + length,
        });
        start += length;
    }
    let mut series = Vec::new();
    for (i, trial) in trials.iter().enumerate() {
        let name = format!("trial {} (seed {})", i + 1, trial.seed);
        let mut epochs = Vec::new();
        let (mut mse, mut val_mse) = (Vec::new(), Vec::new());
        for (phase, band) in trial.phases.iter().zip(&bands) {
            for r in &phase.record {
                epochs.push(band.from + r.epoch as f64);
                mse.push(r.mse);
                val_mse.push(r.val_mse.unwrap_or(f64::NAN));
            }
            epochs.push(band.to);
            mse.push(f64::NAN);
            val_mse.push(f64::NAN);
        }
        for (label, values) in [(name.clone(), mse), (format!("{name} validation"), val_mse)] {
            if values.iter().any(|v| v.is_finite()) {
                series.push(Series::new(label, epochs.clone(), values));
            }
        }
    }
    ensure!(!series.is_empty(), "no training epochs to plot");
    // A lone phase needs no band to tell it from others.
    if bands.len() < 2 {
        bands.clear();
    }
    sysid_report::training_curves(
        path,
        title,
        &format!("training MSE ({mse_unit})"),
        &series,
        &bands,
    )?;
    Ok(())
}

/// The measured output(s) against each model's, one panel per output; `lines` are `(label,
/// prediction on ds)` and each label should say the mode (one-step and free-run are
/// different claims).
pub fn overlay(
    path: &Path,
    title: &str,
    ds: &Dataset,
    lines: &[(&str, &Prediction)],
    zoom: Option<(f64, f64)>,
) -> Result<()> {
    for (label, pred) in lines {
        check_prediction(ds, label, pred)?;
    }
    let t = times(ds);
    let panels: Vec<(String, Vec<Series>)> = ds
        .outputs()
        .iter()
        .enumerate()
        .map(|(k, ch)| {
            let measured = Series::measured("measured", t.clone(), ch.data.clone());
            let models = lines.iter().map(|(label, pred)| {
                Series::new(
                    *label,
                    t[pred.first..].to_vec(),
                    pred.outputs[k][pred.first..].to_vec(),
                )
            });
            let unit = if ch.unit.is_empty() {
                "rad/s"
            } else {
                &ch.unit
            };
            (
                format!("output {} [{unit}]", ch.name),
                std::iter::once(measured).chain(models).collect(),
            )
        })
        .collect();
    let panels: Vec<(&str, &[Series])> = panels.iter().map(|(l, s)| (l.as_str(), &s[..])).collect();
    sysid_report::time_panels(path, title, "time [s]", &panels, zoom)?;
    Ok(())
}

/// `pred` must be a prediction over `ds`: as many outputs, each as long, `first` inside it.
fn check_prediction(ds: &Dataset, label: &str, pred: &Prediction) -> Result<()> {
    ensure!(
        pred.outputs.len() == ds.n_outputs()
            && pred.outputs.iter().all(|o| o.len() == ds.len())
            && pred.first < ds.len(),
        "the prediction '{label}' is not one over `{}` ({} output(s) of {} samples)",
        ds.name(),
        ds.n_outputs(),
        ds.len()
    );
    Ok(())
}

/// What a model contributes to a Bode diagram.
#[derive(Debug, Clone)]
pub enum ModelResponse {
    /// A physics model: its exact frequency response.
    Exact(GimbalParams),
    /// Any model's free-run output over the record, whose response is estimated from the
    /// record's input as the data's is.
    Simulated(Prediction),
}

impl ModelResponse {
    /// The exact response of a physics model, the free-run simulation of any other on
    /// `started` (the record as the model starts on it, e.g. `StartArgs::prepare`d).
    pub fn of(model: &Model, started: &Dataset, init: usize) -> sysid_core::Result<Self> {
        Ok(match model {
            Model::Physics(m) => ModelResponse::Exact(*m.params()),
            Model::Neural(_) | Model::Hybrid(_) | Model::NeuralSs(_) | Model::Equations(_) => {
                ModelResponse::Simulated(model.predict(started, Mode::FreeRun, init)?)
            }
        })
    }
}

/// Points of an exact response on the log frequency axis.
const EXACT_POINTS: usize = 400;

/// How a Bode diagram estimates and shows the responses.
#[derive(Debug, Clone, Copy, Default)]
pub struct BodeOptions {
    /// Welch segment length (samples); `None` takes [`default_segment`].
    pub segment: Option<usize>,
    /// Highest frequency drawn (Hz); `None` for the Nyquist rate. Above the band the input
    /// excites, the measured estimate is noise and its unwrapped phase wanders off by
    /// thousands of degrees, crushing the rest of the axis.
    pub max_hz: Option<f64>,
}

/// The response from input to output estimated from the record (Welch's H1, see
/// [`empirical_tf`]) against each model's: exact for a physics model, estimated the same way
/// from a simulated output otherwise. One input and one output only.
pub fn bode(
    path: &Path,
    title: &str,
    ds: &Dataset,
    models: &[(&str, ModelResponse)],
    options: BodeOptions,
) -> Result<()> {
    if let Some(f) = options.max_hz {
        ensure!(
            f.is_finite() && f > 0.0,
            "the highest frequency must be a positive number of Hz, got {f}"
        );
    }
    if ds.n_inputs() != 1 || ds.n_outputs() != 1 {
        bail!(
            "`{}` has {} input(s) and {} output(s); a Bode diagram needs one of each",
            ds.name(),
            ds.n_inputs(),
            ds.n_outputs()
        );
    }
    let seg = options.segment.unwrap_or_else(|| default_segment(ds.len()));
    let u = &ds.inputs()[0].data;
    let at = |what: &str, e: sysid_core::CoreError| anyhow::anyhow!("{what}: {e}");
    let measured = empirical_tf(u, &ds.outputs()[0].data, ds.fs(), seg)
        .map_err(|e| at(&format!("`{}`", ds.name()), e))?;
    let measured = below(measured, options.max_hz);
    ensure!(
        !measured.freq_hz.is_empty(),
        "no frequency of `{}` lies below the highest frequency asked for",
        ds.name()
    );
    let (lo, hi) = (
        measured.freq_hz[0],
        measured.freq_hz[measured.freq_hz.len() - 1],
    );
    let grid: Vec<f64> = (0..EXACT_POINTS)
        .map(|i| lo * (hi / lo).powf(i as f64 / (EXACT_POINTS - 1) as f64))
        .collect();
    // Phase is only defined modulo 360 degrees, and unwrapping an estimate through bins of
    // noise adds whole turns at random. With a physics model at hand, every estimate is
    // shown at the turn nearest that model's phase, so noise scatters about it instead.
    let reference = models.iter().find_map(|(_, r)| match r {
        ModelResponse::Exact(p) => Some(*p),
        ModelResponse::Simulated(_) => None,
    });
    let nearest_turn = |mut r: FrequencyResponse| {
        if let Some(p) = &reference {
            let exact = physics_response(p, ds.fs(), &r.freq_hz);
            for (phase, reference) in r.phase_deg.iter_mut().zip(&exact.phase_deg) {
                *phase -= 360.0 * ((*phase - reference) / 360.0).round();
            }
        }
        r
    };
    let mut lines = vec![BodeSeries {
        measured: true,
        ..bode_series("measured (H1 estimate)", nearest_turn(measured))
    }];
    for (label, response) in models {
        let r = match response {
            ModelResponse::Exact(p) => physics_response(p, ds.fs(), &grid),
            ModelResponse::Simulated(pred) => {
                check_prediction(ds, label, pred)?;
                let first = pred.first;
                let estimate = empirical_tf(&u[first..], &pred.outputs[0][first..], ds.fs(), seg)
                    .map_err(|e| at(label, e))?;
                nearest_turn(below(estimate, options.max_hz))
            }
        };
        lines.push(bode_series(label, below(r, options.max_hz)));
    }
    let gain_unit = format!("({})/{}", output_unit(ds), input_unit(ds));
    sysid_report::bode(path, title, &gain_unit, &lines)?;
    Ok(())
}

/// The response up to `max_hz`.
fn below(mut r: FrequencyResponse, max_hz: Option<f64>) -> FrequencyResponse {
    if let Some(f) = max_hz {
        let keep = r.freq_hz.partition_point(|&x| x <= f);
        r.freq_hz.truncate(keep);
        r.magnitude_db.truncate(keep);
        r.phase_deg.truncate(keep);
        if let Some(c) = &mut r.coherence {
            c.truncate(keep);
        }
    }
    r
}

/// The Welch segment for a record of `len` samples: the largest power of two up to a
/// quarter of it, so that at least seven half-overlapping segments are averaged. Not more:
/// the gimbal's resonance needs the finest frequency resolution a record allows.
pub fn default_segment(len: usize) -> usize {
    let quarter = (len / 4).max(4);
    1 << (usize::BITS - 1 - quarter.leading_zeros())
}

pub(crate) fn bode_series(label: &str, r: FrequencyResponse) -> BodeSeries {
    BodeSeries {
        label: label.into(),
        freq_hz: r.freq_hz,
        magnitude_db: r.magnitude_db,
        phase_deg: r.phase_deg,
        measured: false,
    }
}

/// The residual tests of `pred` on `ds` (validate::residual_tests, lags 1..=`max_lag`): per
/// output the residual's autocorrelation and, per input, the input-residual cross-correlation,
/// with the 99 % band.
pub fn residual_correlation(
    path: &Path,
    title: &str,
    ds: &Dataset,
    pred: &Prediction,
    max_lag: usize,
) -> Result<()> {
    check_prediction(ds, title, pred)?;
    let first = pred.first;
    let mut panels: Vec<(String, Vec<i64>, Vec<f64>)> = Vec::new();
    let mut band = 0.0;
    for (meas, e) in ds.outputs().iter().zip(pred.residuals(ds)) {
        let m = max_lag as i64;
        for (i, input) in ds.inputs().iter().enumerate() {
            let tests = residual_tests(&e, &input.data[first..], max_lag)
                .map_err(|err| anyhow::anyhow!("`{}`: {err}", ds.name()))?;
            band = tests.band;
            if i == 0 {
                panels.push((
                    format!("autocorrelation of the residual of {}", meas.name),
                    (1..=m).collect(),
                    tests.autocorr,
                ));
            }
            panels.push((
                format!(
                    "cross-correlation of input {} (lag k: u(t-k)) and the residual of {}",
                    input.name, meas.name
                ),
                (-m..=m).collect(),
                tests.crosscorr,
            ));
        }
    }
    let panels: Vec<(&str, &[i64], &[f64])> = panels
        .iter()
        .map(|(c, l, v)| (c.as_str(), &l[..], &v[..]))
        .collect();
    // residual_tests' band is the 99 % one.
    let band = ConfidenceBand {
        limit: band,
        percent: 99.0,
    };
    sysid_report::correlations(path, title, &panels, band)?;
    Ok(())
}
