//! Physical parameters of the inner azimuth gimbal, in SI units.
//!
//! Defaults are the thesis's computed values (THESIS.md section 1) converted to SI; where the
//! thesis gives no number the choice is documented at the field.

use crate::error::{CoreError, Result};
use serde::{Deserialize, Serialize};

/// One inch-pound in newton-metres.
pub const IN_LB: f64 = 0.112_985;

/// The linear core every model of the gimbal shares: amplifier, motor, rigid body, flex
/// pivot, damping and gyro. The nonlinear twin adds its effects on top of these.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GimbalParams {
    /// Amplifier open-loop gain G (V/V).
    pub amp_gain: f64,
    /// Current scale factor Kc (V/A).
    pub current_scale: f64,
    /// Coil inductance L (H).
    pub inductance: f64,
    /// Coil resistance R (ohm).
    pub resistance: f64,
    /// Back-EMF constant Ke (V s/rad).
    pub back_emf: f64,
    /// Torque constant K (N m/A).
    pub torque_constant: f64,
    /// Inertia J (kg m^2).
    pub inertia: f64,
    /// Flex-pivot spring constant Ks (N m/rad).
    pub spring: f64,
    /// Bias torque at zero angle (N m): static imbalance (thesis: -0.53 in-lb).
    pub bias_torque: f64,
    /// Viscous damping c (N m s/rad).
    pub damping: f64,
    /// Gyro natural frequency wn (rad/s).
    pub gyro_wn: f64,
    /// Gyro quality factor Q.
    pub gyro_q: f64,
}

/// The amplifier gain the thesis does not state (its value was in a figure). 300 V/V makes
/// the closed current loop's DC gain `G / (R + G Kc)` = 0.967 A/V, which turns the thesis's
/// ideal 0.0352 rad steady state of a 0.5 V step into the 0.034 rad it measured, and puts the
/// current loop's pole at `(R + G Kc) / L` = 7.3e4 rad/s (11.7 kHz), typical of an analog
/// current amplifier.
pub const DEFAULT_AMP_GAIN: f64 = 300.0;

impl GimbalParams {
    /// The thesis's computed values (ch. 5): J from the 0.56 s period, c from the log
    /// decrement, Ks from the torque-angle fit, K from the steady state.
    pub fn thesis_computed() -> Self {
        GimbalParams {
            amp_gain: DEFAULT_AMP_GAIN,
            current_scale: 1.0,
            inductance: 4.23e-3,
            resistance: 10.1,
            back_emf: 1.615,
            torque_constant: 14.29 * IN_LB,
            inertia: 1.6125 * IN_LB,
            spring: 203.0 * IN_LB,
            bias_torque: -0.53 * IN_LB,
            damping: 0.18747 * IN_LB,
            gyro_wn: 628.0,
            gyro_q: 10.0,
        }
    }

    /// The thesis's hand-tuned values: J = 2 in-lb s^2, Ks = 230 in-lb/rad, c = 0.85
    /// in-lb s/rad, the rest as computed.
    pub fn thesis_hand_tuned() -> Self {
        GimbalParams {
            inertia: 2.0 * IN_LB,
            spring: 230.0 * IN_LB,
            damping: 0.85 * IN_LB,
            ..GimbalParams::thesis_computed()
        }
    }

    /// The thesis's computed values as the digital twin uses them: the measured total damping
    /// (log decrement of the real step response) already contains the back-EMF damping of the
    /// finite-gain current loop, so the viscous part is the measured 0.18747 in-lb s/rad
    /// (0.02118 N m s/rad) minus [`Self::back_emf_damping`] (0.00839 N m s/rad at G = 300),
    /// 0.01279 N m s/rad. The total, and so the ring-down, stays the thesis's.
    pub fn thesis_twin() -> Self {
        let p = GimbalParams::thesis_computed();
        GimbalParams {
            damping: p.damping - p.back_emf_damping(),
            ..p
        }
    }

    /// Checks every field is finite and in its physical domain; the error names the field.
    /// Inertia, inductance, spring and gyro wn, Q must be positive (a zero spring has no rest
    /// angle under the bias torque); gains, resistance and damping non-negative.
    pub fn validate(&self) -> Result<()> {
        let positive = [
            ("inertia", self.inertia),
            ("inductance", self.inductance),
            ("spring", self.spring),
            ("gyro_wn", self.gyro_wn),
            ("gyro_q", self.gyro_q),
        ];
        let non_negative = [
            ("amp_gain", self.amp_gain),
            ("current_scale", self.current_scale),
            ("resistance", self.resistance),
            ("back_emf", self.back_emf),
            ("torque_constant", self.torque_constant),
            ("damping", self.damping),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(CoreError::setting(
                    field,
                    format!("must be positive, got {v}"),
                ));
            }
        }
        for (field, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(CoreError::setting(
                    field,
                    format!("must be non-negative, got {v}"),
                ));
            }
        }
        if !self.bias_torque.is_finite() {
            return Err(CoreError::setting("bias_torque", "must be finite"));
        }
        Ok(())
    }

    /// Rest angle under the bias torque, `bias / Ks` (rad): where the spring balances it.
    pub fn rest_angle(&self) -> f64 {
        self.bias_torque / self.spring
    }

    /// Damping the current loop adds through the back-EMF, `K Ke / (R + G Kc)` (N m s/rad):
    /// a finite-gain amplifier lets the back-EMF lower the current in proportion to the rate.
    pub fn back_emf_damping(&self) -> f64 {
        self.torque_constant * self.back_emf
            / (self.resistance + self.amp_gain * self.current_scale)
    }

    /// Static current per input volt, `G / (R + G Kc)` (A/V).
    pub fn current_gain(&self) -> f64 {
        self.amp_gain / (self.resistance + self.amp_gain * self.current_scale)
    }

    /// Undamped natural frequency of the gimbal, `sqrt(Ks / J)` (rad/s).
    pub fn natural_frequency(&self) -> f64 {
        (self.spring / self.inertia).sqrt()
    }

    /// Damping ratio of the mechanical mode with the back-EMF damping included.
    pub fn damping_ratio(&self) -> f64 {
        (self.damping + self.back_emf_damping()) / (2.0 * (self.spring * self.inertia).sqrt())
    }

    /// Static gain from input voltage to angle, `K G / ((R + G Kc) Ks)` (rad/V).
    pub fn static_angle_gain(&self) -> f64 {
        self.torque_constant * self.current_gain() / self.spring
    }
}

impl Default for GimbalParams {
    fn default() -> Self {
        GimbalParams::thesis_computed()
    }
}
