//! The calibration problem in free coordinates, and its local refinement: Levenberg-Marquardt on
//! the L2 cost, then successive linear programs on the L1 cost of Eq. (13) (see `l1.rs`).

use super::basis::Basis;
use super::blocks;
use super::robust::RobustLoss;
use crate::error::{check_cancel, Error, Result};
use crate::model::{cost, Loss, MatrixCache, Params, Sensor, NAMES, N_PARAMS};
use crate::optim::Objective;
use nalgebra::{DMatrix, DVector};
use std::sync::atomic::{AtomicBool, Ordering};

/// A least-squares problem in free coordinates z: its residuals and their Jacobian at z. The
/// accelerometer's [`Fit`] and the gyroscope's closure problem both are one, and share
/// [`levenberg_marquardt`].
pub trait Linearize {
    /// Residuals (n) and their Jacobian d e / d z (n x p) at z.
    fn linearize(&self, z: &[f64]) -> Result<(DVector<f64>, DMatrix<f64>)>;

    /// The sum of squared residuals at z where it is much cheaper than [`Linearize::linearize`]
    /// (then a rejected trial costs no Jacobian); None: the trial is linearized.
    fn cost(&self, _z: &[f64]) -> Result<Option<f64>> {
        Ok(None)
    }

    /// Levenberg-Marquardt stops before a trial whose Gauss-Newton prediction gains less than
    /// this fraction of the cost (0: never; the accelerometer polishes to the last bit).
    fn converged_gain(&self) -> f64 {
        0.0
    }
}

impl Linearize for Fit<'_> {
    fn linearize(&self, z: &[f64]) -> Result<(DVector<f64>, DMatrix<f64>)> {
        Fit::linearize(self, z)
    }
}

/// Static raw means, gravity and the map from free coordinates to parameters.
#[derive(Debug, Clone)]
pub struct Fit<'a> {
    pub raw: &'a [f64],
    pub g: f64,
    pub theta0: [f64; N_PARAMS],
    pub basis: &'a Basis,
    /// Looked at while a Jacobian is built and decomposed: on a million rows each takes
    /// seconds ([`crate::error::never_cancelled`] for a fit nobody cancels).
    pub cancel: &'a AtomicBool,
}

