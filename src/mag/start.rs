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

/// Centre b and symmetric W (h = W (m - b), |h| = `field`) of the quadric fit to the samples.
pub fn ellipsoid(mag: &[f64], weights: Option<&[f64]>, field: f64) -> Result<[f64; N_PARAMS]> {
    let norm = normalisation(mag, weights);
    // a (x^2 - z^2) + b (y^2 - z^2) + 2d yz + 2e xz + 2f xy + g.x + k = -z^2, c = 1 - a - b.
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
    let p = a
        .cholesky()
        .ok_or_else(|| not_an_ellipsoid("a degenerate quadric"))?
        .solve(&y);
    let quadric = Matrix3::new(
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
    let g = Vector3::new(p[5], p[6], p[7]);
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
