//! Can the model be trusted as a simulator? A verdict ([`Verdict`]: stable, marginal,
//! unstable) with its evidence ([`Stability`]), for every model that runs free.
//!
//! A free-run figure can look good and still mean nothing: a NARX network that simulates its
//! training record well from one initial window may diverge from the next sample's. Three
//! kinds of evidence, each cheap next to training:
//!
//! 1. **Starts** ([`Starts`]): the free run repeated from initial windows shifted by
//!    [`SHIFTS`] samples and with the initial outputs perturbed by [`PERTURBATIONS`] of the
//!    output's standard deviation, every run scored over the same samples. A stable model's
//!    fit moves by a fraction of a point; the spread is the largest fit minus the smallest.
//!    The models that start from rest (physics, hybrid) read no initial outputs: for them
//!    this evidence does not apply.
//! 2. **Linearised recursion** ([`Linearised`]): the spectral radius of the Jacobian of the
//!    model's recursion (a network's fed-back delay line, a state model's `F_x`) along its
//!    free run, at up to [`JACOBIANS`] samples: where it peaks, and on what share of the
//!    trajectory it exceeds 1 (errors grow there).
//! 3. **Test responses** ([`Response`]): free runs on standard inputs inside the training
//!    range (hold at the mean, steps to the maximum and the minimum, seeded random steps),
//!    from the initial outputs at their mean. The peak is in half-spans of the measured
//!    output about its mean; beyond [`RESPONSE_BOUND`] the response counts as unbounded.
//!
//! **Verdict.** *Unstable*: a run diverged, or the fit spread over the starts exceeds
//! [`UNSTABLE_SPREAD`] points. *Marginal*: a test response is unbounded (it does not
//! diverge, but leaves any range the model was trained on, e.g. an integrator's ramp), the
//! spread exceeds [`STABLE_SPREAD`] points, or the linearised recursion exceeds 1 on more
//! than [`SUSTAINED`] of the trajectory. *Stable* otherwise. The thresholds are stated here
//! so a reader can judge them; the numbers behind the verdict are all returned.

use crate::dataset::{Channel, Dataset};
use crate::error::{CoreError, Result};
use crate::metrics::Metrics;
use crate::model::Model;
use crate::prediction::{Mode, Prediction};
use crate::rng;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Shifts of the initial window, in samples.
pub const SHIFTS: [usize; 5] = [0, 1, 2, 5, 10];
/// Offsets of the initial outputs, in standard deviations of the measured output.
pub const PERTURBATIONS: [f64; 2] = [0.01, -0.01];
/// A fit spread over the starts up to this many points is what a stable model shows.
pub const STABLE_SPREAD: f64 = 2.0;
/// Beyond this many points the figure depends on where the simulation started.
pub const UNSTABLE_SPREAD: f64 = 10.0;
/// A test response whose peak exceeds this many half-spans of the measured output.
pub const RESPONSE_BOUND: f64 = 10.0;
/// Jacobians evaluated along the trajectory, at most (every k-th sample of long records).
pub const JACOBIANS: usize = 2000;
/// The share of the trajectory on which a growing linearised recursion counts as sustained.
pub const SUSTAINED: f64 = 0.05;

/// How far a model can be trusted as a simulator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    /// Every piece of evidence agrees: it simulates the same from any nearby start, its
    /// recursion contracts, its responses stay bounded.
    Stable,
    /// It does not diverge here, but something says it might elsewhere.
    Marginal,
    /// A run diverged, or the free-run figure depends on where the run started.
    Unstable,
}

impl fmt::Display for Verdict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Verdict::Stable => "stable",
            Verdict::Marginal => "marginal",
            Verdict::Unstable => "unstable",
        })
    }
}

/// One free run from a shifted or perturbed initial window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Start {
    /// Samples the initial window was moved by.
    pub shift: usize,
    /// Offset of the initial outputs, in standard deviations of the output.
    pub perturbation: f64,
    /// Free-run fit (%, mean over outputs) over the common scored samples; `None` where it
    /// diverged.
    pub fit_pct: Option<f64>,
    /// The sample (of the record) where the run diverged.
    pub diverged_at: Option<usize>,
}

