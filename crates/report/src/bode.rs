//! Frequency responses: magnitude and phase over a logarithmic frequency axis.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::axis::Axis;
use crate::legend::Inks;
use crate::lines::LinePanel;
use crate::render::{self, DrawResult, Plot};
use crate::{BodeSeries, PlotError, Series};

/// A Bode diagram: magnitude in dB above, phase in degrees below, frequency in Hz on a log
/// axis. `gain_unit` is the unit the magnitude's 0 dB stands for, e.g. `(rad/s)/V`.
pub fn bode(
    path: impl AsRef<Path>,
    title: &str,
    gain_unit: &str,
    responses: &[BodeSeries],
) -> Result<(), PlotError> {
    let magnitude_label = format!("magnitude [dB re 1 {gain_unit}]");
    render::save(path.as_ref(), Bode::new(title, &magnitude_label, responses))
}

struct Bode<'a> {
    title: &'a str,
    magnitude_label: &'a str,
    magnitude: Vec<Series>,
    phase: Vec<Series>,
    magnitude_axes: (Axis, Axis),
    phase_axes: (Axis, Axis),
}

impl<'a> Bode<'a> {
    fn new(
        title: &'a str,
        magnitude_label: &'a str,
        responses: &[BodeSeries],
    ) -> Result<Self, String> {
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
                    measured: r.measured,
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
            magnitude_label,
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
        let inks = Inks::new(&self.magnitude);
        let area = render::titled(root, self.title)?;
        let area = inks.legend().above(&area)?;
        let (top, bottom) = area.split_vertically(area.dim_in_pixel().1 / 2);
        let panels = [
            (
                &top,
                self.magnitude_label,
                &self.magnitude,
                self.magnitude_axes,
            ),
            (&bottom, "phase [deg]", &self.phase, self.phase_axes),
        ];
        for (area, y_label, series, axes) in panels {
            LinePanel {
                caption: None,
                labels: ("frequency [Hz]", y_label),
                series,
                inks: &inks,
                axes,
                stroke: 2,
                window: None,
                bands: &[],
            }
            .draw(area)?;
        }
        Ok(())
    }
}
