"""An independent numpy/scipy implementation of the gyroscope closure calibration, a test oracle:
its own model code, its own integrator (RK4 on half steps of the rate linear between samples, all
motions and parameter vectors at once) and ``scipy.optimize.least_squares`` with finite-difference
Jacobians. It shares nothing with the Rust core; tests compare the two."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares  # type: ignore[import-untyped]

__all__ = ["calibrate", "closure_angles", "closure_jacobian", "closure_residuals", "rates"]


def _matrix(theta: NDArray[np.float64]) -> NDArray[np.float64]:
    """T K of parameter vectors (B, 21) -> (B, 3, 3); imu_tk's T = [[1, -yz, zy], [xz, 1, -zx], [-xy, yx, 1]]."""
    yz, zy, zx, xz, xy, yx = (theta[:, i] for i in range(6))
    one = np.ones_like(yz)
    t = np.stack([np.stack([one, -yz, zy], -1), np.stack([xz, one, -zx], -1), np.stack([-xy, yx, one], -1)], -2)
    return t * theta[:, None, 6:9]


def rates(
    theta: NDArray[np.float64], raw: NDArray[np.float64], force: NDArray[np.float64] | None = None
) -> NDArray[np.float64]:
    """omega (B, n, 3) for parameter vectors theta (B, 21) and raw samples (n, 3)."""
    theta = np.atleast_2d(theta)
    u = raw[None, :, :] - theta[:, None, 9:12]
    w = np.einsum("bij,bnj->bni", _matrix(theta), u)
    if force is not None:
        w -= np.einsum("bij,nj->bni", theta[:, 12:21].reshape(-1, 3, 3), force)
    return w


def _qmul_pure(q: NDArray[np.float64], w: NDArray[np.float64]) -> NDArray[np.float64]:
    """q (x) (0, w) for (..., 4) and (..., 3)."""
    q0, q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    w0, w1, w2 = w[..., 0], w[..., 1], w[..., 2]
    return np.stack(
        [
            -q1 * w0 - q2 * w1 - q3 * w2,
            q0 * w0 + q2 * w2 - q3 * w1,
            q0 * w1 - q1 * w2 + q3 * w0,
            q0 * w2 + q1 * w1 - q2 * w0,
        ],
        -1,
    )


def _rk4(
    q: NDArray[np.float64], w0: NDArray[np.float64], w1: NDArray[np.float64], dt: NDArray[np.float64]
) -> NDArray[np.float64]:
    """One classical RK4 step of q' = q (x) omega / 2, omega linear from w0 to w1 over dt."""
    wm, h = 0.5 * (w0 + w1), dt[..., None]
    k1 = 0.5 * _qmul_pure(q, w0)
    k2 = 0.5 * _qmul_pure(q + 0.5 * h * k1, wm)
    k3 = 0.5 * _qmul_pure(q + 0.5 * h * k2, wm)
    k4 = 0.5 * _qmul_pure(q + h * k3, w1)
    q = q + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _attitudes(t: NDArray[np.float64], omega: NDArray[np.float64], ranges: NDArray[np.int64]) -> NDArray[np.float64]:
    """The attitude (B, m, 4) at the end of each motion, from the rates (B, n, 3): two half steps
    per sample step; motions padded with zero-length steps."""
    lengths = ranges[:, 1] - ranges[:, 0]
    steps = int(lengths.max())
    idx = np.minimum(ranges[:, :1] + np.arange(steps + 1)[None, :], ranges[:, 1:2])  # (m, L + 1)
    q = np.zeros(omega.shape[:1] + (len(ranges), 4))
    q[..., 0] = 1.0
    for s in range(steps):
        a, b = idx[:, s], idx[:, s + 1]
        dt = (t[b] - t[a])[None, :].repeat(omega.shape[0], 0)
        w0, w1 = omega[:, a], omega[:, b]
        wm = 0.5 * (w0 + w1)
        q = _rk4(_rk4(q, w0, wm, 0.5 * dt), wm, w1, 0.5 * dt)
    return q


