//! Line plots: time series (with an optional zoom panel), x-y curves, training curves, spectra.

use std::borrow::Cow;
use std::path::Path;

use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::axis::Axis;
use crate::legend::Inks;
use crate::render::{self, DrawResult, LineOpts, Plot};
use crate::{amplitude_spectrum, Band, PlotError, Series};

/// Lines vs time. With `zoom = Some((t0, t1))` a second panel underneath shows only that
/// window (shaded in the upper panel), scaled to the data inside it.
pub fn time_series(
    path: impl AsRef<Path>,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    zoom: Option<(f64, f64)>,
) -> Result<(), PlotError> {
    let plot =
        Lines::new(title, x_label, y_label, series.into(), false, 0.0).and_then(|p| p.zoomed(zoom));
    render::save(path.as_ref(), plot)
}

/// The axes of a zoom panel over the x window `(a, b)`: y fitted to the points inside it.
fn zoom_axes(series: &[Series], (a, b): (f64, f64)) -> Result<(Axis, Axis), String> {
    if !(a.is_finite() && b.is_finite() && a < b) {
        return Err(format!(
            "zoom window ({a}, {b}) is not an increasing finite range"
        ));
    }
    let inside = series
        .iter()
        .flat_map(|s| s.x.iter().zip(&s.y))
        .filter(|&(&x, _)| (a..=b).contains(&x))
        .map(|(_, &y)| y);
    let ya = Axis::fit(inside, false, 0.05)
        .ok_or_else(|| format!("zoom window ({a}, {b}) holds no finite points"))?;
    let xa = Axis {
        lo: a,
        hi: b,
        log: false,
    };
    Ok((xa, ya))
}

/// Panels of lines over one x axis, stacked, each with its own y axis: signals of different
/// units (an input in V, an output in rad/s) over the same time. Each panel is `(y_label,
/// series)`. With `zoom = Some((t0, t1))` each panel has a zoom panel beside it showing only
/// that window (shaded in the full panel), scaled to the data inside it.
pub fn time_panels(
    path: impl AsRef<Path>,
    title: &str,
    x_label: &str,
    panels: &[(&str, &[Series])],
    zoom: Option<(f64, f64)>,
) -> Result<(), PlotError> {
    let plot = || -> Result<Panels, String> {
        if panels.is_empty() {
            return Err("no panels to plot".into());
        }
        let rows = panels
            .iter()
            .map(|&(y_label, series)| {
                Lines::new(title, x_label, y_label, series.into(), false, 0.0)?.zoomed(zoom)
            })
            .collect::<Result<_, String>>()?;
        Ok(Panels { title, rows })
    };
    render::save(path.as_ref(), plot())
}

/// The figure of [`time_panels`]: one row per panel, its zoom (if any) to the right.
struct Panels<'a> {
    title: &'a str,
    rows: Vec<Lines<'a>>,
}

/// Height of one row of [`Panels`].
const PANEL_HEIGHT: u32 = 420;

impl Plot for Panels<'_> {
    fn size(&self) -> (u32, u32) {
        let width = if self.rows[0].zoom.is_some() {
            1400
        } else {
            render::SIZE.0
        };
        // One row alone gets a single plot's height, not a strip.
        let height = (40 + PANEL_HEIGHT * self.rows.len() as u32).max(render::SIZE.1);
        (width, height)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let inks = Inks::new(self.rows.iter().flat_map(|r| r.series.iter()));
        let area = render::titled(root, self.title)?;
        // Panels of one line each are named by their axis labels.
        let area = if self.rows.iter().any(|r| r.series.len() > 1) {
            inks.legend().above(&area)?
        } else {
            area
        };
        let cells = area.split_evenly((self.rows.len(), 1));
        for (row, cell) in self.rows.iter().zip(&cells) {
            row.draw_row(cell, &inks)?;
        }
        Ok(())
    }
}

