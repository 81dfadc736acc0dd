//! Line colours and the legend: one legend per figure, in a strip of its own above the panels,
//! so it never covers data and never makes an axis reach past the data to leave it room.

use std::error::Error;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::render::FONT;
use crate::Series;

/// The measured record's colour: a neutral dark grey, which no model line has.
const MEASURED: RGBColor = RGBColor(45, 45, 45);

/// Distinguishable line colours: Tableau 10 without its grey, which would pass for the
/// measured record's.
const PALETTE: [RGBColor; 9] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// The `i`-th palette colour; colours repeat only past nine.
pub(crate) const fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// The colour of every line of one figure: a measured record dark grey, every other label a
/// palette colour of its own in order of first appearance, the same in every panel.
pub(crate) struct Inks(Vec<(String, bool, RGBColor)>);

impl Inks {
    pub fn new<'a>(series: impl IntoIterator<Item = &'a Series>) -> Inks {
        let mut inks: Vec<(String, bool, RGBColor)> = Vec::new();
        let mut models = 0;
        for s in series {
            if inks
                .iter()
                .any(|(l, m, _)| *l == s.label && *m == s.measured)
            {
                continue;
            }
            let ink = if s.measured {
                MEASURED
            } else {
                models += 1;
                colour(models - 1)
            };
            inks.push((s.label.clone(), s.measured, ink));
        }
        Inks(inks)
    }

    pub fn of(&self, s: &Series) -> RGBColor {
        self.0
            .iter()
            .find(|(l, m, _)| *l == s.label && *m == s.measured)
            .map_or(PALETTE[0], |e| e.2)
    }

    /// The legend of the lines, measured records first as they are drawn first.
    pub fn legend(&self) -> Legend {
        let (measured, models): (Vec<_>, Vec<_>) = self.0.iter().partition(|e| e.1);
        Legend(
            measured
                .into_iter()
                .chain(models)
                .map(|(label, _, ink)| Entry {
                    label: label.clone(),
                    ink: *ink,
                    mark: Mark::Line,
                })
                .collect(),
        )
    }
}

/// What an entry shows beside its label.
#[derive(Clone, Copy)]
pub(crate) enum Mark {
    Line,
    Dashed,
    Dot,
}

pub(crate) struct Entry {
    pub label: String,
    pub ink: RGBColor,
    pub mark: Mark,
}

/// A figure's legend: entries in rows, centred.
pub(crate) struct Legend(pub Vec<Entry>);

const FONT_SIZE: u32 = 18;
const SWATCH: i32 = 28;
/// Between a swatch and its label, and between entries.
const GAP: i32 = 8;
const SPACING: i32 = 30;
const ROW: i32 = 24;
/// Room the strip leaves at its sides and below its last row.
const SIDE: i32 = 20;
const BELOW: i32 = 8;

impl Legend {
    /// Draws the legend in a strip across the top of `area` and returns the area below it; a
    /// legend of one entry or none takes no room (an axis label names a lone line).
    pub fn above<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
    ) -> Result<DrawingArea<DB, Shift>, Box<dyn Error + Send + Sync>>
    where
        DB::ErrorType: 'static,
    {
        if self.0.len() < 2 {
            return Ok(area.clone());
        }
        let style = TextStyle::from((FONT, FONT_SIZE)).pos(Pos::new(HPos::Left, VPos::Center));
        let widths = self
            .0
            .iter()
            .map(|e| {
                let (w, _) = area.estimate_text_size(&e.label, &style)?;
                Ok(SWATCH + GAP + w as i32)
            })
            .collect::<Result<Vec<i32>, Box<dyn Error + Send + Sync>>>()?;
        let room = area.dim_in_pixel().0 as i32 - 2 * SIDE;
        let mut rows: Vec<Vec<usize>> = vec![Vec::new()];
        let mut used = 0;
        for (i, &w) in widths.iter().enumerate() {
            let row = rows.last_mut().expect("rows start with one");
            if !row.is_empty() && used + SPACING + w > room {
                rows.push(vec![i]);
                used = w;
            } else {
                used += if row.is_empty() { w } else { SPACING + w };
                row.push(i);
            }
        }
        let (strip, rest) = area.split_vertically(rows.len() as i32 * ROW + BELOW);
        let width = area.dim_in_pixel().0 as i32;
        for (r, row) in rows.iter().enumerate() {
            let row_width: i32 =
                row.iter().map(|&i| widths[i]).sum::<i32>() + SPACING * (row.len() as i32 - 1);
            let mut x = (width - row_width) / 2;
            let y = r as i32 * ROW + ROW / 2;
            for &i in row {
                let e = &self.0[i];
                swatch(&strip, e, (x, y))?;
                strip.draw(&Text::new(e.label.as_str(), (x + SWATCH + GAP, y), &style))?;
                x += widths[i] + SPACING;
            }
        }
        Ok(rest)
    }
}

fn swatch<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    e: &Entry,
    (x, y): (i32, i32),
) -> Result<(), Box<dyn Error + Send + Sync>>
where
    DB::ErrorType: 'static,
{
    let line = e.ink.stroke_width(2);
    match e.mark {
        Mark::Line => area.draw(&PathElement::new([(x, y), (x + SWATCH, y)], line))?,
        Mark::Dashed => {
            for start in (x..x + SWATCH).step_by(11) {
                area.draw(&PathElement::new([(start, y), (start + 6, y)], line))?;
            }
        }
        Mark::Dot => area.draw(&Circle::new((x + SWATCH / 2, y), 4, e.ink.filled()))?,
    }
    Ok(())
}
