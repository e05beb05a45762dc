//! The model prepared for fast repeated evaluation: forward (Eq. 10) and exact inverse.

use super::params::{Params, MISALIGNMENT_CELLS};
use crate::error::{Error, Result, Shown};
use nalgebra::{Matrix3, Vector3};

/// Relative change of A below which the inverse has converged.
const INVERSE_TOLERANCE: f64 = 1e-14;
/// Fixed-point sweeps tried before falling back to Newton.
const FIXED_POINT_SWEEPS: usize = 8;
/// The largest condition number of M = diag(K) Ta accepted (Frobenius norms).
const MAX_CONDITION: f64 = 1e12;
/// The first sweep after which the inverse tests for convergence.
const FIRST_TEST: usize = 3;
/// Newton iterations before the inverse gives up.
const NEWTON_ITERATIONS: usize = 20;

/// A parameter set with its derived matrices, ready for many evaluations.
#[derive(Debug, Clone)]
pub struct Sensor {
    params: Params,
    k: Vector3<f64>,
    b0: Vector3<f64>,
    k2: Vector3<f64>,
    /// Ta (Eq. 9).
    ta: Matrix3<f64>,
    /// K b0, the bias in pulses.
    kb: Vector3<f64>,
    /// M = diag(K) Ta.
    m: Matrix3<f64>,
    /// M^-1.
    m_inv: Matrix3<f64>,
}

impl Sensor {
    /// Prepares a validated parameter set.
    pub fn new(params: Params) -> Result<Self> {
        params.validate()?;
        Self::prepare(params)
    }