impl Fit<'_> {
    /// theta = theta0 + B z.
    pub fn theta(&self, z: &[f64]) -> [f64; N_PARAMS] {
        let mut theta = [0.0; N_PARAMS];
        self.basis.apply(&self.theta0, z, &mut theta);
        theta
    }

    /// The cost at z; +inf where the parameters are not a valid model.
    pub fn cost(&self, z: &[f64], loss: Loss) -> f64 {
        self.cost_cached(z, loss, &mut MatrixCache::default())
    }

    /// [`Fit::cost`] keeping M^-1 in `cache` for the next point.
    #[inline]
    pub fn cost_cached(&self, z: &[f64], loss: Loss, cache: &mut MatrixCache) -> f64 {
        let theta = self.theta(z);
        if !theta.iter().all(|v| v.is_finite()) {
            return f64::INFINITY;
        }
        // theta0 was validated and z is finite: the preparation's own checks suffice. The
        // Sensor is used where it is built, never moved (a 440-byte copy per point).
        match Sensor::prepare_cached(Params(theta), cache) {
            Ok(ref sensor) => cost(sensor, self.raw, self.g, loss),
            Err(_) => f64::INFINITY,
        }
    }

    /// Residuals (n) and their Jacobian d e / d z (n x p) at z.
    pub fn linearize(&self, z: &[f64]) -> Result<(DVector<f64>, DMatrix<f64>)> {
        let sensor = Sensor::new(Params(self.theta(z)))?;
        let (jac_theta, res) =
            crate::model::jacobian_cancellable(&sensor, self.raw, self.g, self.cancel)?;
        let n = res.len();
        let jz = blocks::from_fn(n, self.basis.len(), "the Jacobian", self.cancel, |i, c| {
            let row = &jac_theta[i * N_PARAMS..(i + 1) * N_PARAMS];
            self.basis.columns()[c]
                .entries
                .iter()
                .map(|&(k, coef)| coef * row[k])
                .sum()
        })?;
        Ok((DVector::from_vec(res), jz))
    }

    /// Refuses designs that leave a free coordinate unobservable at z. Each column of the
    /// Jacobian is put in physical units (times |K_j| for K, g for b, 1 for S, |K_j|/g for K2),
    /// so that every column of a good design is about g sqrt(n) long; the smallest singular value
    /// must then exceed 1e-4 g sqrt(n). Over well-spread designs it is above 0.1 g sqrt(n); with
    /// all positions in one plane it is below 1e-8.
    pub fn check_observable(&self, z: &[f64]) -> Result<()> {
        self.check_observable_with(z, self.linearize(z)?.1)
    }

    /// [`Fit::check_observable`] with the Jacobian d e / d z at z already computed.
    pub fn check_observable_with(&self, z: &[f64], mut jz: DMatrix<f64>) -> Result<()> {
        let theta = self.theta(z);
        for (c, mut col) in jz.column_iter_mut().enumerate() {
            check_cancel(self.cancel)?;
            let (i, _) = self.basis.columns()[c].entries[0];
            col *= physical_unit(&theta, i, self.g);
        }
        let floor = 1e-4 * self.g * (self.raw.len() as f64 / 3.0).sqrt();
        let svd = bounded_svd(jz, self.cancel)?;
        let s = &svd.singular_values;
        let (imin, smin) = s.argmin();
        if smin > floor {
            return Ok(());
        }
        let Some(v_t) = svd.v_t.as_ref() else {
            return Err(unobservable("a combination of the parameters"));
        };
        let direction: Vec<String> = (0..self.basis.len())
            .filter(|&c| v_t[(imin, c)].abs() > 0.2)
            .map(|c| column_name(self.basis, c))
            .collect();
        Err(unobservable(&format!(
            "the combination of {} (smallest singular value {:.1e} g sqrt(n), expected above 1e-4)",
            direction.join(", "),
            smin / floor * 1e-4
        )))
    }

    /// Scale of the free coordinates for a search from z: sqrt(diag((J^T J)^+)) times the RMS
    /// residual there, with the pseudo-inverse cut at relative singular value 1e-4 (of J with
    /// unit columns), so that a direction the data barely see (the rotation under the free gauge)
    /// does not get a huge scale.
    pub fn search_scale(&self, z: &[f64]) -> Result<Vec<f64>> {
        let (r, j) = self.linearize(z)?;
        let rms = (r.norm_squared() / r.len() as f64)
            .sqrt()
            .max(1e-12 * self.g);
        let (unit, norms) = unit_columns_cancellable(&j, self.cancel)?;
        let svd = bounded_svd(unit, self.cancel)?;
        let Some(v_t) = svd.v_t.as_ref() else {
            return Err(Error::NotConverged(
                "no singular vectors at the preset".into(),
            ));
        };
        let s = &svd.singular_values;
        let cut = 1e-4 * s.max();
        Ok((0..j.ncols())
            .map(|c| {
                let var: f64 = (0..s.len())
                    .filter(|&k| s[k] > cut)
                    .map(|k| (v_t[(k, c)] / s[k]).powi(2))
                    .sum();
                (var.sqrt() / norms[c] * rms).max(1e-300)
            })
            .collect())
    }

    /// B (B^T J^T J B)^+ B^T for the Jacobian `jz` = d e / d z, 15 x 15 row-major: the
    /// covariance of theta = theta0 + B z per unit residual variance (times sigma_e^2 it is the
    /// Cramer-Rao bound when sigma_e is the true noise); NaN where the eigen-decomposition
    /// fails. Computed as the Python package's `_covariance` does: columns of J B scaled to
    /// unit norm ([`unit_columns`]), eigenvalues of the normal matrix below 1e-13 of the
    /// largest dropped. Runs where the calibration runs, so that a batch computes its
    /// covariances in parallel. [`Error::Cancelled`] once the fit's flag is set.
    pub fn unit_covariance(&self, jz: &DMatrix<f64>) -> Result<Vec<f64>> {
        let (scaled, norms) = unit_columns_cancellable(jz, self.cancel)?;
        Ok(
            match scaled_pseudo_inverse(&blocks::gram(&scaled, self.cancel)?, &norms) {
                Some(inverse) => through_basis(self.basis, &inverse),
                None => vec![f64::NAN; N_PARAMS * N_PARAMS],
            },
        )
    }
}

