//! Robust losses on residuals, as `scipy.optimize.least_squares` defines them: with the soft
//! threshold C (scipy's `f_scale`) and z = (r / C)^2, the cost is C^2 rho(z) summed over the
//! residuals, and Levenberg-Marquardt sees each row rescaled by rho' and rho''
//! ([`RobustLoss::row_scales`], scipy's `scale_for_robust_loss_function`). Every least-squares
//! problem of the crate (the accelerometer's polish, the magnetometer's fit) weighs its rows here.

use crate::error::{check_cancel, Error, Result};
use nalgebra::{DMatrix, DVector};
use std::sync::atomic::AtomicBool;

/// The robust losses by name (scipy's `loss=` names), besides "l2".
pub const ROBUST_LOSSES: [&str; 3] = ["huber", "soft_l1", "cauchy"];
/// Each robust loss's threshold in units of the residuals' standard deviation that gives 95 %
/// efficiency under Gaussian noise ((E psi')^2 / E psi^2 = 0.95 for a location): the default C is
/// this times the residuals' robust scatter.
pub const EFFICIENT_THRESHOLDS: [(&str, f64); 3] = [
    ("huber", HUBER_EFFICIENT),
    ("soft_l1", SOFT_L1_EFFICIENT),
    ("cauchy", CAUCHY_EFFICIENT),
];
/// Huber's 95 %-efficient threshold (Huber 1964's 1.345), for [`EFFICIENT_THRESHOLDS`] and the
/// magnetometer's and gyroscope's own reweighting.
pub const HUBER_EFFICIENT: f64 = 1.345;
/// Soft-L1's 95 %-efficient threshold (computed for this package).
pub const SOFT_L1_EFFICIENT: f64 = 1.287;
/// Cauchy's 95 %-efficient threshold.
pub const CAUCHY_EFFICIENT: f64 = 2.3849;
/// The normal-consistency factor of the median absolute deviation: 1.4826 MAD estimates the
/// standard deviation of Gaussian residuals.
pub const MAD_TO_SIGMA: f64 = 1.4826;

/// The loss on each residual, with its threshold C in the residuals' units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RobustLoss {
    Squares,
    /// rho(z) = z for z <= 1, 2 sqrt(z) - 1 beyond.
    Huber(f64),
    /// rho(z) = 2 (sqrt(1 + z) - 1).
    SoftL1(f64),
    /// rho(z) = ln(1 + z).
    Cauchy(f64),
}

impl RobustLoss {
    /// The loss named `name` ("l2" or one of [`ROBUST_LOSSES`]) with threshold `scale` (finite,
    /// > 0; ignored for "l2").
    pub fn parse(name: &str, scale: f64) -> Result<Self> {
        let loss = match name {
            "l2" => return Ok(RobustLoss::Squares),
            "huber" => RobustLoss::Huber(scale),
            "soft_l1" => RobustLoss::SoftL1(scale),
            "cauchy" => RobustLoss::Cauchy(scale),
            other => {
                return Err(Error::invalid(
                    "robust",
                    format!("{other:?}"),
                    "None, \"huber\", \"soft_l1\" or \"cauchy\"",
                ))
            }
        };
        check_scale(scale)?;
        Ok(loss)
    }

    /// The loss named `name` with its 95 %-efficient threshold ([`EFFICIENT_THRESHOLDS`]) for
    /// residuals of standard deviation `sigma`; squares for "l2".
    pub fn efficient(name: &str, sigma: f64) -> Result<Self> {
        let k = EFFICIENT_THRESHOLDS
            .iter()
            .find(|(n, _)| *n == name)
            .map_or(1.0, |&(_, k)| k);
        RobustLoss::parse(name, k * sigma)
    }

