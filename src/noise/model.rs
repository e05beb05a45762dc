//! The noise terms of IEEE Std 952-1997 (annex C) in the Allan variance of a rate:
//!
//! sigma^2(tau) = 3 Q^2 / tau^2 + N^2 / tau + (2 ln 2 / pi) B^2 + K^2 tau / 3 + R^2 tau^2 / 2
//!
//! with Q quantization (phase unit), N white noise (angle/velocity random walk, unit/sqrt(Hz)),
//! B bias instability (unit), K rate random walk (unit sqrt(Hz)) and R rate ramp (unit/s). Two
//! estimates: the slope-line method of the standard, and a generalised non-negative
//! least-squares fit of all five terms to the variance at once, with the correlation between
//! the taus (`correlation`).

use super::correlation::PairIntegrals;
use super::edf::{edf_greenhall, edf_simple};
use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector};

/// A term of the model: its name, the IEEE 952 symbol, the slope of its line in the log-log
/// Allan deviation, and the noise exponent alpha (S_y(f) ~ f^alpha) its EDF is computed with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Term {
    pub name: &'static str,
    pub symbol: &'static str,
    pub slope: f64,
    pub alpha: i32,
}

/// The five terms, in the order of every array of this module.
pub const TERMS: [Term; 5] = [
    Term {
        name: "quantization",
        symbol: "Q",
        slope: -1.0,
        alpha: 2,
    },
    Term {
        name: "white_noise",
        symbol: "N",
        slope: -0.5,
        alpha: 0,
    },
    Term {
        name: "bias_instability",
        symbol: "B",
        slope: 0.0,
        alpha: -1,
    },
    Term {
        name: "random_walk",
        symbol: "K",
        slope: 0.5,
        alpha: -2,
    },
    // A ramp is deterministic; its EDF is taken as random walk's, the steepest noise.
    Term {
        name: "ramp",
        symbol: "R",
        slope: 1.0,
        alpha: -2,
    },
];

/// The Allan variance of each term per unit squared coefficient at `tau`:
/// (3 / tau^2, 1 / tau, 2 ln 2 / pi, tau / 3, tau^2 / 2).
pub fn term_basis(tau: f64) -> [f64; 5] {
    let flicker = 2.0 * std::f64::consts::LN_2 / std::f64::consts::PI;
    [
        3.0 / (tau * tau),
        1.0 / tau,
        flicker,
        tau / 3.0,
        tau * tau / 2.0,
    ]
}

/// The terms fitted to one column: coefficient (Q, N, B, K, R) and standard uncertainty; for a
/// term the fit puts at zero, the largest value within one sigma of the data (a one-sided
/// bound), NaN where the data cannot tell it from the other terms.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseFit {
    pub value: [f64; 5],
    pub std: [f64; 5],
    /// Generalised residual sum of squares r^T C^-1 r and its degrees of freedom (taus fitted -
    /// active terms).
    pub chi2: f64,
    pub dof: usize,
    /// Indices of the taus fitted (see [`FIT_TAU_RATIO`]).
    pub used: Vec<usize>,
}

/// The fit keeps a tau only this far above the last one kept: closer taus are nearly the same
/// estimate (their correlation near 1 makes the covariance singular) and add nothing.
pub const FIT_TAU_RATIO: f64 = 1.4;

/// Indices of the taus ascending at least [`FIT_TAU_RATIO`] apart, from the first.
fn thinned(taus: &[f64]) -> Vec<usize> {
    let mut used: Vec<usize> = Vec::new();
    for (i, &t) in taus.iter().enumerate() {
        if used.last().is_none_or(|&j| t >= taus[j] * FIT_TAU_RATIO) {
            used.push(i);
        }
    }
    used
}

