//! The magnetometer's least-squares problem over all samples: its cost and normal equations,
//! accumulated without allocating, in parallel over blocks of samples for large n.

use super::model::{sample_residuals, sample_values, N_PARAMS};
use crate::calib::{Basis, LeastSquares, RobustLoss};
use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// Below this many samples the sums run on the calling thread (no rayon, no allocation).
pub const PARALLEL_MIN: usize = 65_536;
/// Samples per parallel block.
const BLOCK: usize = 16_384;

/// Levenberg-Marquardt stops when a step gains and moves less than this fraction of the cost
/// per residual.
pub const CONVERGED: f64 = 1e-6;
/// The magnetometer's loss named `name` ("l2", "huber", "cauchy"): the core's [`RobustLoss`]
/// with its 95 %-efficient threshold for residuals of scale `sigma` ([`RobustLoss::efficient`]).
pub fn loss_for(name: &str, sigma: f64) -> Result<RobustLoss> {
    match name {
        "l2" | "huber" | "cauchy" => RobustLoss::efficient(name, sigma),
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
    /// Those and J^T W^2 J.
    Covariance,
}

/// Sums over samples: the cost, J^T W J (upper triangle, stride N_PARAMS; W the loss's curvature
/// js^2, [`RobustLoss::row_scales`]), J^T W r (W: rho'), and J^T W^2 J (W: rho') for the sandwich.
#[derive(Clone, Copy)]
pub struct Sums {
    pub cost: f64,
    pub jtj: [f64; N_PARAMS * N_PARAMS],
    pub jtr: [f64; N_PARAMS],
    pub jtwwj: [f64; N_PARAMS * N_PARAMS],
}

impl Sums {
    const ZERO: Sums = Sums {
        cost: 0.0,
        jtj: [0.0; N_PARAMS * N_PARAMS],
        jtr: [0.0; N_PARAMS],
        jtwwj: [0.0; N_PARAMS * N_PARAMS],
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
        self.jtwwj
            .iter_mut()
            .zip(&other.jtwwj)
            .for_each(|(a, b)| *a += b);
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

    /// The residuals at theta: (field residuals r_i, dip residuals s_i scaled, both n long).
    pub fn residuals(&self, theta: &[f64; N_PARAMS]) -> (Vec<f64>, Vec<f64>) {
        let (mut g, mut gd) = ([0.0; N_PARAMS], [0.0; N_PARAMS]);
        (0..self.n())
            .map(|i| {
                let (r, s, _) = self.sample(theta, i, &mut g, &mut gd);
                (r, s * self.dip_scale)
            })
            .unzip()
    }

    #[inline(always)]
    fn sample(
        &self,
        theta: &[f64; N_PARAMS],
        i: usize,
        g: &mut [f64; N_PARAMS],
        gd: &mut [f64; N_PARAMS],
    ) -> (f64, f64, f64) {
        let up = self.up.map(|u| &u[3 * i..3 * i + 3]);
        sample_residuals(theta, self.field, &self.mag[3 * i..3 * i + 3], up, g, gd)
    }

    /// The sums over samples `range` (a block), serially; the normal equations with the
    /// number of free coordinates as a constant, so that their loops unroll.
    fn block_sums(
        &self,
        theta: &[f64; N_PARAMS],
        range: std::ops::Range<usize>,
        pass: Pass,
    ) -> Sums {
        match (pass, self.basis.len()) {
            (Pass::Cost, _) => self.block_cost(theta, range),
            (_, 3) => self.block_normal::<3>(theta, range, pass),
            (_, 4) => self.block_normal::<4>(theta, range, pass),
            (_, 6) => self.block_normal::<6>(theta, range, pass),
            (_, 7) => self.block_normal::<7>(theta, range, pass),
            (_, 9) => self.block_normal::<9>(theta, range, pass),
            (_, 10) => self.block_normal::<10>(theta, range, pass),
            (_, 12) => self.block_normal::<12>(theta, range, pass),
            _ => self.block_normal::<N_PARAMS>(theta, range, pass),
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

    /// The cost and normal equations over samples `range`, for P free coordinates (P at
    /// most N_PARAMS; a basis with fewer columns leaves the rest zero).
    fn block_normal<const P: usize>(
        &self,
        theta: &[f64; N_PARAMS],
        range: std::ops::Range<usize>,
        pass: Pass,
    ) -> Sums {
        let mut sums = Sums::ZERO;
        let (mut g, mut gd) = ([0.0; N_PARAMS], [0.0; N_PARAMS]);
        let entries = self.basis.entries();
        let p = self.basis.len();
        for i in range {
            let (r, s, _) = self.sample(theta, i, &mut g, &mut gd);
            let beta = self.weights.map_or(1.0, |w| w[i]);
            if beta == 0.0 {
                continue;
            }
            let mut add_row = |residual: f64, grad: &[f64; N_PARAMS], scale: f64| {
                let e = scale * residual;
                sums.cost += beta * self.loss.rho(e);
                // The core's row scaling (scipy's): J^T r gets rho' e, J^T J the curvature js^2.
                let (rs, js) = self.loss.row_scales(e);
                let weights = Weights {
                    gradient: beta * rs * js,
                    curvature: beta * js * js,
                };
                let mut jz = [0.0; P];
                for &(k, c, coef) in entries {
                    if c < P {
                        jz[c] += coef * scale * grad[k];
                    }
                }
                accumulate::<P>(&mut sums, &jz, e, weights, pass == Pass::Covariance);
            };
            add_row(r, &g, 1.0);
            if self.up.is_some() {
                add_row(s, &gd, self.dip_scale);
            }
        }
        debug_assert!(p <= P);
        sums
    }

    /// The sums over all samples at theta; in parallel blocks for n >= [`PARALLEL_MIN`].
    pub fn sums(&self, theta: &[f64; N_PARAMS], pass: Pass) -> Sums {
        let n = self.n();
        if n < PARALLEL_MIN {
            return self.block_sums(theta, 0..n, pass);
        }
        (0..n.div_ceil(BLOCK))
            .into_par_iter()
            .map(|b| self.block_sums(theta, b * BLOCK..((b + 1) * BLOCK).min(n), pass))
            .reduce(|| Sums::ZERO, |a, b| a.add(&b))
    }

    /// J^T W J of the free coordinates as a full symmetric p x p matrix, from [`Sums`].
    pub fn normal_matrix(&self, upper: &[f64; N_PARAMS * N_PARAMS]) -> DMatrix<f64> {
        let p = self.basis.len();
        DMatrix::from_fn(p, p, |a, b| upper[a.min(b) * N_PARAMS + a.max(b)])
    }
}

/// One row's weights: beta rho' in J^T W r (and, squared, in J^T W^2 J), beta js^2 in J^T W J.
#[derive(Clone, Copy)]
struct Weights {
    gradient: f64,
    curvature: f64,
}

/// Adds one row's curvature j j^T, gradient j e and gradient^2 j j^T (upper triangles).
#[inline(always)]
fn accumulate<const P: usize>(sums: &mut Sums, jz: &[f64; P], e: f64, w: Weights, squared: bool) {
    for a in 0..P {
        sums.jtr[a] += w.gradient * jz[a] * e;
        let (wa, row) = (w.curvature * jz[a], a * N_PARAMS);
        for (s, &jb) in sums.jtj[row + a..row + P].iter_mut().zip(&jz[a..]) {
            *s += wa * jb;
        }
        if squared {
            let ga = w.gradient * w.gradient * jz[a];
            for (s, &jb) in sums.jtwwj[row + a..row + P].iter_mut().zip(&jz[a..]) {
                *s += ga * jb;
            }
        }
    }
}

impl LeastSquares for Problem<'_> {
    fn cost(&self, z: &[f64]) -> Result<f64> {
        let theta = self.theta(z);
        Ok(self.sums(&theta, Pass::Cost).cost)
    }

    fn normal_equations(
        &self,
        z: &[f64],
        jtj: &mut DMatrix<f64>,
        jtr: &mut DVector<f64>,
    ) -> Result<f64> {
        let theta = self.theta(z);
        let sums = self.sums(&theta, Pass::Normal);
        let p = self.basis.len();
        for a in 0..p {
            jtr[a] = sums.jtr[a];
            for b in 0..p {
                jtj[(a, b)] = sums.jtj[a.min(b) * N_PARAMS + a.max(b)];
            }
        }
        Ok(sums.cost)
    }

    fn cancelled(&self) -> bool {
        self.cancel.is_some_and(|c| c.load(Ordering::Relaxed))
    }

    /// The gain and the move under 1e-6 of the cost per residual (about sigma^2): the
    /// estimate then moves by about 1e-3 of its standard error, whatever n is.
    fn converged(&self, gain: f64, cost: f64, moved: f64) -> bool {
        let rows = self.n() * if self.up.is_some() { 2 } else { 1 };
        let per_row = cost / rows.max(1) as f64;
        gain <= CONVERGED * per_row && moved <= CONVERGED * per_row
    }

    fn stops_on_prediction(&self) -> bool {
        true
    }
}

#[cfg(test)]
impl Problem<'_> {
    pub(super) fn block_sums_for_test(&self, theta: &[f64; N_PARAMS]) -> Sums {
        self.block_sums(theta, 0..self.n(), Pass::Normal)
    }
}
