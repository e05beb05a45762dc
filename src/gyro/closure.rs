//! The closure residuals: integrated between two static intervals, the calibrated rates must
//! carry the gravity direction of the first interval onto that of the second (Tedaldi et al.,
//! ICRA 2014, Eq. 17-18). Two tangent components per motion, the sine of the closure angle's
//! parts in a plane perpendicular to the observed direction.

use super::integrate::{integrate, rotate_back, rotate_back_derivative, Quat, Series, Tangents};
use super::params::{Sensitivity, N_GYRO};
use crate::calib::Linearize;
use crate::error::Result;
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

/// Samples times (derivatives + 1) above which an evaluation spreads its motions over threads
/// (below it the threads' wake-up costs more than they save).
const PARALLEL_WORK: usize = 50_000;

/// One motion: the gyroscope samples start..=stop between two static intervals, the gravity
/// directions (unit, accelerometer frame) of the interval before (`from`) and after (`to`),
/// and the weight of its residuals (1 / their standard deviation, or 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    pub start: usize,
    pub stop: usize,
    pub from: [f64; 3],
    pub to: [f64; 3],
    pub weight: f64,
}

impl Motion {
    /// An orthonormal basis (e1, e2) of the plane perpendicular to `to`.
    pub fn tangent_basis(&self) -> [[f64; 3]; 2] {
        let g = self.to;
        let k = (0..3)
            .min_by(|&a, &b| g[a].abs().total_cmp(&g[b].abs()))
            .unwrap_or(0);
        let mut axis = [0.0; 3];
        axis[k] = 1.0;
        let e1 = normalize(cross(&g, &axis));
        [e1, cross(&g, &e1)]
    }
}

pub fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

pub fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub fn normalize(v: [f64; 3]) -> [f64; 3] {
    let n = dot(&v, &v).sqrt();
    v.map(|x| x / n)
}

/// The closure problem in free coordinates: theta = theta0 + sum_k z_k e_free[k].
#[derive(Debug, Clone)]
pub struct Closure<'a> {
    pub series: Series<'a>,
    pub motions: &'a [Motion],
    pub theta0: [f64; N_GYRO],
    /// Indices of the free parameters, in order.
    pub free: &'a [usize],
    /// Samples per integration step: 1, or more for the coarse scale search.
    pub stride: usize,
}

