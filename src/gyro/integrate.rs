//! Attitude integration of calibrated rates between two static intervals: the quaternion RK4 of
//! imu_tk (`quatIntegrationStepRK4`: the rate linear between samples, q' = q (x) (0, omega) / 2;
//! its four stages summed in closed form),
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

/// The RK4 step from the identity, phi (the step from q is then q (x) phi, as q' = q (x) omega / 2
/// is linear in q and multiplies it from the right), written out: with W the pure quaternion of w,
/// W_m^2 = -s (s = |w_m|^2), c = w0.w1 and x = w0 x w1 the four stages sum to
/// phi = (1 - h^2 s / 8 + h^4 s c / 384, (h/2 - h^3 s / 48) w_m + (h^2 / 24 - h^4 s / 384) x):
/// imu_tk's RK4 exactly (cos and sin of the half-angle to fourth order when w0 = w1), in one
/// quaternion product instead of four, and its derivative in closed form.
struct Phi {
    q: Quat,
    /// s, c, x and the coefficients of w_m and x in phi's vector part.
    s: f64,
    c: f64,
    x: [f64; 3],
    along_wm: f64,
    along_x: f64,
}

impl Phi {
    #[inline]
    fn of(wm: &[f64; 3], w0: &[f64; 3], w1: &[f64; 3], h: f64) -> Phi {
        let (h2, h3, h4) = (h * h, h * h * h, h * h * h * h);
        let s = wm[0] * wm[0] + wm[1] * wm[1] + wm[2] * wm[2];
        let c = w0[0] * w1[0] + w0[1] * w1[1] + w0[2] * w1[2];
        let x = [
            w0[1] * w1[2] - w0[2] * w1[1],
            w0[2] * w1[0] - w0[0] * w1[2],
            w0[0] * w1[1] - w0[1] * w1[0],
        ];
        let along_wm = 0.5 * h - h3 * s * (1.0 / 48.0);
        let along_x = h2 * (1.0 / 24.0) - h4 * s * (1.0 / 384.0);
        let q = [
            1.0 - h2 * s * 0.125 + h4 * s * c * (1.0 / 384.0),
            along_wm * wm[0] + along_x * x[0],
            along_wm * wm[1] + along_x * x[1],
            along_wm * wm[2] + along_x * x[2],
        ];
        Phi {
            q,
            s,
            c,
            x,
            along_wm,
            along_x,
        }
    }

    /// q (x) d phi / d e0 and q (x) d phi / d e1 (their columns) for rate derivatives e0, e1 at
    /// the step's start and end: d phi is linear in them, so a parameter's q (x) d phi is then
    /// sum_j e0_j a_j + e1_j b_j, computed once per step instead of once per parameter. From
    /// [`Phi::derivative`]'s terms: with alpha = -h^2/8 + h^4 c/384, beta = h^4 s/384 and
    /// gamma = -h^3/48 w_m - h^4/384 x, d phi / d e0 = (alpha w_m + beta w1; along_wm/2 I +
    /// gamma w_m^T - along_x [w1]x) and d phi / d e1 the same with w0 and +along_x [w0]x.
    #[inline]
    fn left_jacobians(&self, q: &Quat, s: &Step, wm: &[f64; 3], h: f64) -> [[Quat; 3]; 2] {
        let (h2, h3, h4) = (h * h, h * h * h, h * h * h * h);
        let alpha = -h2 * 0.125 + h4 * self.c * (1.0 / 384.0);
        let beta = h4 * self.s * (1.0 / 384.0);
        let gamma = [0, 1, 2].map(|i| -h3 * (1.0 / 48.0) * wm[i] - h4 * (1.0 / 384.0) * self.x[i]);
        let column = |j: usize, other: &[f64; 3], sign: f64| -> Quat {
            // other x e_j, the column j of [other]x.
            let turn = match j {
                0 => [0.0, other[2], -other[1]],
                1 => [-other[2], 0.0, other[0]],
                _ => [other[1], -other[0], 0.0],
            };
            let diagonal = 0.5 * self.along_wm;
            let l = [
                alpha * wm[j] + beta * other[j],
                if j == 0 { diagonal } else { 0.0 }
                    + gamma[0] * wm[j]
                    + sign * self.along_x * turn[0],
                if j == 1 { diagonal } else { 0.0 }
                    + gamma[1] * wm[j]
                    + sign * self.along_x * turn[1],
                if j == 2 { diagonal } else { 0.0 }
                    + gamma[2] * wm[j]
                    + sign * self.along_x * turn[2],
            ];
            mul(q, &l)
        };
        [
            [
                column(0, s.w1, -1.0),
                column(1, s.w1, -1.0),
                column(2, s.w1, -1.0),
            ],
            [
                column(0, s.w0, 1.0),
                column(1, s.w0, 1.0),
                column(2, s.w0, 1.0),
            ],
        ]
    }

