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
    let plot = Correlation::new(title, &[(None, lags, values)], band);
    render::save(path.as_ref(), plot)
}

/// Several correlations with one band, stacked, each under its caption: `(caption, lags,
/// values)`, e.g. a residual's autocorrelation above its cross-correlation with the input.
pub fn correlations(
    path: impl AsRef<Path>,
    title: &str,
    panels: &[(&str, &[i64], &[f64])],
    band: f64,
) -> Result<(), PlotError> {
    let panels: Vec<_> = panels.iter().map(|&(c, l, v)| (Some(c), l, v)).collect();
    render::save(path.as_ref(), Correlation::new(title, &panels, band))
}

struct Correlation<'a> {
    title: &'a str,
    panels: Vec<Stems<'a>>,
    band: f64,
}

/// One panel of stems and the axes that fit them and the band.
struct Stems<'a> {
    caption: Option<&'a str>,
    stems: Vec<(f64, f64)>,
    xa: Axis,
    ya: Axis,
}

/// Height of each panel after the first of a stacked figure.
const PANEL_HEIGHT: u32 = 450;

impl<'a> Correlation<'a> {
    fn new(
        title: &'a str,
        panels: &[(Option<&'a str>, &[i64], &[f64])],
        band: f64,
    ) -> Result<Self, String> {
        if panels.is_empty() {
            return Err("no correlations to plot".into());
        }
        if !(band.is_finite() && band >= 0.0) {
            return Err(format!(
                "confidence band {band} is not a finite non-negative number"
            ));
        }
        let panels = panels
            .iter()
            .map(|&(caption, lags, values)| Stems::new(caption, lags, values, band))
            .collect::<Result<_, String>>()?;
        Ok(Correlation {
            title,
            panels,
            band,
        })
    }
}

impl<'a> Stems<'a> {
    fn new(
        caption: Option<&'a str>,
        lags: &[i64],
        values: &[f64],
        band: f64,
    ) -> Result<Self, String> {
        let named = caption.map_or(String::new(), |c| format!(" ({c})"));
        if lags.len() != values.len() {
            return Err(format!(
                "{} lags but {} values{named}",
                lags.len(),
                values.len()
            ));
        }
        let stems: Vec<(f64, f64)> = lags
            .iter()
            .zip(values)
            .filter(|(_, v)| v.is_finite())
            .map(|(&l, &v)| (l as f64, v))
            .collect();
        if stems.is_empty() {
            return Err(format!("no finite correlation values to plot{named}"));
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
        Ok(Stems {
            caption,
            stems,
            xa,
            ya,
        })
    }

    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>, band: f64) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let band_label = format!("±{} confidence band", significant(band, 3));
        let labels = ["correlation", band_label.as_str()];
        let plot = render::plot_size(area, self.caption.is_some());
        let size = render::legend_size(area, &labels, plot);
        let b = band;
        let (xa, ya) = (self.xa, self.ya);
        let mut points = self.stems.clone();
        points.extend([(xa.lo, b), (xa.hi, b), (xa.lo, -b), (xa.hi, -b)]);
        let (position, ya) = axis::legend_place(points, xa, ya, size);
        let mut chart =
            render::panel(area, self.caption).build_cartesian_2d(xa.lo..xa.hi, ya.lo..ya.hi)?;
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
            let line = [(xa.lo, sign * band), (xa.hi, sign * band)];
            let anno = chart.draw_series(DashedLineSeries::new(line, 8, 6, limit))?;
            if i == 0 {
                anno.label(band_label.as_str())
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], limit));
            }
        }
        render::legend_box(&mut chart, position)
    }
}

impl Plot for Correlation<'_> {
    fn size(&self) -> (u32, u32) {
        let (w, h) = render::SIZE;
        (w, h + PANEL_HEIGHT * (self.panels.len() as u32 - 1))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let area = render::titled(root, self.title)?;
        let cells = area.split_evenly((self.panels.len(), 1));
        for (panel, cell) in self.panels.iter().zip(&cells) {
            panel.draw(cell, self.band)?;
        }
        Ok(())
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
