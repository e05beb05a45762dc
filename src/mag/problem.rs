//! The magnetometer's least-squares problem over all samples: its cost and normal equations,
//! accumulated without allocating, in parallel over blocks of samples for large n.

use super::model::{field_of, field_parts, residuals_of, sample_values, N_PARAMS};
use crate::calib::{Basis, LeastSquares};
use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, Ordering};

/// Below this many samples the sums run on the calling thread (no rayon, no allocation).
pub const PARALLEL_MIN: usize = 65_536;
/// Samples per parallel block, and between two looks at the cancel flag in a serial pass.
const BLOCK: usize = 16_384;
/// Entries of theta a sample's gradient has without the tie (cos_dip's is always 0 then).
const UNTIED: usize = N_PARAMS - 1;

/// The sample ranges of a serial pass over `n` samples, block by block ([`BLOCK`]), ending early
/// once `cancel` is set (the caller then sees the flag): Ctrl-C stops the pass within a block,
/// and the samples are visited in their order, so that the sums are those of a plain loop.
pub fn polled_blocks(
    n: usize,
    cancel: Option<&AtomicBool>,
) -> impl Iterator<Item = std::ops::Range<usize>> + '_ {
    (0..n.div_ceil(BLOCK))
        .take_while(move |_| !cancel.is_some_and(|c| c.load(Ordering::Relaxed)))
        .map(move |b| b * BLOCK..((b + 1) * BLOCK).min(n))
}

/// The loss on each residual: the core's ([`crate::calib::RobustLoss`], scipy's definitions),
/// squares, Huber or Cauchy with threshold k (units of the residual), minimised by iteratively
/// reweighted least squares inside Levenberg-Marquardt.
pub use crate::calib::RobustLoss;

/// Levenberg-Marquardt stops when a step gains and moves less than this fraction of the cost
/// per residual.
pub const CONVERGED: f64 = 1e-6;
/// Huber's threshold in units of the residuals' scale (95 % efficiency under Gaussian noise).
pub const HUBER_K: f64 = crate::calib::HUBER_EFFICIENT;
/// Cauchy's threshold in units of the residuals' scale (95 % efficiency under Gaussian noise).
pub const CAUCHY_K: f64 = crate::calib::CAUCHY_EFFICIENT;

/// The magnetometer's loss named `name` ("l2", "huber", "cauchy") with its threshold for
/// residuals of scale `sigma` (soft_l1, which the accelerometer's polish also offers, is not one).
pub fn parse_loss(name: &str, sigma: f64) -> Result<RobustLoss> {
    match name {
        "l2" => Ok(RobustLoss::Squares),
        "huber" => Ok(RobustLoss::Huber(HUBER_K * sigma)),
        "cauchy" => Ok(RobustLoss::Cauchy(CAUCHY_K * sigma)),
        other => Err(Error::invalid(
            "loss",
            format!("{other:?}"),
            "\"l2\", \"huber\" or \"cauchy\"",
        )),
    }
}

/// The data and model of one fit: theta = theta0 + B z.
#[derive(Clone, Copy)]
pub struct Problem<'a> {
    /// Raw samples m_i (n x 3, row-major).
    pub mag: &'a [f64],
    /// The accelerometer's unit "up" at each sample (n x 3), for the dip tie.
    pub up: Option<&'a [f64]>,
    /// F, the field magnitude (1 for the unit sphere).
    pub field: f64,
    pub theta0: [f64; N_PARAMS],
    pub basis: &'a Basis,
    /// Per-sample weights (coverage balance, 0 for excluded samples); None: all 1.
    pub weights: Option<&'a [f64]>,
    pub loss: RobustLoss,
    /// Scale of the dip residual, F sigma_r / sigma_s: puts its noise on the field residual's.
    pub dip_scale: f64,
    pub cancel: Option<&'a AtomicBool>,
}

/// What a pass over the samples sums.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pass {
    Cost,
    /// The cost and the normal equations.
    Normal,
    /// Those and the sandwich's bread and middle.
    Covariance,
}

/// Sums over samples (upper triangles, stride N_PARAMS): the cost, J^T W J and J^T W r (W the
/// IRLS weights beta w(e)), and for the sandwich covariance A^-1 M A^-1 of an M-estimator the
/// bread A = sum beta psi'(e) j j^T and the middle M = sum beta^2 phi(e) j j^T
/// ([`RobustLoss::slope`], [`RobustLoss::middle`]).
#[derive(Clone, Copy)]
pub struct Sums {
    pub cost: f64,
    pub jtj: [f64; N_PARAMS * N_PARAMS],
    pub jtr: [f64; N_PARAMS],
    pub bread: [f64; N_PARAMS * N_PARAMS],
    pub middle: [f64; N_PARAMS * N_PARAMS],
}