/// Lawson & Hanson's non-negative least squares: min |A z - b|, z >= 0 (A is small).
fn nnls(a: &DMatrix<f64>, b: &DVector<f64>) -> (DVector<f64>, Vec<bool>) {
    let p = a.ncols();
    let (mut z, mut active) = (DVector::zeros(p), vec![false; p]);
    for _ in 0..(3 * p) {
        let gradient = a.transpose() * (b - a * &z);
        let candidate = (0..p)
            .filter(|&j| !active[j] && gradient[j] > 1e-12 * gradient.amax().max(f64::MIN_POSITIVE))
            .max_by(|&i, &j| gradient[i].total_cmp(&gradient[j]));
        let Some(j) = candidate else { break };
        active[j] = true;
        loop {
            let s = subset_solution(a, b, &active);
            if (0..p).all(|i| !active[i] || s[i] > 0.0) {
                z = s;
                break;
            }
            // Step towards s until the first active coefficient reaches zero; drop it.
            let step = (0..p)
                .filter(|&i| active[i] && s[i] <= 0.0)
                .map(|i| z[i] / (z[i] - s[i]))
                .fold(f64::INFINITY, f64::min);
            z += (s - &z) * step;
            for i in 0..p {
                if active[i] && z[i] <= 1e-15 * z.amax() {
                    (active[i], z[i]) = (false, 0.0);
                }
            }
        }
    }
    (z, active)
}

/// The least-squares solution on the active columns, zeros elsewhere.
fn subset_solution(a: &DMatrix<f64>, b: &DVector<f64>, active: &[bool]) -> DVector<f64> {
    let idx: Vec<usize> = (0..a.ncols()).filter(|&j| active[j]).collect();
    let sub = a.select_columns(&idx);
    let solved = sub
        .svd(true, true)
        .solve(b, 1e-13)
        .unwrap_or_else(|_| DVector::zeros(idx.len()));
    let mut full = DVector::zeros(a.ncols());
    for (k, &j) in idx.iter().enumerate() {
        full[j] = solved[k];
    }
    full
}

/// The EDF of the variance at factor m from n phase samples when term `dominant` rules it.
fn edf_of(dominant: usize, m: usize, n: usize) -> f64 {
    let alpha = TERMS[dominant].alpha;
    let edf = edf_greenhall(alpha, 2, m as f64, n as f64, true, false).unwrap_or(f64::NAN);
    if edf.is_finite() && edf > 0.0 {
        edf
    } else {
        edf_simple(n as f64, m as f64, alpha).max(1.0)
    }
}

/// The weighted NNLS fit of the five terms to the overlapping Allan variance `avar` at `taus`
/// (factors `factors`, from `phase_samples` phase samples), and its uncertainty with the taus'
/// correlation. Each tau weighs 1 / s_i^2, s_i^2 = 2 model_i^2 / edf_i the variance of a
/// chi-square estimate, edf_i Greenhall's for the noise of the term that dominates the model at
/// tau_i, iterated from the observed variance. The estimates at different taus are correlated
/// (they share samples: `correlation`), C_ij = rho_ij s_i s_j; the coefficients' covariance is
/// the sandwich (A^T W A)^-1 A^T W C W A (A^T W A)^-1 of this estimator, scaled up by chi2 over
/// its expectation under C when above 1. (A fit weighted by C^-1 itself would be biased low by
/// the model-proportional, strongly correlated errors: Peelle's puzzle.) Taus closer than
/// [`FIT_TAU_RATIO`] are thinned out first.
pub fn fit_noise(
    taus: &[f64],
    factors: &[usize],
    avar: &[f64],
    phase_samples: usize,
) -> Result<NoiseFit> {
    check_fit_input(taus, factors, avar)?;
    let used = thinned(taus);
    let pick = |v: &[f64]| -> Vec<f64> { used.iter().map(|&i| v[i]).collect() };
    let (taus_u, avar_u) = (pick(taus), pick(avar));
    let factors_u: Vec<usize> = used.iter().map(|&i| factors[i]).collect();
    let k = used.len();
    let basis: Vec<[f64; 5]> = taus_u.iter().map(|&t| term_basis(t)).collect();
    let mut model = avar_u.clone();
    let (mut coef, mut active) = (DVector::zeros(5), vec![false; 5]);
    let mut scale = vec![1.0; k];
    for _ in 0..6 {
        scale = estimate_std(&basis, &coef, &factors_u, phase_samples, &model);
        (coef, active) = whitened_nnls(&basis, &avar_u, &diagonal_whitener(&scale));
        model = model_of(&basis, &coef);
    }
    let whitener = diagonal_whitener(&scale);
    let pairs = PairIntegrals::new(&factors_u, taus[0] / factors[0] as f64);
    let rho = pairs
        .correlation(coef.as_slice())
        .unwrap_or_else(|| DMatrix::<f64>::identity(k, k).as_slice().to_vec());
    // C in whitened units: W^1/2 C W^1/2 = rho (the scales are the s_i).
    let rho = DMatrix::from_row_slice(k, k, &rho);
    let residual =
        &whitener * (DVector::from_column_slice(&avar_u) - DVector::from_column_slice(&model));
    let chi2 = residual.norm_squared();
    let dof = k.saturating_sub(active.iter().filter(|a| **a).count());
    let (variance, expected_chi2) = sandwich(&basis, &whitener, &active, &rho);
    // A model that misses the data by more than their scatter is less certain than it says.
    let birge = if expected_chi2 > 0.0 {
        (chi2 / expected_chi2).max(1.0)
    } else {
        1.0
    };
    let mut fit = NoiseFit {
        value: [0.0; 5],
        std: [f64::NAN; 5],
        chi2,
        dof,
        used,
    };
    for j in 0..5 {
        fit.value[j] = coef[j].sqrt();
        if active[j] {
            // sigma(sqrt c) = sigma(c) / (2 sqrt c), to first order.
            fit.std[j] = (variance[j] * birge).sqrt() / (2.0 * fit.value[j]);
        } else {
            fit.std[j] = bound_at_zero(&basis, &whitener, &active, &rho, j, birge);
        }
    }
    Ok(fit)
}