    /// d phi along rate derivatives e0, e1 (at the step's start and end), w_m, w0, w1 as in
    /// [`Phi::of`].
    #[cfg(test)]
    fn derivative(&self, s: &Step, wm: &[f64; 3], e0: [f64; 3], e1: [f64; 3], h: f64) -> Quat {
        let (w0, w1) = (s.w0, s.w1);
        let (h2, h3, h4) = (h * h, h * h * h, h * h * h * h);
        let em = [
            0.5 * (e0[0] + e1[0]),
            0.5 * (e0[1] + e1[1]),
            0.5 * (e0[2] + e1[2]),
        ];
        let ds = 2.0 * (wm[0] * em[0] + wm[1] * em[1] + wm[2] * em[2]);
        let dc = e0[0] * w1[0]
            + e0[1] * w1[1]
            + e0[2] * w1[2]
            + w0[0] * e1[0]
            + w0[1] * e1[1]
            + w0[2] * e1[2];
        let dx = [
            e0[1] * w1[2] - e0[2] * w1[1] + w0[1] * e1[2] - w0[2] * e1[1],
            e0[2] * w1[0] - e0[0] * w1[2] + w0[2] * e1[0] - w0[0] * e1[2],
            e0[0] * w1[1] - e0[1] * w1[0] + w0[0] * e1[1] - w0[1] * e1[0],
        ];
        let (d_wm, d_x) = (-h3 * ds * (1.0 / 48.0), -h4 * ds * (1.0 / 384.0));
        [
            -h2 * ds * 0.125 + h4 * (self.c * ds + self.s * dc) * (1.0 / 384.0),
            self.along_wm * em[0] + d_wm * wm[0] + self.along_x * dx[0] + d_x * self.x[0],
            self.along_wm * em[1] + d_wm * wm[1] + self.along_x * dx[1] + d_x * self.x[1],
            self.along_wm * em[2] + d_wm * wm[2] + self.along_x * dx[2] + d_x * self.x[2],
        ]
    }
}

