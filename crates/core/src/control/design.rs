//! Placing a controller on a plant: at a crossover with a phase margin, at the highest
//! crossover that keeps both margins, or (`optimise`) at the crossover and integrator corner
//! that reject the disturbance best while keeping them.

use super::controller::{Controller, ControllerSpec, Shape, Structure, LAG_RATIO};
use super::plant::DesignPlant;
use super::{margins_of, Margins};
use crate::error::{CoreError, Result};
use faer::c64;
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};

/// Whether the controller has a notch, and where.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Notch {
    /// None.
    #[default]
    None,
    /// At the plant's most prominent resonance above the crossover the design reaches
    /// without one (the gyro's, on the gimbal).
    Auto,
    /// At this frequency (Hz).
    At(f64),
}

/// What the design is asked for.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DesignSpec {
    /// The controller's structure.
    pub structure: Structure,
    /// The crossover (Hz); `None` searches the highest that keeps both margins.
    pub crossover_hz: Option<f64>,
    /// Without a crossover: search the crossover and the integrator's corner for the most
    /// disturbance rejection (the mean of `|S|` in dB at [`REJECTION_HZ`] below Nyquist)
    /// instead of the highest crossover.
    pub optimise: bool,
    /// Phase margin (degrees).
    pub phase_margin_deg: f64,
    /// Gain margin (dB).
    pub gain_margin_db: f64,
    /// A notch.
    pub notch: Notch,
}

impl Default for DesignSpec {
    fn default() -> Self {
        DesignSpec {
            structure: Structure::Pi,
            crossover_hz: None,
            optimise: false,
            phase_margin_deg: 45.0,
            gain_margin_db: 6.0,
            notch: Notch::None,
        }
    }
}

/// A designed controller and what the plant predicts of its loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Design {
    /// The controller.
    pub controller: Controller,
    /// The largest modulus of the closed loop's poles on the plant, but for the one at
    /// `z = 1`: below 1 where the loop is stable (margins alone do not say so where the gain
    /// stays above 1 to Nyquist). `None` for a plant known by its response only, whose
    /// stability rests on the margins (the gimbal is stable in open loop).
    pub pole_radius: Option<f64>,
    /// The loop's margins on the plant.
    pub margins: Margins,
    /// Where the closed loop `|T| = |L / (1 + L)|` first falls 3 dB below its low-frequency
    /// value (Hz).
    pub bandwidth_hz: f64,
    /// `(f, |S| dB)`: the disturbance rejection `S = 1 / (1 + L)` at [`REJECTION_HZ`].
    pub rejection_db: Vec<(f64, f64)>,
}

/// The frequencies `Design::rejection_db` reports: the helicopter's lines and broadband.
pub const REJECTION_HZ: [f64; 6] = [1.0, 5.5, 10.0, 22.0, 44.0, 80.0];
/// The crossover over the integrator's corner (lead structures, and the lag's zero) unless
/// `optimise` searches it among [`CORNER_RATIOS`].
const CORNER_RATIO: f64 = 5.0;
const CORNER_RATIOS: [f64; 5] = [2.0, 3.0, 5.0, 8.0, 13.0];
/// The most phase a lead adds.
const MAX_LEAD_DEG: f64 = 70.0;
/// Crossovers searched, log-spaced from 0.5 Hz to Nyquist.
const CROSSOVERS: usize = 400;

/// The plant on the grid the margins are read over.
struct Grid {
    f: Vec<f64>,
    g: Vec<c64>,
}

impl Grid {
    fn of(plant: &dyn DesignPlant) -> Grid {
        let (lo, hi, points) = (0.05, 0.499 * plant.fs(), 4000);
        let f: Vec<f64> = (0..points)
            .map(|i| lo * (hi / lo).powf(i as f64 / (points - 1) as f64))
            .collect();
        let g = f.iter().map(|&f| plant.response(f)).collect();
        Grid { f, g }
    }
}