/// The free runs from nearby starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Starts {
    /// Every run.
    pub runs: Vec<Start>,
    /// First sample of the record every run is scored from.
    pub scored_from: usize,
    /// Largest minus smallest fit, in points; `None` where a run diverged.
    pub spread_pct: Option<f64>,
}

/// The spectral radius of the linearised recursion along the free run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Linearised {
    /// The largest radius seen.
    pub max_modulus: f64,
    /// The sample where it peaks.
    pub at_sample: usize,
    /// The median radius.
    pub median_modulus: f64,
    /// Share of the evaluated samples whose radius exceeds 1.
    pub share_above_one: f64,
    /// Samples evaluated.
    pub evaluated: usize,
    /// Every how many samples.
    pub stride: usize,
}

/// The free run on one standard test input.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Response {
    /// The input, in words.
    pub input: String,
    /// Largest distance of an output from the measured output's mean, in half-spans of the
    /// measured output (1: as far as the training data went).
    pub peak: f64,
    /// Peak within [`RESPONSE_BOUND`] and no divergence.
    pub bounded: bool,
    /// The sample where the run diverged.
    pub diverged_at: Option<usize>,
}

/// The verdict and the evidence behind it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stability {
    /// Stable, marginal or unstable.
    pub verdict: Verdict,
    /// In words, what decided the verdict (for stable: what every piece of evidence said).
    pub reasons: Vec<String>,
    /// Runs from nearby starts; `None` for a model that starts from rest.
    pub starts: Option<Starts>,
    /// The linearised recursion; `None` for a network without output feedback.
    pub linearised: Option<Linearised>,
    /// The standard test responses.
    pub responses: Vec<Response>,
}

/// The stability of `model` as it simulates `ds` from the initial window `init` (with its
/// initial outputs at rest if `rest_start`, as [`Model::at_rest`]).
pub fn assess(model: &Model, ds: &Dataset, init: usize, rest_start: bool) -> Result<Stability> {
    let prepare = |d: Dataset| {
        if rest_start {
            model.at_rest(&d, init)
        } else {
            d
        }
    };
    let starts = if model.starts_at_rest() {
        None
    } else {
        Some(starts(model, ds, init, &prepare)?)
    };
    let stride = ds.len().div_ceil(JACOBIANS).max(1);
    let linearised = model
        .recursion_moduli(&prepare(ds.clone()), init, stride)?
        .and_then(|moduli| summarise(&moduli, stride));
    let responses = responses(model, ds, init)?;
    let (verdict, reasons) = judge(starts.as_ref(), linearised.as_ref(), &responses);
    Ok(Stability {
        verdict,
        reasons,
        starts,
        linearised,
        responses,
    })
}

/// Free runs from the shifted windows and, at the unshifted one, the perturbed outputs.
fn starts(
    model: &Model,
    ds: &Dataset,
    init: usize,
    prepare: &dyn Fn(Dataset) -> Dataset,
) -> Result<Starts> {
    let first = model.state_samples(init);
    let shifts: Vec<usize> = SHIFTS
        .into_iter()
        .filter(|&s| first + s + 2 <= ds.len())
        .collect();
    let scored_from = first + shifts.last().copied().unwrap_or(0);
    let runs_at = shifts
        .iter()
        .map(|&s| (s, 0.0))
        .chain(PERTURBATIONS.iter().map(|&p| (0, p)));
    let mut runs = Vec::new();
    for (shift, perturbation) in runs_at {
        let mut start = prepare(ds.slice(shift..ds.len())?);
        if perturbation != 0.0 {
            start = start.offset_start(first, perturbation);
        }
        let (fit_pct, diverged_at) = match model.predict(&start, Mode::FreeRun, init) {
            Ok(p) => (Some(fit_from(&p, ds, shift, scored_from)), None),
            Err(CoreError::Diverged { sample, .. }) => (None, Some(shift + sample)),
            Err(e) => return Err(e),
        };
        runs.push(Start {
            shift,
            perturbation,
            fit_pct,
            diverged_at,
        });
    }
    let fits: Option<Vec<f64>> = runs.iter().map(|r| r.fit_pct).collect();
    let spread_pct = fits.map(|f| {
        let (lo, hi) = f
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        hi - lo
    });
    Ok(Starts {
        runs,
        scored_from,
        spread_pct,
    })
}

