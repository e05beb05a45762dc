//! The L1 cost of Eq. (13) minimised exactly: successive linear programs. Each step solves the
//! linearised problem min_d sum_i |r_i + J_i d| (an L1 regression, an LP) by the simplex method
//! on a dense tableau, then backtracks until the true L1 cost goes down.

use super::fit::{unit_columns, Fit};
use crate::error::{check_cancel, Result};
use crate::model::Loss;
use nalgebra::{DMatrix, DVector};
use std::sync::atomic::AtomicBool;

/// Pivots one LP may take before giving up.
const MAX_PIVOTS: usize = 2000;

/// Linearisations the L1 polish may take.
pub const MAX_L1_STEPS: usize = 30;

/// The most rows (positions) whose L1 polish is solved: the tableau holds about 2 n^2 values
/// (64 MB at this n) and each pivot sweeps all of them (milliseconds between two looks at the
/// cancel flag). Beyond it a calibration with loss "l1" and the polish is refused up front.
pub const MAX_L1_ROWS: usize = 2048;

/// Minimises the L1 cost from z (at most [`MAX_L1_STEPS`] linearisations); never raises it. Adds
/// its evaluations to `nfev`; [`crate::Error::Cancelled`] once `cancel` is set (looked at every
/// linearisation). Returns whether it converged: false when it was still gaining at its cap, or
/// when a linearisation or its LP (at most [`MAX_PIVOTS`] pivots) failed.
pub fn minimize_l1(
    fit: &Fit,
    z: &mut [f64],
    nfev: &mut usize,
    cancel: &AtomicBool,
) -> Result<bool> {
    let mut best = fit.cost(z, Loss::L1);
    for _ in 0..MAX_L1_STEPS {
        check_cancel(cancel)?;
        let Ok((r, j)) = fit.linearize(z) else {
            return Ok(false);
        };
        *nfev += 1;
        let Some(step) = linear_l1_step(&r, &j, cancel)? else {
            return Ok(false);
        };
        let mut t = 1.0;
        let mut improved = false;
        for _ in 0..30 {
            let trial: Vec<f64> = z.iter().zip(step.iter()).map(|(a, d)| a + t * d).collect();
            *nfev += 1;
            let cost = fit.cost(&trial, Loss::L1);
            if cost < best {
                let gain = best - cost;
                best = cost;
                z.copy_from_slice(&trial);
                improved = gain > 1e-15 * best;
                break;
            }
            t *= 0.5;
        }
        if !improved {
            // No step of the LP's direction lowers the cost by more than rounding: an optimum.
            return Ok(true);
        }
    }
    Ok(false)
}

/// argmin_d sum |r + J d|, with J's columns scaled to unit norm for the pivoting.
fn linear_l1_step(
    r: &DVector<f64>,
    j: &DMatrix<f64>,
    cancel: &AtomicBool,
) -> Result<Option<DVector<f64>>> {
    let (scaled, norms) = unit_columns(j);
    let Some(d) = l1_regression(r, &scaled, cancel)? else {
        return Ok(None);
    };
    Ok(Some(DVector::from_fn(d.len(), |k, _| d[k] / norms[k])))
}

/// The LP  min sum(u + v)  s.t.  J (d+ - d-) - u + v = -r,  all variables >= 0, by the tableau
/// simplex with Bland's rule (no cycling), from the basis of u or v that makes each row feasible.
/// None past [`MAX_L1_ROWS`] rows or [`MAX_PIVOTS`] pivots; `cancel` is polled at every pivot.
fn l1_regression(
    r: &DVector<f64>,
    j: &DMatrix<f64>,
    cancel: &AtomicBool,
) -> Result<Option<Vec<f64>>> {
    let (n, p) = (j.nrows(), j.ncols());
    if n > MAX_L1_ROWS {
        return Ok(None);
    }
    let cols = 2 * p + 2 * n;
    let (u0, v0) = (2 * p, 2 * p + n);
    let mut tab = DMatrix::<f64>::zeros(n, cols + 1);
    let mut basis = vec![0usize; n];
    for i in 0..n {
        let sign = if -r[i] >= 0.0 { 1.0 } else { -1.0 };
        for k in 0..p {
            tab[(i, k)] = sign * j[(i, k)];
            tab[(i, p + k)] = -sign * j[(i, k)];
        }
        tab[(i, u0 + i)] = -sign;
        tab[(i, v0 + i)] = sign;
        tab[(i, cols)] = -sign * r[i];
        basis[i] = if sign > 0.0 { v0 + i } else { u0 + i };
    }
    let cost = |c: usize| if c >= u0 { 1.0 } else { 0.0 };
    let tol = 1e-11;
    for _ in 0..MAX_PIVOTS {
        check_cancel(cancel)?;
        let reduced =
            |c: usize| cost(c) - (0..n).map(|i| cost(basis[i]) * tab[(i, c)]).sum::<f64>();
        let Some(enter) = (0..cols).find(|&c| !basis.contains(&c) && reduced(c) < -tol) else {
            return Ok(Some(
                (0..p)
                    .map(|k| value(&tab, &basis, k) - value(&tab, &basis, p + k))
                    .collect(),
            ));
        };
        let leave = (0..n).filter(|&i| tab[(i, enter)] > tol).min_by(|&a, &b| {
            let (ra, rb) = (
                tab[(a, cols)] / tab[(a, enter)],
                tab[(b, cols)] / tab[(b, enter)],
            );
            ra.total_cmp(&rb).then(basis[a].cmp(&basis[b]))
        });
        let Some(leave) = leave else {
            return Ok(None);
        };
        pivot(&mut tab, leave, enter);
        basis[leave] = enter;
    }
    Ok(None)
}

fn value(tab: &DMatrix<f64>, basis: &[usize], c: usize) -> f64 {
    basis
        .iter()
        .position(|&b| b == c)
        .map_or(0.0, |i| tab[(i, tab.ncols() - 1)])
}

fn pivot(tab: &mut DMatrix<f64>, row: usize, col: usize) {
    let scale = tab[(row, col)];
    for c in 0..tab.ncols() {
        tab[(row, c)] /= scale;
    }
    for i in 0..tab.nrows() {
        if i != row {
            let factor = tab[(i, col)];
            if factor != 0.0 {
                for c in 0..tab.ncols() {
                    tab[(i, c)] -= factor * tab[(row, c)];
                }
            }
        }
    }
}
