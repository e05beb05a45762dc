//! Attitude integration of calibrated rates between two static intervals: the quaternion RK4 of
//! imu_tk (`quatIntegrationStepRK4`: the rate linear between samples, q' = q (x) (0, omega) / 2),
//! on each sample's own time stamp, with the derivatives of the attitude with respect to every
//! free parameter carried through each stage (forward mode). Nothing here allocates.

use super::params::{rate, scale_matrix, unbiased, Sensitivity, N_GYRO};

/// A unit quaternion (w, x, y, z), body to reference: v_ref = q (x) v_body (x) q*.
pub type Quat = [f64; 4];

/// The gyroscope samples: time stamps (s), raw rates (n x 3, row-major) and, for the
/// g-sensitive model, the specific force at each sample (n x 3, m/s^2).
#[derive(Debug, Clone, Copy)]
pub struct Series<'a> {
    pub t: &'a [f64],
    pub raw: &'a [f64],
    pub force: Option<&'a [f64]>,
}

impl Series<'_> {
    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    #[inline]
    fn force_at(&self, i: usize) -> [f64; 3] {
        match self.force {
            Some(f) => [f[3 * i], f[3 * i + 1], f[3 * i + 2]],
            None => [0.0; 3],
        }
    }
}

/// q (x) (0, w).
#[inline]
fn mul_pure(q: &Quat, w: &[f64; 3]) -> Quat {
    [
        -q[1] * w[0] - q[2] * w[1] - q[3] * w[2],
        q[0] * w[0] + q[2] * w[2] - q[3] * w[1],
        q[0] * w[1] - q[1] * w[2] + q[3] * w[0],
        q[0] * w[2] + q[1] * w[1] - q[2] * w[0],
    ]
}

/// The Hamilton product a (x) b.
#[inline]
pub fn mul(a: &Quat, b: &Quat) -> Quat {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

#[inline]
fn conj(q: &Quat) -> Quat {
    [q[0], -q[1], -q[2], -q[3]]
}

#[inline]
fn axpy(a: &Quat, h: f64, b: &Quat) -> Quat {
    [
        a[0] + h * b[0],
        a[1] + h * b[1],
        a[2] + h * b[2],
        a[3] + h * b[3],
    ]
}

/// Tangents of the attitude along each free parameter, component-major (`[c][p]`: quaternion
/// component c of parameter p) so that the per-parameter loops vectorize.
pub type Tangents = [[f64; N_GYRO]; 4];

/// Derivatives of a rate along each free parameter, component-major (`[c][p]`).
type RateTangents = [[f64; N_GYRO]; 3];

/// The rates (w0 at the step's start, w1 at its end) and their derivatives along each free
/// parameter, of one RK4 step.
struct Step<'s> {
    w0: &'s [f64; 3],
    w1: &'s [f64; 3],
    d0: &'s RateTangents,
    d1: &'s RateTangents,
}

/// (x (x) (0, y) + z (x) (0, w)) / 2 written out, for the scalar lanes of one parameter.
#[inline(always)]
fn half_sum_lanes(x: [f64; 4], y: [f64; 3], z: &Quat, w: [f64; 3]) -> [f64; 4] {
    let a = mul_pure(&x, &y);
    let b = mul_pure(z, &w);
    [
        0.5 * (a[0] + b[0]),
        0.5 * (a[1] + b[1]),
        0.5 * (a[2] + b[2]),
        0.5 * (a[3] + b[3]),
    ]
}

