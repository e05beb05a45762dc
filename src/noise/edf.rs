//! Equivalent degrees of freedom of a deviation estimate and its chi-square confidence interval,
//! exactly as allantools.ci has them: Greenhall & Riley's algorithm ("Uncertainty of stability
//! variances based on finite differences", 2004, eqs. 7-13 and tables 1-3; allantools
//! `edf_greenhall`), the simple formulas of NIST SP 1065 table 5 (`edf_simple`) and table 7 for
//! the total deviation (`edf_totdev`). alpha is the exponent of the rate's power spectrum
//! S(f) ~ f^alpha: +2 white phase, +1 flicker phase, 0 white rate, -1 flicker rate, -2 random
//! walk of rate.

use super::gamma::chi2_ppf;
use crate::error::{Error, Result};

/// The confidence of a one-sigma interval, erf(1 / sqrt 2) (allantools `ONE_SIGMA_CI`).
pub const ONE_SIGMA_CI: f64 = 0.682_689_492_137_085_9;

/// Greenhall's J_max: beyond it the sums are replaced by the tables' asymptotes.
const J_MAX: f64 = 100.0;

/// Eq. (7): the generalised autocovariance sw(t) of a power-law phase noise.
fn sw(t: f64, alpha: i32) -> f64 {
    let log_term = |power: i32| {
        if t == 0.0 {
            0.0
        } else {
            t.powi(power) * t.abs().ln()
        }
    };
    match alpha {
        2 => -t.abs(),
        1 => log_term(2),
        0 => t.abs().powi(3),
        -1 => log_term(4),
        -2 => t.abs().powi(5),
        -3 => log_term(6),
        _ => t.abs().powi(7), // -4; alpha + 2 = -2 from sx's F = inf never comes lower
    }
}

/// Eq. (8): sx, the phase filter of length 1/F applied to sw (F = inf: sw of alpha + 2).
fn sx(t: f64, f: f64, alpha: i32) -> f64 {
    if f.is_infinite() {
        return sw(t, alpha + 2);
    }
    f * f * (2.0 * sw(t, alpha) - sw(t - 1.0 / f, alpha) - sw(t + 1.0 / f, alpha))
}

/// Eq. (9): sz, the d-th difference of sx.
fn sz(t: f64, f: f64, alpha: i32, d: i32) -> f64 {
    let s = |k: f64| sx(t + k, f, alpha);
    match d {
        1 => 2.0 * s(0.0) - s(-1.0) - s(1.0),
        2 => 6.0 * s(0.0) - 4.0 * s(-1.0) - 4.0 * s(1.0) + s(-2.0) + s(2.0),
        _ => {
            20.0 * s(0.0) - 15.0 * s(-1.0) - 15.0 * s(1.0) + 6.0 * s(-2.0) + 6.0 * s(2.0)
                - s(-3.0)
                - s(3.0)
        }
    }
}

/// Eq. (10): the basic sum.
fn basic_sum(j: f64, m: f64, s: f64, f: f64, alpha: i32, d: i32) -> f64 {
    let first = sz(0.0, f, alpha, d).powi(2);
    let second = (1.0 - j / m) * sz(j / s, f, alpha, d).powi(2);
    let mut third = 0.0;
    for k in 1..(j as i64) {
        let k = k as f64;
        third += 2.0 * (1.0 - k / m) * sz(k / s, f, alpha, d).powi(2);
    }
    first + second + third
}

/// Table 1 (modified variances): (a0, a1).
fn table1(alpha: i32, d: i32) -> (f64, f64) {
    const T: [[(f64, f64); 3]; 7] = [
        [
            (2.0 / 3.0, 1.0 / 3.0),
            (7.0 / 9.0, 1.0 / 2.0),
            (22.0 / 25.0, 2.0 / 3.0),
        ],
        [(0.840, 0.345), (0.997, 0.616), (1.141, 0.843)],
        [(1.079, 0.368), (1.033, 0.607), (1.184, 0.848)],
        [(-1.0, -1.0), (1.048, 0.534), (1.180, 0.816)],
        [(-1.0, -1.0), (1.302, 0.535), (1.175, 0.777)],
        [(-1.0, -1.0), (-1.0, -1.0), (1.194, 0.703)],
        [(-1.0, -1.0), (-1.0, -1.0), (1.489, 0.702)],
    ];
    T[(2 - alpha) as usize][(d - 1) as usize]
}

