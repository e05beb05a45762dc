"""Independent pure numpy/scipy reference of the beetlecal accelerometer model.

This module exists to cross-check the Rust core (``beetlecal._core``) in the
test-suite.  It deliberately imports nothing from the rest of ``beetlecal``:
only ``numpy`` at module level and ``scipy`` lazily inside the functions that
need it, so a bug in the core cannot leak into the check.  Speed is not a
goal; clarity and accuracy are.

Model (Sensors 2020, 20, 947, Eqs. 8-10).  The parameter vector ``theta``
holds the 15 calibration parameters in the order of the paper's Table 1
(see :data:`NAMES`)::

    K_ax K_ay K_az | b_x0 b_y0 b_z0 | S_axz S_axy S_ayz S_ayx S_azy S_azx |
    K2_ax K2_ay K2_az

and the raw output ``N`` (pulses) for a specific force ``A`` (m/s^2) is::

    N = diag(K) (Ta A + b0) + diag(K2) A**2

with the misalignment matrix::

    Ta = [[1,     S_axz, S_axy],
          [S_ayz, 1,     S_ayx],
          [S_azy, S_azx, 1    ]]

The calibration residual of a static record is ``e = |A| - g`` (Eq. 12), where
``A`` is the exact inverse of the model for the raw sample (solved here with
Newton's method), and the paper's cost is ``sum |e|`` (Eq. 13).

Symmetries worth knowing about (they are why :func:`invariants` and
:func:`gauge_basis` exist):

* ``M -> M P`` for a diagonal sign matrix ``P`` (``K -> P K``, ``b0 -> P b0``,
  ``S_ij -> p_i p_j S_ij``, ``K2`` unchanged) leaves every residual exactly
  unchanged, because ``A**2`` is even.  The signs of ``K`` are therefore not
  identifiable from static data.
* ``M -> M R`` for a rotation ``R`` (with ``M = diag(K) Ta``) leaves the
  residuals unchanged exactly when ``K2 = 0``; with ``K2 != 0`` the symmetry is
  broken only weakly (through ``K2`` times the change of ``A**2``), so the
  antisymmetric part of ``Ta`` is practically unobservable and is held at a
  preset value by the "preset" gauge.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "NAMES",
    "INVARIANT_NAMES",
    "GAUGES",
    "G_STANDARD",
    "misalignment_matrix",
    "forward",
    "inverse",
    "residuals",
    "cost",
    "jacobian",
    "jacobian_analytic",
    "invariants",
    "gauge_basis",
    "crlb",
    "fit_least_squares",
    "crude_preset",
    "positions",
]

FloatArray = NDArray[np.float64]

#: Names of the 15 calibration parameters, in the paper's Table 1 order.
NAMES: tuple[str, ...] = (
    "K_ax", "K_ay", "K_az",
    "b_x0", "b_y0", "b_z0",
    "S_axz", "S_axy", "S_ayz", "S_ayx", "S_azy", "S_azx",
    "K2_ax", "K2_ay", "K2_az",
)  # fmt: skip

#: Names of the 12 quantities returned by :func:`invariants`.
INVARIANT_NAMES: tuple[str, ...] = (
    "MMt_xx", "MMt_yy", "MMt_zz", "MMt_xy", "MMt_xz", "MMt_yz",
    "Kb_x", "Kb_y", "Kb_z",
    "K2_ax", "K2_ay", "K2_az",
)  # fmt: skip

#: Gauges understood by :func:`gauge_basis`.
GAUGES: tuple[str, ...] = ("preset", "triangular", "free")

#: Standard gravity (m/s^2), the default ``g``.
G_STANDARD = 9.80665

# Position (row, column) in Ta of each misalignment parameter, in NAMES order.
_S_INDEX: tuple[tuple[int, int], ...] = ((0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1))

# Symmetric pairs of the "preset" gauge: (S_axz, S_ayz), (S_axy, S_azy), (S_ayx, S_azx),
# as indices into theta.
_SYM_PAIRS: tuple[tuple[int, int], ...] = ((6, 8), (7, 10), (9, 11))

# Misalignment parameters held (zero) / free in the "triangular" gauge.
_TRI_HELD: tuple[int, ...] = (6, 7, 9)  # S_axz, S_axy, S_ayx
_TRI_FREE: tuple[int, ...] = (8, 10, 11)  # S_ayz, S_azy, S_azx

_NEWTON_RTOL = 1e-13
_NEWTON_MAXITER = 50


# ----------------------------------------------------------------------------
# small helpers
# ----------------------------------------------------------------------------


def _theta(theta: ArrayLike) -> FloatArray:
    """Return ``theta`` as a finite float array of length 15 or raise ValueError."""
    t = np.asarray(theta, dtype=float)
    if t.shape != (15,):
        raise ValueError(f"theta must have shape (15,), got {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("theta must be finite")
    return t


def _rows3(x: ArrayLike, what: str) -> FloatArray:
    """Return ``x`` as a finite (n, 3) float array (a single row is promoted)."""
    a = np.asarray(x, dtype=float)
    if a.ndim == 1 and a.shape == (3,):
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{what} must have shape (n, 3), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be finite")
    return a


def _split(t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Split a checked theta into (K, b0, S, K2)."""
    return t[0:3], t[3:6], t[6:12], t[12:15]