/// The controller of `structure` at path position `p` in `[0, 2]`, unit gain, its phase at
/// `fc` falling as `p` grows: on `[0, 1)` a lead from [`MAX_LEAD_DEG`] to none with the
/// corner at `fc / ratio`; on `[1, 2]` no lead and the corner rising to `10 fc` (a PI
/// starts at `fc / 1000`), or for a lag to `fc sqrt(LAG_RATIO)`, where its phase at `fc` is
/// the most it lags.
fn shaped(
    structure: Structure,
    fc: f64,
    ratio: f64,
    notch_hz: Option<f64>,
    fs: f64,
    p: f64,
) -> Option<Controller> {
    let lead = structure.has_lead();
    let start = if lead { fc / ratio } else { fc * 1e-3 };
    let end = match structure {
        Structure::LeadLag => fc * LAG_RATIO.sqrt(),
        Structure::Pi | Structure::Pid => 10.0 * fc,
    };
    let (lead_deg, corner_hz) = if p < 1.0 {
        (MAX_LEAD_DEG * (1.0 - p), fc / ratio)
    } else {
        (0.0, start * (end / start).powf(p - 1.0))
    };
    Controller::new(ControllerSpec {
        structure,
        shape: Shape {
            corner_hz,
            lead_deg,
            centre_hz: fc,
            notch_hz,
        },
        gain: 1.0,
        fs,
    })
    .ok()
}

/// The controller crossing at `fc` with phase margin `pm` on `g_fc = G(fc)`, or `None` where
/// the structure cannot reach that phase there.
fn place(
    g_fc: c64,
    structure: Structure,
    fc: f64,
    pm: f64,
    ratio: f64,
    notch_hz: Option<f64>,
    fs: f64,
) -> Option<Controller> {
    let want = (-180.0 + pm).to_radians();
    let unwrap = |mut v: f64| {
        while v > want + PI {
            v -= TAU;
        }
        while v < want - PI {
            v += TAU;
        }
        v
    };
    let phase = |p: f64| {
        shaped(structure, fc, ratio, notch_hz, fs, p).map(|c| unwrap((g_fc * c.response(fc)).arg()))
    };
    let mut lo = if structure.has_lead() { 0.0 } else { 1.0 };
    let mut hi = 2.0;
    if phase(lo)? < want {
        return None;
    }
    if phase(hi)? > want {
        lo = hi;
    } else {
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if phase(mid)? > want {
                lo = mid;
            } else {
                hi = mid;
            }
        }
    }
    let unit = shaped(structure, fc, ratio, notch_hz, fs, lo)?;
    let gain = 1.0 / (g_fc * unit.response(fc)).norm();
    gain.is_finite().then(|| unit.with_gain(gain))
}

/// The loop's figures for `controller` on `plant`.
pub fn predict(plant: &dyn DesignPlant, controller: &Controller) -> Design {
    predict_on(&Grid::of(plant), plant, controller)
}

fn predict_on(grid: &Grid, plant: &dyn DesignPlant, controller: &Controller) -> Design {
    let l: Vec<c64> = grid
        .f
        .iter()
        .zip(&grid.g)
        .map(|(&f, g)| controller.response(f) * g)
        .collect();
    let margins = margins_of(&grid.f, &l);
    let one = c64::new(1.0, 0.0);
    let closed = |lf: c64| (lf / (lf + one)).norm();
    let low = closed(l[0]);
    let bandwidth_hz = grid
        .f
        .iter()
        .zip(&l)
        .find(|(_, &lf)| closed(lf) < low / 2f64.sqrt())
        .map_or(grid.f[grid.f.len() - 1], |(&f, _)| f);
    let rejection_db = REJECTION_HZ
        .iter()
        .filter(|&&f| f < 0.5 * plant.fs())
        .map(|&f| {
            let lf = controller.response(f) * plant.response(f);
            (f, -20.0 * (lf + one).norm().log10())
        })
        .collect();
    Design {
        controller: controller.clone(),
        pole_radius: plant.closed_loop_radius(controller),
        margins,
        bandwidth_hz,
        rejection_db,
    }
}

/// Whether the loop is stable on the plant (where its poles are known).
fn stable(d: &Design) -> bool {
    d.pole_radius.is_none_or(|r| r < 1.0)
}

/// The most prominent peak of `|G|` between `above` Hz and 0.45 of the sample rate: its
/// height over the lowest `|G|` between `above` and it, at least 3 dB.
fn resonance_above(grid: &Grid, above: f64, fs: f64) -> Option<f64> {
    let db: Vec<(f64, f64)> = grid
        .f
        .iter()
        .zip(&grid.g)
        .filter(|(&f, _)| f > above && f < 0.45 * fs)
        .map(|(&f, g)| (f, 20.0 * g.norm().log10()))
        .collect();
    let mut best: Option<(f64, f64)> = None;
    let mut valley = f64::INFINITY;
    for i in 1..db.len().saturating_sub(1) {
        valley = valley.min(db[i].1);
        if db[i].1 > db[i - 1].1 && db[i].1 >= db[i + 1].1 {
            let prominence = db[i].1 - valley;
            if prominence >= 3.0 && best.is_none_or(|(_, p)| prominence > p) {
                best = Some((db[i].0, prominence));
            }
        }
    }
    best.map(|(f, _)| f)
}

