//! A bitmap backend with line drawing that survives dense data.
//!
//! plotters' bitmap backend turns a wide polyline into one polygon whose inner corners are
//! not capped, so a sharp zig-zag (a dense spectrum, a noisy measurement) throws spikes across
//! the whole figure, and its anti-aliased 1 px lines leave out pixels of short segments, so
//! dense thin lines come out dashed. Here a polyline is drawn a segment at a time, and a
//! segment as parallel 1 px lines drawn pixel by pixel.

use plotters::prelude::{BitMapBackend, DrawingBackend};
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingErrorKind,
};

pub(crate) struct RobustLines<'a>(pub BitMapBackend<'a>);

type Result<T = ()> =
    std::result::Result<T, DrawingErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>>;

impl RobustLines<'_> {
    /// Every pixel of the segment, no anti-aliasing.
    fn bresenham(&mut self, from: BackendCoord, to: BackendCoord, color: BackendColor) -> Result {
        let (dx, dy) = ((to.0 - from.0).abs(), -(to.1 - from.1).abs());
        let (sx, sy) = ((to.0 - from.0).signum(), (to.1 - from.1).signum());
        let (mut x, mut y, mut err) = (from.0, from.1, dx + dy);
        loop {
            self.0.draw_pixel((x, y), color)?;
            if (x, y) == to {
                return Ok(());
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                x += sx;
            }
            if e2 <= dx {
                err += dx;
                y += sy;
            }
        }
    }
}

impl DrawingBackend for RobustLines<'_> {
    type ErrorType = <BitMapBackend<'static> as DrawingBackend>::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.0.get_size()
    }

    fn ensure_prepared(&mut self) -> Result {
        self.0.ensure_prepared()
    }

    fn present(&mut self) -> Result {
        self.0.present()
    }

    fn draw_pixel(&mut self, point: BackendCoord, color: BackendColor) -> Result {
        self.0.draw_pixel(point, color)
    }

    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result {
        let width = style.stroke_width() as i32;
        if style.color().alpha == 0.0 {
            return Ok(());
        }
        // `width` parallel 1 px lines, side by side across the segment's main direction.
        let steep = (to.1 - from.1).abs() > (to.0 - from.0).abs();
        for k in 0..width {
            let o = k - width / 2;
            let (a, b) = if steep {
                ((from.0 + o, from.1), (to.0 + o, to.1))
            } else {
                ((from.0, from.1 + o), (to.0, to.1 + o))
            };
            self.bresenham(a, b, style.color())?;
        }
        Ok(())
    }

    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result {
        self.0.draw_rect(upper_left, bottom_right, style, fill)
    }

    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result {
        let mut prev = None;
        for p in path {
            if let Some(q) = prev.replace(p) {
                self.draw_line(q, p, style)?;
            }
        }
        Ok(())
    }

    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result {
        self.0.draw_circle(center, radius, style, fill)
    }

    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result {
        self.0.fill_polygon(vert, style)
    }

    fn draw_text<TStyle: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &TStyle,
        pos: BackendCoord,
    ) -> Result {
        self.0.draw_text(text, style, pos)
    }

    fn estimate_text_size<TStyle: BackendTextStyle>(
        &self,
        text: &str,
        style: &TStyle,
    ) -> Result<(u32, u32)> {
        self.0.estimate_text_size(text, style)
    }

    fn blit_bitmap(&mut self, pos: BackendCoord, (w, h): (u32, u32), src: &[u8]) -> Result {
        self.0.blit_bitmap(pos, (w, h), src)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use plotters::style::{Color, BLACK};

    const W: usize = 1000;
    const H: usize = 600;

    /// Draws `path` on a white canvas and returns which pixels are not white, by row.
    fn drawn(path: &[BackendCoord], width: u32) -> Vec<Vec<bool>> {
        let mut buf = vec![255u8; W * H * 3];
        {
            let mut b = RobustLines(BitMapBackend::with_buffer(&mut buf, (W as u32, H as u32)));
            b.draw_path(path.iter().copied(), &Color::stroke_width(&BLACK, width))
                .unwrap();
            b.present().unwrap();
        }
        buf.chunks(W * 3)
            .map(|row| row.chunks(3).map(|p| p != [255, 255, 255]).collect())
            .collect()
    }

    #[test]
    fn a_sharp_turn_stays_where_it_is_drawn() {
        // From a dense spectrum: plotters' own polygon reaches 11 px below the lowest point.
        let px = drawn(&[(713, 509), (713, 131), (714, 509)], 2);
        for (y, row) in px.iter().enumerate() {
            for (x, &set) in row.iter().enumerate() {
                if set {
                    assert!(
                        (130..=510).contains(&y) && (712..=715).contains(&x),
                        "pixel at ({x}, {y})"
                    );
                }
            }
        }
    }

    #[test]
    fn thin_and_wide_segments_have_every_pixel() {
        let px = drawn(&[(10, 10), (12, 10), (40, 25)], 1);
        assert!((10..=12).all(|x| px[10][x]));
        assert!((12..=40).all(|x| px[10..=25].iter().any(|row| row[x])));
        let px = drawn(&[(50, 10), (50, 90)], 2);
        assert!((10..=90).all(|y| px[y][49] && px[y][50] && !px[y][48] && !px[y][51]));
    }
}
