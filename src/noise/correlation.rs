//! The correlation between overlapping Allan variance estimates at different taus, which the
//! fit of the noise terms needs: the taus share their samples, so the short ones that fix the
//! white noise move together and a fit that took them as independent would claim too small
//! an uncertainty.
//!
//! For a Gaussian stationary rate of two-sided spectrum S(f) (f in cycles per sample), the
//! estimate at factor m is the mean of z_m(i)^2, z_m the rate through the Allan filter of
//! response |H_m(f)|^2 = 2 sin^4(pi f m) / (m^2 sin^2(pi f)) (so that the variance is
//! Int |H_m|^2 S df). By Isserlis' theorem and Parseval, for many terms
//! Cov(avar_a, avar_b) ~ (2 / M) Int_{-1/2}^{1/2} |H_a|^2 |H_b|^2 S^2 df, and the correlation is
//! I_ab / sqrt(I_aa I_bb) with I_ab = Int_0^{1/2} |H_a|^2 |H_b|^2 S^2 df. Only the correlation is
//! taken from this (the variances come from Greenhall's EDF, right for few terms as well).
//! S is the sum of the model's stochastic terms (the ramp is deterministic), per unit squared
//! coefficient: quantization 4 sin^2(pi f) / tau0^2, white noise 1 / tau0, bias instability
//! 1 / (2 pi f), rate random walk tau0 / (4 sin^2(pi f)) (the spectra of `simulate`'s terms).

use std::f64::consts::PI;

/// Points of the midpoint rule per period of the fastest oscillation resolved.
const POINTS_PER_PERIOD: f64 = 16.0;
/// Periods of sin^4(pi f m) resolved; past them it is replaced by its mean, 3/8 (the tail holds
/// ~1e-4 of the integral).
const PERIODS: f64 = 32.0;
/// The stochastic terms: Q, N, B, K of `model::TERMS`.
pub(super) const STOCHASTIC: usize = 4;
/// Pairs (j, k), j <= k, of the stochastic terms.
const PAIRS: usize = STOCHASTIC * (STOCHASTIC + 1) / 2;

fn response(m: f64, f: f64, sin_pf: f64) -> f64 {
    let p = if f * m > PERIODS {
        3.0 / 8.0
    } else {
        (PI * f * m).sin().powi(4)
    };
    2.0 * p / (m * m * sin_pf * sin_pf)
}

fn spectra(f: f64, sin_pf: f64, tau0: f64) -> [f64; STOCHASTIC] {
    let s2 = sin_pf * sin_pf;
    [
        4.0 * s2 / (tau0 * tau0),
        1.0 / tau0,
        1.0 / (2.0 * PI * f),
        tau0 / (4.0 * s2),
    ]
}

/// The midpoint-rule nodes (f, weight) for the factors a <= b: f in (0, 1/2], resolving b's
/// oscillation, then a's, then geometric steps.
fn nodes(a: f64, b: f64) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let linear = |from: f64, to: f64, step: f64, out: &mut Vec<(f64, f64)>| {
        let count = ((to - from) / step).ceil().max(0.0) as usize;
        let h = (to - from) / count.max(1) as f64;
        out.extend((0..count).map(|i| (from + (i as f64 + 0.5) * h, h)));
    };
    let first = (PERIODS / b).min(0.5);
    linear(0.0, first, 1.0 / (POINTS_PER_PERIOD * b), &mut out);
    let second = (PERIODS / a).min(0.5);
    linear(first, second, 1.0 / (POINTS_PER_PERIOD * a), &mut out);
    let ratio = 1.0 + 1.0 / POINTS_PER_PERIOD;
    let mut f = second;
    while f < 0.5 {
        let next = (f * ratio).min(0.5);
        out.push((0.5 * (f + next), next - f));
        f = next;
    }
    out
}

/// I_ab per pair of terms, for every pair of factors: `integrals[(i * k + j) * PAIRS + p]`.
#[derive(Debug, Clone)]
pub(super) struct PairIntegrals {
    k: usize,
    integrals: Vec<f64>,
}

