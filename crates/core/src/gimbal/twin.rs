//! Parameters of the nonlinear digital twin: the linear core ([`GimbalParams`]) plus each
//! nonlinearity and the sensor chain, every one with an on/off switch.
//!
//! Defaults are the thesis's values in SI; where the thesis gives no number the choice and
//! why it is plausible for a gimbal of this class is documented at the field. The twin
//! itself (integration, sensor) is in [`super::sim`].

use super::params::{GimbalParams, IN_LB};
use crate::error::{non_negative, positive, CoreError, Result};
use serde::{Deserialize, Serialize};

/// Most sub-steps per sample accepted: beyond it a typo, not resolution, is the likely cause.
pub const MAX_SUBSTEPS: usize = 100_000;

/// Everything the twin needs, in SI. Field names are the plant file's keys.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TwinParams {
    /// Sample rate the plant is meant to be driven at (Hz): the thesis's 2500 Hz loop rate.
    /// The CLI refuses input files at another rate; [`super::simulate`] takes any rate.
    pub sample_rate: f64,
    /// RK4 sub-steps per sample, used everywhere; 0 (the default) steps exponentially and
    /// sub-steps by RK4, as many as [`TwinParams::substeps_for`] chooses from the fastest
    /// dynamics, only where the supply may clip or a stop may be reached (see [`super::sim`]).
    pub substeps: usize,
    /// Amplifier, coil, motor, rigid body, pivot spring, viscous damping, gyro.
    pub gimbal: GimbalParams,
    /// Amplifier output limited to the supply.
    pub supply: Supply,
    /// Bearing friction (Dahl).
    pub friction: Dahl,
    /// Cable hysteresis torque.
    pub cable: Cable,
    /// Hard travel stops.
    pub stops: Stops,
    /// Structural mode of the gyro mount.
    pub mode: StructuralMode,
    /// Gyro noise and transport delay.
    pub sensor: Sensor,
    /// ADC quantisation and range of the measured rate.
    pub adc: Adc,
}

/// Amplifier supply saturation: `Va` is clipped to `+-voltage`.
///
/// Default 28 V: the standard aircraft DC bus a helicopter turret runs from. It leaves the
/// current loop linear up to about 2.7 A (2.8 V command), above the thesis's 0.5 V sets,
/// while the 3 V peaks of its six-sine waves and the sample-to-sample jumps of the chirp
/// briefly saturate it, as a real amplifier would.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Supply {
    /// Whether the amplifier output is clipped to the supply.
    pub enabled: bool,
    /// Supply voltage (V), positive.
    pub voltage: f64,
}

/// Dahl bearing friction (thesis ch. 1): `dT/dtheta = s (1 - T/Tc sgn(omega))^i`, so
/// `dT/dt = s omega (1 - T/Tc sgn(omega))^i`. Presliding: a spring of stiffness `s` for
/// deflections below `Tc/s`; sliding: Coulomb friction `Tc sgn(omega)`, its limit as
/// `s -> infinity`.
///
/// Defaults: `Tc` = 3e-4 N m (0.0027 in-lb), presliding range 20 urad (`s` = 15 N m/rad),
/// `i` = 1. The thesis's log decrement bounds `Tc`: a Coulomb torque shrinks the ring by
/// `4 Tc / Ks` per period, and above ~1 mN m that would visibly exceed the viscous decay it
/// measured (1.1e-3 rad per period at the 0.5 V step). Flex pivots carry this axis, so the
/// friction is that of seals and instrument bearings, tenths of a mN m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dahl {
    /// Whether the friction torque acts.
    pub enabled: bool,
    /// Coulomb friction torque `Tc` (N m), positive.
    pub coulomb_torque: f64,
    /// Rest stiffness `s` (N m/rad), positive; `Tc / s` is the presliding range (rad).
    pub stiffness: f64,
    /// Shape exponent `i`, positive; 1 is the classic Dahl model.
    pub exponent: f64,
}