/// (J^T J)^+ from the normal matrix of J's unit columns (`scaled_normal`) and the columns'
/// norms: eigenvalues below 1e-13 of the largest dropped (the Python package's
/// `_pseudo_inverse`); None where the eigen-decomposition fails.
pub(crate) fn scaled_pseudo_inverse(
    scaled_normal: &DMatrix<f64>,
    norms: &[f64],
) -> Option<DMatrix<f64>> {
    let eigen = nalgebra::SymmetricEigen::try_new(scaled_normal.clone(), f64::EPSILON, 1000)?;
    let largest = eigen.eigenvalues.amax();
    let inverse_values = eigen.eigenvalues.map(|w| {
        if w.abs() > 1e-13 * largest {
            1.0 / w
        } else {
            0.0
        }
    });
    let vectors = &eigen.eigenvectors;
    let scaled_inverse = vectors * DMatrix::from_diagonal(&inverse_values) * vectors.transpose();
    let p = scaled_normal.ncols();
    Some(DMatrix::from_fn(p, p, |a, b| {
        scaled_inverse[(a, b)] / (norms[a] * norms[b])
    }))
}

/// B C B^T for a covariance C of the free coordinates: the parameters' covariance, row-major.
pub(crate) fn through_basis(basis: &Basis, inverse: &DMatrix<f64>) -> Vec<f64> {
    let b = DMatrix::from_row_slice(basis.params(), basis.len(), &basis.dense());
    let covariance = &b * inverse * b.transpose();
    // Symmetric: its column-major entries are its row-major ones.
    covariance.iter().copied().collect()
}

/// (J^T J)^+ (p x p) for the Jacobian `jz`: [`scaled_pseudo_inverse`] of its unit columns'
/// normal matrix; None where the eigen-decomposition fails.
pub(crate) fn normal_pseudo_inverse(jz: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let (scaled, norms) = unit_columns(jz);
    scaled_pseudo_inverse(&(scaled.transpose() * &scaled), &norms)
}

/// J with each column divided by its norm, and the norms (a zero column's taken as 1: it stays
/// zero, and dividing by its norm again gives no NaN).
pub(crate) fn unit_columns(j: &DMatrix<f64>) -> (DMatrix<f64>, Vec<f64>) {
    let norms = column_norms(j);
    let unit = DMatrix::from_fn(j.nrows(), j.ncols(), |i, c| j[(i, c)] / norms[c]);
    (unit, norms)
}

/// [`unit_columns`], the copy made in blocks of rows that poll `cancel` ([`Error::Cancelled`])
/// and allocated fallibly.
pub(crate) fn unit_columns_cancellable(
    j: &DMatrix<f64>,
    cancel: &AtomicBool,
) -> Result<(DMatrix<f64>, Vec<f64>)> {
    let norms = column_norms(j);
    let unit = blocks::from_fn(j.nrows(), j.ncols(), "the Jacobian", cancel, |i, c| {
        j[(i, c)] / norms[c]
    })?;
    Ok((unit, norms))
}

/// The norm of each column of J (a zero column's taken as 1).
fn column_norms(j: &DMatrix<f64>) -> Vec<f64> {
    j.column_iter()
        .map(|c| match c.norm() {
            0.0 => 1.0,
            norm => norm,
        })
        .collect()
}

/// Rows reduced at once by [`reduce_rows`]: a few milliseconds of work between two looks at the
/// cancel flag.
const REDUCED_ROWS: usize = 4096;

#[cfg(test)]
pub(super) const REDUCED_ROWS_FOR_TESTS: usize = REDUCED_ROWS;

/// R (p x p) with R^T R = M^T M for a tall M, by the QR of blocks of rows each stacked under the
/// R so far: the singular values and right singular vectors of M, in O(n p^2) work that polls
/// `cancel` between blocks (the SVD of a million rows would not). Short matrices are kept.
pub(super) fn reduce_rows(m: DMatrix<f64>, cancel: &AtomicBool) -> Result<DMatrix<f64>> {
    let p = m.ncols();
    if m.nrows() <= REDUCED_ROWS || p == 0 {
        return Ok(m);
    }
    let mut r = DMatrix::zeros(0, p);
    for start in (0..m.nrows()).step_by(REDUCED_ROWS) {
        check_cancel(cancel)?;
        let rows = REDUCED_ROWS.min(m.nrows() - start);
        let above = r.nrows();
        let stacked = DMatrix::from_fn(above + rows, p, |i, c| {
            if i < above {
                r[(i, c)]
            } else {
                m[(start + i - above, c)]
            }
        });
        r = stacked.qr().r();
    }
    Ok(r)
}