/// The uncertainty of a term the fit put at zero: freed beside the active ones, its squared
/// coefficient c_j has a standard deviation sigma_c, and a term up to sqrt(sigma_c) is within one
/// sigma of the data (a one-sided bound: the first-order sigma(c) / (2 sqrt c) is infinite at
/// c = 0). NaN where the data cannot tell the term from the others (the freed fit is singular).
fn bound_at_zero(
    basis: &[[f64; 5]],
    whitener: &DMatrix<f64>,
    active: &[bool],
    rho: &DMatrix<f64>,
    j: usize,
    birge: f64,
) -> f64 {
    let mut freed = active.to_vec();
    freed[j] = true;
    let (variance, _) = sandwich(basis, whitener, &freed, rho);
    (variance[j] * birge).sqrt().sqrt()
}

fn check_fit_input(taus: &[f64], factors: &[usize], avar: &[f64]) -> Result<()> {
    let k = taus.len();
    if k < 2 || factors.len() != k || avar.len() != k {
        return Err(Error::invalid(
            "taus",
            format!("{k} taus"),
            "at least 2 taus, one variance each",
        ));
    }
    if let Some(i) = avar.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
        return Err(Error::invalid(
            format!("adev[{i}]"),
            avar[i],
            "a finite deviation > 0",
        ));
    }
    if let Some(i) = (1..k).find(|&i| taus[i] <= taus[i - 1] || taus[i].is_nan()) {
        return Err(Error::invalid(
            format!("taus[{i}]"),
            taus[i],
            "taus increasing",
        ));
    }
    Ok(())
}

fn model_of(basis: &[[f64; 5]], coef: &DVector<f64>) -> Vec<f64> {
    basis
        .iter()
        .map(|b| {
            (0..5)
                .map(|j| b[j] * coef[j])
                .sum::<f64>()
                .max(f64::MIN_POSITIVE)
        })
        .collect()
}

/// s_i, the standard deviation of the variance estimate at each tau under the model.
fn estimate_std(
    basis: &[[f64; 5]],
    coef: &DVector<f64>,
    factors: &[usize],
    phase_samples: usize,
    model: &[f64],
) -> Vec<f64> {
    (0..model.len())
        .map(|i| {
            let dominant = dominant_term(&basis[i], coef).unwrap_or(1);
            (2.0 / edf_of(dominant, factors[i], phase_samples)).sqrt() * model[i]
        })
        .collect()
}

fn diagonal_whitener(scale: &[f64]) -> DMatrix<f64> {
    DMatrix::from_diagonal(&DVector::from_iterator(
        scale.len(),
        scale.iter().map(|s| 1.0 / s),
    ))
}

fn dominant_term(basis: &[f64; 5], coef: &DVector<f64>) -> Option<usize> {
    (0..5)
        .filter(|&j| coef[j] > 0.0)
        .max_by(|&i, &j| (basis[i] * coef[i]).total_cmp(&(basis[j] * coef[j])))
}