/// Cable hysteresis (Bouc-Wen, n = 1): `dh/dt = k omega - k/(2H) (|omega| h + omega |h|)`.
/// Loading stiffens from `k` to zero as `|h|` nears `H`; unloading is elastic with `k`: the
/// loop of a bent cable bundle whose strands slip. The cable's linear stiffness is not
/// separate: the thesis's `Ks` was fitted to the assembled gimbal and already contains it.
///
/// Defaults: `H` = 3e-4 N m, `k` = 3 N m/rad (elastic range 1e-4 rad: a soft cable loop),
/// bounded by the log decrement as the friction is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cable {
    /// Whether the hysteresis torque acts.
    pub enabled: bool,
    /// Hysteresis torque limit `H` (N m), positive.
    pub hysteresis_torque: f64,
    /// Initial (elastic) stiffness `k` (N m/rad), positive.
    pub stiffness: f64,
}

/// Hard travel stops at `+-angle`: a one-sided spring-damper that pushes and never pulls,
/// `T = -max(0, k p + c omega)` at penetration `p > 0`.
///
/// Defaults: 0.1 rad (5.7 degrees, the thesis's "a few degrees"): a 0.5 V step peaks near
/// 0.068 rad and stays clear, a 1 V step overshoots to ~0.14 rad and hits, as the thesis
/// saw. Stiffness 1000 N m/rad (a rubber bumper, 44x the pivot), damping 13.5 N m s/rad
/// (contact damping ratio 0.5, so an impact loses most of its energy).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stops {
    /// Whether the stops act.
    pub enabled: bool,
    /// Stop angle (rad), positive; the rest angle must lie inside.
    pub angle: f64,
    /// Contact stiffness (N m/rad), positive.
    pub stiffness: f64,
    /// Contact damping (N m s/rad), non-negative.
    pub damping: f64,
}

/// One structural mode of the gyro mount, excited by the gimbal's angular acceleration:
/// `q'' + 2 zeta wm q' + wm^2 q = -domega/dt`; the gyro senses `omega + q'`.
///
/// Defaults: off; 2 kHz (12 566 rad/s; the thesis's FEA put modes in the thousands of Hz),
/// damping ratio 0.02 (bolted aluminium structure).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StructuralMode {
    /// Whether the mode is simulated (and seen by the gyro).
    pub enabled: bool,
    /// Modal natural frequency `wm` (rad/s), positive.
    pub frequency: f64,
    /// Modal damping ratio `zeta`, non-negative.
    pub damping_ratio: f64,
}

/// Gyro measurement noise and delay, applied at the samples.
///
/// Default white noise std 1e-3 rad/s: the thesis's one-step model errors near 1e-6
/// (rad/s)^2 put the noise std there. Bias drift and delay off (the thesis saw neither).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sensor {
    /// White noise standard deviation (rad/s), non-negative; 0 is off.
    pub noise_std: f64,
    /// Bias random walk (rad/s^1.5): the bias std grows as `bias_drift sqrt(t)`; 0 is off.
    pub bias_drift: f64,
    /// Transport delay of the measurement (samples), 0 or 1: `y(n)` is then the gyro at
    /// sample `n - 1` (the first sample repeats the rest value).
    pub delay_samples: usize,
}

/// ADC of the measured rate: rounding to `lsb` and clipping to `+-full_scale`.
///
/// Default 16 bits over +-10 rad/s (lsb 3.05e-4 rad/s, quantisation noise 8.8e-5 rad/s,
/// well under the sensor noise): a common gyro ADC.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Adc {
    /// Whether the measured rate is quantised and clipped.
    pub enabled: bool,
    /// Quantisation step (rad/s), positive.
    pub lsb: f64,
    /// Range limit (rad/s), positive.
    pub full_scale: f64,
}

/// A rate (rad/s) the Dahl and cable elements are resolved up to when sub-steps are chosen:
/// above the 0.8 rad/s peak of the 1 V step, the fastest motion of the thesis's tests.
pub const RESOLVED_RATE: f64 = 1.0;