# ----------------------------------------------------------------------------
# the model
# ----------------------------------------------------------------------------


def misalignment_matrix(theta: ArrayLike) -> FloatArray:
    """Installation (misalignment) matrix ``Ta`` of the paper's Eq. 9.

    Parameters
    ----------
    theta : array_like, shape (15,)
        Calibration parameters in :data:`NAMES` order.

    Returns
    -------
    numpy.ndarray, shape (3, 3)
        ``[[1, S_axz, S_axy], [S_ayz, 1, S_ayx], [S_azy, S_azx, 1]]``.
    """
    s = _theta(theta)[6:12]
    ta = np.eye(3)
    for value, (i, j) in zip(s, _S_INDEX, strict=True):
        ta[i, j] = value
    return ta


def forward(theta: ArrayLike, A: ArrayLike) -> FloatArray:
    """Raw accelerometer output for given specific forces (Eq. 10).

    Parameters
    ----------
    theta : array_like, shape (15,)
        Calibration parameters in :data:`NAMES` order.
    A : array_like, shape (n, 3)
        Specific force, one sample per row (m/s^2).

    Returns
    -------
    numpy.ndarray, shape (n, 3)
        ``N = K * (Ta A + b0) + K2 * A**2`` (pulses).
    """
    t = _theta(theta)
    a = _rows3(A, "A")
    k, b, _, k2 = _split(t)
    ta = misalignment_matrix(t)
    return k * (a @ ta.T + b) + k2 * a**2


def _model_jacobian_a(k: FloatArray, k2: FloatArray, ta: FloatArray, a: FloatArray) -> FloatArray:
    """Per-row Jacobian ``dN/dA = diag(K) Ta + diag(2 K2 A)``, shape (n, 3, 3)."""
    jac = np.broadcast_to(k[:, None] * ta, (a.shape[0], 3, 3)).copy()
    idx = np.arange(3)
    jac[:, idx, idx] += 2.0 * k2 * a
    return jac


def _linear_inverse(t: FloatArray, n: FloatArray) -> FloatArray:
    """Inverse of the model with ``K2 = 0``: ``A = Ta^-1 (N / K - b0)``."""
    k, b, _, _ = _split(t)
    if np.any(k == 0.0):
        raise ValueError("scale factors K must be non-zero")
    ta = misalignment_matrix(t)
    return np.asarray(np.linalg.solve(ta, (n / k - b).T).T, dtype=float)


