"""An independent numpy/scipy reference of the magnetometer calibration, for tests and
benchmarks only: its own algebraic start (the general quadric's smallest right singular vector,
||p|| = 1, rather than the core's trace-normalised least squares) and
``scipy.optimize.least_squares`` on the same residuals r_i = |W (m_i - b)| - F (and, with the
accelerometer, the dip residual). It shares no code with ``beetlecal._core``."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def algebraic_start(mag: NDArray[np.float64], field: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Centre b and symmetric W with |W (m - b)| = field from the quadric
    p . (x^2, y^2, z^2, 2yz, 2xz, 2xy, 2x, 2y, 2z, 1) = 0 with ||p|| = 1 (SVD)."""
    mu = mag.mean(axis=0)
    s = np.sqrt(np.mean(np.sum((mag - mu) ** 2, axis=1)))
    x, y, z = ((mag - mu) / s).T
    d = np.column_stack([x * x, y * y, z * z, 2 * y * z, 2 * x * z, 2 * x * y, 2 * x, 2 * y, 2 * z, np.ones_like(x)])
    p = np.linalg.svd(d, full_matrices=False)[2][-1]
    a = np.array([[p[0], p[5], p[4]], [p[5], p[1], p[3]], [p[4], p[3], p[2]]])
    centre = -np.linalg.solve(a, p[6:9])
    scale = centre @ a @ centre - p[9]
    vals, vecs = np.linalg.eigh(a / scale)
    if np.any(vals <= 0):
        raise ValueError("reference: the quadric is not an ellipsoid")
    root = vecs @ np.diag(np.sqrt(vals)) @ vecs.T
    return mu + s * centre, field * root / s


def _unpack(z: NDArray[np.float64], model: str, field_known: bool) -> tuple[NDArray, NDArray, float]:
    b = z[:3]
    if model == "hard":
        w = np.eye(3) * (1.0 if field_known else z[3])
        rest = z[3 + (not field_known) :]
    elif model == "diagonal":
        w, rest = np.diag(z[3:6]), z[6:]
    elif model == "ellipsoid":
        w = np.array([[z[3], z[6], z[7]], [z[6], z[4], z[8]], [z[7], z[8], z[5]]])
        rest = z[9:]
    else:
        w, rest = z[3:12].reshape(3, 3), z[12:]
    return b, w, float(rest[0]) if rest.size else 0.0


def _pack(b: NDArray, w: NDArray, model: str, field_known: bool, cos_dip: float | None) -> NDArray[np.float64]:
    if model == "hard":
        parts = [b] + ([] if field_known else [[np.trace(w) / 3]])
    elif model == "diagonal":
        parts = [b, np.diag(w)]
    elif model == "ellipsoid":
        sym = 0.5 * (w + w.T)
        parts = [b, np.diag(sym), [sym[0, 1], sym[0, 2], sym[1, 2]]]
    else:
        parts = [b, w.reshape(-1)]
    if cos_dip is not None:
        parts.append([cos_dip])
    return np.concatenate([np.asarray(q, dtype=float) for q in parts])


def _theta(z: NDArray[np.float64], model: str, field_known: bool) -> NDArray[np.float64]:
    b, w, c = _unpack(z, model, field_known)
    return np.concatenate([b, w.reshape(-1), [c]])


def _mad(r: NDArray[np.float64]) -> float:
    return float(1.4826 * np.median(np.abs(r)))


def calibrate(
    mag: NDArray[np.float64],
    *,
    model: str = "ellipsoid",
    field: float | None = None,
    up: NDArray[np.float64] | None = None,
) -> dict:
    """theta (13, core order), std (13, NaN when held), sigma, nfev of the reference fit. ``up``:
    the accelerometer's unit "up" per sample, for the dip residual (weighted, as the core does,
    by the ratio of the two residuals' robust scales)."""
    from scipy.optimize import least_squares  # type: ignore[import-untyped]  # lazily, as reference.py

    f = 1.0 if field is None else field
    b0, w0 = algebraic_start(mag, f)
    if model == "hard":
        r0 = np.linalg.norm(mag - b0, axis=1).mean()
        w0 = np.eye(3) * f / r0
    tied = up is not None
    cos0 = None
    if up is not None:
        h = (mag - b0) @ w0.T
        cos0 = float(np.mean(np.sum(up * h, axis=1) / np.linalg.norm(h, axis=1)))
    z0 = _pack(b0, w0, model, field is not None, cos0)

    def residuals(z: NDArray[np.float64], dip_scale: float) -> NDArray[np.float64]:
        b, w, c = _unpack(z, model, field is not None)
        h = (mag - b) @ w.T
        norm = np.linalg.norm(h, axis=1)
        r = norm - f
        if up is None:
            return r
        return np.concatenate([r, dip_scale * (np.sum(up * h, axis=1) / norm - c)])

    n = len(mag)
    dip_scale = f
    fit = least_squares(
        residuals, z0, args=(dip_scale,), method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, x_scale="jac"
    )
    if tied:
        rr = residuals(fit.x, 1.0)
        dip_scale = _mad(rr[:n]) / _mad(rr[n:])
        fit = least_squares(
            residuals, fit.x, args=(dip_scale,), method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, x_scale="jac"
        )
    r = residuals(fit.x, dip_scale)
    p = fit.x.size
    sigma2 = float(r @ r) / (r.size - p)
    cov_z = sigma2 * np.linalg.inv(fit.jac.T @ fit.jac)
    # theta = A z + const: the map from the reference's coordinates to the core's 13.
    eye = np.eye(p)
    a = np.column_stack(
        [_theta(eye[k], model, field is not None) - _theta(0 * eye[k], model, field is not None) for k in range(p)]
    )
    cov = a @ cov_z @ a.T
    free = np.any(a != 0, axis=1)
    std = np.where(free, np.sqrt(np.clip(np.diag(cov), 0, None)), np.nan)
    return {
        "theta": _theta(fit.x, model, field is not None),
        "std": std,
        "covariance": cov,
        "sigma": float(np.sqrt(sigma2)),
        "nfev": fit.nfev,
    }