/// Largest `|lambda| h` per sub-step: RK4 is stable to 2.8 and accurate well below it.
pub const LAMBDA_H: f64 = 1.0;

/// Lowest rate of the exponential steps (Hz): the thesis's 2500 Hz, where their agreement
/// with fine RK4 was shown; a slower sample rate takes several per sample.
pub const EXACT_RATE: f64 = 2500.0;

/// Steps per sample (a power of two) RK4 integrates where the exponential step does not apply:
/// a clip of the supply after a jump of the input lasts tens of microseconds, so halving
/// down to 1/32 of a sample leaves the rest of the sample exponential.
pub const FALLBACK_LEAVES: usize = 32;

/// How much finer than [`TwinParams::substeps_for`] the RK4 sub-steps are there: at the clip's
/// edges and a stop's contact the right-hand side has kinks and jumps, where RK4 falls to
/// first or second order, and those short stretches are now all RK4 is used for.
pub const FALLBACK_FINER: usize = 4;

impl Default for TwinParams {
    fn default() -> Self {
        TwinParams {
            sample_rate: 2500.0,
            substeps: 0,
            gimbal: GimbalParams::thesis_twin(),
            supply: Supply {
                enabled: true,
                voltage: 28.0,
            },
            friction: Dahl {
                enabled: true,
                coulomb_torque: 3e-4,
                stiffness: 15.0,
                exponent: 1.0,
            },
            cable: Cable {
                enabled: true,
                hysteresis_torque: 3e-4,
                stiffness: 3.0,
            },
            stops: Stops {
                enabled: true,
                angle: 0.1,
                stiffness: 1000.0,
                damping: 13.5,
            },
            mode: StructuralMode {
                enabled: false,
                frequency: 2.0 * std::f64::consts::PI * 2000.0,
                damping_ratio: 0.02,
            },
            sensor: Sensor {
                noise_std: 1e-3,
                bias_drift: 0.0,
                delay_samples: 0,
            },
            adc: Adc {
                enabled: true,
                lsb: 20.0 / 65536.0,
                full_scale: 10.0,
            },
        }
    }
}

impl TwinParams {
    /// The defaults with every nonlinearity, the noise and the delay off: a noise-free linear
    /// plant (amplifier, coil, rigid body, spring with its bias, damping, gyro).
    pub fn linear() -> Self {
        let mut p = TwinParams::default();
        p.supply.enabled = false;
        p.friction.enabled = false;
        p.cable.enabled = false;
        p.stops.enabled = false;
        p.mode.enabled = false;
        p.adc.enabled = false;
        p.sensor = Sensor {
            noise_std: 0.0,
            bias_drift: 0.0,
            delay_samples: 0,
        };
        p
    }