impl Sums {
    pub const ZERO: Sums = Sums {
        cost: 0.0,
        jtj: [0.0; N_PARAMS * N_PARAMS],
        jtr: [0.0; N_PARAMS],
        bread: [0.0; N_PARAMS * N_PARAMS],
        middle: [0.0; N_PARAMS * N_PARAMS],
    };

    fn add(mut self, other: &Sums) -> Sums {
        self.cost += other.cost;
        self.jtj
            .iter_mut()
            .zip(&other.jtj)
            .for_each(|(a, b)| *a += b);
        self.jtr
            .iter_mut()
            .zip(&other.jtr)
            .for_each(|(a, b)| *a += b);
        for (mine, theirs) in [
            (&mut self.bread, &other.bread),
            (&mut self.middle, &other.middle),
        ] {
            mine.iter_mut().zip(theirs).for_each(|(a, b)| *a += b);
        }
        self
    }
}

impl Problem<'_> {
    pub fn n(&self) -> usize {
        self.mag.len() / 3
    }

    pub fn theta(&self, z: &[f64]) -> [f64; N_PARAMS] {
        let mut theta = [0.0; N_PARAMS];
        self.basis.apply(&self.theta0, z, &mut theta);
        theta
    }

    /// The residuals at theta: (field residuals r_i, dip residuals s_i scaled, both n long; cut
    /// short once the cancel flag is set).
    pub fn residuals(&self, theta: &[f64; N_PARAMS]) -> (Vec<f64>, Vec<f64>) {
        polled_blocks(self.n(), self.cancel)
            .flatten()
            .map(|i| {
                let up = self.up.map(|u| &u[3 * i..3 * i + 3]);
                let (r, s) = sample_values(theta, self.field, &self.mag[3 * i..3 * i + 3], up);
                (r, s * self.dip_scale)
            })
            .unzip()
    }

    /// The sums over samples `range` (a block), serially, in theta's coordinates: the normal
    /// equations with the length of the gradient (12, or 13 with the tie) and whether J^T W^2 J
    /// is summed as constants, so that their loops unroll and nothing is tested per sample.
    fn block_sums(
        &self,
        theta: &[f64; N_PARAMS],
        range: std::ops::Range<usize>,
        pass: Pass,
    ) -> Sums {
        match (pass, self.up.is_some()) {
            (Pass::Cost, _) => self.block_cost(theta, range),
            (Pass::Normal, false) => self.block_normal::<UNTIED, false>(theta, range),
            (Pass::Normal, true) => self.block_normal::<N_PARAMS, false>(theta, range),
            (Pass::Covariance, false) => self.block_normal::<UNTIED, true>(theta, range),
            (Pass::Covariance, true) => self.block_normal::<N_PARAMS, true>(theta, range),
        }
    }

    /// The cost alone over samples `range`: no gradients.
    fn block_cost(&self, theta: &[f64; N_PARAMS], range: std::ops::Range<usize>) -> Sums {
        let mut sums = Sums::ZERO;
        for i in range {
            let beta = self.weights.map_or(1.0, |w| w[i]);
            let up = self.up.map(|u| &u[3 * i..3 * i + 3]);
            let (r, s) = sample_values(theta, self.field, &self.mag[3 * i..3 * i + 3], up);
            sums.cost += beta * self.loss.rho(r);
            if up.is_some() {
                sums.cost += beta * self.loss.rho(self.dip_scale * s);
            }
        }
        sums
    }

    /// The cost and the normal equations in theta over samples `range`: sum of omega g g^T and
    /// omega g e over the rows (g = d e / d theta, its first N entries), one pass, no Jacobian
    /// stored; [`Problem::reduce`] takes them to the free coordinates. Where the CPU has AVX2
    /// the same code is compiled for it (4 lanes per row update instead of 2).
    fn block_normal<const N: usize, const SQUARED: bool>(
        &self,
        theta: &[f64; N_PARAMS],
        range: std::ops::Range<usize>,
    ) -> Sums {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the function is compiled for AVX2, which the CPU was just found to have.
            return unsafe { self.block_normal_avx2::<N, SQUARED>(theta, range) };
        }
        self.block_moments::<N, SQUARED>(theta, range)
            .sums::<SQUARED>()
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn block_normal_avx2<const N: usize, const SQUARED: bool>(
        &self,
        theta: &[f64; N_PARAMS],
        range: std::ops::Range<usize>,
    ) -> Sums {
        self.block_moments::<N, SQUARED>(theta, range)
            .sums::<SQUARED>()
    }

    #[inline(always)]
    fn block_moments<const N: usize, const SQUARED: bool>(
        &self,
        theta: &[f64; N_PARAMS],
        range: std::ops::Range<usize>,
    ) -> Moments<N> {
        let mut m = Moments::<N>::ZERO;
        let (mut g, mut gd) = ([0.0; N_PARAMS], [0.0; N_PARAMS]);
        // LANES samples at a time: their square roots and inverses, the slowest steps of a
        // sample, in one vector instruction each.
        let mut i = range.start;
        while i + LANES <= range.end {
            let mut parts = [([0.0; 3], [0.0; 3], 0.0); LANES];
            for (k, part) in parts.iter_mut().enumerate() {
                *part = field_parts(theta, &self.mag[3 * (i + k)..3 * (i + k) + 3]);
            }
            let (mut norms, mut inverses) = ([0.0; LANES], [0.0; LANES]);
            for k in 0..LANES {
                norms[k] = parts[k].2.sqrt();
                inverses[k] = 1.0 / norms[k];
            }
            for k in 0..LANES {
                let part = (&parts[k].0, &parts[k].1, norms[k], inverses[k]);
                self.add_sample::<N, SQUARED>(&mut m, theta, i + k, part, &mut g, &mut gd);
            }
            i += LANES;
        }
        for i in i..range.end {
            let (d, h, norm) = field_of(theta, &self.mag[3 * i..3 * i + 3]);
            self.add_sample::<N, SQUARED>(
                &mut m,
                theta,
                i,
                (&d, &h, norm, 1.0 / norm),
                &mut g,
                &mut gd,
            );
        }
        m
    }

    /// Sample i's rows (its field residual, and its dip residual with the tie) into `m`, from
    /// its d, h, |h| and 1/|h|. A method, not a closure: a closure would not be compiled for
    /// AVX2 with the function that calls it.
    #[inline(always)]
    fn add_sample<const N: usize, const SQUARED: bool>(
        &self,
        m: &mut Moments<N>,
        theta: &[f64; N_PARAMS],
        i: usize,
        parts: (&[f64; 3], &[f64; 3], f64, f64),
        g: &mut [f64; N_PARAMS],
        gd: &mut [f64; N_PARAMS],
    ) {
        let beta = self.weights.map_or(1.0, |w| w[i]);
        if beta == 0.0 {
            return;
        }
        let up = self.up.map(|u| &u[3 * i..3 * i + 3]);
        let (r, s, _) = residuals_of(theta, self.field, parts, up, g, gd);
        m.add_row::<SQUARED>(self.loss, g, r, 1.0, beta);
        if up.is_some() {
            m.add_row::<SQUARED>(self.loss, gd, s, self.dip_scale, beta);
        }
    }

    /// Sums in theta's coordinates taken to the free ones z (theta = theta0 + B z): B^T S B and
    /// B^T s, upper triangles with stride N_PARAMS as before.
    pub fn reduce(&self, full: &Sums) -> Sums {
        let mut z = Sums {
            cost: full.cost,
            ..Sums::ZERO
        };
        let at =
            |m: &[f64; N_PARAMS * N_PARAMS], k: usize, l: usize| m[k.min(l) * N_PARAMS + k.max(l)];
        let entries = self.basis.entries();
        for &(k, a, ca) in entries {
            z.jtr[a] += ca * full.jtr[k];
            for &(l, b, cb) in entries.iter().filter(|&&(_, b, _)| b >= a) {
                z.jtj[a * N_PARAMS + b] += ca * cb * at(&full.jtj, k, l);
                z.bread[a * N_PARAMS + b] += ca * cb * at(&full.bread, k, l);
                z.middle[a * N_PARAMS + b] += ca * cb * at(&full.middle, k, l);
            }
        }
        z
    }

    /// The sums over all samples at theta, in the free coordinates; in parallel blocks for
    /// n >= [`PARALLEL_MIN`].
    pub fn sums(&self, theta: &[f64; N_PARAMS], pass: Pass) -> Sums {
        let n = self.n();
        let full = if n < PARALLEL_MIN {
            self.block_sums(theta, 0..n, pass)
        } else {
            (0..n.div_ceil(BLOCK))
                .into_par_iter()
                .map(|b| match self.cancelled() {
                    // Ctrl-C within a pass: the rest is skipped, the caller sees the flag.
                    true => Sums::ZERO,
                    false => self.block_sums(theta, b * BLOCK..((b + 1) * BLOCK).min(n), pass),
                })
                .reduce(|| Sums::ZERO, |a, b| a.add(&b))
        };
        match pass {
            Pass::Cost => full,
            _ => self.reduce(&full),
        }
    }

    /// J^T W J of the free coordinates as a full symmetric p x p matrix, from [`Sums`].
    pub fn normal_matrix(&self, upper: &[f64; N_PARAMS * N_PARAMS]) -> DMatrix<f64> {
        let p = self.basis.len();
        DMatrix::from_fn(p, p, |a, b| upper[a.min(b) * N_PARAMS + a.max(b)])
    }
}