/// `y` against `x` for each series, e.g. target vs input, as thin lines.
pub fn xy(
    path: impl AsRef<Path>,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> Result<(), PlotError> {
    let plot = Lines::new(title, x_label, y_label, series.into(), false, 0.05)
        .map(|p| Lines { stroke: 1, ..p });
    render::save(path.as_ref(), plot)
}

/// Training error vs epoch on a logarithmic y axis, a line per series (e.g. a trial, with NaN
/// where it passes from one phase to the next) and `phases` as shaded, named bands; `y_label`
/// names the error and its unit.
pub fn training_curves(
    path: impl AsRef<Path>,
    title: &str,
    y_label: &str,
    series: &[Series],
    phases: &[Band],
) -> Result<(), PlotError> {
    let plot = Lines::new(title, "epoch", y_label, series.into(), false, 0.0).and_then(|p| {
        let (xa, ya) = render::fit_axes(&p.series, false, true, 0.0)?;
        Ok(Lines {
            xa,
            ya,
            bands: phases.to_vec(),
            ..p
        })
    });
    render::save(path.as_ref(), plot)
}

/// Single-sided amplitude spectra ([`amplitude_spectrum`]) of signals sampled at `fs` Hz, on
/// log-log axes (the DC bin is left out). `y_label` names the amplitude and its unit.
/// Amplitudes more than 12 decades below the highest are drawn at that floor.
pub fn spectrum(
    path: impl AsRef<Path>,
    title: &str,
    y_label: &str,
    fs: f64,
    signals: &[(&str, &[f64])],
) -> Result<(), PlotError> {
    let series = || -> Result<Vec<Series>, String> {
        if !(fs.is_finite() && fs > 0.0) {
            return Err(format!("sampling frequency {fs} Hz is not positive"));
        }
        signals
            .iter()
            .map(|&(label, signal)| {
                if signal.iter().any(|v| !v.is_finite()) {
                    return Err(format!("signal '{label}' has non-finite samples"));
                }
                let (x, y) = amplitude_spectrum(signal, fs);
                Ok(Series::new(label, x, y))
            })
            .collect()
    };
    let plot = series().and_then(|mut s| {
        // An exactly periodic (simulated) signal has bins of rounding noise near 1e-17 that
        // would take over a log axis; draw anything that far below the peak at the floor.
        let peak = s.iter().flat_map(|s| &s.y).fold(0.0_f64, |m, &a| m.max(a));
        let floor = peak * SPECTRUM_RANGE;
        for a in s.iter_mut().flat_map(|s| &mut s.y) {
            *a = a.max(floor);
        }
        let p = Lines::new(title, "frequency [Hz]", y_label, s.into(), true, 0.0)?;
        let (xa, ya) = render::fit_axes(&p.series, true, true, 0.0)?;
        Ok(Lines { xa, ya, ..p })
    });
    render::save(path.as_ref(), plot)
}

/// The shown range of a spectrum, as the ratio of its floor to its peak.
const SPECTRUM_RANGE: f64 = 1e-12;

/// A one- or two-panel figure of lines.
struct Lines<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    series: Cow<'a, [Series]>,
    xa: Axis,
    ya: Axis,
    stroke: u32,
    /// Stretches of the x axis to shade and name.
    bands: Vec<Band>,
    /// The zoom panel's axes.
    zoom: Option<(Axis, Axis)>,
}

impl<'a> Lines<'a> {
    /// The zoom panel's title: the window, with the x axis's name and unit.
    fn zoom_caption(&self, zx: Axis) -> String {
        format!(
            "zoom: {} to {} ({})",
            render::tick(zx.lo),
            render::tick(zx.hi),
            self.x_label
        )
    }

    fn new(
        title: &'a str,
        x_label: &'a str,
        y_label: &'a str,
        series: Cow<'a, [Series]>,
        x_log: bool,
        x_pad: f64,
    ) -> Result<Self, String> {
        render::check_series(&series)?;
        let (xa, ya) = render::fit_axes(&series, x_log, false, x_pad)?;
        Ok(Lines {
            title,
            x_label,
            y_label,
            series,
            xa,
            ya,
            stroke: 2,
            bands: Vec::new(),
            zoom: None,
        })
    }

    /// With a zoom panel over the x window `zoom`, if given.
    fn zoomed(self, zoom: Option<(f64, f64)>) -> Result<Self, String> {
        let zoom = zoom.map(|w| zoom_axes(&self.series, w)).transpose()?;
        Ok(Lines { zoom, ..self })
    }

    /// The full panel's bands: the figure's, and the zoom panel's window.
    fn full_bands(&self) -> Vec<Band> {
        let mut bands = self.bands.clone();
        bands.extend(self.zoom.map(|(zx, _)| Band {
            label: String::new(),
            from: zx.lo,
            to: zx.hi,
        }));
        bands
    }

    fn panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        caption: Option<&str>,
        axes: (Axis, Axis),
        bands: &[Band],
        window: Option<(f64, f64)>,
        inks: &Inks,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        LinePanel {
            caption,
            labels: (self.x_label, self.y_label),
            series: &self.series,
            inks,
            axes,
            stroke: self.stroke,
            window,
            bands,
        }
        .draw(area)
    }

    /// The panel in `cell` and, with a zoom, the zoom panel to its right.
    fn draw_row<DB: DrawingBackend>(&self, cell: &DrawingArea<DB, Shift>, inks: &Inks) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let full = (self.xa, self.ya);
        let bands = self.full_bands();
        let Some((zx, zy)) = self.zoom else {
            return self.panel(cell, None, full, &bands, None, inks);
        };
        let (left, right) = cell.split_horizontally(cell.dim_in_pixel().0 / 2);
        self.panel(&left, None, full, &bands, None, inks)?;
        let caption = self.zoom_caption(zx);
        self.panel(
            &right,
            Some(&caption),
            (zx, zy),
            &[],
            Some((zx.lo, zx.hi)),
            inks,
        )
    }
}

