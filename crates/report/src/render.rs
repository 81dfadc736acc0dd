//! What every plot shares: the bundled font, the output format, the atomic write, styles.

use std::error::Error;
use std::io::Write as _;
use std::path::Path;
use std::sync::{Arc, OnceLock};

use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::Shift;
use plotters::prelude::*;

use resvg::{tiny_skia, usvg};
use tiny_skia::Pixmap;

use crate::axis::{self, Axis};
use crate::legend::Inks;
use crate::{PlotError, Series};

/// Errors from drawing a plot body.
pub(crate) type DrawResult = Result<(), Box<dyn Error + Send + Sync>>;

/// Single-panel figures; two-panel ones are taller so each panel keeps its height.
pub(crate) const SIZE: (u32, u32) = (1000, 600);
pub(crate) const SIZE_TWO_PANELS: (u32, u32) = (1000, 900);

pub(crate) const FONT: &str = "sans-serif";
const FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
/// The bundled font's family name, which the PNG renderer takes "sans-serif" for.
const FONT_FAMILY: &str = "DejaVu Sans";

/// A figure ready to draw on a plotters backend.
pub(crate) trait Plot {
    fn size(&self) -> (u32, u32);
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static;
}

enum Format {
    Png,
    Svg,
}

/// Checks the format, then draws `plot` (or reports why its data cannot be drawn) as SVG,
/// rendered to PNG by resvg where asked, to a temporary file in the destination's folder and
/// renames it over `path`. Both formats come from the same SVG, so they show the same figure.
pub(crate) fn save<P: Plot>(path: &Path, plot: Result<P, String>) -> Result<(), PlotError> {
    let format = match path.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("png") => Format::Png,
        Some(e) if e.eq_ignore_ascii_case("svg") => Format::Svg,
        _ => return Err(PlotError::Format { path: path.into() }),
    };
    let plot = plot.map_err(|reason| PlotError::Data {
        path: path.into(),
        reason,
    })?;
    let draw_err = |reason: String| PlotError::Draw {
        path: path.into(),
        reason,
    };
    register_font().map_err(|e| draw_err(e.to_string()))?;
    let size = plot.size();
    let mut svg = String::new();
    draw_on(SVGBackend::with_string(&mut svg, size), &plot).map_err(|e| draw_err(e.to_string()))?;
    let bytes = match format {
        Format::Svg => svg.into_bytes(),
        Format::Png => rasterize(&svg, size).map_err(draw_err)?,
    };
    let io_err = |source| PlotError::Io {
        path: path.into(),
        source,
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let mut tmp = tempfile::Builder::new()
        .prefix(".plot-")
        .tempfile_in(dir)
        .map_err(io_err)?;
    tmp.write_all(&bytes).map_err(io_err)?;
    // Temporary files are private (0600); a plot should be as readable as any other output.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(tmp.path(), std::fs::Permissions::from_mode(0o644))
            .map_err(io_err)?;
    }
    tmp.persist(path).map_err(|e| io_err(e.error))?;
    Ok(())
}

/// The SVG `svg` of `size` pixels as a PNG: anti-aliased by tiny-skia, text shaped (with
/// kerning) from the bundled font, which is the only font the renderer knows.
fn rasterize(svg: &str, (w, h): (u32, u32)) -> Result<Vec<u8>, String> {
    static OPTIONS: OnceLock<usvg::Options<'static>> = OnceLock::new();
    let options = OPTIONS.get_or_init(|| {
        let mut fonts = usvg::fontdb::Database::new();
        fonts.load_font_data(FONT_BYTES.to_vec());
        fonts.set_sans_serif_family(FONT_FAMILY);
        usvg::Options {
            font_family: FONT_FAMILY.into(),
            fontdb: Arc::new(fonts),
            ..usvg::Options::default()
        }
    });
    let tree = usvg::Tree::from_str(svg, options).map_err(|e| format!("SVG not rendered: {e}"))?;
    let mut pixmap =
        Pixmap::new(w, h).ok_or_else(|| format!("a {w} x {h} image cannot be made"))?;
    pixmap.fill(tiny_skia::Color::WHITE);
    resvg::render(
        &tree,
        tiny_skia::Transform::identity(),
        &mut pixmap.as_mut(),
    );
    // The figure is opaque, so its premultiplied RGBA is plain RGB and alpha.
    let rgb: Vec<u8> = pixmap
        .data()
        .chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    encode_png(&rgb, (w, h)).map_err(|e| format!("PNG encoding failed: {e}"))
}