    /// The name [`RobustLoss::parse`] takes.
    pub fn name(self) -> &'static str {
        match self {
            RobustLoss::Squares => "l2",
            RobustLoss::Huber(_) => "huber",
            RobustLoss::SoftL1(_) => "soft_l1",
            RobustLoss::Cauchy(_) => "cauchy",
        }
    }

    /// C, the threshold (None for squares).
    pub fn scale(self) -> Option<f64> {
        match self {
            RobustLoss::Squares => None,
            RobustLoss::Huber(c) | RobustLoss::SoftL1(c) | RobustLoss::Cauchy(c) => Some(c),
        }
    }

    /// (rho, rho', rho'') of the dimensionless loss at z = (r / C)^2 (scipy's `rho` rows), and C^2.
    #[inline(always)]
    fn derivatives(self, r: f64) -> ([f64; 3], f64) {
        let Some(c) = self.scale() else {
            return ([r * r, 1.0, 0.0], 1.0);
        };
        let z = (r / c) * (r / c);
        let rho = match self {
            RobustLoss::Huber(_) if z <= 1.0 => [z, 1.0, 0.0],
            RobustLoss::Huber(_) => {
                let s = z.sqrt();
                [2.0 * s - 1.0, 1.0 / s, -0.5 / (z * s)]
            }
            RobustLoss::SoftL1(_) => {
                let t = (1.0 + z).sqrt();
                [2.0 * (t - 1.0), 1.0 / t, -0.5 / (t * t * t)]
            }
            _ => [z.ln_1p(), 1.0 / (1.0 + z), -1.0 / ((1.0 + z) * (1.0 + z))],
        };
        (rho, c * c)
    }

    /// C^2 rho(z): equal to r^2 near 0, so that the sum over residuals is twice scipy's `cost`.
    #[inline(always)]
    pub fn rho(self, r: f64) -> f64 {
        match self {
            RobustLoss::Squares => r * r,
            _ => {
                let ([rho, _, _], c2) = self.derivatives(r);
                c2 * rho
            }
        }
    }

    /// rho'(z) = d (C^2 rho) / d (r^2): the weight of the residual in the gradient (IRLS's
    /// weight), 1 for squares.
    #[inline(always)]
    pub fn weight(self, r: f64) -> f64 {
        self.derivatives(r).0[1]
    }

    /// (C^2 rho, rho', psi') at r from one evaluation of the loss: the cost, the IRLS weight
    /// ([`RobustLoss::weight`]) and the curvature psi'(r) = rho' + 2 rho'' z of psi = rho' r,
    /// unclamped (0 beyond Huber's C, negative beyond Cauchy's): the M-estimator sandwich's
    /// bread. (r^2, 1, 1) for squares.
    #[inline(always)]
    pub fn terms(self, r: f64) -> (f64, f64, f64) {
        let ([rho, d1, d2], c2) = self.derivatives(r);
        (c2 * rho, d1, d1 + 2.0 * d2 * (r * r / c2))
    }

    /// The factors (of the residual, of its Jacobian row) that make Gauss-Newton on the
    /// rescaled rows a step on the robust cost (scipy's `scale_for_robust_loss_function`):
    /// js = sqrt(max(rho' + 2 rho'' z, eps)), the residual times rho' / js. So J^T J gets
    /// js^2 = psi'(r) (the loss's curvature, ~0 for a rejected outlier) and J^T r gets rho' r.
    #[inline(always)]
    pub fn row_scales(self, r: f64) -> (f64, f64) {
        if self == RobustLoss::Squares {
            return (1.0, 1.0);
        }
        let ([_, d1, d2], c2) = self.derivatives(r);
        let z = r * r / c2;
        let js = (d1 + 2.0 * d2 * z).max(f64::EPSILON).sqrt();
        (d1 / js, js)
    }

    /// Residuals and Jacobian rescaled row by row ([`RobustLoss::row_scales`]) in place; returns
    /// the cost, the sum of C^2 rho.
    pub fn scale_rows(self, r: &mut DVector<f64>, j: &mut DMatrix<f64>) -> f64 {
        let mut cost = 0.0;
        for i in 0..r.len() {
            cost += self.rho(r[i]);
            let (rs, js) = self.row_scales(r[i]);
            r[i] *= rs;
            j.row_mut(i).scale_mut(js);
        }
        cost
    }

    /// The scatter a robust fit shows, sigma_psi^2 = n sum psi_i^2 / ((n - p) sum psi'_i) with
    /// psi = rho' r and psi' = js^2 (Huber's M-estimator covariance: times (J^T W J)^+, W =
    /// diag(psi'), it is the sandwich A^-1 B A^-1 with B = sigma_psi^2 A for homoscedastic
    /// residuals). For squares sum r^2 / (n - p), scipy's residual variance. NaN without residual
    /// degrees of freedom (n <= p): a fit through every point shows no scatter to measure, not a
    /// scatter of zero (scipy's `curve_fit` then reports an infinite covariance).
    pub fn scatter(self, residuals: &[f64], free: usize) -> f64 {
        let n = residuals.len();
        if n <= free {
            return f64::NAN;
        }
        let (psi2, slope) = residuals.iter().fold((0.0, 0.0), |(a, b), &r| {
            let (rs, js) = self.row_scales(r);
            let psi = rs * js * r;
            (a + psi * psi, b + js * js)
        });
        let dof = (n - free) as f64;
        (psi2 / dof * n as f64 / slope.max(f64::MIN_POSITIVE)).sqrt()
    }
}

