//! The chi-square quantile through the inverse of the regularized lower incomplete gamma function
//! P(a, x) = gamma(a, x) / Gamma(a): chi2.ppf(p, nu) = 2 P^-1(nu / 2, p). The confidence
//! intervals of a deviation need it (NIST SP 1065 eq. 45); no crate of ours has it.

use crate::error::{Error, Result};

/// Relative accuracy the series, continued fraction and Halley steps aim for.
const EPS: f64 = 1e-15;
/// Most terms of the series or the continued fraction (enough for a up to ~1e10).
const MAX_TERMS: usize = 10_000_000;

/// ln Gamma(x) for x > 0 (Lanczos, g = 7, n = 9; relative error ~1e-15).
pub fn ln_gamma(x: f64) -> f64 {
    const COEF: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection: Gamma(x) Gamma(1 - x) = pi / sin(pi x).
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let z = x - 1.0;
    let mut sum = COEF[0];
    for (k, c) in COEF.iter().enumerate().skip(1) {
        sum += c / (z + k as f64);
    }
    let t = z + 7.5;
    0.5 * (2.0 * std::f64::consts::PI).ln() + (z + 0.5) * t.ln() - t + sum.ln()
}

/// ln(exp(-x) x^a / Gamma(a)). For large a the three terms are ~a ln a each and cancel; there
/// Stirling's series gives a (ln(1 + d) - d) + ln(a / 2 pi) / 2 - corrections, d = (x - a) / a,
/// which keeps its digits.
fn ln_prefactor(a: f64, x: f64) -> f64 {
    if a < 10.0 {
        return a * x.ln() - x - ln_gamma(a);
    }
    let d = (x - a) / a;
    let (inv, inv2) = (1.0 / a, 1.0 / (a * a));
    let stirling =
        inv * (1.0 / 12.0 - inv2 * (1.0 / 360.0 - inv2 * (1.0 / 1260.0 - inv2 / 1680.0)));
    a * (d.ln_1p() - d) + 0.5 * (a / (2.0 * std::f64::consts::PI)).ln() - stirling
}

/// exp(-x) x^a / Gamma(a), the factor common to the series and the continued fraction.
fn gamma_prefactor(a: f64, x: f64) -> f64 {
    ln_prefactor(a, x).exp()
}

/// P(a, x) by its series, for x < a + 1.
fn lower_series(a: f64, x: f64) -> f64 {
    let (mut term, mut sum, mut ap) = (1.0 / a, 1.0 / a, a);
    for _ in 0..MAX_TERMS {
        ap += 1.0;
        term *= x / ap;
        sum += term;
        if term.abs() < sum.abs() * EPS {
            break;
        }
    }
    sum * gamma_prefactor(a, x)
}

/// Q(a, x) = 1 - P(a, x) by its continued fraction (modified Lentz), for x >= a + 1.
fn upper_fraction(a: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let mut b = x + 1.0 - a;
    let mut c = 1.0 / TINY;
    let mut d = 1.0 / b;
    let mut h = d;
    for i in 1..MAX_TERMS {
        let an = -(i as f64) * (i as f64 - a);
        b += 2.0;
        d = an * d + b;
        if d.abs() < TINY {
            d = TINY;
        }
        c = b + an / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        let delta = d * c;
        h *= delta;
        if (delta - 1.0).abs() < EPS {
            break;
        }
    }
    h * gamma_prefactor(a, x)
}

/// The regularized lower incomplete gamma function P(a, x), a > 0, x >= 0.
pub fn regularized_gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        0.0
    } else if x < a + 1.0 {
        lower_series(a, x)
    } else {
        1.0 - upper_fraction(a, x)
    }
}

/// P(a, x) - p, taken from the side that keeps its digits (Q near p -> 1).
fn residual(a: f64, x: f64, p: f64) -> f64 {
    if x < a + 1.0 {
        lower_series(a, x) - p
    } else {
        (1.0 - p) - upper_fraction(a, x)
    }
}

/// The first guess of P^-1(a, p) (Numerical Recipes 3rd ed., 6.2.1: Wilson-Hilferty for a > 1).
fn first_guess(a: f64, p: f64) -> f64 {
    if a > 1.0 {
        let pp = if p < 0.5 { p } else { 1.0 - p };
        let t = (-2.0 * pp.ln()).sqrt();
        let mut z = (2.30753 + t * 0.27061) / (1.0 + t * (0.99229 + t * 0.04481)) - t;
        if p < 0.5 {
            z = -z;
        }
        (a * (1.0 - 1.0 / (9.0 * a) - z / (3.0 * a.sqrt())).powi(3)).max(1e-3)
    } else {
        let t = 1.0 - a * (0.253 + a * 0.12);
        if p < t {
            (p / t).powf(1.0 / a)
        } else {
            1.0 - (1.0 - (p - t) / (1.0 - t)).ln()
        }
    }
}

/// x with P(a, x) = p, for a > 0 and 0 < p < 1 (Halley's method from [`first_guess`]).
pub fn inverse_regularized_gamma_p(a: f64, p: f64) -> Result<f64> {
    if !(a > 0.0 && a.is_finite()) {
        return Err(Error::invalid("a", a, "a finite a > 0"));
    }
    if !(p > 0.0 && p < 1.0) {
        return Err(Error::invalid("p", p, "a probability 0 < p < 1"));
    }
    let mut x = first_guess(a, p);
    for _ in 0..100 {
        // dP/dx = exp(-x) x^(a-1) / Gamma(a)
        let density = gamma_prefactor(a, x) / x;
        if density == 0.0 {
            break;
        }
        let u = residual(a, x, p) / density;
        let step = u / (1.0 - 0.5 * (u * ((a - 1.0) / x - 1.0)).min(1.0));
        let next = x - step;
        x = if next <= 0.0 { 0.5 * x } else { next };
        if step.abs() <= 1e-15 * x {
            break;
        }
    }
    Ok(x)
}

/// The chi-square quantile of probability `p` with `dof` degrees of freedom (scipy.stats.chi2.ppf).
pub fn chi2_ppf(p: f64, dof: f64) -> Result<f64> {
    if !(dof > 0.0 && dof.is_finite()) {
        return Err(Error::invalid("edf", dof, "finite degrees of freedom > 0"));
    }
    Ok(2.0 * inverse_regularized_gamma_p(0.5 * dof, p)?)
}
