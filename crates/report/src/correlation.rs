//! Residual autocorrelation (or cross-correlation) as stems, with a confidence band.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::axis::{self, Axis};
use crate::render::{self, DrawResult, Plot};
use crate::PlotError;

/// Stems of `values[i]` at `lags[i]` (in samples) and dashed lines at `±band`, the confidence
/// limits a white residual stays within.
pub fn correlation(
    path: impl AsRef<Path>,
    title: &str,
    lags: &[i64],
    values: &[f64],
    band: f64,
) -> Result<(), PlotError> {
    render::save(path.as_ref(), Correlation::new(title, lags, values, band))
}

struct Correlation<'a> {
    title: &'a str,
    stems: Vec<(f64, f64)>,
    band: f64,
    xa: Axis,
    ya: Axis,
}

impl<'a> Correlation<'a> {
    fn new(title: &'a str, lags: &[i64], values: &[f64], band: f64) -> Result<Self, String> {
        if lags.len() != values.len() {
            return Err(format!("{} lags but {} values", lags.len(), values.len()));
        }
        if !(band.is_finite() && band >= 0.0) {
            return Err(format!(
                "confidence band {band} is not a finite non-negative number"
            ));
        }
        let stems: Vec<(f64, f64)> = lags
            .iter()
            .zip(values)
            .filter(|(_, v)| v.is_finite())
            .map(|(&l, &v)| (l as f64, v))
            .collect();
        if stems.is_empty() {
            return Err("no finite correlation values to plot".into());
        }
        let x = Axis::fit(stems.iter().map(|s| s.0), false, 0.0).expect("lags are finite");
        // A stem at either end of the range should not sit on the frame.
        let xa = Axis {
            lo: x.lo - 1.0,
            hi: x.hi + 1.0,
            ..x
        };
        let ys = stems.iter().map(|s| s.1).chain([0.0, band, -band]);
        let ya = Axis::fit(ys, false, 0.05).expect("values are finite");
        Ok(Correlation {
            title,
            stems,
            band,
            xa,
            ya,
        })
    }
}

impl Plot for Correlation<'_> {
    fn size(&self) -> (u32, u32) {
        render::SIZE
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let area = render::titled(root, self.title)?;
        let band_label = format!("±{} confidence band", significant(self.band, 3));
        let labels = ["correlation", band_label.as_str()];
        let size = render::legend_size(&area, &labels, render::plot_size(&area, false));
        let b = self.band;
        let (xa, ya) = (self.xa, self.ya);
        let mut points = self.stems.clone();
        points.extend([(xa.lo, b), (xa.hi, b), (xa.lo, -b), (xa.hi, -b)]);
        let (position, ya) = axis::legend_place(points, xa, ya, size);
        let mut chart =
            render::panel(&area, None).build_cartesian_2d(xa.lo..xa.hi, ya.lo..ya.hi)?;
        render::mesh(&mut chart, "lag [samples]", "correlation")?;
        chart.draw_series(LineSeries::new(
            [(xa.lo, 0.0), (xa.hi, 0.0)],
            BLACK.mix(0.6),
        ))?;
        let stem = render::colour(0);
        chart
            .draw_series(
                self.stems
                    .iter()
                    .map(|&(l, v)| PathElement::new([(l, 0.0), (l, v)], stem.stroke_width(2))),
            )?
            .label("correlation")
            .legend(move |(x, y)| Circle::new((x + 12, y), 4, stem.filled()));
        chart.draw_series(self.stems.iter().map(|&p| Circle::new(p, 3, stem.filled())))?;
        let limit = render::colour(3).stroke_width(2);
        for (i, sign) in [1.0, -1.0].into_iter().enumerate() {
            let line = [(xa.lo, sign * self.band), (xa.hi, sign * self.band)];
            let anno = chart.draw_series(DashedLineSeries::new(line, 8, 6, limit))?;
            if i == 0 {
                anno.label(band_label.as_str())
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], limit));
            }
        }
        render::legend_box(&mut chart, position)
    }
}

/// `v` rounded to `digits` significant digits, for a legend.
fn significant(v: f64, digits: i32) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let decimals = (digits - 1 - v.abs().log10().floor() as i32).max(0) as usize;
    format!("{v:.decimals$}")
}