impl Closure<'_> {
    pub fn theta(&self, z: &[f64]) -> [f64; N_GYRO] {
        let mut theta = self.theta0;
        for (&k, &v) in self.free.iter().zip(z) {
            theta[k] += v;
        }
        theta
    }

    /// The carried direction R^T from of motion k at theta.
    pub fn carried(&self, k: usize, theta: &[f64; N_GYRO]) -> [f64; 3] {
        self.attitude(&self.motions[k], theta, &[], &mut [[0.0; N_GYRO]; 4])
            .1
    }

    /// The attitude at the end of a motion (its tangents along `sens` in `tangents`) and the
    /// first gravity direction carried by it.
    fn attitude(
        &self,
        mo: &Motion,
        theta: &[f64; N_GYRO],
        sens: &[Sensitivity],
        tangents: &mut Tangents,
    ) -> (Quat, [f64; 3]) {
        let q = integrate(
            &self.series,
            mo.start,
            mo.stop,
            self.stride,
            theta,
            sens,
            tangents,
        );
        (q, rotate_back(&q, &mo.from))
    }

    /// Weighted residuals (2 per motion) at theta into `residuals`, and with `jacobian`
    /// (row-major, 2m x free) their derivatives. Allocation-free; the motions are spread over
    /// rayon's threads when there are enough samples (times derivatives) to pay for it.
    pub fn evaluate(
        &self,
        theta: &[f64; N_GYRO],
        residuals: &mut [f64],
        jacobian: Option<&mut [f64]>,
    ) {
        let p = if jacobian.is_some() {
            self.free.len()
        } else {
            0
        };
        let mut sens = [Sensitivity::of(0, theta); N_GYRO];
        for (s, &k) in sens.iter_mut().zip(self.free).take(p) {
            *s = Sensitivity::of(k, theta);
        }
        let sens = &sens[..p];
        let samples: usize = self
            .motions
            .iter()
            .map(|mo| mo.stop - mo.start)
            .sum::<usize>()
            / self.stride.max(1);
        let parallel = samples * (p + 1) >= PARALLEL_WORK;
        match jacobian {
            Some(jac) if p > 0 => {
                let rows = residuals.chunks_mut(2).zip(jac.chunks_mut(2 * p));
                if parallel {
                    let rows = residuals.par_chunks_mut(2).zip(jac.par_chunks_mut(2 * p));
                    rows.zip(self.motions.par_iter())
                        .for_each(|((r, j), mo)| self.motion_rows(mo, theta, sens, r, j));
                } else {
                    for ((r, j), mo) in rows.zip(self.motions) {
                        self.motion_rows(mo, theta, sens, r, j);
                    }
                }
            }
            _ => {
                if parallel {
                    residuals
                        .par_chunks_mut(2)
                        .zip(self.motions.par_iter())
                        .for_each(|(r, mo)| self.motion_rows(mo, theta, &[], r, &mut []));
                } else {
                    for (r, mo) in residuals.chunks_mut(2).zip(self.motions) {
                        self.motion_rows(mo, theta, &[], r, &mut []);
                    }
                }
            }
        }
    }

    /// The two weighted residuals of one motion into `r`, and their derivatives along the
    /// parameters of `sens` into `j` (row-major, 2 x sens.len()).
    fn motion_rows(
        &self,
        mo: &Motion,
        theta: &[f64; N_GYRO],
        sens: &[Sensitivity],
        r: &mut [f64],
        j: &mut [f64],
    ) {
        let p = sens.len();
        let mut tangents: Tangents = [[0.0; N_GYRO]; 4];
        let (q, v) = self.attitude(mo, theta, sens, &mut tangents);
        let basis = mo.tangent_basis();
        for (row, e) in basis.iter().enumerate() {
            r[row] = mo.weight * dot(e, &v);
        }
        for c in 0..p {
            let t = [
                tangents[0][c],
                tangents[1][c],
                tangents[2][c],
                tangents[3][c],
            ];
            let dv = rotate_back_derivative(&q, &t, &mo.from);
            for (row, e) in basis.iter().enumerate() {
                j[row * p + c] = mo.weight * dot(e, &dv);
            }
        }
    }

    /// The weighted residuals at z (no derivatives).
    pub fn residuals(&self, z: &[f64]) -> DVector<f64> {
        let mut r = vec![0.0; 2 * self.motions.len()];
        self.evaluate(&self.theta(z), &mut r, None);
        DVector::from_vec(r)
    }

    /// The weighted sum of squared residuals at theta (no derivatives).
    pub fn cost_at(&self, theta: &[f64; N_GYRO], scratch: &mut [f64]) -> f64 {
        self.evaluate(theta, scratch, None);
        scratch.iter().map(|r| r * r).sum()
    }

    /// The closure angle of each motion (rad): between the carried and the observed direction.
    pub fn angles(&self, theta: &[f64; N_GYRO]) -> Vec<f64> {
        (0..self.motions.len())
            .map(|k| {
                let v = self.carried(k, theta);
                let to = &self.motions[k].to;
                dot(&cross(&v, to), &cross(&v, to))
                    .sqrt()
                    .atan2(dot(&v, to))
            })
            .collect()
    }

    /// The closure angles at theta from its weighted residuals there: the two tangent components
    /// of the carried direction are the parts of sin(angle_k) = |r_k| / w_k. Integrated again
    /// ([`Closure::angles`]) when some angle may be past 30 degrees (asin loses the quadrant
    /// past 90).
    pub fn angles_from(&self, residuals: &DVector<f64>, theta: &[f64; N_GYRO]) -> Vec<f64> {
        let sines: Vec<f64> = self
            .motions
            .iter()
            .enumerate()
            .map(|(k, mo)| residuals[2 * k].hypot(residuals[2 * k + 1]) / mo.weight)
            .collect();
        if sines.iter().all(|&s| s <= 0.5) {
            sines.iter().map(|s| s.asin()).collect()
        } else {
            self.angles(theta)
        }
    }
}

impl Linearize for Closure<'_> {
    fn linearize(&self, z: &[f64]) -> Result<(DVector<f64>, DMatrix<f64>)> {
        let (n, p) = (2 * self.motions.len(), self.free.len());
        let mut r = vec![0.0; n];
        let mut j = vec![0.0; n * p];
        self.evaluate(&self.theta(z), &mut r, Some(&mut j));
        Ok((DVector::from_vec(r), DMatrix::from_row_slice(n, p, &j)))
    }

    /// The cost alone is a tenth of a linearization: rejected trials skip the Jacobian.
    fn cost(&self, z: &[f64]) -> Result<Option<f64>> {
        let mut r = vec![0.0; 2 * self.motions.len()];
        Ok(Some(self.cost_at(&self.theta(z), &mut r)))
    }

    /// Converged once a step would gain less than 1e-12 of the cost: the parameters are then
    /// within about 1e-6 of their standard errors of the optimum.
    fn converged_gain(&self) -> f64 {
        1e-12
    }
}