/// Checks a threshold C: finite and > 0.
pub fn check_scale(scale: f64) -> Result<f64> {
    if scale.is_finite() && scale > 0.0 {
        Ok(scale)
    } else {
        Err(Error::invalid(
            "robust_scale",
            scale,
            "None or a finite scale > 0 (units of the residuals)",
        ))
    }
}

/// [`MAD_TO_SIGMA`] times the median absolute residual: the residuals' scale, blind to outliers.
pub fn robust_sigma(r: &[f64]) -> f64 {
    let mut a: Vec<f64> = r.iter().map(|v| v.abs()).collect();
    if a.is_empty() {
        return 0.0;
    }
    let mid = a.len() / 2;
    let (_, median, _) = a.select_nth_unstable_by(mid, f64::total_cmp);
    MAD_TO_SIGMA * *median
}

/// Below this many values a selection runs without looking at the cancel flag (std's
/// `select_nth_unstable`, about a millisecond).
const SELECT_UNPOLLED: usize = 1 << 16;

/// [`robust_sigma`], the same value, with the cancel flag looked at every [`POLL_BLOCK`] values:
/// Ctrl-C stops a median of 10^7 residuals within a block, not at its end. Large inputs take one
/// pass ([`bracketed_select`]), which is also faster than a full selection; the rare miss falls
/// back to polled partitions ([`select_polled`]).
pub fn robust_sigma_polled(r: &[f64], cancel: Option<&AtomicBool>) -> Result<f64> {
    if r.len() <= SELECT_UNPOLLED {
        return Ok(robust_sigma(r));
    }
    let mid = r.len() / 2;
    if let Some(median) = bracketed_select(r, mid, cancel)? {
        return Ok(MAD_TO_SIGMA * median);
    }
    let mut a: Vec<f64> = r.iter().map(|v| v.abs()).collect();
    Ok(MAD_TO_SIGMA * select_polled(&mut a, mid, cancel)?)
}

/// Values between two looks at the cancel flag in a polled pass.
const POLL_BLOCK: usize = 16_384;
/// The strided sample of |r| the bracket of [`bracketed_select`] is read from.
const BRACKET_SAMPLE: usize = 16_384;

/// The value of rank `k` of |r| (total order) in one polled pass: ranks k s/n -+ 4 sqrt(s) of a
/// strided sample of s values bracket it (a miss is 8 standard deviations of the sample's rank
/// away); the pass counts the values below the bracket and keeps those inside, among which std
/// selects. None when the bracket misses rank k.
fn bracketed_select(r: &[f64], k: usize, cancel: Option<&AtomicBool>) -> Result<Option<f64>> {
    use std::cmp::Ordering::{Greater, Less};
    let n = r.len();
    let mut sample: Vec<f64> = r
        .iter()
        .step_by((n / BRACKET_SAMPLE).max(1))
        .map(|v| v.abs())
        .collect();
    let s = sample.len();
    let margin = 4 * (s as f64).sqrt() as usize;
    let centre = ((k as f64 / n as f64) * s as f64) as usize;
    let (lo_rank, hi_rank) = (centre.saturating_sub(margin), (centre + margin).min(s - 1));
    let lo = *sample.select_nth_unstable_by(lo_rank, f64::total_cmp).1;
    let hi = *sample.select_nth_unstable_by(hi_rank, f64::total_cmp).1;
    let (mut below, mut inside) = (
        0usize,
        Vec::with_capacity(n * 2 * (hi_rank - lo_rank + 1) / s + 1024),
    );
    for block in r.chunks(POLL_BLOCK) {
        if let Some(flag) = cancel {
            check_cancel(flag)?;
        }
        for v in block {
            let a = v.abs();
            if a.total_cmp(&lo) == Less {
                below += 1;
            } else if a.total_cmp(&hi) != Greater {
                inside.push(a);
            }
        }
    }
    if k < below || k >= below + inside.len() {
        return Ok(None);
    }
    Ok(Some(
        *inside.select_nth_unstable_by(k - below, f64::total_cmp).1,
    ))
}

