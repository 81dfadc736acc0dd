//! The error type of the numerical core.

use crate::prediction::Prediction;
use thiserror::Error;

/// Everything that can go wrong in the core: bad settings, bad data, numerical failure.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CoreError {
    /// A setting is out of its domain; `field` names it as the user wrote it.
    #[error("invalid setting `{field}`: {reason}")]
    InvalidSetting {
        /// The setting's name, e.g. `fs` or `hidden`.
        field: String,
        /// Why the value is refused.
        reason: String,
    },
    /// The data cannot serve the request (too short, mismatched, non-finite).
    #[error("invalid data: {0}")]
    InvalidData(String),
    /// A computation produced a non-finite value or failed to converge.
    #[error("numerical failure: {0}")]
    Numerical(String),
    /// A simulation left the bounds of any region the model knows (non-finite, or far
    /// outside the training range) at `sample`. `partial` holds the prediction up to that
    /// sample (every channel `sample` long), so a caller can still show how it got there.
    #[error("the simulation diverged at sample {sample}: its output or state left the bounds of the training range")]
    Diverged {
        /// The first sample that could not be predicted (an index into the record).
        sample: usize,
        /// The prediction over samples `0..sample`.
        partial: Box<Prediction>,
    },
}

impl CoreError {
    /// Shorthand for [`CoreError::InvalidSetting`].
    pub fn setting(field: impl Into<String>, reason: impl Into<String>) -> Self {
        CoreError::InvalidSetting {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

/// The result of every fallible function of the core.
pub type Result<T> = std::result::Result<T, CoreError>;

/// `v` if finite and above zero, else an error naming `field`.
pub(crate) fn positive(field: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(CoreError::setting(
            field,
            format!("must be finite and positive, got {v}"),
        ))
    }
}

/// `v` if finite and not below zero, else an error naming `field`.
pub(crate) fn non_negative(field: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(CoreError::setting(
            field,
            format!("must be finite and non-negative, got {v}"),
        ))
    }
}