/// The fit (%, mean over outputs) of a run that started `shift` samples into `ds`, over the
/// record's samples from `from`.
fn fit_from(p: &Prediction, ds: &Dataset, shift: usize, from: usize) -> f64 {
    let fits: Vec<f64> = ds
        .outputs()
        .iter()
        .zip(&p.outputs)
        .map(|(meas, out)| Metrics::compute(&meas.data[from..], &out[from - shift..]).fit_pct)
        .collect();
    fits.iter().sum::<f64>() / fits.len() as f64
}

fn summarise(moduli: &[(usize, f64)], stride: usize) -> Option<Linearised> {
    let finite: Vec<(usize, f64)> = moduli.iter().copied().filter(|m| m.1.is_finite()).collect();
    let &(at_sample, max_modulus) = finite.iter().max_by(|a, b| a.1.total_cmp(&b.1))?;
    let mut sorted: Vec<f64> = finite.iter().map(|m| m.1).collect();
    sorted.sort_by(f64::total_cmp);
    let above = sorted.iter().filter(|&&r| r > 1.0).count();
    Some(Linearised {
        max_modulus,
        at_sample,
        median_modulus: sorted[sorted.len() / 2],
        share_above_one: above as f64 / sorted.len() as f64,
        evaluated: sorted.len(),
        stride,
    })
}

/// A test input: its value on input channel `c` at sample `k`.
type Signal<'a> = Box<dyn Fn(usize, usize) -> f64 + 'a>;

/// The free runs on the standard test inputs, each as long as `ds`, from initial outputs at
/// the measured mean.
fn responses(model: &Model, ds: &Dataset, init: usize) -> Result<Vec<Response>> {
    let n = ds.len();
    let first = model.state_samples(init).min(n);
    let stats = |c: &Channel| {
        let mean = c.data.iter().sum::<f64>() / n as f64;
        let (lo, hi) = c
            .data
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        (mean, lo, hi)
    };
    let inputs: Vec<(f64, f64, f64)> = ds.inputs().iter().map(stats).collect();
    let hold = (n / 50).max(1);
    let mut rng = rng::seeded(1);
    let random: Vec<Vec<f64>> = inputs
        .iter()
        .map(|&(_, lo, hi)| {
            let mut level = lo;
            (0..n)
                .map(|k| {
                    if k % hold == 0 {
                        level = lo + (hi - lo) * rand::RngExt::random::<f64>(&mut rng);
                    }
                    level
                })
                .collect()
        })
        .collect();
    let tests: [(&str, Signal); 4] = [
        ("hold at the mean", Box::new(|c, _| inputs[c].0)),
        (
            "step to the maximum",
            Box::new(|c, k| if k < first { inputs[c].0 } else { inputs[c].2 }),
        ),
        (
            "step to the minimum",
            Box::new(|c, k| if k < first { inputs[c].0 } else { inputs[c].1 }),
        ),
        ("random steps", Box::new(|c, k| random[c][k])),
    ];
    let outputs: Vec<(f64, f64)> = ds
        .outputs()
        .iter()
        .map(|c| {
            let (mean, lo, hi) = stats(c);
            (mean, (hi - mean).max(mean - lo).max(f64::MIN_POSITIVE))
        })
        .collect();
    let mut out = Vec::new();
    for (input, signal) in &tests {
        let u = ds
            .inputs()
            .iter()
            .enumerate()
            .map(|(c, ch)| Channel::new(&ch.name, &ch.unit, (0..n).map(|k| signal(c, k)).collect()))
            .collect();
        let y = ds
            .outputs()
            .iter()
            .zip(&outputs)
            .map(|(ch, &(mean, _))| Channel::new(&ch.name, &ch.unit, vec![mean; n]))
            .collect();
        let test = Dataset::new(*input, ds.fs(), u, y)?;
        let (predicted, diverged_at) = match model.predict(&test, Mode::FreeRun, init) {
            Ok(p) => (p, None),
            Err(CoreError::Diverged { sample, partial }) => (*partial, Some(sample)),
            Err(e) => return Err(e),
        };
        let peak = predicted
            .outputs
            .iter()
            .zip(&outputs)
            .flat_map(|(ch, &(mean, half))| {
                ch[predicted.first.min(ch.len())..]
                    .iter()
                    .map(move |v| (v - mean).abs() / half)
            })
            .fold(0.0, f64::max);
        out.push(Response {
            input: input.to_string(),
            peak,
            bounded: diverged_at.is_none() && peak <= RESPONSE_BOUND,
            diverged_at,
        });
    }
    Ok(out)
}

