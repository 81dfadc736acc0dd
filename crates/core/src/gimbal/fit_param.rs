//! The physical parameters a fit may move ([`FitParam`]): their names, how they sit in
//! [`GimbalParams`], and the exact derivatives of the linear model's matrices and rest state
//! in each, which the grey-box fit and the hybrid model share.

use super::linear::N_STATES;
use super::GimbalParams;
use crate::error::{CoreError, Result};
use serde::{Deserialize, Serialize};
use std::str::FromStr;

/// A parameter the fit may move.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FitParam {
    /// Inertia J (kg m^2), fitted as a logarithm.
    Inertia,
    /// Flex-pivot spring constant Ks (N m/rad), fitted as a logarithm.
    Spring,
    /// Viscous damping c (N m s/rad), fitted as a logarithm.
    Damping,
    /// Torque constant K (N m/A), fitted as a logarithm.
    TorqueConstant,
    /// Bias torque (N m), fitted as is: it may have either sign.
    Bias,
    /// Gyro natural frequency wn (rad/s), fitted as a logarithm.
    GyroWn,
    /// Gyro quality factor Q, fitted as a logarithm.
    GyroQ,
}

impl FitParam {
    /// Every parameter, in the order the fit keeps its free ones.
    pub const ALL: [FitParam; 7] = [
        FitParam::Inertia,
        FitParam::Spring,
        FitParam::Damping,
        FitParam::TorqueConstant,
        FitParam::Bias,
        FitParam::GyroWn,
        FitParam::GyroQ,
    ];

    /// The kebab-case name used in settings, files and messages; parsing also accepts the
    /// symbols `j`, `ks`, `c`, `k`, `wn` and `q`.
    pub fn name(self) -> &'static str {
        match self {
            FitParam::Inertia => "inertia",
            FitParam::Spring => "spring",
            FitParam::Damping => "damping",
            FitParam::TorqueConstant => "torque-constant",
            FitParam::Bias => "bias",
            FitParam::GyroWn => "gyro-wn",
            FitParam::GyroQ => "gyro-q",
        }
    }

    pub(crate) fn get(self, p: &GimbalParams) -> f64 {
        match self {
            FitParam::Inertia => p.inertia,
            FitParam::Spring => p.spring,
            FitParam::Damping => p.damping,
            FitParam::TorqueConstant => p.torque_constant,
            FitParam::Bias => p.bias_torque,
            FitParam::GyroWn => p.gyro_wn,
            FitParam::GyroQ => p.gyro_q,
        }
    }

    pub(crate) fn slot(self, p: &mut GimbalParams) -> &mut f64 {
        match self {
            FitParam::Inertia => &mut p.inertia,
            FitParam::Spring => &mut p.spring,
            FitParam::Damping => &mut p.damping,
            FitParam::TorqueConstant => &mut p.torque_constant,
            FitParam::Bias => &mut p.bias_torque,
            FitParam::GyroWn => &mut p.gyro_wn,
            FitParam::GyroQ => &mut p.gyro_q,
        }
    }

    /// The bias may have either sign and is fitted as is (N m); the rest as logarithms.
    pub(crate) fn is_log(self) -> bool {
        self != FitParam::Bias
    }

    /// `d(A, B)/d(param)` of [`super::linear::continuous`] and `d(rest state)/d(param)`,
    /// by hand from the matrices' entries (checked against differences in the tests).
    pub(crate) fn derivative(self, p: &GimbalParams) -> (([f64; 25], [f64; 10]), [f64; N_STATES]) {
        let (mut da, mut db, mut dx0) = ([0.0; 25], [0.0; 10], [0.0; N_STATES]);
        let j = p.inertia;
        let wn = p.gyro_wn;
        // Row 2 of A is (K, -Ks, -c) / J; B[2][1] = bias / J; the rest angle is bias / Ks.
        match self {
            FitParam::Inertia => {
                da[10] = -p.torque_constant / (j * j);
                da[11] = p.spring / (j * j);
                da[12] = p.damping / (j * j);
                db[5] = -p.bias_torque / (j * j);
            }
            FitParam::Spring => {
                da[11] = -1.0 / j;
                dx0[1] = -p.bias_torque / (p.spring * p.spring);
            }
            FitParam::Damping => da[12] = -1.0 / j,
            FitParam::TorqueConstant => da[10] = 1.0 / j,
            FitParam::Bias => {
                db[5] = 1.0 / j;
                dx0[1] = 1.0 / p.spring;
            }
            // Row 4 of A is (0, 0, wn^2, -wn^2, -wn / q).
            FitParam::GyroWn => {
                da[22] = 2.0 * wn;
                da[23] = -2.0 * wn;
                da[24] = -1.0 / p.gyro_q;
            }
            FitParam::GyroQ => da[24] = wn / (p.gyro_q * p.gyro_q),
        }
        ((da, db), dx0)
    }
}

impl FromStr for FitParam {
    type Err = CoreError;
    fn from_str(s: &str) -> Result<Self> {
        let s = s.trim().to_ascii_lowercase();
        let alias = match s.as_str() {
            "j" => "inertia",
            "ks" => "spring",
            "c" => "damping",
            "k" => "torque-constant",
            "wn" => "gyro-wn",
            "q" => "gyro-q",
            other => other,
        };
        FitParam::ALL
            .into_iter()
            .find(|p| p.name() == alias)
            .ok_or_else(|| {
                CoreError::setting(
                    "free",
                    format!(
                        "unknown parameter `{s}`; choose from {}",
                        FitParam::ALL.map(FitParam::name).join(", ")
                    ),
                )
            })
    }
}