def inverse(theta: ArrayLike, N: ArrayLike) -> FloatArray:
    """Specific force that the model maps to the given raw output.

    Solves ``K * (Ta A + b0) + K2 * A**2 = N`` row by row with Newton's
    method, starting from the linear solution ``A = Ta^-1 (N / K - b0)``,
    until the Newton step is below ``1e-13`` relative to ``|A|`` (or at the
    round-off floor of the row).

    Parameters
    ----------
    theta : array_like, shape (15,)
        Calibration parameters in :data:`NAMES` order.
    N : array_like, shape (n, 3)
        Raw output, one sample per row (pulses).

    Returns
    -------
    numpy.ndarray, shape (n, 3)
        Specific force (m/s^2).

    Raises
    ------
    ValueError
        If some row does not converge within 50 Newton iterations (e.g. the
        quadratic model has no real preimage for that sample), or if the
        inputs are malformed.
    """
    t = _theta(theta)
    n = _rows3(N, "N")
    k, b, _, k2 = _split(t)
    ta = misalignment_matrix(t)
    a = _linear_inverse(t, n)
    floor = 64.0 * np.finfo(float).eps * (np.linalg.norm(n, axis=1) / np.min(np.abs(k)) + np.linalg.norm(b))
    for _ in range(_NEWTON_MAXITER):
        f = k * (a @ ta.T + b) + k2 * a**2 - n
        step = np.linalg.solve(_model_jacobian_a(k, k2, ta, a), f[:, :, None])[:, :, 0]
        a = a - step
        size = np.linalg.norm(step, axis=1)
        if not np.all(np.isfinite(a)):
            break
        if np.all(size <= _NEWTON_RTOL * np.linalg.norm(a, axis=1) + floor):
            return a
    raise ValueError(f"Newton inversion of the model did not converge in {_NEWTON_MAXITER} iterations")


def residuals(theta: ArrayLike, N: ArrayLike, g: float) -> FloatArray:
    """Calibration residuals ``e_i = |A_i| - g`` (Eq. 12).

    Parameters
    ----------
    theta : array_like, shape (15,)
        Calibration parameters in :data:`NAMES` order.
    N : array_like, shape (n, 3)
        Raw output of static records (pulses).
    g : float
        Local gravity (m/s^2).

    Returns
    -------
    numpy.ndarray, shape (n,)
        Residuals (m/s^2).
    """
    return np.asarray(np.linalg.norm(inverse(theta, N), axis=1) - float(g), dtype=float)


def cost(theta: ArrayLike, N: ArrayLike, g: float, loss: str = "l1") -> float:
    """Calibration cost.

    Parameters
    ----------
    theta : array_like, shape (15,)
        Calibration parameters in :data:`NAMES` order.
    N : array_like, shape (n, 3)
        Raw output of static records (pulses).
    g : float
        Local gravity (m/s^2).
    loss : {"l1", "l2"}
        ``"l1"``: ``sum |e_i|`` (the paper's Eq. 13); ``"l2"``: ``0.5 * sum e_i**2``, the cost
        ``scipy.optimize.least_squares`` reports.

    Returns
    -------
    float
        The cost.
    """
    e = residuals(theta, N, g)
    if loss == "l1":
        return float(np.sum(np.abs(e)))
    if loss == "l2":
        return float(0.5 * np.sum(e**2))
    raise ValueError(f"loss must be 'l1' or 'l2', got {loss!r}")


# ----------------------------------------------------------------------------
# derivatives
# ----------------------------------------------------------------------------


def _fd_steps(t: FloatArray, a_scale: float) -> FloatArray:
    """Central-difference steps that move ``A`` by about ``1e-5`` relative.

    Each step is chosen from the parameter's natural effect on ``A``: a change
    ``dK`` moves ``A`` by ``~dK/K |A|``, ``db`` by ``db``, ``dS`` by
    ``dS |A|`` and ``dK2`` by ``dK2 |A|**2 / K``.  A relative move of 1e-5
    balances truncation (~1e-10) and round-off (~1e-11) errors.
    """
    rel = 1e-5
    k_abs = np.abs(t[0:3])
    h = np.empty(15)
    h[0:3] = rel * np.maximum(k_abs, np.abs(t[0:3]).max() * 1e-3)
    h[3:6] = rel * max(a_scale, 1e-3)
    h[6:12] = rel
    h[12:15] = rel * k_abs / max(a_scale, 1e-3)
    return h