    /// The derived matrices of parameters already known finite (the optimizers' points,
    /// theta0 + B z): only what would make the inverse meaningless is refused, a singular or
    /// ill-conditioned diag(K) Ta (which a zero scale factor or a singular Ta gives too).
    #[inline]
    pub fn prepare(params: Params) -> Result<Self> {
        let k = Vector3::from(params.scale());
        let ta = params.misalignment();
        // diag(K) Ta: row j of Ta times K_j.
        let m = Matrix3::from_fn(|r, c| k[r] * ta[(r, c)]);
        let m_inv = m.try_inverse().ok_or_else(|| {
            Error::invalid(
                "params",
                "a singular diag(K) Ta",
                "an invertible model matrix",
            )
        })?;
        // Beyond this condition number M^-1 N under- or overflows and the inverse means nothing.
        let condition = m.norm() * m_inv.norm();
        if !(condition.is_finite() && condition <= MAX_CONDITION) {
            return Err(Error::invalid(
                "params",
                format!(
                    "a model matrix diag(K) Ta of condition number {}",
                    condition.shown()
                ),
                "a condition number <= 1e12 (scale factors and misalignment of a plausible sensor)",
            ));
        }
        let b0 = Vector3::from(params.bias());
        Ok(Sensor {
            params,
            k,
            b0,
            kb: k.component_mul(&b0),
            k2: Vector3::from(params.nonlinear()),
            ta,
            m,
            m_inv,
        })
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Eq. (10): N = K (Ta A + b0) + K2 A^2, noise-free, in pulses.
    #[inline]
    pub fn forward(&self, a: &Vector3<f64>) -> Vector3<f64> {
        self.m * a + self.kb + self.k2.component_mul(&a.component_mul(a))
    }

    /// The specific force A with forward(A) = N, solved exactly (not Eq. 14's approximation):
    /// fixed-point sweeps A <- M^-1 (N - K b0 - K2 A^2), which contract by a factor q of about
    /// |2 K2 A / K| (1e-4 for the paper's sensor at 1 g), then Newton if they have not converged.
    /// A sweep's change c_k measures the error left before it, so the error after it is about
    /// c_k q/(1-q) with q = c_k/c_(k-1): from the third sweep on ([`FIRST_TEST`]), the sweeps
    /// stop once that is below 1e-14 of |A|. `None` when neither converges (a nonsense
    /// parameter set).
    #[inline(always)]
    pub fn inverse(&self, n: &Vector3<f64>) -> Option<Vector3<f64>> {
        let linear = n - self.kb;
        let mut a = self.m_inv * linear;
        let mut previous = 0.0;
        for sweep in 1..=FIXED_POINT_SWEEPS {
            let next = self.m_inv * (linear - self.k2.component_mul(&a.component_mul(&a)));
            // Squared norms throughout: no square root in the hot loop.
            let change = (next - a).norm_squared();
            a = next;
            // A sweep that changes nothing has reached the fixed point exactly (K2 = 0 does at
            // once); the rest would repeat it.
            if change == 0.0
                || (sweep >= FIRST_TEST && converged(change, previous, a.norm_squared()))
            {
                return Some(a);
            }
            if !change.is_finite() {
                break;
            }
            previous = change;
        }
        self.newton(n, self.m_inv * linear)
    }

    /// |A| for four raw rows at once (`raw` holds their 12 values): the first [`FIRST_TEST`]
    /// sweeps of [`Sensor::inverse`] and its test, without branches so the compiler can
    /// vectorise, giving the same bits. A lane the test does not pass is NaN: the caller
    /// finishes it with [`Sensor::inverse`].
    #[inline(always)]
    pub fn norms_of_four(&self, raw: &[f64]) -> [f64; 4] {
        // Structure of arrays, one [f64; 4] per component, plain loops over the lanes: each
        // loop is one packed operation for the vectoriser.
        let m: [[f64; 3]; 3] = std::array::from_fn(|r| std::array::from_fn(|c| self.m_inv[(r, c)]));
        let (kb, k2) = (self.kb, self.k2);
        let mut linear = [[0.0; 4]; 3];
        for c in 0..3 {
            for l in 0..4 {
                linear[c][l] = raw[3 * l + c] - kb[c];
            }
        }
        let mut a = [[0.0; 4]; 3];
        for r in 0..3 {
            for l in 0..4 {
                a[r][l] = m[r][0] * linear[0][l] + m[r][1] * linear[1][l] + m[r][2] * linear[2][l];
            }
        }
        let (mut change, mut previous) = ([0.0; 4], [0.0; 4]);
        for sweep in 0..FIRST_TEST {
            // Every lane at its exact fixed point (K2 = 0 gets there in one sweep).
            if sweep > 0 && change == [0.0; 4] {
                break;
            }
            let mut q = [[0.0; 4]; 3];
            for c in 0..3 {
                for l in 0..4 {
                    q[c][l] = linear[c][l] - k2[c] * (a[c][l] * a[c][l]);
                }
            }
            previous = change;
            change = [0.0; 4];
            for r in 0..3 {
                for l in 0..4 {
                    let next = m[r][0] * q[0][l] + m[r][1] * q[1][l] + m[r][2] * q[2][l];
                    let d = next - a[r][l];
                    change[l] += d * d;
                    a[r][l] = next;
                }
            }
        }
        let mut out = [0.0; 4];
        for l in 0..4 {
            let squared = a[0][l] * a[0][l] + a[1][l] * a[1][l] + a[2][l] * a[2][l];
            out[l] = if converged(change[l], previous[l], squared) {
                squared.sqrt()
            } else {
                f64::NAN
            };
        }
        out
    }

    fn newton(&self, n: &Vector3<f64>, mut a: Vector3<f64>) -> Option<Vector3<f64>> {
        for _ in 0..NEWTON_ITERATIONS {
            let f = self.forward(&a) - n;
            let delta = self.jacobian_a(&a).lu().solve(&f)?;
            a -= delta;
            if !a.iter().all(|v| v.is_finite()) {
                return None;
            }
            if delta.norm() <= INVERSE_TOLERANCE * a.norm() || delta.norm() == 0.0 {
                return Some(a);
            }
        }
        None
    }

    /// dN/dA = diag(K) Ta + diag(2 K2 A).
    #[inline]
    pub fn jacobian_a(&self, a: &Vector3<f64>) -> Matrix3<f64> {
        self.m + Matrix3::from_diagonal(&(2.0 * self.k2.component_mul(a)))
    }

    /// d e / d theta for the residual e = |A| - g at the solution A of raw output N, by implicit
    /// differentiation of F(A, theta) = forward(A) - N = 0: de/dtheta = -w^T dF/dtheta with
    /// w = (dF/dA)^-T A/|A|. Each dF/dtheta column touches one row, so the 15 entries are cheap.
    pub fn residual_gradient(&self, a: &Vector3<f64>, out: &mut [f64]) -> bool {
        let norm = a.norm();
        let Some(w) = self.jacobian_a(a).transpose().lu().solve(&(a / norm)) else {
            return false;
        };
        let ta_a_b = self.ta * a + self.b0;
        for j in 0..3 {
            out[j] = -w[j] * ta_a_b[j];
            out[3 + j] = -w[j] * self.k[j];
            out[12 + j] = -w[j] * a[j] * a[j];
        }
        for (idx, &(row, col)) in MISALIGNMENT_CELLS.iter().enumerate() {
            out[6 + idx] = -w[row] * self.k[row] * a[col];
        }
        norm > 0.0
    }
}

/// The inverse's stopping test on the squared changes of the last two sweeps: predicted error
/// c q/(1-q) below 1e-14 |A|, with q^2 = c/p <= 1/4 bounding 1/(1-q)^2 by 4.
#[inline]
fn converged(change: f64, previous: f64, norm_squared: f64) -> bool {
    let tolerance = INVERSE_TOLERANCE * INVERSE_TOLERANCE * norm_squared;
    change == 0.0 || (4.0 * change <= previous && 4.0 * change * change <= tolerance * previous)
}