/// Designs the controller on `plant` for `spec`.
pub fn design(plant: &dyn DesignPlant, spec: &DesignSpec) -> Result<Design> {
    if !(spec.phase_margin_deg > 0.0 && spec.phase_margin_deg < 90.0) {
        return Err(CoreError::setting(
            "phase-margin",
            "must lie in (0, 90) degrees",
        ));
    }
    if !(spec.gain_margin_db.is_finite() && spec.gain_margin_db > 0.0) {
        return Err(CoreError::setting(
            "gain-margin",
            "must be a positive number of dB",
        ));
    }
    let fs = plant.fs();
    let nyquist = 0.5 * fs;
    let grid = Grid::of(plant);
    let notch_hz = match spec.notch {
        Notch::None => None,
        Notch::At(f) if f > 0.0 && f < nyquist => Some(f),
        Notch::At(f) => {
            return Err(CoreError::setting(
                "notch",
                format!("{f} Hz: must lie between 0 and the Nyquist frequency {nyquist} Hz"),
            ))
        }
        Notch::Auto => {
            let plain = design(
                plant,
                &DesignSpec {
                    notch: Notch::None,
                    ..*spec
                },
            )?;
            let above = plain.margins.crossover_hz;
            Some(resonance_above(&grid, above, fs).ok_or_else(|| {
                CoreError::setting(
                    "notch",
                    format!(
                        "the plant has no resonance above the {above:.2} Hz crossover to notch"
                    ),
                )
            })?)
        }
    };
    let name = format!("{:?}", spec.structure).to_lowercase();
    if let Some(fc) = spec.crossover_hz {
        if !(fc > 0.0 && fc < nyquist) {
            return Err(CoreError::setting(
                "crossover",
                format!("must lie between 0 and the Nyquist frequency {nyquist} Hz"),
            ));
        }
        let c = place(
            plant.response(fc),
            spec.structure,
            fc,
            spec.phase_margin_deg,
            CORNER_RATIO,
            notch_hz,
            fs,
        )
        .ok_or_else(|| {
            CoreError::setting(
                "crossover",
                format!(
                    "at {fc} Hz the plant's phase leaves no room for a {} degree margin with a {name} controller; choose a lower crossover",
                    spec.phase_margin_deg
                ),
            )
        })?;
        let d = predict_on(&grid, plant, &c);
        if !stable(&d) {
            return Err(CoreError::setting(
                "crossover",
                format!(
                    "a {name} controller crossing at {fc} Hz makes the loop unstable on this model (a closed-loop pole of modulus {:.4}); choose a lower crossover",
                    d.pole_radius.unwrap_or(f64::NAN)
                ),
            ));
        }
        return Ok(d);
    }
    let ratios: &[f64] = if spec.optimise {
        &CORNER_RATIOS
    } else {
        &[CORNER_RATIO]
    };
    let score = |d: &Design| {
        if spec.optimise {
            let r = &d.rejection_db;
            -r.iter().map(|(_, db)| db).sum::<f64>() / r.len() as f64
        } else {
            d.margins.crossover_hz
        }
    };
    let mut best: Option<(f64, Design)> = None;
    for &ratio in ratios {
        for i in 0..CROSSOVERS {
            let fc = 0.5 * (nyquist / 0.5).powf(i as f64 / (CROSSOVERS - 1) as f64);
            let Some(c) = place(
                plant.response(fc),
                spec.structure,
                fc,
                spec.phase_margin_deg,
                ratio,
                notch_hz,
                fs,
            ) else {
                continue;
            };
            let d = predict_on(&grid, plant, &c);
            let ok = stable(&d)
                && d.margins.crossover_hz.is_finite()
                && d.margins.phase_margin_deg >= spec.phase_margin_deg - 0.5
                && d.margins.gain_margin_db >= spec.gain_margin_db;
            if ok && best.as_ref().is_none_or(|(s, _)| score(&d) > *s) {
                best = Some((score(&d), d));
            }
        }
    }
    best.map(|(_, d)| d).ok_or_else(|| {
        CoreError::setting(
            "crossover",
            format!("no crossover keeps both margins with a {name} controller on this model"),
        )
    })
}