/// An RGB image as PNG. RGB rather than tiny-skia's RGBA: the quick study's 56 figures take
/// 3.9 MB, not 4.2 MB. At png's balanced level: its high level saves another 10 % but
/// doubles the time the study spends on figures.
fn encode_png(rgb: &[u8], (w, h): (u32, u32)) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, w, h);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Balanced);
    encoder.write_header()?.write_image_data(rgb)?;
    Ok(out)
}

fn draw_on<DB: DrawingBackend>(backend: DB, plot: &impl Plot) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let root = backend.into_drawing_area();
    root.fill(&WHITE)?;
    plot.draw(&root)?;
    root.present()?;
    Ok(())
}

/// Registers the bundled font once per process as plotters' "sans-serif", which is also the
/// family plotters' defaults ask for.
fn register_font() -> DrawResult {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err("the bundled font could not be loaded".into())
    }
}

/// The area below a figure title.
pub(crate) fn titled<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
) -> Result<DrawingArea<DB, Shift>, Box<dyn Error + Send + Sync>>
where
    DB::ErrorType: 'static,
{
    // ab_glyph places glyphs from the top of the area: a margin keeps the title off the edge.
    Ok(root.margin(10, 0, 0, 0).titled(title, (FONT, 26))?)
}

const MARGIN: u32 = 14;
const MARGIN_RIGHT: u32 = 30;
const X_LABEL_AREA: u32 = 55;
const Y_LABEL_AREA: u32 = 85;
const CAPTION_SIZE: u32 = 18;

/// A chart builder with the margins every panel uses; `caption` names a panel of a figure.
pub(crate) fn panel<'a, 'b, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: Option<&str>,
) -> ChartBuilder<'a, 'b, DB> {
    let mut b = ChartBuilder::on(area);
    // The wider right margin leaves room for half of the last x tick label.
    b.margin(MARGIN)
        .margin_right(MARGIN_RIGHT)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(Y_LABEL_AREA);
    if let Some(c) = caption {
        b.caption(c, (FONT, CAPTION_SIZE));
    }
    b
}

/// Grid, ticks and axis descriptions.
pub(crate) fn mesh<'a, DB, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    x_label: &str,
    y_label: &str,
) -> DrawResult
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let (x, y) = (chart.x_range(), chart.y_range());
    let x_tick = |v: &f64| tick(snap_zero(*v, x.start, x.end));
    let y_tick = |v: &f64| tick(snap_zero(*v, y.start, y.end));
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .axis_desc_style((FONT, 18))
        .label_style((FONT, 15))
        .x_label_formatter(&x_tick)
        .y_label_formatter(&y_tick)
        .light_line_style(BLACK.mix(0.04))
        .bold_line_style(BLACK.mix(0.12))
        .draw()?;
    Ok(())
}

/// Zero for a tick that is zero but for rounding (plotters steps ticks by adding, so a tick
/// at 0 can come out as -2.2e-16). Only a range that spans zero has such a tick.
fn snap_zero(v: f64, lo: f64, hi: f64) -> f64 {
    if lo <= 0.0 && hi >= 0.0 && v.abs() < (hi - lo) * 1e-9 {
        0.0
    } else {
        v
    }
}

/// Tick labels: plain decimals in a middle range, otherwise scientific (plotters' own
/// formatter would print 1e-6 as "0.0" on a log axis).
pub(crate) fn tick(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if (1e-3..1e5).contains(&a) {
        trim_zeros(&format!("{v:.6}")).into()
    } else {
        let s = format!("{v:.3e}");
        match s.split_once('e') {
            Some((m, e)) => format!("{}e{e}", trim_zeros(m)),
            None => s,
        }
    }
}