/// Table 2 (unmodified variances): (a0, a1).
fn table2(alpha: i32, d: i32) -> (f64, f64) {
    const T: [[(f64, f64); 3]; 6] = [
        [
            (3.0 / 2.0, 1.0 / 2.0),
            (35.0 / 18.0, 1.0),
            (231.0 / 100.0, 3.0 / 2.0),
        ],
        [(78.6, 25.2), (790.0, 410.0), (9950.0, 6520.0)],
        [
            (2.0 / 3.0, 1.0 / 6.0),
            (2.0 / 3.0, 1.0 / 3.0),
            (7.0 / 9.0, 1.0 / 2.0),
        ],
        [(-1.0, -1.0), (0.852, 0.375), (0.997, 0.617)],
        [(-1.0, -1.0), (1.079, 0.368), (1.033, 0.607)],
        [(-1.0, -1.0), (-1.0, -1.0), (1.053, 0.553)],
    ];
    T[(2 - alpha) as usize][(d - 1) as usize]
}

/// Table 3 (unmodified variances, alpha = 1): (b0, b1).
fn table3(d: i32) -> (f64, f64) {
    [(6.0, 4.0), (15.23, 12.0), (47.8, 40.0)][(d - 1) as usize]
}

fn check_alpha(alpha: i32, d: i32) -> Result<()> {
    if !(-4..=2).contains(&alpha) || alpha + 2 * d <= 1 || !(1..=3).contains(&d) {
        return Err(Error::invalid(
            "alpha",
            alpha as i64,
            format!("an integer noise exponent in -4..=2 with alpha + 2 d > 1 (d = {d})"),
        ));
    }
    Ok(())
}

/// Greenhall's EDF of a d-th difference variance (d = 2 Allan, 3 Hadamard) at averaging factor
/// `m` from `n` phase samples; `overlapping` (stride 1) and `modified` (F = 1) as allantools'
/// `edf_greenhall`. NaN where allantools raises NotImplementedError (alpha = 2, r <= d).
pub fn edf_greenhall(
    alpha: i32,
    d: i32,
    m: f64,
    n: f64,
    overlapping: bool,
    modified: bool,
) -> Result<f64> {
    check_alpha(alpha, d)?;
    let f = if modified { 1.0 } else { m.trunc() };
    let s = if overlapping { m.trunc() } else { 1.0 };
    let df = d as f64;
    let l = m / f + m * df;
    let big_m = 1.0 + (s * (n - l) / m).floor();
    let j = big_m.min((df + 1.0) * s);
    let r = big_m / s;
    let inv_edf = if modified {
        if j <= J_MAX {
            basic_sum(j, big_m, s, 1.0, alpha, d) / (sz(0.0, 1.0, alpha, d).powi(2) * big_m)
        } else if r > df + 1.0 {
            let (a0, a1) = table1(alpha, d);
            (a0 - a1 / r) / r
        } else {
            let m_prime = J_MAX / r;
            basic_sum(J_MAX, J_MAX, m_prime, 1.0, alpha, d) / (sz(0.0, f, alpha, d).powi(2) * J_MAX)
        }
    } else if alpha <= 0 {
        unmodified_low_alpha(alpha, d, m, j, big_m, s, r)
    } else if alpha == 1 {
        unmodified_flicker_phase(d, m, j, big_m, s, r)
    } else {
        if r.ceil() <= df {
            return Ok(f64::NAN);
        }
        let (a0, a1) = (
            binomial(4 * d, 2 * d) / binomial(2 * d, d).powi(2),
            df / 2.0,
        );
        (a0 - a1 / r) / big_m
    };
    Ok(1.0 / inv_edf)
}

/// Greenhall's case 2 (unmodified, alpha <= 0): 1 / EDF.
fn unmodified_low_alpha(alpha: i32, d: i32, m: f64, j: f64, big_m: f64, s: f64, r: f64) -> f64 {
    let df = d as f64;
    if j <= J_MAX {
        let m_prime = if m * (df + 1.0) <= J_MAX {
            m
        } else {
            f64::INFINITY
        };
        basic_sum(j, big_m, s, m_prime, alpha, d) / (sz(0.0, m_prime, alpha, d).powi(2) * big_m)
    } else if r > df + 1.0 {
        let (a0, a1) = table2(alpha, d);
        (a0 - a1 / r) / r
    } else {
        let m_prime = J_MAX / r;
        basic_sum(J_MAX, J_MAX, m_prime, f64::INFINITY, alpha, d)
            / (sz(0.0, f64::INFINITY, alpha, d).powi(2) * J_MAX)
    }
}

