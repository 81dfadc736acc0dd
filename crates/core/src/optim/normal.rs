//! Normal equations gathered in blocks: Jacobian rows are collected, then folded into
//! `J^T J` at once, which is several times faster than a rank-1 update per row: by one
//! triangular matrix product (faer, fused) or, for the portable kernels, by a hand-written
//! loop in a fixed order ([`crate::kernels`]).

use crate::kernels::{self, Level};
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
        // SAFETY: `level` says the CPU has AVX2.
        #[cfg(target_arch = "x86_64")]
        Level::Avx2 => unsafe { fold_avx2(jtj, rows, np, filled) },
        _ => fold_portable(jtj, rows, np, filled),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn fold_avx2(jtj: &mut [f64], rows: &[f64], np: usize, filled: usize) {
    fold_portable(jtj, rows, np, filled)
}

/// [`fold_rows`] unfused: each entry adds its products row by row in order, vectorised
/// across the entries of a column, so the vector width does not change the bits.
#[inline(always)]
fn fold_portable(jtj: &mut [f64], rows: &[f64], np: usize, filled: usize) {
    for col in 0..np {
        let dst = &mut jtj[col * np + col..(col + 1) * np];
        for r in rows[..np * filled].chunks_exact(np) {
            let c = r[col];
            dst.iter_mut().zip(&r[col..]).for_each(|(d, x)| *d += c * x);
        }
    }
}

/// Copies the lower triangle of a column-major `np x np` matrix to its upper triangle,
/// which makes it the row-major symmetric matrix the optimisers take.
pub(crate) fn mirror_lower(jtj: &mut [f64], np: usize) {
    for col in 0..np {
        for row in col + 1..np {
            jtj[row * np + col] = jtj[col * np + row];
        }
    }
}