fn trim_zeros(s: &str) -> &str {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        s
    }
}

/// How [`draw_lines`] draws: line width and the x window lines are cut to.
#[derive(Clone, Copy)]
pub(crate) struct LineOpts {
    pub stroke: u32,
    pub window: Option<(f64, f64)>,
}

/// Draws each series as lines (gaps where points are not drawable) in its ink, measured
/// records first so that the models are drawn over them.
pub(crate) fn draw_lines<'a, DB, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    series: &[Series],
    inks: &Inks,
    (xa, ya): (Axis, Axis),
    opts: LineOpts,
) -> DrawResult
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let (measured, models): (Vec<&Series>, Vec<&Series>) = series.iter().partition(|s| s.measured);
    for s in measured.into_iter().chain(models) {
        let style = inks.of(s).stroke_width(opts.stroke);
        for run in axis::runs(&s.x, &s.y, xa, ya, opts.window) {
            chart.draw_series(LineSeries::new(per_pixel_envelope(chart, run), style))?;
        }
    }
    Ok(())
}

/// What of a run its pixels can show: in each run of consecutive points on one pixel column,
/// the first, lowest, highest and last (a min/max envelope, in their order), and no point on
/// the pixel of the point before. A 30,000-sample record keeps its look in a few thousand
/// points, which keeps SVG files small and their rendering fast.
fn per_pixel_envelope<DB, X, Y>(
    chart: &ChartContext<'_, DB, Cartesian2d<X, Y>>,
    run: Vec<(f64, f64)>,
) -> Vec<(f64, f64)>
where
    DB: DrawingBackend,
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let px: Vec<(i32, i32)> = run.iter().map(|p| chart.backend_coord(p)).collect();
    let mut keep: Vec<usize> = Vec::new();
    let mut start = 0;
    while start < run.len() {
        let column = px[start].0;
        let end = (start..run.len())
            .find(|&i| px[i].0 != column)
            .unwrap_or(run.len());
        let group = start..end;
        let top = group.clone().min_by_key(|&i| px[i].1).unwrap_or(start);
        let bottom = group.clone().max_by_key(|&i| px[i].1).unwrap_or(start);
        let mut picks = [start, top, bottom, end - 1];
        picks.sort_unstable();
        for i in picks {
            if keep.last().map(|&j| px[j]) != Some(px[i]) {
                keep.push(i);
            }
        }
        start = end;
    }
    keep.into_iter().map(|i| run[i]).collect()
}

/// Checks the series a line plot gets: at least one, each with as many `x` as `y` and at
/// least one point.
pub(crate) fn check_series(series: &[Series]) -> Result<(), String> {
    if series.is_empty() {
        return Err("no series to plot".into());
    }
    for s in series {
        if s.x.len() != s.y.len() {
            return Err(format!(
                "series '{}' has {} x values but {} y values",
                s.label,
                s.x.len(),
                s.y.len()
            ));
        }
        if s.x.is_empty() {
            return Err(format!("series '{}' is empty", s.label));
        }
    }
    Ok(())
}

/// Fits both axes to all series; an error when nothing at all is drawable.
pub(crate) fn fit_axes(
    series: &[Series],
    x_log: bool,
    y_log: bool,
    x_pad: f64,
) -> Result<(Axis, Axis), String> {
    let drawable = |s: &Series| {
        s.x.iter()
            .zip(&s.y)
            .filter(|&(&x, &y)| Axis::drawable(x_log, x) && Axis::drawable(y_log, y))
            .map(|(&x, &y)| (x, y))
            .collect::<Vec<_>>()
    };
    let points: Vec<(f64, f64)> = series.iter().flat_map(drawable).collect();
    let xa = Axis::fit(points.iter().map(|p| p.0), x_log, x_pad);
    let ya = Axis::fit(points.iter().map(|p| p.1), y_log, 0.05);
    match (xa, ya) {
        (Some(xa), Some(ya)) => Ok((xa, ya)),
        _ => Err(format!(
            "no drawable points (all are non-finite{})",
            if x_log || y_log {
                " or not positive on a log axis"
            } else {
                ""
            }
        )),
    }
}
