//! The model prepared for fast repeated evaluation: forward (Eq. 10) and exact inverse.

use super::cost::row;
use super::lanes::Lanes4;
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
    k2: Vector3<f64>,
    /// K b0, the bias in pulses.
    kb: Vector3<f64>,
    /// M = diag(K) Ta.
    m: Matrix3<f64>,
    /// M^-1.
    m_inv: Matrix3<f64>,
    /// K2 = 0: the model is linear and A = M^-1 (N - K b0) exactly, with no sweep.
    linear: bool,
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
        let (m, m_inv) = model_matrices(&params)?;
        Ok(Self::assemble(params, m, m_inv))
    }

    /// [`Sensor::prepare`], reusing M and M^-1 from `cache` when K and the S terms are the
    /// same numbers as last time (an optimizer moving only b0 or K2 never needs a new inverse);
    /// the same result, bit for bit.
    #[inline]
    pub fn prepare_cached(params: Params, cache: &mut MatrixCache) -> Result<Self> {
        let key = MatrixCache::key(&params);
        let (m, m_inv) = match cache.last {
            Some((last, m, m_inv)) if MatrixCache::same(&last, &key) => (m, m_inv),
            _ => {
                let (m, m_inv) = model_matrices(&params)?;
                cache.last = Some((key, m, m_inv));
                (m, m_inv)
            }
        };
        Ok(Self::assemble(params, m, m_inv))
    }

    #[inline(always)]
    fn assemble(params: Params, m: Matrix3<f64>, m_inv: Matrix3<f64>) -> Self {
        let k = Vector3::from(params.scale());
        let k2 = Vector3::from(params.nonlinear());
        Sensor {
            params,
            kb: k.component_mul(&Vector3::from(params.bias())),
            k2,
            linear: k2 == Vector3::zeros(),
            m,
            m_inv,
        }
    }

    /// K2 = 0: A = M^-1 (N - K b0), no sweep.
    #[inline]
    pub fn is_linear(&self) -> bool {
        self.linear
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    /// M = diag(K) Ta (Eq. 10) and the M^-1 that the inverse uses.
    pub fn matrices(&self) -> (&Matrix3<f64>, &Matrix3<f64>) {
        (&self.m, &self.m_inv)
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
    /// stop once that is below 1e-14 of |A|. After [`FIXED_POINT_SWEEPS`] slow sweeps Newton
    /// goes on from the last; after a sweep that overflows, from the start. `None` when Newton
    /// does not converge either (a nonsense parameter set). With K2 = 0 the first guess
    /// M^-1 (N - K b0) is exact and is returned at once, unless |A|^2 overflows (beyond 1e154:
    /// Newton decides).
    #[inline(always)]
    pub fn inverse(&self, n: &Vector3<f64>) -> Option<Vector3<f64>> {
        let linear = n - self.kb;
        let mut a = self.m_inv * linear;
        if self.linear {
            return if a.norm_squared().is_finite() {
                Some(a)
            } else {
                self.inverse_by_newton(n)
            };
        }
        let mut previous = 0.0;
        for sweep in 1..=FIXED_POINT_SWEEPS {
            let next = self.m_inv * (linear - self.k2.component_mul(&a.component_mul(&a)));
            // Squared norms throughout: no square root in the hot loop.
            let change = (next - a).norm_squared();
            // A sweep that changes nothing has reached the fixed point exactly; the rest would
            // repeat it. (Not `change == 0` alone: a change of 1e-163 squares to 0 and is a
            // move. Not `next == a` alone: inf == inf, and an overflowed guess is no solution.)
            let fixed = change == 0.0 && next == a;
            a = next;
            if fixed || (sweep >= FIRST_TEST && converged(change, previous, a.norm_squared())) {
                return Some(a);
            }
            if !change.is_finite() {
                return self.inverse_by_newton(n);
            }
            previous = change;
        }
        // Slow but finite sweeps: Newton goes on from the last, much closer than the start.
        self.newton(n, a)
    }

    /// Newton from M^-1 (N - K b0): where [`Sensor::inverse`] goes when its sweeps diverge.
    #[inline(never)]
    pub(crate) fn inverse_by_newton(&self, n: &Vector3<f64>) -> Option<Vector3<f64>> {
        self.newton(n, self.m_inv * (n - self.kb))
    }

    /// |A| for G groups of four raw rows (`raw` holds their 12 G values), NaN where the model
    /// cannot be inverted: [`Sensor::inverse`] run in lanes of `V`, giving its bits. Each step
    /// runs over all G groups before the next, so that the processor overlaps G independent
    /// chains of dependent operations; the first [`FIRST_TEST`] sweeps and their test have no
    /// branches. The rare lanes still moving after them go on in [`Sensor::finish_group`].
    #[inline(always)]
    pub(crate) fn norms_of_groups<V: Lanes4, const G: usize>(
        &self,
        isa: V::Isa,
        raw: &[f64],
    ) -> [V; G] {
        // (No `array::from_fn` here: it is not inlined, and AVX2 instructions cannot be
        // inlined into it.)
        let row = |r: usize| splat(isa, &self.m_inv.row(r).transpose());
        let m = [row(0), row(1), row(2)];
        let kb = splat(isa, &self.kb);
        // N - K b0 and the first guess M^-1 (N - K b0), per group.
        let mut linear = [[V::splat(isa, 0.0); 3]; G];
        let mut a = linear;
        for g in 0..G {
            let [x, y, z] = V::load_rows(isa, &raw[12 * g..12 * (g + 1)]);
            linear[g] = [x.sub(kb[0]), y.sub(kb[1]), z.sub(kb[2])];
            a[g] = product(&m, &linear[g]);
        }
        if self.linear {
            return self.linear_norms(isa, raw, &a);
        }
        let k2 = splat(isa, &self.k2);
        let mut change = [V::splat(isa, 0.0); G];
        let mut previous = change;
        // A lane whose change was not finite: the scalar code has left for Newton. A lane at its
        // exact fixed point (where the scalar code returns early) repeats it with changes of 0:
        // all lanes do all the sweeps.
        let mut finite = [V::all_lanes(isa); G];
        for _ in 0..FIRST_TEST {
            for g in 0..G {
                previous[g] = change[g];
                change[g] = sweep(&m, &k2, &linear[g], &mut a[g]);
                finite[g] = V::and(finite[g], change[g].below_infinity());
            }
        }
        let mut norms = [V::splat(isa, 0.0); G];
        let mut squared = norms;
        let mut stopped = [V::all_lanes(isa); G];
        // One branch for all the groups: whether any lane goes on.
        let mut all_stopped = V::all_lanes(isa);
        for g in 0..G {
            squared[g] = norm_squared(&a[g]);
            stopped[g] = V::and(
                finite[g],
                converged_lanes(isa, change[g], previous[g], squared[g]),
            );
            all_stopped = V::and(all_stopped, stopped[g]);
            norms[g] = squared[g].sqrt();
        }
        if V::all(all_stopped) {
            return norms;
        }
        for g in 0..G {
            if !V::all(stopped[g]) {
                let group = Group {
                    linear: linear[g],
                    a: a[g],
                    change: change[g],
                    squared: squared[g],
                    finite: finite[g],
                    stopped: stopped[g],
                };
                let raw = &raw[12 * g..12 * (g + 1)];
                norms[g] = self.finish_group(isa, raw, &m, &k2, group);
            }
        }
        norms
    }

    /// The norms of a linear sensor's first guesses, exact with K2 = 0; Newton where |A|^2
    /// overflowed, as in the scalar code. (Tested on the squares: the branch need not wait
    /// for the square roots.)
    #[inline(always)]
    fn linear_norms<V: Lanes4, const G: usize>(
        &self,
        isa: V::Isa,
        raw: &[f64],
        a: &[[V; 3]; G],
    ) -> [V; G] {
        let mut norms = [V::splat(isa, 0.0); G];
        for g in 0..G {
            let squared = norm_squared(&a[g]);
            norms[g] = squared.sqrt();
            if !V::all(squared.below_infinity()) {
                let mut repaired = norms[g].to_array();
                self.overflowed_to_newton(&raw[12 * g..12 * (g + 1)], &mut repaired);
                norms[g] = V::load(isa, repaired);
            }
        }
        norms
    }

    /// A group of [`Sensor::norms_of_groups`] with lanes that have not stopped after
    /// [`FIRST_TEST`] sweeps: more sweeps of all four lanes while one is open, each lane's |A|
    /// taken where the scalar code returns; then Newton, from the start where a change was not
    /// finite (`group.finite` false), from the last sweep where the sweeps ran out.
    #[inline(always)]
    fn finish_group<V: Lanes4>(
        &self,
        isa: V::Isa,
        raw: &[f64],
        m: &[[V; 3]; 3],
        k2: &[V; 3],
        mut group: Group<V>,
    ) -> V {
        let mut diverged = V::except(V::all_lanes(isa), group.finite);
        let mut open = V::except(group.finite, group.stopped);
        // |A|^2 where each lane stopped.
        let mut kept = group.squared;
        for _ in FIRST_TEST + 1..=FIXED_POINT_SWEEPS {
            let previous = group.change;
            group.change = sweep(m, k2, &group.linear, &mut group.a);
            let squared = norm_squared(&group.a);
            let stops = V::and(open, converged_lanes(isa, group.change, previous, squared));
            kept = V::select(stops, squared, kept);
            let going = V::except(open, stops);
            let broke = V::except(going, group.change.below_infinity());
            diverged = V::or(diverged, broke);
            open = V::except(going, broke);
            if V::none(open) {
                break;
            }
        }
        let mut norms = kept.sqrt().to_array();
        if !V::none(V::or(diverged, open)) {
            let a = group.a.map(V::to_array);
            let (diverged, open) = (V::mask_array(diverged), V::mask_array(open));
            self.newton_lanes(raw, &a, diverged, open, &mut norms);
        }
        V::load(isa, norms)
    }

    /// [`Sensor::finish_group`]'s lanes for Newton, as the scalar code: from the start after an
    /// overflow, else from the last sweep `a` of a lane that ran out of sweeps.
    #[cold]
    #[inline(never)]
    fn newton_lanes(
        &self,
        raw: &[f64],
        a: &[[f64; 4]; 3],
        diverged: [bool; 4],
        open: [bool; 4],
        norms: &mut [f64; 4],
    ) {
        for l in 0..4 {
            if diverged[l] {
                norms[l] = self.newton_norm(raw, l);
            } else if open[l] {
                let last = Vector3::new(a[0][l], a[1][l], a[2][l]);
                norms[l] = self
                    .newton(&row(raw, l), last)
                    .map_or(f64::NAN, |a| a.norm());
            }
        }
    }

    /// The lanes of a linear sensor whose |A| overflowed, by Newton.
    #[cold]
    #[inline(never)]
    fn overflowed_to_newton<const L: usize>(&self, raw: &[f64], norms: &mut [f64; L]) {
        for (l, norm) in norms.iter_mut().enumerate() {
            if !norm.is_finite() {
                *norm = self.newton_norm(raw, l);
            }
        }
    }

    /// |A| of lane `l` of `raw` by Newton from the start; NaN when it fails.
    #[cold]
    fn newton_norm(&self, raw: &[f64], l: usize) -> f64 {
        self.inverse_by_newton(&row(raw, l))
            .map_or(f64::NAN, |a| a.norm())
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
        let k = self.params.scale();
        let ta_a_b = self.params.misalignment() * a + Vector3::from(self.params.bias());
        for j in 0..3 {
            out[j] = -w[j] * ta_a_b[j];
            out[3 + j] = -w[j] * k[j];
            out[12 + j] = -w[j] * a[j] * a[j];
        }
        for (idx, &(row, col)) in MISALIGNMENT_CELLS.iter().enumerate() {
            out[6 + idx] = -w[row] * k[row] * a[col];
        }
        norm > 0.0
    }
}

/// One group's state after [`FIRST_TEST`] sweeps in [`Sensor::norms_of_groups`]: N - K b0,
/// A, the last sweep's squared change and |A|^2, the lanes whose changes were all finite and
/// those that stopped.
#[derive(Clone, Copy)]
struct Group<V: Lanes4> {
    linear: [V; 3],
    a: [V; 3],
    change: V,
    squared: V,
    finite: V::Mask,
    stopped: V::Mask,
}

/// M^-1 v for one group's lanes (`m` holds M^-1 splatted).
#[inline(always)]
fn product<V: Lanes4>(m: &[[V; 3]; 3], v: &[V; 3]) -> [V; 3] {
    let dot = |r: [V; 3]| r[0].mul(v[0]).add(r[1].mul(v[1])).add(r[2].mul(v[2]));
    [dot(m[0]), dot(m[1]), dot(m[2])]
}

/// Each component of `v` in all four lanes.
#[inline(always)]
fn splat<V: Lanes4>(isa: V::Isa, v: &Vector3<f64>) -> [V; 3] {
    [
        V::splat(isa, v[0]),
        V::splat(isa, v[1]),
        V::splat(isa, v[2]),
    ]
}

/// |v|^2 per lane, summed x, y, z as the scalar code does.
#[inline(always)]
fn norm_squared<V: Lanes4>(v: &[V; 3]) -> V {
    v[0].mul(v[0]).add(v[1].mul(v[1])).add(v[2].mul(v[2]))
}

/// One fixed-point sweep on one group in lanes of `V`: A <- M^-1 (N - K b0 - K2 A^2); returns
/// the squared change.
#[inline(always)]
fn sweep<V: Lanes4>(m: &[[V; 3]; 3], k2: &[V; 3], linear: &[V; 3], a: &mut [V; 3]) -> V {
    let q = |c: usize| linear[c].sub(k2[c].mul(a[c].mul(a[c])));
    let q = [q(0), q(1), q(2)];
    let next = product(m, &q);
    // (d0^2 + d1^2) + d2^2: the scalar code's 0 + d0^2 + ... to the bit, as d0^2 >= 0.
    let d = |r: usize| next[r].sub(a[r]);
    let (d0, d1, d2) = (d(0), d(1), d(2));
    let change = d0.mul(d0).add(d1.mul(d1)).add(d2.mul(d2));
    *a = next;
    change
}

/// [`converged`] in lanes, without its short-circuits.
#[inline(always)]
fn converged_lanes<V: Lanes4>(isa: V::Isa, change: V, previous: V, norm_squared: V) -> V::Mask {
    let tolerance = V::splat(isa, INVERSE_TOLERANCE * INVERSE_TOLERANCE).mul(norm_squared);
    let four_change = V::splat(isa, 4.0).mul(change);
    let shrinking = four_change.le(previous);
    let small = four_change.mul(change).le(tolerance.mul(previous));
    V::or(change.eq(V::splat(isa, 0.0)), V::and(shrinking, small))
}

/// M = diag(K) Ta (Eq. 10) and M^-1, refused when M is singular or ill-conditioned.
#[inline(always)]
fn model_matrices(params: &Params) -> Result<(Matrix3<f64>, Matrix3<f64>)> {
    let k = Vector3::from(params.scale());
    let ta = params.misalignment();
    // diag(K) Ta: row j of Ta times K_j.
    let m = Matrix3::from_fn(|r, c| k[r] * ta[(r, c)]);
    let Some(m_inv) = inverse_3x3(&m) else {
        return Err(Error::invalid(
            "params",
            "a singular diag(K) Ta",
            "an invertible model matrix",
        ));
    };
    // Beyond this condition number M^-1 N under- or overflows and the inverse means nothing.
    // Squared norms: this runs for every point an optimizer tries.
    let condition_squared = frobenius_squared(&m) * frobenius_squared(&m_inv);
    if !(condition_squared.is_finite() && condition_squared <= MAX_CONDITION * MAX_CONDITION) {
        return Err(ill_conditioned(condition_squared.sqrt()));
    }
    Ok((m, m_inv))
}

/// The last M and M^-1 that [`Sensor::prepare_cached`] computed, keyed by the bits of K and
/// the six S terms.
#[derive(Debug, Clone, Default)]
pub struct MatrixCache {
    last: Option<([u64; 9], Matrix3<f64>, Matrix3<f64>)>,
}

impl MatrixCache {
    /// Bits, not values: 0.0 and -0.0 compare equal but can give M^-1 different signs.
    fn key(params: &Params) -> [u64; 9] {
        let t = &params.0;
        let mut key = [0; 9];
        for (slot, &i) in key.iter_mut().zip(&[0, 1, 2, 6, 7, 8, 9, 10, 11]) {
            *slot = t[i].to_bits();
        }
        key
    }

    /// `a == b` without a call to memcmp (this runs for every point an optimizer tries).
    #[inline(always)]
    fn same(a: &[u64; 9], b: &[u64; 9]) -> bool {
        a.iter().zip(b).fold(0, |diff, (x, y)| diff | (x ^ y)) == 0
    }
}

/// The squared Frobenius norm, summed as a tree: four additions deep instead of nine.
#[inline(always)]
fn frobenius_squared(m: &Matrix3<f64>) -> f64 {
    let q: [f64; 9] = std::array::from_fn(|i| m[i] * m[i]);
    ((q[0] + q[1]) + (q[2] + q[3])) + ((q[4] + q[5]) + (q[6] + q[7])) + q[8]
}

/// M^-1 by cofactors over one division (the optimizers build an M for every point they try);
/// `None` for a zero or non-finite determinant.
#[inline]
fn inverse_3x3(m: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let cofactor = |r0: usize, r1: usize, c0: usize, c1: usize| {
        m[(r0, c0)] * m[(r1, c1)] - m[(r0, c1)] * m[(r1, c0)]
    };
    // adj(M)[(r, c)] is the cofactor of M[(c, r)].
    let adj = Matrix3::new(
        cofactor(1, 2, 1, 2),
        -cofactor(0, 2, 1, 2),
        cofactor(0, 1, 1, 2),
        -cofactor(1, 2, 0, 2),
        cofactor(0, 2, 0, 2),
        -cofactor(0, 1, 0, 2),
        cofactor(1, 2, 0, 1),
        -cofactor(0, 2, 0, 1),
        cofactor(0, 1, 0, 1),
    );
    let determinant = m[(0, 0)] * adj[(0, 0)] + m[(0, 1)] * adj[(1, 0)] + m[(0, 2)] * adj[(2, 0)];
    let reciprocal = 1.0 / determinant;
    (determinant.is_finite() && determinant != 0.0 && reciprocal.is_finite())
        .then(|| adj * reciprocal)
}

#[cold]
fn ill_conditioned(condition: f64) -> Error {
    Error::invalid(
        "params",
        format!(
            "a model matrix diag(K) Ta of condition number {}",
            condition.shown()
        ),
        "a condition number <= 1e12 (scale factors and misalignment of a plausible sensor)",
    )
}

/// The inverse's stopping test on the squared changes of the last two sweeps: predicted error
/// c q/(1-q) below 1e-14 |A|, with q^2 = c/p <= 1/4 bounding 1/(1-q)^2 by 4.
#[inline]
fn converged(change: f64, previous: f64, norm_squared: f64) -> bool {
    let tolerance = INVERSE_TOLERANCE * INVERSE_TOLERANCE * norm_squared;
    change == 0.0 || (4.0 * change <= previous && 4.0 * change * change <= tolerance * previous)
}
