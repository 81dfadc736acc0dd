//! Normal equations gathered in blocks: Jacobian rows are collected, then folded into
//! `J^T J` by one triangular matrix product (faer), which is several times faster than a
//! rank-1 update per row.

use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::{Accum, MatMut, MatRef, Par};

/// `jtj += R R^T` for the first `filled` columns of `rows` (`np x filled`, column-major),
/// the lower triangle only (column-major; [`mirror_lower`] completes it once at the end).
pub(crate) fn fold_rows(jtj: &mut [f64], rows: &[f64], np: usize, filled: usize) {
    if filled == 0 {
        return;
    }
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

/// Copies the lower triangle of a column-major `np x np` matrix to its upper triangle,
/// which makes it the row-major symmetric matrix the optimisers take.
pub(crate) fn mirror_lower(jtj: &mut [f64], np: usize) {
    for col in 0..np {
        for row in col + 1..np {
            jtj[row * np + col] = jtj[col * np + row];
        }
    }
}
