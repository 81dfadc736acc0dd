//! Frequency responses: magnitude and phase over a logarithmic frequency axis.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::axis::Axis;
use crate::lines::LinePanel;
use crate::render::{self, DrawResult, Plot};
use crate::{BodeSeries, PlotError, Series};

/// A Bode diagram: magnitude in dB above, phase in degrees below, frequency in Hz on a log axis.
pub fn bode(
    path: impl AsRef<Path>,
    title: &str,
    responses: &[BodeSeries],
) -> Result<(), PlotError> {
    render::save(path.as_ref(), Bode::new(title, responses))
}

struct Bode<'a> {
    title: &'a str,
    magnitude: Vec<Series>,
    phase: Vec<Series>,
    magnitude_axes: (Axis, Axis),
    phase_axes: (Axis, Axis),
}

impl<'a> Bode<'a> {
    fn new(title: &'a str, responses: &[BodeSeries]) -> Result<Self, String> {
        if let Some(r) = responses.iter().find(|r| {
            r.magnitude_db.len() != r.freq_hz.len() || r.phase_deg.len() != r.freq_hz.len()
        }) {
            return Err(format!(
                "response '{}' has {} frequencies, {} magnitudes and {} phases",
                r.label,
                r.freq_hz.len(),
                r.magnitude_db.len(),
                r.phase_deg.len()
            ));
        }
        let column = |values: fn(&BodeSeries) -> &Vec<f64>| {
            responses
                .iter()
                .map(|r| Series {
                    label: r.label.clone(),
                    x: r.freq_hz.clone(),
                    y: values(r).clone(),
                })
                .collect::<Vec<_>>()
        };
        let magnitude = column(|r| &r.magnitude_db);
        let phase = column(|r| &r.phase_deg);
        render::check_series(&magnitude)?;
        let magnitude_axes = render::fit_axes(&magnitude, true, false, 0.0)?;
        let phase_axes = render::fit_axes(&phase, true, false, 0.0)?;
        // Both panels share one frequency range, so they line up.
        let freq = Axis {
            lo: magnitude_axes.0.lo.min(phase_axes.0.lo),
            hi: magnitude_axes.0.hi.max(phase_axes.0.hi),
            log: true,
        };
        Ok(Bode {
            title,
            magnitude,
            phase,
            magnitude_axes: (freq, magnitude_axes.1),
            phase_axes: (freq, phase_axes.1),
        })
    }
}

impl Plot for Bode<'_> {
    fn size(&self) -> (u32, u32) {
        render::SIZE_TWO_PANELS
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let area = render::titled(root, self.title)?;
        let (top, bottom) = area.split_vertically(area.dim_in_pixel().1 / 2);
        let panels = [
            (
                &top,
                "magnitude [dB]",
                &self.magnitude,
                self.magnitude_axes,
                true,
            ),
            (&bottom, "phase [deg]", &self.phase, self.phase_axes, false),
        ];
        for (area, y_label, series, (xa, ya), legend) in panels {
            LinePanel {
                caption: None,
                labels: ("frequency [Hz]", y_label),
                series,
                axes: (xa, ya),
                stroke: 2,
                window: None,
                // The magnitude panel's legend names the lines of both.
                legend: legend && series.len() > 1,
                shade: None,
            }
            .draw(area)?;
        }
        Ok(())
    }
}