/// An SVD that cannot hang: non-finite entries are refused, the iterations are bounded, and a
/// tall matrix is first reduced to its R ([`reduce_rows`], cancellable).
pub(crate) fn bounded_svd(
    m: DMatrix<f64>,
    cancel: &AtomicBool,
) -> Result<nalgebra::SVD<f64, nalgebra::Dyn, nalgebra::Dyn>> {
    let not_converged = || {
        Error::invalid(
            "raw",
            "data whose Jacobian could not be decomposed",
            "raw outputs and g of a plausible sensor (check their units)",
        )
    };
    if !m.iter().all(|v| v.is_finite()) {
        return Err(not_converged());
    }
    let m = reduce_rows(m, cancel)?;
    m.try_svd(false, true, f64::EPSILON, 1000)
        .ok_or_else(not_converged)
}

/// The size of a unit change of parameter i in the residual's terms (see check_observable).
fn physical_unit(theta: &[f64; N_PARAMS], i: usize, g: f64) -> f64 {
    match i {
        0..=2 => theta[i].abs(),
        3..=5 => g,
        6..=11 => 1.0,
        _ => theta[i - 12].abs() / g,
    }
}

fn unobservable(what: &str) -> Error {
    Error::invalid(
        "raw",
        format!("positions that leave {what} unobservable"),
        "positions spread over the sphere (for instance positions(45)), or fewer free parameters \
         (fix=...)",
    )
}

fn column_name(basis: &Basis, c: usize) -> String {
    let names: Vec<&str> = basis.columns()[c]
        .entries
        .iter()
        .map(|&(i, _)| NAMES[i])
        .collect();
    names.join("+")
}

/// The calibration cost as an optimizer objective on the free coordinates.
pub struct CostObjective<'a> {
    pub fit: Fit<'a>,
    pub loss: Loss,
    /// Indices of the coordinates searched; the others stay at their values in `z`.
    pub active: Vec<usize>,
    pub z: Vec<f64>,
    /// M^-1 of the last point: a stage that moves only b0 or K2 reuses it.
    pub cache: MatrixCache,
    /// Looked at before every point: on large data one evaluation takes milliseconds.
    pub cancel: &'a AtomicBool,
}

impl Objective for CostObjective<'_> {
    fn evaluate(&mut self, points: &[f64], dim: usize, values: &mut [f64]) -> Result<()> {
        // Every point overwrites all active coordinates, so `z` serves as the scratch buffer.
        for (p, v) in points.chunks_exact(dim).zip(values.iter_mut()) {
            check_cancel(self.cancel)?;
            for (&c, &x) in self.active.iter().zip(p) {
                self.z[c] = x;
            }
            *v = self.fit.cost_cached(&self.z, self.loss, &mut self.cache);
        }
        Ok(())
    }
}

/// A least-squares problem as Levenberg-Marquardt sees it: its cost and its normal equations.
pub trait LeastSquares {
    /// The cost at z (the sum of squared residuals, or of a robust loss's terms); an error or a
    /// non-finite value rejects the point.
    fn cost(&self, z: &[f64]) -> Result<f64>;
    /// The cost at z, with J^T W J into `jtj` and J^T W r into `jtr` (W: the loss's weights,
    /// the identity for squares), so that the Gauss-Newton step solves jtj d = -jtr.
    fn normal_equations(
        &self,
        z: &[f64],
        jtj: &mut DMatrix<f64>,
        jtr: &mut DVector<f64>,
    ) -> Result<f64>;
    /// Polled once per iteration: true ends the run with [`Error::Cancelled`] (a Ctrl-C).
    fn cancelled(&self) -> bool {
        false
    }

    /// Whether an accepted step that lowered the cost by `gain` to `cost` and moved the
    /// coordinates by `moved` (sum of step_k^2 (J^T J)_kk) ends the run. Default: the gain
    /// under 1e-15 of the cost and the move under 1e-12 of it.
    fn converged(&self, gain: f64, cost: f64, moved: f64) -> bool {
        gain <= 1e-15 * cost && moved <= 1e-12 * cost
    }

    /// Whether the run may also end before a trial, when the step's predicted gain (of the
    /// linearised problem, with little damping) is already [`LeastSquares::converged`]: saves
    /// a pass over the data where each pass is costly. Default: no.
    fn stops_on_prediction(&self) -> bool {
        false
    }
}

impl LeastSquares for Fit<'_> {
    fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }

    fn cost(&self, z: &[f64]) -> Result<f64> {
        Ok(self.linearize(z)?.0.norm_squared())
    }

    fn normal_equations(
        &self,
        z: &[f64],
        jtj: &mut DMatrix<f64>,
        jtr: &mut DVector<f64>,
    ) -> Result<f64> {
        let (r, j) = self.linearize(z)?;
        (*jtj, *jtr) = blocks::normal_equations(&j, &r, self.cancel)?;
        Ok(r.norm_squared())
    }
}