def _rotate_back(q: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """R(q)^T v with R the rotation matrix of the unit quaternion q (w, x, y, z)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )
    return np.einsum("...ji,...j->...i", r, v)


def _tangents(to: NDArray[np.float64]) -> NDArray[np.float64]:
    """(m, 2, 3): an orthonormal basis of the plane perpendicular to each direction (from an SVD)."""
    return np.array([np.linalg.svd(g[None, :])[2][1:] for g in to])


def closure_residuals(
    theta: NDArray[np.float64],
    t: NDArray[np.float64],
    raw: NDArray[np.float64],
    ranges: NDArray[np.int64],
    from_dirs: NDArray[np.float64],
    to_dirs: NDArray[np.float64],
    weights: NDArray[np.float64],
    force: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Weighted tangent residuals (B, 2m) of parameter vectors theta (B, 21); ``force`` (n, 3) the
    specific force at the samples, for G."""
    f = from_dirs / np.linalg.norm(from_dirs, axis=1, keepdims=True)
    g = to_dirs / np.linalg.norm(to_dirs, axis=1, keepdims=True)
    q = _attitudes(t, rates(theta, raw, force), ranges)
    v = _rotate_back(q, f[None])
    r = np.einsum("mkj,bmj->bmk", _tangents(g), v) * weights[None, :, None]
    return r.reshape(r.shape[0], -1)


def closure_angles(
    theta: NDArray[np.float64],
    t: NDArray[np.float64],
    raw: NDArray[np.float64],
    ranges: NDArray[np.int64],
    from_dirs: NDArray[np.float64],
    to_dirs: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Closure angle (rad) of each motion under one parameter vector."""
    f = from_dirs / np.linalg.norm(from_dirs, axis=1, keepdims=True)
    g = to_dirs / np.linalg.norm(to_dirs, axis=1, keepdims=True)
    v = _rotate_back(_attitudes(t, rates(np.asarray(theta)[None], raw), ranges), f[None])[0]
    return np.arccos(np.clip(np.sum(v * g, axis=1), -1, 1))


def _steps(theta: NDArray[np.float64], free: NDArray[np.int64]) -> NDArray[np.float64]:
    return 1e-6 * np.maximum(np.abs(theta[free]), np.where(free < 9, 1e-3, 1e-3 * np.abs(theta[6:9]).mean()))


def closure_jacobian(
    theta: NDArray[np.float64],
    free: NDArray[np.int64],
    t: NDArray[np.float64],
    raw: NDArray[np.float64],
    ranges: NDArray[np.int64],
    from_dirs: NDArray[np.float64],
    to_dirs: NDArray[np.float64],
    weights: NDArray[np.float64],
    force: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """d residuals / d theta[free] by central differences, all perturbed vectors integrated at once."""
    h = _steps(theta, free)
    batch = np.repeat(theta[None], 2 * len(free), 0)
    for c, k in enumerate(free):
        batch[2 * c, k] += h[c]
        batch[2 * c + 1, k] -= h[c]
    r = closure_residuals(batch, t, raw, ranges, from_dirs, to_dirs, weights, force)
    return ((r[0::2] - r[1::2]) / (2 * h[:, None])).T


def calibrate(
    t: NDArray[np.float64],
    raw: NDArray[np.float64],
    ranges: NDArray[np.int64],
    from_dirs: NDArray[np.float64],
    to_dirs: NDArray[np.float64],
    weights: NDArray[np.float64],
    theta0: NDArray[np.float64],
    free: NDArray[np.int64],
) -> dict:
    """Least squares on the closure residuals from theta0, moving theta[free]: the estimate, its
    covariance sigma^2 (J^T J)^-1 with sigma^2 = sum r^2 / (n - p), and the residuals."""
    args = (t, raw, ranges, from_dirs, to_dirs, weights)
    theta0 = np.asarray(theta0, dtype=float)

    def full(x: NDArray[np.float64]) -> NDArray[np.float64]:
        theta = theta0.copy()
        theta[free] = x
        return theta

    sol = least_squares(
        lambda x: closure_residuals(full(x)[None], *args)[0],
        theta0[free],
        jac=lambda x: closure_jacobian(full(x), free, *args),
        method="lm",
        xtol=1e-14,
        ftol=1e-14,
        gtol=1e-14,
        x_scale="jac",
    )
    theta = full(sol.x)
    j = closure_jacobian(theta, free, *args)
    n, p = j.shape
    sigma2 = float(np.sum(sol.fun**2)) / (n - p)
    cov = np.zeros((21, 21))
    cov[np.ix_(free, free)] = sigma2 * np.linalg.inv(j.T @ j)
    return {"theta": theta, "covariance": cov, "residuals": sol.fun, "nfev": sol.nfev}
