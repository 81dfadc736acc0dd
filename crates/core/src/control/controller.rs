//! The linear rate-loop controllers: PI, PID and lead-lag, each with an optional notch, as a
//! gain and a cascade of second-order sections. Each section is shaped in continuous time
//! and discretised by Tustin's rule prewarped at the frequency it acts at (the crossover, or
//! the notch's centre), so that its phase there is the continuous one.

use crate::error::{CoreError, Result};
use faer::c64;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// What the controller is made of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Structure {
    /// `K (s + wi) / s`.
    Pi,
    /// The PI with a filtered derivative, in series form: `K (s + wi)/s (1 + s/wz)/(1 + s/wp)`.
    Pid,
    /// A lag `(s + wl)/(s + wl/LAG_RATIO)` (finite gain at DC, no integrator) and a lead
    /// `(1 + s/wz)/(1 + s/wp)`.
    LeadLag,
}

impl Structure {
    /// Whether the structure has a lead to shape the phase at the crossover with.
    pub fn has_lead(self) -> bool {
        !matches!(self, Structure::Pi)
    }
}

/// The lag's gain at DC over its gain at high frequency.
pub const LAG_RATIO: f64 = 10.0;
/// The notch's damping of its zeros and of its poles: 20 dB deep at its centre, about as
/// wide as its centre frequency (the gyro's resonance it is meant for has Q = 10).
const NOTCH_ZETA: (f64, f64) = (0.05, 0.5);

/// A controller's shape, as it was designed: frequencies in Hz, phase in degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Shape {
    /// The corner of the integrator (PI, PID: `wi`) or of the lag (lead-lag: `wl`).
    pub corner_hz: f64,
    /// The phase the lead adds at its centre (0 without a lead).
    pub lead_deg: f64,
    /// Where the lead is centred and the sections are prewarped: the design's crossover.
    pub centre_hz: f64,
    /// A notch's centre, if there is one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub notch_hz: Option<f64>,
}

/// The lead's zero and pole (rad/s): geometric about the centre, `wp / wz` set by the phase
/// it adds there.
fn lead_corners(shape: &Shape) -> (f64, f64) {
    let sin = shape.lead_deg.to_radians().sin();
    let alpha = ((1.0 + sin) / (1.0 - sin)).sqrt();
    let wc = TAU * shape.centre_hz;
    (wc / alpha, wc * alpha)
}

/// A discrete second-order section `(b0 + b1 q + b2 q^2) / (1 + a1 q + a2 q^2)`, `q = z^-1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Section {
    b: [f64; 3],
    a: [f64; 2],
}

impl Section {
    /// Tustin's rule, prewarped at `w0` (rad/s), of `(b2 s^2 + b1 s + b0) / (a2 s^2 + a1 s +
    /// a0)` given as `[x0, x1, x2]`; a first-order section (`b2 = a2 = 0`) stays first order.
    fn tustin(num: [f64; 3], den: [f64; 3], w0: f64, fs: f64) -> Section {
        let k = w0 / (w0 / (2.0 * fs)).tan();
        let map = |p: [f64; 3]| -> [f64; 3] {
            if num[2] == 0.0 && den[2] == 0.0 {
                // s -> k (1 - q), 1 -> (1 + q): the common (1 + q) divided out.
                [p[1] * k + p[0], -p[1] * k + p[0], 0.0]
            } else {
                let (s2, s1) = (p[2] * k * k, p[1] * k);
                [s2 + s1 + p[0], -2.0 * s2 + 2.0 * p[0], s2 - s1 + p[0]]
            }
        };
        let (b, a) = (map(num), map(den));
        Section {
            b: b.map(|v| v / a[0]),
            a: [a[1] / a[0], a[2] / a[0]],
        }
    }

    fn response(&self, q: c64) -> c64 {
        let one = c64::new(1.0, 0.0);
        (q * (q * self.b[2] + self.b[1]) + self.b[0]) / (q * (q * self.a[1] + self.a[0]) + one)
    }
}

/// A linear rate-loop controller `u = C(z) e` at the loop's sample rate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ControllerSpec", into = "ControllerSpec")]
pub struct Controller {
    spec: ControllerSpec,
    sections: Vec<Section>,
}

/// The stored form of a [`Controller`]: what it was designed as.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ControllerSpec {
    /// Its structure.
    pub structure: Structure,
    /// Its shape.
    pub shape: Shape,
    /// The gain `K` (V per rad/s at the crossover's scale; see [`Structure`]).
    pub gain: f64,
    /// The sample rate (Hz) it runs at.
    pub fs: f64,
}

impl TryFrom<ControllerSpec> for Controller {
    type Error = CoreError;
    fn try_from(spec: ControllerSpec) -> Result<Self> {
        Controller::new(spec)
    }
}

impl From<Controller> for ControllerSpec {
    fn from(c: Controller) -> Self {
        c.spec
    }
}