/// The value of rank `k` of `a` (total order), as `select_nth_unstable_by` finds it: three-way
/// partitions about a pseudo-random pivot narrow the range holding rank k (ties end the search),
/// the flag looked at before each; the last [`SELECT_UNPOLLED`] values go to std.
fn select_polled(a: &mut [f64], k: usize, cancel: Option<&AtomicBool>) -> Result<f64> {
    let (mut lo, mut hi, mut seed) = (0, a.len(), 0x9E37_79B9_7F4A_7C15_u64);
    while hi - lo > SELECT_UNPOLLED {
        if let Some(flag) = cancel {
            check_cancel(flag)?;
        }
        seed = seed
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        let pivot = a[lo + ((seed >> 33) as usize) % (hi - lo)];
        let (less, equal) = partition3(&mut a[lo..hi], pivot);
        if k < lo + less {
            hi = lo + less;
        } else if k < lo + less + equal {
            return Ok(pivot);
        } else {
            lo += less + equal;
        }
    }
    let (_, value, _) = a[lo..hi].select_nth_unstable_by(k - lo, f64::total_cmp);
    Ok(*value)
}

/// Dutch-flag partition of `a` about `pivot` (total order): (count below, count equal).
fn partition3(a: &mut [f64], pivot: f64) -> (usize, usize) {
    use std::cmp::Ordering::{Equal, Greater, Less};
    let (mut lt, mut i, mut gt) = (0, 0, a.len());
    while i < gt {
        match a[i].total_cmp(&pivot) {
            Less => {
                a.swap(lt, i);
                lt += 1;
                i += 1;
            }
            Equal => i += 1,
            Greater => {
                gt -= 1;
                a.swap(i, gt);
            }
        }
    }
    (lt, gt - lt)
}

/// A robust loss asked for by name, with its threshold given or (None) its 95 %-efficient one
/// for the residuals' robust scatter ([`RobustLoss::efficient`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Robust {
    pub name: &'static str,
    pub scale: Option<f64>,
}

impl Robust {
    /// The request `name` (None: no robust loss) with threshold `scale`, both checked.
    pub fn parse(name: Option<&str>, scale: Option<f64>) -> Result<Option<Self>> {
        if let Some(s) = scale {
            check_scale(s)?;
        }
        let Some(name) = name else {
            return Ok(None);
        };
        let loss = match name {
            "l2" => Err(Error::invalid(
                "robust",
                "\"l2\"",
                "None, \"huber\", \"soft_l1\" or \"cauchy\"",
            )),
            _ => RobustLoss::parse(name, 1.0),
        }?;
        Ok(Some(Robust {
            name: loss.name(),
            scale,
        }))
    }