def jacobian(theta: ArrayLike, N: ArrayLike, g: float) -> FloatArray:
    """Finite-difference Jacobian of :func:`residuals` with respect to theta.

    Central differences with a per-parameter step (see ``_fd_steps``); it
    depends on no analytic derivation and is accurate to about 1e-9
    relative.

    Parameters
    ----------
    theta : array_like, shape (15,)
        Calibration parameters in :data:`NAMES` order.
    N : array_like, shape (n, 3)
        Raw output of static records (pulses).
    g : float
        Local gravity (m/s^2).

    Returns
    -------
    numpy.ndarray, shape (n, 15)
        ``d e_i / d theta_j``.
    """
    t = _theta(theta)
    n = _rows3(N, "N")
    a_scale = float(np.mean(np.linalg.norm(inverse(t, n), axis=1)))
    steps = _fd_steps(t, a_scale)
    jac = np.empty((n.shape[0], 15))
    for j, h in enumerate(steps):
        tp, tm = t.copy(), t.copy()
        tp[j] += h
        tm[j] -= h
        jac[:, j] = (residuals(tp, n, g) - residuals(tm, n, g)) / (tp[j] - tm[j])
    return jac


def _model_dtheta(t: FloatArray, a: FloatArray) -> FloatArray:
    """``dF/dtheta`` of ``F = K (Ta A + b0) + K2 A**2 - N``, shape (n, 3, 15)."""
    k, b, _, _ = _split(t)
    ta = misalignment_matrix(t)
    d = np.zeros((a.shape[0], 3, 15))
    lin = a @ ta.T + b
    for i in range(3):
        d[:, i, i] = lin[:, i]  # d/dK_i
        d[:, i, 3 + i] = k[i]  # d/db_i
        d[:, i, 12 + i] = a[:, i] ** 2  # d/dK2_i
    for m, (i, j) in enumerate(_S_INDEX):
        d[:, i, 6 + m] = k[i] * a[:, j]  # d/dS
    return d


def jacobian_analytic(theta: ArrayLike, N: ArrayLike, g: float) -> FloatArray:
    """Analytic Jacobian of :func:`residuals` by implicit differentiation.

    With ``F(A, theta) = K (Ta A + b0) + K2 A**2 - N = 0``,
    ``dA/dtheta = -J_A^-1 dF/dtheta`` where ``J_A = diag(K) Ta + diag(2 K2 A)``,
    and ``de/dtheta = (A/|A|)^T dA/dtheta``.

    Parameters
    ----------
    theta : array_like, shape (15,)
        Calibration parameters in :data:`NAMES` order.
    N : array_like, shape (n, 3)
        Raw output of static records (pulses).
    g : float
        Local gravity (m/s^2); the Jacobian does not depend on it, the
        argument is kept for symmetry with :func:`jacobian`.

    Returns
    -------
    numpy.ndarray, shape (n, 15)
        ``d e_i / d theta_j``.
    """
    del g
    t = _theta(theta)
    a = inverse(t, N)
    k, _, _, k2 = _split(t)
    u = a / np.linalg.norm(a, axis=1, keepdims=True)
    j_a = _model_jacobian_a(k, k2, misalignment_matrix(t), a)
    w = np.linalg.solve(np.transpose(j_a, (0, 2, 1)), u[:, :, None])  # J_A^T w = u
    return np.asarray(-np.einsum("ni,nij->nj", w[:, :, 0], _model_dtheta(t, a)), dtype=float)


# ----------------------------------------------------------------------------
# invariants and gauges
# ----------------------------------------------------------------------------


def invariants(theta: ArrayLike) -> FloatArray:
    """Quantities left unchanged by a rotation of the sensor frame.

    With ``M = diag(K) Ta`` these are the upper triangle of ``M M^T``
    (order xx, yy, zz, xy, xz, yz; pulses^2/(m/s^2)^2), ``K * b0``
    (pulses) and ``K2``, named as in :data:`INVARIANT_NAMES`.  They are
    also unchanged by the sign symmetry ``K -> P K`` described in the
    module docstring.  (Strictly, a rotation leaves the residuals unchanged
    only when ``K2 = 0``.)

    Parameters
    ----------
    theta : array_like, shape (15,)
        Calibration parameters in :data:`NAMES` order.

    Returns
    -------
    numpy.ndarray, shape (12,)
        The invariants.
    """
    t = _theta(theta)
    k, b, _, k2 = _split(t)
    m = k[:, None] * misalignment_matrix(t)
    mmt = m @ m.T
    upper = [mmt[0, 0], mmt[1, 1], mmt[2, 2], mmt[0, 1], mmt[0, 2], mmt[1, 2]]
    return np.concatenate([upper, k * b, k2])


