//! Huber's M-estimator on the motions' closure angles, by iteratively reweighted least squares.
//!
//! A hand recording has motions whose closure is off for reasons no calibration models: a bump
//! while "static", a hold shorter than its detected interval. Under least squares one such motion
//! can carry a third of the cost (the ros-imu session data2 has one of 1.5 degrees among 38 of
//! 0.1-0.5). Huber's loss with its usual constant keeps 95 % of least squares' efficiency when the
//! errors are Gaussian and bounds the pull of the others (Huber, Ann. Math. Stat. 1964).

/// Huber's constant c, in robust standard deviations: 95 % efficiency under Gaussian errors.
pub const HUBER_C: f64 = crate::calib::HUBER_EFFICIENT;
use crate::calib::MAD_TO_SIGMA;
/// Reweighting rounds at most, and the relative change of every weight that ends them.
pub const ROUNDS: usize = 20;
pub const WEIGHT_TOLERANCE: f64 = 1e-3;

/// Huber's residual multipliers sqrt(min(1, c s / |a_k|)) of the weighted closure angles
/// a_k = base_k angle_k, with s = 1.4826 median |a_k| the robust scale (all 1 when s is 0).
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
    scaled
        .iter()
        .map(|&a| {
            if threshold > 0.0 && a > threshold {
                (threshold / a).sqrt()
            } else {
                1.0
            }
        })
        .collect()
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
