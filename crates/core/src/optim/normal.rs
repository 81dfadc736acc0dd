//! Normal equations gathered in blocks: Jacobian rows are collected, then folded into
//! `J^T J` at once, which is several times faster than a rank-1 update per row: by one
//! triangular matrix product (faer, fused) or, for the portable kernels, by a hand-written
//! loop in a fixed order ([`crate::kernels`]).

use crate::kernels::{self, Kernel, Level, MulAdd};
use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::{Accum, MatMut, MatRef, Par};

/// `jtj += R R^T` for the first `filled` columns of `rows` (`np x filled`, column-major),
/// the lower triangle only (column-major; [`mirror_lower`] completes it once at the end).
pub(crate) fn fold_rows(jtj: &mut [f64], rows: &[f64], np: usize, filled: usize) {
    if filled == 0 {
        return;
    }
    match kernels::level() {
        Level::Fma => {
            let r = MatRef::from_column_major_slice(&rows[..np * filled], np, filled);
            let dst = MatMut::from_column_major_slice_mut(jtj, np, np);
            triangular::matmul(
                dst,
                BlockStructure::TriangularLower,
                Accum::Add,
                r,
                BlockStructure::Rectangular,
                r.transpose(),
                BlockStructure::Rectangular,
                1.0,
                Par::Seq,
            );
        }
        level => kernels::run_at(
            level,
            PortableFold {
                jtj,
                rows,
                np,
                filled,
            },
        ),
    }
}

/// [`fold_portable`] as a kernel: compiled for AVX2 or the baseline, and unfused in both
/// (it ignores the multiply-add it is given), so the two give the same bits.
struct PortableFold<'a> {
    jtj: &'a mut [f64],
    rows: &'a [f64],
    np: usize,
    filled: usize,
}

impl Kernel for PortableFold<'_> {
    type Output = ();
    #[inline(always)]
    fn body<M: MulAdd>(self) {
        fold_portable(self.jtj, self.rows, self.np, self.filled)
    }
}

/// [`fold_rows`] unfused, hand-written: a block of `FOLD_COLS` columns by `FOLD_ROWS`
/// entries is summed over the rows in registers, then added to `jtj`. Every entry adds its
/// products row by row in order and the vectors run across entries, so the vector width
/// does not change the bits. The few upper-triangle entries of a diagonal block it also
/// computes are overwritten by [`mirror_lower`].
#[inline(always)]
fn fold_portable(jtj: &mut [f64], rows: &[f64], np: usize, filled: usize) {
    let rows = &rows[..np * filled];
    for c0 in (0..np).step_by(FOLD_COLS) {
        let nc = FOLD_COLS.min(np - c0);
        for i0 in (c0..np).step_by(FOLD_ROWS) {
            let mut acc = [[0.0; FOLD_ROWS]; FOLD_COLS];
            if i0 + FOLD_ROWS <= np && nc == FOLD_COLS {
                for r in rows.chunks_exact(np) {
                    let x: &[f64; FOLD_ROWS] =
                        r[i0..i0 + FOLD_ROWS].try_into().expect("a whole block");
                    for (acc, &a) in acc.iter_mut().zip(&r[c0..c0 + FOLD_COLS]) {
                        acc.iter_mut().zip(x).for_each(|(s, x)| *s += a * x);
                    }
                }
            } else {
                let nr = FOLD_ROWS.min(np - i0);
                for r in rows.chunks_exact(np) {
                    for (acc, &a) in acc.iter_mut().zip(&r[c0..c0 + nc]) {
                        acc.iter_mut()
                            .zip(&r[i0..i0 + nr])
                            .for_each(|(s, x)| *s += a * x);
                    }
                }
            }
            let nr = FOLD_ROWS.min(np - i0);
            for (c, acc) in acc.iter().enumerate().take(nc) {
                let dst = &mut jtj[(c0 + c) * np + i0..][..nr];
                dst.iter_mut().zip(acc).for_each(|(d, s)| *d += s);
            }
        }
    }
}

/// The register block of [`fold_portable`]: 4 x 8 sums, 8 AVX2 registers.
const FOLD_COLS: usize = 4;
const FOLD_ROWS: usize = 8;

/// Copies the lower triangle of a column-major `np x np` matrix to its upper triangle,
/// which makes it the row-major symmetric matrix the optimisers take.
pub(crate) fn mirror_lower(jtj: &mut [f64], np: usize) {
    for col in 0..np {
        for row in col + 1..np {
            jtj[row * np + col] = jtj[col * np + row];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_portable_fold_sums_each_entry_in_row_order_on_any_vector_width() {
        // Sizes that leave partial register blocks in both directions.
        let (np, filled) = (13, 37);
        let rows: Vec<f64> = (0..np * filled)
            .map(|i| ((i * 7919) % 101) as f64 / 50.0 - 1.0)
            .collect();
        let start: Vec<f64> = (0..np * np).map(|i| i as f64 * 0.25).collect();
        let mut expected = start.clone();
        for col in 0..np {
            for row in col..np {
                let s = rows.chunks_exact(np).fold(0.0, |s, r| s + r[col] * r[row]);
                expected[col * np + row] += s;
            }
        }
        let lower = |m: &[f64]| -> Vec<f64> {
            (0..np)
                .flat_map(|c| (c..np).map(move |r| (c, r)))
                .map(|(c, r)| m[c * np + r])
                .collect()
        };
        // Levels the CPU lacks run as the baseline: the assertion then still holds.
        for level in [Level::Baseline, Level::Avx2] {
            let mut jtj = start.clone();
            let fold = PortableFold {
                jtj: &mut jtj,
                rows: &rows,
                np,
                filled,
            };
            kernels::run_at(level, fold);
            assert_eq!(lower(&jtj), lower(&expected), "{level:?}");
        }
    }
}
