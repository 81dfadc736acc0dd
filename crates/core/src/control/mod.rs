//! The rate loop's controller, designed on a model and judged in closed loop on the twin.
//!
//! A model is linearised at rest ([`Plant::of`]): the physics model and the hybrid by their
//! exact Jacobians, a neural state-space model at the fixed point of its state equation, a
//! network by its Jacobian at the rest its free run settles at ([`narx_plant`]); or it is
//! known by its simulated frequency response ([`FrequencyData`]). The loop is the one the
//! electronics close at the sample rate: `u(n) = C(e(n))` with `e = r - y`, held over the
//! sample, so the loop gain is `L(z) = C(z) G(z)` with `G` the zero-order-hold model (its
//! one-sample delay from input to gyro is inside `G`).
//!
//! [`design`] places a PI, PID or lead-lag controller ([`Controller`]), with an optional
//! notch, at a crossover with a phase margin, or searches the crossover that keeps both
//! margins; [`margins`] reads the margins off any loop gain. [`closed_loop`] runs any
//! [`Regulator`] (a linear controller, or a model predictive one) on the
//! twin.

mod controller;
mod design;
mod mpc;
mod plant;
mod simulate;

pub use controller::{Controller, ControllerSpec, ControllerState, Shape, Structure, LAG_RATIO};
pub use design::{design, predict, Design, DesignSpec, Notch, REJECTION_HZ};
pub use mpc::{ModelMpc, Mpc, MpcSettings, DISTURBANCE_LEAK_HZ, MAX_HORIZON, MAX_MOVES};
pub use plant::{narx_plant, DesignPlant, FrequencyData, Plant};
pub use simulate::{closed_loop, line_of_sight, measured_margins, LoopRun, LoopSpec, Regulator};

use faer::c64;
use serde::{Deserialize, Serialize};

/// What a loop gain's stability margins are.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Margins {
    /// The (highest) gain crossover, `|L| = 1` (Hz).
    pub crossover_hz: f64,
    /// `180 + arg L` there (degrees), the least over all gain crossovers; where `|L|` rises
    /// through 1 (a loop without an integrator, below its crossover), the least change of
    /// phase that would put `L` on -1.
    pub phase_margin_deg: f64,
    /// `-20 log10 |L|` where `arg L = -180` (dB), the least over those crossings; infinite
    /// where the phase never crosses below the Nyquist frequency.
    pub gain_margin_db: f64,
    /// Where that phase crossing is (Hz); `None` without one.
    pub phase_crossover_hz: Option<f64>,
}

/// The margins of the loop gain `l` (complex, of the frequency in Hz) over a log grid of
/// `points` from `lo` to `hi` Hz, crossings interpolated linearly in log frequency.
pub fn margins(l: &dyn Fn(f64) -> c64, lo: f64, hi: f64, points: usize) -> Margins {
    let f: Vec<f64> = (0..points)
        .map(|i| lo * (hi / lo).powf(i as f64 / (points - 1) as f64))
        .collect();
    let values: Vec<c64> = f.iter().map(|&f| l(f)).collect();
    margins_of(&f, &values)
}

/// [`margins`] of a loop gain known at frequencies `f` (ascending).
pub fn margins_of(f: &[f64], l: &[c64]) -> Margins {
    let mag: Vec<f64> = l.iter().map(|v| 20.0 * v.norm().log10()).collect();
    let phase = crate::freq::unwrapped_deg(l);
    let at = |i: usize, t: f64, v: &[f64]| v[i] + t * (v[i + 1] - v[i]);
    let log_f = |i: usize, t: f64| (f[i].ln() + t * (f[i + 1].ln() - f[i].ln())).exp();
    let (mut crossover, mut pm) = (f64::NAN, f64::INFINITY);
    let (mut gm, mut phase_crossover) = (f64::INFINITY, None);
    for i in 0..f.len() - 1 {
        if (mag[i] > 0.0) != (mag[i + 1] > 0.0) {
            let t = mag[i] / (mag[i] - mag[i + 1]);
            let phase = at(i, t, &phase);
            let margin = if mag[i] > 0.0 {
                // Falling through 1: the lag that would put L on -1.
                let m = (phase + 180.0).rem_euclid(360.0);
                if m > 180.0 {
                    m - 360.0
                } else {
                    m
                }
            } else {
                // Rising through 1 (below the crossover of a loop without an integrator on
                // a plant with no gain at DC): the least phase change that would.
                180.0 - ((phase + 180.0).rem_euclid(360.0) - 180.0).abs()
            };
            pm = pm.min(margin);
            crossover = log_f(i, t);
        }
        // arg L crossing -180 (mod 360) where |L| < 1.
        let (a, b) = (phase[i] + 180.0, phase[i + 1] + 180.0);
        let k = (a / 360.0).floor();
        let (a, b) = (a - 360.0 * k, b - 360.0 * k);
        if (a > 0.0) != (b > 0.0) || (b >= 360.0) {
            let edge = if b >= 360.0 { 360.0 } else { 0.0 };
            let t = (a - edge) / (a - b);
            let g = -at(i, t, &mag);
            if g > 0.0 && g < gm {
                gm = g;
                phase_crossover = Some(log_f(i, t));
            }
        }
    }
    Margins {
        crossover_hz: crossover,
        phase_margin_deg: pm,
        gain_margin_db: gm,
        phase_crossover_hz: phase_crossover,
    }
}