    /// Checks every field; the error names it as the plant file does (`gimbal.inertia`).
    pub fn validate(&self) -> Result<()> {
        self.gimbal.validate().map_err(|e| match e {
            CoreError::InvalidSetting { field, reason } => {
                CoreError::setting(format!("gimbal.{field}"), reason)
            }
            other => other,
        })?;
        positive("sample_rate", self.sample_rate)?;
        if self.substeps > MAX_SUBSTEPS {
            return Err(CoreError::setting(
                "substeps",
                format!("{} is above the limit {MAX_SUBSTEPS}", self.substeps),
            ));
        }
        if self.supply.enabled {
            positive("supply.voltage", self.supply.voltage)?;
        }
        if self.friction.enabled {
            positive("friction.coulomb_torque", self.friction.coulomb_torque)?;
            positive("friction.stiffness", self.friction.stiffness)?;
            positive("friction.exponent", self.friction.exponent)?;
        }
        if self.cable.enabled {
            positive("cable.hysteresis_torque", self.cable.hysteresis_torque)?;
            positive("cable.stiffness", self.cable.stiffness)?;
        }
        if self.stops.enabled {
            let a = positive("stops.angle", self.stops.angle)?;
            positive("stops.stiffness", self.stops.stiffness)?;
            non_negative("stops.damping", self.stops.damping)?;
            let rest = self.gimbal.rest_angle();
            if rest.abs() >= a {
                return Err(CoreError::setting(
                    "stops.angle",
                    format!("{a} rad does not contain the rest angle bias/Ks = {rest} rad"),
                ));
            }
        }
        if self.mode.enabled {
            positive("mode.frequency", self.mode.frequency)?;
            non_negative("mode.damping_ratio", self.mode.damping_ratio)?;
        }
        non_negative("sensor.noise_std", self.sensor.noise_std)?;
        non_negative("sensor.bias_drift", self.sensor.bias_drift)?;
        if self.sensor.delay_samples > 1 {
            return Err(CoreError::setting(
                "sensor.delay_samples",
                format!("must be 0 or 1, got {}", self.sensor.delay_samples),
            ));
        }
        if self.adc.enabled {
            positive("adc.lsb", self.adc.lsb)?;
            positive("adc.full_scale", self.adc.full_scale)?;
        }
        Ok(())
    }

    /// The fastest rate of the enabled dynamics (1/s): the current loop's pole
    /// `(R + G Kc)/L`, the gyro's and the mode's natural frequencies, the stop contact, and
    /// the Dahl and cable relaxation rates `s |omega| / Tc` at [`RESOLVED_RATE`].
    pub fn fastest_rate(&self) -> f64 {
        let g = &self.gimbal;
        let mut rates = vec![
            (g.resistance + g.amp_gain * g.current_scale) / g.inductance,
            g.gyro_wn,
        ];
        if self.friction.enabled {
            rates.push(self.friction.stiffness * RESOLVED_RATE / self.friction.coulomb_torque);
        }
        if self.cable.enabled {
            rates.push(self.cable.stiffness * RESOLVED_RATE / self.cable.hysteresis_torque);
        }
        if self.stops.enabled {
            rates.push((self.stops.stiffness / g.inertia).sqrt());
            rates.push(self.stops.damping / g.inertia);
        }
        if self.mode.enabled {
            rates.push(self.mode.frequency * (1.0 + 2.0 * self.mode.damping_ratio));
        }
        rates.into_iter().fold(0.0, f64::max)
    }

    /// RK4 sub-steps per sample at `fs` (Hz): `substeps` if set, else the fewest with
    /// `fastest_rate * h <= LAMBDA_H` (30 for the defaults at 2500 Hz: `lambda h` = 0.98
    /// for the 7.3e4 1/s electrical pole), used where the exponential step does not apply.
    pub fn substeps_for(&self, fs: f64) -> usize {
        if self.substeps > 0 {
            return self.substeps;
        }
        let n = (self.fastest_rate() / (fs * LAMBDA_H)).ceil();
        (n as usize).clamp(1, MAX_SUBSTEPS)
    }

    /// The input (V) at which the amplifier reaches the supply in steady state, the gimbal
    /// still: `Va = G (u - Kc I)` with `I = Va / R` gives `u = V (R + G Kc) / (G R)`. Above
    /// it the current loop clips (2.87 V for the twin's 28 V). `None` with the supply off.
    pub fn unclipped_input(&self) -> Option<f64> {
        let g = &self.gimbal;
        self.supply.enabled.then(|| {
            self.supply.voltage * (g.resistance + g.amp_gain * g.current_scale)
                / (g.amp_gain * g.resistance)
        })
    }

    /// The viscous damping plus the back-EMF damping (N m s/rad): what a log decrement of
    /// the linear twin measures.
    pub fn total_damping(&self) -> f64 {
        self.gimbal.damping + self.gimbal.back_emf_damping()
    }
}

/// The thesis's measured total damping, 0.18747 in-lb s/rad (N m s/rad).
pub const MEASURED_DAMPING: f64 = 0.18747 * IN_LB;