/// Row a of the outer products: row[b] += sum over the rows r of c[r][which] j[r][a] j[r][b],
/// for b >= a at least (the lower triangle is never read).
#[inline(always)]
fn add_outer<const N: usize>(
    row: &mut [f64; N],
    j: &[[f64; N]; LANES],
    c: &[[f64; 3]; LANES],
    which: usize,
    a: usize,
    rows: usize,
) {
    // The whole row, though only b >= a is read: fixed-length runs vectorise, a triangle's
    // ragged ones do not (measured: the triangle was slower).
    let mut acc = *row;
    for r in 0..rows {
        let wa = c[r][which] * j[r][a];
        for (s, &jb) in acc.iter_mut().zip(&j[r]) {
            *s += wa * jb;
        }
    }
    *row = acc;
}

/// Rows a [`Moments`] adds at once: each accumulator row is then loaded and stored once per
/// LANES rows, and the updates between stay in registers.
const LANES: usize = 4;

/// A block's sums in theta's coordinates over the first N entries of the gradient, as full
/// square matrices: each row's update is then N straight runs of N that vectorise.
struct Moments<const N: usize> {
    cost: f64,
    jtj: [[f64; N]; N],
    jtr: [f64; N],
    bread: [[f64; N]; N],
    middle: [[f64; N]; N],
    /// Rows waiting to be added: j, e, and the coefficients of j j^T in jtj, bread and middle.
    pending: [[f64; N]; LANES],
    residual: [f64; LANES],
    coefficients: [[f64; 3]; LANES],
    count: usize,
}

