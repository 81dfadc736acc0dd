//! Plots of gimbal-sysid as PNG or SVG files.
//!
//! Plain data in, one file out. The file extension picks the format (`.png` or `.svg`); every
//! plot is drawn as SVG, and a PNG is that SVG rendered by resvg (anti-aliased), so both show
//! the same figure. The file is written to a temporary beside its destination and renamed into
//! place, so a reader never sees half a plot. Text uses a bundled DejaVu Sans (ab_glyph
//! measures it for the layout, resvg draws it), so no system font or fontconfig is needed.
//!
//! Axis ranges ignore non-finite values (and non-positive ones on log axes), which draw as gaps.

mod axis;
mod bode;
mod correlation;
mod document;
mod legend;
mod lines;
mod render;
mod spectrum;

use std::path::PathBuf;

pub use bode::bode;
pub use correlation::{correlation, correlations};
pub use document::{Block, Document, Figure, Table};
pub use lines::{spectrum, time_panels, time_series, training_curves, xy};
pub use spectrum::amplitude_spectrum;

/// One named line: `y[i]` drawn at `x[i]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub label: String,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    /// A measured record, which the other lines are compared with: drawn first, under them,
    /// in a neutral dark colour (the palette's colours are for models).
    pub measured: bool,
}

impl Series {
    /// A line in a colour of its own.
    pub fn new(label: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Self {
        Series {
            label: label.into(),
            x,
            y,
            measured: false,
        }
    }

    /// A measured record, drawn under the models in a neutral dark colour.
    pub fn measured(label: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Self {
        Series {
            measured: true,
            ..Series::new(label, x, y)
        }
    }
}

/// A stretch `from..to` of a plot's x axis, shaded and named at the top by `label` (when
/// not empty): e.g. one phase of a training.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    pub label: String,
    pub from: f64,
    pub to: f64,
}

/// One frequency response for [`bode`]: three equally long columns.
#[derive(Debug, Clone, PartialEq)]
pub struct BodeSeries {
    pub label: String,
    pub freq_hz: Vec<f64>,
    pub magnitude_db: Vec<f64>,
    pub phase_deg: Vec<f64>,
    /// Estimated from measured data: drawn first, in a neutral dark colour, as a measured
    /// [`Series`].
    pub measured: bool,
}

/// The limits `±limit` that the correlations of a white residual stay within with `percent` %
/// confidence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConfidenceBand {
    pub limit: f64,
    pub percent: f64,
}

/// Why a plot was not written; every variant names the file it was meant for.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("{}: unsupported plot format, expected a file name ending in .png or .svg", path.display())]
    Format { path: PathBuf },
    #[error("{}: {reason}", path.display())]
    Data { path: PathBuf, reason: String },
    #[error("{}: drawing failed: {reason}", path.display())]
    Draw { path: PathBuf, reason: String },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}