/// Levenberg-Marquardt on the accelerometer's sum of squared residuals ([`minimize_squares`]);
/// [`Error::Cancelled`] once `cancel` or the fit's own flag is set. Returns whether it converged
/// (false: it ended on its cap of [`MAX_LM_STEPS`] accepted steps).
pub fn levenberg_marquardt(
    fit: &Fit,
    z: &mut [f64],
    nfev: &mut usize,
    cancel: &AtomicBool,
) -> Result<bool> {
    check_cancel(cancel)?;
    minimize_squares_counted(fit, z, nfev).map(|descent| descent.converged)
}

/// The cap on accepted Levenberg-Marquardt steps: a run that reaches it has not converged.
pub const MAX_LM_STEPS: usize = 500;
/// Trials in a row that fail to lower the cost before Levenberg-Marquardt stops: the damping has
/// then grown some 4^40 times, so no step can lower the cost at floating-point resolution (a
/// stationary point, a convergence).
const MAX_LM_REJECTIONS: usize = 40;

/// How a Levenberg-Marquardt run ended.
struct Descent {
    /// J^T W J at the final z.
    normal: DMatrix<f64>,
    accepted: usize,
    /// False when the run ended on [`MAX_LM_STEPS`] rather than on a convergence test.
    converged: bool,
}

/// Levenberg-Marquardt from z, with Marquardt's column scaling so the damping does not depend
/// on the parameters' units. Stops when an accepted step is [`LeastSquares::converged`] (by
/// default: it changes the cost by less than 1e-15 of it and moves no coordinate by more than
/// 1e-6 of the residual norm), or when 40 trials in a row fail, or after [`MAX_LM_STEPS`] accepted steps.
/// Adds its evaluations to `nfev`. A trial point is only costed; the normal equations are
/// formed where a step is accepted. Returns J^T W J at the final z, and whether the run converged
/// (false: it ended on [`MAX_LM_STEPS`]).
pub fn minimize_squares(
    problem: &dyn LeastSquares,
    z: &mut [f64],
    nfev: &mut usize,
) -> Result<(DMatrix<f64>, bool)> {
    minimize_squares_counted(problem, z, nfev).map(|descent| (descent.normal, descent.converged))
}

/// [`minimize_squares`], with the number of accepted steps and whether it converged.
fn minimize_squares_counted(
    problem: &dyn LeastSquares,
    z: &mut [f64],
    nfev: &mut usize,
) -> Result<Descent> {
    let p = z.len();
    let (mut jtj, mut jtr) = (DMatrix::zeros(p, p), DVector::zeros(p));
    let mut current = problem.normal_equations(z, &mut jtj, &mut jtr)?;
    *nfev += 1;
    let mut lambda = 1e-3;
    let (mut accepted, mut rejected) = (0, 0);
    let mut trial = vec![0.0; p];
    let mut converged = false;
    while accepted < MAX_LM_STEPS && rejected < MAX_LM_REJECTIONS && current > 0.0 {
        if problem.cancelled() {
            return Err(Error::Cancelled);
        }
        let scale = DVector::from_fn(p, |k, _| jtj[(k, k)].max(1e-300));
        let mut damped = jtj.clone();
        for k in 0..p {
            damped[(k, k)] += lambda * scale[k];
        }
        let Some(step) = damped.cholesky().map(|c| c.solve(&(-&jtr))) else {
            lambda *= 10.0;
            rejected += 1;
            continue;
        };
        if problem.stops_on_prediction() && lambda <= 1e-3 {
            // cost(z + d) ~ cost + 2 d.J^T r + d^T J^T J d.
            let predicted = -(2.0 * step.dot(&jtr) + step.dot(&(&jtj * &step)));
            let moved: f64 = (0..p).map(|k| step[k] * step[k] * scale[k]).sum();
            if problem.converged(predicted, current, moved) {
                converged = true;
                break;
            }
        }
        for k in 0..p {
            trial[k] = z[k] + step[k];
        }
        *nfev += 1;
        match problem.cost(&trial) {
            Ok(cost) if cost < current => {
                let gain = current - cost;
                // How far the step moved, coordinate by coordinate, in residual units: a
                // step along a weakly observed combination is long though its gain is small.
                let moved: f64 = (0..p).map(|k| step[k] * step[k] * scale[k]).sum();
                z.copy_from_slice(&trial);
                current = problem.normal_equations(z, &mut jtj, &mut jtr)?;
                accepted += 1;
                lambda = (lambda / 3.0).max(1e-15);
                rejected = 0;
                if problem.converged(gain, current, moved) {
                    converged = true;
                    break;
                }
            }
            _ => {
                lambda *= 4.0;
                rejected += 1;
            }
        }
    }
    // An exact fit, or no step that lowers the cost, is a convergence too; only the cap is not.
    converged |= accepted < MAX_LM_STEPS;
    Ok(Descent {
        normal: jtj,
        accepted,
        converged,
    })
}

