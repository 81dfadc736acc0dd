//! Maximum-length pseudo-random binary sequence (not in the thesis tool): a known, nearly
//! flat spectrum (-3 dB near `0.44 fs / clock_samples`) at crest factor 1, the most power
//! for a given peak voltage.

use super::{finite, sample_count, seconds_to_samples};
use crate::error::{CoreError, Result};
use crate::rng::Rng;
use rand::RngExt;
use serde::{Deserialize, Serialize};

/// Orders accepted by [`Prbs`].
pub const PRBS_ORDERS: std::ops::RangeInclusive<u32> = 2..=20;

/// Feedback taps of a Fibonacci LFSR giving a maximum-length sequence, orders 2 to 20
/// (the usual table of primitive trinomials/pentanomials, e.g. Xilinx XAPP052).
const TAPS: [&[u32]; 19] = [
    &[2, 1],
    &[3, 2],
    &[4, 3],
    &[5, 3],
    &[6, 5],
    &[7, 6],
    &[8, 6, 5, 4],
    &[9, 5],
    &[10, 7],
    &[11, 9],
    &[12, 11, 10, 4],
    &[13, 12, 11, 8],
    &[14, 13, 12, 2],
    &[15, 14],
    &[16, 15, 13, 4],
    &[17, 14],
    &[18, 11],
    &[19, 18, 17, 14],
    &[20, 17],
];

/// An m-sequence of period `2^order - 1` bits from an LFSR with a seeded nonzero start state;
/// bit 1 gives `high`, bit 0 gives `low` (so each period has one more `high` than `low`),
/// each bit held `clock_samples` samples.
///
/// Length: `periods` whole periods, or `duration` seconds (the sequence wraps); give at most
/// one, neither means one period.
///
/// Defaults: order 10, +-0.5 V, 5 samples per bit (500 Hz bit rate at 2500 Hz), one period.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Prbs {
    /// LFSR order `n`, 2 to 20; the period is `2^n - 1` bits.
    pub order: u32,
    /// Level of a 0 bit (V), below `high`.
    pub low: f64,
    /// Level of a 1 bit (V).
    pub high: f64,
    /// Samples each bit is held, at least 1.
    pub clock_samples: usize,
    /// Number of whole periods.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub periods: Option<usize>,
    /// Length (s), instead of `periods`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub duration: Option<f64>,
}

impl Default for Prbs {
    fn default() -> Self {
        Prbs {
            order: 10,
            low: -0.5,
            high: 0.5,
            clock_samples: 5,
            periods: None,
            duration: None,
        }
    }
}

impl Prbs {
    /// Total samples.
    fn plan(&self, fs: f64) -> Result<usize> {
        if !PRBS_ORDERS.contains(&self.order) {
            return Err(CoreError::setting(
                "order",
                format!("must be in 2..=20, got {}", self.order),
            ));
        }
        finite("low", self.low)?;
        finite("high", self.high)?;
        if self.low >= self.high {
            return Err(CoreError::setting(
                "low",
                format!("{} is not below `high` = {}", self.low, self.high),
            ));
        }
        sample_count("clock_samples", self.clock_samples)?;
        match (self.periods, self.duration) {
            (Some(_), Some(_)) => Err(CoreError::setting(
                "periods",
                "give either `periods` or `duration`, not both",
            )),
            (None, Some(d)) => seconds_to_samples("duration", d, fs),
            (p, None) => {
                let periods = sample_count("periods", p.unwrap_or(1))?;
                let n = ((1usize << self.order) - 1)
                    .checked_mul(self.clock_samples)
                    .and_then(|v| v.checked_mul(periods))
                    .unwrap_or(usize::MAX);
                sample_count("periods", n)
            }
        }
    }

    pub(super) fn samples(&self, fs: f64) -> Result<usize> {
        self.plan(fs)
    }

    pub(super) fn generate(&self, fs: f64, rng: &mut Rng) -> Result<Vec<f64>> {
        let n = self.plan(fs)?;
        let order = self.order;
        let taps = TAPS[(order - 2) as usize];
        let mask = (1u32 << order) - 1;
        let mut state = rng.random_range(1..=mask);
        let mut x = Vec::with_capacity(n);
        while x.len() < n {
            let level = if state & 1 == 1 { self.high } else { self.low };
            let feedback = taps.iter().fold(0, |acc, &t| acc ^ (state >> (order - t)));
            state = (state >> 1) | ((feedback & 1) << (order - 1));
            x.extend(std::iter::repeat_n(
                level,
                self.clock_samples.min(n - x.len()),
            ));
        }
        Ok(x)
    }
}