impl<const N: usize> Moments<N> {
    const ZERO: Self = Moments {
        cost: 0.0,
        jtj: [[0.0; N]; N],
        jtr: [0.0; N],
        bread: [[0.0; N]; N],
        middle: [[0.0; N]; N],
        pending: [[0.0; N]; LANES],
        residual: [0.0; LANES],
        coefficients: [[0.0; 3]; LANES],
        count: 0,
    };

    /// One row's share: rho(e) to the cost, and omega j j^T, omega j e for e = scale * residual,
    /// j = scale * grad (omega the loss's IRLS weight times beta); with SQUARED the sandwich's
    /// beta psi'(e) j j^T and beta^2 phi(e) j j^T.
    #[inline(always)]
    fn add_row<const SQUARED: bool>(
        &mut self,
        loss: RobustLoss,
        grad: &[f64; N_PARAMS],
        residual: f64,
        scale: f64,
        beta: f64,
    ) {
        let e = scale * residual;
        let (rho, weight, slope) = loss.terms(e);
        self.cost += beta * rho;
        let k = self.count;
        self.pending[k] = std::array::from_fn(|i| scale * grad[i]);
        self.residual[k] = e;
        self.coefficients[k][0] = beta * weight;
        if SQUARED {
            // The sandwich's middle: psi^2 for a robust loss; 1 for squares, whose covariance
            // is sigma^2 A^-1 M A^-1 with sigma^2 estimated from the residuals.
            let middle = if loss == RobustLoss::Squares {
                1.0
            } else {
                (weight * e) * (weight * e)
            };
            self.coefficients[k][1] = beta * slope;
            self.coefficients[k][2] = beta * beta * middle;
        }
        self.count += 1;
        if self.count == LANES {
            self.flush::<SQUARED>(LANES);
        }
    }