/// Where [`levenberg_marquardt_cancellable`] ended: its accepted steps, whether it converged
/// (false: it ended on [`MAX_LM_STEPS`]), and the residuals and Jacobian at the final z.
#[derive(Debug, Clone)]
pub struct Polished {
    pub accepted: usize,
    pub converged: bool,
    pub residuals: DVector<f64>,
    pub jacobian: DMatrix<f64>,
}

/// A [`Linearize`] problem under a loss as [`minimize_squares`] sees it, with a cancel flag: one
/// Levenberg-Marquardt serves the problems that give residuals and Jacobians (the gyroscope's
/// closure, the accelerometer's robust polish) and those that give normal equations (the
/// magnetometer's sums); a robust loss rescales the rows ([`RobustLoss::scale_rows`]).
struct Linearized<'a, P: ?Sized> {
    problem: &'a P,
    loss: RobustLoss,
    cancel: &'a AtomicBool,
}

impl<P: Linearize + ?Sized> LeastSquares for Linearized<'_, P> {
    fn cost(&self, z: &[f64]) -> Result<f64> {
        if self.loss == RobustLoss::Squares {
            if let Some(cost) = self.problem.cost(z)? {
                return Ok(cost);
            }
        }
        let r = self.problem.linearize(z)?.0;
        Ok(r.iter().map(|&e| self.loss.rho(e)).sum())
    }

    fn normal_equations(
        &self,
        z: &[f64],
        jtj: &mut DMatrix<f64>,
        jtr: &mut DVector<f64>,
    ) -> Result<f64> {
        let (mut r, mut j) = self.problem.linearize(z)?;
        let cost = match self.loss {
            RobustLoss::Squares => r.norm_squared(),
            loss => loss.scale_rows(&mut r, &mut j),
        };
        (*jtj, *jtr) = blocks::normal_equations(&j, &r, self.cancel)?;
        Ok(cost)
    }

    fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }

    fn converged(&self, gain: f64, cost: f64, moved: f64) -> bool {
        (gain <= 1e-15 * cost && moved <= 1e-12 * cost)
            || gain <= self.problem.converged_gain() * cost
    }

    fn stops_on_prediction(&self) -> bool {
        self.problem.converged_gain() > 0.0
    }
}

/// [`minimize_squares`] on a [`Linearize`] problem that looks at `cancel` once per iteration
/// ([`Error::Cancelled`] when it is set), returning the residuals and Jacobian at the
/// final z as well.
pub fn levenberg_marquardt_cancellable<P: Linearize + ?Sized>(
    problem: &P,
    z: &mut [f64],
    nfev: &mut usize,
    cancel: &AtomicBool,
) -> Result<Polished> {
    let (accepted, converged) =
        levenberg_marquardt_robust(problem, RobustLoss::Squares, z, nfev, cancel)?;
    let (residuals, jacobian) = problem.linearize(z)?;
    *nfev += 1;
    Ok(Polished {
        accepted,
        converged,
        residuals,
        jacobian,
    })
}

/// [`minimize_squares`] on the cost sum C^2 rho((e_i / C)^2) of a [`Linearize`] problem under
/// `loss` (scipy's robust least squares; squares for [`RobustLoss::Squares`]), looking at
/// `cancel` once per iteration. Returns the accepted steps and whether the run converged (false:
/// it ended on [`MAX_LM_STEPS`]).
pub fn levenberg_marquardt_robust<P: Linearize + ?Sized>(
    problem: &P,
    loss: RobustLoss,
    z: &mut [f64],
    nfev: &mut usize,
    cancel: &AtomicBool,
) -> Result<(usize, bool)> {
    let linearized = Linearized {
        problem,
        loss,
        cancel,
    };
    let descent = minimize_squares_counted(&linearized, z, nfev)?;
    Ok((descent.accepted, descent.converged))
}