def _misalignment_columns(gauge: str, fixed: set[int]) -> list[FloatArray]:
    """Columns of the gauge basis that move the misalignment parameters."""
    cols: list[FloatArray] = []
    if gauge == "preset":
        for p, q in _SYM_PAIRS:
            if p in fixed or q in fixed:
                continue
            c = np.zeros(15)
            c[[p, q]] = 0.5
            cols.append(c)
        return cols
    free = _TRI_FREE if gauge == "triangular" else tuple(range(6, 12))
    return [np.eye(15)[j] for j in free if j not in fixed]


def gauge_basis(
    gauge: str,
    fix: Sequence[str] = (),
    theta_preset: ArrayLike | None = None,
) -> FloatArray:
    """Linear map from free coordinates ``z`` to parameters.

    The parameters are ``theta = theta_preset + B z``.

    Parameters
    ----------
    gauge : {"preset", "triangular", "free"}
        ``"preset"``: ``K``, ``b0``, ``K2`` free (unit columns); the
        misalignment enters only through its three symmetric sums
        ``S_axz+S_ayz``, ``S_axy+S_azy``, ``S_ayx+S_azx`` (each a column with
        0.5 at both members), so the antisymmetric differences stay at the
        preset.  ``"triangular"``: ``S_axz``, ``S_axy``, ``S_ayx`` held (the
        caller sets them to zero in the preset), ``S_ayz``, ``S_azy``,
        ``S_azx`` free.  ``"free"``: all 15 parameters free.
    fix : sequence of str
        Names (from :data:`NAMES`) of parameters held at the preset; their
        columns are removed.  Under the "preset" gauge, fixing one member of
        a symmetric pair removes that pair's column.
    theta_preset : array_like, shape (15,), optional
        If given it is validated; under the "triangular" gauge its held
        members must be zero.

    Returns
    -------
    numpy.ndarray, shape (15, p)
        Columns in the order ``K`` (3), ``b0`` (3), misalignment, ``K2`` (3),
        minus the fixed ones.

    Raises
    ------
    ValueError
        On an unknown gauge or parameter name, or an invalid preset.
    """
    if gauge not in GAUGES:
        raise ValueError(f"gauge must be one of {GAUGES}, got {gauge!r}")
    if isinstance(fix, str):
        fix = (fix,)
    unknown = [name for name in fix if name not in NAMES]
    if unknown:
        raise ValueError(f"unknown parameter name(s) in fix: {unknown}")
    fixed = {NAMES.index(name) for name in fix}
    if theta_preset is not None:
        t = _theta(theta_preset)
        if gauge == "triangular" and np.any(t[list(_TRI_HELD)] != 0.0):
            raise ValueError("the triangular gauge needs S_axz = S_axy = S_ayx = 0 in theta_preset")
    eye = np.eye(15)
    cols = [eye[j] for j in range(6) if j not in fixed]
    cols += _misalignment_columns(gauge, fixed)
    cols += [eye[j] for j in range(12, 15) if j not in fixed]
    if not cols:
        return np.zeros((15, 0))
    return np.column_stack(cols)


# ----------------------------------------------------------------------------
# Cramer-Rao bound
# ----------------------------------------------------------------------------


def _invariants_jacobian(t: FloatArray) -> FloatArray:
    """Central finite-difference Jacobian of :func:`invariants`, shape (12, 15).

    The invariants are at most quadratic in each parameter, so central
    differences are exact up to round-off; the steps only need to be large.
    """
    scale = np.concatenate([np.abs(t[0:3]), np.full(3, 1e-2), np.full(6, 1e-2), np.full(3, 1e-2)])
    h = 1e-4 * np.maximum(np.abs(t), scale)
    jac = np.empty((12, 15))
    for j in range(15):
        tp, tm = t.copy(), t.copy()
        tp[j] += h[j]
        tm[j] -= h[j]
        jac[:, j] = (invariants(tp) - invariants(tm)) / (tp[j] - tm[j])
    return jac


