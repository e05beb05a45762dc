//! Dense tall matrices (a Jacobian of n rows, n up to millions) built and multiplied in blocks of
//! rows, with a look at the cancel flag between blocks: one pass over a million-row Jacobian
//! takes tens of milliseconds, longer than the 0.1 s a Ctrl-C may wait when several run in a
//! row. Matrices of at most [`BLOCK_ROWS`] rows are handled in one piece, exactly as before
//! (the same floating-point operations, so small problems give bit-identical results).

use crate::error::{check_cancel, try_with_capacity, Result};
use nalgebra::{DMatrix, DVector};
use std::sync::atomic::AtomicBool;

/// Rows handled between two looks at the cancel flag: about a millisecond of work per column.
pub(crate) const BLOCK_ROWS: usize = 16_384;

/// The n x p matrix whose entry (i, c) is `entry(i, c)`, like `DMatrix::from_fn`, allocated
/// fallibly ([`crate::Error::OutOfMemory`] naming `what`) and filled column by column in blocks
/// of rows, polling `cancel` between blocks.
pub(crate) fn from_fn(
    n: usize,
    p: usize,
    what: &str,
    cancel: &AtomicBool,
    mut entry: impl FnMut(usize, usize) -> f64,
) -> Result<DMatrix<f64>> {
    if n <= BLOCK_ROWS {
        return Ok(DMatrix::from_fn(n, p, entry));
    }
    // Reserved, not zeroed: the pages are first touched in the polled loop below.
    let mut values = try_with_capacity(n.saturating_mul(p), what)?;
    for c in 0..p {
        for start in (0..n).step_by(BLOCK_ROWS) {
            check_cancel(cancel)?;
            values.extend((start..n.min(start + BLOCK_ROWS)).map(|i| entry(i, c)));
        }
    }
    Ok(DMatrix::from_vec(n, p, values))
}

/// (J^T J, J^T r) for a tall J (n x p) and r (n), summed over blocks of rows with a look at
/// `cancel` between blocks; no transposed copy of J is made.
pub(crate) fn normal_equations(
    j: &DMatrix<f64>,
    r: &DVector<f64>,
    cancel: &AtomicBool,
) -> Result<(DMatrix<f64>, DVector<f64>)> {
    let (n, p) = j.shape();
    if n <= BLOCK_ROWS {
        return Ok((j.transpose() * j, j.transpose() * r));
    }
    let (mut jtj, mut jtr) = (DMatrix::zeros(p, p), DVector::zeros(p));
    for start in (0..n).step_by(BLOCK_ROWS) {
        check_cancel(cancel)?;
        let rows = BLOCK_ROWS.min(n - start);
        let block = j.rows(start, rows);
        jtj += block.tr_mul(&block);
        jtr += block.tr_mul(&r.rows(start, rows));
    }
    Ok((jtj, jtr))
}

/// J^T J for a tall J, as [`normal_equations`] sums it.
pub(crate) fn gram(j: &DMatrix<f64>, cancel: &AtomicBool) -> Result<DMatrix<f64>> {
    let (n, p) = j.shape();
    if n <= BLOCK_ROWS {
        return Ok(j.transpose() * j);
    }
    let mut jtj = DMatrix::zeros(p, p);
    for start in (0..n).step_by(BLOCK_ROWS) {
        check_cancel(cancel)?;
        let block = j.rows(start, BLOCK_ROWS.min(n - start));
        jtj += block.tr_mul(&block);
    }
    Ok(jtj)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::{never_cancelled, Error};
    use std::sync::atomic::Ordering;

    fn tall(n: usize) -> (DMatrix<f64>, DVector<f64>) {
        let j = DMatrix::from_fn(n, 4, |i, c| {
            ((i * 7 + c * 3) % 11) as f64 - 5.0 + 0.25 * c as f64
        });
        let r = DVector::from_fn(n, |i, _| ((i * 5) % 13) as f64 - 6.0);
        (j, r)
    }

    #[test]
    fn blocks_give_the_one_piece_products() {
        let (j, r) = tall(3 * BLOCK_ROWS + 17);
        let (jtj, jtr) = normal_equations(&j, &r, never_cancelled()).unwrap();
        assert!((&jtj - j.transpose() * &j).amax() <= 1e-9 * jtj.amax());
        assert!((&jtr - j.transpose() * &r).amax() <= 1e-9 * jtr.amax());
        assert_eq!(gram(&j, never_cancelled()).unwrap(), jtj);
        let built = from_fn(j.nrows(), 4, "J", never_cancelled(), |i, c| j[(i, c)]).unwrap();
        assert_eq!(built, j);
    }

    #[test]
    fn a_set_flag_stops_every_helper_on_tall_matrices() {
        let (j, r) = tall(2 * BLOCK_ROWS);
        let stop = AtomicBool::new(true);
        assert!(matches!(
            normal_equations(&j, &r, &stop),
            Err(Error::Cancelled)
        ));
        assert!(matches!(gram(&j, &stop), Err(Error::Cancelled)));
        assert!(matches!(
            from_fn(j.nrows(), 4, "J", &stop, |_, _| 0.0),
            Err(Error::Cancelled)
        ));
        stop.store(false, Ordering::Relaxed);
        assert!(gram(&j, &stop).is_ok());
    }

    #[test]
    fn an_impossible_matrix_is_out_of_memory_not_an_abort() {
        let err = from_fn(
            usize::MAX / 4,
            4,
            "the Jacobian",
            never_cancelled(),
            |_, _| 0.0,
        )
        .unwrap_err();
        assert!(matches!(err, Error::OutOfMemory(ref m) if m.contains("the Jacobian")));
    }
}