/// The NNLS of the whitened rows, each column scaled to unit norm (the terms span many decades).
fn whitened_nnls(
    basis: &[[f64; 5]],
    avar: &[f64],
    whitener: &DMatrix<f64>,
) -> (DVector<f64>, Vec<bool>) {
    let (a, b, norms) = whitened_system(basis, avar, whitener);
    let (z, active) = nnls(&a, &b);
    (
        DVector::from_iterator(5, (0..5).map(|j| z[j] / norms[j])),
        active,
    )
}

fn whitened_system(
    basis: &[[f64; 5]],
    avar: &[f64],
    whitener: &DMatrix<f64>,
) -> (DMatrix<f64>, DVector<f64>, [f64; 5]) {
    let k = basis.len();
    let mut a = whitener * DMatrix::from_fn(k, 5, |i, j| basis[i][j]);
    let mut norms = [1.0; 5];
    for (j, norm) in norms.iter_mut().enumerate() {
        *norm = a.column(j).norm().max(f64::MIN_POSITIVE);
        a.column_mut(j).scale_mut(1.0 / *norm);
    }
    (a, whitener * DVector::from_column_slice(avar), norms)
}

/// The variances of the active coefficients c_j (the squared terms) of the weighted fit whose
/// whitened estimates have correlation `rho`: the diagonal of B rho B^T, B = (A^T A)^-1 A^T on
/// the whitened active columns; and the expected chi2, tr((I - P) rho (I - P)), P = A B.
fn sandwich(
    basis: &[[f64; 5]],
    whitener: &DMatrix<f64>,
    active: &[bool],
    rho: &DMatrix<f64>,
) -> ([f64; 5], f64) {
    let (a, _, norms) = whitened_system(basis, &vec![0.0; basis.len()], whitener);
    let idx: Vec<usize> = (0..5).filter(|&j| active[j]).collect();
    let sub = a.select_columns(&idx);
    let mut out = [f64::NAN; 5];
    let Some(inv) = (sub.transpose() * &sub).try_inverse() else {
        return (out, 0.0);
    };
    let b = &inv * sub.transpose();
    let cov = &b * rho * b.transpose();
    for (k, &j) in idx.iter().enumerate() {
        out[j] = cov[(k, k)] / (norms[j] * norms[j]);
    }
    let rest = DMatrix::identity(basis.len(), basis.len()) - &sub * &b;
    (out, (&rest * rho * rest.transpose()).trace())
}

/// IEEE 952's slope-line estimates from one column's deviation `adev` at `taus` with its
/// interval [ci_low, ci_high]: each term is read off the line of its slope through the tau whose
/// local log-log slope is nearest it (B at the minimum of the deviation), where that slope is
/// within 0.25 of the term's (NaN otherwise). Uncertainty: half the interval, relative.
pub fn slope_line(
    taus: &[f64],
    adev: &[f64],
    ci_low: &[f64],
    ci_high: &[f64],
) -> ([f64; 5], [f64; 5]) {
    let k = taus.len();
    let (mut value, mut std) = ([f64::NAN; 5], [f64::NAN; 5]);
    if k < 3 {
        return (value, std);
    }
    let slopes: Vec<f64> = (0..k).map(|i| local_slope(taus, adev, i)).collect();
    for (j, term) in TERMS.iter().enumerate() {
        let at = if j == 2 {
            (1..k - 1)
                .filter(|&i| adev[i] <= adev[i - 1] && adev[i] <= adev[i + 1])
                .min_by(|&a, &b| adev[a].total_cmp(&adev[b]))
        } else {
            (0..k).min_by(|&a, &b| {
                (slopes[a] - term.slope)
                    .abs()
                    .total_cmp(&(slopes[b] - term.slope).abs())
            })
        };
        let Some(i) = at.filter(|&i| (slopes[i] - term.slope).abs() <= 0.25) else {
            continue;
        };
        value[j] = adev[i] / term_basis(taus[i])[j].sqrt();
        std[j] = value[j] * (ci_high[i] - ci_low[i]) / (2.0 * adev[i]);
    }
    (value, std)
}

/// d ln sigma / d ln tau at tau i (central difference, one-sided at the ends).
fn local_slope(taus: &[f64], adev: &[f64], i: usize) -> f64 {
    let (a, b) = (i.saturating_sub(1), (i + 1).min(taus.len() - 1));
    (adev[b] / adev[a]).ln() / (taus[b] / taus[a]).ln()
}