/// One RK4 step of q' = q (x) omega / 2 over dt, omega linear from w0 to w1, with the tangents
/// of the first `n` parameters carried along (the same RK4 applied to the variational
/// equation: the exact derivative of the step); q renormalised as imu_tk does, the tangents
/// projected accordingly.
#[inline]
fn rk4_step(q: &mut Quat, tangents: &mut Tangents, n: usize, s: &Step, dt: f64) {
    let wm = [
        0.5 * (s.w0[0] + s.w1[0]),
        0.5 * (s.w0[1] + s.w1[1]),
        0.5 * (s.w0[2] + s.w1[2]),
    ];
    let half = 0.5 * dt;
    let k1 = mul_pure(q, s.w0).map(|v| 0.5 * v);
    let q2 = axpy(q, half, &k1);
    let k2 = mul_pure(&q2, &wm).map(|v| 0.5 * v);
    let q3 = axpy(q, half, &k2);
    let k3 = mul_pure(&q3, &wm).map(|v| 0.5 * v);
    let q4 = axpy(q, dt, &k3);
    let k4 = mul_pure(&q4, s.w1).map(|v| 0.5 * v);
    let sixth = dt / 6.0;
    let mut next = *q;
    for c in 0..4 {
        next[c] += sixth * (k1[c] + 2.0 * k2[c] + 2.0 * k3[c] + k4[c]);
    }
    let norm = next.iter().map(|v| v * v).sum::<f64>().sqrt();
    let unit = next.map(|v| v / norm);
    let [t0, t1, t2, t3] = tangents;
    let (d0, d1) = (s.d0, s.d1);
    for p in 0..n.min(N_GYRO) {
        let t = [t0[p], t1[p], t2[p], t3[p]];
        let e0 = [d0[0][p], d0[1][p], d0[2][p]];
        let e1 = [d1[0][p], d1[1][p], d1[2][p]];
        let em = [
            0.5 * (e0[0] + e1[0]),
            0.5 * (e0[1] + e1[1]),
            0.5 * (e0[2] + e1[2]),
        ];
        let dk1 = half_sum_lanes(t, *s.w0, q, e0);
        let dk2 = half_sum_lanes(axpy(&t, half, &dk1), wm, &q2, em);
        let dk3 = half_sum_lanes(axpy(&t, half, &dk2), wm, &q3, em);
        let dk4 = half_sum_lanes(axpy(&t, dt, &dk3), *s.w1, &q4, e1);
        let mut d = t;
        for c in 0..4 {
            d[c] += sixth * (dk1[c] + 2.0 * dk2[c] + 2.0 * dk3[c] + dk4[c]);
        }
        let along = unit[0] * d[0] + unit[1] * d[1] + unit[2] * d[2] + unit[3] * d[3];
        t0[p] = (d[0] - unit[0] * along) / norm;
        t1[p] = (d[1] - unit[1] * along) / norm;
        t2[p] = (d[2] - unit[2] * along) / norm;
        t3[p] = (d[3] - unit[3] * along) / norm;
    }
    *q = unit;
}

/// The rate of sample i and its derivatives along the parameters of `sens`.
#[inline]
fn sample_rate(
    series: &Series,
    i: usize,
    theta: &[f64; N_GYRO],
    m: &[[f64; 3]; 3],
    sens: &[Sensitivity],
    d: &mut RateTangents,
) -> [f64; 3] {
    let u = unbiased(theta, &series.raw[3 * i..3 * i + 3]);
    let a = series.force_at(i);
    for (k, s) in sens.iter().enumerate() {
        let dk = s.at(&u, &a);
        d[0][k] = dk[0];
        d[1][k] = dk[1];
        d[2][k] = dk[2];
    }
    rate(m, theta, &u, &a)
}

/// The attitude at sample `stop` relative to sample `start` (identity there), integrating the
/// calibrated rates of samples start..=stop (every `stride`-th one, and `stop`), and in
/// `tangents` its derivatives along the parameters of `sens` (parameter p in `tangents[c][p]`;
/// pass an empty `sens` for the attitude alone).
pub fn integrate(
    series: &Series,
    start: usize,
    stop: usize,
    stride: usize,
    theta: &[f64; N_GYRO],
    sens: &[Sensitivity],
    tangents: &mut Tangents,
) -> Quat {
    let n = sens.len();
    let m = scale_matrix(theta);
    let mut q: Quat = [1.0, 0.0, 0.0, 0.0];
    for row in tangents.iter_mut() {
        row[..n].fill(0.0);
    }
    let (mut d0, mut d1): (RateTangents, RateTangents) = ([[0.0; N_GYRO]; 3], [[0.0; N_GYRO]; 3]);
    let mut w0 = sample_rate(series, start, theta, &m, sens, &mut d0);
    let mut i = start;
    while i < stop {
        let next = (i + stride.max(1)).min(stop);
        let w1 = sample_rate(series, next, theta, &m, sens, &mut d1);
        let step = Step {
            w0: &w0,
            w1: &w1,
            d0: &d0,
            d1: &d1,
        };
        rk4_step(&mut q, tangents, n, &step, series.t[next] - series.t[i]);
        w0 = w1;
        d0 = d1;
        i = next;
    }
    q
}

/// R(q)^T v = q* (x) v (x) q: a reference-fixed vector v seen in the body frame after the turn q
/// (gravity of the first interval carried into the frame of the second).
#[inline]
pub fn rotate_back(q: &Quat, v: &[f64; 3]) -> [f64; 3] {
    let r = mul(&mul(&conj(q), &[0.0, v[0], v[1], v[2]]), q);
    [r[1], r[2], r[3]]
}

/// The derivative of [`rotate_back`] along the tangent dq.
#[inline]
pub fn rotate_back_derivative(q: &Quat, dq: &Quat, v: &[f64; 3]) -> [f64; 3] {
    let pure = [0.0, v[0], v[1], v[2]];
    let a = mul(&mul(&conj(dq), &pure), q);
    let b = mul(&mul(&conj(q), &pure), dq);
    [a[1] + b[1], a[2] + b[2], a[3] + b[3]]
}