def _inverse_spd(f: FloatArray) -> FloatArray:
    """Inverse of a symmetric positive-definite matrix with diagonal scaling."""
    d = np.sqrt(np.diag(f))
    if np.any(d <= 0.0) or not np.all(np.isfinite(d)):
        raise ValueError("Fisher matrix is singular: some free coordinate is not observable")
    fs = f / np.outer(d, d)
    if np.linalg.cond(fs) > 1e14:
        raise ValueError("Fisher matrix is numerically singular: the gauge leaves a direction unobservable")
    return np.asarray(np.linalg.inv(fs) / np.outer(d, d), dtype=float)


def crlb(
    theta: ArrayLike,
    directions: ArrayLike,
    g: float = G_STANDARD,
    noise: float = 10e-6,
    gauge: str = "preset",
    fix: Sequence[str] = (),
) -> dict[str, Any]:
    """Cramer-Rao lower bound of the calibration for a set of static positions.

    Parameters
    ----------
    theta : array_like, shape (15,)
        True calibration parameters in :data:`NAMES` order.
    directions : array_like, shape (n, 3)
        Unit gravity directions of the static positions (normalised here).
    g : float
        Local gravity (m/s^2).
    noise : float
        Noise standard deviation per axis in units of ``g``; the residual
        noise is ``sigma_e = noise * g``.
    gauge : {"preset", "triangular", "free"}
        Gauge of :func:`gauge_basis`.
    fix : sequence of str
        Parameters held fixed.

    Returns
    -------
    dict
        ``cov_theta`` (15, 15) covariance ``B F^-1 B^T``; ``std_theta`` (15);
        ``std_sym`` (3) std of ``S_axz+S_ayz``, ``S_axy+S_azy``,
        ``S_ayx+S_azx``; ``cov_invariants`` (12, 12) and ``std_invariants``
        (12) by the delta method; ``fisher`` (p, p) and ``basis`` (15, p).

    Raises
    ------
    ValueError
        If the Fisher matrix is (numerically) singular.
    """
    t = _theta(theta)
    d = _rows3(directions, "directions")
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    basis = gauge_basis(gauge, fix)
    sigma = float(noise) * float(g)
    jb = jacobian_analytic(t, forward(t, float(g) * d), g) @ basis
    fisher = jb.T @ jb / sigma**2
    cov = basis @ _inverse_spd(fisher) @ basis.T
    sym = np.array([cov[p, p] + cov[q, q] + 2.0 * cov[p, q] for p, q in _SYM_PAIRS])
    ji = _invariants_jacobian(t)
    cov_inv = ji @ cov @ ji.T
    return {
        "cov_theta": cov,
        "std_theta": np.sqrt(np.maximum(np.diag(cov), 0.0)),
        "std_sym": np.sqrt(np.maximum(sym, 0.0)),
        "cov_invariants": cov_inv,
        "std_invariants": np.sqrt(np.maximum(np.diag(cov_inv), 0.0)),
        "fisher": fisher,
        "basis": basis,
    }


# ----------------------------------------------------------------------------
# reference fit
# ----------------------------------------------------------------------------


def crude_preset(raw: ArrayLike, g: float = G_STANDARD) -> FloatArray:
    """Axis-aligned starting estimate from static raw data.

    Per axis ``K_j = (max N_j - min N_j) / (2 g)`` and
    ``b_j = (max N_j + min N_j) / 2 / K_j``; misalignment and ``K2`` zero.
    ``K`` comes out positive; by the sign symmetry of the model (module
    docstring) that is no loss.

    Parameters
    ----------
    raw : array_like, shape (n, 3)
        Raw output of static records (pulses).
    g : float
        Local gravity (m/s^2).

    Returns
    -------
    numpy.ndarray, shape (15,)
        The preset.
    """
    n = _rows3(raw, "raw")
    hi, lo = n.max(axis=0), n.min(axis=0)
    k = (hi - lo) / (2.0 * float(g))
    if np.any(k <= 0.0):
        raise ValueError("raw data does not vary on every axis; cannot form a crude preset")
    t = np.zeros(15)
    t[0:3] = k
    t[3:6] = (hi + lo) / 2.0 / k
    return t