    /// Adds the first `rows` pending rows.
    #[inline(always)]
    fn flush<const SQUARED: bool>(&mut self, rows: usize) {
        let (j, c) = (&self.pending, &self.coefficients);
        for a in 0..N {
            let mut jtr = self.jtr[a];
            for r in 0..rows {
                jtr += c[r][0] * j[r][a] * self.residual[r];
            }
            self.jtr[a] = jtr;
            add_outer(&mut self.jtj[a], j, c, 0, a, rows);
            if SQUARED {
                add_outer(&mut self.bread[a], j, c, 1, a, rows);
                add_outer(&mut self.middle[a], j, c, 2, a, rows);
            }
        }
        self.count = 0;
    }

    /// The upper triangles into [`Sums`]'s layout (stride N_PARAMS), the pending rows added.
    fn sums<const SQUARED: bool>(mut self) -> Sums {
        debug_assert!(N <= N_PARAMS);
        self.flush::<SQUARED>(self.count);
        let mut sums = Sums {
            cost: self.cost,
            ..Sums::ZERO
        };
        for a in 0..N {
            sums.jtr[a] = self.jtr[a];
            for b in a..N {
                sums.jtj[a * N_PARAMS + b] = self.jtj[a][b];
                sums.bread[a * N_PARAMS + b] = self.bread[a][b];
                sums.middle[a * N_PARAMS + b] = self.middle[a][b];
            }
        }
        sums
    }
}

impl Problem<'_> {
    /// Whether Ctrl-C asked the fit to stop.
    pub fn cancelled(&self) -> bool {
        self.cancel.is_some_and(|c| c.load(Ordering::Relaxed))
    }

    /// The gain and the move under 1e-6 of the cost per residual (about sigma^2): the
    /// estimate then moves by about 1e-3 of its standard error, whatever n is.
    pub fn converged(&self, gain: f64, cost: f64, moved: f64) -> bool {
        let rows = self.n() * if self.up.is_some() { 2 } else { 1 };
        let per_row = cost / rows.max(1) as f64;
        gain <= CONVERGED * per_row && moved <= CONVERGED * per_row
    }
}

/// A [`Problem`] whose cost at a trial point also forms the normal equations there, kept for
/// the Levenberg-Marquardt step that accepts the point: one pass over the samples per trial
/// instead of two (a rejected trial, rare from the algebraic start, costs one normal pass).
pub struct Cached<'a> {
    pub problem: Problem<'a>,
    last: RefCell<Option<([f64; N_PARAMS], Sums)>>,
}

impl<'a> Cached<'a> {
    pub fn new(problem: Problem<'a>) -> Self {
        Cached {
            problem,
            last: RefCell::new(None),
        }
    }

    /// The normal sums at theta: the kept ones when theta is the last point, else a pass
    /// (cancelled: an error, nothing kept).
    pub fn sums_at(&self, theta: &[f64; N_PARAMS]) -> Result<Sums> {
        if let Some((at, sums)) = &*self.last.borrow() {
            if at == theta {
                return Ok(*sums);
            }
        }
        let sums = self.problem.sums(theta, Pass::Normal);
        if self.problem.cancelled() {
            return Err(Error::Cancelled);
        }
        *self.last.borrow_mut() = Some((*theta, sums));
        Ok(sums)
    }
}

impl LeastSquares for Cached<'_> {
    fn cost(&self, z: &[f64]) -> Result<f64> {
        Ok(self.sums_at(&self.problem.theta(z))?.cost)
    }

    fn normal_equations(
        &self,
        z: &[f64],
        jtj: &mut DMatrix<f64>,
        jtr: &mut DVector<f64>,
    ) -> Result<f64> {
        let sums = self.sums_at(&self.problem.theta(z))?;
        copy_normal(&sums, self.problem.basis.len(), jtj, jtr);
        Ok(sums.cost)
    }

    fn cancelled(&self) -> bool {
        self.problem.cancelled()
    }

    fn converged(&self, gain: f64, cost: f64, moved: f64) -> bool {
        self.problem.converged(gain, cost, moved)
    }

    fn stops_on_prediction(&self) -> bool {
        true
    }
}

/// The p x p normal matrix and vector of `sums` (upper triangle) into nalgebra's.
fn copy_normal(sums: &Sums, p: usize, jtj: &mut DMatrix<f64>, jtr: &mut DVector<f64>) {
    for a in 0..p {
        jtr[a] = sums.jtr[a];
        for b in 0..p {
            jtj[(a, b)] = sums.jtj[a.min(b) * N_PARAMS + a.max(b)];
        }
    }
}

#[cfg(test)]
impl Problem<'_> {
    pub(super) fn block_sums_for_test(&self, theta: &[f64; N_PARAMS]) -> Sums {
        self.reduce(&self.block_sums(theta, 0..self.n(), Pass::Normal))
    }
}