impl Controller {
    /// The controller `spec` describes; every frequency must lie below the Nyquist frequency.
    pub fn new(spec: ControllerSpec) -> Result<Self> {
        let ControllerSpec {
            structure,
            shape,
            gain,
            fs,
        } = spec;
        let nyquist = 0.5 * fs;
        let below = |f: f64| f.is_finite() && f > 0.0 && f < nyquist;
        if !(fs.is_finite() && fs > 0.0 && gain.is_finite()) {
            return Err(CoreError::setting(
                "controller",
                "its gain must be finite and its sample rate positive",
            ));
        }
        if !(below(shape.corner_hz) && below(shape.centre_hz) && shape.notch_hz.is_none_or(below)) {
            return Err(CoreError::setting(
                "controller",
                format!(
                    "its frequencies must lie between 0 and the Nyquist frequency {nyquist} Hz"
                ),
            ));
        }
        if !(0.0..90.0).contains(&shape.lead_deg)
            || (!structure.has_lead() && shape.lead_deg != 0.0)
        {
            return Err(CoreError::setting(
                "controller",
                "its lead must lie in [0, 90) degrees, and a PI has none",
            ));
        }
        let (wc, wi) = (TAU * shape.centre_hz, TAU * shape.corner_hz);
        let mut sections = vec![match structure {
            Structure::Pi | Structure::Pid => {
                Section::tustin([wi, 1.0, 0.0], [0.0, 1.0, 0.0], wc, fs)
            }
            Structure::LeadLag => {
                Section::tustin([wi, 1.0, 0.0], [wi / LAG_RATIO, 1.0, 0.0], wc, fs)
            }
        }];
        if structure.has_lead() && shape.lead_deg > 0.0 {
            let (wz, wp) = lead_corners(&shape);
            // (1 + s/wz) / (1 + s/wp), unity gain at DC.
            sections.push(Section::tustin(
                [1.0, 1.0 / wz, 0.0],
                [1.0, 1.0 / wp, 0.0],
                wc,
                fs,
            ));
        }
        if let Some(f) = shape.notch_hz {
            let (wn, (zz, zp)) = (TAU * f, NOTCH_ZETA);
            sections.push(Section::tustin(
                [wn * wn, 2.0 * zz * wn, 1.0],
                [wn * wn, 2.0 * zp * wn, 1.0],
                wn,
                fs,
            ));
        }
        Ok(Controller { spec, sections })
    }

    /// What it was designed as.
    pub fn spec(&self) -> &ControllerSpec {
        &self.spec
    }

    /// The sample rate it runs at (Hz).
    pub fn fs(&self) -> f64 {
        self.spec.fs
    }

    /// This controller with gain `gain` (0: the loop open).
    pub fn with_gain(&self, gain: f64) -> Controller {
        Controller {
            spec: ControllerSpec { gain, ..self.spec },
            sections: self.sections.clone(),
        }
    }

    /// `C(e^(j 2 pi f / fs))`.
    pub fn response(&self, f_hz: f64) -> c64 {
        let q = c64::from_polar(1.0, -TAU * f_hz / self.spec.fs);
        self.sections
            .iter()
            .fold(c64::new(self.spec.gain, 0.0), |acc, s| acc * s.response(q))
    }

    /// The parallel-form gains `(Kp, Ki, Kd, Tf)` of the continuous controller,
    /// `Kp + Ki/s + Kd s/(1 + Tf s)`, for a PI or PID (what a control engineer tunes by).
    pub fn parallel_gains(&self) -> Option<[f64; 4]> {
        let ControllerSpec {
            structure, shape, ..
        } = self.spec;
        let k = self.spec.gain;
        let wi = TAU * shape.corner_hz;
        match structure {
            Structure::LeadLag => None,
            Structure::Pi => Some([k, k * wi, 0.0, 0.0]),
            Structure::Pid => {
                if shape.lead_deg == 0.0 {
                    return Some([k, k * wi, 0.0, 0.0]);
                }
                let (wz, wp) = lead_corners(&shape);
                let tf = 1.0 / wp;
                let ki = k * wi;
                let kp = k * (1.0 + wi / wz) - ki * tf;
                Some([kp, ki, k / wz - kp * tf, tf])
            }
        }
    }

    /// A state-space realisation `(A (n x n, row-major), B, C, D)` from the error to the
    /// output: the sections in series, each in transposed direct form II.
    pub(crate) fn state_space(&self) -> (Vec<f64>, Vec<f64>, Vec<f64>, f64) {
        let n = 2 * self.sections.len();
        let (mut a, mut b, mut c) = (vec![0.0; n * n], vec![0.0; n], vec![0.0; n]);
        // Running: the output so far is `c x + d e`.
        let mut d = 1.0;
        for (i, s) in self.sections.iter().enumerate() {
            let (r, [b0, b1, b2], [a1, a2]) = (2 * i, s.b, s.a);
            // This section's input is the cascade's output so far, `c x + d e`.
            let bs = [b1 - a1 * b0, b2 - a2 * b0];
            for k in 0..2 {
                for j in 0..r {
                    a[(r + k) * n + j] = bs[k] * c[j];
                }
                b[r + k] = bs[k] * d;
            }
            a[r * n + r] = -a1;
            a[r * n + r + 1] = 1.0;
            a[(r + 1) * n + r] = -a2;
            // Its output is `s1 + b0 (input)`.
            c.iter_mut().take(r).for_each(|v| *v *= b0);
            c[r] = 1.0;
            d *= b0;
        }
        let g = self.spec.gain;
        c.iter_mut().for_each(|v| *v *= g);
        (a, b, c, d * g)
    }
}

/// A controller running: its sections' states.
#[derive(Debug, Clone)]
pub struct ControllerState {
    controller: Controller,
    state: Vec<[f64; 2]>,
}

impl ControllerState {
    /// At rest.
    pub fn new(controller: &Controller) -> Self {
        ControllerState {
            state: vec![[0.0; 2]; controller.sections.len()],
            controller: controller.clone(),
        }
    }

    /// The controller it runs.
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The output for the error `e` of this sample.
    pub fn step(&mut self, e: f64) -> f64 {
        let mut x = e;
        for (s, st) in self.controller.sections.iter().zip(&mut self.state) {
            let y = s.b[0] * x + st[0];
            st[0] = s.b[1] * x - s.a[0] * y + st[1];
            st[1] = s.b[2] * x - s.a[1] * y;
            x = y;
        }
        self.controller.spec.gain * x
    }
}