/// Greenhall's case 3 (unmodified, alpha = 1): 1 / EDF.
fn unmodified_flicker_phase(d: i32, m: f64, j: f64, big_m: f64, s: f64, r: f64) -> f64 {
    let df = d as f64;
    if j <= J_MAX {
        basic_sum(j, big_m, s, m, 1, d) / (sz(0.0, m, 1, d).powi(2) * big_m)
    } else if r > df + 1.0 {
        let (a0, a1) = table2(1, d);
        let (b0, b1) = table3(d);
        (a0 - a1 / r) / ((b0 + b1 * m.ln()).powi(2) * r)
    } else {
        let m_prime = J_MAX / r;
        let (b0, b1) = table3(d);
        basic_sum(J_MAX, J_MAX, m_prime, m_prime, 1, d) / ((b0 + b1 * m.ln()).powi(2) * J_MAX)
    }
}

fn binomial(n: i32, k: i32) -> f64 {
    (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
}

/// NIST SP 1065 table 5 (allantools `edf_simple`): `n` phase samples, averaging factor `m`;
/// n - 1 for an alpha outside +2..-2.
pub fn edf_simple(n: f64, m: f64, alpha: i32) -> f64 {
    match alpha {
        2 => (n + 1.0) * (n - 2.0 * m) / (2.0 * (n - m)),
        0 => {
            (3.0 * (n - 1.0) / (2.0 * m) - 2.0 * (n - 2.0) / n)
                * (4.0 * m * m / (4.0 * m * m + 5.0))
        }
        1 => {
            let a = (n - 1.0) / (2.0 * m);
            let b = (2.0 * m + 1.0) * (n - 1.0) / 4.0;
            (a.ln() * b.ln()).sqrt().exp()
        }
        -1 if m == 1.0 => 2.0 * (n - 2.0) / (2.3 * n - 4.9),
        -1 => 5.0 * n * n / (4.0 * m * (n + 3.0 * m)),
        -2 => {
            let a = (n - 2.0) / (m * (n - 3.0).powi(2));
            a * ((n - 1.0).powi(2) - 3.0 * m * (n - 1.0) + 4.0 * m * m)
        }
        _ => n - 1.0,
    }
}

/// NIST SP 1065 table 7 (allantools `edf_totdev`): b n / m - c for alpha 0, -1, -2, else
/// [`edf_simple`].
pub fn edf_totdev(n: f64, m: f64, alpha: i32) -> f64 {
    let (b, c) = match alpha {
        0 => (1.50, 0.0),
        -1 => (1.17, 0.22),
        -2 => (0.93, 0.36),
        _ => return edf_simple(n, m, alpha),
    };
    b * (n / m) - c
}

/// Refuses a confidence `ci` outside (0, 1), or so near 0 or 1 that the upper tail's
/// probability 1 - min(ci, 1 - ci) / 2 rounds to 1 (then `chi2_ppf` would blame its `p`).
pub fn check_confidence(ci: f64) -> Result<()> {
    if ci > 0.0 && ci < 1.0 && 1.0 - ci.min(1.0 - ci) / 2.0 < 1.0 {
        return Ok(());
    }
    Err(Error::invalid(
        "ci",
        ci,
        "a confidence 0 < ci < 1, min(ci, 1 - ci) > 1.11e-16 (narrower tails round off)",
    ))
}

/// The interval (low, high) of a deviation `dev` with `edf` degrees of freedom at confidence
/// `ci` (NIST SP 1065 eq. 45; allantools `confidence_interval`). NaN bounds for a NaN EDF.
pub fn confidence_interval(dev: f64, edf: f64, ci: f64) -> Result<(f64, f64)> {
    check_confidence(ci)?;
    if !(edf > 0.0 && edf.is_finite()) {
        return Ok((f64::NAN, f64::NAN));
    }
    let tail = ci.min(1.0 - ci) / 2.0;
    let (chi2_low, chi2_high) = (chi2_ppf(tail, edf)?, chi2_ppf(1.0 - tail, edf)?);
    let variance = dev * dev;
    Ok((
        (edf * variance / chi2_high).sqrt(),
        (edf * variance / chi2_low).sqrt(),
    ))
}
