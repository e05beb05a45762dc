//! The noise terms of IEEE Std 952-1997 (annex C) in the Allan variance of a rate:
//!
//! sigma^2(tau) = 3 Q^2 / tau^2 + N^2 / tau + (2 ln 2 / pi) B^2 + K^2 tau / 3 + R^2 tau^2 / 2
//!
//! with Q quantization (phase unit), N white noise (angle/velocity random walk, unit/sqrt(Hz)),
//! B bias instability (unit), K rate random walk (unit sqrt(Hz)) and R rate ramp (unit/s). Two
//! estimates: the slope-line method of the standard, and a weighted non-negative least-squares
//! fit of all five terms to the variance at once.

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

/// The terms fitted to one column: coefficient (Q, N, B, K, R) and standard uncertainty; a
/// term the fit puts at zero has uncertainty NaN.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseFit {
    pub value: [f64; 5],
    pub std: [f64; 5],
    /// Weighted residual sum of squares and its degrees of freedom (taus - active terms).
    pub chi2: f64,
    pub dof: usize,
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
/// (factors `factors`, from `phase_samples` phase samples). Each tau weighs 1 / Var(avar) =
/// edf / (2 model^2), its EDF (Greenhall) for the noise of the term that dominates the model
/// there, iterated from the observed variance. The taus are taken as independent.
pub fn fit_noise(
    taus: &[f64],
    factors: &[usize],
    avar: &[f64],
    phase_samples: usize,
) -> Result<NoiseFit> {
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
    let basis: Vec<[f64; 5]> = taus.iter().map(|&t| term_basis(t)).collect();
    let mut model = avar.to_vec();
    let (mut coef, mut active, mut edf) = (DVector::zeros(5), vec![false; 5], vec![0.0; k]);
    for _ in 0..6 {
        for i in 0..k {
            let dominant = dominant_term(&basis[i], &coef).unwrap_or(1);
            edf[i] = edf_of(dominant, factors[i], phase_samples);
        }
        let weights: Vec<f64> = (0..k).map(|i| (edf[i] / 2.0).sqrt() / model[i]).collect();
        (coef, active) = weighted_nnls(&basis, avar, &weights);
        model = (0..k)
            .map(|i| {
                (0..5)
                    .map(|j| basis[i][j] * coef[j])
                    .sum::<f64>()
                    .max(f64::MIN_POSITIVE)
            })
            .collect();
    }
    let weights: Vec<f64> = (0..k).map(|i| (edf[i] / 2.0).sqrt() / model[i]).collect();
    let chi2: f64 = (0..k)
        .map(|i| ((avar[i] - model[i]) * weights[i]).powi(2))
        .sum();
    // The covariance scaled by the Birge ratio chi2 / dof when above 1: a model that misses
    // the data by more than their scatter is less certain than the scatter says.
    let dof = k.saturating_sub(active.iter().filter(|a| **a).count());
    let birge = if dof > 0 {
        (chi2 / dof as f64).max(1.0)
    } else {
        1.0
    };
    let variance = coefficient_variance(&basis, &weights, &active).map(|v| v * birge);
    let mut fit = NoiseFit {
        value: [0.0; 5],
        std: [f64::NAN; 5],
        chi2,
        dof,
    };
    for j in 0..5 {
        fit.value[j] = coef[j].sqrt();
        if active[j] {
            // sigma(sqrt c) = sigma(c) / (2 sqrt c), to first order.
            fit.std[j] = variance[j].sqrt() / (2.0 * fit.value[j]);
        }
    }
    Ok(fit)
}

fn dominant_term(basis: &[f64; 5], coef: &DVector<f64>) -> Option<usize> {
    (0..5)
        .filter(|&j| coef[j] > 0.0)
        .max_by(|&i, &j| (basis[i] * coef[i]).total_cmp(&(basis[j] * coef[j])))
}

/// The NNLS of the weighted rows, each column scaled to unit norm (the terms span many decades).
fn weighted_nnls(basis: &[[f64; 5]], avar: &[f64], weights: &[f64]) -> (DVector<f64>, Vec<bool>) {
    let (a, b, norms) = scaled_system(basis, avar, weights);
    let (z, active) = nnls(&a, &b);
    (
        DVector::from_iterator(5, (0..5).map(|j| z[j] / norms[j])),
        active,
    )
}

fn scaled_system(
    basis: &[[f64; 5]],
    avar: &[f64],
    weights: &[f64],
) -> (DMatrix<f64>, DVector<f64>, [f64; 5]) {
    let k = basis.len();
    let mut a = DMatrix::from_fn(k, 5, |i, j| basis[i][j] * weights[i]);
    let mut norms = [1.0; 5];
    for (j, norm) in norms.iter_mut().enumerate() {
        *norm = a.column(j).norm().max(f64::MIN_POSITIVE);
        a.column_mut(j).scale_mut(1.0 / *norm);
    }
    (
        a,
        DVector::from_iterator(k, (0..k).map(|i| avar[i] * weights[i])),
        norms,
    )
}

/// The variances of the active coefficients c_j (the squared terms), (A^T W A)^-1 on them.
fn coefficient_variance(basis: &[[f64; 5]], weights: &[f64], active: &[bool]) -> [f64; 5] {
    let (a, _, norms) = scaled_system(basis, &vec![0.0; basis.len()], weights);
    let idx: Vec<usize> = (0..5).filter(|&j| active[j]).collect();
    let sub = a.select_columns(&idx);
    let mut out = [f64::NAN; 5];
    if let Some(inv) = (sub.transpose() * &sub).try_inverse() {
        for (k, &j) in idx.iter().enumerate() {
            out[j] = inv[(k, k)] / (norms[j] * norms[j]);
        }
    }
    out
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