impl PairIntegrals {
    /// The integrals for the factors `factors` at sample interval `tau0`.
    pub fn new(factors: &[usize], tau0: f64) -> Self {
        let k = factors.len();
        let mut integrals = vec![0.0; k * k * PAIRS];
        for i in 0..k {
            for j in i..k {
                let (a, b) = (factors[i] as f64, factors[j] as f64);
                let sums = pair(a, b, tau0);
                integrals[(i * k + j) * PAIRS..][..PAIRS].copy_from_slice(&sums);
                integrals[(j * k + i) * PAIRS..][..PAIRS].copy_from_slice(&sums);
            }
        }
        PairIntegrals { k, integrals }
    }

    /// The correlation matrix (k x k, row-major) of the estimates for the squared coefficients
    /// `coef` (Q^2, N^2, B^2, K^2, ...), or None when the model has no stochastic term.
    pub fn correlation(&self, coef: &[f64]) -> Option<Vec<f64>> {
        let k = self.k;
        let mut weights = [0.0; PAIRS];
        let mut p = 0;
        for j in 0..STOCHASTIC {
            for l in j..STOCHASTIC {
                weights[p] = coef[j] * coef[l] * if j == l { 1.0 } else { 2.0 };
                p += 1;
            }
        }
        let cov = |i: usize, j: usize| -> f64 {
            let at = &self.integrals[(i * k + j) * PAIRS..][..PAIRS];
            at.iter().zip(&weights).map(|(v, w)| v * w).sum()
        };
        let diagonal: Vec<f64> = (0..k).map(|i| cov(i, i)).collect();
        if diagonal.iter().any(|d| !(d.is_finite() && *d > 0.0)) {
            return None;
        }
        Some(
            (0..k * k)
                .map(|ij| {
                    let (i, j) = (ij / k, ij % k);
                    cov(i, j) / (diagonal[i] * diagonal[j]).sqrt()
                })
                .collect(),
        )
    }
}

/// I_ab for each pair of terms, a <= b.
fn pair(a: f64, b: f64, tau0: f64) -> [f64; PAIRS] {
    let mut sums = [0.0; PAIRS];
    for (f, w) in nodes(a.min(b), a.max(b)) {
        let sin_pf = (PI * f).sin();
        let h = response(a, f, sin_pf) * response(b, f, sin_pf) * w;
        let s = spectra(f, sin_pf, tau0);
        let mut p = 0;
        for j in 0..STOCHASTIC {
            for l in j..STOCHASTIC {
                sums[p] += h * s[j] * s[l];
                p += 1;
            }
        }
    }
    sums
}

#[cfg(test)]
mod tests {
    use super::*;

    /// White noise, exactly: z_m = (1 / (sqrt 2 m)) (sum of the next m samples - the last m),
    /// so Sum_k R_ab(k)^2 is a finite sum over lags of the filters' cross-correlation.
    fn white_exact(a: usize, b: usize) -> f64 {
        let filter = |m: usize| -> Vec<f64> {
            let s = 1.0 / (2f64.sqrt() * m as f64);
            (0..2 * m).map(|i| if i < m { -s } else { s }).collect()
        };
        let (ha, hb) = (filter(a), filter(b));
        let lags = (ha.len() + hb.len()) as isize;
        (-lags..=lags)
            .map(|lag| {
                let r: f64 = (0..ha.len() as isize)
                    .filter_map(|i| {
                        let j = i + lag;
                        (j >= 0 && (j as usize) < hb.len()).then(|| ha[i as usize] * hb[j as usize])
                    })
                    .sum();
                r * r
            })
            .sum()
    }

    #[test]
    fn the_white_noise_correlation_equals_the_exact_sum_over_lags() {
        let factors = [1usize, 2, 4, 8, 16, 64, 256];
        let integrals = PairIntegrals::new(&factors, 0.01);
        let rho = integrals.correlation(&[0.0, 1.0, 0.0, 0.0]).unwrap();
        let k = factors.len();
        for i in 0..k {
            for j in 0..k {
                let exact = white_exact(factors[i], factors[j])
                    / (white_exact(factors[i], factors[i]) * white_exact(factors[j], factors[j]))
                        .sqrt();
                assert!(
                    (rho[i * k + j] - exact).abs() < 2e-3,
                    "{i} {j}: {} vs {exact}",
                    rho[i * k + j]
                );
            }
        }
        // Neighbouring octaves share half their samples: correlated by about a half.
        assert!(rho[1] > 0.4 && rho[3 * k + 4] > 0.5, "{rho:?}");
    }
}