    /// The loss with its threshold: the given one, or the efficient one for residuals of
    /// scatter `sigma` (floored at `floor`).
    pub fn loss(self, sigma: f64, floor: f64) -> RobustLoss {
        let loss = match self.scale {
            Some(c) => RobustLoss::parse(self.name, c),
            None => RobustLoss::efficient(self.name, sigma.max(floor)),
        };
        loss.unwrap_or(RobustLoss::Squares)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The polled median is std's, on ties, duplicates, sorted and shuffled values, and stops on the flag.
    #[test]
    fn polled_robust_sigma_is_robust_sigma_and_stops_on_the_flag() {
        let n = 5 * SELECT_UNPOLLED + 7;
        let shuffled: Vec<f64> = (0..n).map(|i| ((i * 7919) % 1000) as f64 - 500.0).collect();
        let sorted: Vec<f64> = (0..n).map(|i| i as f64).collect();
        let ties = vec![2.5; n];
        for r in [&shuffled, &sorted, &ties, &shuffled[..1001]] {
            assert_eq!(robust_sigma_polled(r, None).unwrap(), robust_sigma(r));
            let mut abs: Vec<f64> = r.iter().map(|v| v.abs()).collect();
            let mid = abs.len() / 2;
            let expected = *abs.clone().select_nth_unstable_by(mid, f64::total_cmp).1;
            assert_eq!(select_polled(&mut abs, mid, None).unwrap(), expected);
        }
        // a sample that misses the median (the big values all where the stride does not look)
        let mut skewed = vec![1.0; n];
        skewed
            .iter_mut()
            .enumerate()
            .filter(|(i, _)| i % 4 != 0)
            .for_each(|(_, v)| *v = 9.0);
        assert_eq!(bracketed_select(&skewed, n / 2, None).unwrap(), None);
        assert_eq!(
            robust_sigma_polled(&skewed, None).unwrap(),
            robust_sigma(&skewed)
        );
        assert_eq!(robust_sigma_polled(&[], None).unwrap(), 0.0);
        let stop = AtomicBool::new(true);
        assert!(matches!(
            robust_sigma_polled(&shuffled, Some(&stop)),
            Err(Error::Cancelled)
        ));
    }

    /// terms() is (rho, weight, the derivative of psi = weight r) for every loss.
    #[test]
    fn terms_are_rho_weight_and_the_slope_of_psi() {
        for loss in [
            RobustLoss::Squares,
            RobustLoss::Huber(1.3),
            RobustLoss::Cauchy(2.0),
            RobustLoss::SoftL1(0.7),
        ] {
            for r in [-5.0, -0.4, 0.3, 1.0, 4.0] {
                let (rho, w, slope) = loss.terms(r);
                assert_eq!((rho, w), (loss.rho(r), loss.weight(r)));
                let h = 1e-6;
                let numeric =
                    (loss.weight(r + h) * (r + h) - loss.weight(r - h) * (r - h)) / (2.0 * h);
                assert!(
                    (slope - numeric).abs() < 1e-6,
                    "{loss:?} at {r}: {slope} vs {numeric}"
                );
            }
        }
    }

    /// rho' and rho'' against central differences of rho, for every loss, inside and outside C.
    #[test]
    fn derivatives_are_those_of_rho() {
        for loss in [
            RobustLoss::Huber(0.7),
            RobustLoss::SoftL1(0.7),
            RobustLoss::Cauchy(0.7),
        ] {
            for r in [0.1, 0.5, 1.3, 4.0, -2.5] {
                let rho_z = |z: f64| loss.rho(0.7 * z.sqrt()) / 0.49;
                let z = (r / 0.7f64).powi(2);
                let h = 1e-4 * z;
                let d1 = (rho_z(z + h) - rho_z(z - h)) / (2.0 * h);
                let d2 = (rho_z(z + h) - 2.0 * rho_z(z) + rho_z(z - h)) / (h * h);
                let ([_, a1, a2], _) = loss.derivatives(r);
                assert!((a1 - d1).abs() < 1e-6, "{loss:?} r={r}: {a1} vs {d1}");
                assert!(
                    (a2 - d2).abs() < 1e-4 + 1e-3 * a2.abs(),
                    "{loss:?} r={r}: {a2} vs {d2}"
                );
            }
        }
    }

    /// The rescaled rows give the robust cost's gradient: J~^T r~ = sum rho' r j.
    #[test]
    fn scaled_rows_give_the_gradient() {
        let loss = RobustLoss::Cauchy(1.0);
        let mut r = DVector::from_vec(vec![0.3, -2.0, 5.0]);
        let mut j = DMatrix::from_row_slice(3, 1, &[1.0, 2.0, -1.0]);
        let want: f64 = (0..3).map(|i| loss.weight(r[i]) * r[i] * j[(i, 0)]).sum();
        let cost = loss.scale_rows(&mut r, &mut j);
        assert!(((j.transpose() * &r)[0] - want).abs() < 1e-12);
        assert!((cost - (0.09f64.ln_1p() + 4f64.ln_1p() + 25f64.ln_1p())).abs() < 1e-12);
    }

    #[test]
    fn refuses_unknown_names_and_bad_scales() {
        let field = |e: Error| match e {
            Error::InvalidArgument { field, .. } => field,
            other => panic!("{other:?}"),
        };
        assert_eq!(
            field(Robust::parse(Some("tukey"), None).unwrap_err()),
            "robust"
        );
        assert_eq!(
            field(Robust::parse(Some("huber"), Some(0.0)).unwrap_err()),
            "robust_scale"
        );
        assert_eq!(
            field(Robust::parse(None, Some(f64::NAN)).unwrap_err()),
            "robust_scale"
        );
        assert_eq!(Robust::parse(None, None).unwrap(), None);
    }
}
