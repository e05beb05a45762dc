//! The algebraic start: a linear least-squares quadric fit normalised by trace(A) = 1 (Rosin's
//! normalisation; not Li and Griffiths' ellipsoid-specific constraint 4J - I^2 > 0, so a
//! non-ellipsoidal quadric is possible and refused), and for the hard model a linear sphere fit.

use super::model::{B, N_PARAMS, W};
use super::problem::PARALLEL_MIN;
use crate::error::{Error, Result};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use rayon::prelude::*;

/// Weighted mean and RMS distance from it: the normalisation that keeps the quadric's normal
/// equations conditioned whatever the units and the hard iron.
fn normalisation(mag: &[f64], weights: Option<&[f64]>) -> (Vector3<f64>, f64) {
    let weight = |i: usize| weights.map_or(1.0, |w| w[i]);
    let n = mag.len() / 3;
    let total: f64 = (0..n).map(weight).sum();
    let mut mu = Vector3::zeros();
    for i in 0..n {
        mu += weight(i) * Vector3::new(mag[3 * i], mag[3 * i + 1], mag[3 * i + 2]);
    }
    mu /= total;
    let spread: f64 = (0..n)
        .map(|i| {
            weight(i)
                * (Vector3::new(mag[3 * i], mag[3 * i + 1], mag[3 * i + 2]) - mu).norm_squared()
        })
        .sum();
    (mu, (spread / total).sqrt())
}

/// Normal equations sum w D D^T, sum w D t of a linear fit whose design row and target at a
/// normalised sample x are `row(x)`.
fn normal_equations<const D: usize>(
    mag: &[f64],
    weights: Option<&[f64]>,
    (mu, sigma): (Vector3<f64>, f64),
    row: impl Fn(&[f64; 3]) -> ([f64; D], f64) + Sync,
) -> (SMatrix<f64, D, D>, SVector<f64, D>) {
    let block = |range: std::ops::Range<usize>| {
        let (mut a, mut y) = (SMatrix::<f64, D, D>::zeros(), SVector::<f64, D>::zeros());
        for i in range {
            let w = weights.map_or(1.0, |w| w[i]);
            let x = std::array::from_fn(|k| (mag[3 * i + k] - mu[k]) / sigma);
            let (d, t) = row(&x);
            for p in 0..D {
                y[p] += w * d[p] * t;
                for q in p..D {
                    a[(p, q)] += w * d[p] * d[q];
                }
            }
        }
        (a, y)
    };
    let n = mag.len() / 3;
    let (mut a, y) = if n < PARALLEL_MIN {
        block(0..n)
    } else {
        (0..n.div_ceil(PARALLEL_MIN))
            .into_par_iter()
            .map(|b| block(b * PARALLEL_MIN..((b + 1) * PARALLEL_MIN).min(n)))
            .reduce(
                || (SMatrix::zeros(), SVector::zeros()),
                |x, z| (x.0 + z.0, x.1 + z.1),
            )
    };
    for p in 0..D {
        for q in 0..p {
            a[(p, q)] = a[(q, p)];
        }
    }
    (a, y)
}

fn not_an_ellipsoid(why: &str) -> Error {
    Error::invalid(
        "mag",
        format!("samples that no ellipsoid fits ({why})"),
        "samples of a sensor turned through many orientations in a steady field",
    )
}

/// The linear quadric fit in normalised coordinates x = (m - mu) / sigma: p of
/// a (x^2 - z^2) + b (y^2 - z^2) + 2d yz + 2e xz + 2f xy + g.x + k = -z^2 (c = 1 - a - b, so
/// trace(A) = 1). Shift and scale of the samples change only (mu, sigma), never p.
pub struct Quadric {
    /// None when the design is singular (samples on a surface of lower degree, or too few).
    p: Option<SVector<f64, 9>>,
    norm: (Vector3<f64>, f64),
}

/// Fits the quadric of [`Quadric`] to the samples (one pass).
pub fn quadric(mag: &[f64], weights: Option<&[f64]>) -> Quadric {
    let norm = normalisation(mag, weights);
    let (a, y) = normal_equations::<9>(mag, weights, norm, |x| {
        let [x, yy, z] = *x;
        (
            [
                x * x - z * z,
                yy * yy - z * z,
                2.0 * yy * z,
                2.0 * x * z,
                2.0 * x * yy,
                x,
                yy,
                z,
                1.0,
            ],
            -z * z,
        )
    });
    Quadric {
        p: a.cholesky().map(|c| c.solve(&y)),
        norm,
    }
}