impl Plot for Lines<'_> {
    fn size(&self) -> (u32, u32) {
        match self.zoom {
            Some(_) => render::SIZE_TWO_PANELS,
            None => render::SIZE,
        }
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let inks = Inks::new(self.series.iter());
        let area = render::titled(root, self.title)?;
        let area = inks.legend().above(&area)?;
        let full = (self.xa, self.ya);
        let bands = self.full_bands();
        let Some((zx, zy)) = self.zoom else {
            return self.panel(&area, None, full, &bands, None, &inks);
        };
        let (top, bottom) = area.split_vertically(area.dim_in_pixel().1 / 2);
        self.panel(&top, None, full, &bands, None, &inks)?;
        let caption = self.zoom_caption(zx);
        self.panel(
            &bottom,
            Some(&caption),
            (zx, zy),
            &[],
            Some((zx.lo, zx.hi)),
            &inks,
        )
    }
}

/// One panel of lines, whatever its axis kinds.
pub(crate) struct LinePanel<'s> {
    pub caption: Option<&'s str>,
    pub labels: (&'s str, &'s str),
    pub series: &'s [Series],
    pub inks: &'s Inks,
    pub axes: (Axis, Axis),
    pub stroke: u32,
    /// The x window lines are cut to (a zoom panel's).
    pub window: Option<(f64, f64)>,
    /// Stretches of the x axis, every other one shaded (the first is), each named at the top
    /// unless its label is empty: phases of a training, the window a zoom panel shows.
    pub bands: &'s [Band],
}

impl LinePanel<'_> {
    pub fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let (xa, ya) = self.axes;
        let (x, y) = (xa.lo..xa.hi, ya.lo..ya.hi);
        match (xa.log, ya.log) {
            (false, false) => self.draw_on(area, x, y),
            (false, true) => self.draw_on(area, x, y.log_scale()),
            (true, false) => self.draw_on(area, x.log_scale(), y),
            (true, true) => self.draw_on(area, x.log_scale(), y.log_scale()),
        }
    }

    fn draw_on<DB, XS, YS>(&self, area: &DrawingArea<DB, Shift>, xs: XS, ys: YS) -> DrawResult
    where
        DB: DrawingBackend,
        DB::ErrorType: 'static,
        XS: AsRangedCoord<Value = f64>,
        YS: AsRangedCoord<Value = f64>,
        XS::CoordDescType: ValueFormatter<f64>,
        YS::CoordDescType: ValueFormatter<f64>,
    {
        let mut chart = render::panel(area, self.caption).build_cartesian_2d(xs, ys)?;
        render::mesh(&mut chart, self.labels.0, self.labels.1)?;
        let ya = self.axes.1;
        for band in self.bands.iter().step_by(2) {
            chart.draw_series([Rectangle::new(
                [(band.from, ya.lo), (band.to, ya.hi)],
                BLACK.mix(0.08).filled(),
            )])?;
        }
        let opts = LineOpts {
            stroke: self.stroke,
            window: self.window,
        };
        render::draw_lines(&mut chart, self.series, self.inks, self.axes, opts)?;
        for band in self.bands.iter().filter(|b| !b.label.is_empty()) {
            band_label(&mut chart, band, ya.hi)?;
        }
        Ok(())
    }
}

/// A band's label at the top of the band: across it where it fits, else upright along its
/// left edge.
fn band_label<'a, DB, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    band: &Band,
    top: f64,
) -> DrawResult
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let ink = BLACK.mix(0.75);
    let style = TextStyle::from((render::FONT, 15)).color(&ink);
    let (left, _) = chart.backend_coord(&(band.from, top));
    let (right, _) = chart.backend_coord(&(band.to, top));
    let (width, _) = chart
        .plotting_area()
        .estimate_text_size(&band.label, &style)?;
    let (offset, style) = if width as i32 + 8 <= right - left {
        (
            ((right - left) / 2, 5),
            style.pos(Pos::new(HPos::Center, VPos::Top)),
        )
    } else {
        (
            (3, 5),
            style
                .pos(Pos::new(HPos::Right, VPos::Top))
                .transform(FontTransform::Rotate270),
        )
    };
    chart.draw_series([
        EmptyElement::at((band.from, top)) + Text::new(band.label.clone(), offset, style)
    ])?;
    Ok(())
}