def _ls_solve(t0: FloatArray, basis: FloatArray, raw: FloatArray, g: float) -> Any:
    """One ``scipy.optimize.least_squares`` (method "lm") solve over ``z``."""
    from scipy.optimize import least_squares

    def fun(z: FloatArray) -> FloatArray:
        return residuals(t0 + basis @ z, raw, g)

    def jac(z: FloatArray) -> FloatArray:
        return jacobian_analytic(t0 + basis @ z, raw, g) @ basis

    return least_squares(
        fun,
        np.zeros(basis.shape[1]),
        jac=jac,
        method="lm",
        x_scale="jac",
        ftol=1e-15,
        xtol=1e-15,
        gtol=1e-15,
        max_nfev=20000,
    )


def _l1_step(e: FloatArray, jb: FloatArray, radius: float) -> tuple[FloatArray, float]:
    """Minimise ``sum |e + J dz|`` over ``|dz_j| <= radius / |J_j|`` (a small LP).

    Returns the step and the predicted L1 cost; the LP is posed in units of
    ``max |e|`` so the solver's absolute tolerances act relatively.
    """
    from scipy.optimize import linprog

    n, p = jb.shape
    unit = max(float(np.abs(e).max()), 1e-300)
    col = np.linalg.norm(jb, axis=0)
    col[col == 0.0] = 1.0
    js, es = jb / (unit * col), e / unit  # scaled step y = col * dz
    eye = np.eye(n)
    a_ub = np.block([[js, -eye], [-js, -eye]])
    b_ub = np.concatenate([-es, es])
    bounds = [(-radius, radius)] * p + [(0.0, None)] * n
    objective = np.concatenate([np.zeros(p), np.ones(n)])
    options = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}
    lp = linprog(objective, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs-ds", options=options)
    if lp.status != 0:
        raise RuntimeError(f"L1 sub-problem failed: {lp.message}")
    dz = lp.x[:p] / col
    return dz, float(np.abs(e + jb @ dz).sum())


def _refine_l1(
    t: FloatArray, basis: FloatArray, raw: FloatArray, g: float, max_iter: int = 200
) -> tuple[FloatArray, int, int, str]:
    """Minimise the L1 cost by a trust-region sequential linear programme.

    Started from the L2 solution; each iteration linearises the residuals and
    solves :func:`_l1_step`.  Returns (theta, evaluations, status, message).
    """
    e = residuals(t, raw, g)
    jb = jacobian_analytic(t, raw, g) @ basis
    best, radius, nfev = float(np.abs(e).sum()), 1.0, 0
    for it in range(max_iter):
        dz, predicted = _l1_step(e, jb, radius)
        gain = best - predicted
        if gain <= 1e-14 * best:
            return t, nfev, 0, f"L1 optimum reached after {it} LP steps"
        cand = t + basis @ dz
        e_new = residuals(cand, raw, g)
        nfev += 1
        actual = best - float(np.abs(e_new).sum())
        ratio = actual / gain
        if ratio > 0.1:
            t, e, best = cand, e_new, best - actual
            jb = jacobian_analytic(t, raw, g) @ basis
        radius = radius * 2.0 if ratio > 0.75 else (radius if ratio > 0.25 else radius / 4.0)
        if radius < 1e-14:
            return t, nfev, 0, f"L1 trust region collapsed after {it + 1} LP steps"
    return t, nfev, -1, f"L1 refinement stopped after {max_iter} LP steps"


def fit_least_squares(
    raw: ArrayLike,
    g: float = G_STANDARD,
    preset: ArrayLike | None = None,
    gauge: str = "preset",
    fix: Sequence[str] = (),
    loss: str = "l2",
) -> dict[str, Any]:
    """Reference calibration fit with ``scipy.optimize.least_squares``.

    Minimises the residuals over the free coordinates ``z`` of
    ``theta = preset + B z`` (``B`` from :func:`gauge_basis`) with
    Levenberg-Marquardt (``method="lm"``, ``x_scale="jac"``, all tolerances
    ``1e-15``, ``max_nfev=20000``) and the analytic Jacobian.

    Parameters
    ----------
    raw : array_like, shape (n, 3)
        Raw output of static records (pulses).
    g : float
        Local gravity (m/s^2).
    preset : array_like, shape (15,), optional
        Starting point and values of held parameters/gauge directions;
        default :func:`crude_preset`.  Under the "triangular" gauge its
        ``S_axz``, ``S_axy``, ``S_ayx`` are set to zero first.
    gauge : {"preset", "triangular", "free"}
        Gauge of :func:`gauge_basis`.
    fix : sequence of str
        Parameters held at the preset.
    loss : {"l2", "l1"}
        ``"l2"``: least squares.  ``"l1"``: the paper's ``sum |e|`` (Eq. 13),
        minimised by a trust-region sequential linear programme
        (``scipy.optimize.linprog``) started from the L2 solution.

    Returns
    -------
    dict
        ``x`` (15) fitted theta, ``cost`` (scipy's own ``least_squares(...).cost`` of the L2
        solve, ``0.5 * sum e**2`` at its answer), ``cost_l2`` (``sum e**2``), ``cost_l1``
        (``sum |e|``), ``residuals`` (n), ``nfev``, ``status``, ``message``,
        ``invariants`` (12) of ``x``.

    Raises
    ------
    ValueError
        If there are fewer residuals than free coordinates, or on bad input.
    """
    n = _rows3(raw, "raw")
    if loss not in ("l1", "l2"):
        raise ValueError(f"loss must be 'l1' or 'l2', got {loss!r}")
    t0 = crude_preset(n, g) if preset is None else _theta(preset).copy()
    if gauge == "triangular":
        t0[list(_TRI_HELD)] = 0.0
    basis = gauge_basis(gauge, fix, t0)
    if n.shape[0] < basis.shape[1]:
        raise ValueError(f"{n.shape[0]} residuals cannot determine {basis.shape[1]} unknowns")
    res = _ls_solve(t0, basis, n, g)
    x, nfev, status, message = t0 + basis @ res.x, int(res.nfev), int(res.status), str(res.message)
    if loss == "l1":
        x, more, l1_status, message = _refine_l1(x, basis, n, g)
        nfev += more
        status = status if l1_status == 0 else l1_status
    e = residuals(x, n, g)
    return {
        "x": x,
        "cost": float(res.cost),
        "cost_l2": float(np.sum(e**2)),
        "cost_l1": float(np.sum(np.abs(e))),
        "residuals": e,
        "nfev": nfev,
        "status": status,
        "message": message,
        "invariants": invariants(x),
    }


# ----------------------------------------------------------------------------
# measurement design
# ----------------------------------------------------------------------------


def positions(step_deg: float = 45.0) -> FloatArray:
    """Unit gravity directions of the paper's multi-position design (Sec. 3.3).

    Three groups of rotations by ``t = 0, step, 2 step, ... < 360`` degrees:
    about x the rows ``(0, cos t, sin t)``, about y ``(sin t, 0, cos t)``,
    about z ``(cos t, sin t, 0)``, in the order x, y, z.  Components with
    magnitude below 1e-15 are set to exactly zero.

    Parameters
    ----------
    step_deg : float
        Rotation step in degrees (45 gives the paper's 24 positions, 30 its
        36 positions).

    Returns
    -------
    numpy.ndarray, shape (n, 3)
        Unit directions, ``n = 3 * ceil(360 / step_deg)``.
    """
    step = float(step_deg)
    if not (np.isfinite(step) and step > 0.0):
        raise ValueError("step_deg must be positive and finite")
    count = int(np.ceil(360.0 / step - 1e-9))
    rad = np.deg2rad(step * np.arange(count))
    c, s, z = np.cos(rad), np.sin(rad), np.zeros(count)
    out = np.vstack([np.column_stack([z, c, s]), np.column_stack([s, z, c]), np.column_stack([c, s, z])])
    out[np.abs(out) < 1e-15] = 0.0
    return out
