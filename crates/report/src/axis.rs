//! Robust axis ranges and drawable runs of points.

/// One axis: its shown range and whether it is logarithmic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Axis {
    pub lo: f64,
    pub hi: f64,
    pub log: bool,
}

impl Axis {
    /// Whether `v` can be placed on an axis of this kind.
    pub fn drawable(log: bool, v: f64) -> bool {
        v.is_finite() && (!log || v > 0.0)
    }

    /// The range of the drawable `values`, widened by `pad` (a fraction of the span, or of the
    /// decades on a log axis) on each side; `None` when no value is drawable. A constant still
    /// gets a non-zero range, so it draws as a line in the middle.
    pub fn fit(values: impl IntoIterator<Item = f64>, log: bool, pad: f64) -> Option<Axis> {
        let (lo, hi) = values
            .into_iter()
            .filter(|&v| Axis::drawable(log, v))
            .fold(None, |acc: Option<(f64, f64)>, v| match acc {
                None => Some((v, v)),
                Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
            })?;
        let (lo, hi) = if log {
            let decades = (hi / lo).ln();
            if decades == 0.0 {
                (lo / 2.0, hi * 2.0)
            } else {
                let f = (decades * pad).exp();
                (lo / f, hi * f)
            }
        } else {
            let span = hi - lo;
            if span == 0.0 {
                let d = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
                (lo - d, hi + d)
            } else if span.is_finite() {
                (lo - span * pad, hi + span * pad)
            } else {
                (lo, hi)
            }
        };
        Some(Axis { lo, hi, log })
    }
}

/// The drawable runs of `(x, y)`: a non-drawable point splits the line rather than sending it
/// to a corner of the plot. With `window`, lines are also cut at `x = a` and `x = b`, because
/// plotters does not clip a line to its panel.
pub(crate) fn runs(
    x: &[f64],
    y: &[f64],
    xa: Axis,
    ya: Axis,
    window: Option<(f64, f64)>,
) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    let mut run: Vec<(f64, f64)> = Vec::new();
    let mut prev: Option<(f64, f64)> = None;
    for (&px, &py) in x.iter().zip(y) {
        if !(Axis::drawable(xa.log, px) && Axis::drawable(ya.log, py)) {
            out.extend((!run.is_empty()).then(|| std::mem::take(&mut run)));
            prev = None;
            continue;
        }
        let p = (px, py);
        match (window, prev) {
            (None, _) => run.push(p),
            (Some((a, b)), None) => {
                if (a..=b).contains(&px) {
                    run.push(p);
                }
            }
            (Some((a, b)), Some(q)) => match clip_to_window(q, p, a, b) {
                Some((s, e)) => {
                    if run.last() != Some(&s) {
                        out.extend((!run.is_empty()).then(|| std::mem::take(&mut run)));
                        run.push(s);
                    }
                    run.push(e);
                }
                None => out.extend((!run.is_empty()).then(|| std::mem::take(&mut run))),
            },
        }
        prev = Some(p);
    }
    out.extend((!run.is_empty()).then_some(run));
    out
}

/// The part of the segment `q`-`p` with `a <= x <= b`, if any; an end already inside is
/// returned unchanged so consecutive pieces join.
fn clip_to_window(
    q: (f64, f64),
    p: (f64, f64),
    a: f64,
    b: f64,
) -> Option<((f64, f64), (f64, f64))> {
    let at = |t: f64| (q.0 + t * (p.0 - q.0), q.1 + t * (p.1 - q.1));
    let dx = p.0 - q.0;
    let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
    if dx == 0.0 {
        if !(a..=b).contains(&q.0) {
            return None;
        }
    } else {
        let (ta, tb) = ((a - q.0) / dx, (b - q.0) / dx);
        t0 = t0.max(ta.min(tb));
        t1 = t1.min(ta.max(tb));
        if t0 > t1 {
            return None;
        }
    }
    let start = if t0 == 0.0 { q } else { at(t0) };
    let end = if t1 == 1.0 { p } else { at(t1) };
    Some((start, end))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_and_nonfinite_values_still_give_a_range() {
        let a = Axis::fit([3.0, f64::NAN, 3.0, f64::INFINITY], false, 0.05).unwrap();
        assert!(a.lo < 3.0 && a.hi > 3.0);
        let z = Axis::fit([0.0, 0.0], false, 0.05).unwrap();
        assert_eq!((z.lo, z.hi), (-1.0, 1.0));
        let l = Axis::fit([-1.0, 0.0, 10.0], true, 0.0).unwrap();
        assert_eq!((l.lo, l.hi), (5.0, 20.0));
        assert!(Axis::fit([f64::NAN], false, 0.05).is_none());
        assert!(Axis::fit([0.0, -2.0], true, 0.05).is_none());
    }

    #[test]
    fn runs_split_at_gaps_and_clip_to_the_window() {
        let lin = Axis {
            lo: 0.0,
            hi: 10.0,
            log: false,
        };
        let x = [0.0, 1.0, 2.0, 3.0, 4.0];
        let y = [0.0, 1.0, f64::NAN, 3.0, 4.0];
        assert_eq!(
            runs(&x, &y, lin, lin, None),
            vec![vec![(0.0, 0.0), (1.0, 1.0)], vec![(3.0, 3.0), (4.0, 4.0)]]
        );
        let y = [0.0, 1.0, 2.0, 3.0, 4.0];
        assert_eq!(
            runs(&x, &y, lin, lin, Some((0.5, 2.5))),
            vec![vec![(0.5, 0.5), (1.0, 1.0), (2.0, 2.0), (2.5, 2.5)]]
        );
    }
}