/// One RK4 step of q' = q (x) omega / 2 over dt, omega linear from w0 to w1 ([`Phi`]), with the
/// tangents of the first `n` parameters carried along: d(q (x) phi) = dq (x) phi + q (x) d phi,
/// the exact derivative of the step; q renormalised as imu_tk does, the tangents projected
/// accordingly.
#[inline]
fn rk4_step(q: &mut Quat, tangents: &mut Tangents, n: usize, s: &Step, dt: f64) {
    let wm = [
        0.5 * (s.w0[0] + s.w1[0]),
        0.5 * (s.w0[1] + s.w1[1]),
        0.5 * (s.w0[2] + s.w1[2]),
    ];
    let phi = Phi::of(&wm, s.w0, s.w1, dt);
    // |q (x) phi| = |phi| for a unit q: the norm off the step-to-step chain of dependencies.
    let inverse_norm = 1.0 / phi.q.iter().map(|v| v * v).sum::<f64>().sqrt();
    let unit = mul(q, &phi.q).map(|v| v * inverse_norm);
    let [t0, t1, t2, t3] = tangents;
    let (d0, d1) = (s.d0, s.d1);
    if n == 0 {
        *q = unit;
        return;
    }
    let [a, b] = phi.left_jacobians(q, s, &wm, dt);
    for p in 0..n.min(N_GYRO) {
        let t = [t0[p], t1[p], t2[p], t3[p]];
        let mut d = mul(&t, &phi.q);
        for j in 0..3 {
            let (x, y) = (d0[j][p], d1[j][p]);
            for c in 0..4 {
                d[c] += x * a[j][c] + y * b[j][c];
            }
        }
        let along = unit[0] * d[0] + unit[1] * d[1] + unit[2] * d[2] + unit[3] * d[3];
        t0[p] = (d[0] - unit[0] * along) * inverse_norm;
        t1[p] = (d[1] - unit[1] * along) * inverse_norm;
        t2[p] = (d[2] - unit[2] * along) * inverse_norm;
        t3[p] = (d[3] - unit[3] * along) * inverse_norm;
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

#[cfg(test)]
mod tests {
    use super::*;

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

    /// imu_tk's RK4 step stage by stage (`quatIntegrationStepRK4`), unnormalised.
    fn staged(q: &Quat, w0: &[f64; 3], w1: &[f64; 3], h: f64) -> Quat {
        let wm = [0, 1, 2].map(|i| 0.5 * (w0[i] + w1[i]));
        let stage = |q: &Quat, w: &[f64; 3]| mul_pure(q, w).map(|v| 0.5 * v);
        let add = |a: &Quat, s: f64, b: &Quat| [0, 1, 2, 3].map(|i| a[i] + s * b[i]);
        let k1 = stage(q, w0);
        let k2 = stage(&add(q, 0.5 * h, &k1), &wm);
        let k3 = stage(&add(q, 0.5 * h, &k2), &wm);
        let k4 = stage(&add(q, h, &k3), w1);
        [0, 1, 2, 3].map(|i| q[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
    }

    #[test]
    fn the_step_jacobians_give_q_times_the_derivative_of_phi() {
        let q = [0.5f64.sqrt(), 0.5, -0.1, 0.2];
        let (w0, w1, h) = ([1.0, -2.0, 0.5], [1.5, -1.0, 3.0], 0.05);
        let (e0, e1) = ([0.3, -0.7, 0.2], [-0.4, 0.1, 0.9]);
        let zero = [[0.0; N_GYRO]; 3];
        let step = Step {
            w0: &w0,
            w1: &w1,
            d0: &zero,
            d1: &zero,
        };
        let wm = [0, 1, 2].map(|i| 0.5 * (w0[i] + w1[i]));
        let phi = Phi::of(&wm, &w0, &w1, h);
        let direct = mul(&q, &phi.derivative(&step, &wm, e0, e1, h));
        let [a, b] = phi.left_jacobians(&q, &step, &wm, h);
        for c in 0..4 {
            let summed: f64 = (0..3).map(|j| e0[j] * a[j][c] + e1[j] * b[j][c]).sum();
            assert!(
                (summed - direct[c]).abs() < 1e-15,
                "{summed} vs {}",
                direct[c]
            );
        }
    }

    #[test]
    fn the_closed_form_step_is_the_staged_rk4() {
        let q = [0.5f64.sqrt(), 0.5, -0.1, 0.5f64.sqrt() * 0.0 + 0.2];
        for (w0, w1, h) in [
            ([1.0, -2.0, 0.5], [1.5, -1.0, 3.0], 0.01),
            ([10.0, 4.0, -7.0], [-3.0, 8.0, 2.0], 0.05),
            ([0.0; 3], [0.0; 3], 0.01),
        ] {
            let wm = [0, 1, 2].map(|i| 0.5 * (w0[i] + w1[i]));
            let closed = mul(&q, &Phi::of(&wm, &w0, &w1, h).q);
            let reference = staged(&q, &w0, &w1, h);
            for c in 0..4 {
                assert!(
                    (closed[c] - reference[c]).abs() < 1e-15,
                    "{closed:?} vs {reference:?}"
                );
            }
        }
    }
}
