"""Positions, simulation, residuals, cost and observability (Sensors 2020, 20, 947, Sec. 3.1-3.3)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from ._checks import _as_rows, _brief, _check_choice, _g, _integer, _num, _positive, _real, _seed
from .optimize import Bas
from .params import INVARIANT_NAMES, SYMMETRIC_NAMES, SYMMETRIC_PAIRS, AccelParams, _invariant_jacobian

__all__ = [
    "positions",
    "simulate_static",
    "residuals",
    "cost",
    "jacobian",
    "observability",
    "Observability",
    "STANDARD_GRAVITY",
]

#: Standard gravity (m/s^2), the default g (the core's).
#:
#: Examples
#: --------
#: >>> import beetlecal as bc
#: >>> bc.STANDARD_GRAVITY  # by definition (CGPM 1901); pass your local g where it matters
#: 9.80665
#: >>> force = bc.STANDARD_GRAVITY * bc.positions(45)  # the specific force of the 24 positions
#: >>> force.shape
#: (24, 3)
STANDARD_GRAVITY: float = _core.STANDARD_GRAVITY
#: The most samples per position simulate_static averages (it draws 3 normals per sample).
MAX_SAMPLES: int = _core.MAX_SAMPLES

ParamsLike = AccelParams | ArrayLike


def _theta(params: Any, name: str = "params") -> NDArray[np.float64]:
    """15 float64 values from an AccelParams, an AccelCalibration (its ``params``) or an array."""
    if isinstance(getattr(params, "params", None), AccelParams):
        params = params.params  # type: ignore[union-attr]
    if isinstance(params, AccelParams):
        return params.to_array()
    try:
        array = np.array(params, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name}: got {_brief(params)}, expected an AccelParams or 15 values in Table 1 order") from exc
    if array.size != 15:
        raise ValueError(f"{name}: got {array.size} values, expected an AccelParams or 15 values in Table 1 order")
    try:
        AccelParams(array[0:3], array[3:6], array[6:12], array[12:15])  # the parameters' own checks
    except ValueError as exc:
        raise ValueError(f"{name}: {exc}") from None
    return array


def positions(step_deg: float = 45.0) -> NDArray[np.float64]:
    """Unit specific-force directions ("up", the reaction to gravity) in the sensor frame for the
    paper's multi-position scheme (Sec. 3.3, Fig. 1).

    Three groups, each turning the sensor about one of its own axes held horizontal, in steps of
    ``step_deg``: first about x, rows (0, cos t, sin t); then about y, (sin t, 0, cos t); then about
    z, (cos t, sin t, 0); t = 0, step, 2 step, ... < 360 degrees. 45 degrees gives the paper's 24
    positions, 30 degrees the 36 of Sec. 5.1. Every axis points up and down twice, and each pair of
    axes is seen at +-45 degrees, where the misalignment terms are most sensitive (Eq. 20).

    Examples
    --------
    >>> import numpy as np
    >>> import beetlecal as bc
    >>> u = bc.positions(45)
    >>> u.shape, bool(np.allclose(np.linalg.norm(u, axis=1), 1))
    ((24, 3), True)
    >>> bc.positions(30).shape                    # the 36 positions of Sec. 5.1
    (36, 3)
    """
    return _core.positions(_real(step_deg, "step_deg", "a step in degrees (a real number) that divides 360"))


def simulate_static(
    params: ParamsLike,
    directions: ArrayLike,
    *,
    g: float = STANDARD_GRAVITY,
    noise: float = 10e-6,
    samples: int = 1,
    seed: int | None = None,
) -> NDArray[np.float64]:
    """Raw outputs (pulses, (n, 3)) of a sensor held still at ``directions``.

    Each sample is ``forward(g*u + noise*g*xi)`` with xi standard normal per axis: ``noise`` is the
    white noise of each axis in units of g, in the specific-force domain (the paper's 10 micro-g).
    ``samples > 1`` (at most ``beetlecal.model.MAX_SAMPLES``) averages that many samples per position, as a
    static interval of a recording does. Seeded and repeatable; ``seed=None`` draws a fresh seed.

    Examples
    --------
    >>> import numpy as np
    >>> import beetlecal as bc
    >>> raw = bc.simulate_static(bc.PAPER_TRUE_PARAMS, bc.positions(45), noise=10e-6, seed=0)
    >>> raw.shape
    (24, 3)
    >>> e = bc.residuals(bc.PAPER_TRUE_PARAMS, raw)       # |A| - g at the truth: the noise alone
    >>> bool(np.std(e) < 3 * 10e-6 * 9.80665)
    True
    """
    samples = _integer(samples, "samples", 1, "an integer >= 1")
    if samples > MAX_SAMPLES:
        raise ValueError(
            f"samples: got {int(samples)}, expected an integer in [1, {MAX_SAMPLES}] (samples averaged per position)"
        )
    noise_f = _real(noise, "noise", "a finite noise >= 0 (units of g)")
    return _core.simulate_static(
        _theta(params), _as_rows(directions, "directions"), _g(g), noise_f, int(samples), _seed(seed)
    )


def residuals(params: ParamsLike, N: ArrayLike, g: float = STANDARD_GRAVITY) -> NDArray[np.float64]:
    """e_i = |A_i| - g for each raw row N_i (Eq. 12), with A_i the exact inverse of the model.

    Examples
    --------
    >>> import numpy as np
    >>> import beetlecal as bc
    >>> p = bc.PAPER_TRUE_PARAMS
    >>> raw = p.forward(9.80665 * bc.positions(45))       # noise-free outputs
    >>> bool(np.max(np.abs(bc.residuals(p, raw))) < 1e-12)
    True
    """
    return _core.residuals(_theta(params), _as_rows(N, "N"), _g(g))


def cost(params: ParamsLike, N: ArrayLike, g: float = STANDARD_GRAVITY, loss: Literal["l1", "l2"] = "l1") -> float:
    """Eq. (13)'s L1 cost sum |e_i| (``loss="l1"``), or 1/2 sum e_i^2 (``"l2"``): the
    maximum-likelihood cost under Gaussian noise, scaled as ``scipy.optimize.least_squares``
    reports its ``cost``. Every L2 cost of the package (a calibration's ``cost``, its history)
    has that factor 1/2. +inf where the model cannot be inverted.

    Examples
    --------
    >>> import numpy as np
    >>> import beetlecal as bc
    >>> p = bc.PAPER_TRUE_PARAMS
    >>> raw = bc.simulate_static(p, bc.positions(45), noise=10e-6, seed=0)
    >>> e = bc.residuals(p, raw)
    >>> bool(np.isclose(bc.cost(p, raw), np.sum(np.abs(e))))            # Eq. 13
    True
    >>> bool(np.isclose(bc.cost(p, raw, loss="l2"), 0.5 * np.sum(e**2)))  # scipy's cost
    True
    """
    checked = cast(Literal["l1", "l2"], _check_choice("loss", loss, _core.LOSSES))
    return float(_core.cost(_theta(params), _as_rows(N, "N"), _g(g), checked))


def jacobian(params: ParamsLike, N: ArrayLike, g: float = STANDARD_GRAVITY) -> NDArray[np.float64]:
    """d e_i / d theta, shape (n, 15), by implicit differentiation of the model.

    Examples
    --------
    >>> import beetlecal as bc
    >>> p = bc.PAPER_TRUE_PARAMS
    >>> J = bc.jacobian(p, p.forward(9.80665 * bc.positions(45)))
    >>> J.shape                                   # one row per position, Table 1's 15 columns
    (24, 15)
    """
    jac, _ = _core.jacobian(_theta(params), _as_rows(N, "N"), _g(g))
    return jac


# --------------------------------------------------------------------------------------------
# Covariance and observability
# --------------------------------------------------------------------------------------------


def _unit_covariance(theta: NDArray[np.float64], raw: NDArray[np.float64], g: float) -> NDArray[np.float64]:
    """B (B^T J^T J B)^+ B^T at ``theta`` for the rows ``raw`` under the preset gauge: the
    covariance per unit residual variance, as the core computes it for every calibration
    (``Fit::unit_covariance``), here through a calibration that stays at ``theta`` (no search
    iteration, no polish). NaN where the core finds that the rows cannot determine the model
    (fewer rows than parameters, positions in a plane, ...): no error bar is better than a
    pseudo-inverse's number for a combination the data do not see."""
    args = {
        "g": g,
        "preset": theta.tolist(),
        "loss": "l2",
        "procedure": "joint",
        "gauge": "preset",
        "fix": [],
        "method": _STAY._method,
        "rounds": None,
        "polish": False,
    }
    try:
        out = _core.calibrate(raw, cast(Any, args), cast(Any, _STAY._settings), 0, None)
    except (ValueError, _core.BeetlecalError):  # since the error classes, a non-convergence is no ValueError
        return np.full((15, 15), np.nan)
    return np.asarray(out["unit_covariance"], dtype=np.float64).reshape(15, 15)


#: An optimizer that does not move: the calibration it drives stays at its preset.
_STAY = Bas(max_iter=0)


def _sym_std(cov: NDArray[np.float64]) -> NDArray[np.float64]:
    """Standard errors of the three symmetric sums, (..., 3) for cov of shape (..., 15, 15)."""
    var = [cov[..., i, i] + cov[..., j, j] + 2 * cov[..., i, j] for i, j in SYMMETRIC_PAIRS]
    return np.sqrt(np.clip(np.stack(var, -1), 0, None))


@dataclass(frozen=True)
class Observability:
    """What a set of static positions can tell about the 15 parameters (see :func:`observability`).

    Attributes
    ----------
    jacobian : (n, 15) d e_i / d theta at the given parameters.
    singular_values : (15,) singular values of the Jacobian with unit-norm columns, descending.
    relative_singular_values : the same divided by the largest.
    rank : numerical rank (relative singular value > 1e-4 counts).
    null_directions : for each relative singular value <= 1e-4, the direction in parameter terms.
    unobservable : plain statements of what the data cannot determine.
    crlb : Cramer-Rao standard deviations of the observable quantities, keyed by name:
        K_ax.. (pulses/(m/s^2)), b_x0.. (m/s^2), the sums "S_axz+S_ayz", "S_axy+S_azy",
        "S_ayx+S_azx", and K2_ax.. (pulses/(m/s^2)^2), under the preset gauge.
    crlb_invariants : Cramer-Rao standard deviations of the 12 rotation invariants (INVARIANT_NAMES).
    covariance : (15, 15) Cramer-Rao covariance of theta under the preset gauge, computed by the
        core as for a calibration; NaN (as are ``crlb`` and ``crlb_invariants``) when the
        positions cannot determine the model.
    noise : the noise per axis in units of g used.

    Examples
    --------
    >>> import beetlecal as bc
    >>> ob = bc.observability(bc.PAPER_TRUE_PARAMS, bc.positions(45), noise=10e-6)
    >>> ob.rank, ob.jacobian.shape
    (12, (24, 15))
    >>> sorted(ob.crlb)[:3]
    ['K2_ax', 'K2_ay', 'K2_az']
    """

    jacobian: NDArray[np.float64]
    singular_values: NDArray[np.float64]
    relative_singular_values: NDArray[np.float64]
    rank: int
    null_directions: list[str]
    unobservable: list[str]
    crlb: dict[str, float]
    crlb_invariants: dict[str, float]
    covariance: NDArray[np.float64] = field(repr=False)
    noise: float = 10e-6

    def __str__(self) -> str:
        lines = [
            f"Observability: rank {self.rank} of 15 (relative singular values down to "
            f"{self.relative_singular_values[-1]:.2e})"
        ]
        lines += [f"  not observable: {u}" for u in self.unobservable]
        lines.append(f"  Cramer-Rao standard deviations at noise {self.noise:g} g:")
        lines += [f"    {k:<12} {v:.3e}" for k, v in self.crlb.items()]
        return "\n".join(lines)


_NULL_THRESHOLD = 1e-4


def _describe(vector: NDArray[np.float64]) -> str:
    big = np.argsort(-np.abs(vector))
    terms = [f"{vector[i]:+.2f}*{AccelParams.NAMES[i]}" for i in big if abs(vector[i]) >= 0.1]
    return " ".join(terms)


def _raw_at(theta: NDArray[np.float64], directions: NDArray[np.float64], g: float) -> NDArray[np.float64]:
    """forward(g * directions), or a ValueError naming g when the model's output is not finite there."""
    expected = "a gravity whose specific force g * directions the model maps to finite outputs"
    with np.errstate(over="ignore", invalid="ignore"):
        force = g * directions
    try:
        raw = AccelParams.from_array(theta).forward(force)
    except ValueError as exc:  # a force that is not finite, or an output the core refuses
        raise ValueError(f"g: got {_num(g)}, expected {expected} ({exc})") from exc
    bad = ~np.all(np.isfinite(raw), axis=1)
    if bad.any():
        raise ValueError(f"g: got {_num(g)}, expected {expected} (row {int(np.flatnonzero(bad)[0])} overflowed)")
    return raw


def observability(
    params: ParamsLike,
    directions_or_N: ArrayLike,
    *,
    g: float = STANDARD_GRAVITY,
    noise: float = 10e-6,
    kind: Literal["auto", "directions", "raw"] = "auto",
) -> Observability:
    """The Jacobian of the residuals, its singular values, what cannot be observed, and the
    Cramer-Rao bounds, for a set of static positions.

    From |A| alone, two things can never be observed, whatever the positions: a rotation of the
    sensor frame (Ta -> Ta R leaves every norm unchanged, so only the three symmetric sums
    S_axz+S_ayz, S_axy+S_azy, S_ayx+S_azx are observable, not the three antisymmetric
    differences; the K2 term breaks this only at the 1e-5 level), and the sign of each scale
    factor (flipping K_j with b_j and the S terms of row and column j leaves every norm unchanged).
    Positions that leave more than that unobservable (all in one plane, fewer than the free
    parameters) show further null directions, reported in ``unobservable``.

    Parameters
    ----------
    params : AccelParams or 15 values
    directions_or_N : (n, 3)
        Unit directions (as :func:`positions` gives; then N = forward(g u)) or raw outputs N.
        ``kind="auto"`` takes rows of unit length as directions.
    g : float
    noise : float
        White noise per axis in units of g; the residual noise is noise * g.

    Examples
    --------
    >>> import beetlecal as bc
    >>> ob = bc.observability(bc.PAPER_TRUE_PARAMS, bc.positions(45), noise=10e-6)
    >>> ob.rank                                   # 15 parameters, 3 rotation directions unseen
    12
    >>> round(ob.crlb["K_ax"], 4), round(ob.crlb["S_axz+S_ayz"], 6)     # Cramer-Rao std
    (0.0031, 1e-05)

    Positions all in one plane leave more unobservable:

    >>> flat = bc.positions(45)[:8]               # the turn about x only
    >>> bc.observability(bc.PAPER_TRUE_PARAMS, flat).rank < 12
    True
    """
    theta = _theta(params)
    rows = _as_rows(directions_or_N, "directions_or_N")
    kind = cast(Literal["auto", "directions", "raw"], _check_choice("kind", kind, ("auto", "directions", "raw")))
    if kind == "auto":
        kind = "directions" if np.allclose(np.linalg.norm(rows, axis=1), 1.0, atol=1e-6) else "raw"
    g = _g(g)
    noise = _positive(noise, "noise", "a finite noise > 0 (units of g)")
    raw = _raw_at(theta, rows, g) if kind == "directions" else rows
    jac = jacobian(theta, raw, g)
    norms = np.linalg.norm(jac, axis=0)
    norms[norms == 0] = 1.0
    _, s, vt = np.linalg.svd(jac / norms, full_matrices=True)
    s = np.concatenate([s, np.zeros(15 - s.size)])
    rel = s / s[0]
    null = [_describe(vt[k] / norms / np.linalg.norm(vt[k] / norms)) for k in range(15) if rel[k] <= _NULL_THRESHOLD]
    unobservable = [
        "the three antisymmetric misalignment combinations S_axz-S_ayz, S_axy-S_azy, S_ayx-S_azx "
        "(a rotation of the sensor frame); hold them by a gauge",
        "the sign of each scale factor K_j (with b_j and the S terms of row and column j)",
    ]
    extra = int(np.sum(rel <= _NULL_THRESHOLD)) - 3
    if extra > 0 or raw.shape[0] < 12:
        unobservable.append(
            f"{max(extra, 12 - raw.shape[0])} further combination(s) beyond the rotation: these positions "
            f"cannot determine the model ({raw.shape[0]} positions; the 12 observable quantities need at "
            "least 12 spread over the sphere)"
        )
    cov = (noise * g) ** 2 * _unit_covariance(theta, raw, g)
    std = np.sqrt(np.clip(np.diag(cov), 0, None))
    sym = _sym_std(cov)
    names = AccelParams.NAMES
    crlb = {names[i]: float(std[i]) for i in range(6)}
    crlb.update({name: float(v) for name, v in zip(SYMMETRIC_NAMES, sym, strict=False)})
    crlb.update({names[i]: float(std[i]) for i in range(12, 15)})
    dinv = _invariant_jacobian(theta)
    inv_std = np.sqrt(np.clip(np.diag(dinv @ cov @ dinv.T), 0, None))
    return Observability(
        jacobian=jac,
        singular_values=s * 1.0,
        relative_singular_values=rel,
        rank=int(np.sum(rel > _NULL_THRESHOLD)),
        null_directions=null,
        unobservable=unobservable,
        crlb=crlb,
        crlb_invariants=dict(zip(INVARIANT_NAMES, map(float, inv_std), strict=False)),
        covariance=cov,
        noise=noise,
    )
