//! Residual autocorrelation (or cross-correlation) as stems, with a confidence band.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::axis::Axis;
use crate::legend::{colour, Entry, Legend, Mark};
use crate::render::{self, DrawResult, Plot};
use crate::{ConfidenceBand, PlotError};

/// The stems' colour and the band's.
const STEM: RGBColor = colour(0);
const LIMIT: RGBColor = colour(3);

/// Stems of `values[i]` at `lags[i]` (in samples) and dashed lines at the band's limits, which
/// a white residual's correlations stay within.
pub fn correlation(
    path: impl AsRef<Path>,
    title: &str,
    lags: &[i64],
    values: &[f64],
    band: ConfidenceBand,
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
    band: ConfidenceBand,
) -> Result<(), PlotError> {
    let panels: Vec<_> = panels.iter().map(|&(c, l, v)| (Some(c), l, v)).collect();
    render::save(path.as_ref(), Correlation::new(title, &panels, band))
}

struct Correlation<'a> {
    title: &'a str,
    panels: Vec<Stems<'a>>,
    band: ConfidenceBand,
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
        band: ConfidenceBand,
    ) -> Result<Self, String> {
        if panels.is_empty() {
            return Err("no correlations to plot".into());
        }
        let ConfidenceBand { limit, percent } = band;
        if !(limit.is_finite() && limit >= 0.0) {
            return Err(format!(
                "confidence band {limit} is not a finite non-negative number"
            ));
        }
        if !(percent > 0.0 && percent < 100.0) {
            return Err(format!(
                "confidence level {percent} % is not between 0 and 100"
            ));
        }
        let panels = panels
            .iter()
            .map(|&(caption, lags, values)| Stems::new(caption, lags, values, limit))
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
        let (xa, ya) = (self.xa, self.ya);
        let mut chart =
            render::panel(area, self.caption).build_cartesian_2d(xa.lo..xa.hi, ya.lo..ya.hi)?;
        render::mesh(&mut chart, "lag [samples]", "correlation")?;
        chart.draw_series(LineSeries::new(
            [(xa.lo, 0.0), (xa.hi, 0.0)],
            BLACK.mix(0.6),
        ))?;
        chart.draw_series(
            self.stems
                .iter()
                .map(|&(l, v)| PathElement::new([(l, 0.0), (l, v)], STEM.stroke_width(2))),
        )?;
        chart.draw_series(self.stems.iter().map(|&p| Circle::new(p, 3, STEM.filled())))?;
        for sign in [1.0, -1.0] {
            let line = [(xa.lo, sign * band), (xa.hi, sign * band)];
            chart.draw_series(DashedLineSeries::new(line, 8, 6, LIMIT.stroke_width(2)))?;
        }
        Ok(())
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
        let ConfidenceBand { limit, percent } = self.band;
        let legend = Legend(vec![
            Entry {
                label: "correlation".into(),
                ink: STEM,
                mark: Mark::Dot,
            },
            Entry {
                label: format!(
                    "{} % confidence band (±{})",
                    render::tick(percent),
                    significant(limit, 3)
                ),
                ink: LIMIT,
                mark: Mark::Dashed,
            },
        ]);
        let area = legend.above(&area)?;
        let cells = area.split_evenly((self.panels.len(), 1));
        for (panel, cell) in self.panels.iter().zip(&cells) {
            panel.draw(cell, limit)?;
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