/// The verdict by the rules of the module documentation, with the reasons in words.
fn judge(
    starts: Option<&Starts>,
    linearised: Option<&Linearised>,
    responses: &[Response],
) -> (Verdict, Vec<String>) {
    let mut unstable = Vec::new();
    let mut marginal = Vec::new();
    let mut fine = Vec::new();
    if let Some(s) = starts {
        let runs = s.runs.len();
        match s.spread_pct {
            None => {
                let d = s.runs.iter().filter(|r| r.diverged_at.is_some()).count();
                unstable.push(format!(
                    "{d} of {runs} free runs from nearby starts diverged"
                ));
            }
            Some(spread) if spread > UNSTABLE_SPREAD => unstable.push(format!(
                "the free-run fit moves by {spread:.1} points between {runs} nearby starts"
            )),
            Some(spread) if spread > STABLE_SPREAD => marginal.push(format!(
                "the free-run fit moves by {spread:.1} points between {runs} nearby starts"
            )),
            Some(spread) => fine.push(format!(
                "{runs} nearby starts agree within {spread:.2} points of fit"
            )),
        }
    }
    if let Some(l) = linearised {
        let text = format!(
            "the linearised recursion's largest modulus is {:.4} (at sample {}; above 1 on {:.1} % of the trajectory)",
            l.max_modulus,
            l.at_sample,
            100.0 * l.share_above_one
        );
        if l.share_above_one > SUSTAINED {
            marginal.push(text);
        } else {
            fine.push(text);
        }
    }
    for r in responses {
        match r.diverged_at {
            Some(n) => unstable.push(format!(
                "the response to {} diverged at sample {n}",
                r.input
            )),
            None if !r.bounded => marginal.push(format!(
                "the response to {} reaches {:.1} times the training output's half-span",
                r.input, r.peak
            )),
            None => {}
        }
    }
    if responses.iter().all(|r| r.bounded) {
        let peak = responses.iter().map(|r| r.peak).fold(0.0, f64::max);
        fine.push(format!(
            "every test response stays bounded (peak {peak:.2} half-spans)"
        ));
    }
    if !unstable.is_empty() {
        (Verdict::Unstable, unstable)
    } else if !marginal.is_empty() {
        (Verdict::Marginal, marginal)
    } else {
        (Verdict::Stable, fine)
    }
}

/// The largest eigenvalue modulus of the `n x n` row-major matrix `a`; NaN where the
/// eigenvalue solver fails.
pub(crate) fn spectral_radius(n: usize, a: &[f64]) -> f64 {
    if n == 0 {
        return 0.0;
    }
    let m = faer::Mat::from_fn(n, n, |i, j| a[i * n + j]);
    m.eigenvalues()
        .map(|ev| ev.iter().map(|z| z.norm()).fold(0.0, f64::max))
        .unwrap_or(f64::NAN)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spectral_radius_of_known_matrices() {
        // A rotation scaled by 0.9: eigenvalues 0.9 e^{+-i theta}.
        let (c, s) = (0.9 * 0.3f64.cos(), 0.9 * 0.3f64.sin());
        assert!((spectral_radius(2, &[c, -s, s, c]) - 0.9).abs() < 1e-12);
        // A companion matrix of (z - 1.1)(z - 0.5) = z^2 - 1.6 z + 0.55.
        assert!((spectral_radius(2, &[1.6, -0.55, 1.0, 0.0]) - 1.1).abs() < 1e-12);
        assert_eq!(spectral_radius(0, &[]), 0.0);
    }
}
