//! Huber's M-estimator on the motions' closure angles, by iteratively reweighted least squares.
//!
//! A hand recording has motions whose closure is off for reasons no calibration models: a bump
//! while "static", a hold shorter than its detected interval. Under least squares one such motion
//! can carry a third of the cost (the ros-imu session data2 has one of 1.5 degrees among 38 of
//! 0.1-0.5). Huber's loss with its usual constant keeps 95 % of least squares' efficiency when the
//! errors are Gaussian and bounds the pull of the others (Huber, Ann. Math. Stat. 1964).

/// Huber's constant c, in robust standard deviations: 95 % efficiency under Gaussian errors.
pub const HUBER_C: f64 = crate::calib::HUBER_EFFICIENT;
use super::closure::Closure;
use crate::calib::{Linearize, RobustLoss, MAD_TO_SIGMA};
use crate::error::Result;
use nalgebra::{DMatrix, DVector};
use std::cell::RefCell;
/// Reweighting rounds at most, and the relative change of every weight that ends them.
pub const ROUNDS: usize = 20;
pub const WEIGHT_TOLERANCE: f64 = 1e-3;

/// Huber's residual multipliers sqrt(min(1, c s / |a_k|)) of the weighted closure angles
/// a_k = base_k angle_k, with s = 1.4826 median |a_k| the robust scale: the square roots of the
/// core's IRLS weights ([`RobustLoss::weight`]), as the multipliers scale residuals (all 1 when
/// s is 0). The median of an even count is the mean of the middle two, not the upper one of the
/// core's [`crate::calib::robust_sigma`]: with that one the real session pair data3 -> data2
/// closed at 0.477 degrees instead of 0.476, against imu_tk's 0.485.
pub fn huber_multipliers(angles: &[f64], base: &[f64]) -> Vec<f64> {
    let scaled: Vec<f64> = angles
        .iter()
        .zip(base)
        .map(|(a, w)| (a * w).abs())
        .collect();
    let mut sorted = scaled.clone();
    sorted.sort_by(f64::total_cmp);
    let median = match sorted.len() {
        0 => 0.0,
        n if n % 2 == 1 => sorted[n / 2],
        n => 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]),
    };
    let threshold = HUBER_C * MAD_TO_SIGMA * median;
    if threshold <= 0.0 {
        return vec![1.0; scaled.len()];
    }
    let loss = RobustLoss::Huber(threshold);
    scaled.iter().map(|&a| loss.weight(a).sqrt()).collect()
}

/// Stopping gain (the fraction of the cost a step would still gain) of the polish while the weights
/// still move by more than [`WEIGHT_TOLERANCE`]: the estimate within ~1e-4 of its standard errors,
/// not the closure's own 1e-6 ([`Linearize::converged_gain`]) that the settled weights get.
pub const LOOSE_GAIN: f64 = 1e-8;

/// The last linearization of the closure: z, the motions' weights then, residuals and Jacobian.
#[derive(Debug, Clone)]
pub struct Linearization {
    z: Vec<f64>,
    weights: Vec<f64>,
    residuals: DVector<f64>,
    jacobian: DMatrix<f64>,
    /// Whether the Jacobian is an older point's (see [`Reweighted`]).
    stale: bool,
}

/// The closure under the weights its motions hold, remembering its last linearization: Levenberg-
/// Marquardt linearizes again where it stopped (for the residuals it returns), and the next round
/// starts there under new weights, which only rescale each motion's two rows. Both reuse it
/// instead of integrating every sample again with the derivatives. A `stale` round (a reweighting
/// round before the weights settle) keeps that Jacobian wherever it goes and integrates only the
/// residuals (chord steps, a sixth of the work each: near the start the closure is nearly linear
/// in the parameters); the tight polish that follows linearizes afresh, so the estimate is the one
/// fresh Jacobians give (only the path to it differs).
pub struct Reweighted<'a> {
    pub closure: Closure<'a>,
    /// See [`LOOSE_GAIN`].
    pub gain: f64,
    pub last: &'a RefCell<Option<Linearization>>,
    pub stale: bool,
}

impl Reweighted<'_> {
    /// A linearization's rows rescaled to the motions' current weights.
    fn rescaled(&self, last: &Linearization) -> (DVector<f64>, DMatrix<f64>) {
        let (mut r, mut j) = (last.residuals.clone(), last.jacobian.clone());
        for (k, (mo, &old)) in self.closure.motions.iter().zip(&last.weights).enumerate() {
            if mo.weight != old {
                let ratio = mo.weight / old;
                for row in [2 * k, 2 * k + 1] {
                    r[row] *= ratio;
                    j.row_mut(row).scale_mut(ratio);
                }
            }
        }
        (r, j)
    }

    /// The remembered linearization at z under the current weights; when `stale`, at any z (the
    /// residuals integrated there, remembered with the old Jacobian for the next call at z).
    fn remembered(&self, z: &[f64]) -> Option<(DVector<f64>, DMatrix<f64>)> {
        let mut held = self.last.borrow_mut();
        let last = held.as_mut()?;
        if last.z == z && (self.stale || !last.stale) {
            return Some(self.rescaled(last));
        }
        if !self.stale {
            return None;
        }
        let (r, j) = (self.closure.residuals(z), self.rescaled(last).1);
        *last = self.linearization(z, &r, &j, true);
        Some((r, j))
    }

    fn linearization(
        &self,
        z: &[f64],
        r: &DVector<f64>,
        j: &DMatrix<f64>,
        stale: bool,
    ) -> Linearization {
        Linearization {
            z: z.to_vec(),
            weights: self.closure.motions.iter().map(|mo| mo.weight).collect(),
            residuals: r.clone(),
            jacobian: j.clone(),
            stale,
        }
    }
}

impl Linearize for Reweighted<'_> {
    fn linearize(&self, z: &[f64]) -> Result<(DVector<f64>, DMatrix<f64>)> {
        if let Some(found) = self.remembered(z) {
            return Ok(found);
        }
        let (r, j) = self.closure.linearize(z)?;
        *self.last.borrow_mut() = Some(self.linearization(z, &r, &j, false));
        Ok((r, j))
    }

    fn cost(&self, z: &[f64]) -> Result<Option<f64>> {
        self.closure.cost(z)
    }

    fn converged_gain(&self) -> f64 {
        self.gain
    }
}

/// Whether every new weight is within [`WEIGHT_TOLERANCE`] (relative) of the old one.
pub fn settled(old: &[f64], new: &[f64]) -> bool {
    old.iter()
        .zip(new)
        .all(|(o, n)| (o - n).abs() <= WEIGHT_TOLERANCE * o.abs())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_motions_beyond_c_robust_sigmas_lose_weight() {
        let angles = [0.1, -0.1, 0.1, 0.1, 1.0];
        let m = huber_multipliers(&angles, &[1.0; 5]);
        let threshold = HUBER_C * MAD_TO_SIGMA * 0.1;
        assert_eq!(&m[..4], &[1.0; 4]);
        assert!((m[4] - (threshold / 1.0f64).sqrt()).abs() < 1e-12);
        assert_eq!(huber_multipliers(&[0.0; 3], &[1.0; 3]), vec![1.0; 3]);
        assert!(settled(&[1.0, 2.0], &[1.0, 2.0 + 1e-7]) && !settled(&[1.0], &[1.1]));
    }
}