/// A and g of the quadric x^T A x + g.x + k = 0 of p.
fn quadric_matrix(p: &SVector<f64, 9>) -> (Matrix3<f64>, Vector3<f64>) {
    let a = Matrix3::new(
        p[0],
        p[4],
        p[3],
        p[4],
        p[1],
        p[2],
        p[3],
        p[2],
        1.0 - p[0] - p[1],
    );
    (a, Vector3::new(p[5], p[6], p[7]))
}

/// The samples' scatter about the fitted quadric relative to their spread: the robust standard
/// deviation (1.4826 median) of the first-order distances e_i / |grad e_i| of the normalised
/// samples (RMS distance 1 from their mean) to the surface. Independent of any shift (hard iron,
/// an ADC's offset) and scale (units) of the samples: about sigma / R for a sensor turned in a
/// field (noise sigma, radius R in raw units), 0.25-0.45 for samples of one orientation, which no
/// surface passes through; infinite when the samples do not spread at all, 0 when the design is
/// singular (samples exactly on a lower-degree surface, as exact planar motion: not one point).
pub fn thickness(mag: &[f64], weights: Option<&[f64]>, quadric: &Quadric) -> f64 {
    let (mu, sigma) = quadric.norm;
    if !(sigma.is_finite() && sigma > 0.0) {
        return f64::INFINITY;
    }
    let Some(p) = &quadric.p else {
        return 0.0;
    };
    let (a, g) = quadric_matrix(p);
    let distances: Vec<f64> = mag
        .chunks_exact(3)
        .enumerate()
        .step_by((mag.len() / 3 / THICKNESS_SAMPLES).max(1))
        .filter(|&(i, _)| weights.is_none_or(|w| w[i] > 0.0))
        .map(|(_, m)| {
            let x = (Vector3::new(m[0], m[1], m[2]) - mu) / sigma;
            let ax = a * x;
            let e = x.dot(&ax) + g.dot(&x) + p[8];
            e / (2.0 * ax + g).norm()
        })
        .collect();
    crate::calib::robust_sigma(&distances)
}

/// Samples [`thickness`] looks at (a strided subset): its median is then within about 1 % of
/// all samples', ample for a threshold that separates 0.02 from 0.2.
const THICKNESS_SAMPLES: usize = 10_000;

/// Centre b and symmetric W (h = W (m - b), |h| = `field`) of the fitted quadric.
pub fn ellipsoid(fit: &Quadric, field: f64) -> Result<[f64; N_PARAMS]> {
    let norm = fit.norm;
    let p = fit
        .p
        .ok_or_else(|| not_an_ellipsoid("a degenerate quadric"))?;
    let (quadric, g) = quadric_matrix(&p);
    let inverse = quadric
        .try_inverse()
        .ok_or_else(|| not_an_ellipsoid("a singular quadric"))?;
    let centre = -0.5 * inverse * g;
    let s = (centre.transpose() * quadric * centre)[0] - p[8];
    let eigen = (quadric / s).symmetric_eigen();
    if !eigen.eigenvalues.iter().all(|&v| v > 0.0 && v.is_finite()) {
        return Err(not_an_ellipsoid("a quadric that is not an ellipsoid"));
    }
    let root = eigen.eigenvectors
        * Matrix3::from_diagonal(&eigen.eigenvalues.map(f64::sqrt))
        * eigen.eigenvectors.transpose();
    let (mu, sigma) = norm;
    let mut theta = [0.0; N_PARAMS];
    for j in 0..3 {
        theta[B + j] = mu[j] + sigma * centre[j];
        for k in 0..3 {
            theta[W + 3 * j + k] = field * root[(j, k)] / sigma;
        }
    }
    Ok(theta)
}

/// Centre b and radius R of the linear sphere fit |m|^2 = 2 b . m + k.
pub fn sphere(mag: &[f64], weights: Option<&[f64]>) -> Result<([f64; 3], f64)> {
    let norm = normalisation(mag, weights);
    let (a, y) = normal_equations::<4>(mag, weights, norm, |x| {
        (
            [2.0 * x[0], 2.0 * x[1], 2.0 * x[2], 1.0],
            x[0] * x[0] + x[1] * x[1] + x[2] * x[2],
        )
    });
    let p = a
        .cholesky()
        .ok_or_else(|| not_an_ellipsoid("a degenerate sphere"))?
        .solve(&y);
    let c = Vector3::new(p[0], p[1], p[2]);
    let r2 = p[3] + c.norm_squared();
    if r2.is_nan() || r2 <= 0.0 {
        return Err(not_an_ellipsoid("a sphere of no radius"));
    }
    let (mu, sigma) = norm;
    Ok((
        [
            mu[0] + sigma * c[0],
            mu[1] + sigma * c[1],
            mu[2] + sigma * c[2],
        ],
        sigma * r2.sqrt(),
    ))
}
